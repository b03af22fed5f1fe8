"""The parameters of grid tag (`tag_v1`).  Scenarios override them; nothing hard-codes them."""

from __future__ import annotations

from dataclasses import dataclass

from arena.games.base import ConfigError
from arena.games.config import param


@dataclass(frozen=True)
class TagConfig:
    """Every rule parameter of grid tag.  The defaults are the 3 v 3 scenario."""

    width: int = param(9, "field width in cells; team 0's home half is the west one", min=2, max=128)
    height: int = param(7, "field height in cells", min=1, max=128)
    players: int = param(3, "players per team", min=1, max=32)
    target_score: int = param(3, "the first team to reach the far edge this many times wins", min=1, max=1000)
    max_ticks: int = param(200, "the game ends after this many ticks", min=1, max=1_000_000)

    @property
    def half_width(self) -> int:
        """Columns of each team's home half: x < half_width for team 0, x >= width - half_width for team 1."""
        return self.width // 2

    def validate(self) -> None:
        """The players fit on their team's back edge, where they start and return after scoring."""
        if self.players > self.height:
            raise ConfigError("players", f"{self.players} players do not fit on a back edge {self.height} cells high")
