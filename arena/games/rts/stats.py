"""The RTS's end-of-match statistics, per unit and per team, folded from a match's events.

Every shot lands (the rules have no misses), so a shot "hits" when its target still had hit points
when it struck: all of a tick's shots land at once, in the order of the events, and a shot at a
unit that the tick's earlier shots already killed is wasted.  Damage dealt counts only the hit
points a shot took (not its overkill); the kill goes to the shot that took the last of them.
"""

from __future__ import annotations

from typing import Any

from arena.games.base import Event
from arena.games.rts.config import RtsConfig
from arena.games.rts.rules import Rts, RtsState

NOTABLE_EVENTS = frozenset({"death"})
"""The events a timeline marks and a turning point names."""

_COUNTS = ("damage_dealt", "damage_taken", "kills", "shots", "hits")


class MatchStats:
    """Per-unit and per-team figures of one match: `add` each tick's events, then `summary()`."""

    def __init__(self, game: Rts, config: RtsConfig, state: RtsState):
        self.teams = state.static.team_list
        self.unit_types = state.static.unit_type
        self.hp = state.hp.tolist()
        self.units = [dict.fromkeys(_COUNTS, 0) for _ in self.teams]

    def add(self, events: list[Event]) -> None:
        """Fold one tick's events in (call once per tick, in order)."""
        hp, units = self.hp, self.units
        for event in events:
            if event["type"] != "shot":
                continue
            shooter, target, damage = event["unit"], event["target"], int(event["damage"])
            units[shooter]["shots"] += 1
            left = hp[target]
            if left <= 0:
                continue
            taken = min(damage, left)
            hp[target] = left - taken
            units[shooter]["hits"] += 1
            units[shooter]["damage_dealt"] += taken
            units[target]["damage_taken"] += taken
            if hp[target] == 0:
                units[shooter]["kills"] += 1

    def summary(self) -> dict[str, Any]:
        """``{"units": [...], "teams": [...]}``: per unit (id order) and per team, damage dealt and
        taken, kills, shots, hits, hit rate (hits / shots, null without a shot) and survival."""
        units = []
        for unit, (counts, team) in enumerate(zip(self.units, self.teams)):
            units.append({"unit": unit, "team": team, "type": self.unit_types[unit], **counts,
                          "hit_rate": _rate(counts["hits"], counts["shots"]), "alive": self.hp[unit] > 0})
        teams = []
        for team in (0, 1):
            mine = [u for u in units if u["team"] == team]
            totals = {key: sum(u[key] for u in mine) for key in _COUNTS}
            teams.append({"team": team, **totals, "hit_rate": _rate(totals["hits"], totals["shots"]),
                          "alive": sum(u["alive"] for u in mine), "units": len(mine)})
        return {"units": units, "teams": teams}


def _rate(part: int, whole: int) -> float | None:
    return round(part / whole, 4) if whole else None
