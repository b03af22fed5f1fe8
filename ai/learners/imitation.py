"""Learning from demonstrations: fit a learner's bottom level to a teacher's play.

`arena train ... --imitate scripted --imitate-episodes N` first plays N matches of the teacher
against the run's opponent (sides alternating, on their own seed stream), and records, for
every unit of the teacher's team with two or more legal actions, the learner's features of
every action and the action the teacher took, as the learner's action (an RTS targeted hold at
the k-th nearest enemy in range is aimed action 9 + k; a teacher action the learner cannot
express is dropped and counted).

The bottom level's unary weights are then fitted by an averaged max-margin (loss-augmented)
perceptron over each unit's legal actions: a sample whose teacher action does not beat every
other action by a margin of 1 moves the weights toward the teacher's features and away from the
offending action's.  With relational (shared) weights and no pair weights, the greedy joint
action is then each unit's best action, so the fit makes the greedy joint choice agree with the
teacher's.  The weights are scaled so that the median winning margin on the demonstrations is
`MARGIN_SCALE`, a size comparable with one tick's rewards, so that RL fine-tuning (the episodes
that follow) starts from values of the reward's order rather than the perceptron's.

The top level's constraint switches start from the demonstrations too: a constraint type whose
grounded instances allowed the teacher's actions at least `imitation_keep` of the time (a config
value, 0.95 by default) starts on, any other starts off (its bias weight is +/- `switch_prior`).

The last fifth of the demonstration matches is held out: `agreement` on them (the share of
held-out samples whose teacher action is the greedy one, ties split evenly) is what the fit is
judged by.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ai.learners.linear import LinearLearner, make_domain
from ai.team import MatchInfo, Team

MARGIN_SCALE = 0.1
"""The median winning margin of the fitted weights on the demonstrations."""
HELD_OUT = 0.2
"""The share of the demonstration matches (the last ones) kept out of the fit."""


@dataclass
class Demonstrations:
    """Samples of a teacher's choices in the learner's terms."""

    features: np.ndarray
    """(S, A, K) the learner's unary features of each sample unit's actions."""
    masks: np.ndarray
    """(S, A) the unit's legal actions (in the learner's action set)."""
    actions: np.ndarray
    """(S,) the teacher's action, as the learner's action index."""
    matches: np.ndarray
    """(S,) the demonstration match each sample comes from."""
    grounded: np.ndarray
    """(C,) per constraint type: its instances whose units all have a recorded teacher action."""
    allowed: np.ndarray
    """(C,) of those, the instances that allowed the teacher's joint action."""
    dropped: int
    """Teacher actions the learner's action set cannot express."""

    def split(self, held_out: float = HELD_OUT) -> tuple[Demonstrations, Demonstrations]:
        """(fit, held out): the last `held_out` share of the matches held out."""
        count = int(self.matches.max()) + 1 if len(self.matches) else 0
        first_held = count - max(1, int(round(count * held_out))) if count > 1 else count
        keep = self.matches < first_held

        def part(rows: np.ndarray) -> Demonstrations:
            return Demonstrations(self.features[rows], self.masks[rows], self.actions[rows], self.matches[rows],
                                  self.grounded, self.allowed, self.dropped)

        return part(keep), part(~keep)


class Recorder(Team):
    """Plays as the teacher and records its choices in the terms of `learner`'s domain."""

    def __init__(self, teacher: Team, learner: LinearLearner) -> None:
        self.teacher = teacher
        self.learner = learner
        self.match = -1
        self.rows: list[tuple[np.ndarray, np.ndarray, int, int]] = []
        self.grounded: np.ndarray | None = None
        self.allowed: np.ndarray | None = None
        self.dropped = 0

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.teacher.reset(info, seed)
        config = self.learner.config
        self.domain = make_domain(info.game, info.config, config.constraints, config.aim_targets, config.tactics,
                                  config.dead_feature)
        self.units = len(info.units)
        self.match += 1
        if self.grounded is None:
            self.grounded = np.zeros(len(self.domain.constraint_names), dtype=np.int64)
            self.allowed = np.zeros(len(self.domain.constraint_names), dtype=np.int64)

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        actions = np.asarray(self.teacher.act(observation), dtype=np.int64)
        decision = self.domain.decide(observation)
        codes = decision.action_codes if decision.action_codes is not None else np.tile(
            np.arange(decision.mask.shape[1]), (len(decision.units), 1))
        chosen = np.full(len(decision.units), -1, dtype=np.int64)
        for k in range(len(decision.units)):
            if decision.alive is not None and not decision.alive[k]:
                continue
            matching = np.flatnonzero((codes[k] == actions[k]) & decision.mask[k])
            if not len(matching):
                self.dropped += 1
                continue
            chosen[k] = matching[0]
            if decision.mask[k].sum() >= 2:
                self.rows.append((decision.unary[k].astype(np.float32), decision.mask[k].copy(), int(chosen[k]),
                                  self.match))
        assert self.grounded is not None and self.allowed is not None
        for instance in decision.constraints:
            agents = [int(a) for a in instance.agents]
            if all(chosen[a] >= 0 for a in agents):
                self.grounded[instance.cc] += 1
                self.allowed[instance.cc] += bool(instance.allowed[tuple(int(chosen[a]) for a in agents)])
        return actions

    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        self.teacher.reward(team_reward, unit_rewards, done)

    def end(self, result: dict[str, Any]) -> None:
        self.teacher.end(result)

    def demonstrations(self) -> Demonstrations:
        """What was recorded so far."""
        if not self.rows:
            raise ValueError("the teacher made no choice the learner could record (no unit had two legal actions)")
        features, masks, actions, matches = zip(*self.rows)
        assert self.grounded is not None and self.allowed is not None
        return Demonstrations(np.stack(features), np.stack(masks), np.array(actions), np.array(matches),
                              self.grounded.copy(), self.allowed.copy(), self.dropped)


def scores(weights: np.ndarray, demos: Demonstrations) -> np.ndarray:
    """(S, A) each sample action's value under unary `weights`, -inf where illegal."""
    return np.where(demos.masks, demos.features @ weights.astype(np.float32), -np.inf)


def agreement(weights: np.ndarray, demos: Demonstrations) -> float:
    """The share of samples whose teacher action is the greedy one (a tie of t actions counts 1/t)."""
    if not len(demos.actions):
        return float("nan")
    values = scores(weights, demos)
    tied = values >= values.max(axis=1, keepdims=True) - 1e-9
    rows = np.arange(len(demos.actions))
    return float((tied[rows, demos.actions] / tied.sum(axis=1)).mean())


def fit_unary(demos: Demonstrations, epochs: int, rng: np.random.Generator) -> np.ndarray:
    """Averaged loss-augmented perceptron weights (see the module's docs), scaled to `MARGIN_SCALE`."""
    features = demos.features.astype(np.float64)
    count, actions, width = features.shape
    weights = np.zeros(width)
    summed = np.zeros(width)  # sum over steps of the update times its step index (averaging trick)
    step = 1
    penalty = np.ones(actions)
    for _ in range(epochs):
        for s in rng.permutation(count).tolist():
            teacher = int(demos.actions[s])
            values = np.where(demos.masks[s], features[s] @ weights + penalty, -np.inf)
            values[teacher] -= 1.0
            rival = int(values.argmax())
            if rival != teacher and values[rival] >= values[teacher]:
                update = features[s, teacher] - features[s, rival]
                weights += update
                summed += step * update
            step += 1
    averaged = weights - summed / step
    values = scores(averaged, demos)
    rows = np.arange(count)
    best_other = np.where(np.eye(actions, dtype=bool)[demos.actions], -np.inf, values).max(axis=1)
    margins = values[rows, demos.actions] - best_other
    winning = margins[np.isfinite(margins) & (margins > 0)]
    scale = MARGIN_SCALE / float(np.median(winning)) if len(winning) else 1.0
    return averaged * scale


def switch_biases(demos: Demonstrations, learner: LinearLearner) -> dict[int, bool]:
    """Per constraint type the learner may use: whether it starts switched on (see the module's docs)."""
    start = {}
    for c in learner.allowed_constraints():
        grounded = int(demos.grounded[c])
        start[c] = grounded == 0 or demos.allowed[c] / grounded >= learner.config.imitation_keep
    return start


def imitate(learner: LinearLearner, recorder: Recorder, epochs: int, seed: int) -> dict[str, Any]:
    """Fit `learner` (fresh) to the demonstrations `recorder` holds; returns the fit's figures."""
    if learner.kind not in ("cg", "unary", "cgrl") or not learner.config.relational:
        raise ValueError(f"imitation fits relational centralized learners (cg, unary, cgrl), not {learner.kind}")
    demos = recorder.demonstrations()
    fit, held = demos.split()
    weights = fit_unary(fit, epochs, np.random.default_rng(seed))
    learner.game = recorder.info.game
    learner.team_size = recorder.units
    learner.domain = recorder.domain
    learner.weights = learner._fresh_weights(recorder.units)
    learner.weights["unary"][...] = weights
    start = switch_biases(demos, learner)
    prior = abs(learner.config.switch_prior) or 0.5
    for c, on in start.items():
        if "top_local" in learner.weights:
            learner.weights["top_local"][c, learner.domain.local_top_names.index("bias")] = prior if on else -prior
        elif "top" in learner.weights:
            learner.weights["top"][c + 1, learner.domain.top_names.index("bias")] = prior if on else -prior
    names = learner.domain.constraint_names
    return {"samples": len(fit.actions), "held_out_samples": len(held.actions), "dropped": demos.dropped,
            "agreement_fit": round(agreement(weights, fit), 4), "agreement_held_out": round(agreement(weights, held), 4),
            "agreement_untrained": round(agreement(np.zeros_like(weights), held), 4),
            "switches_on": [names[c] for c, on in start.items() if on],
            "switches_off": [names[c] for c, on in start.items() if not on]}
