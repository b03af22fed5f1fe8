"""Soccer's end-of-match statistics, per player and per team, folded from a match's events.

The team figures are the rules' own `Soccer.statistics` (possession counted from the ball's
changes of team, passes completed, shots, tackles attempted and won, interceptions, steals), with
possession also as a share of the ticks; the players' figures count the same events by the unit
they name.
"""

from __future__ import annotations

from typing import Any

from arena.games.base import Event
from arena.games.soccer.config import SoccerConfig
from arena.games.soccer.rules import Soccer, SoccerState

NOTABLE_EVENTS = frozenset({"goal"})
"""The events a timeline marks and a turning point names."""

_PLAYER_COUNTS = ("goals", "shots", "passes", "tackles", "tackles_won", "steals", "interceptions")
_TEAM_COUNTS = ("goals", "shots", "passes", "tackles", "tackles_won", "steals", "interceptions")


class MatchStats:
    """Per-player and per-team figures of one match: `add` each tick's events, then `summary()`."""

    def __init__(self, game: Soccer, config: SoccerConfig, state: SoccerState):
        self.rules = game
        self.teams = [int(t) for t in self.rules.unit_teams(config).tolist()]
        self.players = [dict.fromkeys(_PLAYER_COUNTS, 0) for _ in self.teams]
        self.team_stats: dict[str, Any] | None = None

    def add(self, events: list[Event]) -> None:
        """Fold one tick's events in (call once per tick, in order)."""
        self.team_stats = self.rules.statistics(events, self.team_stats)
        players = self.players
        for event in events:
            kind = event["type"]
            unit = event.get("unit")
            if not isinstance(unit, int) or not 0 <= unit < len(players):
                continue
            if kind == "goal":
                players[unit]["goals"] += 1
            elif kind == "shot":
                players[unit]["shots"] += 1
            elif kind == "pass":
                players[unit]["passes"] += 1
            elif kind == "tackle":
                players[unit]["tackles"] += 1
                players[unit]["tackles_won"] += bool(event.get("success"))
            elif kind == "steal":
                players[unit]["steals"] += 1
            elif kind == "interception":
                by = event.get("by")
                if isinstance(by, int) and 0 <= by < len(players):
                    players[by]["interceptions"] += 1

    def summary(self) -> dict[str, Any]:
        """``{"units": [...], "teams": [...]}``: per player (id order) and per team, goals, shots,
        passes completed, tackles (attempted, won), steals, interceptions; per team also
        possession in ticks and as a percentage (null before the ball has been held)."""
        stats = self.team_stats or self.rules.statistics([], None)
        possession = stats["possession"]
        held = sum(possession)
        units = [{"unit": unit, "team": team, **counts} for unit, (counts, team) in enumerate(zip(self.players, self.teams))]
        teams = []
        for team in (0, 1):
            teams.append({"team": team, **{key: stats[key][team] for key in _TEAM_COUNTS},
                          "possession_ticks": possession[team],
                          "possession_pct": round(100.0 * possession[team] / held, 1) if held else None})
        return {"units": units, "teams": teams}
