"""Grid soccer for teams: Littman's (1994) grid soccer extended with passes and shots."""

from arena.games import register
from arena.games.soccer.config import SoccerConfig, auto_formation
from arena.games.soccer.kit import SoccerKit
from arena.games.soccer.rules import (
    ACTION_NAMES,
    PASS,
    SHOOT,
    Soccer,
    SoccerState,
    action_names_for,
    bresenham,
)

SOCCER_V1 = register(Soccer(), SoccerKit())

__all__ = [
    "ACTION_NAMES", "PASS", "SHOOT", "SOCCER_V1", "Soccer", "SoccerKit", "SoccerConfig", "SoccerState",
    "action_names_for", "auto_formation", "bresenham",
]
