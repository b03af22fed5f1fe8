"""Fitting and scoring: scikit-learn against the numpy run time, the metrics, `arena winprob fit|eval`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from arena.cli import main
from arena.winprob import evaluate, load
from arena.winprob.data import EVAL_FRACTIONS, FIT_FRACTIONS, iter_samples, replay_files


def test_numpy_model_agrees_with_scikit_learn(recorded, sklearn_needed):
    from arena.winprob.fit import fit_calibrated, training_rows

    matches = list(iter_samples(replay_files([recorded["rts_10v10"]]), FIT_FRACTIONS))
    for baseline in (False, True):
        x, y, weight, groups = training_rows(matches, baseline)
        fitted = fit_calibrated(x, y, weight, groups)
        assert fitted.classifier is not None
        # The fitted states, and states the fit never saw (shifted and scaled beyond its range).
        rng = np.random.default_rng(3)
        probes = np.vstack([x, x * rng.uniform(-2, 3, size=x.shape) + rng.normal(size=x.shape)])
        ours = fitted.numpy.probability(probes)
        theirs = fitted.sklearn_probability(probes)
        assert np.abs(ours - theirs).max() < 1e-9
        assert 0.0 < ours.std()  # not a constant model: the test compares something


def test_numpy_trees_agree_with_scikit_learn(recorded, sklearn_needed):
    """Boosted trees exported to numpy give scikit-learn's probability, on the soccer's features
    and team prior of recorded matches and on a larger synthetic fit that grows deep trees."""
    from arena.winprob.fit import fit_calibrated, held_out_priors, training_rows

    matches = list(iter_samples(replay_files([recorded["soccer_4v4"]]), FIT_FRACTIONS))
    priors = held_out_priors(matches)
    assert len(set(priors)) > 1, "the recorded pairings are rated apart"
    rng = np.random.default_rng(7)
    synthetic = rng.normal(size=(3000, 5))
    chance = 1 / (1 + np.exp(-(synthetic[:, 0] * synthetic[:, 1] + np.sin(3 * synthetic[:, 2]))))
    cases = [training_rows(matches, baseline=False, priors=priors, time_index=1),
             (synthetic, (rng.uniform(size=3000) < chance).astype(np.int64), np.ones(3000), np.arange(3000) // 20)]
    for x, y, weight, groups in cases:
        fitted = fit_calibrated(x, y, weight, groups, kind="boosted")
        assert fitted.classifier is not None
        probes = np.vstack([x, x * rng.uniform(-2, 3, size=x.shape) + rng.normal(size=x.shape)])
        ours = fitted.numpy.probability(probes)
        assert np.abs(ours - fitted.sklearn_probability(probes)).max() < 1e-9
        # One state at a time (the run time's path) walks the same trees as the matrix path.
        assert all(float(fitted.numpy.probability(row)) == ours[i] for i, row in enumerate(probes[:50]))
    # (Ten short matches are too few for the trees' 200-state leaves; the synthetic fit is not.)
    assert 0.0 < ours.std(), "not a constant model: the test compares something"
    assert fitted.numpy.depth >= 4, "the synthetic fit grows deep trees"


def test_a_scenario_whose_matches_all_end_alike_gets_its_rate(sklearn_needed):
    from arena.winprob.fit import fit_calibrated

    x = np.random.default_rng(0).normal(size=(30, 3))
    fitted = fit_calibrated(x, np.zeros(30, dtype=np.int64), np.ones(30), np.arange(30) // 3)
    assert np.allclose(fitted.numpy.probability(x), 1 / 32)


def test_metrics_match_scikit_learn_and_hand_figures(sklearn_needed):
    from sklearn.metrics import log_loss, roc_auc_score  # type: ignore[import-untyped]

    rng = np.random.default_rng(5)
    y = rng.integers(0, 2, size=500).astype(float)
    p = np.clip(0.3 * y + rng.uniform(0, 0.7, size=500), 0.01, 0.99)
    p[:50] = np.round(p[:50], 1)  # ties
    assert evaluate.roc_auc(p, y) == pytest.approx(roc_auc_score(y, p))
    assert evaluate.log_loss(p, y) == pytest.approx(log_loss(y, p))
    assert evaluate.brier(np.array([0.2, 0.8, 0.5]), np.array([0.0, 1.0, 0.5])) == pytest.approx(0.08 / 3)
    # Two bins: [0.1, 0.1] with labels [0, 1] (gap 0.4) and [0.9] with label 1 (gap 0.1).
    assert evaluate.ece(np.array([0.1, 0.1, 0.9]), np.array([0.0, 1.0, 1.0])) == pytest.approx((2 * 0.4 + 0.1) / 3)
    assert evaluate.roc_auc(np.array([0.3, 0.6, 0.5]), np.array([0.0, 1.0, 0.5])) == 1.0  # the draw is left out
    assert evaluate.roc_auc(np.array([0.3, 0.6]), np.array([1.0, 1.0])) is None


def test_fit_and_eval_from_the_command_line(recorded, tmp_path, capsys, sklearn_needed):
    out = tmp_path / "model.npz"
    assert main(["winprob", "fit", str(recorded["rts_10v10"]), str(recorded["rts_10v13"]), "--out", str(out), "--json"]) == 0
    fit = json.loads(capsys.readouterr().out)
    assert fit["out"] == str(out) and set(fit["scenarios"]) == {"10v10", "10v13"}
    assert fit["scenarios"]["10v10"]["matches"] == 12 and fit["scenarios"]["10v13"]["matches"] == 8

    png = tmp_path / "diagram.png"
    assert main(["winprob", "eval", str(out), str(recorded["rts_10v10"]), str(recorded["rts_10v13"]),
                 "--png", str(png), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert report["matches"] == 20 and report["samples"] == 20 * len(EVAL_FRACTIONS)
    assert set(report["scenarios"]) == {"10v10", "10v13"}
    for key in ("model", "baseline"):
        scores = report[key]
        assert 0 <= scores["brier"] <= 1 and 0 <= scores["ece"] <= 1 and scores["log_loss"] > 0
    assert set(report["targets"]) == {"ece", "brier_ratio", "auc_25"}
    # The report's figures are the metrics of the model's own predictions on the replays' states.
    model = load(out)
    matches = list(iter_samples(replay_files([recorded["rts_10v10"], recorded["rts_10v13"]]), EVAL_FRACTIONS))
    p = np.concatenate([model.scenarios[m.scenario].model.probability(m.features) for m in matches])
    y = np.concatenate([np.full(len(m.ticks), m.label) for m in matches])
    assert report["model"]["brier"] == pytest.approx(evaluate.brier(p, y), abs=1e-5)
    # Fitted and scored on the same matches, the model must beat the alive-count baseline.
    assert report["model"]["brier"] < report["baseline"]["brier"]

    assert main(["winprob", "eval", str(out), str(recorded["rts_10v10"]), "--png", str(png)]) == 0
    text = capsys.readouterr().out
    assert "baseline" in text and "auc@25%" in text and "target ece" in text


def test_fit_refuses_mixed_games_and_unknown_scenarios(recorded, tmp_path, capsys, sklearn_needed):
    out = tmp_path / "m.npz"
    assert main(["winprob", "fit", str(recorded["rts_10v10"]), str(recorded["soccer_4v4"]), "--out", str(out)]) == 2
    assert "several games" in capsys.readouterr().err
    assert main(["winprob", "fit", str(recorded["rts_10v10"]), "--scenario", "10v13", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no replays of scenario '10v13'" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_soccer_fits_and_scores(recorded, tmp_path, capsys, sklearn_needed):
    out = tmp_path / "soccer.npz"
    assert main(["winprob", "fit", str(recorded["soccer_4v4"]), "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["winprob", "eval", str(out), str(recorded["soccer_4v4"]), "--png", str(tmp_path / "s.png"), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["game"] == "soccer" and report["matches"] == 10


def test_info(fitted, capsys):
    assert main(["winprob", "info", str(fitted)]) == 0
    assert "10v10: fitted on 12 matches" in capsys.readouterr().out


def test_eval_needs_no_scikit_learn(fitted, recorded, tmp_path):
    """Scoring is plain numpy: run it in a fresh interpreter where scikit-learn cannot be imported."""
    import subprocess
    import sys

    code = (
        "import sys; sys.modules['sklearn'] = None\n"
        "from arena.cli import main\n"
        f"rc = main(['winprob', 'eval', {str(fitted)!r}, {str(recorded['rts_10v10'])!r}, '--png', {str(tmp_path / 'x.png')!r}])\n"
        "assert rc == 0, rc\n"
        "from arena import winprob\n"
        "from arena.games import get_game\n"
        "game = get_game('rts'); config = game.make_config('10v10')\n"
        "p = winprob.shipped('rts').predictor('10v10', config)(game.initial_state(config, 1))\n"
        "assert 0 < p < 1\n"
        "assert not any(name.startswith('sklearn') and sys.modules[name] is not None for name in sys.modules)\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=False, cwd=Path(__file__).parents[2])
    assert run.returncode == 0, run.stderr
