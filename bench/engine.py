"""Engine throughput: ticks per second of each game and scenario with random legal actions.

Single process, no sinks, no teams: the joint action is drawn from the legal-action masks with
vectorised numpy (its cost is included).  Each figure is the median of --runs runs of at least
--seconds seconds.  `python bench/engine.py --json` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.games import TickRng, get_game  # noqa: E402

CASES = {
    "rts_10v10_ticks_per_s": ("rts", "10v10"),
    "rts_10v13_ticks_per_s": ("rts", "10v13"),
    "soccer_4v4_ticks_per_s": ("soccer", "4v4"),
    "soccer_8v8_ticks_per_s": ("soccer", "8v8"),
}


def ticks_per_second(game_name: str, scenario: str, seconds: float, seed: int) -> float:
    game = get_game(game_name)
    config = game.make_config(scenario)
    rng = np.random.default_rng(seed)
    tick_rng = TickRng(seed)
    state = game.initial_state(config, seed)
    ticks = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(200):
            if game.is_terminal(state):
                seed += 1
                state = game.initial_state(config, seed)
                tick_rng = TickRng(seed)
            mask = game.legal_actions(state)
            picks = (rng.random(mask.shape[0]) * mask.sum(axis=1)).astype(np.int64)
            joint = (mask.cumsum(axis=1) <= picks[:, None]).sum(axis=1)
            state, _ = game.step(state, joint, tick_rng.for_tick(game.tick(state)))
            ticks += 1
        now = time.perf_counter()
        if now >= deadline:
            return ticks / (now - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of one run (default 5)")
    parser.add_argument("--runs", type=int, default=3, help="runs per case; the median is reported (default 3)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = {}
    for key, (game, scenario) in CASES.items():
        runs = [ticks_per_second(game, scenario, args.seconds, seed) for seed in range(args.runs)]
        figures[key] = round(statistics.median(runs), 1)
        if not args.json:
            print(f"{key:26s} {figures[key]:10.0f}  (runs: {', '.join(f'{r:.0f}' for r in runs)})")
    figures["floors"] = {"rts_10v10_ticks_per_s": 10_000, "soccer_4v4_ticks_per_s": 20_000}
    figures["rts_10v10_vs_floor"] = round(figures["rts_10v10_ticks_per_s"] / 10_000, 2)
    figures["soccer_4v4_vs_floor"] = round(figures["soccer_4v4_ticks_per_s"] / 20_000, 2)
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"ratios to the floors: rts {figures['rts_10v10_vs_floor']}x, soccer {figures['soccer_4v4_vs_floor']}x")


if __name__ == "__main__":
    main()
