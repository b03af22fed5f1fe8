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

`select_batch` then chooses the joint action of every lane's four players as
`LinearLearner._select` chooses it at the first constraint level (the exploration draw, then
`selection.solve_exact` or `selection.sample_feasible`), drawing from each lane's own generator
through numpy's ctypes interface to it, so each generator ends as the per-lane learner leaves it;
`aggressive_actions` plays soccer's `aggressive` team over the batch.

The kernels are plain Python compiled by numba when available (`arena.games.batch.kernel`);
``ARENA_BATCH_PURE=1`` runs them interpreted (the tests run both).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision
from ai.learners.soccer_domain import MAX_NEIGHBOURS, SHOOT, SoccerDomain
from arena.games.batch import COMPILED, kernel, take_nearest
from arena.games.soccer.batch import line_start, line_step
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
        # Each player links its MAX_NEIGHBOURS nearest teammates, and itself when it has fewer.
        self.max_edges = n * (n + 1) // 2 if n <= MAX_NEIGHBOURS else min(n * (n - 1) // 2, n * MAX_NEIGHBOURS)
        self.max_constraints = 2 * (n - 1) + 1 + 3 * self.max_edges
        self.complete_graphs = n == AGENTS and MAX_NEIGHBOURS >= AGENTS - 1
        """Whether every lane's coordination graph is `COMPLETE_EDGES` (four players, each linked
        to its MAX_NEIGHBOURS nearest teammates: all of them), as `select_batch` needs."""

    def decisions(self, lanes: Sequence[int], instances: bool = True) -> list[Decision]:
        """One `Decision` per lane of `lanes`, in that order; without `instances` their constraint
        lists are left empty (`constraint_instances` makes one lane's from the tables)."""
        rows = np.asarray(lanes, dtype=np.int64)
        batch, n, a = self.batch, len(self.units), self.n_actions
        masks = self.legal_masks()
        count = len(rows)
        geometry = self.geometry[batch.scenario[rows]]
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
        _soccer_decisions(batch.x[rows], batch.y[rows], batch.ball_holder[rows], batch.goals[rows],
                          batch.unit_team, self.units, self.foes, geometry, self.side, self.domain.shoot_range,
                          self.domain.constraints == "narrowing", unary, edges, edge_count, pair, top, local_top,
                          cc, kind, agents, allowed, constraint_count)
        # The last call's arrays, for the selection over the batch (`select_batch`).
        self.unary, self.pair, self.edges, self.edge_count = unary, pair, edges, edge_count
        self.constraint_tables = (cc, kind, agents, allowed, constraint_count)
        x, y = batch.x[rows][:, self.units], batch.y[rows][:, self.units]
        positions = np.stack([x, y], axis=2).astype(np.float64)
        lane_masks = masks[rows[:, None], self.units[None, :]]  # (C-contiguous for the kernels, whatever the lane count)
        self.lane_masks = lane_masks
        """(L, N, A) the last call's legal masks (each decision's mask is a row)."""
        alive = np.ones(n, dtype=bool)  # every player acts: one read-only array for all the decisions
        alive.flags.writeable = False
        if np.all(edge_count == self.max_edges):  # (always with four players: the complete graph)
            lane_edges, lane_pair = list(edges), list(pair)
        else:
            lane_edges = [edges[k, :e] for k, e in enumerate(edge_count.tolist())]
            lane_pair = [pair[k, :e] for k, e in enumerate(edge_count.tolist())]
        constraints = [self.constraint_instances(k) if instances else [] for k in range(count)]
        return [Decision(self.units, mask, lane_unary, lane_edge, lane_pairs, lane_constraints, lane_top, alive,
                         position, lane_local)
                for mask, lane_unary, lane_edge, lane_pairs, lane_constraints, lane_top, position, lane_local
                in zip(list(lane_masks), list(unary), lane_edges, lane_pair, constraints, list(top), list(positions),
                       list(local_top))]

    def constraint_instances(self, k: int) -> list[ConstraintInstance]:
        """The constraints of the k-th lane of the last `decisions` call, in `decide`'s order."""
        cc, kind, agents, allowed, constraint_count = self.constraint_tables
        return [ConstraintInstance(int(cc[k, c]), "unary", (int(agents[k, c, 0]),), allowed[k, c, 0])
                if kind[k, c] == UNARY else
                ConstraintInstance(int(cc[k, c]), "pair", (int(agents[k, c, 0]), int(agents[k, c, 1])), allowed[k, c])
                for c in range(int(constraint_count[k]))]


@kernel
def _lane_clear(foe_grid: np.ndarray, x0: int, y0: int, x1: int, y1: int) -> bool:
    """No opponent on the Bresenham line from (x0, y0) to (x1, y1), both ends included (as
    `SoccerDomain._lane_clear`); `foe_grid` is indexed (x + 1, y)."""
    dx, sx, dy, sy, err = line_start(x0, y0, x1, y1)
    if foe_grid[x0 + 1, y0]:
        return False
    while x0 != x1 or y0 != y1:
        x0, y0, err = line_step(x0, y0, err, dx, sx, dy, sy)
        if foe_grid[x0 + 1, y0]:
            return False
    return True


@kernel
def _off_line(x: int, y: int, bx: int, by: int, gx: int, gy: float) -> float:
    """`SoccerDomain._off_line` of one point: its distance from the line ball -> goal centre, over 3."""
    lx, ly = gx - bx, gy - by
    norm = max(1e-9, float(np.hypot(lx, ly)))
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
    taken = np.zeros(n, dtype=np.bool_)
    # One opponents' grid for every lane (each clears its cells after use), indexed (x + 1, y).
    foe_grid = np.zeros((geometry[:, 0].max() + 2, geometry[:, 1].max()), dtype=np.bool_)
    marking_work = np.zeros((4, max(n, len(foes))), dtype=np.int64)
    for lane in range(lanes):
        width, height, lo, hi = geometry[lane, 0], geometry[lane, 1], geometry[lane, 2], geometry[lane, 3]
        goal_x = width if team == 0 else -1
        own_goal_x = -1 if team == 0 else width
        mid_y = (lo + hi) / 2
        holder = holders[lane]
        we_have = unit_team[holder] == team
        hx, hy = xs[lane, holder], ys[lane, holder]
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
                                  height, shoot_range, lane_free)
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
            taken[:] = False
            for _ in range(min(MAX_NEIGHBOURS, n)):
                best = take_nearest(mates_d[k], taken, n)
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
                         kind[lane], agents[lane], c, marking_work)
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
        for foe in foes:
            foe_grid[xs[lane, foe] + 1, ys[lane, foe]] = False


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
                      height: int, shoot_range: int, lane_free: np.ndarray) -> None:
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
            if -1 <= ox < width + 1 and 0 <= oy < height and foe_grid[ox + 1, oy]:
                near += 1
        row[a, 10] = near / 2
        row[a, 11] = 1.0 if foe_grid[tx + 1, ty] else 0.0
        row[a, 12] = 1.0 if tx == goal_x and lo <= ty <= hi else 0.0


@kernel
def _marking(x: np.ndarray, y: np.ndarray, foes: np.ndarray, holder: int, px: np.ndarray, py: np.ndarray,
             nx: np.ndarray, ny: np.ndarray, edges: np.ndarray, edge_count: int, allowed: np.ndarray, cc: np.ndarray,
             kind: np.ndarray, agents: np.ndarray, c: int, work: np.ndarray) -> int:
    """`SoccerDomain._marking` of one lane into its constraint tables from slot `c`; the next free
    slot (`work`: four rows of at least max(players, opponents) integers)."""
    n = len(px)
    others = 0
    for foe in foes:
        if foe != holder:
            others += 1
    if others == 0:
        return c
    ox, oy, nearest, nearest_d = work[0], work[1], work[2], work[3]
    o = 0
    for foe in foes:
        if foe != holder:
            ox[o], oy[o] = x[foe], y[foe]
            o += 1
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


# -- exact elimination and sampling over four players, for every lane in one call ---------------
# `selection.solve_exact` on a complete coordination graph of four agents eliminates them in the
# order 0, 1, 2, 3 (every vertex has no fill-in and the same bucket size: min-fill's ties go to
# the lowest index), each bucket table the sum of the same factors in the same order; its only
# draws are `rng.integers(ties)` while decoding.  numpy draws those by Lemire's bounded method on
# the generator's 32-bit outputs, and `rng.random()` as the generator's `next_double`.  The
# kernels make the same draws from each lane's own generator through numpy's ctypes interface to
# it (`BitGenerator.ctypes`: its `next_uint32` and `next_double` on the generator's state, the
# documented way for compiled code to draw from a numpy generator), so every generator ends where
# the per-lane learner leaves it, spare 32-bit half included, with nothing drawn ahead or rewound.
AGENTS = 4
SOLVED, INFEASIBLE = 0, 1
"""A lane's outcome in `select_batch`: a joint action; the switched-on constraints do not hold
together (no draw made but the exploration draw)."""
COMPLETE_EDGES = np.array([(i, j) for i in range(AGENTS) for j in range(i + 1, AGENTS)], dtype=np.int64)
"""The coordination graph's edges when every pair of the four players is one (as `decide` lists them)."""
_LOW32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)


@kernel
def _bounded(next32: Any, state: int, size: int) -> int:
    """`Generator.integers(size)` for 1 < size < 2**32 (Lemire's method on the 32-bit draws
    `next32(state)` of the generator at `state`)."""
    limit = size  # rng + 1 in numpy's terms
    m = np.uint64(next32(state)) * np.uint64(limit)
    leftover = int(m & _LOW32)
    if leftover < limit:
        threshold = (0xFFFFFFFF - (limit - 1)) % limit
        while leftover < threshold:
            m = np.uint64(next32(state)) * np.uint64(limit)
            leftover = int(m & _LOW32)
    return int(m >> _S32)


@kernel
def _pick(weights: np.ndarray, next32: Any, state: int, tol: float) -> int:
    """`selection._pick` with a generator: the best entry, ties (within `tol`) drawn uniformly."""
    best = weights[0]
    for w in weights:
        best = max(best, w)
    ties = 0
    first = -1
    for index in range(len(weights)):
        if weights[index] >= best - tol:
            if ties == 0:
                first = index
            ties += 1
    if ties == 1:
        return first
    chosen = _bounded(next32, state, ties)
    for index in range(len(weights)):
        if weights[index] >= best - tol:
            if chosen == 0:
                return index
            chosen -= 1
    return -1


@kernel
def _lane_tables(lane: int, masks: np.ndarray, on: np.ndarray, cc: np.ndarray, kind: np.ndarray, agents: np.ndarray,
                 allowed: np.ndarray, constraint_count: np.ndarray, min_choices: int, mask: np.ndarray,
                 ok: np.ndarray) -> None:
    """Lane `lane`'s `linear.problem_from` problem into `mask` (N, A) and `ok` (edges, A, A): the
    legal masks narrowed by the switched-on unary constraints in constraint order, the switched-on
    pair constraints AND-ed per edge (of `COMPLETE_EDGES`)."""
    n, actions = mask.shape
    mask[:, :] = masks[lane]
    ok[:, :, :] = True
    for t in range(on.shape[1]):
        if not on[lane, t]:
            continue
        for c in range(constraint_count[lane]):
            if cc[lane, c] != t:
                continue
            a = agents[lane, c, 0]
            if kind[lane, c] == UNARY:
                kept, had = 0, 0
                for action in range(actions):
                    if mask[a, action]:
                        had += 1
                        if allowed[lane, c, 0, action]:
                            kept += 1
                if kept >= min(min_choices, had) and kept > 0:
                    for action in range(actions):
                        mask[a, action] = mask[a, action] and allowed[lane, c, 0, action]
                continue
            b = agents[lane, c, 1]
            low, high = min(a, b), max(a, b)
            e = low * n - low * (low + 1) // 2 + high - low - 1  # its index in COMPLETE_EDGES
            for i in range(actions):
                for j in range(actions):
                    ok[e, i, j] = ok[e, i, j] and (allowed[lane, c, i, j] if a < b else allowed[lane, c, j, i])


@kernel
def _select_lanes(next32: Any, next_double: Any, states: np.ndarray, epsilons: np.ndarray, masks: np.ndarray,
                  q_unary: np.ndarray, q_pair: np.ndarray, on: np.ndarray, cc: np.ndarray, kind: np.ndarray, agents: np.ndarray, allowed: np.ndarray, constraint_count: np.ndarray,
                  min_choices: int, tol: float, joints: np.ndarray, status: np.ndarray, explores: np.ndarray) -> None:
    """Per lane: `LinearLearner._select` at the first constraint level on `linear.problem_from`'s
    problem: the exploration draw, then `selection.sample_feasible` or `selection.solve_exact`
    (see above)."""
    lanes, n, actions = masks.shape
    mask = np.zeros((n, actions), dtype=np.bool_)
    ok = np.ones((len(COMPLETE_EDGES), actions, actions), dtype=np.bool_)
    records = np.zeros((n, actions ** n), dtype=np.int64)
    messages = np.zeros((n, actions ** n), dtype=np.int64)
    for lane in range(lanes):
        state = int(states[lane])
        explores[lane] = epsilons[lane] != 0.0 and next_double(state) < epsilons[lane]
        _lane_tables(lane, masks, on, cc, kind, agents, allowed, constraint_count, min_choices, mask, ok)
        if explores[lane]:
            status[lane] = _sample_four(mask, ok, next32, state, joints[lane], records, messages)
        else:
            status[lane] = _solve_four(mask, q_unary[lane], q_pair[lane], ok, next32, state, tol, joints[lane])


@kernel
def _draw_below(next32: Any, state: int, size: int) -> int:
    """`Generator.integers(size)`: no draw for a single value."""
    if size <= 1:
        return 0
    return _bounded(next32, state, size)


@kernel
def _domains(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each agent's legal actions in order (N, A, the first `sizes[i]` of row i) and their counts."""
    n, actions = mask.shape
    doms = np.zeros((n, actions), dtype=np.int64)
    sizes = np.zeros(n, dtype=np.int64)
    for i in range(n):
        for action in range(actions):
            if mask[i, action]:
                doms[i, sizes[i]] = action
                sizes[i] += 1
    return doms, sizes


@kernel
def _sample_four(mask: np.ndarray, ok: np.ndarray, next32: Any, state: int, joint: np.ndarray,
                 records: np.ndarray, messages: np.ndarray) -> int:
    """`selection.sample_feasible` of one four-agent problem into `joint`; its status.

    Its sum-product elimination runs over the constrained agents in min-fill order (fewest fill-in
    edges, then the smaller bucket, then the lower index), the free agents are drawn first, one
    `integers(domain)` each, then each eliminated agent in reverse order by `integers(total)` over
    its bucket's counts.  Counts are integers, so every bucket and message is kept here as a dense
    table over the bound agents' domains (constant along the agents outside its scope): the same
    counts in any order of products and sums, hence the same draws."""
    n, actions = mask.shape
    doms, sizes = _domains(mask)
    if sizes.min() == 0:
        return INFEASIBLE
    edges = len(COMPLETE_EDGES)
    constrained = np.zeros(edges, dtype=np.bool_)
    bound = np.zeros(n, dtype=np.bool_)
    adjacent = np.zeros((n, n), dtype=np.bool_)
    for e in range(edges):
        i, j = COMPLETE_EDGES[e, 0], COMPLETE_EDGES[e, 1]
        for p in range(sizes[i]):
            for r in range(sizes[j]):
                if not ok[e, doms[i, p], doms[j, r]]:
                    constrained[e] = True
        if constrained[e]:
            bound[i] = bound[j] = True
            adjacent[i, j] = adjacent[j, i] = True
    # The dense tables span the bound agents' domains only (a free agent's axis has length 1).
    span = np.ones(n, dtype=np.int64)
    for i in range(n):
        if bound[i]:
            span[i] = sizes[i]
    stride = np.ones(n, dtype=np.int64)
    for i in range(n - 2, -1, -1):
        stride[i] = stride[i + 1] * span[i + 1]
    # Each constrained edge's allowed pairs over the agents' domains (read at every entry).
    allowed = np.zeros((edges, actions, actions), dtype=np.bool_)
    for e in range(edges):
        if constrained[e]:
            i, j = COMPLETE_EDGES[e, 0], COMPLETE_EDGES[e, 1]
            for p in range(sizes[i]):
                for r in range(sizes[j]):
                    allowed[e, p, r] = ok[e, doms[i, p], doms[j, r]]
    # Min-fill order over the constraint graph of the bound agents (`selection._greedy_order`).
    order = np.zeros(n, dtype=np.int64)
    eliminated = np.zeros(n, dtype=np.bool_)
    steps = 0
    for _ in range(n):
        best, best_fill, best_size = -1, 0, 0
        for v in range(n):
            if not bound[v] or eliminated[v]:
                continue
            degree, size, fill = 0, sizes[v], 0
            for u in range(n):
                if adjacent[v, u]:
                    degree += 1
                    size *= sizes[u]
            if degree >= 2:
                linked = 0
                for u in range(n):
                    for w in range(n):
                        if adjacent[v, u] and adjacent[v, w] and adjacent[u, w]:
                            linked += 1
                fill = degree * (degree - 1) // 2 - linked // 2
            if best < 0 or fill < best_fill or (fill == best_fill and size < best_size):
                best, best_fill, best_size = v, fill, size
        if best < 0:
            break
        for u in range(n):
            if adjacent[best, u]:
                for w in range(n):
                    if w != u and adjacent[best, w]:
                        adjacent[u, w] = True
        for u in range(n):
            adjacent[best, u] = adjacent[u, best] = False
        eliminated[best] = True
        order[steps] = best
        steps += 1
    # Sum-product elimination, each bucket over its own scope only: the entries of the dense
    # tables where every agent outside the scope is at 0 (the bucket is constant along them).  A
    # message is read with its own scope's coordinates alone; scopes are bit masks.
    # (`records` and `messages` are work rows of at least `total_size`.)
    used = np.zeros(edges, dtype=np.bool_)
    message_scope = np.zeros(n, dtype=np.int64)
    bucket_scope = np.zeros(n, dtype=np.int64)
    message_alive = np.zeros(n, dtype=np.bool_)
    factors = np.zeros(edges, dtype=np.int64)
    incoming = np.zeros(n, dtype=np.int64)
    reach = np.ones(n, dtype=np.int64)
    at = np.zeros(n, dtype=np.int64)
    for step in range(steps):
        x = order[step]
        bucket = records[step]
        joined = 1 << x
        nf, nm = 0, 0
        for e in range(edges):
            i, j = COMPLETE_EDGES[e, 0], COMPLETE_EDGES[e, 1]
            if constrained[e] and not used[e] and (i == x or j == x):
                used[e] = True
                joined |= (1 << i) | (1 << j)
                factors[nf] = e
                nf += 1
        for m in range(step):
            if message_alive[m] and message_scope[m] & (1 << x):
                message_alive[m] = False
                joined |= message_scope[m]
                incoming[nm] = m
                nm += 1
        for v in range(n):
            reach[v] = span[v] if joined & (1 << v) else 1
        for c0 in range(reach[0]):
            at[0] = c0
            for c1 in range(reach[1]):
                at[1] = c1
                for c2 in range(reach[2]):
                    at[2] = c2
                    for c3 in range(reach[3]):
                        at[3] = c3
                        index = c0 * stride[0] + c1 * stride[1] + c2 * stride[2] + c3 * stride[3]
                        value = 1
                        for f in range(nf):
                            e = factors[f]
                            if not allowed[e, at[COMPLETE_EDGES[e, 0]], at[COMPLETE_EDGES[e, 1]]]:
                                value = 0
                        for g in range(nm):
                            m = incoming[g]
                            read = 0
                            for v in range(n):
                                if message_scope[m] & (1 << v):
                                    read += at[v] * stride[v]
                            value *= messages[m, read]
                        bucket[index] = value
                        summed = index - at[x] * stride[x]
                        if at[x] == 0:
                            messages[step, summed] = value
                        else:
                            messages[step, summed] += value
        bucket_scope[step] = joined
        message_scope[step] = joined & ~(1 << x)
        message_alive[step] = True
    feasible = 1
    for m in range(steps):
        if message_alive[m]:
            feasible *= messages[m, 0]
    if feasible == 0:
        return INFEASIBLE
    values = np.zeros(n, dtype=np.int64)
    for v in range(n):
        if not bound[v]:
            values[v] = _draw_below(next32, state, sizes[v])
    for step in range(steps - 1, -1, -1):
        x = order[step]
        base = 0
        for v in range(n):
            if v != x and bucket_scope[step] & (1 << v):
                base += values[v] * stride[v]
        total = 0
        for a in range(sizes[x]):
            total += records[step, base + a * stride[x]]
        u = _draw_below(next32, state, total)
        cumulative, chosen = 0, sizes[x] - 1
        for a in range(sizes[x]):
            cumulative += records[step, base + a * stride[x]]
            if cumulative > u:  # `searchsorted(cum, u, side="right")`
                chosen = a
                break
        values[x] = chosen
    for i in range(n):
        joint[i] = doms[i, values[i]]
    return SOLVED


@kernel
def _solve_four(mask: np.ndarray, q_unary: np.ndarray, q_pair: np.ndarray, ok: np.ndarray, next32: Any, state: int,
                tol: float, joint: np.ndarray) -> int:
    """`solve_exact` of one four-agent problem on the complete graph (see above) into `joint`; its status."""
    n, actions = mask.shape
    doms, sizes = _domains(mask)
    if sizes.min() == 0:
        return INFEASIBLE
    s0, s1, s2, s3 = sizes[0], sizes[1], sizes[2], sizes[3]
    u = np.zeros((n, actions))
    for i in range(n):
        for p in range(sizes[i]):
            u[i, p] = q_unary[i, doms[i, p]]
    t = np.zeros((len(COMPLETE_EDGES), actions, actions))
    for e in range(len(COMPLETE_EDGES)):
        i, j = COMPLETE_EDGES[e, 0], COMPLETE_EDGES[e, 1]
        constrained = False
        for p in range(sizes[i]):
            for r in range(sizes[j]):
                t[e, p, r] = q_pair[e, doms[i, p], doms[j, r]]
                if not ok[e, doms[i, p], doms[j, r]]:
                    constrained = True
        if constrained:  # `solve_exact` adds a 0 / -inf penalty table only to a scope with a forbidden pair
            for p in range(sizes[i]):
                for r in range(sizes[j]):
                    t[e, p, r] = t[e, p, r] + (0.0 if ok[e, doms[i, p], doms[j, r]] else -np.inf)
    e01, e02, e03, e12, e13, e23 = 0, 1, 2, 3, 4, 5
    # The buckets of agents 0 and 1 are not kept: decoding recomputes the one row of each it reads.
    m0 = np.empty((s1, s2, s3))
    for b in range(s1):
        for c in range(s2):
            partial = (u[0, 0] + t[e01, 0, b]) + t[e02, 0, c]
            for d in range(s3):
                m0[b, c, d] = partial + t[e03, 0, d]
    for a in range(1, s0):
        for b in range(s1):
            for c in range(s2):
                partial = (u[0, a] + t[e01, a, b]) + t[e02, a, c]
                for d in range(s3):
                    v = partial + t[e03, a, d]
                    if v > m0[b, c, d]:
                        m0[b, c, d] = v
    m1 = np.empty((s2, s3))
    for b in range(s1):
        for c in range(s2):
            partial = u[1, b] + t[e12, b, c]
            for d in range(s3):
                v = (partial + t[e13, b, d]) + m0[b, c, d]
                if b == 0 or v > m1[c, d]:
                    m1[c, d] = v
    t2 = np.empty((s2, s3))
    m2 = np.full(s3, -np.inf)
    for c in range(s2):
        for d in range(s3):
            v = (u[2, c] + t[e23, c, d]) + m1[c, d]
            t2[c, d] = v
            if c == 0 or v > m2[d]:
                m2[d] = v
    t3 = np.empty(s3)
    best = -np.inf
    for d in range(s3):
        t3[d] = u[3, d] + m2[d]
        if d == 0 or t3[d] > best:
            best = t3[d]
    if not np.isfinite(0.0 + best):
        return INFEASIBLE
    c3 = _pick(t3, next32, state, tol)
    c2 = _pick(t2[:, c3].copy(), next32, state, tol)
    row1 = np.empty(s1)
    for b in range(s1):
        row1[b] = ((u[1, b] + t[e12, b, c2]) + t[e13, b, c3]) + m0[b, c2, c3]
    c1 = _pick(row1, next32, state, tol)
    row0 = np.empty(s0)
    for a in range(s0):
        row0[a] = ((u[0, a] + t[e01, a, c1]) + t[e02, a, c2]) + t[e03, a, c3]
    c0 = _pick(row0, next32, state, tol)
    joint[0], joint[1], joint[2], joint[3] = doms[0, c0], doms[1, c1], doms[2, c2], doms[3, c3]
    return SOLVED


def select_batch(masks: np.ndarray, q_unary: np.ndarray, q_pair: np.ndarray, on: np.ndarray,
                 constraint_tables: tuple[np.ndarray, ...], min_choices: int, rngs: Sequence[np.random.Generator],
                 epsilons: np.ndarray, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every lane's joint action at the first constraint level as `LinearLearner._select` makes it
    on `linear.problem_from(...)` with `rngs[k]`: exploring with probability `epsilons[k]` (a
    `rng.random()` draw when it is not 0) by `selection.sample_feasible`, else by
    `selection.solve_exact`, for four players on the complete graph: masks (L, 4, A), payoffs
    (L, 4, A) and (L, 6, A, A) on `COMPLETE_EDGES`, the constraint types switched on (L, types),
    the features' constraint tables.  Returns (joints (L, 4), status (L,): `SOLVED` or
    `INFEASIBLE`, explores (L,)), each
    generator where the per-lane learner leaves it."""
    lanes = len(rngs)
    cc, kind, agents, allowed, constraint_count = constraint_tables
    joints = np.zeros((lanes, AGENTS), dtype=np.int64)
    status = np.zeros(lanes, dtype=np.int64)
    explores = np.zeros(lanes, dtype=np.bool_)
    if not lanes:
        return joints, status, explores
    next32, next_double, states = draw_functions(rngs)
    _select_lanes(next32, next_double, states, np.asarray(epsilons, dtype=np.float64), masks, q_unary, q_pair, on, cc,
                  kind, agents, allowed, constraint_count, min_choices, tol, joints, status, explores)
    return joints, status, explores


def draw_functions(rngs: Sequence[np.random.Generator]) -> tuple[Any, Any, np.ndarray]:
    """numpy's ctypes functions `next_uint32` and `next_double` of the generators' bit generator
    (one class: the same C functions for every instance) and each generator's state address."""
    bit_type = type(rngs[0].bit_generator)
    states = np.empty(len(rngs), dtype=np.int64)
    for k, rng in enumerate(rngs):
        bits = rng.bit_generator
        if type(bits) is not bit_type:
            raise ValueError(f"the lanes' generators mix bit generators: {bit_type.__name__} and {type(bits).__name__}")
        states[k] = bits.ctypes.state_address
    interface = rngs[0].bit_generator.ctypes
    return interface.next_uint32, interface.next_double, states


@kernel
def _four_term_payoffs(rows: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """`out[m]` = ``rows[m] @ w`` for (M, 4) rows, as numpy's matmul (OpenBLAS's gemv) rounds a row
    of four terms: the four products, added (0 + 2) + (1 + 3), then added to the output's 0."""
    for m in range(rows.shape[0]):
        out[m] = 0.0 + ((rows[m, 0] * w[0] + rows[m, 2] * w[2]) + (rows[m, 1] * w[1] + rows[m, 3] * w[3]))


_FOUR_TERMS: list[bool] = []


def four_term_payoffs() -> bool:
    """Whether `_four_term_payoffs` rounds as numpy's matmul does on this machine (checked once,
    on random pair features of every magnitude and of negative zeros, in the shape the trainer
    multiplies): `pair_payoffs` relies on it then."""
    if not _FOUR_TERMS:
        ok = COMPILED
        g = np.random.default_rng(0)
        for scale in (0, 2, 5) if ok else ():
            P = np.round(g.standard_normal((8, 6, 9, 9, PAIR_FEATURES)) * 10.0 ** g.integers(-scale, scale + 1, (8, 6, 9, 9, 1)), 3)
            P[0] = -0.0 * g.random(P.shape[1:])  # rows of negative zeros: numpy's products sum to 0.0
            P[1, :, :, :, 0] = 1.0
            w = g.standard_normal(PAIR_FEATURES) * 10.0 ** -scale
            out = np.empty(P.shape[:-1])
            _four_term_payoffs(P.reshape(-1, PAIR_FEATURES), w, out.reshape(-1))
            want = P @ w
            ok = ok and bool(np.array_equal(out, want) and np.array_equal(np.signbit(out), np.signbit(want)))
        _FOUR_TERMS.append(ok)
    return _FOUR_TERMS[0]


def pair_payoffs(pair: np.ndarray, w: np.ndarray) -> np.ndarray:
    """``pair @ w`` for the pair features (..., PAIR_FEATURES), bit for bit: compiled in one pass
    when `four_term_payoffs` holds (numpy multiplies each (A, PAIR_FEATURES) matrix in a call of its
    own), else numpy's product."""
    if pair.shape[-1] != PAIR_FEATURES or not pair.flags.c_contiguous or not four_term_payoffs():
        return np.asarray(pair @ w)
    out = np.empty(pair.shape[:-1])
    _four_term_payoffs(pair.reshape(-1, PAIR_FEATURES), np.ascontiguousarray(w, dtype=np.float64), out.reshape(-1))
    return out


def row_dots(rows: np.ndarray) -> np.ndarray:
    """(M,) each row's dot product with itself, as the 1-D `row @ row` computes it: each
    (1, K) @ (K, 1) product of a batched matmul goes to the same dot routine."""
    products: np.ndarray = np.matmul(rows[:, None, :], rows[:, :, None])
    return products[:, 0, 0]


@kernel
def apply_in_order(weights: np.ndarray, steps: np.ndarray, gradients: np.ndarray) -> None:
    """`weights += steps[m] * gradients[m]` for m = 0, 1, ... in turn, on 1-D weights and (M, K)
    gradients (each product rounded, then added, as numpy's two operations make it)."""
    for m in range(len(steps)):
        for i in range(len(weights)):
            weights[i] = weights[i] + steps[m] * gradients[m, i]


# -- the `aggressive` team over the batch -------------------------------------------------------
_MIRRORED = np.array([0, 1, 4, 3, 2], dtype=np.int64)
"""Canonical moves -> the engine's for team 1 (E and W swap), as `Pitch.real`."""
_STEP_X = np.array([0, 0, 1, 0, -1], dtype=np.int64)
_STEP_Y = np.array([0, -1, 0, 1, 0], dtype=np.int64)
_STAY, _NORTH, _EAST, _SOUTH, _WEST = 0, 1, 2, 3, 4


def aggressive_actions(batch: Any, side: int) -> np.ndarray:
    """(B, side's players) the actions `ai.soccer.aggressive.AggressiveTeam` plays in every lane
    (a finished lane: every player stays), from the batch's arrays."""
    units = np.flatnonzero(batch.unit_team == side).astype(np.int64)
    foes = np.flatnonzero(batch.unit_team != side).astype(np.int64)
    geometry = np.array([(c.width, c.height, c.goal_rows[0], c.goal_rows[1], c.shoot_range) for c in batch.configs],
                        dtype=np.int64)[batch.scenario]
    out = np.zeros((batch.batch_size, len(units)), dtype=np.int64)
    _aggressive_lanes(batch.x, batch.y, batch.ball_holder, batch.done, batch.unit_team, units, foes, geometry, side, out)
    return out


@kernel
def _on_cells(x: int, y: int, xs: np.ndarray, ys: np.ndarray) -> bool:
    for k in range(len(xs)):
        if xs[k] == x and ys[k] == y:
            return True
    return False


@kernel
def _step_toward(x: int, y: int, tx: int, ty: int, mine_x: np.ndarray, mine_y: np.ndarray, foe_x: np.ndarray,
                 foe_y: np.ndarray, extra_x: np.ndarray, extra_y: np.ndarray, with_foes: bool,
                 into_target: bool) -> int:
    """`Pitch.step_toward`: a step nearer the target (the larger gap's axis first) onto a cell not
    blocked (own players, but for the target's cell when `into_target`; opponents when
    `with_foes`; the extra cells), else STAY."""
    gx, gy = tx - x, ty - y
    if gx == 0 and gy == 0:
        return _STAY
    mx = _EAST if gx > 0 else _WEST
    my = _SOUTH if gy > 0 else _NORTH
    first, second = (mx, my) if abs(gx) >= abs(gy) else (my, mx)
    for turn in range(2):
        a = first if turn == 0 else second
        if (a == mx and gx == 0) or (a == my and gy == 0):
            continue
        nx, ny = x + _STEP_X[a], y + _STEP_Y[a]
        mine = _on_cells(nx, ny, mine_x, mine_y) and not (into_target and nx == tx and ny == ty)
        if not (mine or (with_foes and _on_cells(nx, ny, foe_x, foe_y)) or _on_cells(nx, ny, extra_x, extra_y)):
            return a
    return _STAY


@kernel
def _aggressive_lanes(xs: np.ndarray, ys: np.ndarray, holders: np.ndarray, done: np.ndarray, unit_team: np.ndarray,
                      units: np.ndarray, foes: np.ndarray, geometry: np.ndarray, side: int, out: np.ndarray) -> None:
    """`AggressiveTeam.act` of every lane, in the canonical frame (see `ai.soccer.tactics`)."""
    n, f = len(units), len(foes)
    mine_x = np.zeros(n, dtype=np.int64)
    mine_y = np.zeros(n, dtype=np.int64)
    foe_x = np.zeros(f, dtype=np.int64)
    foe_y = np.zeros(f, dtype=np.int64)
    extra_x = np.zeros(4, dtype=np.int64)
    extra_y = np.zeros(4, dtype=np.int64)
    nowhere = np.zeros(0, dtype=np.int64)
    for lane in range(len(holders)):
        if done[lane]:
            out[lane, :] = _STAY
            continue
        width, height, g0, g1, shoot_range = (geometry[lane, 0], geometry[lane, 1], geometry[lane, 2],
                                              geometry[lane, 3], geometry[lane, 4])
        for i in range(n):
            x = xs[lane, units[i]]
            mine_x[i], mine_y[i] = (width - 1 - x if side == 1 else x), ys[lane, units[i]]
        for j in range(f):
            x = xs[lane, foes[j]]
            foe_x[j], foe_y[j] = (width - 1 - x if side == 1 else x), ys[lane, foes[j]]
        holder = holders[lane]
        carrier, foe_carrier = -1, -1
        for i in range(n):
            if units[i] == holder:
                carrier = i
        for j in range(f):
            if foes[j] == holder:
                foe_carrier = j
        if carrier >= 0:
            bx, by = mine_x[carrier], mine_y[carrier]
        else:
            bx, by = foe_x[foe_carrier], foe_y[foe_carrier]
        for i in range(n):
            x, y = mine_x[i], mine_y[i]
            if i == carrier:
                if g0 <= y <= g1 and width - x <= shoot_range:
                    action = SHOOT
                else:
                    action = _dribble_at_goal(x, y, width, height, g0, g1, shoot_range, mine_x, mine_y, foe_x, foe_y)
            elif carrier >= 0:
                # Around the own carrier: N, its front (E), S, W, as `AggressiveTeam` lists them.
                extra_x[0], extra_y[0] = bx, by - 1
                extra_x[1], extra_y[1] = bx + 1, by
                extra_x[2], extra_y[2] = bx, by + 1
                extra_x[3], extra_y[3] = bx - 1, by
                if x == bx + 1 and y == by:
                    aside = y + (1 if 2 * y < height else -1)
                    ball = np.array([bx], dtype=np.int64)
                    action = _step_toward(x, y, x, aside, mine_x, mine_y, foe_x, foe_y, ball,
                                          np.array([by], dtype=np.int64), True, False)
                elif _on_cells(x, y, extra_x, extra_y):
                    action = _STAY
                else:
                    action = _step_toward(x, y, bx, by, mine_x, mine_y, foe_x, foe_y, extra_x, extra_y, True, False)
            else:
                # Toward the ball, into the opposing carrier's cell once adjacent (a tackle): only
                # the own players' cells other than the ball's are blocked.
                action = _step_toward(x, y, bx, by, mine_x, mine_y, foe_x, foe_y, nowhere, nowhere, False, True)
            out[lane, i] = _MIRRORED[action] if side == 1 and action < SHOOT else action


@kernel
def _dribble_at_goal(x: int, y: int, width: int, height: int, g0: int, g1: int, shoot_range: int,
                     mine_x: np.ndarray, mine_y: np.ndarray, foe_x: np.ndarray, foe_y: np.ndarray) -> int:
    """`tactics.dribble_at_goal`: east, or toward the mouth rows once near it, sidestepping an occupied cell."""
    if y < g0:
        toward = _SOUTH
    elif y > g1:
        toward = _NORTH
    else:
        toward = _SOUTH if 2 * y < g0 + g1 else _NORTH
    away = _NORTH if toward == _SOUTH else _SOUTH
    near = width - x <= shoot_range
    in_mouth = g0 <= y <= g1
    order = np.array([toward, _EAST, -1]) if near and not in_mouth else np.array([_EAST, toward, away])
    for a in order:
        if a < 0:
            continue
        nx, ny = x + _STEP_X[a], y + _STEP_Y[a]
        if 0 <= nx < width and 0 <= ny < height and not (_on_cells(nx, ny, mine_x, mine_y)
                                                         or _on_cells(nx, ny, foe_x, foe_y)):
            return int(a)
    if x == width - 1 and in_mouth:
        return _EAST
    return _STAY
