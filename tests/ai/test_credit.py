"""Multi-step credit and local rewards of the centralized learners (issue 16): SARSA(lambda) with
accumulating or replacing traces, per-unit TD errors from local rewards, and their errors."""

from typing import Any

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.distributed import DistributedLearner
from ai.learners.domain import Decision, joint_features
from ai.learners.linear import LinearLearner
from ai.registry import make_team
from arena.games.base import ConfigError
from arena.games.config import config_from_data
from arena.match import Match, MatchSetup, TimeBudget


class OneStepReference(LinearLearner):
    """The one-step SARSA rule as it was before traces and local rewards (a transcription)."""

    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        if not self.training:
            return
        self._reward += team_reward
        if self._top is not None:
            self._top["reward"] += self._top["discount"] * team_reward
            self._top["discount"] *= self.config.gamma
        if done:
            self._learn(None, None, terminal=True)
            if self._top is not None:
                self._learn_top(None, None, terminal=True)
                self._top = None

    def _learn_top(self, decision: Any, centred: Any, terminal: bool) -> None:
        previous = self._top
        if previous is None:
            return
        next_value = 0.0 if terminal else self._top_value(decision, centred)
        delta = previous["reward"] + previous["discount"] * next_value - self._top_value(previous["decision"], previous["centred"])
        self._update_top(previous["decision"], previous["centred"], delta)

    def _learn(self, decision: Any, joint: Any, terminal: bool) -> None:
        previous = self._pending
        reward, self._reward = self._reward, 0.0
        gamma = self.config.gamma
        if previous is not None:
            if self.kind == "independent":
                nxt = None if terminal else self._unary_values(decision)[np.arange(len(joint)), joint]
                decision_, joint_ = previous["decision"], previous["joint"]
                phi = decision_.unary[np.arange(len(joint_)), joint_]
                q = (phi * self.weights["unary"]).sum(axis=1)
                target = reward + (0.0 if nxt is None else gamma * nxt)
                step = self.config.alpha * (target - q) / ((phi * phi).sum(axis=1) + 1.0)
                self.weights["unary"] += step[:, None] * phi
            else:
                next_q = 0.0 if terminal else self._q(decision, joint)
                delta = reward + gamma * next_q - self._q(previous["decision"], previous["joint"])
                self._update_bottom(previous["decision"], previous["joint"], delta)
        self._pending = None if terminal else {"decision": decision, "joint": joint}

    def _update_bottom(self, decision: Decision, joint: np.ndarray, delta: float) -> None:
        unary, pair = joint_features(decision, joint)
        w = self.weights
        if w["unary"].ndim == 1:
            phi_u, phi_p = unary.sum(axis=0), pair.sum(axis=0) if len(pair) else np.zeros_like(w["pair"])
            step = self.config.alpha * delta / (phi_u @ phi_u + phi_p @ phi_p + 1.0)
            w["unary"] += step * phi_u
            w["pair"] += step * phi_p
        else:
            norm = float((unary * unary).sum() + (pair * pair).sum()) + 1.0
            step = self.config.alpha * delta / norm
            w["unary"] += step * unary
            if len(pair):
                np.add.at(w["pair"], (decision.edges[:, 0], decision.edges[:, 1]), step * pair)

    def _update_top(self, decision: Decision, centred: Any, delta: float) -> None:
        if isinstance(centred, np.ndarray):
            gradient = centred.T @ decision.local_top
            norm = float(decision.top @ decision.top) + float((gradient * gradient).sum()) + 1.0
            step = self.config.alpha_top * delta / norm
            self.weights["top"][0] += step * decision.top
            self.weights["top_local"] += step * gradient
            return
        scale = np.array([1.0] + list(centred.values()))
        rows = [0] + [c + 1 for c in centred]
        step = self.config.alpha_top * delta / (float(scale @ scale) * float(decision.top @ decision.top) + 1.0)
        self.weights["top"][rows] += step * scale[:, None] * decision.top[None, :]


def _trained(cls: type, game: str, kind: str, settings: dict[str, Any]) -> LinearLearner:
    learner = cls(kind, LearnerConfig(**settings), seed=3)
    learner.training = True
    for episode in range(2):
        setup = MatchSetup(game=game, teams=(kind, "aggressive"), scenario="10v10" if game == "rts" else "4v4",
                           seed=episode, overrides={"max_ticks": 150}, budget=TimeBudget(enforce=False))
        Match(setup, teams=[learner, make_team("aggressive", game)]).run()
        learner.episode += 1
    return learner


@pytest.mark.parametrize("game, kind, settings", [
    ("rts", "cgrl", {}), ("rts", "cgrl", {"top_scope": "agent"}), ("rts", "independent", {}),
    ("soccer", "cg", {"relational": False}), ("soccer", "unary", {"traces": "replacing"})])
def test_lambda_zero_is_the_one_step_rule(game, kind, settings):
    new = _trained(LinearLearner, game, kind, {"trace_lambda": 0.0, **settings})
    old = _trained(OneStepReference, game, kind, settings)
    assert any(np.abs(w).sum() > 0 for w in old.weights.values())
    for key, weights in old.weights.items():
        if key == "top" and "top_local" not in old.weights:
            # The team-scope top level multiplies step, scale and features in another order: a rounding apart.
            np.testing.assert_allclose(new.weights[key], weights, rtol=1e-12, atol=1e-15)
        else:
            np.testing.assert_array_equal(new.weights[key], weights, err_msg=key)


def _decision(features: list[list[int]], k: int = 3) -> Decision:
    """N agents with one action each, agent i's action having the features `features[i]`."""
    n = len(features)
    unary = np.zeros((n, 1, k))
    for i, active in enumerate(features):
        unary[i, 0, active] = 1.0
    return Decision(units=np.arange(n), mask=np.ones((n, 1), dtype=bool), unary=unary,
                    edges=np.zeros((0, 2), dtype=np.int64), pair=np.zeros((0, 1, 1, 1)))


def _learner(kind: str, n: int, k: int = 3, **settings: Any) -> LinearLearner:
    learner = LinearLearner(kind, LearnerConfig(alpha=0.5, gamma=0.9, **settings))
    learner.training = True
    learner.weights = ({"unary": np.zeros((n, k)), "pair": np.zeros((n, n, 1))} if kind == "independent"
                       else {"unary": np.zeros(k), "pair": np.zeros(1)})
    learner._start_episode(n)
    return learner


def _episode(learner: LinearLearner, steps: list[Decision], team_rewards: list[float],
             unit_rewards: list[list[float]] | None = None) -> None:
    for t, decision in enumerate(steps):
        learner._learn(decision, np.zeros(len(decision.units), dtype=np.int64), terminal=False)
        local = np.array(unit_rewards[t] if unit_rewards else [team_rewards[t]] * len(decision.units))
        learner.reward(team_rewards[t], local, done=t == len(steps) - 1)


def test_traces_carry_a_late_reward_back_to_early_steps():
    # Three steps, each with its own feature, and a reward only after the last one.
    steps = [_decision([[0]]), _decision([[1]]), _decision([[2]])]
    one_step, traced = _learner("cg", 1), _learner("cg", 1, trace_lambda=0.8)
    for learner in (one_step, traced):
        _episode(learner, steps, [0.0, 0.0, 1.0])
    assert one_step.weights["unary"][:2].tolist() == [0.0, 0.0] and one_step.weights["unary"][2] > 0
    # The last step's update goes along a longer trace, so its normaliser is larger (`_traced_norm`).
    assert 0 < traced.weights["unary"][2] < one_step.weights["unary"][2]
    assert traced.weights["unary"][1] > traced.weights["unary"][0] > 0, "the credit decays with distance"


def test_accumulating_traces_credit_a_repeated_feature_more_than_replacing_ones():
    steps = [_decision([[0]]), _decision([[0]]), _decision([[1]])]
    accumulating = _learner("cg", 1, trace_lambda=0.8)
    replacing = _learner("cg", 1, trace_lambda=0.8, traces="replacing")
    for learner in (accumulating, replacing):
        _episode(learner, steps, [0.0, 0.0, 1.0])
    # Relative to the last step's own credit (each normaliser grows with its trace, `_traced_norm`).
    a, r = accumulating.weights["unary"], replacing.weights["unary"]
    assert a[0] / a[1] > r[0] / r[1] > 0


def test_the_top_level_trace_carries_a_reward_back_over_earlier_choices():
    def top_weights(trace_lambda: float) -> np.ndarray:
        learner = _trained(LinearLearner, "rts", "cgrl", {"trace_lambda": trace_lambda, "epsilon_top": 0.0})
        return learner.weights["top"]
    assert not np.allclose(top_weights(0.8), top_weights(0.0))


@pytest.mark.parametrize("kind", ["cg", "independent"])
def test_a_local_reward_credits_the_unit_that_earned_it(kind):
    # Two units, each action with its own feature; the team gets 1, all of it earned by unit 0.
    steps = [_decision([[0], [1]])]
    team, local = _learner(kind, 2), _learner(kind, 2, reward="local")
    _episode(team, steps, [1.0], [[1.0, 0.0]])
    _episode(local, steps, [1.0], [[1.0, 0.0]])
    if kind == "independent":  # one weight vector per agent
        assert team.weights["unary"][0, 0] > 0 and team.weights["unary"][1, 1] > 0
        assert local.weights["unary"][0, 0] > 0 and local.weights["unary"][1, 1] == 0
    else:
        assert team.weights["unary"][0] == team.weights["unary"][1] > 0
        assert local.weights["unary"][0] > 0 and local.weights["unary"][1] == 0


def test_a_local_pair_term_learns_from_the_mean_of_its_two_units_td_errors():
    decision = _decision([[0], [1]])
    decision.edges = np.array([[0, 1]])
    decision.pair = np.ones((1, 1, 1, 1))
    learner = _learner("cg", 2, reward="local")
    _episode(learner, [decision], [2.0], [[2.0, 0.0]])
    # Unit 0's error is 2, unit 1's 0: the unit terms move 2 : 0, the shared edge by their mean, 1.
    w = learner.weights
    assert w["unary"][1] == 0 and w["pair"][0] == pytest.approx(w["unary"][0] / 2)


@pytest.mark.parametrize("kind, settings", [("cgrl", {"reward": "local", "trace_lambda": 0.7}),
                                            ("unary", {"reward": "local", "top_scope": "agent"}),
                                            ("cg", {"reward": "local", "relational": False, "trace_lambda": 0.5}),
                                            ("independent", {"reward": "local", "trace_lambda": 0.9, "traces": "replacing"})])
def test_every_centralized_learner_trains_with_traces_and_local_rewards(kind, settings):
    learner = _trained(LinearLearner, "rts", kind, settings)
    assert all(np.isfinite(w).all() for w in learner.weights.values())
    assert np.abs(learner.weights["unary"]).sum() > 0


@pytest.mark.parametrize("data, message", [({"trace_lambda": 1.5}, "trace_lambda"), ({"trace_lambda": -0.1}, "trace_lambda"),
                                           ({"reward": "global"}, "reward: must be team or local"),
                                           ({"traces": "dutch"}, "traces: must be accumulating or replacing")])
def test_bad_credit_settings_are_one_line(data, message):
    with pytest.raises(ConfigError, match=message) as error:
        config_from_data(LearnerConfig, data)
    assert "\n" not in str(error.value)


def test_the_distributed_learners_refuse_traces_in_one_line():
    with pytest.raises(ConfigError, match="trace_lambda: is for the centralized learners") as error:
        DistributedLearner("distrel", LearnerConfig(trace_lambda=0.5))
    assert "\n" not in str(error.value)


def test_arena_train_takes_traces_and_local_rewards_and_refuses_bad_ones(tmp_path, capsys):
    from arena.cli import main

    args = ["train", "--game", "rts", "--scenario", "10v10", "--learner", "cgrl", "--opponent", "aggressive",
            "--episodes", "1", "--eval-matches", "1", "--max-ticks", "40"]
    assert main(args + ["--out", str(tmp_path / "t"), "--set", "trace_lambda=0.8", "--set", "reward=local"]) == 0
    team = LinearLearner.load(tmp_path / "t" / "team.npz")
    assert (team.config.trace_lambda, team.config.reward) == (0.8, "local")
    capsys.readouterr()
    assert main(args + ["--out", str(tmp_path / "u"), "--set", "reward=global"]) == 2
    error = capsys.readouterr().err.strip()
    assert "reward: must be team or local" in error and "\n" not in error


def test_long_accumulating_traces_do_not_make_the_weights_diverge(tmp_path):
    # gamma 0.99 and lambda 0.8 (a candidate of the experiments' sweep): with the one-step
    # normaliser alone, cgrl's soccer weights passed 1e30 within these 100 episodes.
    from arena.cli import main
    from ai.learners.distributed import load_learner

    out = tmp_path / "run"
    assert main(["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "random",
                 "--episodes", "100", "--envs", "16", "--eval-every", "100", "--eval-matches", "2", "--select-matches",
                 "0", "--max-ticks", "200", "--seed", "1", "--out", str(out), "--set", "alpha=0.03", "--set",
                 "alpha_top=0.03", "--set", "gamma=0.99", "--set", "trace_lambda=0.8"]) == 0
    weights = load_learner(out / "team.npz").weights
    assert max(float(np.abs(w).max()) for w in weights.values()) < 100.0
