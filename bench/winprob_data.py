"""Record the matches the win-probability models are fitted and evaluated on.

Plays every ordered pairing of a game's teams (built-ins, random and the shipped trained teams) on
every packaged scenario of the game, round after round, headless and in this one process, and
writes each match's replay to ``OUT/<scenario>/<split>/``: every ``--train-every``-th round (default
2: the even rounds) to ``train``, the others to ``test``, so both splits cover every pairing evenly
and a killed run keeps balanced data.  A team
that cannot play a side of a scenario (a trained team whose weights fit another squad size
forfeits at once) is probed once and left out of that side.  Seeds are ``round * 1000 + k``, so a
run is a pure function of its arguments; a match whose replay exists is skipped, so running the
same command again continues a killed run.

    nice -n 19 python bench/winprob_data.py --game soccer --rounds 12 --split train --out runs/winprob/soccer
    nice -n 19 python bench/winprob_data.py --game soccer --start-round 12 --rounds 61 --split test --out runs/winprob/soccer

(docs/winprob.md has the commands that recorded the shipped models' data).

Run it niced, one at a time: it uses one core for as long as it runs.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.games import get_game
from arena.match import TimeBudget
from arena.matches import play_match
from replays import ReplayWriter

TEAMS = {
    "rts": ("random", "scripted", "aggressive", "defensive", "unpredictable", "cgrl:rts_10v10"),
    "soccer": ("random", "scripted", "aggressive", "defensive", "cgrl:soccer_4v4"),
}
TRUSTED = TimeBudget(enforce=False)
"""The built-in and shipped teams are trusted: call them inline, without worker threads."""


def playable(game: str, scenario: str, team: str, side: int) -> bool:
    """Whether `team` plays `side` of `scenario` without faulting (probed on a 3-tick match)."""
    teams = ["random", "random"]
    teams[side] = team
    result = play_match(game, teams, scenario=scenario, seed=0, budget=TRUSTED, overrides={"max_ticks": 3})
    return result["end_reason"] != "forfeit"


def pairings(game: str, scenario: str) -> list[tuple[str, str]]:
    sides = [[t for t in TEAMS[game] if playable(game, scenario, t, side)] for side in (0, 1)]
    return list(itertools.product(sides[0], sides[1]))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--game", required=True, choices=sorted(TEAMS))
    parser.add_argument("--scenarios", nargs="+", help="default: every packaged scenario of the game")
    parser.add_argument("--rounds", type=int, required=True, help="rounds of every pairing on every scenario")
    parser.add_argument("--start-round", type=int, default=0)
    parser.add_argument("--train-every", type=int, default=2, help="round r is for training when r %% K == 0 (default 2)")
    parser.add_argument("--split", choices=("train", "test"), help="put every round in this split instead")
    parser.add_argument("--out", required=True, help="the data folder (it gets <scenario>/<train|test>/)")
    args = parser.parse_args()
    scenarios = args.scenarios or list(get_game(args.game).scenarios())
    schedule = {scenario: pairings(args.game, scenario) for scenario in scenarios}
    for scenario, pairs in schedule.items():
        print(f"{scenario}: {len(pairs)} pairings", file=sys.stderr)
    started = time.perf_counter()
    played = 0
    for round_index in range(args.start_round, args.rounds):
        split = args.split or ("train" if round_index % args.train_every == 0 else "test")
        for scenario, pairs in schedule.items():
            folder = Path(args.out) / scenario / split
            for k, teams in enumerate(pairs):
                seed = round_index * 1000 + k
                name = f"{scenario}_seed{seed}"
                if (folder / f"{name}.mcap").exists():
                    continue
                play_match(args.game, teams, scenario=scenario, seed=seed, budget=TRUSTED,
                           sinks=[ReplayWriter(folder, name=name, scene_hz=0, events_as_log=False)])
                played += 1
        print(f"round {round_index} done: {played} matches in {time.perf_counter() - started:.0f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
