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

Aiming (`aim_targets` = K > 0 in the learner's config): each marine also has K hold-and-fire-at
actions, after its 9 plain ones: action 9 + k holds and fires at the k-th nearest living enemy
in range (nearest, then weakest, then lowest id), played as the rules' targeted hold
(``TARGETED_HOLD + unit``); they are open while the weapon is ready.  They count as holds in
every feature and constraint above, and bring these features (`AIM_UNARY`, `AIM_PAIR`):

- ``aim_killable``: the target has no more hit points than the ready marines in range of it
  deal together (the squad can kill it this tick);
- ``aim_one_shot``: the target has no more hit points than this marine's own shot deals;
- ``aim_focus``: the target is the squad's focus: the enemy that most ready marines have in
  range (ties: the weakest);
- ``aim_weak``: the target's missing hit points, as a share of its maximum;
- ``aim_threat``: the target has this marine in its own range;
- ``new_in_range``: enemies an action brings into range (or takes out of it), over 4;
- ``centre_distance``: the marine's distance to its squad's centre, over 10, at most 1
  (action-independent: the value of the state);
- ``same_target`` (pair): both marines fire at the same enemy;
- ``overkill`` (pair): both fire at the same enemy that one of them kills alone.

Tactic features (`tactics` = true, with aiming): the knowledge of the built-in `scripted` tactic,
each a separate feature whose weight is learned (`TACTIC_UNARY`; `ai.rts.scripted.fight_terms`):

- ``plan_fire``: the aimed hold fires at the enemy the squad's fire plan gives this marine
  (focus fire without overkill: the weakest enemies the ready marines can kill this tick first,
  each with just enough shots);
- ``approach_step``: before contact (every enemy beyond 30 cells), the step toward the squad's
  gathering point (a blob around its centre, which walks on toward the nearest enemy while
  compact);
- ``cell_attack``: in contact, a live enemy in range of the cell when the weapon is ready (plus
  half for the squad's focus target; 0.3 while the weapon cools down);
- ``cell_new_guns``: in contact, enemies that would get a target only because of this cell, over 4;
- ``cell_exposure``: in contact, the predicted incoming fire on the cell next tick over the hit
  points left (plus 5 if it would kill), over 5;
- ``cell_to_focus``: in contact, the cell's distance to the focus target, over 10.

Aimed holds stand on the marine's cell: they take the cell terms of HOLD.

With aiming, the narrowing library has a group constraint too, ``no_overkill``: of the (at most
3) nearest ready marines that can fire at an enemy, no more fire at it than the shots that kill
it (HOLD counts as fire at the nearest); a pair constraint when only two can.

The dead marines' term (`dead_feature` = true): ``dead`` is 1 for every action of a dead marine
(and the only feature it has), so a dead marine keeps a learned share of Q instead of none.
Without it Q sums over the living marines alone, its only constant is a per-living-marine one
(``live``), and a death takes the marine's share of the value out of Q(s'): on a losing team,
whose shares are negative, the TD error of the step in which a marine dies is then positive
(a death reads as relief; measured in docs/results.md, "Why RTS learning fell").
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision
from arena.games.rts import rules
from arena.games.rts.rules import TARGETED_HOLD

DX = np.array(rules.DX, dtype=np.int64)
DY = np.array(rules.DY, dtype=np.int64)
A = rules.NUM_ACTIONS
AIM_UNARY = ("aim_killable", "aim_one_shot", "aim_focus", "aim_weak", "aim_threat", "new_in_range", "centre_distance")
AIM_PAIR = ("same_target", "overkill")
"""The features aiming adds (see the module's docs)."""
TACTIC_UNARY = ("plan_fire", "approach_step", "cell_attack", "cell_new_guns", "cell_exposure", "cell_to_focus")
"""The tactic features (see the module's docs)."""
ENGAGE = 30.0
"""Beyond this distance from every enemy a squad approaches (as `scripted`'s default `engage`)."""
NEIGHBOURS = 2
"""Each marine's coordination-graph edges go to its nearest teammates (at most this many)."""
EDGE_RADIUS = 12.0
CONTACT = 8.0
"""An enemy within range + CONTACT cells is near: the fight is about to start."""


class RtsDomain:
    """Features and CCs of the tactical RTS for one team."""

    unary_names: tuple[str, ...] = (
        "hold", "move", "fire", "hold_cooling_in_range", "hold_far", "hold_near", "approach_far", "approach_near",
        "kite", "retreat_wounded", "threat_after", "in_range_after", "threat_after_wounded", "cohesion", "blocked_move",
        # Action-independent state features: they cannot change a choice, but they carry the value
        # of the state, so the action features above learn how much better one action is than
        # another instead of how good the states are in which it is usually taken.
        "live", "state_far", "state_near", "state_in_range", "state_wounded", "state_threatened",
        "own_strength", "enemy_strength",
    )
    pair_names: tuple[str, ...] = ("same_cell", "focus_fire", "advance_together", "split", "crowd", "spread_oncoming",
                  # action-independent, as for the unary features: the value of the pair's situation
                  "edge", "close_now", "edge_engaged")
    # Unary constraints that contradict each other for one agent apply in this order (see
    # `ai.learners.linear.problem_from`): patience before the plain advance.
    constraint_names: tuple[str, ...] = ("align", "keep_spacing", "fire_when_ready", "wait_when_far", "charge_when_near", "kite_when_cooling",
                        "stand_ground", "shelter_wounded", "advance_when_idle")
    constraint_kinds: tuple[str, ...] = ("pair", "pair", "unary", "unary", "unary", "unary", "unary", "unary", "unary")
    top_names = ("bias", "own_alive", "enemy_alive", "own_hp", "enemy_hp", "gap", "engaged", "far_share", "near_share")
    local_top_names = ("bias", "hp", "wounded", "ready", "in_range", "near", "far", "threatened", "centre_distance")
    """A marine's own situation, from which a per-agent top level chooses its constraints: its hit
    points (share of the maximum), wounded (below 40%), weapon ready, an enemy in range, near (out
    of range, within contact), far, enemies that have it in range (over 4), and its distance to
    the squad's centre (over 10, at most 1)."""

    aims = True
    """Marines may hold and fire at one of their `aim` nearest enemies (the rules' targeted hold)."""
    units_die = True
    """Marines die: the `dead` feature applies (`dead_feature`)."""
    curve_label = "living marines, own - enemy"

    @classmethod
    def for_config(cls, config: Any, constraints: str = "narrowing", aim: int = 0, tactics: bool = False,
                   dead: bool = False) -> RtsDomain:
        """The domain of a game config: its unit types' damage, the constraint library, `aim`,
        `tactics` and the dead marines' term (`dead`)."""
        return cls(constraints=constraints, aim=aim, damage={name: unit.damage for name, unit in config.unit_types.items()},
                   tactics=tactics, dead=dead)

    def __init__(self, constraints: str = "narrowing", aim: int = 0, damage: dict[str, int] | None = None,
                 tactics: bool = False, dead: bool = False) -> None:
        if tactics and not aim:
            raise ValueError("the tactic features need aiming (aim >= 1)")
        self.tactics = tactics
        self.dead = dead
        """Whether a dead marine has the `dead` feature (see the module's docs)."""
        self.constraints = constraints
        self.min_choices = 2 if constraints == "narrowing" else 1
        """The fewest actions a unary constraint may leave a unit that has more (see `problem_from`)."""
        self.aim = aim
        """K: the hold-and-fire-at actions per marine (0: HOLD fires at the nearest enemy)."""
        self.damage = damage or {"marine": 6, "super_marine": 9}
        """Damage of a shot by unit type (the scenario's `unit_types`)."""
        self.n_actions = A + aim
        if aim:
            self.unary_names = RtsDomain.unary_names + AIM_UNARY
            self.pair_names = RtsDomain.pair_names + AIM_PAIR
            if constraints == "narrowing":
                self.constraint_names = RtsDomain.constraint_names + ("no_overkill",)
                self.constraint_kinds = RtsDomain.constraint_kinds + ("group",)
        if tactics:
            self.unary_names = self.unary_names + TACTIC_UNARY
        if dead:
            self.unary_names = self.unary_names + ("dead",)
        # Where each action leaves the marine, and which are holds (aimed fire holds too).
        self.dx = np.concatenate([DX, np.zeros(aim, dtype=np.int64)])
        self.dy = np.concatenate([DY, np.zeros(aim, dtype=np.int64)])
        self.step_length = np.hypot(self.dx, self.dy)
        self.is_hold = np.arange(self.n_actions) == 0
        self.is_hold[A:] = True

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
        actions = self.n_actions
        unary = np.zeros((n, actions, len(self.unary_names)))
        empty_pairs = np.zeros((0, actions, actions, len(self.pair_names)))
        top = self._top(obs, units, alive, foes, x, y, hp, max_hp)
        positions = np.stack([x[units], y[units]], axis=1)
        local_top = np.zeros((n, len(self.local_top_names)))
        local_top[:, 0] = 1.0
        codes = None
        if self.aim:
            mask = np.concatenate([mask, np.zeros((n, self.aim), dtype=bool)], axis=1)
            codes = np.tile(np.arange(actions), (n, 1))
        if self.dead:
            unary[~alive, :, -1] = 1.0
        if not alive.any() or not len(foes):
            return Decision(units, mask, unary, np.zeros((0, 2), dtype=np.int64), empty_pairs, [], top, alive, positions,
                            local_top, codes)

        live = np.flatnonzero(alive)
        me = units[live]
        px, py = x[me], y[me]
        width, height = float(obs["width"]), float(obs["height"])
        nx = np.clip(px[:, None] + self.dx[None, :], 0, width - 1)
        ny = np.clip(py[:, None] + self.dy[None, :], 0, height - 1)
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
        hold = self.is_hold.astype(np.float64)
        move = 1.0 - hold
        delta = np.clip((dn_next - dn[:, None]) / 1.5, -1.0, 1.0)                       # + = away
        threat = (d_next <= foe_range[None, None, :]).sum(axis=2) / 4.0
        reach_after = (d_next <= my_range[:, None, None]).any(axis=2)

        cx, cy = px.mean(), py.mean()
        dc = np.hypot(px - cx, py - cy)
        dc_next = np.hypot(nx - cx, ny - cy)
        cohesion = np.where(dc[:, None] > 2.5, np.clip((dc[:, None] - dc_next) / 1.5, -1, 1), 0.0)
        living = np.asarray(obs["alive"])
        tx, ty = px[:, None].astype(np.int64) + self.dx[None, :], py[:, None].astype(np.int64) + self.dy[None, :]
        off_map = (tx < 0) | (tx >= width) | (ty < 0) | (ty >= height)
        cell = lambda cx, cy: cy * int(width) + cx  # noqa: E731
        taken = np.isin(cell(tx, ty), cell(x[living].astype(np.int64), y[living].astype(np.int64)))
        blocked = (off_map | taken).astype(np.float64)
        blocked[:, self.is_hold] = 0.0

        f = np.zeros((len(me), actions, len(self.unary_names)))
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
        targets = None
        if codes is not None:
            targets = self._aim(obs, f, live, me, foes, d_now, d_next, my_range, foe_range, ready, hp, max_hp, dc)
            mask[live, A:] = targets >= 0
            codes[live, A:] = np.where(targets >= 0, TARGETED_HOLD + targets, 0)
            if self.tactics:
                self._tactics(obs, f, targets)
        unary[live] = f
        local_top[live] = np.stack([np.ones(len(me)), hp[me] / max_hp[me], wounded, ready, in_range, near, far,
                                    (d_now <= foe_range[None, :]).sum(axis=1) / 4.0, np.minimum(1.0, dc / 10.0)], axis=1)

        edges, pair = self._pairs(live, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, my_range)
        if self.aim and len(edges):
            self._aim_pairs(pair, edges, live, targets, obs, me, hp)
        closer_up = dc_next < dc[:, None] - 0.3
        constraints = self._constraints(live, px, py, fx, fy, nearest, dn, dn_next, ready, in_range, wounded,
                                        my_range, edges, closer_up, dc, dc_next, nx, ny, near, reach_after)
        if targets is not None and self.constraints == "narrowing":
            constraints += self._no_overkill(obs, live, me, foes, targets, d_now, hp)
        return Decision(units, mask, unary, edges, pair, constraints, top, alive, positions, local_top, codes)

    def _no_overkill(self, obs, live, me, foes, targets, d_now, hp) -> list[ConstraintInstance]:
        """`no_overkill`: of the (at most 3) nearest marines that can fire at an enemy, no more
        fire at it than the shots that kill it."""
        found = []
        kinds = obs["unit_type"]
        column = {int(foe): m for m, foe in enumerate(foes)}
        for foe in np.unique(targets[targets >= 0]).tolist():
            shooters = np.flatnonzero((targets == foe).any(axis=1))
            m = column[foe]
            shooters = shooters[np.argsort(d_now[shooters, m], kind="stable")][:3]
            shot = min(self.damage.get(kinds[me[i]], 0) for i in shooters)
            needed = int(np.ceil(hp[foe] / max(1, shot)))
            if len(shooters) <= needed:
                continue
            fires = []
            for i in shooters:
                at = np.zeros(self.n_actions, dtype=bool)
                at[A + np.flatnonzero(targets[i] == foe)] = True
                at[0] = targets[i, 0] == foe  # HOLD fires at the nearest, the first target
                fires.append(at.astype(np.int64))
            count = fires[0]
            for k, at in enumerate(fires[1:], 1):
                count = np.expand_dims(count, -1) + at.reshape((1,) * k + (-1,))
            kind = "pair" if len(shooters) == 2 else "group"
            found.append(ConstraintInstance(CC_AIM, kind, tuple(int(live[i]) for i in shooters), count <= needed))
        return found

    def _aim(self, obs, f, live, me, foes, d_now, d_next, my_range, foe_range, ready, hp, max_hp, dc) -> np.ndarray:
        """Fill the aiming features of `f`; the target unit of each live marine's aimed holds (-1: none)."""
        K, base = self.aim, len(RtsDomain.unary_names)
        column = {name: base + k for k, name in enumerate(AIM_UNARY)}
        kinds = obs["unit_type"]
        shot = np.array([self.damage.get(kinds[u], 0) for u in me], dtype=np.float64)
        in_reach = d_now <= my_range[:, None]                                              # (L, M)
        order = np.lexsort((np.broadcast_to(foes, d_now.shape), np.broadcast_to(hp[foes], d_now.shape), d_now), axis=1)
        targets = np.full((len(me), K), -1, dtype=np.int64)
        firing = in_reach & ready[:, None]
        squad_damage = (firing * shot[:, None]).sum(axis=0)                                 # (M,)
        pressure = firing.sum(axis=0)
        focus = int(np.lexsort((hp[foes], -pressure))[0]) if pressure.any() else -1
        for i in np.flatnonzero(ready):
            reachable = [m for m in order[i] if in_reach[i, m]][:K]
            for k, m in enumerate(reachable):
                a = A + k
                targets[i, k] = foes[m]
                f[i, a, column["aim_killable"]] = float(hp[foes[m]] <= squad_damage[m])
                f[i, a, column["aim_one_shot"]] = float(hp[foes[m]] <= shot[i])
                f[i, a, column["aim_focus"]] = float(m == focus)
                f[i, a, column["aim_weak"]] = 1.0 - hp[foes[m]] / max(1.0, max_hp[foes[m]])
                f[i, a, column["aim_threat"]] = float(d_now[i, m] <= foe_range[m])
        now = in_reach.sum(axis=1)
        f[:, :, column["new_in_range"]] = ((d_next <= my_range[:, None, None]).sum(axis=2) - now[:, None]) / 4.0
        f[:, :, column["centre_distance"]] = np.minimum(1.0, dc / 10.0)[:, None]
        return targets

    def _tactics(self, obs: dict[str, Any], f: np.ndarray, targets: np.ndarray) -> None:
        """Fill the tactic features of `f` (live marines, actions, features) from `scripted`'s terms."""
        from ai.rts.scripted import approach_actions, fight_terms
        from ai.rts.tactics import View

        base = self.unary_names.index(TACTIC_UNARY[0])
        column = {name: base + k for k, name in enumerate(TACTIC_UNARY)}
        view = View.of(obs)
        grid = view.occupied()
        rows = np.arange(len(view.me))
        if np.sqrt(view.d2.min()) > ENGAGE:
            f[rows, approach_actions(view, grid, 6.0), column["approach_step"]] = 1.0
            return
        damage = np.array([self.damage.get(kind, 6) for kind in obs["unit_type"]], dtype=np.int64)
        terms = fight_terms(view, obs, grid, damage)
        cells = np.concatenate([np.arange(A), np.zeros(self.aim, dtype=np.int64)])  # aimed holds: HOLD's cell
        f[:, :, column["cell_attack"]] = terms.attack[:, cells]
        f[:, :, column["cell_new_guns"]] = terms.new_guns[:, cells] / 4.0
        f[:, :, column["cell_exposure"]] = terms.exposure[:, cells] / 5.0
        f[:, :, column["cell_to_focus"]] = terms.to_focus[:, cells] / 10.0
        planned = terms.target >= 0
        aimed = targets[planned] == view.foe[terms.target[planned]][:, None]                # (planned, K)
        f[np.flatnonzero(planned)[:, None], A + np.arange(self.aim)[None, :], column["plan_fire"]] = aimed

    def _aim_pairs(self, pair, edges, live, targets, obs, me, hp) -> None:
        """Fill the aiming pair features: the same target, and overkill of a target one shot kills."""
        same, over = len(RtsDomain.pair_names), len(RtsDomain.pair_names) + 1
        position = {int(agent): k for k, agent in enumerate(live)}
        kinds = obs["unit_type"]
        for e, (a_i, a_j) in enumerate(edges.tolist()):
            i, j = position[a_i], position[a_j]
            for ki in np.flatnonzero(targets[i] >= 0):
                for kj in np.flatnonzero(targets[j] == targets[i, ki]):
                    pair[e, A + ki, A + kj, same] = 1.0
                    one_shot = hp[targets[i, ki]] <= min(self.damage.get(kinds[me[i]], 0), self.damage.get(kinds[me[j]], 0))
                    pair[e, A + ki, A + kj, over] = float(one_shot)

    def _pairs(self, live, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, my_range):
        count = len(live)
        if count < 2:
            return np.zeros((0, 2), dtype=np.int64), np.zeros((0, self.n_actions, self.n_actions, len(self.pair_names)))
        gap = np.hypot(px[:, None] - px[None, :], py[:, None] - py[None, :])
        np.fill_diagonal(gap, np.inf)
        chosen = set()
        for k in range(count):
            # Stable: numpy's default sort is SIMD-dependent, so ties would pick other
            # neighbours (and so other play) on another CPU.
            for m in np.argsort(gap[k], kind="stable")[:NEIGHBOURS].tolist():
                if gap[k, m] <= EDGE_RADIUS:
                    chosen.add((min(k, m), max(k, m)))
        if not chosen:
            return np.zeros((0, 2), dtype=np.int64), np.zeros((0, self.n_actions, self.n_actions, len(self.pair_names)))
        local = np.array(sorted(chosen), dtype=np.int64)
        i, j = local[:, 0], local[:, 1]
        actions = self.n_actions
        g = np.zeros((len(local), actions, actions, len(self.pair_names)))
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
            along = (self.dx * vx + self.dy * vy) / norm
            outward_i = (-along > 0.38 * self.step_length) | self.is_hold
            outward_j = (along > 0.38 * self.step_length) | self.is_hold
            allowed = outward_i[:, None] & outward_j[None, :]
            allowed[np.ix_(self.is_hold, self.is_hold)] = False
            found.append(ConstraintInstance(CC["align"], "pair", (a_i, a_j), allowed))
        narrowing = self.constraints == "narrowing"
        for k, agent in enumerate(live.tolist()):
            hold_only = self.is_hold.copy()  # HOLD, and aimed fire when the learner aims
            moves = ~self.is_hold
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
                    gather = np.zeros(self.n_actions, dtype=bool)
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
CC_AIM = len(RtsDomain.constraint_names)
"""The index of `no_overkill`, which the aiming narrowing library adds after the others."""
