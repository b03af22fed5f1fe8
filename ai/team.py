"""The Team interface: what every controller implements, from `random` to a human or a learner.

A match calls, for each team: `reset(info, seed)` once, then every tick `act(observation)`
(which returns one action per unit of the team, in the order of ``observation["units"]``, or a
dict ``{unit_id: action}``), `reward(...)` after the tick for teams that learn, and `end(result)`
once.  A team sees observations and its `MatchInfo`, never the engine's internals.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

Actions = Sequence[int] | np.ndarray | Mapping[int, int]
"""What `Team.act` returns: one int per own unit (observation order), or ``{unit_id: action}``."""


@dataclass(frozen=True)
class MatchInfo:
    """What a team knows about the match it is about to play."""

    game: str
    """The game's family name, ``"rts"`` or ``"soccer"``."""
    rules: str
    """The exact rules version, e.g. ``"rts_v1"``."""
    scenario: str
    config: Any
    """The game's config object (a frozen dataclass)."""
    team: int
    """This team's side: 0 or 1."""
    units: tuple[int, ...]
    """This team's unit ids, in the order `act` answers them."""
    num_actions: int
    action_names: tuple[str, ...]
    opponent: str = ""
    """The opponent's spec string, when known."""
    extra: dict[str, Any] = field(default_factory=dict)


class Team(ABC):
    """Base class of every controller.  Subclasses override `act`, and `reset` when they keep state.

    `spec` is the spec string the team was built from (set by the registry) and names it in
    results and replays.
    """

    spec: str = ""
    learns: bool = False
    """True for teams that want `reward` calls."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        """Prepare for a new match; `seed` is this team's own seed for the match."""
        self.info = info

    @abstractmethod
    def act(self, observation: dict[str, Any]) -> Actions:
        """The team's actions for this tick."""

    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        """After each tick, for teams with `learns`: the default rewards of the game."""

    def end(self, result: dict[str, Any]) -> None:
        """The match is over; `result` is the match result as plain data."""

    def close(self) -> None:
        """Free what the team holds (processes, threads); called once, even after a fault."""
