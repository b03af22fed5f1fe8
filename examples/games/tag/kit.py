"""Grid tag's kit: its events in words, and the generic scene (home halves, back edges, players)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from arena.games.base import ConfigError
from arena.games.config import config_from_data
from arena.games.kit import Fixture, GameKit, Scene, UnitModel

from .config import TagConfig

TEAM_RGB = ((0.20, 0.45, 0.95), (0.90, 0.25, 0.20))


class TagKit(GameKit):
    """No human seats; both clients draw it with their generic scene renderer."""

    view = "scene"
    jump_events = ("crossing", "tag")
    team_notes = ("crosses →", "← crosses")
    score_label = "crossings"
    unit_name_template = "{team} {index}"
    scene_ground = (0.17, 0.18, 0.20)
    event_rules: ClassVar[Mapping[str, Any]] = {
        "tag": {"variants": [{"text": "{@unit} tags {@target}: out"}]},
        "crossing": {"variants": [{"text": "{@unit} crosses: {#team} has {score}"}]},
        "invalid_action": {"variants": [{"text": "invalid action by {@unit}"}]},
    }

    def units(self, header: Mapping[str, Any]) -> list[UnitModel]:
        """Players numbered from 0 within each team."""
        teams = [int(t) for t in header.get("unit_teams") or []]
        per_team = max(1, len(teams) // 2)
        return [UnitModel(i, t, index=i - t * per_team) for i, t in enumerate(teams)]

    def scene_fixtures(self, config: Any, width: int, height: int) -> list[Fixture]:
        """Each home half lightly tinted in its team's colour, its back edge (where the other team
        scores) more strongly."""
        half = width // 2
        fixtures = []
        for team, (left, edge) in enumerate(((0, 0), (width - half, width - 1))):
            fixtures.append(Fixture(left + half / 2, height / 2, 0.01, half, height, 0.02, (*TEAM_RGB[team], 0.14)))
            fixtures.append(Fixture(edge + 0.5, height / 2, 0.02, 1, height, 0.04, (*TEAM_RGB[team], 0.30)))
        return fixtures

    def scene(self, header: Mapping[str, Any]) -> Scene | None:
        try:
            config = config_from_data(TagConfig, dict(header.get("config") or {}))
        except ConfigError:
            return None
        fixtures = tuple(self.scene_fixtures(config, config.width, config.height))
        return Scene(config.width, config.height, self.scene_ground, fixtures,
                     labels=("blue home", "", "red home", ""), alive_field="alive")
