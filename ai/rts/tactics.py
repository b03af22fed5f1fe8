"""Shared geometry for the built-in RTS teams: who is where, who is in range, how to step.

Everything works on the observation of `Rts.observe` and returns plain numpy arrays; nothing
here keeps state.  Moves are the engine's actions 1..8 (N, NE, E, SE, S, SW, W, NW), 0 holds,
and ``TARGETED_HOLD + t`` holds and fires at unit t.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from arena.games.rts.rules import DX as _DX
from arena.games.rts.rules import DY as _DY
from arena.games.rts.rules import TARGETED_HOLD

DX = np.array(_DX, dtype=np.int64)
"""x step of actions 0..8 (0 is the hold)."""
DY = np.array(_DY, dtype=np.int64)
"""y step of actions 0..8 (y grows south)."""
HOLD = 0

__all__ = [
    "DX", "DY", "HOLD", "TARGETED_HOLD", "Cells", "View", "assign_targets", "candidate_cells", "step_away",
    "step_toward", "unit_damage",
]


@dataclass
class View:
    """One team's reading of an observation: its living units, the living enemies, distances.

    `me` and `foe` are unit ids; `d2[i, j]` is the squared distance between my i-th living unit
    and the j-th living enemy; `in_range[i, j]` says my unit i may shoot enemy j.
    """

    obs: dict[str, Any]
    units: np.ndarray
    """All own unit ids, in the order `act` answers them (dead ones included)."""
    mine_alive: np.ndarray
    """Boolean over `units`."""
    me: np.ndarray
    foe: np.ndarray
    mx: np.ndarray
    my: np.ndarray
    fx: np.ndarray
    fy: np.ndarray
    d2: np.ndarray
    in_range: np.ndarray
    width: int
    height: int

    @classmethod
    def of(cls, obs: dict[str, Any]) -> View:
        units = np.asarray(obs["units"], dtype=np.int64)
        alive = obs["alive"]
        team = obs["team"]
        mine_alive = alive[units]
        me = units[mine_alive]
        foe = np.flatnonzero(alive & (obs["unit_team"] != team))
        x, y = obs["x"], obs["y"]
        mx, my, fx, fy = x[me], y[me], x[foe], y[foe]
        dx = mx[:, None] - fx[None, :]
        dy = my[:, None] - fy[None, :]
        d2 = dx * dx + dy * dy
        in_range = d2 <= obs["range2"][me][:, None]
        return cls(obs, units, mine_alive, me, foe, mx, my, fx, fy, d2, in_range, int(obs["width"]), int(obs["height"]))

    def nearest_foe(self) -> np.ndarray:
        """For each living unit of mine, the index (into `foe`) of its nearest enemy."""
        return self.d2.argmin(axis=1)

    def occupied(self) -> np.ndarray:
        """A width x height grid, True where a living unit stands now."""
        grid = np.zeros((self.width, self.height), dtype=bool)
        alive = self.obs["alive"]
        grid[self.obs["x"][alive], self.obs["y"][alive]] = True
        return grid

    def full(self, actions_of_living: np.ndarray) -> np.ndarray:
        """Actions for every own unit (in `units` order) from the actions of the living ones."""
        out = np.zeros(len(self.units), dtype=np.int64)
        out[self.mine_alive] = actions_of_living
        return out


Cells = tuple[np.ndarray, np.ndarray, np.ndarray]
"""What `candidate_cells` returns: ``cx, cy, ok``, each of shape (living units, 9)."""


def candidate_cells(view: View, grid: np.ndarray | None = None) -> Cells:
    """The cells each living unit of mine reaches with actions 0..8, and which steps can work.

    Returns ``cx, cy, ok`` of shape (living units, 9).  A step off the map or into a cell that a
    living unit holds now is not ok; action 0 (stay) always is.
    """
    cx = view.mx[:, None] + DX[None, :]
    cy = view.my[:, None] + DY[None, :]
    ok = (cx >= 0) & (cx < view.width) & (cy >= 0) & (cy < view.height)
    if grid is None:
        grid = view.occupied()
    ok[ok] = ~grid[cx[ok], cy[ok]]
    ok[:, 0] = True
    return cx, cy, ok


def _best_step(view: View, tx: np.ndarray, ty: np.ndarray, sign: int, grid: np.ndarray | None,
               cells: Cells | None) -> np.ndarray:
    cx, cy, ok = cells if cells is not None else candidate_cells(view, grid)
    d2 = (cx - np.asarray(tx)[..., None]) ** 2 + (cy - np.asarray(ty)[..., None]) ** 2
    cost = np.where(ok, sign * d2, np.iinfo(np.int64).max)
    return cost.argmin(axis=1)


def step_toward(view: View, tx: Any, ty: Any, grid: np.ndarray | None = None, cells: Cells | None = None) -> np.ndarray:
    """For each living unit of mine, the action that brings it nearest to (tx, ty); 0 if none helps.

    `tx, ty` are per unit (or scalars); `grid` (from `View.occupied`) or `cells` (from
    `candidate_cells`) may be passed to save recomputing them.
    """
    return _best_step(view, tx, ty, 1, grid, cells)


def step_away(view: View, tx: Any, ty: Any, grid: np.ndarray | None = None, cells: Cells | None = None) -> np.ndarray:
    """For each living unit of mine, the action that takes it farthest from (tx, ty); 0 if none helps."""
    return _best_step(view, tx, ty, -1, grid, cells)


def unit_damage(config: Any, observation: dict[str, Any]) -> np.ndarray:
    """Damage per shot of every unit (by id), from the match config's unit types.

    Falls back to 6 (a marine) for a unit whose type the config does not name.
    """
    types = getattr(config, "unit_types", None) or {}
    kinds = observation.get("unit_type") or ()
    n = len(observation["x"])
    if len(kinds) != n:
        return np.full(n, 6, dtype=np.int64)
    return np.array([getattr(types.get(k), "damage", 6) for k in kinds], dtype=np.int64)


def assign_targets(can_shoot: np.ndarray, hp: np.ndarray, damage: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Focus fire without overkill: which enemy each ready shooter fires at this tick.

    `can_shoot[i, j]` says shooter i has enemy j in range; `hp[j]` is enemy j's hit points and
    `damage[i]` shooter i's damage.  Enemies that the free shooters can kill this tick go first,
    the weakest first; each gets just enough shooters to kill it (those with the fewest other
    choices first), so no damage is wasted.  Then the weakest enemies that cannot die this tick
    take the rest.  Returns ``target`` (enemy index per shooter, -1 for none: every enemy it
    could hit is already doomed) and ``remaining`` (enemy hp after the assigned shots).
    """
    target = np.full(can_shoot.shape[0], -1, dtype=np.int64)
    remaining = np.asarray(hp, dtype=np.int64).copy()
    free = can_shoot.any(axis=1)
    while free.any():
        avail = can_shoot & free[:, None]
        potential = (avail * damage[:, None]).sum(axis=0)
        candidates = (potential > 0) & (remaining > 0)
        if not candidates.any():
            break
        killable = candidates & (potential >= remaining)
        pool = killable if killable.any() else candidates
        # Weakest first; ties: the enemy more of our shooters can reach, then the lowest index.
        key = np.where(pool, remaining * 100_000 - potential, np.iinfo(np.int64).max)
        j = int(key.argmin())
        shooters = np.flatnonzero(avail[:, j])
        for s in shooters[np.argsort(avail[shooters].sum(axis=1), kind="stable")].tolist():
            if remaining[j] <= 0:
                break
            target[s] = j
            remaining[j] -= damage[s]
            free[s] = False
    return target, remaining
