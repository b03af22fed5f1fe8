"""The soccer domain's decisions for every lane of a `SoccerBatch` at once, equal to `SoccerDomain.decide`.

`SoccerBatchFeatures.decisions` reads the batch's arrays (positions, ball holder, score, legal
masks) and computes, in one kernel over the lanes, what `SoccerDomain.decide` computes from each
lane's observation: the unary features, the coordination edges (each player's three nearest
teammates), the pair features, the top level's and the per-agent top level's features, and every
grounded constraint (as flat tables: type, agents, allowed pairs), in `decide`'s order.  Passing
lanes are Bresenham walks over an occupancy grid of the opponents' cells, as `decide` walks
`rules.bresenham` against the set of those cells.  Every value is the same arithmetic on the same
integers as `decide`'s (`_off_line`'s hypot included), so a lane's decision is equal to `decide`'s
(tests/ai/test_batched_soccer.py, on random states).

For the domain without the tactic features, with the `narrowing` or `v1` library (`supports`).
The kernel is plain Python compiled by numba when available (`arena.games.batch.kernel`);
``ARENA_BATCH_PURE=1`` runs it interpreted (the tests run both).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision
from ai.learners.soccer_domain import MAX_NEIGHBOURS, SHOOT, SoccerDomain
from arena.games.batch import kernel
from arena.games.soccer.rules import PASS

MOVES = 5
"""Actions 0-4 (stay and the four steps) move a player; the rest shoot or pass."""
TOP_FEATURES, LOCAL_FEATURES = 5, 6
PAIR_FEATURES = 4
UNARY, PAIR = 0, 1
"""The constraint kinds in the kernel's tables."""


def supports(domain: Any) -> bool:
    """Whether `SoccerBatchFeatures` computes this domain's decisions."""
    return (type(domain) is SoccerDomain and not domain.tactics and domain.constraints in ("narrowing", "v1")
            and domain.unary_names == SoccerDomain.unary_names and domain.pair_names == SoccerDomain.pair_names)


class SoccerBatchFeatures:
    """The decisions of `side`'s players in the playing lanes of a `SoccerBatch` (see the module's docs)."""

    def __init__(self, domain: SoccerDomain, batch: Any, side: int,
                 legal_masks: Callable[[], np.ndarray] | None = None):
        if not supports(domain):
            raise ValueError("batched soccer features are for the SoccerDomain without tactic features")
        self.domain, self.batch, self.side = domain, batch, side
        self.legal_masks = legal_masks or batch.legal_actions
        """The batch's (B, units, actions) legal masks of the tick (a cache shared with the lane views)."""
        self.units = np.flatnonzero(batch.unit_team == side).astype(np.int64)
        self.foes = np.flatnonzero(batch.unit_team != side).astype(np.int64)
        geometry = [(c.width, c.height, c.goal_rows[0], c.goal_rows[1]) for c in batch.configs]
        self.geometry = np.array(geometry, dtype=np.int64)                       # (scenarios, 4)
        self.n_actions = batch.game.num_actions(batch.configs[0])
        n = len(self.units)
        self.max_edges = n * (n + 1) // 2  # (with fewer than MAX_NEIGHBOURS teammates `decide` links a player to itself)
        self.max_constraints = 2 * (n - 1) + 1 + 3 * self.max_edges

    def decisions(self, lanes: Sequence[int]) -> list[Decision]:
        """One `Decision` per lane of `lanes`, in that order."""
        lanes = np.asarray(lanes, dtype=np.int64)
        batch, n, a = self.batch, len(self.units), self.n_actions
        masks = self.legal_masks()
        count = len(lanes)
        geometry = self.geometry[batch.scenario[lanes]]
        unary = np.zeros((count, n, a, len(self.domain.unary_names)))
        edges = np.zeros((count, self.max_edges, 2), dtype=np.int64)
        edge_count = np.zeros(count, dtype=np.int64)
        pair = np.zeros((count, self.max_edges, a, a, PAIR_FEATURES))
        top = np.zeros((count, TOP_FEATURES))
        local_top = np.zeros((count, n, LOCAL_FEATURES))
        cc = np.zeros((count, self.max_constraints), dtype=np.int64)
        kind = np.zeros((count, self.max_constraints), dtype=np.int64)
        agents = np.zeros((count, self.max_constraints, 2), dtype=np.int64)
        allowed = np.ones((count, self.max_constraints, a, a), dtype=bool)
        constraint_count = np.zeros(count, dtype=np.int64)
        _soccer_decisions(batch.x[lanes], batch.y[lanes], batch.ball_holder[lanes], batch.goals[lanes],
                          batch.unit_team, self.units, self.foes, geometry, self.side, self.domain.shoot_range,
                          self.domain.constraints == "narrowing", unary, edges, edge_count, pair, top, local_top,
                          cc, kind, agents, allowed, constraint_count)
        x, y = batch.x[lanes][:, self.units], batch.y[lanes][:, self.units]
        positions = np.stack([x, y], axis=2).astype(np.float64)
        lane_masks = masks[lanes][:, self.units]
        alive = np.ones(n, dtype=bool)
        found: list[Decision] = []
        for k in range(count):
            e = int(edge_count[k])
            constraints = [
                ConstraintInstance(int(cc[k, c]), "unary", (int(agents[k, c, 0]),), allowed[k, c, 0])
                if kind[k, c] == UNARY else
                ConstraintInstance(int(cc[k, c]), "pair", (int(agents[k, c, 0]), int(agents[k, c, 1])), allowed[k, c])
                for c in range(int(constraint_count[k]))]
            found.append(Decision(self.units, lane_masks[k], unary[k], edges[k, :e], pair[k, :e], constraints, top[k],
                                  alive.copy(), positions[k], local_top[k]))
        return found


@kernel
def _lane_clear(foe_grid: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> bool:
    """No opponent on the Bresenham line from (x0, y0) to (x1, y1), both ends included (as
    `SoccerDomain._lane_clear`); `foe_grid` is indexed (x + 1, y)."""
    dx, sx = abs(x1 - x0), (1 if x0 < x1 else -1)
    dy, sy = -abs(y1 - y0), (1 if y0 < y1 else -1)
    err = dx + dy
    if foe_grid[x0 + 1, y0]:
        return False
    while x0 != x1 or y0 != y1:
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy
        if foe_grid[x0 + 1, y0]:
            return False
    return True


@kernel
def _off_line(x: int, y: int, bx: int, by: int, gx: int, gy: float) -> float:
    """`SoccerDomain._off_line` of one point: its distance from the line ball -> goal centre, over 3."""
    lx, ly = gx - bx, gy - by
    norm = max(1e-9, np.hypot(lx, ly))
    return abs((x - bx) * ly - (y - by) * lx) / norm / 3.0


@kernel
def _clip1(value: float) -> float:
    return min(max(value, -1.0), 1.0)


@kernel
def _soccer_decisions(xs: np.ndarray, ys: np.ndarray, holders: np.ndarray, goals: np.ndarray, unit_team: np.ndarray,
                      units: np.ndarray, foes: np.ndarray, geometry: np.ndarray, team: int, shoot_range: int,
                      narrowing: bool, f: np.ndarray, edges: np.ndarray, edge_count: np.ndarray, g: np.ndarray,
                      top: np.ndarray, local_top: np.ndarray, cc: np.ndarray, kind: np.ndarray, agents: np.ndarray,
                      allowed: np.ndarray, constraint_count: np.ndarray) -> None:
    """`SoccerDomain.decide` of every lane into the arrays after `narrowing` (see the module's docs)."""
    lanes, n = len(holders), len(units)
    n_actions = f.shape[2]
    dx = np.array([0, 0, 1, 0, -1], dtype=np.int64)
    dy = np.array([0, -1, 0, 1, 0], dtype=np.int64)
    sign = 1 if team == 0 else -1
    forward = np.zeros(MOVES, dtype=np.int64)
    forward[2], forward[4] = sign, -sign
    px = np.zeros(n, dtype=np.int64)
    py = np.zeros(n, dtype=np.int64)
    nx = np.zeros((n, MOVES), dtype=np.int64)
    ny = np.zeros((n, MOVES), dtype=np.int64)
    dist_ball = np.zeros(n, dtype=np.int64)
    dist_next = np.zeros((n, MOVES), dtype=np.int64)
    mates_d = np.zeros((n, n), dtype=np.int64)
    lane_free = np.ones(n, dtype=np.bool_)
    linked = np.zeros((n, n), dtype=np.bool_)
    for lane in range(lanes):
        width, height, lo, hi = geometry[lane, 0], geometry[lane, 1], geometry[lane, 2], geometry[lane, 3]
        goal_x = width if team == 0 else -1
        own_goal_x = -1 if team == 0 else width
        mid_y = (lo + hi) / 2
        holder = holders[lane]
        we_have = unit_team[holder] == team
        hx, hy = xs[lane, holder], ys[lane, holder]
        foe_grid = np.zeros((width + 2, height), dtype=np.bool_)
        for foe in foes:
            foe_grid[xs[lane, foe] + 1, ys[lane, foe]] = True
        for k in range(n):
            px[k], py[k] = xs[lane, units[k]], ys[lane, units[k]]
            dist_ball[k] = abs(px[k] - hx) + abs(py[k] - hy)
            for a in range(MOVES):
                nx[k, a] = min(max(px[k] + dx[a], -1), width)
                ny[k, a] = min(max(py[k] + dy[a], 0), height - 1)
                dist_next[k, a] = abs(nx[k, a] - hx) + abs(ny[k, a] - hy)
        for k in range(n):
            for m in range(n):
                mates_d[k, m] = 99 if k == m else abs(px[k] - px[m]) + abs(py[k] - py[m])
        lane_free[:] = True
        carrier = -1
        for k in range(n):
            f[lane, k, 0, 0] = 1.0
            for a in range(1, MOVES):
                f[lane, k, a, 1] = 1.0
        for k in range(n):
            if units[k] == holder:
                carrier = k
                _carrier_features(f[lane, k], k, px, py, nx, ny, forward, foe_grid, goal_x, lo, hi, sign, width,
                                  shoot_range, lane_free)
                continue
            if we_have:
                free_now = 1.0 if _lane_clear(foe_grid, hx, hy, px[k], py[k]) else 0.0
                for a in range(1, MOVES):
                    clear = 1.0 if _lane_clear(foe_grid, hx, hy, nx[k, a], ny[k, a]) else 0.0
                    f[lane, k, a, 13] = clear - free_now
                    f[lane, k, a, 14] = forward[a]
            else:
                here = _off_line(px[k], py[k], hx, hy, own_goal_x, mid_y)
                for a in range(1, MOVES):
                    f[lane, k, a, 16] = _clip1(dist_ball[k] - dist_next[k, a])
                    if nx[k, a] == hx and ny[k, a] == hy:
                        f[lane, k, a, 17] = 1.0
                    f[lane, k, a, 18] = _clip1(here - _off_line(nx[k, a], ny[k, a], hx, hy, own_goal_x, mid_y))
            nearest = 99
            for m in range(n):
                nearest = min(nearest, mates_d[k, m])
            for a in range(1, MOVES):
                if nearest >= 3:  # `decide` multiplies an integer by False: 0, never -0.0
                    continue
                closest = 1 << 30
                for m in range(n):
                    if m != k:
                        closest = min(closest, abs(nx[k, a] - px[m]) + abs(ny[k, a] - py[m]))
                f[lane, k, a, 15] = min(max(closest - nearest, -1), 1)
        # The coordination graph: each player with its MAX_NEIGHBOURS nearest teammates (a stable
        # sort: ties to the lower index; the player itself is at 99, after every teammate).
        linked[:, :] = False
        for k in range(n):
            taken = np.zeros(n, dtype=np.bool_)
            for _ in range(min(MAX_NEIGHBOURS, n)):
                best = -1
                for m in range(n):
                    if not taken[m] and (best < 0 or mates_d[k, m] < mates_d[k, best]):
                        best = m
                taken[best] = True
                linked[min(k, best), max(k, best)] = True
        e = 0
        for i in range(n):
            for j in range(i, n):
                if linked[i, j]:
                    edges[lane, e, 0], edges[lane, e, 1] = i, j
                    e += 1
        edge_count[lane] = e
        for edge in range(e):
            i, j = edges[lane, edge, 0], edges[lane, edge, 1]
            for a in range(MOVES):
                for b in range(MOVES):
                    if nx[i, a] == nx[j, b] and ny[i, a] == ny[j, b]:
                        g[lane, edge, a, b, 0] = 1.0
                    if not we_have:
                        closer_i = 1.0 if dist_next[i, a] < dist_ball[i] else 0.0
                        closer_j = 1.0 if dist_next[j, b] < dist_ball[j] else 0.0
                        g[lane, edge, a, b, 1] = closer_i * closer_j
                    if abs(nx[i, a] - nx[j, b]) + abs(ny[i, a] - ny[j, b]) < 2:
                        g[lane, edge, a, b, 2] = 1.0
            for flip in range(2):
                passer, receiver = (j, i) if flip else (i, j)
                if units[passer] != holder:
                    continue
                action = PASS + receiver - (1 if receiver > passer else 0)
                for move in (2, 4):
                    if forward[move] > 0:
                        if flip:
                            g[lane, edge, move, action, 3] = 1.0
                        else:
                            g[lane, edge, action, move, 3] = 1.0
        # The constraints, in `decide`'s order: the carrier's, then per edge, then marking.
        c = 0
        if carrier >= 0:
            k = carrier
            cx, cy = px[k], py[k]
            if narrowing:
                for mate in range(n):
                    if mate == k:
                        continue
                    action = PASS + mate - (1 if mate > k else 0)
                    bad = False
                    if not lane_free[mate]:
                        allowed[lane, c, action, :] = False
                        bad = True
                    else:
                        for move in range(1, MOVES):
                            if foe_grid[nx[mate, move] + 1, ny[mate, move]]:
                                allowed[lane, c, action, move] = False
                                bad = True
                    if bad:
                        cc[lane, c], kind[lane, c], agents[lane, c, 0], agents[lane, c, 1] = 0, PAIR, k, mate
                        c += 1
                step = 2 if goal_x > cx else 4
                for mate in range(n):
                    if mate == k or not lane_free[mate]:
                        continue
                    action = PASS + mate - (1 if mate > k else 0)
                    for b in range(n_actions):
                        allowed[lane, c, action, b] = b == 1 or b == 3 or b == step
                    cc[lane, c], kind[lane, c], agents[lane, c, 0], agents[lane, c, 1] = 5, PAIR, k, mate
                    c += 1
            else:
                bad = False
                for mate in range(n):
                    if mate != k and not lane_free[mate]:
                        allowed[lane, c, 0, PASS + mate - (1 if mate > k else 0)] = False
                        bad = True
                if bad:
                    cc[lane, c], kind[lane, c], agents[lane, c, 0] = 0, UNARY, k
                    c += 1
            if lo <= cy <= hi and abs(goal_x - cx) <= 2 and _row_clear(foe_grid, cx, cy, goal_x):
                for b in range(n_actions):
                    allowed[lane, c, 0, b] = b == SHOOT or (narrowing and b == (2 if goal_x > cx else 4))
                cc[lane, c], kind[lane, c], agents[lane, c, 0] = 1, UNARY, k
                c += 1
        for edge in range(e):
            i, j = edges[lane, edge, 0], edges[lane, edge, 1]
            same = False
            for a in range(MOVES):
                for b in range(MOVES):
                    if (a or b) and nx[i, a] == nx[j, b] and ny[i, a] == ny[j, b]:
                        allowed[lane, c, a, b] = False
                        same = True
            if same:
                cc[lane, c], kind[lane, c], agents[lane, c, 0], agents[lane, c, 1] = 2, PAIR, i, j
                c += 1
            if not we_have and dist_ball[i] <= 3 and dist_ball[j] <= 3:
                for a in range(MOVES):
                    for b in range(MOVES):
                        if dist_next[i, a] < dist_ball[i] and dist_next[j, b] < dist_ball[j]:
                            allowed[lane, c, a, b] = False
                cc[lane, c], kind[lane, c], agents[lane, c, 0], agents[lane, c, 1] = 3, PAIR, i, j
                c += 1
        if narrowing and not we_have:
            c = _marking(xs[lane], ys[lane], foes, holder, px, py, nx, ny, edges[lane], e, allowed[lane], cc[lane],
                         kind[lane], agents[lane], c)
        constraint_count[lane] = c
        # The top level's features, and each player's local ones.
        pressed = 0.0
        if we_have:
            for foe in foes:
                if abs(xs[lane, foe] - hx) + abs(ys[lane, foe] - hy) <= 1:
                    pressed = 1.0
        top[lane, 0] = 1.0
        top[lane, 1] = 1.0 if we_have else 0.0
        top[lane, 2] = (sign * (hx - (width - 1) / 2)) / width + 0.5
        top[lane, 3] = _clip1((goals[lane, team] - goals[lane, 1 - team]) / 3)
        top[lane, 4] = pressed
        for k in range(n):
            marked = 0.0
            for foe in foes:
                if abs(px[k] - xs[lane, foe]) + abs(py[k] - ys[lane, foe]) <= 1:
                    marked = 1.0
            local_top[lane, k, 0] = 1.0
            local_top[lane, k, 1] = 1.0 if units[k] == holder else 0.0
            local_top[lane, k, 2] = 1.0 if we_have else 0.0
            local_top[lane, k, 3] = min(1.0, dist_ball[k] / 10.0)
            local_top[lane, k, 4] = (px[k] if team == 0 else width - 1 - px[k]) / max(1, width - 1)
            local_top[lane, k, 5] = marked


@kernel
def _row_clear(foe_grid: np.ndarray, cx: int, cy: int, goal_x: int) -> bool:
    """No opponent between the carrier and the goal line on its row."""
    for fx in range(min(cx, goal_x) + 1, max(cx, goal_x)):
        if foe_grid[fx + 1, cy]:
            return False
    return True


@kernel
def _carrier_features(row: np.ndarray, k: int, px: np.ndarray, py: np.ndarray, nx: np.ndarray, ny: np.ndarray,
                      forward: np.ndarray, foe_grid: np.ndarray, goal_x: int, lo: int, hi: int, sign: int, width: int,
                      shoot_range: int, lane_free: np.ndarray) -> None:
    """`SoccerDomain._carrier_features` of carrier `k` into `row` (actions, features); `lane_free` per teammate."""
    cx, cy = px[k], py[k]
    d = abs(goal_x - cx)
    in_mouth = lo <= cy <= hi
    if not _row_clear(foe_grid, cx, cy, goal_x):
        row[SHOOT, 3] = 1.0
    elif in_mouth and d <= shoot_range:
        row[SHOOT, 2] = 1.0 - (d - 1) / shoot_range
    else:
        row[SHOOT, 4] = 1.0
    slot = 0
    for m in range(len(px)):
        if m == k:
            continue
        clear = _lane_clear(foe_grid, cx, cy, px[m], py[m])
        lane_free[m] = clear
        action = PASS + slot
        slot += 1
        if clear:
            row[action, 5] = 1.0
            row[action, 6] = sign * (px[m] - cx) / width
        else:
            row[action, 7] = 1.0
    mid = (lo + hi) / 2
    for a in range(1, MOVES):
        tx, ty = nx[k, a], ny[k, a]
        row[a, 8] = forward[a]
        if not in_mouth:
            row[a, 9] = 1.0 if abs(ty - mid) < abs(cy - mid) else 0.0
        near = 0
        for ex, ey in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            ox, oy = tx + ex, ty + ey
            if -1 <= ox < foe_grid.shape[0] - 1 and 0 <= oy < foe_grid.shape[1] and foe_grid[ox + 1, oy]:
                near += 1
        row[a, 10] = near / 2
        row[a, 11] = 1.0 if foe_grid[tx + 1, ty] else 0.0
        row[a, 12] = 1.0 if tx == goal_x and lo <= ty <= hi else 0.0


@kernel
def _marking(x: np.ndarray, y: np.ndarray, foes: np.ndarray, holder: int, px: np.ndarray, py: np.ndarray,
             nx: np.ndarray, ny: np.ndarray, edges: np.ndarray, edge_count: int, allowed: np.ndarray, cc: np.ndarray,
             kind: np.ndarray, agents: np.ndarray, c: int) -> int:
    """`SoccerDomain._marking` of one lane into its constraint tables from slot `c`; the next free slot."""
    n = len(px)
    others = 0
    for foe in foes:
        if foe != holder:
            others += 1
    if others == 0:
        return c
    ox = np.zeros(others, dtype=np.int64)
    oy = np.zeros(others, dtype=np.int64)
    o = 0
    for foe in foes:
        if foe != holder:
            ox[o], oy[o] = x[foe], y[foe]
            o += 1
    nearest = np.zeros(n, dtype=np.int64)
    nearest_d = np.zeros(n, dtype=np.int64)
    for k in range(n):
        best = 0
        for o in range(others):
            if abs(px[k] - ox[o]) + abs(py[k] - oy[o]) < abs(px[k] - ox[best]) + abs(py[k] - oy[best]):
                best = o
        nearest[k] = best
        nearest_d[k] = abs(px[k] - ox[best]) + abs(py[k] - oy[best])
    for edge in range(edge_count):
        i, j = edges[edge, 0], edges[edge, 1]
        o = nearest[i]
        if o != nearest[j] or nearest_d[i] > 4 or abs(px[j] - ox[o]) + abs(py[j] - oy[o]) > 4:
            continue
        for a in range(MOVES):
            for b in range(MOVES):
                if (abs(nx[i, a] - ox[o]) + abs(ny[i, a] - oy[o]) < nearest_d[i]
                        and abs(nx[j, b] - ox[o]) + abs(ny[j, b] - oy[o]) < nearest_d[j]):
                    allowed[c, a, b] = False
        cc[c], kind[c], agents[c, 0], agents[c, 1] = 4, PAIR, i, j
        c += 1
    return c
