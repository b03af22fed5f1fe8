"""Replay benchmark: the cost of recording a match, the size of a replay, and the time to seek in one.

    python bench/replays.py [--json] [--rounds 120] [--worst-rounds 15] [--ticks 2000] [--writer-repeats 40]

* `overhead_pct`: how much longer a tick takes (wall time: throughput) in RTS 10 v 10 matches
  played as every real match is (`scripted` vs `aggressive`, default time budgets: each team on
  its worker thread; about 80 ticks) with a `ReplayWriter` sink than in the same matches with no
  sink (the loop then builds no frames at all, so this includes building them: the writer takes
  the loop's tick records and builds the frames at each chunk's flush; `null_sink_*` is a sink
  that builds each tick's frame inside the tick and does nothing with it).  `random_inline_*` is the worst case: a 2,000-tick
  match of `random` vs `random` called inline (`TimeBudget(enforce=False)`), where a tick costs
  least and the writer's share is largest.
  On a shared machine the CPU is taken away at random (steal), by whole milliseconds, so the runs
  are single matches, interleaved: each round plays one match of each kind (no sink, a null sink,
  a replay) on the same seed (8 seeds in turn), the order rotating.  `overhead_pct` is the ratio
  of the median times per tick, `overhead_pct_best` of the fastest, `_p10` of the tenth
  percentiles; `cpu_*` the same from the process's CPU time (all threads), which steal inflates
  less: its best and p10 are the steadiest figures.
* `writer_us_per_frame`, `writer_ms_per_file`: the writer alone, fed the recorded frames of those
  matches (fastest of `--writer-repeats`): its cost per frame, and its fixed cost per file (start
  and finish: header, schemas, scene templates, summary, naming and publishing the file).
  `writer_estimate_pct` is what they add to the fastest no-sink tick.  Inside a match the same
  work costs more (the match's other work leaves the caches cold, and the machine is shared), so
  this is a floor of the writer's share, not the overhead.
* `bytes_per_tick`: a replay's size over its ticks.
* `seek_ms`: open a 10,000-tick replay and read the state at tick 9,000 (median of 15).
* `load_average`: the 1-minute load average before and after the run.
* `realtime`: whether the bench ran under SCHED_FIFO (`--realtime`, the default, where the OS
  grants it; every thread of the bench inherits it).  Other jobs on the machine then no longer
  preempt the matches: on this shared 2-core machine they had made the replay's share look twice
  its size (17-21% at the tenth percentile as a normal process, 5-10% under SCHED_FIFO, in
  alternating runs at load average 5), by evicting the writer's code and data between ticks.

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
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import replays
from arena.match import MatchSetup, TimeBudget
from arena.matches import new_match
from arena.match.realtime import request_realtime
from replays import ReplayWriter

START = "2025-01-01T00:00:00+00:00"
KINDS = ("none", "null", "replay")


class NullSink:
    def start(self, header):
        pass

    def take_tick(self, record):
        record.frame()  # builds the frame inside the tick, as a sink that reads frames does

    def finish(self, result):
        return None


class Recorder:
    def start(self, header):
        self.header = header
        self.frames = []

    def take_tick(self, record):
        self.frames.append(record.frame())

    def finish(self, result):
        self.result = result


REALISTIC = (("scripted", "aggressive"), True)
WORST_CASE = (("random", "random"), False)


def _setup(ticks: int, seed: int = 0, teams: tuple = WORST_CASE) -> MatchSetup:
    specs, enforce = teams
    return MatchSetup(game="rts", teams=specs, scenario="10v10", seed=seed,
                      overrides={"max_ticks": ticks}, budget=TimeBudget(enforce=enforce), start_time=START)


def _sinks(kind: str, directory: Path, scene_hz: float | None) -> list:
    if kind == "null":
        return [NullSink()]
    if kind == "replay":
        return [ReplayWriter(directory, scene_hz=scene_hz)]
    return []


def _play(kind: str, ticks: int, teams: tuple, seed: int, directory: Path,
          scene_hz: float | None) -> tuple[float, float, int, int]:
    """(process CPU seconds, wall seconds, ticks, replay bytes) of one match."""
    match = new_match(_setup(ticks, seed, teams), _sinks(kind, directory, scene_hz))
    cpu, wall = time.process_time(), time.perf_counter()
    result = match.run()
    cpu, wall = time.process_time() - cpu, time.perf_counter() - wall
    assert not result.get("sink_errors"), result["sink_errors"]
    size = 0
    if result.get("replay"):
        size = os.path.getsize(result["replay"])
        os.unlink(result["replay"])
    return cpu, wall, result["ticks"], size


def _quantile(values: list[float], q: float) -> float:
    values = sorted(values)
    return values[round(q * (len(values) - 1))]


def _overhead(per_tick: dict[str, list[float]], kind: str, q: float) -> float:
    """The `q` quantile of `kind`'s seconds per tick over that of the runs without a sink, in %."""
    return round((_quantile(per_tick[kind], q) / _quantile(per_tick["none"], q) - 1) * 100, 1)


def measure(ticks: int, rounds: int, directory: Path, scene_hz: float | None, teams: tuple = WORST_CASE,
            seeds: int = 1) -> dict[str, Any]:
    """`rounds` rounds of one match of each kind (none, null, replay; the order rotating, the seed
    cycling through `seeds`): time per tick, median and best, and the overheads over "none"."""
    wall: dict[str, list[float]] = {k: [] for k in KINDS}
    cpu: dict[str, list[float]] = {k: [] for k in KINDS}
    played = {k: 0 for k in KINDS}
    size = 0
    _play("replay", min(ticks, 200), teams, 0, directory, scene_hz)  # warm up imports and caches
    for i in range(rounds):
        for kind in KINDS[i % 3:] + KINDS[:i % 3]:  # rotate, so that no kind always runs first
            cpu_s, wall_s, ticks_played, replay_bytes = _play(kind, ticks, teams, i % seeds, directory, scene_hz)
            wall[kind].append(wall_s / max(1, ticks_played))
            cpu[kind].append(cpu_s / max(1, ticks_played))
            played[kind] += ticks_played
            size += replay_bytes
    return {
        "matches": rounds,
        "ticks": round(played["replay"] / rounds, 1),
        "us_per_tick_no_sink": round(statistics.median(wall["none"]) * 1e6, 1),
        "us_per_tick_no_sink_best": round(min(wall["none"]) * 1e6, 1),
        "us_per_tick_replay": round(statistics.median(wall["replay"]) * 1e6, 1),
        "us_per_tick_replay_best": round(min(wall["replay"]) * 1e6, 1),
        "overhead_pct": _overhead(wall, "replay", 0.5),
        "overhead_pct_best": _overhead(wall, "replay", 0.0),
        "overhead_pct_p10": _overhead(wall, "replay", 0.1),
        "cpu_overhead_pct": _overhead(cpu, "replay", 0.5),
        "cpu_overhead_pct_best": _overhead(cpu, "replay", 0.0),
        "cpu_overhead_pct_p10": _overhead(cpu, "replay", 0.1),
        "null_sink_overhead_pct": _overhead(wall, "null", 0.5),
        "null_sink_cpu_overhead_pct_p10": _overhead(cpu, "null", 0.1),
        "bytes_per_tick": round(size / max(1, played["replay"]), 1),
    }


def writer_alone(repeats: int, directory: Path, scene_hz: float | None, teams: tuple, ticks: int,
                 matches: int) -> dict[str, Any]:
    """The writer fed recorded frames: its best time per frame and per file (start + finish)."""
    recorded = []
    for seed in range(matches):
        recorder = Recorder()
        new_match(_setup(ticks, seed, teams), [recorder]).run()
        recorded.append(recorder)
    frames = sum(len(r.frames) for r in recorded)
    per_frame = per_file = float("inf")
    clock = time.perf_counter
    for _ in range(repeats):
        framing = fixed = 0.0
        for r in recorded:
            writer = ReplayWriter(directory, scene_hz=scene_hz)
            a = clock()
            writer.start(r.header)
            b = clock()
            for frame in r.frames:
                writer.frame(frame)
            c = clock()
            writer.finish(r.result)
            d = clock()
            os.unlink(writer.path)
            framing += c - b
            fixed += (b - a) + (d - c)
        per_frame = min(per_frame, framing / frames)
        per_file = min(per_file, fixed / matches)
    return {"writer_us_per_frame": round(per_frame * 1e6, 1), "writer_ms_per_file": round(per_file * 1e3, 3),
            "writer_frames_per_file": round(frames / matches, 1)}


def seek(directory: Path, repeats: int, scene_hz: float | None, ticks: int = 10_000, target: int = 9_000) -> dict:
    writer = ReplayWriter(directory, name="bench-seek", scene_hz=scene_hz)
    result = new_match(_setup(ticks), [writer]).run()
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
    parser.add_argument("--ticks", type=int, default=2000, help="ticks of the worst-case match (default 2000)")
    parser.add_argument("--rounds", type=int, default=120,
                        help="rounds of the realistic matches: one match of each kind a round (default 120)")
    parser.add_argument("--worst-rounds", type=int, default=15,
                        help="rounds of the worst-case 2,000-tick match (default 15)")
    parser.add_argument("--writer-repeats", type=int, default=40,
                        help="repetitions of the writer alone; the fastest counts (default 40)")
    parser.add_argument("--scene-hz", type=float, default=None,
                        help="foxglove scenes per second of game time (default: the writer's, 2 Hz headless; "
                             "10 = every tick of a headless match)")
    parser.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                        help="run every thread of the bench under real-time scheduling where granted (default on)")
    args = parser.parse_args(argv)
    realtime = args.realtime and request_realtime(inherit=True)
    load_before = os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="arena-bench-replays-") as tmp:
        from replays.writer import HEADLESS_SCENE_HZ

        directory = Path(tmp)
        realistic = measure(500, args.rounds, directory, args.scene_hz, REALISTIC, seeds=8)
        alone = writer_alone(args.writer_repeats, directory, args.scene_hz, REALISTIC, 500, matches=8)
        worst = measure(args.ticks, args.worst_rounds, directory, args.scene_hz)
        worst_alone = writer_alone(max(1, args.writer_repeats // 4), directory, args.scene_hz, WORST_CASE,
                                   args.ticks, matches=1)
        figures = {"realtime": realtime, "scene_hz": HEADLESS_SCENE_HZ if args.scene_hz is None else args.scene_hz,
                   "load_average": [round(load_before, 1), round(os.getloadavg()[0], 1)],
                   **realistic, **alone,
                   **{f"random_inline_{k}": v for k, v in {**worst, **worst_alone}.items()},
                   **seek(directory, 15, args.scene_hz)}
    for prefix in ("", "random_inline_"):
        ticks_per_file = figures[f"{prefix}writer_frames_per_file"]
        writer_us = figures[f"{prefix}writer_us_per_frame"] + figures[f"{prefix}writer_ms_per_file"] * 1000 / ticks_per_file
        figures[f"{prefix}writer_estimate_pct"] = round(writer_us / figures[f"{prefix}us_per_tick_no_sink_best"] * 100, 1)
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
