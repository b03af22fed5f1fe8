"""Grid soccer's kit: one player steered by a person, its events in words, the pitch's goals."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from arena.games.kit import Fixture, GameKit, UnitModel, is_int32

if TYPE_CHECKING:
    from arena.games.batch import BatchGame

DIRECTIONS = ("N", "E", "S", "W")
TEAM_RGB = ((0.20, 0.45, 0.95), (0.90, 0.25, 0.20))


class SoccerKit(GameKit):
    """A person steers one player (the rest are assisted) at a slower default rate."""

    controls = "avatar"
    view = "pitch"
    jump_events = ("goal",)
    team_notes = ("attacks →", "← attacks")
    ticks_per_second = 5.0
    unit_name_template = "{team} {id}"
    scene_ground = (0.16, 0.30, 0.16)
    event_rules: ClassVar[Mapping[str, Any]] = {
        "pass": {"variants": [{"text": "pass {@unit} → {@to}"}]},
        "interception": {"variants": [{"text": "{@by} intercepted a pass from {@unit}"}]},
        "shot": {"variants": [
            {"when": {"result": "goal"}, "text": None},  # the goal line says it
            {"when": {"result": "blocked"}, "text": "shot by {@unit} ({distance|?} out) blocked by {@by}"},
            {"when": {"result": "miss"}, "text": "shot by {@unit} ({distance|?} out) missed"},
            {"when": {"result": "out_of_range"}, "text": "shot by {@unit} ({distance|?} out) out of range"},
            {"text": "shot by {@unit} ({distance|?} out) {result}"},
        ]},
        "tackle": {"variants": [{"when": {"success": True}, "text": "{@unit} tackles {@target} and wins the ball"},
                                {"text": "{@unit} tackles {@target}, no luck"}]},
        "steal": {"variants": [{"text": "{@unit} steals the ball from {@from}"}]},
        "goal": {"variants": [{"has": ["how"], "text": "goal by {@unit} ({how})"}, {"text": "goal by {@unit}"}]},
        "kickoff": {"variants": [{"text": "kick-off {#team}"}]},
        "invalid_action": {"variants": [{"text": "invalid action by {@unit}"}]},
    }

    def batch_engine(self) -> type[BatchGame[Any, Any]]:
        """`SoccerBatch` (imported here: it loads numba when installed)."""
        from arena.games.soccer.batch import SoccerBatch

        return SoccerBatch

    def validate_command(self, command: Any) -> str | None:
        """``input`` (a held direction or null), ``kick`` (shoot, or pass to a mate), ``switch`` player."""
        kind = command["type"]
        if kind == "input":
            direction = command.get("direction")
            valid = direction is None or (isinstance(direction, str) and direction in DIRECTIONS)
            return None if valid else "direction must be N, E, S, W or null"
        if kind == "kick":
            if command.get("action") == "shoot":
                return None
            if command.get("action") == "pass" and is_int32(command.get("to")):
                return None
            return "a kick is {\"action\": \"shoot\"} or {\"action\": \"pass\", \"to\": unit id}"
        if kind == "switch":
            unit = command.get("unit")
            return None if unit is None or is_int32(unit) else "switch needs a unit id or null"
        return f"unknown soccer command {kind[:30]!r} (known: input, kick, switch)"

    def units(self, header: Mapping[str, Any]) -> list[UnitModel]:
        """Players numbered from 0 within each team."""
        teams = [int(t) for t in header.get("unit_teams") or []]
        per_team = int((header.get("config") or {}).get("players") or len(teams) // 2 or 1)
        return [UnitModel(i, t, index=i - t * per_team) for i, t in enumerate(teams)]

    def scene_fixtures(self, config: Any, width: int, height: int) -> list[Fixture]:
        """The goal mouths, each in the colour of the team that defends it (team 0 the west)."""
        goal_width = getattr(config, "goal_width", 0)
        if not goal_width:
            return []
        centre = (height - goal_width) // 2 + goal_width / 2
        return [Fixture(-0.5, centre, 0.25, 1, goal_width, 0.5, (*TEAM_RGB[0], 0.6)),
                Fixture(width + 0.5, centre, 0.25, 1, goal_width, 0.5, (*TEAM_RGB[1], 0.6))]
