"""`random`: a uniformly random legal action per unit per tick (any game)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.registry import ANY_GAME, register_team
from ai.team import MatchInfo, Team


@register_team("random", games=(ANY_GAME,))
class RandomTeam(Team):
    """A uniformly random legal action per unit per tick."""

    def __init__(self, seed: int | None = None):
        self.fixed_seed = seed

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.rng = np.random.default_rng(seed if self.fixed_seed is None else self.fixed_seed)

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        mask = observation["mask"]
        # Pick the k-th legal action of each row, k uniform over that row's legal count.
        counts = mask.sum(axis=1)
        picks = (self.rng.random(len(counts)) * counts).astype(np.int64)
        cumulative = mask.cumsum(axis=1)
        return (cumulative <= picks[:, None]).sum(axis=1)
