"""Tournament throughput: matches per hour with 1 worker and with 2 (the pool runner).

    python bench/tournament.py [--matches 80] [--enforce] [--json]

Plays the same round robin twice, with `PoolRunner(1)` then `PoolRunner(2)`: full-length soccer
4v4 matches (400 ticks) between two `scripted` entrants, each match written to its replay and
its line fsynced to the results file, exactly as `arena tournament` does.  The workers are
started (and warmed up) before the clock starts, since a long tournament amortizes that; the
start-up time is reported apart.  The teams are trusted built-ins, so by default they are
called without deadlines (`TimeBudget(enforce=False)`); `--enforce` measures with the deadline
machinery on (a thread handoff per team and tick).  The floor: 2 workers >= 1.8x of 1, on a
machine with 2 free cores.  Other load on the machine lowers the speedup: the output gives the
load average before the runs, the time a match took inside its worker and how busy the workers
were (near 1.0 means the pool kept them fed, so a low speedup came from contention for cores).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def measure(workers: int, matches: int, enforce: bool, root: Path) -> dict:
    from arena.match.runner import TimeBudget
    from arena.tournament import PoolRunner, plan_from_data, run_tournament

    plan = plan_from_data({
        "name": f"bench-{workers}",
        "game": "soccer",
        "scenario": "4v4",
        "teams": [{"name": "scripted-a", "spec": "scripted"}, {"name": "scripted-b", "spec": "scripted"}],
        "games": matches,
        "seed": 1,
    })
    if not enforce:
        import dataclasses

        plan = dataclasses.replace(plan, budget=TimeBudget(enforce=False))
    runner = PoolRunner(workers)
    started = time.perf_counter()
    runner.start()
    startup = time.perf_counter() - started
    try:
        started = time.perf_counter()
        summary = run_tournament(plan, root / f"w{workers}", runner, progress=False)
        seconds = time.perf_counter() - started
    finally:
        runner.close()
    from arena.tournament.results import read_results

    played = summary["matches_played"]
    in_matches = sum(r["timing"]["seconds"] for r in read_results(root / f"w{workers}" / "results.jsonl"))
    return {
        "workers": workers,
        "matches": played,
        "failed": summary["matches_failed"],
        "seconds": round(seconds, 3),
        "startup_seconds": round(startup, 3),
        "matches_per_hour": round(played / seconds * 3600, 1),
        "ms_per_match_in_worker": round(in_matches / played * 1000, 1),
        "workers_busy": round(in_matches / (seconds * workers), 3),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--matches", type=int, default=80, help="matches per run (even; default 80)")
    parser.add_argument("--enforce", action="store_true", help="enforce the time budgets (deadline threads)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args(argv)
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
    with tempfile.TemporaryDirectory(prefix="arena-bench-tournament-") as tmp:
        root = Path(tmp)
        one = measure(1, args.matches, args.enforce, root)
        two = measure(2, args.matches, args.enforce, root)
    speedup = two["matches_per_hour"] / one["matches_per_hour"] if one["matches_per_hour"] else 0.0
    out = {
        "scenario": "soccer 4v4, scripted vs scripted, 400 ticks, replays on",
        "enforce_budget": args.enforce,
        "matches_per_hour_1_worker": one["matches_per_hour"],
        "matches_per_hour_2_workers": two["matches_per_hour"],
        "speedup": round(speedup, 3),
        "floor": 1.8,
        "cores": os.cpu_count(),
        "load_average_before": load_before,
        "runs": [one, two],
    }
    if args.json:
        print(json.dumps(out))
    else:
        for run in (one, two):
            print(f"{run['workers']} worker(s): {run['matches']} matches in {run['seconds']:.2f} s "
                  f"= {run['matches_per_hour']:.0f} matches/hour (workers started in {run['startup_seconds']:.2f} s)")
        print(f"speedup {speedup:.2f}x (floor 1.8x); load average before: {load_before}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
