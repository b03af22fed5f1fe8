"""Grid soccer as a learning domain: predicates, features and coordination constraints.

Everything is seen from the team's own attacking direction ("forward" is east for team 0, west
for team 1), so one set of weights serves either side.  The coordination constraints:

- ``no_bad_pass`` (from the thesis): the carrier does not pass along a lane an opponent stands
  on (it would be intercepted).  Some states need a risky pass, so whether to apply it is
  learned by the top level.
- ``shoot_when_close`` (unary): a carrier in the goal mouth, at most 2 columns from the goal line
  with a clear row, shoots.
- ``no_collision`` (pair): two teammates do not step into the same cell.
- ``one_presser`` (pair): when the opponents have the ball, two teammates near its carrier do not
  both close in on it (one presses, the other covers).

Two libraries of them (`ai.learners.config.CONSTRAINT_LIBRARIES`).  In ``narrowing``, the
default, ``no_bad_pass`` is a pair constraint over the carrier and each teammate it could pass
to: the pass is forbidden along a lane an opponent stands on, and, along a free lane, together
with the receiver stepping into an opponent's cell (it would lose the ball it has just
received: a pass resolves before anyone moves, and the receiver dribbles on the same tick).
``shoot_when_close`` leaves the carrier a choice: shoot, or step forward (over the goal line in
the mouth, a goal).  ``marking`` (pair, narrowing only): when the opponents have the ball, two
teammates whose nearest opponent off the ball is the same one, both within 4 cells of it, do not
both close in on it (one defender per attacker); ``pass_and_run`` (pair, narrowing only): the
receiver of a pass along a free lane runs with it, forward or across, not back and not standing
(it dribbles on the tick it receives).  ``shoot_when_close`` alone is then the "unary constraints only" set.  In
``v1``, the library the shipped teams were trained with, ``no_bad_pass`` is unary (the carrier's
passes alone) and ``shoot_when_close`` allows the shot only; the two form the unary set.

Tactic features (`tactics` = true): the knowledge of the built-in `scripted` tactic
(`ai.soccer.scripted.ScriptedTeam.plan`), each a separate feature whose weight is learned
(`TACTIC_UNARY`):

- ``plan_step``: the action `scripted`'s plan gives this player in its role, the roles given by
  distance to the ball and the goals (the carrier's best option, the pass receiver's run,
  strikers, supports; presser, goal-side blocker, keeper, lane markers);
- ``pass_value``: the carrier's expected value of the action as `scripted` weighs it (safe
  passes, dribbles, shots, holding), minus the best one's, over the value of a goal, in [-1, 0]
  (-1 for an action it does not weigh: a blocked pass, a step into an occupied cell);
- ``receiver_scores``: a pass to a receiver's chance to score from its cell next tick (1 on the
  last column of the mouth, else the shot's chance there);
- ``open_lane``: in possession, off the ball: the cell after the action has a pass lane from the
  ball with no opponent on it;
- ``marks_lane``: out of possession: the cell after the action stands on the pass lane from the
  carrier to an opponent (marking).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision
from arena.games.soccer import rules
from arena.games.soccer.rules import PASS, bresenham

DX = np.array(rules.DX, dtype=np.int64)
DY = np.array(rules.DY, dtype=np.int64)
SHOOT = rules.ACTION_NAMES.index("SHOOT")
MAX_NEIGHBOURS = 3
TACTIC_UNARY = ("plan_step", "pass_value", "receiver_scores", "open_lane", "marks_lane")
"""The tactic features (see the module's docs)."""
_CANONICAL = np.array([0, 1, 4, 3, 2])
"""Team 1's real moves in `scripted`'s canonical frame (attacking east): E and W swap."""


class SoccerDomain:
    """Features and CCs of grid soccer for one team."""

    unary_names: tuple[str, ...] = (
        "stay", "move", "shoot_p", "shoot_blocked", "shoot_hopeless", "pass_free", "pass_advance", "pass_blocked",
        "dribble_forward", "dribble_to_mouth", "dribble_pressure", "dribble_into_opponent", "dribble_score",
        "support_open", "support_forward", "spacing", "press", "tackle", "goal_side",
    )
    pair_names = ("same_cell", "both_chase", "crowd", "pass_and_run")
    constraint_names: tuple[str, ...] = ("no_bad_pass", "shoot_when_close", "no_collision", "one_presser")
    constraint_kinds: tuple[str, ...] = ("unary", "unary", "pair", "pair")
    top_names = ("bias", "possession", "ball_forward", "score_diff", "carrier_pressed")
    local_top_names = ("bias", "carrier", "possession", "ball_distance", "forward", "marked")
    """A player's own situation, from which a per-agent top level chooses its constraints: it has
    the ball, its team has it, its distance to the ball (over 10, at most 1), how far up the
    field it stands (0 at its own goal line, 1 at the other), and an opponent next to it."""

    aims = False
    curve_label = "goal difference"

    @classmethod
    def for_config(cls, config: Any, constraints: str = "narrowing", aim: int = 0, tactics: bool = False) -> SoccerDomain:
        """The domain of a game config: its shooting range and tackle chance, the constraint library
        and the tactic features (`tactics`; no aiming)."""
        if aim:
            raise ValueError("soccer players do not aim: aim_targets is for games with targeted holds")
        return cls(shoot_range=config.shoot_range, constraints=constraints, tactics=tactics,
                   tackle_p=float(getattr(config, "tackle_p", 0.5)))

    def __init__(self, shoot_range: int = 4, constraints: str = "narrowing", tactics: bool = False,
                 tackle_p: float = 0.5) -> None:
        self.shoot_range = shoot_range
        self.constraints = constraints
        self.tactics = tactics
        self.planner: Any = None
        """With `tactics`: the `scripted` tactic whose plan and weighed options the features read."""
        if tactics:
            from ai.soccer.scripted import ScriptedTeam

            self.unary_names = SoccerDomain.unary_names + TACTIC_UNARY
            self.planner = ScriptedTeam().configure(shoot_range, tackle_p)
        self.min_choices = 2 if constraints == "narrowing" else 1
        """The fewest actions a unary constraint may leave a unit that has more (see `problem_from`)."""
        if constraints == "narrowing":
            self.constraint_names = SoccerDomain.constraint_names + ("marking", "pass_and_run")
            self.constraint_kinds = ("pair", "unary", "pair", "pair", "pair", "pair")

    def decide(self, obs: dict[str, Any]) -> Decision:
        team = int(obs["team"])
        units = np.asarray(obs["units"], dtype=np.int64)
        n = len(units)
        mask = np.asarray(obs["mask"], dtype=bool)
        n_actions = mask.shape[1]
        width, height = int(obs["width"]), int(obs["height"])
        x = np.asarray(obs["x"], dtype=np.int64)
        y = np.asarray(obs["y"], dtype=np.int64)
        sign = 1 if team == 0 else -1
        goal_x = width if team == 0 else -1
        own_goal_x = -1 if team == 0 else width
        lo, hi = int(obs["goal_rows"][0]), int(obs["goal_rows"][1])
        holder = int(obs["ball_holder"])
        teams = np.asarray(obs["unit_team"])
        we_have = teams[holder] == team
        foes = np.flatnonzero(teams != team)
        foe_cells = {(int(x[f]), int(y[f])) for f in foes}

        px, py = x[units], y[units]
        nx = np.clip(px[:, None] + DX[None, :], -1, width)
        ny = np.clip(py[:, None] + DY[None, :], 0, height - 1)
        f = np.zeros((n, n_actions, len(self.unary_names)))
        f[:, 0, 0] = 1.0
        f[:, 1:5, 1] = 1.0
        forward = np.zeros(5)
        forward[2], forward[4] = sign, -sign
        hx, hy = int(x[holder]), int(y[holder])
        dist_ball = np.abs(px - hx) + np.abs(py - hy)
        dist_ball_next = np.abs(nx - hx) + np.abs(ny - hy)
        teammates_d = np.abs(px[:, None] - px[None, :]) + np.abs(py[:, None] - py[None, :])
        np.fill_diagonal(teammates_d, 99)
        nearest_mate = teammates_d.min(axis=1)
        lane_free = {}
        for k in range(n):
            unit = int(units[k])
            if unit == holder:
                self._carrier_features(f[k], k, units, px, py, nx, ny, forward, foe_cells, goal_x, lo, hi, sign, width, lane_free)
                continue
            moves = slice(1, 5)
            if we_have:
                cx, cy = hx, hy
                free_now = self._lane_clear(cx, cy, int(px[k]), int(py[k]), foe_cells)
                for a in range(1, 5):
                    tx, ty = int(nx[k, a]), int(ny[k, a])
                    f[k, a, 13] = float(self._lane_clear(cx, cy, tx, ty, foe_cells)) - float(free_now)
                f[k, moves, 14] = forward[1:5]
            else:
                f[k, moves, 16] = np.clip(dist_ball[k] - dist_ball_next[k, 1:5], -1, 1)
                for a in range(1, 5):
                    if (int(nx[k, a]), int(ny[k, a])) == (hx, hy):
                        f[k, a, 17] = 1.0
                # goal side: closer to the line from the ball to the middle of our goal mouth
                mid_y = (lo + hi) / 2
                f[k, moves, 18] = np.clip(self._off_line(px[k], py[k], hx, hy, own_goal_x, mid_y)
                                          - self._off_line(nx[k, 1:5], ny[k, 1:5], hx, hy, own_goal_x, mid_y), -1, 1)
            mates_next = np.abs(nx[k, 1:5, None] - np.delete(px, k)[None, :]) + np.abs(ny[k, 1:5, None] - np.delete(py, k)[None, :])
            f[k, moves, 15] = np.clip(mates_next.min(axis=1) - nearest_mate[k], -1, 1) * (nearest_mate[k] < 3)

        if self.tactics:
            self._tactic_features(obs, f, units, nx, ny, holder, we_have, foes, foe_cells, x, y)
        edges = self._edges(n, teammates_d)
        pair = self._pair_features(edges, units, nx, ny, dist_ball, dist_ball_next, holder, we_have, forward, n_actions)
        constraints = self._constraints(units, px, py, nx, ny, holder, we_have, lane_free, foe_cells, goal_x, lo, hi,
                                        dist_ball, dist_ball_next, edges, n_actions)
        if self.constraints == "narrowing" and not we_have:
            constraints += self._marking(edges, px, py, nx, ny, x[foes[foes != holder]], y[foes[foes != holder]], n_actions)
        pressed = float(any(abs(int(x[foe]) - hx) + abs(int(y[foe]) - hy) <= 1 for foe in foes)) if we_have else 0.0
        top = np.array([1.0, float(we_have), (sign * (hx - (width - 1) / 2)) / width + 0.5,
                        float(np.clip((obs["score"][team] - obs["score"][1 - team]) / 3, -1, 1)), pressed])
        positions = np.stack([px, py], axis=1).astype(np.float64)
        forward_share = (px if team == 0 else width - 1 - px) / max(1, width - 1)
        marked = np.array([any(abs(int(px[k]) - fx) + abs(int(py[k]) - fy) <= 1 for fx, fy in foe_cells) for k in range(n)])
        local_top = np.stack([np.ones(n), (units == holder).astype(float), np.full(n, float(we_have)),
                              np.minimum(1.0, dist_ball / 10.0), forward_share, marked.astype(float)], axis=1)
        return Decision(units, mask, f, edges, pair, constraints, top, np.ones(n, dtype=bool), positions, local_top)

    def _carrier_features(self, row, k, units, px, py, nx, ny, forward, foe_cells, goal_x, lo, hi, sign, width, lane_free):
        cx, cy = int(px[k]), int(py[k])
        d = abs(goal_x - cx)
        blocked = any((fx, cy) in foe_cells for fx in range(min(cx, goal_x) + 1, max(cx, goal_x)))
        in_mouth = lo <= cy <= hi
        if blocked:
            row[SHOOT, 3] = 1.0
        elif in_mouth and d <= self.shoot_range:
            row[SHOOT, 2] = 1.0 - (d - 1) / self.shoot_range
        else:
            row[SHOOT, 4] = 1.0
        mates = [m for m in range(len(units)) if m != k]
        for j, m in enumerate(mates):
            clear = self._lane_clear(cx, cy, int(px[m]), int(py[m]), foe_cells)
            lane_free[m] = clear
            action = PASS + j
            if clear:
                row[action, 5] = 1.0
                row[action, 6] = sign * (int(px[m]) - cx) / width
            else:
                row[action, 7] = 1.0
        for a in range(1, 5):
            tx, ty = int(nx[k, a]), int(ny[k, a])
            row[a, 8] = forward[a]
            if not in_mouth:
                row[a, 9] = float(abs(ty - (lo + hi) / 2) < abs(cy - (lo + hi) / 2))
            row[a, 10] = sum((tx + ex, ty + ey) in foe_cells for ex, ey in ((1, 0), (-1, 0), (0, 1), (0, -1))) / 2
            row[a, 11] = float((tx, ty) in foe_cells)
            row[a, 12] = float(tx == goal_x and lo <= ty <= hi)

    def _tactic_features(self, obs: dict[str, Any], f: np.ndarray, units: np.ndarray, nx: np.ndarray, ny: np.ndarray,
                         holder: int, we_have: bool, foes: np.ndarray, foe_cells: set[tuple[int, int]], x: np.ndarray,
                         y: np.ndarray) -> None:
        """Fill the tactic features of `f` (units, actions, features) from `scripted`'s plan and terms."""
        from ai.soccer.tactics import Pitch

        base = len(SoccerDomain.unary_names)
        plan_step, pass_value, receiver_scores, open_lane, marks_lane = range(base, base + len(TACTIC_UNARY))
        pitch = Pitch(obs, self.shoot_range)
        planner = self.planner
        plan = pitch.real(planner.plan(pitch))
        rows = np.arange(len(units))
        f[rows, np.asarray(plan), plan_step] = 1.0
        hx, hy = int(x[holder]), int(y[holder])
        if we_have:
            carrier = pitch.carrier
            options = planner.options
            best = max(options.values())
            values = f[carrier, :, pass_value]
            values[:] = -1.0
            for action, value in options.items():
                real = int(_CANONICAL[action]) if action < SHOOT and pitch.side == 1 else action
                values[real] = max(-1.0, (value - best) / planner.goal)
            for j, mate in enumerate(m for m in range(len(units)) if m != carrier):
                cell = pitch.mine[mate]
                scoring = cell[0] == pitch.width - 1 and pitch.in_mouth(cell[1])
                f[carrier, PASS + j, receiver_scores] = 1.0 if scoring else pitch.shot_chance(cell)
            for k in range(len(units)):
                if k != carrier:
                    for a in range(5):
                        f[k, a, open_lane] = float(self._lane_clear(hx, hy, int(nx[k, a]), int(ny[k, a]), foe_cells))
            return
        lanes: set[tuple[int, int]] = set()
        for foe in foes.tolist():
            if foe != holder:
                lanes.update(bresenham(hx, hy, int(x[foe]), int(y[foe]))[1:-1])
        if lanes:
            for k in range(len(units)):
                for a in range(5):
                    f[k, a, marks_lane] = float((int(nx[k, a]), int(ny[k, a])) in lanes)

    @staticmethod
    def _lane_clear(x0: int, y0: int, x1: int, y1: int, foe_cells: set) -> bool:
        return not any(cell in foe_cells for cell in bresenham(x0, y0, x1, y1))

    @staticmethod
    def _off_line(x, y, bx, by, gx, gy):
        """Distance of points (x, y) from the segment's line ball -> goal centre, normalised."""
        lx, ly = gx - bx, gy - by
        norm = max(1e-9, float(np.hypot(lx, ly)))
        return np.abs((np.asarray(x) - bx) * ly - (np.asarray(y) - by) * lx) / norm / 3.0

    @staticmethod
    def _edges(n: int, teammates_d: np.ndarray) -> np.ndarray:
        chosen = set()
        for k in range(n):
            for m in np.argsort(teammates_d[k], kind="stable")[:MAX_NEIGHBOURS].tolist():
                chosen.add((min(k, m), max(k, m)))
        return np.array(sorted(chosen), dtype=np.int64).reshape(-1, 2)

    @staticmethod
    def _marking(edges: np.ndarray, px: np.ndarray, py: np.ndarray, nx: np.ndarray, ny: np.ndarray, ox: np.ndarray,
                 oy: np.ndarray, n_actions: int) -> list[ConstraintInstance]:
        """`marking`: two teammates closest to the same opponent off the ball do not both close in on it."""
        if not len(ox):
            return []
        d = np.abs(px[:, None] - ox[None, :]) + np.abs(py[:, None] - oy[None, :])       # (N, O)
        nearest = d.argmin(axis=1)
        found = []
        for a, b in edges.tolist():
            o = nearest[a]
            if o != nearest[b] or d[a, o] > 4 or d[b, o] > 4:
                continue
            closer = [np.zeros(n_actions, dtype=bool) for _ in range(2)]
            for side, k in enumerate((a, b)):
                closer[side][:5] = np.abs(nx[k] - ox[o]) + np.abs(ny[k] - oy[o]) < d[k, o]
            found.append(ConstraintInstance(4, "pair", (a, b), ~(closer[0][:, None] & closer[1][None, :])))
        return found

    @staticmethod
    def _pass_and_run(carrier: int, mates: list[int], lane_free: dict[int, bool], forward: int,
                      n_actions: int) -> list[ConstraintInstance]:
        """`pass_and_run`: a pass along a free lane goes with its receiver running forward or across
        (N, S, or `forward`: E for team 0, W for team 1)."""
        found = []
        running = np.zeros(n_actions, dtype=bool)
        running[[1, 3, forward]] = True
        for j, mate in enumerate(mates):
            if lane_free.get(mate, True):
                allowed = np.ones((n_actions, n_actions), dtype=bool)
                allowed[PASS + j] = running
                found.append(ConstraintInstance(5, "pair", (carrier, mate), allowed))
        return found

    @staticmethod
    def _bad_passes(carrier: int, mates: list[int], lane_free: dict[int, bool], nx: np.ndarray, ny: np.ndarray,
                    foe_cells: set, n_actions: int) -> list[ConstraintInstance]:
        """`no_bad_pass` as pair constraints over (carrier, receiver): no pass along a blocked lane,
        and no pass along a free one while the receiver steps into an opponent."""
        found = []
        for j, mate in enumerate(mates):
            allowed = np.ones((n_actions, n_actions), dtype=bool)
            if not lane_free.get(mate, True):
                allowed[PASS + j, :] = False
            else:
                for move in range(1, 5):
                    if (int(nx[mate, move]), int(ny[mate, move])) in foe_cells:
                        allowed[PASS + j, move] = False
            if not allowed.all():
                found.append(ConstraintInstance(0, "pair", (carrier, mate), allowed))
        return found

    def _pair_features(self, edges, units, nx, ny, dist_ball, dist_ball_next, holder, we_have, forward, n_actions):
        g = np.zeros((len(edges), n_actions, n_actions, len(self.pair_names)))
        if not len(edges):
            return g
        i, j = edges[:, 0], edges[:, 1]
        m = slice(0, 5)
        g[:, m, m, 0] = (nx[i][:, :, None] == nx[j][:, None, :]) & (ny[i][:, :, None] == ny[j][:, None, :])
        if not we_have:
            closer_i = (dist_ball_next[i] < dist_ball[i][:, None]).astype(float)
            closer_j = (dist_ball_next[j] < dist_ball[j][:, None]).astype(float)
            g[:, m, m, 1] = closer_i[:, :, None] * closer_j[:, None, :]
        near = np.abs(nx[i][:, :, None] - nx[j][:, None, :]) + np.abs(ny[i][:, :, None] - ny[j][:, None, :])
        g[:, m, m, 2] = near < 2
        for e, (a, b) in enumerate(edges.tolist()):
            for passer, receiver, flip in ((a, b, False), (b, a, True)):
                if int(units[passer]) != holder:
                    continue
                j_index = receiver - (receiver > passer)
                action = PASS + j_index
                for move in (2, 4):
                    if forward[move] > 0:
                        if flip:
                            g[e, move, action, 3] = 1.0
                        else:
                            g[e, action, move, 3] = 1.0
        return g

    def _constraints(self, units, px, py, nx, ny, holder, we_have, lane_free, foe_cells, goal_x, lo, hi,
                     dist_ball, dist_ball_next, edges, n_actions) -> list[ConstraintInstance]:
        found = []
        narrowing = self.constraints == "narrowing"
        for k, unit in enumerate(units.tolist()):
            if unit != holder:
                continue
            mates = [m for m in range(len(units)) if m != k]
            if narrowing:
                found += self._bad_passes(k, mates, lane_free, nx, ny, foe_cells, n_actions)
                found += self._pass_and_run(k, mates, lane_free, 2 if goal_x > int(px[k]) else 4, n_actions)
            else:
                allowed = np.ones(n_actions, dtype=bool)
                for j, m in enumerate(mates):
                    if not lane_free.get(m, True):
                        allowed[PASS + j] = False
                if not allowed.all():
                    found.append(ConstraintInstance(0, "unary", (k,), allowed))
            cx, cy = int(px[k]), int(py[k])
            clear = not any((fx, cy) in foe_cells for fx in range(min(cx, goal_x) + 1, max(cx, goal_x)))
            if lo <= cy <= hi and abs(goal_x - cx) <= 2 and clear:
                only_shoot = np.zeros(n_actions, dtype=bool)
                only_shoot[SHOOT] = True
                if narrowing:
                    only_shoot[2 if goal_x > cx else 4] = True  # or step forward (E for team 0, W for team 1)
                found.append(ConstraintInstance(1, "unary", (k,), only_shoot))
        for a, b in edges.tolist():
            same = (nx[a][:5, None] == nx[b][None, :5]) & (ny[a][:5, None] == ny[b][None, :5])
            same[0, 0] = False
            if same.any():
                allowed = np.ones((n_actions, n_actions), dtype=bool)
                allowed[:5, :5] = ~same
                found.append(ConstraintInstance(2, "pair", (a, b), allowed))
            if not we_have and dist_ball[a] <= 3 and dist_ball[b] <= 3:
                closer_a = np.zeros(n_actions, dtype=bool)
                closer_b = np.zeros(n_actions, dtype=bool)
                closer_a[:5] = dist_ball_next[a] < dist_ball[a]
                closer_b[:5] = dist_ball_next[b] < dist_ball[b]
                allowed = ~(closer_a[:, None] & closer_b[None, :])
                found.append(ConstraintInstance(3, "pair", (a, b), allowed))
        return found
