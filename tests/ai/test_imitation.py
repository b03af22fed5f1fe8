"""Learning from demonstrations: the RTS tactic features and the imitation fit of `arena train --imitate`."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.imitation import Demonstrations, Recorder, agreement, fit_unary, imitate
from ai.learners.linear import LinearLearner
from ai.learners.rts_domain import TACTIC_UNARY, RtsDomain
from ai.learners.train import TrainSetup, run_seeds, train
from ai.registry import make_team
from ai.rts.scripted import ScriptedTeam
from arena.games.base import ArenaError, ConfigError
from arena.match import Match, MatchSetup, TimeBudget

TACTICS = LearnerConfig(aim_targets=5, tactics=True)
CLOSE = {"squads": [{"count": 10, "spawn": [100, 110, 10, 20]}, {"count": 10, "spawn": [116, 110, 10, 20]}]}
"""Two squads a few cells apart: the fight starts at once, so short matches hold many choices."""


def _demonstrations(matches: int, seed: int = 0, max_ticks: int = 60) -> Recorder:
    recorder = Recorder(ScriptedTeam(), LinearLearner("cgrl", TACTICS))
    for k in range(matches):
        sides = [recorder, make_team("aggressive", "rts")]
        if k % 2:
            sides.reverse()
        setup = MatchSetup(game="rts", teams=("scripted", "aggressive")[:: 1 - 2 * (k % 2)], scenario="10v10",
                           seed=seed + k, overrides={**CLOSE, "max_ticks": max_ticks}, budget=TimeBudget(enforce=False))
        Match(setup, teams=sides).run()
    return recorder


class _Checking(ScriptedTeam):
    """`scripted`, comparing its fire with the fire-plan feature of the learner's domain every tick."""

    def reset(self, info, seed):
        super().reset(info, seed)
        self.domain = RtsDomain(aim=5, damage={"marine": 6}, tactics=True)
        self.aimed = self.marked = self.wrong = 0

    def act(self, observation):
        fired = np.asarray(super().act(observation))
        decision = self.domain.decide(observation)
        marked = decision.unary[:, :, self.domain.unary_names.index("plan_fire")] == 1.0
        assert marked.sum(axis=1).max() <= 1
        aiming = fired >= 9
        self.aimed += int(aiming.sum())
        self.marked += int((marked.any(axis=1) & aiming).sum())
        self.wrong += int((decision.action_codes[marked] != fired[marked.any(axis=1)]).sum())
        return fired


def test_the_fire_plan_feature_marks_the_aimed_hold_scripted_fires():
    team = _Checking()
    setup = MatchSetup(game="rts", teams=("scripted", "aggressive"), scenario="10v10", seed=3,
                       overrides={**CLOSE, "max_ticks": 60}, budget=TimeBudget(enforce=False))
    Match(setup, teams=[team, make_team("aggressive", "rts")]).run()
    assert team.aimed > 20 and team.wrong == 0
    assert team.marked > 0.9 * team.aimed  # the plan's target is one of the 5 nearest nearly always
    assert RtsDomain(aim=5, tactics=True).unary_names[-len(TACTIC_UNARY):] == TACTIC_UNARY


def test_the_tactic_features_need_aiming(tmp_path):
    with pytest.raises(ArenaError, match="aim_targets"):
        _setup(tmp_path, learner_config=LearnerConfig(tactics=True))
    with pytest.raises(ValueError, match="aiming"):
        RtsDomain(tactics=True)


def test_the_perceptron_fits_a_separable_teacher_exactly():
    rng = np.random.default_rng(0)
    features = rng.normal(size=(300, 6, 4))
    truth = np.array([1.0, -2.0, 0.5, 0.0])
    masks = np.ones((300, 6), dtype=bool)
    masks[::3, 5] = False
    actions = np.where(masks, features @ truth, -np.inf).argmax(axis=1)
    demos = Demonstrations(features, masks, actions, np.arange(300) // 30, np.zeros(1, int), np.zeros(1, int), 0)
    fit, held = demos.split()
    weights = fit_unary(fit, 10, np.random.default_rng(1))
    assert agreement(np.zeros(4), held) == pytest.approx(1 / 6, abs=0.05)  # all tied
    assert agreement(weights, held) > 0.95


def test_imitation_raises_agreement_with_scripted_on_held_out_states():
    recorder = _demonstrations(6)
    learner = LinearLearner("cgrl", TACTICS)
    figures = imitate(learner, recorder, epochs=3, seed=0)
    assert figures["held_out_samples"] > 200 and figures["dropped"] < 0.05 * figures["samples"]
    assert figures["agreement_untrained"] < 0.4
    assert figures["agreement_held_out"] > 0.85 > figures["agreement_untrained"] + 0.4
    # The learner's weights are the fit's.
    fit, held = recorder.demonstrations().split()
    assert agreement(learner.weights["unary"], held) == pytest.approx(figures["agreement_held_out"], abs=1e-3)
    # The switches start on for the constraints that let the teacher play, off for the others.
    demos, names = recorder.demonstrations(), list(learner.domain.constraint_names)
    kept = {name: demos.allowed[c] / max(1, demos.grounded[c]) for c, name in enumerate(names) if demos.grounded[c]}
    assert figures["switches_off"] and all(kept[name] < 0.95 for name in figures["switches_off"])
    assert all(kept.get(name, 1.0) >= 0.95 for name in figures["switches_on"])
    bias = learner.domain.top_names.index("bias")
    assert all((learner.weights["top"][names.index(name) + 1, bias] < 0) for name in figures["switches_off"])


def _setup(tmp_path, **changes):
    values = dict(game="rts", scenario="10v10", learner="cgrl", opponent="aggressive", episodes=2, seed=4,
                  out=tmp_path / "run", eval_matches=2, select_matches=0, max_ticks=60, learner_config=TACTICS,
                  imitate="scripted", imitate_episodes=3)
    values.update(changes)
    return TrainSetup(**values)


def test_arena_train_imitates_then_fine_tunes_and_keeps_the_fitted_start(tmp_path):
    setup = _setup(tmp_path)
    seeds = run_seeds(setup)
    assert not set(seeds["imitation"]) & set(seeds["training"] + seeds["evaluation"])
    summary = train(setup)
    assert summary["imitation"]["teacher"] == "scripted" and summary["imitation"]["episodes"] == 3
    assert summary["imitation"]["agreement_held_out"] > summary["imitation"]["agreement_untrained"]
    out = tmp_path / "run"
    start = LinearLearner.load(out / "imitated.npz")
    assert np.abs(start.weights["unary"]).sum() > 0 and start.meta["imitation"]["samples"] > 0
    state = json.loads((out / "run.json").read_text())
    assert state["imitation"] == summary["imitation"] and state["setup"]["imitate"] == "scripted"
    # Resuming does not fit again: the run continues from its checkpoint.
    again = train(_setup(tmp_path, episodes=3), resume=True)
    assert again["imitation"] == summary["imitation"] and len(again["curve"]) == len(summary["curve"]) + 1


def test_imitation_alone_is_a_run_of_zero_episodes(tmp_path):
    summary = train(_setup(tmp_path, episodes=0))
    assert [row["episode"] for row in summary["curve"]] == [0]
    team = LinearLearner.load(tmp_path / "run" / "team.npz")
    assert np.array_equal(team.weights["unary"], LinearLearner.load(tmp_path / "run" / "imitated.npz").weights["unary"])


@pytest.mark.parametrize("changes, message", [
    ({"imitate_episodes": 1}, "imitate-episodes must be >= 2"),
    ({"imitate": "nobody"}, "imitation teacher 'nobody'"),
    ({"learner": "distrel"}, "not distrel"),
    ({"imitate": None}, "needs --imitate"),
    ({"imitate": None, "imitate_episodes": 0, "episodes": 0}, "episodes must be >= 1"),
])
def test_bad_imitation_input_is_one_line(tmp_path, changes, message):
    with pytest.raises(ArenaError, match=message) as caught:
        _setup(tmp_path, **changes)
    assert "\n" not in str(caught.value)


def test_the_cli_imitates(tmp_path, capsys):
    from arena.cli import main

    code = main(["train", "--game", "rts", "--scenario", "10v10", "--learner", "cgrl", "--opponent", "aggressive",
                 "--imitate", "scripted", "--imitate-episodes", "2", "--episodes", "0", "--eval-matches", "2",
                 "--select-matches", "0", "--max-ticks", "40", "--out", str(tmp_path / "cli"), "--set",
                 "aim_targets=5", "--set", "tactics=true"])
    assert code == 0
    assert "imitation of scripted (2 matches" in capsys.readouterr().out
    assert (tmp_path / "cli" / "imitated.npz").exists()


def _search_setup(tmp_path, name, episodes, **changes):
    config = LearnerConfig(aim_targets=5, tactics=True, fine_tune="search", search_matches=1, search_sigma=3.0)
    return _setup(tmp_path, out=tmp_path / name, episodes=episodes, learner_config=config, eval_every=2,
                  max_ticks=200, **changes)


def _results(curve):
    return [{k: v for k, v in row.items() if k not in ("seconds_per_episode", "ticks_per_second")} for row in curve]


@pytest.mark.slow
def test_search_fine_tuning_is_paired_deterministic_and_resumes_exactly(tmp_path):
    whole = train(_search_setup(tmp_path, "whole", 4))
    assert whole["search"]["rounds"] == 2 and [row["episode"] for row in whole["curve"]] == [0, 2, 4]
    rows = list(csv.DictReader(open(tmp_path / "whole" / "episodes.csv")))
    assert [int(r["episode"]) for r in rows] == list(range(1, 5))
    # Incumbent and candidate of a round meet the same opponents (and seeds, by construction).
    assert [r["opponent"] for r in rows[0::2]] == [r["opponent"] for r in rows[1::2]]
    start = LinearLearner.load(tmp_path / "whole" / "imitated.npz").weights["unary"]
    final = LinearLearner.load(tmp_path / "whole" / "team.npz").weights["unary"]
    assert np.array_equal(start, final) == (whole["search"]["accepted"] == 0)
    train(_search_setup(tmp_path, "killed", 2))
    resumed = train(_search_setup(tmp_path, "killed", 4), resume=True)
    assert resumed["search"] == whole["search"] and _results(resumed["curve"]) == _results(whole["curve"])
    assert np.array_equal(LinearLearner.load(tmp_path / "killed" / "team.npz").weights["unary"], final)


def test_search_needs_whole_rounds_and_a_centralized_learner(tmp_path):
    with pytest.raises(ArenaError, match="multiple of 2 x search_matches = 2, got 3"):
        _search_setup(tmp_path, "x", 3)
    with pytest.raises(ConfigError, match="fine_tune"):
        LearnerConfig(fine_tune="evolve")
