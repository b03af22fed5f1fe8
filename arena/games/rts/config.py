"""The parameters of the tactical RTS (`rts_v1`).  Scenarios override them; nothing hard-codes them."""

from __future__ import annotations

from dataclasses import dataclass

from arena.games.base import ConfigError
from arena.games.config import FrozenMap, freeze_fields, param


@dataclass(frozen=True)
class UnitType:
    """One kind of unit: its hit points and weapon."""

    max_hp: int = param(40, "hit points of a fresh unit", min=1, max=10_000)
    damage: int = param(6, "hit points a shot removes from its target", min=0, max=10_000)
    range: float = param(16.0, "firing range: Euclidean distance in cells", min=0.0, max=10_000.0)
    cooldown: int = param(3, "ticks after a shot before the weapon is ready again", min=1, max=10_000)

    def __post_init__(self) -> None:
        freeze_fields(self)


@dataclass(frozen=True)
class Squad:
    """One team's units and where they start."""

    count: int = param(10, "number of units in the squad", min=1, max=10_000)
    unit: str = param("marine", "the unit type: a key of `unit_types`")
    spawn: tuple[int, int, int, int] = param(
        (60, 100, 20, 40), "spawn box: x, y of its north-west cell, width, height (cells)", min=0
    )

    def __post_init__(self) -> None:
        freeze_fields(self)


MARINE = UnitType()
SUPER_MARINE = UnitType(max_hp=60, damage=9)


@dataclass(frozen=True)
class RtsConfig:
    """Every rule parameter of the tactical RTS."""

    width: int = param(240, "map width in cells (x grows east)", min=1, max=4096)
    height: int = param(240, "map height in cells (y grows south)", min=1, max=4096)
    max_ticks: int = param(500, "the game ends after this many ticks", min=1, max=1_000_000)
    unit_types: FrozenMap[str, UnitType] = param(
        FrozenMap({"marine": MARINE, "super_marine": SUPER_MARINE}), "unit types by name"
    )
    squads: tuple[Squad, Squad] = param(
        (Squad(10, "marine", (60, 100, 20, 40)), Squad(10, "marine", (160, 100, 20, 40))),
        "the two teams: team 0 (west) then team 1 (east)",
    )
    reward_hp_scale: float = param(40.0, "damage is divided by this in the default rewards", min=1e-9)
    win_bonus: float = param(10.0, "terminal reward: +bonus to the winner, -bonus to the loser", min=0.0)

    def __post_init__(self) -> None:
        freeze_fields(self)

    def validate(self) -> None:
        """Checks across fields: known unit types, spawn boxes on the map with room for the squad."""
        taken: set[tuple[int, int]] = set()
        for team, squad in enumerate(self.squads):
            where = f"squads[{team}]"
            if squad.unit not in self.unit_types:
                raise ConfigError(f"{where}.unit", f"unknown unit type {squad.unit!r} (known: {', '.join(self.unit_types)})")
            x, y, w, h = squad.spawn
            if w < 1 or h < 1:
                raise ConfigError(f"{where}.spawn", "width and height must be >= 1")
            if x + w > self.width or y + h > self.height:
                raise ConfigError(f"{where}.spawn", f"box {squad.spawn} leaves the {self.width} x {self.height} map")
            cells = {(cx, cy) for cx in range(x, x + w) for cy in range(y, y + h)} - taken
            if squad.count > len(cells):
                raise ConfigError(f"{where}.count", f"{squad.count} units do not fit in {len(cells)} free spawn cells")
            taken |= cells
        n = sum(s.count for s in self.squads)
        if n > 10_000:
            raise ConfigError("squads", f"{n} units in all: at most 10000")
