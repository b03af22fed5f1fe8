"""`defensive`: holds its spawn formation and shoots what comes in range; advances as a block
only after 50 ticks in which no enemy came in range of any of its marines."""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.registry import register_team
from ai.rts.tactics import DX, DY, HOLD, View, step_toward
from ai.team import MatchInfo, Team


@register_team("defensive", games=("rts",))
class DefensiveTeam(Team):
    """Holds its spawn formation and shoots what comes in range; advances as a block after 50 quiet ticks."""

    def __init__(self, patience: int = 50):
        self.patience = int(patience)

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.anchor: np.ndarray | None = None
        self.offsets: np.ndarray | None = None
        self.last_contact = 0

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        view = View.of(observation)
        if len(view.me) == 0 or len(view.foe) == 0:
            return np.zeros(len(view.units), dtype=np.int64)
        x, y = observation["x"], observation["y"]
        if self.anchor is None:
            # The formation: every marine's offset from the squad's centre at the first tick.
            self.anchor = np.array([round(float(view.mx.mean())), round(float(view.my.mean()))], dtype=np.int64)
            self.offsets = np.stack([x[view.units], y[view.units]], axis=1) - self.anchor
        tick = int(observation["tick"])
        if view.in_range.any():
            self.last_contact = tick
            return np.zeros(len(view.units), dtype=np.int64)  # everyone holds and shoots what it can
        if tick - self.last_contact >= self.patience:
            # Advance the formation one cell toward the enemy nearest to its centre.
            ax, ay = self.anchor
            best = ((view.fx - ax) ** 2 + (view.fy - ay) ** 2).argmin()
            d2 = (ax + DX - view.fx[best]) ** 2 + (ay + DY - view.fy[best]) ** 2
            a = int(d2.argmin())
            self.anchor = np.array([min(max(ax + DX[a], 0), view.width - 1), min(max(ay + DY[a], 0), view.height - 1)])
        slots = self.offsets[view.mine_alive] + self.anchor
        sx = np.clip(slots[:, 0], 0, view.width - 1)
        sy = np.clip(slots[:, 1], 0, view.height - 1)
        actions = step_toward(view, sx, sy)
        actions[(view.mx == sx) & (view.my == sy)] = HOLD
        return view.full(actions)
