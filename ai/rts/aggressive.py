"""`aggressive`: every marine walks to its nearest enemy and holds to shoot once in range."""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.registry import register_team
from ai.rts.tactics import HOLD, View, step_toward
from ai.team import Team


@register_team("aggressive", games=("rts",))
class AggressiveTeam(Team):
    """Every marine walks to its nearest enemy and holds to shoot once in range."""

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        view = View.of(observation)
        if len(view.me) == 0 or len(view.foe) == 0:
            return np.zeros(len(view.units), dtype=np.int64)
        near = view.nearest_foe()
        rows = np.arange(len(view.me))
        actions = step_toward(view, view.fx[near], view.fy[near])
        actions[view.in_range[rows, near]] = HOLD
        return view.full(actions)
