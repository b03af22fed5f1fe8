"""The tactical RTS: squads of marines on a grid (Lau 2012)."""

from arena.games import register
from arena.games.rts.config import RtsConfig, Squad, UnitType
from arena.games.rts.kit import RtsKit
from arena.games.rts.rules import ACTION_NAMES, NUM_ACTIONS, TARGETED_HOLD, Rts, RtsState

RTS_V1 = register(Rts(), RtsKit())

__all__ = ["ACTION_NAMES", "NUM_ACTIONS", "RTS_V1", "RtsKit", "TARGETED_HOLD", "Rts", "RtsConfig", "RtsState", "Squad", "UnitType"]
