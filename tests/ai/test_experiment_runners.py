"""Where an experiment's training runs go (`run_experiment(runner=...)`, `arena experiment --runner`):
the runner is chosen and checked, and a run that fails twice stops the experiment with a one-line
error naming it, on the serial runner and on the local pool (Ray: tests/ai/test_experiment_ray.py)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import experiment_faults
import pytest

from ai.learners import experiment
from ai.learners.experiment import Budget, TrainJob, _run_all, plan_experiment, run_experiment
from arena.cli import main
from arena.games.base import ArenaError
from arena.tournament import PoolRunner, SerialRunner

TINY = Budget(2, 1, 2, 20, 2, sweep_factors=(1.0,))


def _jobs(out: Path, kind: type[TrainJob] = TrainJob) -> list[TrainJob]:
    plan = plan_experiment("soccer-4v4-random", out, "tiny", ("cgrl",))
    return [kind(setup) for setup in plan.run_setups({})]


def test_a_run_that_raises_twice_stops_the_experiment_naming_the_run(tmp_path, monkeypatch):
    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    (job,) = _jobs(tmp_path)[:1]
    broken = TrainJob(replace(job.setup, opponent="no_such_team"))
    with pytest.raises(ArenaError, match=r"^training run cgrl seed 1 \(.*seed1\) failed 2 times: SpecError: unknown team "
                                         r"'no_such_team'.*run the experiment again to resume\)$"):
        _run_all([broken], SerialRunner(), None, "run")


@pytest.mark.slow  # starts a worker process per crash
def test_a_run_whose_pool_worker_keeps_dying_stops_the_experiment(tmp_path, monkeypatch):
    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    runner = PoolRunner(workers=2)
    try:
        with pytest.raises(ArenaError, match=r"training run cgrl seed 1 .* failed 2 times: worker process exited with status 13"):
            _run_all(_jobs(tmp_path, experiment_faults.AlwaysCrashJob)[:1], runner, None, "run")
    finally:
        runner.close()


def test_a_pool_worker_that_dies_once_is_replaced_and_the_run_finishes(tmp_path, monkeypatch):
    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    (job,) = _jobs(tmp_path)[:1]
    crashing = experiment_faults.CrashOnceJob(job.setup, marker=str(tmp_path / "crashed"))
    lines: list[str] = []
    with PoolRunner(workers=1) as runner:
        _run_all([crashing], runner, lines.append, "run")
    assert (tmp_path / "crashed").exists() and lines == ["run: cgrl seed 1 done (cgrl)"]
    assert (Path(job.setup.out) / "team.npz").exists()


def test_the_runner_is_checked(tmp_path, capsys):
    with pytest.raises(ArenaError, match="unknown runner 'slurm'"):
        run_experiment("soccer-4v4-random", tmp_path, budget="smoke", runner="slurm")
    with pytest.raises(ArenaError, match="an address is for the ray runner"):
        run_experiment("soccer-4v4-random", tmp_path, budget="smoke", runner="pool", address="localhost:6379")
    with pytest.raises(SystemExit):
        main(["experiment", "soccer-4v4-random", "--out", str(tmp_path), "--runner", "mpi"])
    assert "invalid choice: 'mpi'" in capsys.readouterr().err
    assert main(["experiment", "soccer-4v4-random", "--out", str(tmp_path), "--workers", "0", "--runner", "pool"]) == 2
    assert "workers must be >= 1" in capsys.readouterr().err
