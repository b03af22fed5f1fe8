"""Win-probability evaluation cost: microseconds per tick of the shipped models, beside the engine's step.

For every packaged scenario, plays one headless match (`scripted` against `aggressive`, seed 0),
keeps every tick's state, then times the shipped model's predictor on each non-final state (the
features, the team prior when the model reads one, and the model: what a live match adds per
tick), in order as the match loop calls it, and, as the reference measured in the same run, the
engine's own `step` of the same ticks.  The match is fed `--repeat` times, each time to a new
predictor, and each tick's fastest time kept (one evaluation is some microseconds: the minimum
drops the timer's and the scheduler's noise, the percentiles over states keep the spread between
states; `eval_once_us_p99` is the first feeding's, noise included).  Prints the
figures, or one JSON object with `--json`; `eval_us_p99` is over every timed state of every
scenario (target: at most 50).  `summary_us_*` is the rest of what the loop adds per tick for its
result's summary (`arena.match.summary`: statistics and the probability series), timed once per tick.

`lateness`: live matches' tick lateness with the probability in their frames (`with_*`) and, as
the reference in the same run, the same matches without it (`MatchSetup(win_prob=False)`,
`without_*`): real-time matches (`--tps`, default 50 ticks/s; the loop's thread under real-time
scheduling where granted, as the server's match processes run) of RTS 10 v 13 and soccer 4 v 4,
`scripted` against `aggressive` on their worker threads, interleaved round by round, the order
alternating; each match stops after `--lateness-ticks` ticks.  `--lateness-rounds 0` skips it.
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
from arena.match.realtime import request_realtime
from arena.match.summary import MatchSummary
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


class _StopAfter:
    """A sink that stops its match after `ticks` ticks."""

    def __init__(self, ticks: int) -> None:
        self.ticks = ticks
        self.seen = 0
        self.match: Any = None

    def start(self, header: dict[str, Any]) -> None:
        pass

    def take_tick(self, record: TickRecord) -> None:
        self.seen += 1
        if self.seen >= self.ticks:
            self.match.stop()

    def finish(self, result: dict[str, Any]) -> None:
        return None


def _feed_us(make: Any, states: list[Any], repeat: int) -> np.ndarray:
    """Microseconds of each call of a new predictor fed the match in order, per state: the fastest
    of `repeat` feedings (one row per feeding)."""
    times = np.empty((repeat, len(states)))
    for round_ in range(repeat):
        predict = make()
        for i, state in enumerate(states):
            start = time.perf_counter_ns()
            predict(state)
            times[round_, i] = (time.perf_counter_ns() - start) / 1000.0
    return times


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
    model = winprob.shipped(game_name)
    live = [i for i, s in enumerate(states) if not game.is_terminal(s)]
    fed = _feed_us(lambda: model.predictor(scenario, match.config, teams=match.specs), states, repeat)[:, live]
    once_us, eval_us = fed[0], fed.min(axis=0)
    # The features alone (the kit's function of a state, timed the same way, without the model).
    describe = winprob.kit(game).features
    features_us = _feed_us(lambda: describe, states, repeat)[:, live].min(axis=0)
    rng = TickRng(0)
    step_us = []
    for prev, record in zip(states, keep.records):
        tick = game.tick(prev)
        joint = record.joint
        step_us.append(_fastest_us(lambda s, joint=joint, tick=tick: game.step(s, joint, rng.for_tick(tick)), prev,
                                   max(1, repeat // 4)))
    summary = MatchSummary(game, match.config, first, model.predictor(scenario, match.config, teams=match.specs)(first))
    summary_us = []
    for record in keep.records:
        tick, win_prob = game.tick(record.state), record.win_prob
        start = time.perf_counter_ns()
        summary.add(tick, record.events, win_prob)
        summary_us.append((time.perf_counter_ns() - start) / 1000.0)
    return {
        "ticks": len(live),
        "eval_us_p50": round(float(np.percentile(eval_us, 50)), 2),
        "eval_us_p99": round(float(np.percentile(eval_us, 99)), 2),
        "eval_once_us_p99": round(float(np.percentile(once_us, 99)), 2),
        "features_us_p50": round(float(np.percentile(features_us, 50)), 2),
        "step_us_p50": round(float(np.percentile(step_us, 50)), 2),
        "step_us_p99": round(float(np.percentile(step_us, 99)), 2),
        "eval_over_step_p50": round(float(np.percentile(eval_us, 50) / np.percentile(step_us, 50)), 3),
        "summary_us_p50": round(float(np.percentile(summary_us, 50)), 2),
        "summary_us_p99": round(float(np.percentile(summary_us, 99)), 2),
        "_eval_us": eval_us,
        "_once_us": once_us,
    }


def lateness(rounds: int, ticks: int, tps: float) -> dict[str, Any]:
    """Tick lateness of real-time matches with and without the probability in their frames."""
    samples: dict[bool, list[float]] = {True: [], False: []}
    for round_ in range(rounds):
        for game_name, scenario in (("rts", "10v13"), ("soccer", "4v4")):
            for with_prob in ((True, False) if round_ % 2 == 0 else (False, True)):
                stopper = _StopAfter(ticks)
                setup = MatchSetup(game=game_name, teams=TEAMS, scenario=scenario, seed=round_, ticks_per_second=tps,
                                   win_prob=with_prob)
                match = stopper.match = new_match(setup, [stopper])
                assert (match.win_prob_model is not None) == with_prob, "the shipped model fits the packaged scenario"
                match.run()
                samples[with_prob] += list(match.health().lateness_ms)[1:]  # the first tick waits on nothing
    figures: dict[str, Any] = {"tps": tps, "rounds": rounds, "ticks_per_match": ticks}
    for with_prob, name in ((True, "with"), (False, "without")):
        values = np.array(samples[with_prob])
        figures[f"{name}_ticks"] = len(values)
        figures[f"{name}_ms_p50"] = round(float(np.percentile(values, 50)), 3)
        figures[f"{name}_ms_p99"] = round(float(np.percentile(values, 99)), 3)
        figures[f"{name}_ms_max"] = round(float(values.max()), 3)
    figures["p99_with_over_without"] = round(figures["with_ms_p99"] / max(figures["without_ms_p99"], 1e-3), 2)
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=20, help="timings per state; the fastest is kept (default 20)")
    parser.add_argument("--lateness-rounds", type=int, default=3, help="rounds of live matches (default 3; 0 skips)")
    parser.add_argument("--lateness-ticks", type=int, default=100, help="ticks per live match (default 100)")
    parser.add_argument("--tps", type=float, default=50.0, help="the live matches' ticks per second (default 50)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    cases: dict[str, dict[str, Any]] = {}
    for game_name in ("rts", "soccer"):
        for scenario in get_game(game_name).scenarios():
            cases[f"{game_name}_{scenario}"] = measure(game_name, scenario, args.repeat)
    every = np.concatenate([case.pop("_eval_us") for case in cases.values()])
    once = np.concatenate([case.pop("_once_us") for case in cases.values()])
    figures: dict[str, Any] = {
        "eval_us_p50": round(float(np.percentile(every, 50)), 2),
        "eval_us_p99": round(float(np.percentile(every, 99)), 2),
        "eval_us_max": round(float(every.max()), 2),
        "eval_once_us_p99": round(float(np.percentile(once, 99)), 2),
        "target_eval_us_p99": 50.0,
        "cases": cases,
    }
    if args.lateness_rounds > 0:
        figures["realtime"] = request_realtime()
        figures["lateness"] = lateness(args.lateness_rounds, args.lateness_ticks, args.tps)
    if args.json:
        print(json.dumps(figures))
        return
    print(f"win-probability evaluation per tick: p50 {figures['eval_us_p50']} us, p99 {figures['eval_us_p99']} us "
          f"(target p99 <= 50 us), max {figures['eval_us_max']} us; timed once each, p99 {figures['eval_once_us_p99']} us")
    for key, case in cases.items():
        print(f"  {key:20} {case['ticks']:4d} ticks  eval p50 {case['eval_us_p50']:6.2f} p99 {case['eval_us_p99']:6.2f} us"
              f"  (features p50 {case['features_us_p50']:6.2f})  engine step p50 {case['step_us_p50']:7.2f}"
              f" p99 {case['step_us_p99']:7.2f} us  eval/step {case['eval_over_step_p50']}"
              f"  summary p50 {case['summary_us_p50']:5.2f} p99 {case['summary_us_p99']:6.2f} us")
    if "lateness" in figures:
        late = figures["lateness"]
        print(f"live tick lateness at {late['tps']:g} ticks/s (real-time scheduling: {figures['realtime']}): with the "
              f"probability p50 {late['with_ms_p50']} p99 {late['with_ms_p99']} max {late['with_ms_max']} ms "
              f"({late['with_ticks']} ticks); without p50 {late['without_ms_p50']} p99 {late['without_ms_p99']} max "
              f"{late['without_ms_max']} ms ({late['without_ticks']} ticks); p99 ratio {late['p99_with_over_without']}")


if __name__ == "__main__":
    main()
