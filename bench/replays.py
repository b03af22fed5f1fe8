"""Replay benchmark: the cost of recording a match, the size of a replay, and the time to seek in one.

    python bench/replays.py [--json] [--ticks 2000] [--repeats 5]

* `overhead_pct`: per-tick wall time (throughput) of RTS 10 v 10 matches as every real match is
  played (`scripted` vs `aggressive`, default time budgets: each team on its worker thread) with a
  `ReplayWriter` sink against the same matches with no sink (the loop then builds no frames at
  all, so this includes the loop's own frame building).  `random_inline_*` is the worst case:
  `random` vs `random` called inline (`TimeBudget(enforce=False)`), where a tick costs least and
  the writer's share is largest.  `null_sink_overhead_pct` is what the
  loop's frame building alone costs (a sink that does nothing), `writer_only_overhead_pct` the
  writer's own share, `cpu_overhead_pct` the same from the process's CPU time (the writer's helper
  thread included).  Runs are interleaved and the fastest of `--repeats` is taken for each, to
  keep machine noise out (on a busy shared machine the figures still wander: rerun it idle).
* `bytes_per_tick`: the replay's size over its ticks.
* `seek_ms`: open a 10,000-tick replay and read the state at tick 9,000 (median of repeats).

Targets: overhead <= 10 %, seek <= 50 ms.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import replays
from arena.match import Match, MatchSetup, TimeBudget
from replays import ReplayWriter

START = "2025-01-01T00:00:00+00:00"


class NullSink:
    def start(self, header):
        pass

    def frame(self, frame):
        pass

    def finish(self, result):
        return None


REALISTIC = (("scripted", "aggressive"), True)
WORST_CASE = (("random", "random"), False)


def _setup(ticks: int, seed: int = 0, teams: tuple = WORST_CASE) -> MatchSetup:
    specs, enforce = teams
    return MatchSetup(game="rts", teams=specs, scenario="10v10", seed=seed,
                      overrides={"max_ticks": ticks}, budget=TimeBudget(enforce=enforce), start_time=START)


def _run(ticks: int, sinks: list, teams: tuple = WORST_CASE, matches: int = 1) -> tuple[float, float, int, dict]:
    """(process CPU seconds, wall seconds, ticks, last result) of `matches` matches."""
    cpu_total = wall_total = 0.0
    played = 0
    for seed in range(matches):
        match = Match(_setup(ticks, seed, teams), [s() if callable(s) else s for s in sinks])
        cpu, wall = time.process_time(), time.perf_counter()
        result = match.run()
        cpu_total += time.process_time() - cpu
        wall_total += time.perf_counter() - wall
        played += result["ticks"]
        if result.get("replay"):
            size = os.path.getsize(result["replay"])
            os.unlink(result["replay"])
            result["replay_bytes"] = size
    return cpu_total, wall_total, played, result


def measure(ticks: int, repeats: int, directory: Path, scene_hz: float | None, teams: tuple = WORST_CASE,
            matches: int = 1) -> dict:
    kinds = ("none", "null", "replay")
    cpu = {k: float("inf") for k in kinds}
    wall = {k: float("inf") for k in kinds}
    size = played = 0
    _run(min(ticks, 200), [], teams)  # warm up imports and caches
    for i in range(repeats):
        for kind in kinds:
            sinks: list = []
            if kind == "null":
                sinks = [NullSink()]
            elif kind == "replay":
                sinks = [lambda: ReplayWriter(directory, scene_hz=scene_hz)]
            cpu_s, wall_s, played, result = _run(ticks, sinks, teams, matches)
            cpu[kind] = min(cpu[kind], cpu_s / max(1, played))
            wall[kind] = min(wall[kind], wall_s / max(1, played))
            if kind == "replay":
                size = result["replay_bytes"] * matches
    pct = lambda d, k: round((d[k] / d["none"] - 1) * 100, 1)
    return {
        "ticks": played,
        "us_per_tick_no_sink": round(wall["none"] * 1e6, 1),
        "us_per_tick_null_sink": round(wall["null"] * 1e6, 1),
        "us_per_tick_replay": round(wall["replay"] * 1e6, 1),
        "overhead_pct": pct(wall, "replay"),
        "null_sink_overhead_pct": pct(wall, "null"),
        "writer_only_overhead_pct": round((wall["replay"] - wall["null"]) / wall["none"] * 100, 1),
        "cpu_overhead_pct": pct(cpu, "replay"),
        "bytes_per_tick": round(size / max(1, played), 1),
    }


def seek(directory: Path, repeats: int, scene_hz: float, ticks: int = 10_000, target: int = 9_000) -> dict:
    writer = ReplayWriter(directory, name="bench-seek", scene_hz=scene_hz)
    result = Match(_setup(ticks), [writer]).run()
    path = result["replay"]
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        with replays.open(path) as replay:
            state = replay.state_at(target)
        times.append((time.perf_counter() - start) * 1000)
        assert replay.game.tick(state) == target
    return {
        "seek_ms": round(statistics.median(times), 2),
        "seek_ms_max": round(max(times), 2),
        "seek_replay_ticks": result["ticks"],
        "seek_replay_bytes": os.path.getsize(path),
        "seek_replay_end": result["end_reason"],
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--ticks", type=int, default=2000, help="ticks per throughput match (default 2000)")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions; the fastest run counts (default 5)")
    parser.add_argument("--scene-hz", type=float, default=None,
                        help="foxglove scenes per second of game time (default: the writer's, 2 Hz headless; "
                             "10 = every tick of a headless match)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="arena-bench-replays-") as tmp:
        from replays.writer import HEADLESS_SCENE_HZ

        figures = {"scene_hz": HEADLESS_SCENE_HZ if args.scene_hz is None else args.scene_hz,
                   **measure(500, args.repeats, Path(tmp), args.scene_hz, REALISTIC, matches=8),
                   **{f"random_inline_{k}": v for k, v in measure(args.ticks, args.repeats, Path(tmp), args.scene_hz).items()},
                   **seek(Path(tmp), args.repeats, args.scene_hz)}
    figures["targets_met"] = figures["overhead_pct"] <= 10 and figures["seek_ms"] <= 50
    if args.json:
        print(json.dumps(figures, sort_keys=True))
    else:
        width = max(len(k) for k in figures)
        for key, value in figures.items():
            print(f"{key:{width}s}  {value}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
