"""`arena experiment --runner ray` on a local two-CPU Ray cluster (the optional ``ray`` extra;
required when CI=true): the same curves and weights as the serial run, a crashed run retried from
its folder, and a run that keeps crashing stopping the experiment with an error that names it."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from arena.testing.skips import require_modules

require_modules("ray", extra="ray", module=True)

import experiment_faults  # noqa: E402
from ai.learners import experiment  # noqa: E402
from ai.learners.experiment import Budget, TrainJob, _run_all, run_experiment  # noqa: E402
from arena.games.base import ArenaError  # noqa: E402

pytestmark = pytest.mark.slow  # starting Ray takes a few seconds

TINY = Budget(2, 1, 2, 20, 2, sweep_factors=(1.0, 2.0), sweep_seeds=1, sweep_share=0.5)
TIMING = {"seconds_per_episode", "ticks_per_second"}
"""The only columns of a curve that depend on the machine, not on the run."""


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="error")
    # The crashing jobs live in a test module, which Ray's workers cannot import by name.
    ray.cloudpickle.register_pickle_by_value(experiment_faults)
    yield ray
    ray.cloudpickle.unregister_pickle_by_value(experiment_faults)
    ray.shutdown()


def _curves(out: Path) -> list[dict[str, str]]:
    with open(out / "curves.csv") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)]


def _weights(out: Path) -> dict[str, np.ndarray]:
    arrays = {}
    for path in sorted(out.glob("runs/*/seed*/team.npz")):
        with np.load(path) as data:
            arrays |= {f"{path.parent.relative_to(out)}/{key}": data[key] for key in data.files if key != "meta"}
    return arrays


def test_an_experiment_on_ray_gives_the_serial_runs_curves_and_weights(ray_local, tmp_path, monkeypatch):
    from arena.tournament import RayRunner

    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    learners = ("cg", "cgrl")
    serial = run_experiment("soccer-4v4-random", tmp_path / "serial", budget="tiny", runner="serial", learners=learners)
    runner = RayRunner()
    assert runner.workers == 2
    on_ray = run_experiment("soccer-4v4-random", tmp_path / "ray", budget="tiny", runner=runner, learners=learners)
    runner.close()
    assert ray_local.is_initialized()  # started by the fixture: the runner leaves it running
    assert on_ray["sweep"] == serial["sweep"]
    assert _curves(tmp_path / "ray") == _curves(tmp_path / "serial") and len(_curves(tmp_path / "ray")) == 2 * 2 * 2
    ray_weights, serial_weights = _weights(tmp_path / "ray"), _weights(tmp_path / "serial")
    assert ray_weights.keys() == serial_weights.keys() and len(ray_weights) > 0
    for key, value in serial_weights.items():
        assert np.array_equal(ray_weights[key], value), key


def _jobs(tmp_path: Path, kind: type[TrainJob], **fields: Any) -> list[TrainJob]:
    plan = experiment.plan_experiment("soccer-4v4-random", tmp_path, "tiny", ("cgrl",))
    return [kind(setup, **fields) for setup in plan.run_setups({})]


def test_a_crashed_ray_worker_is_retried_and_its_run_finishes_as_if_it_had_not(ray_local, tmp_path, monkeypatch):
    from arena.tournament import RayRunner, SerialRunner

    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    crashing = _jobs(tmp_path / "ray", experiment_faults.CrashOnceJob, marker=str(tmp_path / "crashed"))[:1]
    lines: list[str] = []
    _run_all(crashing, RayRunner(), lines.append, "run")  # os._exit in this process would end the tests
    assert (tmp_path / "crashed").exists() and lines == ["run: cgrl seed 1 done (cgrl)"]
    _run_all(_jobs(tmp_path / "serial", TrainJob)[:1], SerialRunner(), None, "run")
    ray_run = json.loads((tmp_path / "ray" / "runs" / "cgrl" / "seed1" / "run.json").read_text())
    serial_run = json.loads((tmp_path / "serial" / "runs" / "cgrl" / "seed1" / "run.json").read_text())
    strip = [{k: v for k, v in row.items() if k not in TIMING} for row in ray_run["curve"]]
    assert strip == [{k: v for k, v in row.items() if k not in TIMING} for row in serial_run["curve"]]


def test_a_run_whose_worker_keeps_dying_stops_the_experiment_with_an_error_naming_it(ray_local, tmp_path, monkeypatch):
    from arena.tournament import RayRunner

    monkeypatch.setitem(experiment.BUDGETS, "tiny", TINY)
    with pytest.raises(ArenaError, match=r"^training run cgrl seed 1 \(.*seed1\) failed 2 times: ray: WorkerCrashedError") as error:
        _run_all(_jobs(tmp_path, experiment_faults.AlwaysCrashJob)[:1], RayRunner(), None, "run")
    assert "run the experiment again to resume" in str(error.value) and "\n" not in str(error.value)


def test_the_cli_runs_an_experiment_on_ray(ray_local, tmp_path, monkeypatch, capsys):
    from arena.cli import main

    monkeypatch.setitem(experiment.BUDGETS, "smoke", TINY)
    out = tmp_path / "exp"
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--budget", "smoke", "--runner", "ray",
                 "--learners", "cgrl", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [row["learner"] for row in summary["learners"]] == ["cgrl"] and summary["seeds"] == 2
    assert main(["experiment", "soccer-4v4-random", "--out", str(out), "--address", "localhost:1"]) == 2
    assert "--address is for --runner ray" in capsys.readouterr().err
