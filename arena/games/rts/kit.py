"""The RTS's kit: orders to marines, its events in words, living units as the score."""

from __future__ import annotations

from collections.abc import Mapping
from typing import TYPE_CHECKING, Any, ClassVar

from arena.games.kit import GameKit, UnitModel, is_int32
from arena.games.rts.rules import TARGETED_HOLD

if TYPE_CHECKING:
    from arena.games.batch import BatchGame

ORDERS = ("move", "attack", "hold", "stop")
MAX_UNITS_PER_ORDER = 64


class RtsKit(GameKit):
    """Human seats give orders to selected units; the score is the units alive."""

    controls = "orders"
    view = "squads"
    ticks_per_second = 10.0
    score_label = "alive"
    jump_events = ("death",)
    targeted_hold = TARGETED_HOLD
    event_rules: ClassVar[Mapping[str, Any]] = {
        "death": {"collect": {"as": "killers", "type": "shot", "key": "target", "value": "unit"},
                  "variants": [{"has": ["killers"], "text": "{@killers} killed {@unit}"},
                               {"text": "{@unit} died"}]},
        "invalid_action": {"tally": True, "variants": [{"text": "{count} invalid action{s} by {#team}"}]},
    }

    def batch_engine(self) -> type[BatchGame[Any, Any]]:
        """`RtsBatch` (imported here: it loads numba when installed)."""
        from arena.games.rts.batch import RtsBatch

        return RtsBatch

    def validate_command(self, command: Any) -> str | None:
        """An ``order`` (``move`` to x, y; ``attack`` a target; ``hold``; ``stop``) to 1..64 units."""
        kind = command["type"]
        if kind != "order":
            return f"unknown rts command {kind[:30]!r} (known: order)"
        units = command.get("units")
        if not (isinstance(units, list) and 0 < len(units) <= MAX_UNITS_PER_ORDER and all(is_int32(u) for u in units)):
            return f"units must be a list of 1 to {MAX_UNITS_PER_ORDER} unit ids"
        order = command.get("order")
        if order not in ORDERS:
            return f"order must be one of {', '.join(ORDERS)}"
        if order == "move" and not (is_int32(command.get("x")) and is_int32(command.get("y"))):
            return "a move order needs integer x and y"
        if order == "attack" and not is_int32(command.get("target")):
            return "an attack order needs an integer target"
        return None

    def units(self, header: Mapping[str, Any]) -> list[UnitModel]:
        """Units in squad order, each with its type's hit points and weapon."""
        config = header.get("config") or {}
        teams = [int(t) for t in header.get("unit_teams") or []]
        types = config.get("unit_types") or {}
        units: list[UnitModel] = []
        for squad in config.get("squads") or []:
            kind = str(squad.get("unit", "marine"))
            spec = types.get(kind) or {}
            for k in range(int(squad.get("count", 0))):
                if len(units) == len(teams):
                    break
                uid = len(units)
                units.append(UnitModel(uid, teams[uid], kind, k, max_hp=int(spec.get("max_hp", 40)),
                                       range=float(spec.get("range", 16.0)), damage=spec.get("damage"),
                                       reload=spec.get("cooldown"), is_super=kind != "marine"))
        units += [UnitModel(i, teams[i], index=i, max_hp=40, range=16.0) for i in range(len(units), len(teams))]
        return units
