"""The RTS as a learning domain: predicates, features and coordination constraints.

Predicates are computed for every agent and action from the observation, vectorised over
(agent, action, enemy): where the marine would stand after the action, its nearest enemy, whether
it is in range, ready, wounded, threatened.  The same predicates ground the features of the
linear value function and the coordination constraints (CCs):

Two libraries of them (`ai.learners.config.CONSTRAINT_LIBRARIES`).  In ``narrowing``, the
default, a unary constraint narrows a marine's choice but never decides it:

- ``fire_when_ready``: a ready marine in range holds (fires) or steps without leaving range and
  without closing on its nearest enemy;
- ``stand_ground``: the same choices for a marine in range whose weapon cools down;
- ``wait_when_far``: a marine far from the enemy does not close in on it (holds or steps level
  or away), or, away from its squad, holds or takes any step that closes up on it;
- the others as below; and a unary constraint that would leave a marine fewer than two actions
  (at the map's edge, hemmed in, or against another constraint) does not apply (see
  `ai.learners.linear.problem_from`).

``v1`` is the library the shipped teams were trained with, in which several unary constraints
decide the action outright (with all of them on, most marine-ticks have one allowed action):

- ``align`` (pair, from the thesis): two close marines facing the same oncoming enemy (just out
  of range) step apart along the line perpendicular to the enemy's direction, or hold, but not
  both hold: both then reach firing positions side by side instead of queueing.  For an enemy due
  north this allows {NW, W, SW, stay} x {NE, E, SE, stay} minus (stay, stay): 15 of 81.
- ``fire_when_ready`` (unary): a marine with a ready weapon and an enemy in range holds (fires).
- ``kite_when_cooling`` (unary): a marine whose weapon cools down with an enemy well inside its
  range steps away from that enemy (focus of the built-in `scripted` tactic).
- ``advance_when_idle`` (unary): a marine with no enemy near its range closes in.
- ``shelter_wounded`` (unary): a badly wounded marine near the enemy backs off.
- ``wait_when_far`` (unary): a marine whose nearest enemy is far (beyond range + 8) holds, or,
  away from its squad, takes the one step that most closes up on it: the squad gathers compact
  and lets the enemy come (holding in the spawn formation instead wins none of 20 against
  `aggressive`; any closing-up step, 10 of 20; the best step, 14).
- ``charge_when_near`` (unary): a marine whose nearest enemy is near but out of range closes in,
  so the compact squad meets the enemy together (a hand-written "wait, then charge" of these two
  beats `aggressive` about 9 times in 10 with the 9 plain actions).

- ``keep_spacing`` (pair): two coordinated marines near or in the fight, not yet adjacent, do not
  step next to each other: a spread squad brings more guns to bear and blocks itself less (a
  fixed weight against crowding wins 19 of 20 against `aggressive`, one for it 9).
- ``stand_ground`` (unary): a marine in range whose weapon cools down (and is not too close to
  kite) holds its firing position.

The unary CCs alone are the "unary constraints only" baseline; CGRL may switch on all of them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision

DX = np.array([0, 0, 1, 1, 1, 0, -1, -1, -1], dtype=np.int64)
DY = np.array([0, -1, -1, 0, 1, 1, 1, 0, -1], dtype=np.int64)
A = 9
STEP_LENGTH = np.hypot(DX, DY)
NEIGHBOURS = 2
"""Each marine's coordination-graph edges go to its nearest teammates (at most this many)."""
EDGE_RADIUS = 12.0
CONTACT = 8.0
"""An enemy within range + CONTACT cells is near: the fight is about to start."""


class RtsDomain:
    """Features and CCs of the tactical RTS for one team."""

    unary_names = (
        "hold", "move", "fire", "hold_cooling_in_range", "hold_far", "hold_near", "approach_far", "approach_near",
        "kite", "retreat_wounded", "threat_after", "in_range_after", "threat_after_wounded", "cohesion", "blocked_move",
        # Action-independent state features: they cannot change a choice, but they carry the value
        # of the state, so the action features above learn how much better one action is than
        # another instead of how good the states are in which it is usually taken.
        "live", "state_far", "state_near", "state_in_range", "state_wounded", "state_threatened",
        "own_strength", "enemy_strength",
    )
    pair_names = ("same_cell", "focus_fire", "advance_together", "split", "crowd", "spread_oncoming",
                  # action-independent, as for the unary features: the value of the pair's situation
                  "edge", "close_now", "edge_engaged")
    # Unary constraints that contradict each other for one agent apply in this order (see
    # `ai.learners.linear.problem_from`): patience before the plain advance.
    constraint_names = ("align", "keep_spacing", "fire_when_ready", "wait_when_far", "charge_when_near", "kite_when_cooling",
                        "stand_ground", "shelter_wounded", "advance_when_idle")
    constraint_kinds = ("pair", "pair", "unary", "unary", "unary", "unary", "unary", "unary", "unary")
    top_names = ("bias", "own_alive", "enemy_alive", "own_hp", "enemy_hp", "gap", "engaged", "far_share", "near_share")

    def __init__(self, constraints: str = "narrowing") -> None:
        self.constraints = constraints
        self.min_choices = 2 if constraints == "narrowing" else 1
        """The fewest actions a unary constraint may leave a unit that has more (see `problem_from`)."""

    def decide(self, obs: dict[str, Any]) -> Decision:
        units = np.asarray(obs["units"], dtype=np.int64)
        n = len(units)
        alive = np.asarray(obs["alive"])[units]
        mask = np.asarray(obs["mask"], dtype=bool)
        x = np.asarray(obs["x"], dtype=np.float64)
        y = np.asarray(obs["y"], dtype=np.float64)
        hp = np.asarray(obs["hp"], dtype=np.float64)
        max_hp = np.asarray(obs["max_hp"], dtype=np.float64)
        foes = np.flatnonzero(np.asarray(obs["alive"]) & (np.asarray(obs["unit_team"]) != obs["team"]))
        unary = np.zeros((n, A, len(self.unary_names)))
        empty_pairs = np.zeros((0, A, A, len(self.pair_names)))
        top = self._top(obs, units, alive, foes, x, y, hp, max_hp)
        positions = np.stack([x[units], y[units]], axis=1)
        if not alive.any() or not len(foes):
            return Decision(units, mask, unary, np.zeros((0, 2), dtype=np.int64), empty_pairs, [], top, alive, positions)

        live = np.flatnonzero(alive)
        me = units[live]
        px, py = x[me], y[me]
        width, height = float(obs["width"]), float(obs["height"])
        nx = np.clip(px[:, None] + DX[None, :], 0, width - 1)
        ny = np.clip(py[:, None] + DY[None, :], 0, height - 1)
        fx, fy = x[foes], y[foes]
        d_now = np.hypot(px[:, None] - fx[None, :], py[:, None] - fy[None, :])          # (L, M)
        d_next = np.hypot(nx[:, :, None] - fx[None, None, :], ny[:, :, None] - fy[None, None, :])  # (L, A, M)
        my_range = np.sqrt(np.asarray(obs["range2"], dtype=np.float64)[me])
        foe_range = np.sqrt(np.asarray(obs["range2"], dtype=np.float64)[foes])
        nearest = d_now.argmin(axis=1)
        rows = np.arange(len(me))
        dn = d_now[rows, nearest]
        dn_next = d_next[rows, :, nearest]                                               # (L, A)
        ready = np.asarray(obs["cooldown"])[me] == 0
        in_range = (d_now <= my_range[:, None]).any(axis=1)
        wounded = hp[me] / max_hp[me] < 0.4
        hold = np.zeros(A)
        hold[0] = 1.0
        move = 1.0 - hold
        delta = np.clip((dn_next - dn[:, None]) / 1.5, -1.0, 1.0)                       # + = away
        threat = (d_next <= foe_range[None, None, :]).sum(axis=2) / 4.0
        reach_after = (d_next <= my_range[:, None, None]).any(axis=2)

        cx, cy = px.mean(), py.mean()
        dc = np.hypot(px - cx, py - cy)
        dc_next = np.hypot(nx - cx, ny - cy)
        cohesion = np.where(dc[:, None] > 2.5, np.clip((dc[:, None] - dc_next) / 1.5, -1, 1), 0.0)
        living = np.asarray(obs["alive"])
        tx, ty = px[:, None].astype(np.int64) + DX[None, :], py[:, None].astype(np.int64) + DY[None, :]
        off_map = (tx < 0) | (tx >= width) | (ty < 0) | (ty >= height)
        cell = lambda cx, cy: cy * int(width) + cx  # noqa: E731
        taken = np.isin(cell(tx, ty), cell(x[living].astype(np.int64), y[living].astype(np.int64)))
        blocked = (off_map | taken).astype(np.float64)
        blocked[:, 0] = 0.0

        f = np.zeros((len(me), A, len(self.unary_names)))
        f[:, :, 0] = hold
        f[:, :, 1] = move
        f[:, :, 2] = hold * (ready & in_range)[:, None]
        f[:, :, 3] = hold * (~ready & in_range)[:, None]
        far = dn > my_range + CONTACT
        near = ~in_range & ~far
        f[:, :, 4] = hold * far[:, None]
        f[:, :, 5] = hold * near[:, None]
        f[:, :, 6] = move * -delta * far[:, None]
        f[:, :, 7] = move * -delta * near[:, None]
        f[:, :, 8] = move * delta * (~ready & in_range)[:, None]
        f[:, :, 9] = move * delta * wounded[:, None]
        f[:, :, 10] = threat
        f[:, :, 11] = reach_after
        f[:, :, 12] = threat * wounded[:, None]
        f[:, :, 13] = move * cohesion
        f[:, :, 14] = blocked
        f[:, :, 15] = 1.0
        f[:, :, 16] = far[:, None]
        f[:, :, 17] = near[:, None]
        f[:, :, 18] = in_range[:, None]
        f[:, :, 19] = wounded[:, None]
        f[:, :, 20] = (d_now <= foe_range[None, :]).sum(axis=1)[:, None] / 4.0
        f[:, :, 21] = top[3]
        f[:, :, 22] = top[4]
        unary[live] = f

        edges, pair = self._pairs(live, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, my_range)
        closer_up = dc_next < dc[:, None] - 0.3
        constraints = self._constraints(live, px, py, fx, fy, nearest, dn, dn_next, ready, in_range, wounded,
                                        my_range, edges, closer_up, dc, dc_next, nx, ny, near, reach_after)
        return Decision(units, mask, unary, edges, pair, constraints, top, alive, positions)

    def _pairs(self, live, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, my_range):
        count = len(live)
        if count < 2:
            return np.zeros((0, 2), dtype=np.int64), np.zeros((0, A, A, len(self.pair_names)))
        gap = np.hypot(px[:, None] - px[None, :], py[:, None] - py[None, :])
        np.fill_diagonal(gap, np.inf)
        chosen = set()
        for k in range(count):
            for m in np.argsort(gap[k])[:NEIGHBOURS].tolist():
                if gap[k, m] <= EDGE_RADIUS:
                    chosen.add((min(k, m), max(k, m)))
        if not chosen:
            return np.zeros((0, 2), dtype=np.int64), np.zeros((0, A, A, len(self.pair_names)))
        local = np.array(sorted(chosen), dtype=np.int64)
        i, j = local[:, 0], local[:, 1]
        g = np.zeros((len(local), A, A, len(self.pair_names)))
        same = (nx[i][:, :, None] == nx[j][:, None, :]) & (ny[i][:, :, None] == ny[j][:, None, :])
        g[..., 0] = same
        focus = (nearest[i] == nearest[j]) & ready[i] & ready[j] & in_range[i] & in_range[j]
        g[:, 0, 0, 1] = focus
        closer_i = (dn_next[i] < dn[i][:, None]).astype(float)
        closer_j = (dn_next[j] < dn[j][:, None]).astype(float)
        away_i = (dn_next[i] > dn[i][:, None]).astype(float)
        away_j = (dn_next[j] > dn[j][:, None]).astype(float)
        g[..., 2] = closer_i[:, :, None] * closer_j[:, None, :]
        g[..., 3] = closer_i[:, :, None] * away_j[:, None, :] + away_i[:, :, None] * closer_j[:, None, :]
        d_after = np.hypot(nx[i][:, :, None] - nx[j][:, None, :], ny[i][:, :, None] - ny[j][:, None, :])
        g[..., 4] = d_after < 2.0
        oncoming = (nearest[i] == nearest[j]) & (dn[i] > my_range[i]) & (dn[i] <= my_range[i] + 8)
        g[..., 5] = np.clip(d_after - gap[i, j][:, None, None], -1, 1) * oncoming[:, None, None]
        g[..., 6] = 1.0
        g[..., 7] = (gap[i, j] < 2.0)[:, None, None]
        g[..., 8] = (in_range[i] | in_range[j])[:, None, None]
        return live[local], g

    def _constraints(self, live, px, py, fx, fy, nearest, dn, dn_next, ready, in_range, wounded, my_range,
                     edges, closer_up, dc, dc_next, nx, ny, near, reach_after) -> list[ConstraintInstance]:
        found: list[ConstraintInstance] = []
        position = {int(agent): k for k, agent in enumerate(live)}
        for a_i, a_j in edges.tolist():
            i, j = position[a_i], position[a_j]
            fighting = (near[i] or in_range[i]) and (near[j] or in_range[j])
            if fighting and np.hypot(px[i] - px[j], py[i] - py[j]) >= 2.0:
                d_after = np.hypot(nx[i][:, None] - nx[j][None, :], ny[i][:, None] - ny[j][None, :])
                found.append(ConstraintInstance(CC["keep_spacing"], "pair", (a_i, a_j), d_after >= 2.0))
            if nearest[i] != nearest[j]:
                continue
            e = nearest[i]
            oncoming = my_range[i] < dn[i] <= my_range[i] + 10 and my_range[j] < dn[j] <= my_range[j] + 10
            if not oncoming or np.hypot(px[i] - px[j], py[i] - py[j]) > 4:
                continue
            ux, uy = fx[e] - (px[i] + px[j]) / 2, fy[e] - (py[i] + py[j]) / 2
            vx, vy = -uy, ux
            if (px[i] - px[j]) * vx + (py[i] - py[j]) * vy > 0:
                vx, vy = -vx, -vy  # v points from i towards j
            norm = np.hypot(vx, vy) or 1.0
            along = (DX * vx + DY * vy) / norm
            outward_i = (-along > 0.38 * STEP_LENGTH) | (np.arange(A) == 0)
            outward_j = (along > 0.38 * STEP_LENGTH) | (np.arange(A) == 0)
            allowed = outward_i[:, None] & outward_j[None, :]
            allowed[0, 0] = False
            found.append(ConstraintInstance(CC["align"], "pair", (a_i, a_j), allowed))
        narrowing = self.constraints == "narrowing"
        for k, agent in enumerate(live.tolist()):
            hold_only = np.zeros(A, dtype=bool)
            hold_only[0] = True
            moves = np.arange(A) > 0
            # Hold, or step without leaving range and without closing on the nearest enemy.
            keep_range = hold_only | (moves & reach_after[k] & (dn_next[k] >= dn[k]))
            hold_in_range = keep_range if narrowing else hold_only
            if ready[k] and in_range[k]:
                found.append(ConstraintInstance(CC["fire_when_ready"], "unary", (agent,), hold_in_range))
            if not ready[k] and in_range[k] and dn[k] < my_range[k] - 2:
                found.append(ConstraintInstance(CC["kite_when_cooling"], "unary", (agent,), moves & (dn_next[k] > dn[k])))
            elif not ready[k] and in_range[k]:
                found.append(ConstraintInstance(CC["stand_ground"], "unary", (agent,), hold_in_range))
            if dn[k] > my_range[k] + 6:
                found.append(ConstraintInstance(CC["advance_when_idle"], "unary", (agent,), moves & (dn_next[k] < dn[k])))
            if wounded[k] and dn[k] <= my_range[k] + 2:
                found.append(ConstraintInstance(CC["shelter_wounded"], "unary", (agent,), moves & (dn_next[k] > dn[k])))
            if dn[k] > my_range[k] + CONTACT and narrowing:
                gather = hold_only | (moves & (dn_next[k] >= dn[k]))
                if dc[k] > 2.5 and closer_up[k].any():
                    gather = hold_only | (moves & closer_up[k])
                found.append(ConstraintInstance(CC["wait_when_far"], "unary", (agent,), gather))
            elif dn[k] > my_range[k] + CONTACT:
                gather = hold_only
                if dc[k] > 2.5 and closer_up[k].any():
                    gather = np.zeros(A, dtype=bool)
                    gather[int(np.argmin(np.where(closer_up[k], dc_next[k], np.inf)))] = True
                found.append(ConstraintInstance(CC["wait_when_far"], "unary", (agent,), gather))
            elif not in_range[k]:
                found.append(ConstraintInstance(CC["charge_when_near"], "unary", (agent,), moves & (dn_next[k] < dn[k])))
        return found

    def _top(self, obs, units, alive, foes, x, y, hp, max_hp) -> np.ndarray:
        own = units[alive]
        n_own, n_foe = max(1, len(units)), max(1, int(np.count_nonzero(np.asarray(obs["unit_team"]) != obs["team"])))
        gap = 1.0
        engaged = far_share = near_share = 0.0
        if len(own) and len(foes):
            d = np.hypot(x[own][:, None] - x[foes][None, :], y[own][:, None] - y[foes][None, :])
            gap = min(1.0, float(d.min()) / 100.0)
            reach = np.sqrt(np.asarray(obs["range2"])[own])
            nearest = d.min(axis=1)
            engaged = float((nearest <= reach).mean())
            far_share = float((nearest > reach + CONTACT).mean())
            near_share = 1.0 - engaged - far_share
        return np.array([
            1.0,
            len(own) / n_own,
            len(foes) / n_foe,
            float(hp[own].sum() / max(1.0, max_hp[units].sum())),
            float(hp[foes].sum() / max(1.0, max_hp[foes].sum() if len(foes) else 1.0)),
            gap,
            engaged,
            far_share,
            near_share,
        ])


CC = {name: index for index, name in enumerate(RtsDomain.constraint_names)}
"""Constraint index by name."""
