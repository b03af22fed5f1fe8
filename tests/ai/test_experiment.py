"""`arena experiment` end to end at the smoke budget: every learner x 5 seeds, curves, plot, summary."""

import csv
import json

import pytest

from arena.cli import main


@pytest.mark.slow
def test_a_smoke_experiment_writes_curves_plot_and_summary(tmp_path, capsys):
    out = tmp_path / "exp"
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--budget", "smoke", "--workers", "2"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert [row["learner"] for row in summary["learners"]] == ["independent", "cg", "unary", "cgrl"]
    for row in summary["learners"]:
        assert row["weights"] > 0 and row["seconds_per_episode"] > 0 and len(row["episodes"]) == 2
    with open(out / "curves.csv") as handle:
        assert len(list(csv.DictReader(handle))) == 4 * 5 * 2
    assert (out / "curve.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert "| cgrl |" in (out / "summary.md").read_text()
    # Finished runs are not run again.
    mtime = (out / "runs" / "cgrl" / "seed1" / "team.npz").stat().st_mtime_ns
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--budget", "smoke", "--json"]) == 0
    assert (out / "runs" / "cgrl" / "seed1" / "team.npz").stat().st_mtime_ns == mtime


def test_unknown_experiments_and_learners_are_one_line_errors(tmp_path, capsys):
    assert main(["experiment", "chess-1v1", "--out", str(tmp_path)]) == 2
    assert "unknown experiment" in capsys.readouterr().err
    assert main(["experiment", "soccer-4v4-random", "--out", str(tmp_path), "--learners", "dqn"]) == 2
    assert "unknown learner 'dqn'" in capsys.readouterr().err
