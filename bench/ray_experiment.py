"""An experiment's training runs on a local Ray cluster: 2 workers against 1, in the same run.

One local Ray cluster with two CPUs is started once (its start-up is not timed) and its two
worker processes are warmed up (they import the learners).  Then the same small experiment
(`cgrl` on `soccer-4v4-random`: `--ray-seeds` runs of `--ray-episodes` episodes, no step-size
sweep) runs on a `RayRunner` with 1 worker and with 2, taken in turn `--ray-runs` times, each time
in a fresh folder;
the figure is the wall-clock time of `run_experiment`, its summary included, and
`ray_2_worker_speedup` is the ratio of the medians (also: each round's ratio, and the ratio of
the fastest times, the least disturbed by other jobs).  The curves of every run are checked to be
the same across worker counts (`ray_curves_identical`).  Used by ``bench/batch.py --ray``, or on
its own: ``python bench/ray_experiment.py --json``.

Wall-clock speedups need two idle cores: so that a loaded machine can be told from a runner that
does not run in parallel, it also reports, from the runs' own records, how many runs were in
flight on average (`ray_N_worker_runs_in_flight`: the runs' summed wall time over the
experiment's) and what share of a core each run got (`ray_N_worker_core_share`: CPU time over
wall time, 1.0 on an idle machine).
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Iterator, Sequence

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ai.learners import experiment  # noqa: E402
from ai.learners.experiment import Budget, run_experiment  # noqa: E402
from arena.tournament.runners import Job, Runner  # noqa: E402

TARGET = 1.8
TIMING = {"seconds_per_episode", "ticks_per_second"}


def _warm_up() -> int:
    import ai.learners.experiment  # noqa: F401
    import arena.match.loop  # noqa: F401

    time.sleep(0.5)  # long enough that the two warm-ups land on two different workers
    return os.getpid()


class RecordingRunner(Runner):
    """Another runner, keeping every record that passes through it."""

    def __init__(self, inner: Runner):
        self.inner, self.name, self.workers = inner, inner.name, inner.workers
        self.records: list[dict[str, Any]] = []

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        for record in self.inner.run(jobs):
            self.records.append(record)
            yield record

    def close(self) -> None:
        self.inner.close()


def _curves(out: Path) -> list[dict[str, str]]:
    with open(out / "curves.csv") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)]


def ray_speedup(setting: str = "soccer-4v4-random", learner: str = "cgrl", seeds: int = 4, episodes: int = 24,
                max_ticks: int = 100, runs: int = 3) -> dict[str, Any]:
    """Wall-clock seconds of the same experiment on 1 and 2 Ray workers, and their ratio."""
    import ray

    from arena.tournament import RayRunner

    if seeds < 2 or seeds % 2:
        raise SystemExit("--seeds must be even and at least 2, so that 2 workers can share the runs evenly")
    experiment.BUDGETS["bench"] = Budget(episodes, 1, 2, max_ticks, seeds, sweep_factors=(1.0,))
    load_before = os.getloadavg()[0]
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    try:
        warm = ray.remote(num_cpus=1)(_warm_up)
        workers_warmed = len(set(ray.get([warm.remote(), warm.remote()])))
        # The summary's plot: imported once here, not inside the first timed round.
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot  # noqa: F401
        seconds: dict[int, list[float]] = {1: [], 2: []}
        in_flight: dict[int, list[float]] = {1: [], 2: []}
        core_share: dict[int, list[float]] = {1: [], 2: []}
        reference: list[dict[str, str]] | None = None
        identical = True
        with tempfile.TemporaryDirectory(prefix="arena-ray-bench-") as scratch:
            for k in range(runs):
                for workers in (1, 2):
                    out = Path(scratch) / f"w{workers}-r{k}"
                    runner = RecordingRunner(RayRunner(workers=workers))
                    start = time.perf_counter()
                    run_experiment(setting, out, budget="bench", learners=(learner,), runner=runner)
                    seconds[workers].append(time.perf_counter() - start)
                    runner.close()
                    run_seconds = sum(record["seconds"] for record in runner.records)
                    in_flight[workers].append(run_seconds / seconds[workers][-1])
                    core_share[workers].append(sum(record["cpu_seconds"] for record in runner.records) / run_seconds)
                    curves = _curves(out)
                    reference = curves if reference is None else reference
                    identical = identical and curves == reference
    finally:
        ray.shutdown()
    one, two = statistics.median(seconds[1]), statistics.median(seconds[2])
    return {
        "ray_setting": setting, "ray_learner": learner, "ray_runs_per_experiment": seeds,
        "ray_episodes_per_run": episodes, "ray_max_ticks": max_ticks, "ray_workers_warmed": workers_warmed,
        "ray_1_worker_s": [round(s, 2) for s in seconds[1]], "ray_2_worker_s": [round(s, 2) for s in seconds[2]],
        "ray_2_worker_speedup": round(one / two, 2),
        "ray_2_worker_speedup_per_round": [round(a / b, 2) for a, b in zip(seconds[1], seconds[2])],
        "ray_2_worker_speedup_fastest": round(min(seconds[1]) / min(seconds[2]), 2),
        **{f"ray_{n}_worker_runs_in_flight": round(statistics.median(in_flight[n]), 2) for n in (1, 2)},
        **{f"ray_{n}_worker_core_share": round(statistics.median(core_share[n]), 2) for n in (1, 2)},
        "ray_curves_identical": identical,
        "ray_load_average_before": round(load_before, 2), "ray_load_average_after": round(os.getloadavg()[0], 2),
        "ray_target": TARGET,
    }


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ray-seeds", type=int, default=4, help="training runs of the Ray experiment (even; default 4)")
    parser.add_argument("--ray-episodes", type=int, default=24, help="training episodes per run (default 24)")
    parser.add_argument("--ray-runs", type=int, default=3, help="rounds of 1 then 2 workers; medians (default 3)")


def from_arguments(args: argparse.Namespace) -> dict[str, Any]:
    return ray_speedup(seeds=args.ray_seeds, episodes=args.ray_episodes, runs=args.ray_runs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = from_arguments(args)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:32s} {value}")


if __name__ == "__main__":
    main()
