"""The centralized linear learners, each a `Team`: independent SARSA, the coordination-graph
learner, the two-level learner with unary constraints only, and CGRL.

Bottom level: ``Q(s, a) = sum_i w_u . phi_u(s, i, a_i) + sum_(i,j) in E(s) w_p . phi_p(s, i, j, a_i, a_j)``
(relational: one weight per feature shared by all agents and edges; or one vector per agent and
per agent pair).  The joint action maximises Q subject to the legal masks and the active
coordination constraints (exact variable elimination or anytime max-plus); exploration draws a
joint action uniformly from those that satisfy the active constraints.

Top level (the two-level learners): one switch per coordination-constraint type the learner may
use; ``Q_T(s, b) = w_0 . psi(s) + sum_c (b_c - pi_c) w_c . psi(s)``, where pi_c is the probability
that the policy turns switch c on.  Centring keeps the state's value in w_0: with plain b_c, a
switch that is nearly always on is indistinguishable from the bias, so it shares every state's
value and a losing team switches off its best constraints.  w_c . psi(s) is then the advantage of
switch c being on, greedy per switch (a switch whose value is exactly 0, untrained, is on:
constraints start as guidance and the learner learns which to drop), and with probability
epsilon_top one switch, chosen at random, flipped to explore.  A choice lasts `top_period` ticks, a
semi-MDP step (the thesis's preliminaries cover SMDPs): ``delta_T = R + gamma^k Q_T(s', b') -
Q_T(s, b)`` with R the discounted reward of those k ticks.  Both levels learn by linear
SARSA(lambda) with normalised steps ``w += alpha * delta * e / (|phi|^2 + 1)``, phi the gradient
of the step being learned and e its eligibility trace over the level's weights:
``e <- gamma * lambda * e + phi`` per tick at the bottom level, ``e <- gamma^k * lambda * e + phi``
per top-level choice of k ticks (`trace_lambda`; `traces = "replacing"` instead sets the trace of
every weight whose feature is non-zero in the step to phi).  Traces start at zero every episode.
With lambda 0 (the default) the trace is phi: one-step SARSA, exactly the rule before traces.

Rewards (`reward`).  ``team``: one TD error from the team reward.  ``local``: each unit's own
reward (the game's ``local_rewards``: in the RTS the damage the marine dealt minus the damage it
took, plus its share of the team's win bonus; in soccer every player gets the team's reward)
drives a TD error per unit at the bottom level: unit i's share of the joint value is
``Q_i = q_i(a_i) + 1/2 sum_(edges e at i) q_e`` (so that sum_i Q_i = Q), and
``delta_i = r_i + gamma Q_i(s', a') - Q_i(s, a)``; a unit term learns from its own unit's error,
an edge from the mean of its two units' errors (Kok and Vlassis's agent-based update), with the
team update's normaliser, and with a trace per unit when lambda > 0.  `independent` gives each
agent its own reward in its own SARSA.  The top level (`unary`, `cgrl`) keeps the team reward: its
switches are the team's choice.
"""

from __future__ import annotations

import importlib
import math

import json
from pathlib import Path
from typing import Any

import numpy as np

from ai.learners import selection
from ai.learners.config import LearnerConfig
from ai.learners.domain import Decision, RandomConstraints, game_actions, joint_features
from ai.team import MatchInfo, Team

FORMAT = "arena-linear-learner/1"


def narrows(current: np.ndarray, allowed: np.ndarray, min_choices: int) -> np.ndarray | None:
    """`current & allowed` if that leaves the agent at least `min_choices` actions (or all it has,
    if it has fewer), else None: the unary constraint does not apply."""
    narrowed = current & allowed
    return narrowed if narrowed.sum() >= min(min_choices, int(current.sum())) and narrowed.any() else None


def problem_from(mask: np.ndarray, q_unary: np.ndarray, edges: np.ndarray, q_pair: np.ndarray,
                 active: list, min_choices: int = 1) -> selection.CoordinationProblem:
    """The constrained coordination problem of one state: payoffs, legal masks and active CCs.

    Unary constraints apply in the order of their constraint index, each only if it leaves the
    agent `min_choices` actions (see `narrows`): two switched-on constraints that contradict each
    other for one agent (wait vs advance) then cost that agent the later one, not the whole team
    all its guidance; with `min_choices=2` (the `narrowing` library) no unary constraint, alone or
    with others, decides a unit's action."""
    masks = np.array(mask, dtype=bool)
    pair_constraints: dict[tuple[int, int], np.ndarray] = {}
    group_constraints: dict[tuple[int, ...], np.ndarray] = {}
    for cc in sorted(active, key=lambda c: c.cc):
        if cc.kind == "unary":
            narrowed = narrows(masks[cc.agents[0]], cc.allowed, min_choices)
            if narrowed is not None:
                masks[cc.agents[0]] = narrowed
            continue
        key = tuple(int(a) for a in cc.agents)
        table = pair_constraints if len(key) == 2 else group_constraints
        previous = table.get(key)  # type: ignore[arg-type]
        table[key] = cc.allowed if previous is None else previous & cc.allowed  # type: ignore[index]
    payoffs = {(int(i), int(j)): q_pair[e] for e, (i, j) in enumerate(edges.tolist())}
    return selection.CoordinationProblem(n_actions=[mask.shape[1]] * mask.shape[0], unary=list(q_unary),
                                         edges=payoffs, pair_constraints=pair_constraints,
                                         group_constraints=group_constraints, masks=list(masks))


LEARNING_DOMAINS = {"rts": "ai.learners.rts_domain:RtsDomain", "soccer": "ai.learners.soccer_domain:SoccerDomain"}
"""Each game's learning domain (its features and constraints), as module:class, imported on use."""


def domain_class(game: str) -> Any:
    """The class of a game's learning domain (its feature and constraint names)."""
    if game not in LEARNING_DOMAINS:
        raise ValueError(f"no learning domain for {game}")
    module, name = LEARNING_DOMAINS[game].split(":")
    return getattr(importlib.import_module(module), name)


def make_domain(game: str, config: Any, constraints: str = "narrowing", aim: int = 0, tactics: bool = False,
                dead: bool = False) -> Any:
    """The learning domain of a game (features and constraints), with a constraint library (see
    `ai.learners.config.CONSTRAINT_LIBRARIES`) and, in the RTS, `aim` aimed holds per marine, the
    tactic features (`tactics`) and the dead marines' term (`dead`)."""
    library = "narrowing" if constraints == "random" else constraints
    extra: dict[str, bool] = {"tactics": True} if tactics else {}
    if dead:
        if not getattr(domain_class(game), "units_die", False):
            raise ValueError(f"dead_feature is for games whose units die, not {game}")
        extra["dead"] = True
    built = domain_class(game).for_config(config, constraints=library, aim=aim, **extra)
    return RandomConstraints(built) if constraints == "random" else built


class LinearLearner(Team):
    """One of the four centralized learners, chosen by `kind` (see `ai.learners.config.LEARNERS`)."""

    learns = True

    def __init__(self, kind: str = "cgrl", config: LearnerConfig | None = None, seed: int = 0):
        self.kind = kind
        self.config = config or LearnerConfig()
        self.training = False
        self.episode = 0
        self.weights: dict[str, np.ndarray] | None = None
        self.game = ""
        self.team_size = 0
        self._rng = np.random.default_rng(seed)
        self._pending: dict[str, Any] | None = None
        self._reward = 0.0
        self.messages = 0

    # -- set-up ----------------------------------------------------------------------------------
    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.domain = make_domain(info.game, info.config, self.config.constraints, self.config.aim_targets,
                                  self.config.tactics, self.config.dead_feature)
        if self.weights is None:
            self.game = info.game
            self.team_size = len(info.units)
            self.weights = self._fresh_weights(len(info.units))
        elif info.game != self.game or len(info.units) != self.team_size:
            raise ValueError(f"these weights were learned for {self.game} with {self.team_size} units, "
                             f"not {info.game} with {len(info.units)}")
        self._rng = np.random.default_rng(seed)
        self._start_episode(len(info.units))

    def _start_episode(self, units: int) -> None:
        """Forget the last episode's pending step, rewards and eligibility traces."""
        self._pending = None
        self._reward = 0.0
        self._unit_reward = np.zeros(units)
        self._top: dict[str, Any] | None = None
        # Eligibility traces (None: zero) of the bottom level's and of the top level's weights.
        self._traces: dict[str, np.ndarray] | None = None
        self._top_traces: dict[str, np.ndarray] | None = None
        self._top_decay = 0.0

    def _fresh_weights(self, n: int) -> dict[str, np.ndarray]:
        d = self.domain
        ku, kp, kt, kc = len(d.unary_names), len(d.pair_names), len(d.top_names), len(d.constraint_names)
        if self.kind == "independent" or not self.config.relational:
            weights = {"unary": np.zeros((n, ku)), "pair": np.zeros((n, n, kp))}
        else:
            weights = {"unary": np.zeros(ku), "pair": np.zeros(kp)}
        if self.kind in ("unary", "cgrl") and self.per_agent_top:
            # The team's value in "top", each constraint type's advantage from an agent's local features.
            weights["top"] = np.zeros((1, kt))
            weights["top_local"] = np.zeros((kc, len(d.local_top_names)))
            weights["top_local"][:, d.local_top_names.index("bias")] = self.config.switch_prior
        elif self.kind in ("unary", "cgrl"):
            weights["top"] = np.zeros((kc + 1, kt))
            weights["top"][1:, d.top_names.index("bias")] = self.config.switch_prior
        return weights

    @property
    def per_agent_top(self) -> bool:
        """Whether the top level chooses constraints per agent (`top_scope = "agent"`)."""
        return self.config.top_scope == "agent"

    def allowed_constraints(self) -> list[int]:
        """The constraint types this learner may switch on."""
        kinds = getattr(self, "domain", None) or domain_class(self.game)(constraints=self.config.constraints)
        if self.kind == "cgrl":
            return list(range(len(kinds.constraint_kinds)))
        if self.kind == "unary":
            return [c for c, kind in enumerate(kinds.constraint_kinds) if kind == "unary"]
        return []

    def weight_count(self) -> int:
        """The learned weights: the top level's rows of constraints this learner never switches on
        (`unary` has no pair constraints) stay at their prior and are not counted."""
        if not self.weights:
            return 0
        count = sum(w.size for name, w in self.weights.items() if name not in ("top", "top_local"))
        allowed = len(self.allowed_constraints())
        if "top_local" in self.weights:
            count += self.weights["top"].size + allowed * self.weights["top_local"].shape[-1]
        elif "top" in self.weights:
            count += (1 + allowed) * self.weights["top"].shape[-1]
        return int(count)

    # -- values ----------------------------------------------------------------------------------
    def _unary_values(self, decision: Decision) -> np.ndarray:
        w = self.weights["unary"]
        return decision.unary @ w if w.ndim == 1 else np.einsum("nak,nk->na", decision.unary, w)

    def _pair_values(self, decision: Decision) -> np.ndarray:
        w = self.weights["pair"]
        if w.ndim == 1:
            return decision.pair @ w
        per_edge = w[decision.edges[:, 0], decision.edges[:, 1]]  # (E, Kp)
        return np.einsum("eabk,ek->eab", decision.pair, per_edge)

    def _q(self, decision: Decision, joint: np.ndarray) -> float:
        unary, pair = joint_features(decision, joint)
        w = self.weights
        value = float((unary @ w["unary"]).sum()) if w["unary"].ndim == 1 else float((unary * w["unary"]).sum())
        if self.kind != "independent" and len(pair):
            if w["pair"].ndim == 1:
                value += float((pair @ w["pair"]).sum())
            else:
                value += float((pair * w["pair"][decision.edges[:, 0], decision.edges[:, 1]]).sum())
        return value

    # -- choosing --------------------------------------------------------------------------------
    def act(self, observation: dict[str, Any]) -> np.ndarray:
        decision = self.domain.decide(observation)
        epsilon = self.config.epsilon_at(self.episode) if self.training else 0.0
        if self.kind == "independent":
            joint = self._independent(decision, epsilon)
        else:
            switches = self._top_level(decision) if self.kind in ("unary", "cgrl") else None
            joint, _ = self._choose_joint(decision, switches, epsilon)
        if self.training:
            self._learn(decision, joint, terminal=False)
        return game_actions(decision, joint)

    def _top_level(self, decision: Decision) -> dict[int, bool] | np.ndarray:
        """The constraint switches in force: kept for `top_period` ticks, then chosen again."""
        if self._top is None or self._top["age"] >= self.config.top_period:
            switches, centred = self._choose_switches(decision)
            if self.training:
                self._learn_top(decision, centred, terminal=False)
            self._top = {"decision": decision, "switches": switches, "centred": centred, "age": 0, "reward": 0.0,
                         "discount": 1.0}
        self._top["age"] += 1
        return self._top["switches"]

    def _independent(self, decision: Decision, epsilon: float) -> np.ndarray:
        values = np.where(decision.mask, self._unary_values(decision), -np.inf)
        joint = np.empty(len(values), dtype=np.int64)
        for i, row in enumerate(values):
            legal = np.flatnonzero(decision.mask[i])
            if self._rng.random() < epsilon:
                joint[i] = self._rng.choice(legal)
            else:
                best = np.flatnonzero(row == row.max())
                joint[i] = best[0] if len(best) == 1 else self._rng.choice(best)
        return joint

    def _choose_switches(self, decision: Decision) -> tuple[Any, Any]:
        """The switches, and each switch's centred indicator: on (1) or off (0) minus the
        probability that the policy turns it on."""
        if self.per_agent_top:
            return self._choose_agent_switches(decision)
        top = self.weights["top"]
        greedy = {c: float(top[c + 1] @ decision.top) >= 0 for c in self.allowed_constraints()}
        switches = dict(greedy)
        flip = self.config.epsilon_top / max(1, len(greedy)) if self.training else 0.0
        if switches and self.training and self._rng.random() < self.config.epsilon_top:
            # Explore one switch at a time: flipping each independently would, with many
            # constraints, disturb most choices and train the bottom level under random guidance.
            flipped = list(switches)[int(self._rng.integers(len(switches)))]
            switches[flipped] = not switches[flipped]
        centred = {c: float(on) - ((1.0 - flip) if greedy[c] else flip) for c, on in switches.items()}
        return switches, centred

    def _choose_agent_switches(self, decision: Decision) -> tuple[np.ndarray, np.ndarray]:
        """Per agent: (N, C) switches and centred indicators, a switch greedy from the agent's local
        features; exploring, one (living agent, constraint type), chosen at random, flipped."""
        local = decision.local_top
        assert self.weights is not None
        if local is None:
            raise ValueError(f"the {self.game} domain has no local features for a per-agent top level")
        allowed = np.zeros(len(self.domain.constraint_names), dtype=bool)
        allowed[self.allowed_constraints()] = True
        alive = np.ones(len(local), dtype=bool) if decision.alive is None else np.asarray(decision.alive, dtype=bool)
        greedy = (local @ self.weights["top_local"].T >= 0) & allowed[None, :] & alive[:, None]
        switches = greedy.copy()
        choices = np.argwhere(alive[:, None] & allowed[None, :])
        flip = self.config.epsilon_top / max(1, len(choices)) if self.training else 0.0
        if len(choices) and self.training and self._rng.random() < self.config.epsilon_top:
            agent, cc = choices[int(self._rng.integers(len(choices)))]
            switches[agent, cc] = not switches[agent, cc]
        on = np.where(greedy, 1.0 - flip, flip)
        centred = (switches - on) * (allowed[None, :] & alive[:, None])
        return switches, centred

    @staticmethod
    def _switched_on(instance: Any, switches: dict[int, bool] | np.ndarray | None) -> bool:
        """Whether a constraint instance is in force: its type's switch (per team), or every one of
        its agents' switches of its type (per agent)."""
        if switches is None:
            return False
        if isinstance(switches, np.ndarray):
            return all(switches[int(a), instance.cc] for a in instance.agents)
        return bool(switches.get(instance.cc))

    def _choose_joint(self, decision: Decision, switches: dict[int, bool] | np.ndarray | None,
                      epsilon: float) -> tuple[np.ndarray, list]:
        """The joint action, and the constraint instances it was chosen under: all those switched
        on, or, when they cannot hold together, the unary ones alone, or none."""
        q_unary = self._unary_values(decision)
        q_pair = self._pair_values(decision) if len(decision.edges) else np.zeros((0,) + decision.pair.shape[1:3])
        active = [c for c in decision.constraints if self._switched_on(c, switches)]
        for applied in (active, [c for c in active if c.kind == "unary"], []):
            problem = problem_from(decision.mask, q_unary, decision.edges, q_pair, applied, self.domain.min_choices)
            joint = self._select(problem, epsilon, len(decision.units))
            if joint is not None:
                return np.asarray(joint, dtype=np.int64), applied
        return np.zeros(len(decision.units), dtype=np.int64), []

    def _select(self, problem: Any, epsilon: float, agents: int) -> np.ndarray | None:
        if epsilon and self._rng.random() < epsilon:
            return selection.sample_feasible(problem, self._rng)
        method = self.config.selection
        if method == "exact" or (method == "auto" and agents <= 5):
            joint, _ = selection.solve_exact(problem, rng=self._rng)  # random tie-breaks: no bias to action 0
            return joint
        joint, _ = selection.solve_maxplus(problem, self._rng, iterations=self.config.maxplus_iterations)
        return joint

    # -- learning --------------------------------------------------------------------------------
    @property
    def local_reward(self) -> bool:
        """Whether the bottom level learns per-unit TD errors from local rewards (`reward = "local"`)."""
        return self.config.reward == "local"

    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        if not self.training:
            return
        self._reward += team_reward
        if self.local_reward:
            self._unit_reward += np.asarray(unit_rewards, dtype=np.float64)
        if self._top is not None:
            self._top["reward"] += self._top["discount"] * team_reward
            self._top["discount"] *= self.config.gamma
        if done:
            self._learn(None, None, terminal=True)
            if self._top is not None:
                self._learn_top(None, None, terminal=True)
                self._top = None

    def _trace_step(self, traces: dict[str, np.ndarray] | None, gradient: dict[str, np.ndarray],
                    decay: float) -> dict[str, np.ndarray]:
        """The eligibility traces after one step: decayed by `decay` (gamma * lambda, or gamma^k *
        lambda for a top-level choice), plus the step's gradient (accumulating), or with the
        gradient in place of the trace of every weight it touches (replacing).  With `decay` 0
        (lambda 0) the trace is the gradient: one-step SARSA."""
        if traces is None or decay == 0.0:
            return {key: g.copy() for key, g in gradient.items()}
        if self.config.traces == "replacing":
            return {key: np.where(g != 0, g, traces[key] * decay) for key, g in gradient.items()}
        return {key: traces[key] * decay + g for key, g in gradient.items()}

    @staticmethod
    def _traced_norm(norm: float, traces: dict[str, np.ndarray], decay: float) -> float:
        """A step's normaliser with eligibility traces: the normalised-LMS ``|phi|^2 + 1`` of one-step
        SARSA (`norm`), raised with traces to at least ``|e| |phi| + 1``.  The step moves the weights
        along the trace e, so a state's value moves by ``step * e . psi``: with this normaliser by at
        most alpha |delta| for features psi as large as the step's own, however long the trace.
        With ``|phi|^2 + 1`` alone (or ``e . phi + 1``, which bounds only the step's own state),
        SARSA(lambda) diverged (gamma 0.99, lambda 0.8: weights past 1e30 within 100 soccer episodes)."""
        if decay == 0.0:
            return norm
        trace_square = sum(float((trace * trace).sum()) for trace in traces.values())
        return max(norm, math.sqrt(trace_square * (norm - 1.0)) + 1.0)

    def _learn_top(self, decision: Decision | None, centred: Any, terminal: bool) -> None:
        """SMDP SARSA(lambda) for the previous top-level choice, now that the next (or the end) is known."""
        previous = self._top
        if previous is None:
            return
        next_value = 0.0 if terminal else self._top_value(decision, centred)
        delta = previous["reward"] + previous["discount"] * next_value - self._top_value(previous["decision"], previous["centred"])
        self._update_top(previous["decision"], previous["centred"], delta)
        # The next choice's trace decays over this choice's k ticks.
        self._top_decay = 0.0 if terminal else previous["discount"] * self.config.trace_lambda
        if terminal:
            self._top_traces = None

    def _learn(self, decision: Decision | None, joint: np.ndarray | None, terminal: bool) -> None:
        """SARSA(lambda) for the previous step, now that the next action (or the end) is known."""
        previous = self._pending
        reward, self._reward = self._reward, 0.0
        unit_reward, self._unit_reward = self._unit_reward, np.zeros_like(self._unit_reward)
        gamma = self.config.gamma
        if previous is not None:
            if self.kind == "independent":
                nxt = None if terminal else self._unary_values(decision)[np.arange(len(joint)), joint]
                self._update_independent(previous, unit_reward if self.local_reward else reward, nxt, gamma)
            elif self.local_reward:
                next_q = 0.0 if terminal else self._unit_q(self._unit_gradients(decision, joint))
                self._update_bottom_by_unit(previous["decision"], previous["joint"], unit_reward, next_q)
            else:
                next_q = 0.0 if terminal else self._q(decision, joint)
                delta = reward + gamma * next_q - self._q(previous["decision"], previous["joint"])
                self._update_bottom(previous["decision"], previous["joint"], delta)
        self._pending = None if terminal else {"decision": decision, "joint": joint}
        if terminal:
            self._traces = None

    def _bottom_gradient(self, decision: Decision, joint: np.ndarray) -> tuple[dict[str, np.ndarray], float]:
        """The gradient of Q(s, a) in the weights (arrays of the weights' shapes), and the step's
        normaliser |phi|^2 + 1."""
        unary, pair = joint_features(decision, joint)
        w = self.weights
        if w["unary"].ndim == 1:
            phi_u, phi_p = unary.sum(axis=0), pair.sum(axis=0) if len(pair) else np.zeros_like(w["pair"])
            return {"unary": phi_u, "pair": phi_p}, float(phi_u @ phi_u + phi_p @ phi_p + 1.0)
        per_edge = np.zeros_like(w["pair"])
        if len(pair):
            np.add.at(per_edge, (decision.edges[:, 0], decision.edges[:, 1]), pair)
        return {"unary": unary.copy(), "pair": per_edge}, float((unary * unary).sum() + (pair * pair).sum()) + 1.0

    def _update_bottom(self, decision: Decision, joint: np.ndarray, delta: float) -> None:
        gradient, norm = self._bottom_gradient(decision, joint)
        decay = self.config.gamma * self.config.trace_lambda
        self._traces = self._trace_step(self._traces, gradient, decay)
        step = self.config.alpha * delta / self._traced_norm(norm, self._traces, decay)
        for key, trace in self._traces.items():
            self.weights[key] += step * trace

    def _update_bottom_by_unit(self, decision: Decision, joint: np.ndarray, rewards: np.ndarray,
                               next_q: float | np.ndarray) -> None:
        """The local-reward update: unit i's TD error ``r_i + gamma Q_i' - Q_i`` on its share of Q."""
        gradients = self._unit_gradients(decision, joint)
        deltas = rewards + self.config.gamma * next_q - self._unit_q(gradients)
        _, norm = self._bottom_gradient(decision, joint)
        decay = self.config.gamma * self.config.trace_lambda
        self._traces = self._trace_step(self._traces, gradients, decay)
        # Q's own trace is the units' traces summed.
        summed = {key: trace.sum(axis=0) for key, trace in self._traces.items()}
        step = self.config.alpha / self._traced_norm(norm, summed, decay)
        for key, trace in self._traces.items():
            self.weights[key] += step * np.tensordot(deltas, trace, axes=1)

    def _unit_gradients(self, decision: Decision, joint: np.ndarray) -> dict[str, np.ndarray]:
        """Per unit i, the gradient of its share of Q, ``Q_i = q_i(a_i) + 1/2 sum_(edges e at i) q_e``
        (so that sum_i Q_i = Q): arrays of shape (N,) + each weight's shape."""
        unary, pair = joint_features(decision, joint)
        w = self.weights
        n = len(joint)
        agents = np.arange(n)
        by_unit_unary = np.zeros((n,) + w["unary"].shape)
        by_unit_pair = np.zeros((n,) + w["pair"].shape)
        i, j = decision.edges[:, 0], decision.edges[:, 1]
        if w["unary"].ndim == 1:
            by_unit_unary[:] = unary
            if len(pair):
                np.add.at(by_unit_pair, i, 0.5 * pair)
                np.add.at(by_unit_pair, j, 0.5 * pair)
        else:
            by_unit_unary[agents, agents] = unary
            if len(pair):
                np.add.at(by_unit_pair, (i, i, j), 0.5 * pair)
                np.add.at(by_unit_pair, (j, i, j), 0.5 * pair)
        return {"unary": by_unit_unary, "pair": by_unit_pair}

    def _unit_q(self, gradients: dict[str, np.ndarray]) -> np.ndarray:
        """Each unit's share Q_i of the joint action's value, from `_unit_gradients` (Q is linear)."""
        n = len(gradients["unary"])
        return sum(g.reshape(n, -1) @ self.weights[key].ravel() for key, g in gradients.items())  # type: ignore[return-value]

    def _update_independent(self, previous: dict[str, Any], reward: float | np.ndarray,
                            next_values: np.ndarray | None, gamma: float) -> None:
        """Each agent's own SARSA(lambda): `reward` is the team's (a float) or each unit's (an array)."""
        decision, joint = previous["decision"], previous["joint"]
        phi = decision.unary[np.arange(len(joint)), joint]          # (N, Ku)
        q = (phi * self.weights["unary"]).sum(axis=1)
        target = reward + (0.0 if next_values is None else gamma * next_values)
        decay = gamma * self.config.trace_lambda
        self._traces = self._trace_step(self._traces, {"unary": phi}, decay)
        norms = (phi * phi).sum(axis=1) + 1.0
        if decay != 0.0:  # `_traced_norm`, agent by agent
            norms = np.maximum(norms, np.sqrt((self._traces["unary"] ** 2).sum(axis=1) * (norms - 1.0)) + 1.0)
        step = self.config.alpha * (target - q) / norms
        self.weights["unary"] += step[:, None] * self._traces["unary"]

    def _top_value(self, decision: Decision, centred: Any) -> float:
        assert self.weights is not None
        top = self.weights["top"]
        if isinstance(centred, np.ndarray):  # per agent
            advantages = decision.local_top @ self.weights["top_local"].T          # (N, C)
            return float(top[0] @ decision.top + (centred * advantages).sum())
        return float(top[0] @ decision.top + sum(x * (top[c + 1] @ decision.top) for c, x in centred.items()))

    def _update_top(self, decision: Decision, centred: Any, delta: float) -> None:
        assert self.weights is not None
        if isinstance(centred, np.ndarray):  # per agent: the gradient of each type sums over the agents
            gradient = {"top": decision.top[None, :], "top_local": centred.T @ decision.local_top}  # (1, Kt), (C, Kl)
            norm = float(decision.top @ decision.top) + float((gradient["top_local"] * gradient["top_local"]).sum()) + 1.0
        else:
            scale = np.array([1.0] + list(centred.values()))
            rows = [0] + [c + 1 for c in centred]
            gradient = {"top": np.zeros_like(self.weights["top"])}
            gradient["top"][rows] = scale[:, None] * decision.top[None, :]
            norm = float(scale @ scale) * float(decision.top @ decision.top) + 1.0
        self._top_traces = self._trace_step(self._top_traces, gradient, self._top_decay)
        step = self.config.alpha_top * delta / self._traced_norm(norm, self._top_traces, self._top_decay)
        for key, trace in self._top_traces.items():
            self.weights[key] += step * trace

    def end(self, result: dict[str, Any]) -> None:
        self._pending = None
        self._top = None
        self._traces = self._top_traces = None

    # -- files -----------------------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """Write the learned team (weights and what they mean) atomically to an .npz file."""
        from dataclasses import asdict

        path = Path(path)
        meta = {"format": FORMAT, "kind": self.kind, "game": self.game, "team_size": self.team_size,
                "config": asdict(self.config), "episode": self.episode, "weight_count": self.weight_count(),
                "features": self._feature_names(), **(extra or {})}
        tmp = path.with_name(path.name + ".tmp")
        with open(tmp, "wb") as handle:
            np.savez(handle, meta=np.array(json.dumps(meta)), **{f"w_{k}": v for k, v in self.weights.items()})
        tmp.replace(path)

    def _feature_names(self) -> dict[str, list[str]]:
        """What the weights mean: the domain's names, or, for a loaded learner that has played no
        match yet (a run resumed with no episode left), those of the file it came from."""
        domain = getattr(self, "domain", None)
        if domain is None:
            return dict(self.meta["features"])
        return {"unary": list(domain.unary_names), "pair": list(domain.pair_names), "top": list(domain.top_names),
                "constraints": list(domain.constraint_names)}

    @classmethod
    def load(cls, path: str | Path) -> "LinearLearner":
        """A learner from a saved team file (greedy, not training)."""
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"]))
                weights = {k[2:]: data[k].copy() for k in data.files if k.startswith("w_")}
        except (OSError, ValueError, KeyError) as exc:
            raise ValueError(f"cannot read team file {path}: {exc}") from None
        if meta.get("format") != FORMAT:
            raise ValueError(f"{path} is not an Arena learner file")
        # A file from before the constraint libraries and aiming was trained with v1, without aiming.
        learner = cls(meta["kind"], LearnerConfig(**{"constraints": "v1", "aim_targets": 0, **meta["config"]}))
        learner.weights = weights
        learner.game = meta["game"]
        learner.team_size = meta["team_size"]
        learner.episode = meta["episode"]
        learner.meta = meta
        return learner
