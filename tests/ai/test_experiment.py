"""`arena experiment`: the measurement (episode-0 start, gains over the start, paired differences,
claims), the seed sets, both sides, the step-size sweep, and the command end to end."""

import csv
import json
from dataclasses import replace

import numpy as np
import pytest

from ai.learners import experiment
from ai.learners.distributed import make_learner
from ai.learners.experiment import (
    BUDGETS,
    Budget,
    curve_measures,
    interval95,
    paired_difference,
    plan_experiment,
    run_experiment,
    verdict,
)
from ai.learners.train import TrainSetup, _match, run_seeds, side_overrides
from arena.cli import main
from arena.match import TimeBudget
from arena.matches import play_match


def test_the_paired_interval_of_a_known_example():
    # Differences 1..5: mean 3, sample sd sqrt(2.5), t(4) = 2.776 -> half-width 2.776 * 1.5811 / sqrt(5).
    a, b = np.array([3.0, 5.0, 4.0, 9.0, 7.0]), np.array([2.0, 3.0, 1.0, 5.0, 2.0])
    paired = paired_difference(a, b)
    assert paired["mean"] == 3.0
    assert paired["ci95"] == pytest.approx(2.776 * np.sqrt(2.5) / np.sqrt(5), abs=1e-4) == pytest.approx(1.9630, abs=1e-4)
    assert paired["low"] == pytest.approx(1.037, abs=1e-3) and paired["high"] == pytest.approx(4.963, abs=1e-3)
    # Pairing is what resolves it: the unpaired intervals of a and b overlap.
    assert a.mean() - interval95(a) < b.mean() + interval95(b)
    with pytest.raises(ValueError, match="same seeds"):
        paired_difference(a, b[:4])


def test_verdicts_come_from_the_interval():
    assert verdict({"mean": 1.0, "ci95": 0.5, "low": 0.5, "high": 1.5}) == "holds"
    assert verdict({"mean": -1.0, "ci95": 0.5, "low": -1.5, "high": -0.5}) == "does not hold"
    assert verdict({"mean": 0.2, "ci95": 0.5, "low": -0.3, "high": 0.7}) == "not resolved"


def test_gains_are_measured_from_each_seeds_own_start():
    episodes = np.array([0, 10, 20])
    values = np.array([[0.0, 1.0, 2.0], [4.0, 4.0, 1.0]])
    m = curve_measures(episodes, values)
    assert m["start"].tolist() == [0.0, 4.0] and m["final"].tolist() == [2.0, 1.0]
    assert m["area"].tolist() == [1.0, 3.25]  # trapezoids over the span, divided by it
    assert m["gain_final"].tolist() == [2.0, -3.0] and m["gain_area"].tolist() == [1.0, -0.75]


def test_the_report_budget_runs_at_least_ten_seeds_and_sweeps_step_sizes():
    for name in ("report", "full"):
        assert BUDGETS[name].seeds >= 10 and len(BUDGETS[name].sweep_factors) >= 3


def test_training_evaluation_selection_and_sweep_seeds_are_disjoint(tmp_path):
    plan = plan_experiment("rts-10v10-aggressive", tmp_path, budget="report", learners=("cg", "cgrl"))
    runs = plan.run_setups({})
    assert len(runs) == 20 and {s.seed for s in runs} == set(range(1, 11))
    for setup in runs:
        seeds = run_seeds(setup)
        assert len(seeds["evaluation"]) == len(seeds["selection"]) == 10 and len(seeds["training"]) == 320
        train, evaluation, selection = (set(seeds[k]) for k in ("training", "evaluation", "selection"))
        assert not train & evaluation and not train & selection and not evaluation & selection
    held_out = {s for setup in runs for k in ("evaluation", "selection") for s in run_seeds(setup)[k]}
    trained_on = {s for setup in runs for s in run_seeds(setup)["training"]}
    sweeps = [s for group in plan.sweep_setups().values() for s in group]
    assert len(sweeps) == 2 * (3 * 3) * 2  # learners x (step factors x (gamma, lambda) pairs) x seeds
    for setup in sweeps:
        seeds = run_seeds(setup)
        assert not seeds["evaluation"] and not seeds["selection"], "a sweep run must not play evaluation matches"
        assert set(seeds["training"]) <= trained_on and not set(seeds["training"]) & held_out
    # Learners share their seeds, so that they can be compared in pairs.
    by_seed = {}
    for setup in runs:
        by_seed.setdefault(setup.seed, []).append(run_seeds(setup)["evaluation"])
    assert all(a == b for a, b in by_seed.values())


def test_evaluation_plays_the_learner_on_both_sides_with_its_own_squad():
    setup = TrainSetup("rts", "10v13", "cgrl", "aggressive", episodes=1, seed=1, out="unused", max_ticks=30)
    assert side_overrides("rts", "10v13", 1)["squads"][1]["count"] == 10
    assert side_overrides("rts", "10v10", 1) == {} and side_overrides("soccer", "4v4", 1) == {}
    learner = make_learner("cgrl", seed=1)
    for side in (0, 1):
        result = _match(setup, learner, seed=5, side=side)
        assert learner.info.team == side and len(learner.info.units) == 10
        # The score is the learner's first: the same match from the opponent's seat says the reverse.
        teams = ["cgrl", "aggressive"] if side == 0 else ["aggressive", "cgrl"]
        direct = play_match("rts", teams, scenario="10v13", seed=5,
                            overrides={"max_ticks": 30, **side_overrides("rts", "10v13", side)},
                            budget=TimeBudget(enforce=False))
        assert result["score"] == (direct["score"] if side == 0 else direct["score"][::-1])


def test_a_curve_starts_at_episode_0_and_evaluates_both_sides(tmp_path):
    from ai.learners.train import train

    summary = train(TrainSetup("soccer", "4v4", "cgrl", "aggressive", episodes=2, seed=1, out=tmp_path,
                               eval_every=2, eval_matches=2, select_matches=2, max_ticks=30))
    first, last = summary["curve"]
    assert first["episode"] == 0 and last["episode"] == 2
    for row in summary["curve"]:
        assert row["score_diff_side0"] is not None and row["score_diff_side1"] is not None
        assert row["score_diff"] == pytest.approx((row["score_diff_side0"] + row["score_diff_side1"]) / 2)
        assert row["select_score_diff"] is not None
    assert summary["best_episode"] in (0, 2)
    # Nothing trained is overwritten without force.
    with pytest.raises(Exception, match="--force"):
        train(TrainSetup("soccer", "4v4", "cgrl", "aggressive", episodes=2, seed=1, out=tmp_path, max_ticks=30))


TINY = Budget(2, 1, 2, 20, 3, sweep_factors=(1.0, 2.0), sweep_seeds=1, sweep_share=0.5)


def test_an_experiment_sweeps_then_compares_learners_in_pairs(tmp_path, monkeypatch):
    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    out = tmp_path / "exp"
    summary = run_experiment("soccer-4v4-random", out, budget="tiny", workers=1, learners=("cg", "cgrl"))
    sweep = json.loads((out / "sweep.json").read_text())
    assert set(sweep) == {"cg", "cgrl"}
    for learner, row in sweep.items():
        assert [c["factor"] for c in row["candidates"]] == [1.0, 2.0] and row["chosen"] in (1.0, 2.0)
        chosen = next(c for c in row["candidates"] if c["factor"] == row["chosen"])
        for seed in (1, 2, 3):
            state = json.loads((out / "runs" / learner / f"seed{seed}" / "run.json").read_text())
            assert state["setup"]["learner_config"]["alpha"] == chosen["alpha"]
            assert state["curve"][0]["episode"] == 0
    rows = {row["learner"]: row for row in summary["learners"]}
    for row in rows.values():
        assert row["episodes"] == [0, 2]
        assert row["gain_final"]["mean"] == pytest.approx(row["final"]["mean"] - row["start"]["mean"], abs=1e-3)
    # The paired comparison is the mean of the per-seed differences (curves.csv holds every evaluation).
    with open(out / "curves.csv") as handle:
        final = {(r["learner"], r["seed"]): float(r["score_diff"]) for r in csv.DictReader(handle)
                 if float(r["episode"]) == 2}
    diffs = [final["cgrl", str(k)] - final["cg", str(k)] for k in (1, 2, 3)]
    (comparison,) = summary["comparisons"]
    assert (comparison["a"], comparison["b"]) == ("cg", "cgrl")
    assert -comparison["final"]["mean"] == pytest.approx(np.mean(diffs), abs=1e-3)
    claims = {row["claim"]: row for row in summary["claims"]}
    two_level = claims["the two-level system beats the single-level coordination-graph learner"]
    assert two_level["verdict"] in ("holds", "does not hold", "not resolved")
    assert "`cg` ends ahead of its own start" in claims
    text = (out / "summary.md").read_text()
    assert "| cgrl |" in text and "| cg − cgrl |" in text and "Step-size sweep" in text and "**" in text
    # Another budget in the same folder is refused; --force starts afresh.
    monkeypatch.setitem(experiment.BUDGETS, "tiny", replace(TINY, episodes=4))
    with pytest.raises(Exception, match="--force"):
        run_experiment("soccer-4v4-random", out, budget="tiny", workers=1, learners=("cg", "cgrl"))
    summary = run_experiment("soccer-4v4-random", out, budget="tiny", workers=1, learners=("cg", "cgrl"), force=True)
    assert summary["learners"][0]["episodes"] == [0, 4]


@pytest.mark.slow
def test_a_smoke_experiment_writes_curves_plot_and_summary(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--budget", "smoke", "--workers", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [row["learner"] for row in summary["learners"]] == ["independent", "cg", "unary", "cgrl"]
    for row in summary["learners"]:
        assert row["weights"] > 0 and row["seconds_per_episode"] > 0 and row["episodes"] == [0, 2, 4]
    with open(out / "curves.csv") as handle:
        assert len(list(csv.DictReader(handle))) == 4 * 3 * 3
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| cgrl |" in (out / "summary.md").read_text()
    assert len(summary["comparisons"]) == 6 and len(summary["sweep"]) == 4
    # Finished runs are not run again.
    mtime = (out / "runs" / "cgrl" / "seed1" / "team.npz").stat().st_mtime_ns
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--budget", "smoke", "--json"]) == 0
    assert (out / "runs" / "cgrl" / "seed1" / "team.npz").stat().st_mtime_ns == mtime


def test_the_sweep_tries_gamma_and_lambda_on_training_seeds_and_the_runs_use_its_choice(tmp_path, monkeypatch):
    budget = replace(TINY, sweep_factors=(1.0,), sweep_credit=((0.95, 0.0), (0.99, 0.8)))
    monkeypatch.setitem(experiment.BUDGETS, "tiny", budget)
    plan = plan_experiment("rts-10v10-aggressive", tmp_path, budget="tiny", learners=("cgrl", "distrel"))
    configs = {(learner, s.learner_config.gamma, s.learner_config.trace_lambda)
               for (learner, _), group in plan.sweep_setups().items() for s in group}
    # distrel has no traces: its only candidate is (0.95, 0), so it has nothing to sweep.
    assert configs == {("cgrl", 0.95, 0.0), ("cgrl", 0.99, 0.8)}
    user_set = plan_experiment("rts-10v10-aggressive", tmp_path, budget="tiny", learners=("cgrl",),
                               learner_settings={"trace_lambda": 0.5})
    assert user_set.sweep_setups() == {} and user_set.run_setups({})[0].learner_config.trace_lambda == 0.5
    out = tmp_path / "exp"
    summary = run_experiment("soccer-4v4-random", out, budget="tiny", workers=1, learners=("cg",))
    row = json.loads((out / "sweep.json").read_text())["cg"]
    assert [(c["gamma"], c["trace_lambda"]) for c in row["candidates"]] == [(0.95, 0.0), (0.99, 0.8)]
    best = max(row["candidates"], key=lambda c: c["train_score"]["mean"])
    assert (row["gamma"], row["trace_lambda"]) == (best["gamma"], best["trace_lambda"])
    for seed in (1, 2, 3):
        config = json.loads((out / "runs" / "cg" / f"seed{seed}" / "run.json").read_text())["setup"]["learner_config"]
        assert (config["gamma"], config["trace_lambda"]) == (row["gamma"], row["trace_lambda"])
    assert f"gamma {row['gamma']:g}, lambda {row['trace_lambda']:g}" in (out / "summary.md").read_text()
    assert summary["sweep"] == json.loads((out / "sweep.json").read_text())


def test_unknown_experiments_and_learners_are_one_line_errors(tmp_path, capsys):
    assert main(["experiment", "chess-1v1", "--out", str(tmp_path)]) == 2
    assert "unknown experiment" in capsys.readouterr().err
    assert main(["experiment", "soccer-4v4-random", "--out", str(tmp_path), "--learners", "dqn"]) == 2
    assert "unknown learner 'dqn'" in capsys.readouterr().err
    assert main(["experiment", "soccer-4v4-random", "--out", str(tmp_path), "--learners", "cg", "cg"]) == 2
    assert "named twice" in capsys.readouterr().err
    assert main(["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "random",
                 "--episodes", "1", "--out", str(tmp_path / "t"), "--set", "alpha=3"]) == 2
    assert "alpha" in capsys.readouterr().err


def test_an_experiment_can_set_the_constraint_library_and_aiming_for_every_learner(tmp_path, capsys):
    plan = plan_experiment("rts-10v10-aggressive", tmp_path, budget="smoke", learners=("unary", "cgrl"),
                           learner_settings={"constraints": "random", "aim_targets": 2})
    for setup in plan.run_setups({}) + [s for group in plan.sweep_setups().values() for s in group]:
        assert setup.learner_config.constraints == "random" and setup.learner_config.aim_targets == 2
        assert setup.learner_config.alpha_top == 0.02 or setup.learner_config.alpha_top == 0.04  # the setting's, swept
    with pytest.raises(Exception, match="aim_targets is for games whose units aim, not soccer"):
        plan_experiment("soccer-4v4-random", tmp_path, learner_settings={"aim_targets": 2})
    assert main(["experiment", "rts-10v10-aggressive", "--out", str(tmp_path), "--set", "constraints=none"]) == 2
    assert "constraints" in capsys.readouterr().err
    assert main(["experiment", "rts-10v10-aggressive", "--out", str(tmp_path), "--set", "alpah=0.1"]) == 2
    assert "alpah" in capsys.readouterr().err


def test_the_rts_settings_give_the_dead_marines_term_to_the_centralized_learners_only(tmp_path):
    plan = plan_experiment("rts-10v10-aggressive-distributed", tmp_path, budget="smoke")
    setups = plan.run_setups({}) + [s for group in plan.sweep_setups().values() for s in group]
    assert {s.learner for s in setups} == {"cgrl", "distcgrl", "distrel"}
    for setup in setups:
        assert setup.learner_config.dead_feature == (setup.learner == "cgrl"), setup.learner
        assert setup.learner_config.alpha_top in (0.02, 0.04)  # every learner's setting, swept
    for setup in plan_experiment("rts-10v13-super", tmp_path, budget="smoke").run_setups({}):
        assert setup.learner_config.dead_feature
    # The user's --set still wins over the setting's.
    plan = plan_experiment("rts-10v10-aggressive", tmp_path, budget="smoke", learner_settings={"dead_feature": False})
    assert not any(s.learner_config.dead_feature for s in plan.run_setups({}))


def test_arena_train_overwrites_a_run_only_with_force(tmp_path, capsys):
    args = ["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cg", "--opponent", "random", "--episodes", "1",
            "--eval-matches", "2", "--select-matches", "1", "--max-ticks", "20", "--out", str(tmp_path / "run"), "--json"]
    assert main(args) == 0
    first = json.loads(capsys.readouterr().out)
    assert [row["episode"] for row in first["curve"]] == [0, 1]
    assert main(args) == 2
    assert "--force" in capsys.readouterr().err
    assert main([*args, "--force"]) == 0
    again = json.loads(capsys.readouterr().out)
    # A fresh run, the same as the first (a run is a function of its seed), timings apart.
    measured = ("episode", "win_rate", "score_diff", "score_diff_side0", "score_diff_side1", "select_score_diff")
    assert [[row[k] for k in measured] for row in again["curve"]] == [[row[k] for k in measured] for row in first["curve"]]
