"""Match throughput: whole headless matches per hour, and where their time goes.

Plays `scripted` vs `aggressive` on RTS 10 v 10 and soccer 4 v 4, headless, in one process, with
the default enforced time budgets (each team's calls on its worker thread) and no sinks, and
reports matches per hour and the share of the time spent in the engine's step vs the teams'
decisions (the rest is the match loop: observations, validation, thread hand-offs).
`--json` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.match import TimeBudget  # noqa: E402
from arena.matches import play_match  # noqa: E402

CASES = {"rts_10v10": ("rts", "10v10"), "soccer_4v4": ("soccer", "4v4")}


def measure(game: str, scenario: str, seconds: float, teams: tuple[str, str], enforce: bool) -> dict:
    played = ticks = 0
    engine = team = total = 0.0
    start = time.perf_counter()
    while time.perf_counter() - start < seconds or played == 0:
        result = play_match(game, teams, scenario=scenario, seed=played, budget=TimeBudget(enforce=enforce))
        played += 1
        ticks += result["ticks"]
        engine += result["timing"]["engine_seconds"]
        team += result["timing"]["team_seconds"]
        total += result["timing"]["seconds"]
    elapsed = time.perf_counter() - start
    return {
        "matches_per_hour": round(played * 3600 / elapsed),
        "matches": played,
        "mean_ticks": round(ticks / played, 1),
        "engine_share": round(engine / total, 3),
        "teams_share": round(team / total, 3),
        "loop_share": round(1 - (engine + team) / total, 3),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=20.0, help="time per case (default 20)")
    parser.add_argument("--teams", nargs=2, default=["scripted", "aggressive"])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    figures = {}
    for key, (game, scenario) in CASES.items():
        figures[key] = measure(game, scenario, args.seconds, tuple(args.teams), enforce=True)
        figures[key + "_trusted_inline"] = measure(game, scenario, args.seconds / 2, tuple(args.teams), enforce=False)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, row in figures.items():
            print(f"{key:28s} " + "  ".join(f"{k}={v}" for k, v in row.items()))


if __name__ == "__main__":
    main()
