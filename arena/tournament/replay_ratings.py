"""Rating the players of recorded matches (human games included) from a folder of replays.

Every finished replay is a result: its two team specs are the players, except that a human seat
(`human(name=alice, ...)`) is the player named after the human, so a person's games against any
agents, on the server or in the pygame window, rate that person.  Ratings are the tournaments'
(openskill with a learnt side handicap), computed in the order the matches started.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from ai.spec import SpecError, parse_spec
from arena.tournament.ratings import rate


def player_name(spec: str) -> str:
    """The rated name of a team spec: a human's own name, else the spec itself."""
    try:
        parsed = parse_spec(spec)
    except SpecError:
        return spec
    if parsed.name == "human":
        return str(parsed.kwargs.get("name", "human"))
    return spec


def rate_replays(directory: str | Path, game: str | None = None, scenario: str | None = None) -> dict[str, Any]:
    """Standings of every player in the finished replays of `directory` (of one game/scenario)."""
    import replays

    records = []
    for path in sorted(Path(directory).glob("*.mcap")):
        try:
            with replays.open(path) as replay:
                header, result = replay.header, replay.result
        except replays.ReplayError:
            continue
        if not result or (game and header.get("game") != game) or (scenario and header.get("scenario") != scenario):
            continue
        names = [player_name(spec) for spec in header["teams"]]
        winner = result.get("winner")
        records.append({"id": path.name, "start": str(header.get("start_time", "")), "teams": names,
                        "winner": None if winner is None else names[winner]})
    records.sort(key=lambda r: (r["start"], r["id"]))
    for index, record in enumerate(records):
        record["index"] = index
    names = sorted({name for record in records for name in record["teams"]})
    ratings, sides = rate(names, records)
    standings = []
    for name in names:
        played = [r for r in records if name in r["teams"]]
        wins = sum(r["winner"] == name for r in played)
        draws = sum(r["winner"] is None for r in played)
        standings.append({"team": name, "rating": round(ratings[name].mu, 3), "uncertainty": round(ratings[name].sigma, 3),
                          "wins": wins, "draws": draws, "losses": len(played) - wins - draws})
    standings.sort(key=lambda s: -(s["rating"] - 3 * s["uncertainty"]))
    return {"matches_played": len(records), "standings": standings}
