"""Built-in opponents over a whole batch in one compiled pass, action for action as the teams.

`rts_aggressive` answers as `arena.vector.rts_aggressive` (the numpy over the batch, itself equal
to `ai.rts.aggressive`'s team lane by lane) for every lane of an `RtsBatch`, lane by lane and
marine by marine in one kernel instead of numpy over (lanes, marines, moves, units): the batched
trainer's opponent, which it calls every tick.  Integer arithmetic and first-minimum choices
throughout, so the two are equal exactly (tests/ai/test_batched_opponents.py, compiled and
interpreted).  The kernel is plain Python compiled by numba when available
(`arena.games.batch.kernel`); ``ARENA_BATCH_PURE=1`` runs it interpreted.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arena.games import NOOP
from arena.games.batch import kernel
from arena.games.rts.batch import can_step_to
from arena.games.rts.rules import DX, DY

_STEP_X = np.array(DX, dtype=np.int64)
_STEP_Y = np.array(DY, dtype=np.int64)
_FAR = np.iinfo(np.int64).max


@kernel
def _aggressive_lanes(x: np.ndarray, y: np.ndarray, hp: np.ndarray, scenario: np.ndarray, geometry: np.ndarray,
                      range2: np.ndarray, own: np.ndarray, foes: np.ndarray, step_x: np.ndarray, step_y: np.ndarray,
                      far: int, noop: int, actions: np.ndarray) -> None:
    """`actions` (B, own): each living marine's step to the free neighbouring cell nearest its
    nearest living enemy (the first such move on ties, staying first), or `noop` once that enemy
    is in range, when it is dead or when no enemy lives."""
    for b in range(x.shape[0]):
        s = scenario[b]
        width, height = geometry[s, 0], geometry[s, 1]
        any_foe = False
        for f in range(foes.shape[0]):
            if hp[b, foes[f]] > 0:
                any_foe = True
                break
        for m in range(own.shape[0]):
            u = own[m]
            actions[b, m] = noop
            if not any_foe or hp[b, u] <= 0:
                continue
            mx, my = x[b, u], y[b, u]
            best, tx, ty = far, 0, 0
            for f in range(foes.shape[0]):
                v = foes[f]
                if hp[b, v] <= 0:
                    continue
                d2 = (mx - x[b, v]) ** 2 + (my - y[b, v]) ** 2
                if d2 < best:
                    best, tx, ty = d2, x[b, v], y[b, v]
            if best <= range2[s, u]:
                continue
            choice, nearest = 0, far
            for a in range(step_x.shape[0]):
                cx, cy = mx + step_x[a], my + step_y[a]
                # Staying is always allowed; a move needs a free cell on the map.
                if a > 0 and not can_step_to(x, y, hp, b, cx, cy, width, height):
                    continue
                d = (cx - tx) ** 2 + (cy - ty) ** 2
                if d < nearest:
                    choice, nearest = a, d
            actions[b, m] = choice


def rts_aggressive(batch: Any, side: int) -> np.ndarray:
    """The RTS `aggressive` team's actions (lanes, its units) for every lane of `batch` at once."""
    own = np.flatnonzero(batch.unit_team == side).astype(np.int64)
    foes = np.flatnonzero(batch.unit_team != side).astype(np.int64)
    actions = np.empty((batch.batch_size, len(own)), dtype=np.int64)
    _aggressive_lanes(batch.x, batch.y, batch.hp, batch.scenario, batch.geometry, batch.range2, own, foes, _STEP_X,
                      _STEP_Y, _FAR, NOOP, actions)
    return actions
