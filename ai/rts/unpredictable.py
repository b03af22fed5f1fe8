"""`unpredictable`: each marine switches, at random intervals of 5-20 ticks, between charging,
holding, retreating and flanking (left or right of its nearest enemy); 10% of its actions are
random."""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.registry import register_team
from ai.rts.tactics import HOLD, View, candidate_cells, step_away, step_toward
from ai.team import MatchInfo, Team

CHARGE, HOLDING, RETREAT, FLANK_LEFT, FLANK_RIGHT = range(5)
MODES = ("charge", "hold", "retreat", "flank_left", "flank_right")
FLANK_OFFSET = 12.0
"""How far beside its nearest enemy a flanking marine aims (cells)."""


@register_team("unpredictable", games=("rts",))
class UnpredictableTeam(Team):
    """Each marine switches every 5-20 ticks between charge, hold, retreat and flank; 10% random actions."""

    def __init__(self, min_interval: int = 5, max_interval: int = 20, noise: float = 0.1):
        self.min_interval = int(min_interval)
        self.max_interval = int(max_interval)
        self.noise = float(noise)

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.rng = np.random.default_rng(seed)
        n = len(info.units)
        self.mode = self.rng.integers(0, len(MODES), size=n)
        self.timer = self.rng.integers(self.min_interval, self.max_interval + 1, size=n)

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        view = View.of(observation)
        n = len(view.units)
        # The clocks run for every marine (dead ones too), so the draws do not depend on deaths.
        self.timer -= 1
        switch = self.timer <= 0
        k = int(switch.sum())
        if k:
            # A switch always changes the mode: one of the four others, uniformly.
            self.mode[switch] = (self.mode[switch] + self.rng.integers(1, len(MODES), size=k)) % len(MODES)
            self.timer[switch] = self.rng.integers(self.min_interval, self.max_interval + 1, size=k)
        noisy = self.rng.random(n) < self.noise
        noise_actions = self.rng.integers(0, 9, size=n)
        if len(view.me) == 0 or len(view.foe) == 0:
            return np.zeros(n, dtype=np.int64)

        mode = self.mode[view.mine_alive]
        near = view.nearest_foe()
        rows = np.arange(len(view.me))
        ex, ey = view.fx[near], view.fy[near]
        can_fire = view.in_range[rows, near] & (observation["cooldown"][view.me] == 0)

        # Flank targets: a point beside the nearest enemy, left or right of the line to it.
        vx = (ex - view.mx).astype(float)
        vy = (ey - view.my).astype(float)
        norm = np.maximum(np.hypot(vx, vy), 1e-9)
        side = np.where(mode == FLANK_LEFT, 1.0, -1.0)
        # Facing (vx, vy) with y growing south, the left hand points along (vy, -vx).
        gx = np.rint(ex + side * FLANK_OFFSET * vy / norm).astype(np.int64)
        gy = np.rint(ey - side * FLANK_OFFSET * vx / norm).astype(np.int64)

        cells = candidate_cells(view)
        toward = step_toward(view, ex, ey, cells=cells)
        away = step_away(view, ex, ey, cells=cells)
        flank = step_toward(view, gx, gy, cells=cells)
        actions = np.select(
            [mode == CHARGE, mode == HOLDING, mode == RETREAT],
            [toward, np.full_like(toward, HOLD), away],
            default=flank,
        )
        actions[can_fire & (mode != HOLDING)] = HOLD
        actions = view.full(actions)
        return np.where(noisy & view.mine_alive, noise_actions, actions)
