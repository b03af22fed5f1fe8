"""Round robin of the built-in teams of one game: the win/draw/loss table of every pairing.

    python bench/round_robin.py --game rts --scenarios 10v10 10v13 --matches 50 [--json]

Each pairing plays `--matches` matches per scenario: half with each side (seeds 0, 1, ... as
team 0, and the same seeds as team 1), so that spawn luck and the side cancel out.  Rates are
from the row team's perspective.  The teams are every team registered for the game (minus
`process`, which needs a command), or `--teams`.  Matches run headless without time limits
(`TimeBudget(enforce=False)`), on `--workers` processes.
"""

from __future__ import annotations

import argparse
import itertools
import json
import multiprocessing
import sys
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

EXCLUDED = {"process", "human", "cgrl", "cg", "unary", "independent"}
"""Registered teams left out by default: those that need arguments, and the learners (untrained)."""


def default_teams(game: str) -> list[str]:
    from ai.registry import list_teams

    return [e.name for e in list_teams(game) if e.name not in EXCLUDED]


def default_scenarios(game: str) -> list[str]:
    from arena.games import get_game

    return list(get_game(game).scenarios())


def play_one(job: tuple[str, str, str, str, int]) -> dict[str, Any]:
    """Play one match; returns what the table needs."""
    from arena.match import TimeBudget
    from arena.matches import play_match

    game, scenario, team0, team1, seed = job
    result = play_match(game, [team0, team1], scenario=scenario, seed=seed, budget=TimeBudget(enforce=False))
    # Per-team timing: result["timing"]["teams"] (older results kept it in result["stats"]["teams"]).
    teams = (result.get("timing") or result["stats"])["teams"]
    return {
        "scenario": scenario,
        "teams": [team0, team1],
        "seed": seed,
        "winner": result["winner"],
        "score": result["score"],
        "ticks": result["ticks"],
        "end_reason": result["end_reason"],
        "decision_ms": [t.get("decision_ms_mean", 0.0) for t in teams],
        "decision_ms_max": [t.get("decision_ms_max", 0.0) for t in teams],
    }


def jobs_for(game: str, scenarios: list[str], teams: list[str], matches: int, only: str | None) -> list[tuple]:
    jobs = []
    first_half = (matches + 1) // 2
    for scenario in scenarios:
        for a, b in itertools.combinations(teams, 2):
            if only and only not in (a, b):
                continue
            jobs += [(game, scenario, a, b, seed) for seed in range(first_half)]
            jobs += [(game, scenario, b, a, seed) for seed in range(matches - first_half)]
    return jobs


def tabulate(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate match records into per-scenario tables (row team's perspective)."""
    cells: dict = defaultdict(lambda: {"wins": 0, "draws": 0, "losses": 0, "matches": 0,
                                       "as_team": [[0, 0, 0], [0, 0, 0]]})
    timing: dict = defaultdict(lambda: [0.0, 0])  # (scenario, team) -> [sum of ms * ticks, ticks]
    timing_max: dict = defaultdict(float)
    for r in results:
        scenario = r["scenario"]
        for side in (0, 1):
            me, other = r["teams"][side], r["teams"][1 - side]
            cell = cells[(scenario, me, other)]
            cell["matches"] += 1
            outcome = 1 if r["winner"] is None else (0 if r["winner"] == side else 2)
            cell[("wins", "draws", "losses")[outcome]] += 1
            cell["as_team"][side][outcome] += 1
            timing[(scenario, me)][0] += r["decision_ms"][side] * r["ticks"]
            timing[(scenario, me)][1] += r["ticks"]
            timing_max[(scenario, me)] = max(timing_max[(scenario, me)], r["decision_ms_max"][side])
    tables: dict[str, Any] = {}
    for (scenario, me, other), cell in cells.items():
        n = cell["matches"]
        entry = {
            "matches": n,
            "win": cell["wins"] / n,
            "draw": cell["draws"] / n,
            "loss": cell["losses"] / n,
            "as_team0": dict(zip(("wins", "draws", "losses"), cell["as_team"][0])),
            "as_team1": dict(zip(("wins", "draws", "losses"), cell["as_team"][1])),
        }
        tables.setdefault(scenario, {"pairings": {}, "decision_ms": {}, "decision_ms_max": {}})
        tables[scenario]["pairings"].setdefault(me, {})[other] = entry
    for (scenario, team), (total, ticks) in timing.items():
        tables[scenario]["decision_ms"][team] = round(total / ticks, 4) if ticks else 0.0
        tables[scenario]["decision_ms_max"][team] = timing_max[(scenario, team)]
    return tables


def render(tables: dict[str, Any], teams: list[str], matches: int) -> str:
    lines = []
    for scenario, table in tables.items():
        pairings = table["pairings"]
        rows = [t for t in teams if t in pairings]
        lines.append(f"== {scenario}: win/draw/loss % of the row team, {matches} matches per pairing "
                     f"(half on each side)")
        width = max(13, *(len(t) + 2 for t in rows))
        lines.append("".ljust(width) + "".join(t.rjust(width) for t in rows)
                     + "   all opponents, W-D-L: as team 0 | as team 1")
        for me in rows:
            cells = []
            w0 = [0, 0, 0]
            w1 = [0, 0, 0]
            for other in rows:
                entry = pairings[me].get(other)
                if entry is None:
                    cells.append("-".rjust(width))
                    continue
                rates = f"{entry['win'] * 100:.0f}/{entry['draw'] * 100:.0f}/{entry['loss'] * 100:.0f}"
                cells.append(rates.rjust(width))
                for k, key in enumerate(("wins", "draws", "losses")):
                    w0[k] += entry["as_team0"][key]
                    w1[k] += entry["as_team1"][key]
            sides = f"   {'-'.join(map(str, w0))} | {'-'.join(map(str, w1))}"
            lines.append(me.ljust(width) + "".join(cells) + sides)
        ms = ", ".join(f"{t} {table['decision_ms'][t]:.3f}" for t in rows if t in table["decision_ms"])
        lines.append(f"mean decision ms per tick: {ms}")
        lines.append("")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--game", default="rts")
    parser.add_argument("--scenarios", nargs="+", help="default: every scenario of the game")
    parser.add_argument("--teams", nargs="+", help="team specs; default: every registered team but process")
    parser.add_argument("--exclude", nargs="+", default=[], help="team names to leave out of the default list")
    parser.add_argument("--only", help="play only the pairings of this team")
    parser.add_argument("--matches", type=int, default=50, help="matches per pairing and scenario")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true", help="print the tables as JSON instead of text")
    args = parser.parse_args(argv)

    teams = args.teams or [t for t in default_teams(args.game) if t not in args.exclude]
    scenarios = args.scenarios or default_scenarios(args.game)
    jobs = jobs_for(args.game, scenarios, teams, args.matches, args.only)
    started = time.perf_counter()
    if args.workers > 1:
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            results = list(pool.imap_unordered(play_one, jobs, chunksize=4))
    else:
        results = [play_one(job) for job in jobs]
    tables = tabulate(results)
    if args.json:
        print(json.dumps({"game": args.game, "matches": args.matches, "teams": teams, "tables": tables,
                          "seconds": round(time.perf_counter() - started, 1)}, indent=2))
    else:
        print(render(tables, teams, args.matches))
        print(f"{len(jobs)} matches in {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
