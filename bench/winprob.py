"""Win-probability evaluation cost: microseconds per tick of the shipped models, beside the engine's step.

For every packaged scenario, plays one headless match (`scripted` against `aggressive`, seed 0),
keeps every tick's state, then times the shipped model's predictor on each non-final state
(features and model: what a live match would add per tick), and, as the reference measured in the
same run, the engine's own `step` of the same ticks.  Each state is timed `--repeat` times and
its fastest time kept (one evaluation is a few microseconds: the minimum drops the timer's and the
scheduler's noise, the percentiles over states keep the spread between states; `eval_once_us_p99`
is each state timed once, noise included).  Prints the
figures, or one JSON object with `--json`; `eval_us_p99` is over every timed state of every
scenario (target: at most 50).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena import winprob
from arena.games import TickRng, get_game
from arena.match import MatchSetup, TickRecord, TimeBudget
from arena.matches import new_match

TEAMS = ("scripted", "aggressive")


class _Keep:
    """A sink keeping every tick's record."""

    def __init__(self) -> None:
        self.records: list[TickRecord] = []

    def start(self, header: dict[str, Any]) -> None:
        pass

    def take_tick(self, record: TickRecord) -> None:
        self.records.append(record)

    def finish(self, result: dict[str, Any]) -> None:
        return None


def _fastest_us(fn: Any, arg: Any, repeat: int) -> float:
    best = float("inf")
    for _ in range(repeat):
        start = time.perf_counter_ns()
        fn(arg)
        best = min(best, time.perf_counter_ns() - start)
    return best / 1000.0


def measure(game_name: str, scenario: str, repeat: int) -> dict[str, Any]:
    game = get_game(game_name)
    keep = _Keep()
    match = new_match(MatchSetup(game=game_name, teams=TEAMS, scenario=scenario, seed=0, budget=TimeBudget(enforce=False)), [keep])
    first = match.state
    match.run()
    states = [first] + [r.state for r in keep.records]
    predict = winprob.shipped(game_name).predictor(scenario, match.config)
    kit = winprob.kit(game)
    live = [s for s in states if not game.is_terminal(s)]
    once_us = np.array([_fastest_us(predict, s, 1) for s in live])
    eval_us = np.array([_fastest_us(predict, s, repeat) for s in live])
    features_us = np.array([_fastest_us(kit.features, s, repeat) for s in live])
    rng = TickRng(0)
    step_us = []
    for prev, record in zip(states, keep.records):
        tick = game.tick(prev)
        joint = record.joint
        step_us.append(_fastest_us(lambda s, joint=joint, tick=tick: game.step(s, joint, rng.for_tick(tick)), prev,
                                   max(1, repeat // 4)))
    return {
        "ticks": len(live),
        "eval_us_p50": round(float(np.percentile(eval_us, 50)), 2),
        "eval_us_p99": round(float(np.percentile(eval_us, 99)), 2),
        "eval_once_us_p99": round(float(np.percentile(once_us, 99)), 2),
        "features_us_p50": round(float(np.percentile(features_us, 50)), 2),
        "step_us_p50": round(float(np.percentile(step_us, 50)), 2),
        "step_us_p99": round(float(np.percentile(step_us, 99)), 2),
        "eval_over_step_p50": round(float(np.percentile(eval_us, 50) / np.percentile(step_us, 50)), 3),
        "_eval_us": eval_us,
        "_once_us": once_us,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=20, help="timings per state; the fastest is kept (default 20)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cases: dict[str, dict[str, Any]] = {}
    for game_name in ("rts", "soccer"):
        for scenario in get_game(game_name).scenarios():
            cases[f"{game_name}_{scenario}"] = measure(game_name, scenario, args.repeat)
    every = np.concatenate([case.pop("_eval_us") for case in cases.values()])
    once = np.concatenate([case.pop("_once_us") for case in cases.values()])
    figures = {
        "eval_us_p50": round(float(np.percentile(every, 50)), 2),
        "eval_us_p99": round(float(np.percentile(every, 99)), 2),
        "eval_us_max": round(float(every.max()), 2),
        "eval_once_us_p99": round(float(np.percentile(once, 99)), 2),
        "target_eval_us_p99": 50.0,
        "cases": cases,
    }
    if args.json:
        print(json.dumps(figures))
        return
    print(f"win-probability evaluation per tick: p50 {figures['eval_us_p50']} us, p99 {figures['eval_us_p99']} us "
          f"(target p99 <= 50 us), max {figures['eval_us_max']} us; timed once each, p99 {figures['eval_once_us_p99']} us")
    for key, case in cases.items():
        print(f"  {key:20} {case['ticks']:4d} ticks  eval p50 {case['eval_us_p50']:6.2f} p99 {case['eval_us_p99']:6.2f} us"
              f"  (features p50 {case['features_us_p50']:6.2f})  engine step p50 {case['step_us_p50']:7.2f}"
              f" p99 {case['step_us_p99']:7.2f} us  eval/step {case['eval_over_step_p50']}")


if __name__ == "__main__":
    main()
