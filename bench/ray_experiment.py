"""An experiment's training runs on a local Ray cluster: 2 workers against 1, beside plain processes.

One local Ray cluster with two CPUs is started once, and the runners are warmed up off the clock
(an untimed round of the same experiment on each, so every worker has imported the learners).
Then each round times the same small experiment (`cgrl` on `soccer-4v4-random`: `--ray-seeds`
runs of `--ray-episodes` episodes, no step-size sweep; with `--ray-envs B` every run trains on B
lanes of the batched engine, as `arena experiment --envs B` runs), each time in a fresh folder, on:

* a `RayRunner` with 1 worker and with 2: `ray_2_worker_speedup` is the ratio of the medians;
* the references, in the same rounds, so that they see the same load:
  - a `RayRunner` whose workers run at nice 0 (`worker_niceness=0`), with 1 worker and with 2
    (`ray_nice0_2_worker_speedup`), beside the default runner's, whose workers keep Ray's own
    nice 15; `ray_N_worker_cpu_vs_nice0` is the runs' CPU time at nice 15 over that at nice 0,
    with N workers (below 1: the runs cost less CPU at nice 15);
  - a `PoolRunner` with 1 and 2 plain worker processes (`pool_2_worker_speedup`): the same
    training runs without Ray, the ceiling of this workload on this machine;
  - a pure CPU loop, twice in one process against once in each of two processes
    (`cpu_loop_2_process_speedup`): the machine's own ceiling.

`ray_vs_pool` (the Ray speedup over the pool's) is what Ray itself costs.  The curves of every
run are checked to be the same across runners and worker counts (`ray_curves_identical`).

So that a loaded machine can be told from a runner that does not run in parallel, it also
reports, from the runs' own records: how many runs were in flight on average
(`ray_N_worker_runs_in_flight`: the runs' summed wall time over the round's), what share of a
core each run got (`ray_N_worker_core_share`: CPU time over wall time, 1.0 on an idle machine),
and where a round's wall time outside the runs went: before the first run started
(`ray_N_worker_start_s`), with a worker idle while the other still ran (`ray_2_worker_tail_s`),
and after the last run (`ray_N_worker_summary_s`: the experiment's summary and plot), and how
many worker processes the timed rounds used for the first time (`ray_N_new_workers`: each paid
its imports inside the timings; 0 when the warm-up warmed every worker).
`ray_2_worker_speedup_factors` splits the speedup into three factors whose product it is (each a
ratio of medians, so the product matches to rounding): `parallelism` (runs in flight, 2 workers
over 1: what the runner's schedule gives; 2.0 at best), `core_share` (each run's share of a core,
2 workers over 1: what the machine's scheduler gives; 1.0 on an idle machine) and
`cpu_efficiency` (the runs' CPU time with 1 worker over 2: what two runs side by side cost each
other in caches and clock speed).  The load averages before and after are printed: compare
speedups only beside their references.  On a machine whose kernel groups processes by session
(``/proc/sys/kernel/sched_autogroup_enabled``, reported as `autogroup`), a busy machine gives the
bench's session one share however many workers it runs, so `core_share` falls to about 0.5 and
every speedup, the references' included, towards 1.

Used by ``bench/batch.py --ray``, or on its own: ``python bench/ray_experiment.py --json``.

``--search`` times instead a league run's paired policy search (`arena train --set
fine_tune=search`: `cgrl` in soccer 4 v 4 against `scripted:1,aggressive:1`, rounds of 2 x
`--search-matches` matches) in this process, on a 2-worker pool and on 2 Ray workers, in turn
`--ray-runs` times: `search_pool_2_worker_speedup` and `search_ray_2_worker_speedup` over the
in-process run, whose results every run is checked to equal (`search_identical`), beside the
CPU-loop reference of the same rounds.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ai.learners import experiment  # noqa: E402
from ai.learners.experiment import Budget, run_experiment  # noqa: E402
from arena.tournament.runners import Job, Runner  # noqa: E402

TARGET = 1.8
WARM_UP_ROUNDS = 5
"""At most this many untimed rounds of a runner, until one has used all its workers."""
TIMING = {"seconds_per_episode", "ticks_per_second"}
SETTING, LEARNER = "soccer-4v4-random", "cgrl"
CPU_LOOP = "import sys\nn = int(sys.argv[1]) * int(sys.argv[2])\nx = 0\nfor i in range(n):\n    x += i * i\n"
"""The CPU-loop reference: a loop of argv[1] x argv[2] steps in a process of its own."""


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
        """The inner runner stays open: the bench closes it."""


def _curves(out: Path) -> list[dict[str, str]]:
    with open(out / "curves.csv") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)]


def _timed_round(runner: Runner, out: Path, budget: str = "bench", envs: int | None = None) -> dict[str, Any]:
    """One experiment on `runner` (every run on `envs` lanes, if given): its wall time, and where
    the time outside the runs went."""
    recording = RecordingRunner(runner)
    begin_wall, begin = time.time(), time.perf_counter()
    run_experiment(SETTING, out, budget=budget, learners=(LEARNER,), runner=recording, envs=envs)
    seconds = time.perf_counter() - begin
    records = recording.records
    starts = [record["started"] for record in records]
    ends = [record["started"] + record["seconds"] for record in records]
    by_worker: dict[str, float] = {}
    for record, end in zip(records, ends):
        by_worker[record["worker"]] = max(by_worker.get(record["worker"], 0.0), end)
    run_seconds = sum(record["seconds"] for record in records)
    cpu_seconds = sum(record["cpu_seconds"] for record in records)
    return {"seconds": seconds, "in_flight": run_seconds / seconds, "cpu_seconds": cpu_seconds,
            "core_share": cpu_seconds / run_seconds,
            "start": min(starts) - begin_wall, "summary": begin_wall + seconds - max(ends),
            "tail": max(ends) - min(by_worker.values()) if len(by_worker) > 1 else 0.0,
            "workers_used": len(by_worker), "workers": set(by_worker), "curves": _curves(out)}


def _cpu_loop_ratio(steps: int) -> float:
    """Two loops one after the other in one process, against one in each of two processes at once."""
    def wall(*commands: list[str]) -> float:
        begin = time.perf_counter()
        processes = [subprocess.Popen(command) for command in commands]
        for process in processes:
            process.wait()
        return time.perf_counter() - begin

    loop = [sys.executable, "-c", CPU_LOOP]
    return wall([*loop, str(steps), "2"]) / wall([*loop, str(steps), "1"], [*loop, str(steps), "1"])


def _autogroup() -> bool | None:
    """Whether the kernel schedules by session (autogroup); None where it cannot be read."""
    try:
        return Path("/proc/sys/kernel/sched_autogroup_enabled").read_text().strip() == "1"
    except OSError:
        return None


def ray_speedup(seeds: int = 4, episodes: int = 24, max_ticks: int = 100, runs: int = 3,
                cpu_loop_steps: int = 30_000_000, references: bool = True, envs: int | None = None) -> dict[str, Any]:
    """Wall-clock seconds of the same experiment on 1 and 2 Ray workers (and on the references);
    with `envs`, every run trains on that many lanes of the batched engine."""
    import ray

    from arena.tournament import PoolRunner, RayRunner

    if seeds < 2 or seeds % 2:
        raise SystemExit("--ray-seeds must be even and at least 2, so that 2 workers can share the runs evenly")
    experiment.BUDGETS["bench"] = Budget(episodes, 1, 2, max_ticks, seeds, sweep_factors=(1.0,))
    experiment.BUDGETS["bench-warm-up"] = Budget(1, 1, 2, 10, 4, sweep_factors=(1.0,))
    load_before = os.getloadavg()
    # The summary's plot: imported once here, not inside the first timed round.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot  # noqa: F401

    # Ray keeps at most `num_workers_soft_limit` idle workers (default: its CPUs) and replaces the
    # rest; the runners at nice 15 and at nice 0 use workers of their own (4 or more: Ray may start
    # one beyond the tasks in flight), and would
    # otherwise pay new workers' imports inside every timed round.
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR,
             _system_config={"num_workers_soft_limit": 8})
    runners: dict[str, Callable[[], Runner]] = {"ray_1": lambda: RayRunner(workers=1),
                                                "ray_2": lambda: RayRunner(workers=2)}
    pools: list[PoolRunner] = []
    if references:
        pools = [PoolRunner(1), PoolRunner(2)]
        runners |= {"ray_nice0_1": lambda: RayRunner(workers=1, worker_niceness=0),
                    "ray_nice0_2": lambda: RayRunner(workers=2, worker_niceness=0),
                    "pool_1": lambda: pools[0], "pool_2": lambda: pools[1]}
    rounds: dict[str, list[dict[str, Any]]] = {name: [] for name in runners}
    seen: set[str] = set()
    """Every worker process that a round has used so far (the warm-up rounds included)."""
    loops: list[float] = []
    reference: list[dict[str, str]] | None = None
    identical = True
    try:
        with tempfile.TemporaryDirectory(prefix="arena-ray-bench-") as scratch:
            for name, make in runners.items():  # warm-up, untimed: imports in every worker
                for attempt in range(WARM_UP_ROUNDS):
                    # Ray starts a runner's second worker only once a second run is waiting, and
                    # the warm-up's runs may all be over by then: again until every worker played.
                    runner = make()
                    used = _timed_round(runner, Path(scratch) / f"warm-{name}-{attempt}", "bench-warm-up", envs)["workers"]
                    seen |= used
                    if len(used) >= runner.workers:
                        break
            for k in range(runs):
                for name, make in runners.items():
                    figures = _timed_round(make(), Path(scratch) / f"{name}-r{k}", envs=envs)
                    reference = figures["curves"] if reference is None else reference
                    identical = identical and figures.pop("curves") == reference
                    workers = figures.pop("workers")
                    figures["new_workers"], seen = len(workers - seen), seen | workers
                    rounds[name].append(figures)
                if references:
                    loops.append(_cpu_loop_ratio(cpu_loop_steps))
    finally:
        for pool in pools:
            pool.close()
        ray.shutdown()

    def median(name: str, key: str) -> float:
        return float(statistics.median(figures[key] for figures in rounds[name]))

    def speedup(kind: str) -> float:
        return median(f"{kind}_1", "seconds") / median(f"{kind}_2", "seconds")

    def factors(kind: str) -> dict[str, float]:
        # The speedup is exactly the product of the three (median by median): the runs in flight,
        # the share of a core each run got, and the CPU time the runs took with 1 worker over 2.
        one, two = f"{kind}_1", f"{kind}_2"
        return {"parallelism": round(median(two, "in_flight") / median(one, "in_flight"), 3),
                "core_share": round(median(two, "core_share") / median(one, "core_share"), 3),
                "cpu_efficiency": round(median(one, "cpu_seconds") / median(two, "cpu_seconds"), 3)}

    result: dict[str, Any] = {
        "ray_setting": SETTING, "ray_learner": LEARNER, "ray_runs_per_experiment": seeds,
        "ray_episodes_per_run": episodes, "ray_max_ticks": max_ticks, "ray_rounds": runs, "ray_envs": envs,
        "ray_2_worker_speedup": round(speedup("ray"), 2),
        "ray_2_worker_speedup_per_round": [round(a["seconds"] / b["seconds"], 2)
                                           for a, b in zip(rounds["ray_1"], rounds["ray_2"])],
        "ray_2_worker_speedup_factors": factors("ray"),
        "ray_curves_identical": identical,
        "ray_target": TARGET,
    }
    if references:
        result |= {"ray_nice0_2_worker_speedup": round(speedup("ray_nice0"), 2),
                   "ray_nice0_2_worker_speedup_factors": factors("ray_nice0"),
                   **{f"ray_{n}_worker_cpu_vs_nice0": round(median(f"ray_{n}", "cpu_seconds")
                                                           / median(f"ray_nice0_{n}", "cpu_seconds"), 3)
                      for n in (1, 2)},
                   "pool_2_worker_speedup": round(speedup("pool"), 2),
                   "cpu_loop_2_process_speedup": round(statistics.median(loops), 2),
                   "cpu_loop_2_process_speedup_per_round": [round(x, 2) for x in loops],
                   "pool_2_worker_speedup_factors": factors("pool"),
                   "ray_vs_pool": round(speedup("ray") / speedup("pool"), 3)}
    for name in runners:
        result |= {f"{name}_worker_s": [round(f["seconds"], 2) for f in rounds[name]],
                   f"{name}_worker_runs_in_flight": round(median(name, "in_flight"), 2),
                   f"{name}_worker_core_share": round(median(name, "core_share"), 2),
                   f"{name}_worker_cpu_s": round(median(name, "cpu_seconds"), 2),
                   f"{name}_worker_start_s": round(median(name, "start"), 3),
                   f"{name}_worker_summary_s": round(median(name, "summary"), 3)}
        if name.endswith("_2"):
            result[f"{name}_worker_tail_s"] = round(median(name, "tail"), 3)
            result[f"{name}_workers_used"] = min(f["workers_used"] for f in rounds[name])
        # Worker processes that a timed round used and no earlier round did: each paid its
        # imports inside the timings (Ray replaces idle workers beyond its soft limit).
        result[f"{name}_new_workers"] = sum(f["new_workers"] for f in rounds[name])
    result |= {"autogroup": _autogroup(), "load_average_before": [round(x, 2) for x in load_before],
               "load_average_after": [round(x, 2) for x in os.getloadavg()]}
    return result


def _search_setup(out: Path, matches: int, rounds: int, max_ticks: int) -> Any:
    from ai.learners.config import LearnerConfig
    from ai.learners.league import Curriculum, parse_league
    from ai.learners.train import TrainSetup

    episodes = 2 * matches * rounds
    return TrainSetup("soccer", "4v4", LEARNER, "scripted", episodes=episodes, seed=6, out=out, eval_every=episodes,
                      eval_matches=4, max_ticks=max_ticks, curriculum=Curriculum.single(parse_league("scripted:1,aggressive:1")),
                      learner_config=LearnerConfig(fine_tune="search", search_matches=matches, search_sigma=1.0))


def _search_outcome(out: Path) -> Any:
    import numpy as np

    state = json.loads((out / "run.json").read_text())
    with np.load(out / "team.npz") as data:
        weights = {key: data[key].tolist() for key in data.files if key != "meta"}
    return weights, state["search"], [{k: v for k, v in row.items() if k not in TIMING} for row in state["curve"]]


def search_speedup(matches: int = 6, rounds: int = 2, max_ticks: int = 200, runs: int = 3,
                   cpu_loop_steps: int = 30_000_000) -> dict[str, Any]:
    """Wall-clock seconds of the same policy search in this process, on a 2-worker pool and on 2 Ray workers."""
    import ray

    from ai.learners.train import train
    from arena.tournament import PoolRunner, RayRunner

    load_before = os.getloadavg()
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level=logging.ERROR)
    pool = PoolRunner(2)
    runners: dict[str, Runner | None] = {"in_process": None, "pool_2": pool, "ray_2": RayRunner(workers=2)}
    seconds: dict[str, list[float]] = {name: [] for name in runners}
    loops: list[float] = []
    reference: Any = None
    identical = True
    try:
        with tempfile.TemporaryDirectory(prefix="arena-search-bench-") as scratch:
            for name, runner in runners.items():  # warm-up, untimed: imports in every worker
                train(_search_setup(Path(scratch) / f"warm-{name}", 2, 1, 20), runner=runner)
            for k in range(runs):
                for name, runner in runners.items():
                    out = Path(scratch) / f"{name}-r{k}"
                    begin = time.perf_counter()
                    train(_search_setup(out, matches, rounds, max_ticks), runner=runner)
                    seconds[name].append(time.perf_counter() - begin)
                    outcome = _search_outcome(out)
                    reference = outcome if reference is None else reference
                    identical = identical and outcome == reference
                loops.append(_cpu_loop_ratio(cpu_loop_steps))
    finally:
        pool.close()
        ray.shutdown()
    median = {name: statistics.median(values) for name, values in seconds.items()}
    return {"search_setting": f"soccer 4v4, {LEARNER} against scripted:1,aggressive:1", "search_rounds": rounds,
            "search_matches_per_round": 2 * matches, "search_max_ticks": max_ticks, "search_runs": runs,
            **{f"search_{name}_s": [round(x, 2) for x in values] for name, values in seconds.items()},
            "search_pool_2_worker_speedup": round(median["in_process"] / median["pool_2"], 2),
            "search_ray_2_worker_speedup": round(median["in_process"] / median["ray_2"], 2),
            "search_identical": identical, "search_result": {"search": reference[1] if reference else None},
            "cpu_loop_2_process_speedup": round(statistics.median(loops), 2),
            "cpu_loop_2_process_speedup_per_round": [round(x, 2) for x in loops], "autogroup": _autogroup(),
            "load_average_before": [round(x, 2) for x in load_before],
            "load_average_after": [round(x, 2) for x in os.getloadavg()]}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ray-seeds", type=int, default=4, help="training runs of the Ray experiment (even; default 4)")
    parser.add_argument("--ray-episodes", type=int, default=24, help="training episodes per run (default 24)")
    parser.add_argument("--ray-runs", type=int, default=3, help="rounds of every runner; medians (default 3)")
    parser.add_argument("--ray-envs", type=int, default=None,
                        help="train every run on this many lanes of the batched engine (arena experiment --envs)")
    parser.add_argument("--no-references", action="store_true",
                        help="time Ray alone, without the references (Ray at nice 0, the pool, the CPU loop)")


def from_arguments(args: argparse.Namespace) -> dict[str, Any]:
    if getattr(args, "search", False):
        return search_speedup(matches=args.search_matches, runs=args.ray_runs)
    return ray_speedup(seeds=args.ray_seeds, episodes=args.ray_episodes, runs=args.ray_runs,
                       references=not args.no_references, envs=args.ray_envs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    add_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--search", action="store_true",
                        help="instead: a league run's policy search in this process, on a 2-worker pool and on Ray")
    parser.add_argument("--search-matches", type=int, default=6, help="--search: matches per policy per round (default 6)")
    args = parser.parse_args()
    figures = from_arguments(args)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:36s} {value}")


if __name__ == "__main__":
    main()
