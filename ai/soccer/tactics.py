"""Shared geometry for the built-in soccer teams, in a canonical frame where the team attacks east.

`Pitch(observation, shoot_range)` reads an observation of `Soccer.observe` into plain Python
lists (small fields: lists beat numpy here).  For team 1 every x is mirrored (x -> width - 1 - x),
so in the canonical frame every team attacks the goal line x = width (its last column is
width - 1) and defends x = -1; `Pitch.real` swaps E and W back into the engine's actions.  The
rules are left-right symmetric (the engine's Bresenham walk mirrors too), so every check made
here in the canonical frame holds in the real one.  Nothing here keeps state.

Moves are the engine's actions: 0 STAY, 1 N, 2 E, 3 S, 4 W, 5 SHOOT, ``PASS + j`` passes to the
j-th other teammate in id order (`Pitch.pass_action`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from arena.games.soccer.rules import EAST, NORTH, PASS, SHOOT, SOUTH, STAY, WEST, bresenham

__all__ = [
    "EAST", "LANES", "MOVES", "NORTH", "PASS", "SHOOT", "SOUTH", "STAY", "STEP", "WEST",
    "Pitch", "dribble_at_goal", "lane_offsets", "manhattan",
]

MOVES = (NORTH, EAST, SOUTH, WEST)
STEP = ((0, 0), (0, -1), (1, 0), (0, 1), (-1, 0))
"""(dx, dy) of actions 0..4 in the canonical frame."""
_MIRROR = (STAY, NORTH, WEST, SOUTH, EAST)

Cell = tuple[int, int]

LANES: dict[tuple[int, int], tuple[Cell, ...]] = {}
"""The cache behind `lane_offsets`, by (dx, dy); hot loops read it directly."""


def lane_offsets(dx: int, dy: int) -> tuple[Cell, ...]:
    """The interior cells of the Bresenham line from (0, 0) to (dx, dy), as offsets (cached).

    The engine's walk depends only on the two endpoints' difference, so a line from `a` is
    ``a + offset`` for each offset.
    """
    key = (dx, dy)
    cells = LANES.get(key)
    if cells is None:
        cells = LANES[key] = tuple(bresenham(0, 0, dx, dy)[1:-1])
    return cells


def _ints(values: Any) -> list[int]:
    return values.tolist() if hasattr(values, "tolist") else [int(v) for v in values]


def manhattan(a: Cell, b: Cell) -> int:
    return abs(a[0] - b[0]) + abs(a[1] - b[1])


class Pitch:
    """One team's reading of an observation, canonical frame (attacking east).

    `mine[i]` is the cell of the i-th own unit (the order `act` answers), `foes[j]` of the j-th
    opponent (id order); `carrier` / `foe_carrier` index the ball holder in `mine` / `foes`
    (-1 when the other side has it); `mine_at` / `foe_at` map cells to those indices.
    """

    __slots__ = (
        "side", "width", "height", "g0", "g1", "shoot_range", "tick", "score", "units",
        "mine", "foes", "carrier", "foe_carrier", "mine_at", "foe_at", "done",
    )

    def __init__(self, obs: dict[str, Any], shoot_range: int = 4):
        side = int(obs["team"])
        width = int(obs["width"])
        xs = _ints(obs["x"])
        ys = _ints(obs["y"])
        if side == 1:
            xs = [width - 1 - x for x in xs]
        teams = _ints(obs["unit_team"])
        units = [int(u) for u in obs["units"]]
        foe_ids = [u for u, t in enumerate(teams) if t != side]
        holder = int(obs["ball_holder"])
        self.side = side
        self.width = width
        self.height = int(obs["height"])
        self.g0, self.g1 = (int(v) for v in obs["goal_rows"])
        self.shoot_range = int(shoot_range)
        self.tick = int(obs["tick"])
        score = _ints(obs["score"])
        self.score = (score[side], score[1 - side])
        self.units = units
        self.mine = [(xs[u], ys[u]) for u in units]
        self.foes = [(xs[u], ys[u]) for u in foe_ids]
        self.carrier = units.index(holder) if teams[holder] == side else -1
        self.foe_carrier = foe_ids.index(holder) if teams[holder] != side else -1
        self.mine_at = {c: i for i, c in enumerate(self.mine)}
        self.foe_at = {c: j for j, c in enumerate(self.foes)}
        self.done = bool(obs.get("done", False))

    # -- the field -------------------------------------------------------------------------------
    def inside(self, x: int, y: int) -> bool:
        return 0 <= x < self.width and 0 <= y < self.height

    def in_mouth(self, y: int) -> bool:
        return self.g0 <= y <= self.g1

    def mouth_row(self, y: int) -> int:
        """The goal-mouth row nearest to row y."""
        return min(max(y, self.g0), self.g1)

    def to_score(self, cell: Cell) -> int:
        """Steps from `cell` to the nearest scoring cell (last column, inside the mouth)."""
        x, y = cell
        return self.width - 1 - x + max(0, self.g0 - y, y - self.g1)

    def to_concede(self, cell: Cell) -> int:
        """Steps from `cell` to our own last column inside the mouth (where opponents score)."""
        x, y = cell
        return x + max(0, self.g0 - y, y - self.g1)

    def occupied(self, cell: Cell) -> bool:
        return cell in self.mine_at or cell in self.foe_at

    # -- the ball --------------------------------------------------------------------------------
    def lane_free(self, a: Cell, b: Cell, blockers: dict[Cell, int] | set[Cell] | None = None) -> bool:
        """True if no blocker (default: an opponent) stands on the pass line from a to b."""
        if blockers is None:
            blockers = self.foe_at
        ax, ay = a
        for ox, oy in lane_offsets(b[0] - ax, b[1] - ay):
            if (ax + ox, ay + oy) in blockers:
                return False
        return True

    def shot_chance(self, cell: Cell) -> float:
        """The probability that a shot from `cell` scores now (0 if blocked or out of range)."""
        x, y = cell
        d = self.width - x
        if not self.in_mouth(y) or d > self.shoot_range:
            return 0.0
        for fx, fy in self.foes:
            if fy == y and fx > x:
                return 0.0
        return 1.0 - (d - 1) / self.shoot_range

    def shot_blocked(self, cell: Cell) -> bool:
        x, y = cell
        return any(fy == y and fx > x for fx, fy in self.foes)

    def pass_action(self, passer: int, receiver: int) -> int:
        """The action with which own unit `passer` passes to own unit `receiver` (indices into mine)."""
        return PASS + (receiver if receiver < passer else receiver - 1)

    # -- stepping --------------------------------------------------------------------------------
    def step_cell(self, cell: Cell, action: int) -> Cell:
        dx, dy = STEP[action] if action < SHOOT else (0, 0)
        return cell[0] + dx, cell[1] + dy

    def step_toward(self, cell: Cell, target: Cell, blocked: Iterable[Cell] | dict | set = (),
                    prefer_x: bool | None = None) -> int:
        """A move that brings `cell` one step nearer `target` (Manhattan) and avoids `blocked`.

        The axis with the larger gap goes first (`prefer_x` forces one); STAY if no step helps.
        """
        x, y = cell
        tx, ty = target
        gx, gy = tx - x, ty - y
        if gx == 0 and gy == 0:
            return STAY
        mx = EAST if gx > 0 else WEST
        my = SOUTH if gy > 0 else NORTH
        if prefer_x is None:
            prefer_x = abs(gx) >= abs(gy)
        order = []
        if prefer_x:
            if gx:
                order.append(mx)
            if gy:
                order.append(my)
        else:
            if gy:
                order.append(my)
            if gx:
                order.append(mx)
        for a in order:
            nxt = self.step_cell(cell, a)
            if nxt not in blocked:
                return a
        return STAY

    def path_step(self, cell: Cell, goals: Iterable[Cell], blocked: set[Cell] | dict) -> int:
        """The first step of a shortest path from `cell` to any of `goals` around `blocked` cells.

        A breadth-first search from the goals (small fields: at most a few hundred cells); STAY if
        `cell` is a goal or no path exists.
        """
        goals = [g for g in goals if self.inside(*g)]
        if cell in goals:
            return STAY
        width, height = self.width, self.height
        dist = {g: 0 for g in goals}
        frontier = list(goals)
        found = False
        while frontier and not found:
            nxt = []
            for x, y in frontier:
                d = dist[(x, y)] + 1
                for q in ((x, y - 1), (x + 1, y), (x, y + 1), (x - 1, y)):
                    if q in dist or not (0 <= q[0] < width and 0 <= q[1] < height):
                        continue
                    if q == cell:
                        found = True
                    elif q in blocked:
                        continue
                    dist[q] = d
                    nxt.append(q)
            frontier = nxt
        if not found:
            return STAY
        best, best_a = dist[cell], STAY
        for a in MOVES:
            q = self.step_cell(cell, a)
            d = dist.get(q)
            if d is not None and d < best and q not in blocked:
                best, best_a = d, a
        return best_a

    def real(self, actions: list[int]) -> list[int]:
        """Canonical actions -> the engine's (E and W swap for team 1)."""
        if self.side == 0:
            return actions
        return [_MIRROR[a] if a < SHOOT else a for a in actions]


def dribble_at_goal(pitch: Pitch, cell: tuple[int, int]) -> int:
    """The carrier's step straight at the goal: east, or toward the mouth rows once near it.

    A step into an occupied cell would fail (or hand the ball to an opponent), so a blocked
    carrier sidesteps toward the mouth, else stays.
    """
    x, y = cell
    toward_mouth = SOUTH if y < pitch.g0 else NORTH if y > pitch.g1 else (SOUTH if 2 * y < pitch.g0 + pitch.g1 else NORTH)
    away = NORTH if toward_mouth == SOUTH else SOUTH
    near = pitch.width - x <= pitch.shoot_range
    if near and not pitch.in_mouth(y):
        order = (toward_mouth, EAST)
    else:
        order = (EAST, toward_mouth, away)
    for a in order:
        nx, ny = pitch.step_cell(cell, a)
        if pitch.inside(nx, ny) and not pitch.occupied((nx, ny)):
            return a
    if x == pitch.width - 1 and pitch.in_mouth(y):
        return EAST  # over the goal line
    return STAY
