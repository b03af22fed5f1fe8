"""The learners' features for every lane of a batch at once, equal lane by lane to `Domain.decide`.

`RtsBatchFeatures` computes the RTS domain's unary features, top-level and per-agent top-level
features straight from an `RtsBatch`'s arrays (no single-engine state or observation is built), in
one compiled pass over the lanes (`_fill_unary_terms`; the pure path, `_unary_terms`, is numpy over
(lanes, marines, actions, enemies), and a test holds the two equal to the bit), and grounds the coordination graphs (each lane's
nearest-teammate edges, then the pair features of every lane's edges at once) and the constraints
(every condition and allowed set over the batch, then each lane's instances in the domain's order).  Dead marines and dead enemies are masked (an
enemy at infinite distance) instead of dropped, and every reduction over them is exact (sums of
integer-valued coordinates and hit points, counts, minima), so the decisions equal
`RtsDomain.decide` of the lane's observation to the bit (a test, on random states).

Compiled, the edges, the pair features and the unary constraints' arrays are each one kernel
over the lanes too (`_lane_edges`, `_fill_edge_terms`, `_fill_unary_rules`; numpy the pure path,
tested equal).  Given the pair weights (`decisions(..., pair_weights=w)`, the batched trainer's
RTS path), the edge kernel writes the pair payoffs ``pair @ w`` instead of the pair features,
each rounded as numpy's matmul rounds it (`_payoff`, checked against numpy once by
`fused_payoffs`), and `chosen_pair` gives any action pair's features afterwards: the (E, 9, 9, 9)
features are never built.

It covers the RTS domain as `ai.learners.linear.make_domain` builds it without aiming and with the
`narrowing` or `v1` library (`supports`); the trainer falls back to `decide` lane by lane for
aiming, the `random` control library and soccer.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ai.learners.domain import ConstraintInstance, Decision
from ai.learners.rts_domain import CC, CONTACT, EDGE_RADIUS, NEIGHBOURS, RtsDomain
from arena.games.batch import COMPILED, kernel, take_nearest


WRITTEN_FOR = {
    "unary_names": ("hold", "move", "fire", "hold_cooling_in_range", "hold_far", "hold_near", "approach_far",
                    "approach_near", "kite", "retreat_wounded", "threat_after", "in_range_after",
                    "threat_after_wounded", "cohesion", "blocked_move", "live", "state_far", "state_near",
                    "state_in_range", "state_wounded", "state_threatened", "own_strength", "enemy_strength"),
    "pair_names": ("same_cell", "focus_fire", "advance_together", "split", "crowd", "spread_oncoming", "edge",
                   "close_now", "edge_engaged"),
    "constraint_names": ("align", "keep_spacing", "fire_when_ready", "wait_when_far", "charge_when_near",
                         "kite_when_cooling", "stand_ground", "shelter_wounded", "advance_when_idle"),
    "top_names": ("bias", "own_alive", "enemy_alive", "own_hp", "enemy_hp", "gap", "engaged", "far_share",
                  "near_share"),
    "local_top_names": ("bias", "hp", "wounded", "ready", "in_range", "near", "far", "threatened",
                        "centre_distance"),
}
"""The RTS domain's names this module computes: a domain with other features or constraints
(a new one added to `RtsDomain`) is decided lane by lane until this module follows it."""


def supports(domain: Any) -> bool:
    """Whether `RtsBatchFeatures` computes this domain's decisions (the dead marines' feature, last, too)."""
    if type(domain) is not RtsDomain or domain.aim != 0 or domain.constraints not in ("narrowing", "v1"):
        return False
    written = {**WRITTEN_FOR, "unary_names": WRITTEN_FOR["unary_names"] + (("dead",) if domain.dead else ())}
    return all(tuple(getattr(domain, name)) == names for name, names in written.items())


class RtsBatchFeatures:
    """The decisions of `side`'s marines in the playing lanes of an `RtsBatch` (see the module's docs)."""

    def __init__(self, domain: RtsDomain, batch: Any, side: int, instances: bool = True):
        if not supports(domain):
            raise ValueError("batched RTS features are for the RtsDomain without aiming")
        self.domain, self.batch = domain, batch
        statics = [batch.game.initial_state(config, 0).static for config in batch.configs]
        self.max_hp = np.stack([s.max_hp for s in statics]).astype(np.float64)       # (scenarios, units)
        self.reach = np.sqrt(batch.range2.astype(np.float64))                          # (scenarios, units)
        self.units = np.flatnonzero(batch.unit_team == side).astype(np.int64)
        self.foes = np.flatnonzero(batch.unit_team != side).astype(np.int64)
        self.instances = instances
        """Whether the decisions list their constraints (else only the arrays below hold them)."""
        # The last `decisions` call's constraints as arrays (for the batched problem building):
        self.unary_rules: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """(L, N, rules) where each unary rule applies, (L, N, rules, A) what it allows, (rules,) its index."""
        self.pair_instances: PairInstances = _no_pair_instances(domain.n_actions)
        """The pair constraints as arrays: the edge (among all lanes' edges, in lane order), the
        constraint index and the allowed action pairs (P, A, A) of each."""
        self.masks = np.zeros((0, len(self.units), domain.n_actions), dtype=bool)
        """(L, N, A) the legal actions of every lane's marines (each decision's mask is a row)."""
        self.grounded = np.zeros(0, dtype=bool)
        """(L,) the lanes whose decisions ground constraints (living marines and enemies)."""
        self.unary = np.zeros((0, len(self.units), domain.n_actions, len(domain.unary_names)))
        """(L, N, A, Ku) the unary features of every lane (a lane that is not `grounded` has zeros in its decision)."""
        self.pair = np.zeros((0, domain.n_actions, domain.n_actions, len(domain.pair_names)))
        """(E, A, A, Kp) the pair features of all lanes' edges, in lane order (each decision's are a
        slice); with payoffs asked for (`decisions`), a placeholder of NaN (they are never built)."""
        self.q_pair: np.ndarray | None = None
        """(E, A, A) the pair payoffs ``pair @ pair_weights`` when `decisions` was given the weights."""
        self._edge_inputs: EdgeInputs = ()

    def fuses(self, pair_weights: np.ndarray | None) -> bool:
        """Whether `decisions` with these weights gives the pair payoffs instead of the pair features
        (relational weights, the domain's 9 actions and 9 pair features, `fused_payoffs`)."""
        return (pair_weights is not None and pair_weights.shape == (len(self.domain.pair_names),) == (9,)
                and self.domain.n_actions == 9 and fused_payoffs())

    def decisions(self, lanes: Sequence[int], pair_weights: np.ndarray | None = None) -> list[Decision]:
        """One `Decision` per lane of `lanes`, in that order.  With `pair_weights` (when `fuses`),
        the pair payoffs go to `q_pair` and the decisions' pair features are NaN placeholders (a
        caller gets each chosen action pair's features from `chosen_pair`)."""
        with np.errstate(invalid="ignore"):  # a lane without living enemies: inf - inf, then the early return
            return self._decisions(np.asarray(lanes, dtype=np.int64),
                                   pair_weights if self.fuses(pair_weights) else None)

    def problem_graph(self, edges: np.ndarray, edge_start: np.ndarray, q_pair: np.ndarray, pair_on: np.ndarray,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, PairInstances]:
        """Every lane's problem graph (see `batched_soccer_maxplus.SoccerMaxplusFeatures.problem_graph`):
        the coordination edges and payoffs as they are, whatever is in force (`pair_on`), since
        every RTS pair constraint is on an edge; and `pair_instances`."""
        return edges, edge_start, q_pair, self.pair_instances

    def chosen_pair(self, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        """(E, Kp) the last `decisions` call's pair features of every edge at the action pair
        (xs[e], ys[e]) of its two marines: ``pair[e, xs[e], ys[e]]``, without the pair features."""
        out = np.empty((len(xs), len(self.domain.pair_names)))
        if len(xs):
            c = np.ascontiguousarray
            _chosen_edge_terms(*(c(a) for a in self._edge_inputs), c(xs, dtype=np.int64), c(ys, dtype=np.int64), out,
                               HYPOT_TABLE)
        return out

    def _decisions(self, lanes: np.ndarray, pair_weights: np.ndarray | None) -> list[Decision]:
        d, batch, own, foe = self.domain, self.batch, self.units, self.foes
        scenario = batch.scenario[lanes]
        x, y, hp = batch.x[lanes], batch.y[lanes], batch.hp[lanes]
        (unary, local_top, top, nx, ny, nearest, dn, dn_next, ready, in_range, near, wounded, reach_after, dc,
         dc_next, either) = (_fill_unary_terms_compiled if COMPILED else _unary_terms)(
            x, y, hp, batch.cooldown[lanes], self.max_hp[scenario], self.reach[scenario], batch.geometry[scenario],
            own, foe, d.dx, d.dy, d.is_hold, len(d.unary_names), len(d.local_top_names))
        self.grounded = either
        alive = hp[:, own] > 0
        if d.dead:  # the terms leave the dead marines' rows zero
            unary[..., -1] = ~alive[..., None]
        px, py = x[:, own].astype(np.float64), y[:, own].astype(np.float64)
        fx, fy = x[:, foe].astype(np.float64), y[:, foe].astype(np.float64)
        my_range = self.reach[scenario][:, own]
        bias = np.eye(1, local_top.shape[2])[0]  # a dead marine's local features: the bias alone
        positions = np.stack([px, py], axis=2)
        n_actions, pair_features = d.n_actions, len(d.pair_names)
        lane_edges = self._all_edges(alive, px, py, either)
        pair, pair_constraints = self._pair_terms(lane_edges, px, py, fx, fy, nx, ny, nearest, dn, dn_next, ready,
                                                  in_range, near, my_range, pair_weights)
        self.unary, self.pair = unary, pair
        unary_constraints = self._unary_constraints(alive, ready, in_range, dn, dn_next, my_range, wounded,
                                                    reach_after, dc, dc_next)
        masks = np.zeros((len(lanes), len(own), n_actions), dtype=bool)  # a dead marine's: the no-op alone
        masks[:, :, 0] = True
        masks[alive] = True
        self.masks = masks
        decisions = []
        start = 0
        for k in range(len(lanes)):
            mask = masks[k]
            if not either[k]:
                idle = np.zeros_like(unary[k])
                if d.dead:
                    idle[~alive[k], :, -1] = 1.0
                decisions.append(Decision(self.units, mask, idle, np.zeros((0, 2), dtype=np.int64),
                                          np.zeros((0, n_actions, n_actions, pair_features)), [], top[k], alive[k],
                                          positions[k], np.tile(bias, (len(own), 1)), None))
                continue
            stop = start + len(lane_edges[k])
            decisions.append(Decision(self.units, mask, unary[k], lane_edges[k], pair[start:stop],
                                      pair_constraints[k] + unary_constraints[k], top[k], alive[k], positions[k],
                                      local_top[k], None))
            start = stop
        return decisions

    @staticmethod
    def _all_edges(alive: np.ndarray, px: np.ndarray, py: np.ndarray, grounded: np.ndarray) -> list[np.ndarray]:
        """`RtsDomain._pairs`'s edges of every lane (none where `grounded` is False): each living
        marine to its `NEIGHBOURS` nearest living teammates within `EDGE_RADIUS` (agent indices,
        sorted).  Compiled, lane by lane (`_lane_edges`); with numpy, the lanes with as many living
        marines at once: the same distances, and the same stable order of each row as the domain's."""
        if COMPILED:
            lanes, agents = alive.shape
            pairs = np.empty((lanes * agents * NEIGHBOURS, 2), dtype=np.int64)
            ends = np.empty(lanes, dtype=np.int64)
            c = np.ascontiguousarray
            _lane_edges(c(alive), c(px, dtype=np.float64), c(py, dtype=np.float64), c(grounded), pairs, ends, HYPOT_TABLE)
            starts = np.concatenate([[0], ends[:-1]]).tolist()
            return [pairs[start:end] for start, end in zip(starts, ends.tolist())]
        edges = [np.zeros((0, 2), dtype=np.int64) for _ in range(len(alive))]
        living = alive.sum(axis=1)
        for count in np.unique(living[grounded & (living >= 2)]).tolist():
            group = np.flatnonzero(grounded & (living == count))
            live = np.nonzero(alive[group])[1].reshape(len(group), count)             # (G, c), ascending
            pairs, ends = _nearest_pairs_numpy(px[group], py[group], live)
            start = 0
            for k_group, end in zip(group.tolist(), ends.tolist()):
                edges[k_group] = pairs[start:end]
                start = end
        return edges

    def _pair_terms(self, lane_edges: list[np.ndarray], px: np.ndarray, py: np.ndarray, fx: np.ndarray,
                    fy: np.ndarray, nx: np.ndarray, ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray,
                    dn_next: np.ndarray, ready: np.ndarray, in_range: np.ndarray, near: np.ndarray,
                    my_range: np.ndarray,
                    pair_weights: np.ndarray | None) -> tuple[np.ndarray, list[list[ConstraintInstance]]]:
        """The pair features (all lanes' edges, in lane order; with `pair_weights`, a placeholder and
        the payoffs in `q_pair`) and each lane's pair constraints, as `RtsDomain._pairs` and the pair
        part of `RtsDomain._constraints` compute them."""
        d = self.domain
        actions = d.n_actions
        lane = np.repeat(np.arange(len(lane_edges), dtype=np.int64), [len(e) for e in lane_edges])
        both = np.concatenate(lane_edges) if lane_edges else np.zeros((0, 2), dtype=np.int64)
        i, j = both[:, 0], both[:, 1]
        found: list[list[ConstraintInstance]] = [[] for _ in lane_edges]
        self.pair_instances = _no_pair_instances(actions)
        self._edge_inputs = (lane, i, j, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, near, my_range)
        self.q_pair = None if pair_weights is None else np.zeros((len(both), actions, actions))
        if not len(both):
            return np.zeros((0, actions, actions, len(d.pair_names))), found
        if pair_weights is not None:
            _, self.q_pair, spacing, aligning, spacing_allowed = _edge_pass(self._edge_inputs, len(d.pair_names),
                                                                            pair_weights)
            g = np.broadcast_to(np.nan, (len(both), actions, actions, len(d.pair_names)))
        else:
            g, spacing, aligning, spacing_allowed = (_fill_edge_terms_compiled if COMPILED else _edge_terms)(
                *self._edge_inputs, len(d.pair_names))
        spaced_edges, aligned_edges = np.flatnonzero(spacing), np.flatnonzero(aligning)
        aligned_tables = self._aligned(px, py, fx, fy, nearest, lane[aligned_edges], i[aligned_edges], j[aligned_edges])
        spaced_tables = spacing_allowed[spaced_edges]
        self.pair_instances = (np.concatenate([spaced_edges, aligned_edges]),
                               np.repeat(np.array([CC["keep_spacing"], CC["align"]], dtype=np.int64),
                                         [len(spaced_edges), len(aligned_edges)]),
                               np.concatenate([spaced_tables, aligned_tables]))
        if not self.instances:
            return g, found
        aligned = dict(zip(aligned_edges.tolist(), aligned_tables))
        for e in np.flatnonzero(spacing | aligning).tolist():  # by edge, then in the domain's order
            k, a_i, a_j = int(lane[e]), int(i[e]), int(j[e])
            if spacing[e]:
                found[k].append(ConstraintInstance(CC["keep_spacing"], "pair", (a_i, a_j), spacing_allowed[e]))
            if aligning[e]:
                found[k].append(ConstraintInstance(CC["align"], "pair", (a_i, a_j), aligned[e]))
        return g, found

    def _aligned(self, px: np.ndarray, py: np.ndarray, fx: np.ndarray, fy: np.ndarray, nearest: np.ndarray,
                 lane: np.ndarray, i: np.ndarray, j: np.ndarray) -> np.ndarray:
        """`align`'s allowed action pairs (M, A, A) for the marine pairs (i, j) of lanes `lane`, each
        facing its common nearest enemy (the domain's arithmetic, element for element)."""
        d = self.domain
        enemy = nearest[lane, i]
        pxi, pxj, pyi, pyj = px[lane, i], px[lane, j], py[lane, i], py[lane, j]
        ux, uy = fx[lane, enemy] - (pxi + pxj) / 2, fy[lane, enemy] - (pyi + pyj) / 2
        vx, vy = -uy, ux
        flip = (pxi - pxj) * vx + (pyi - pyj) * vy > 0
        vx, vy = np.where(flip, -vx, vx), np.where(flip, -vy, vy)
        norm = np.hypot(vx, vy)
        norm = np.where(norm == 0, 1.0, norm)
        along = (d.dx * vx[:, None] + d.dy * vy[:, None]) / norm[:, None]
        outward_i = (-along > 0.38 * d.step_length) | d.is_hold
        outward_j = (along > 0.38 * d.step_length) | d.is_hold
        allowed: np.ndarray = outward_i[:, :, None] & outward_j[:, None, :]
        allowed[:, d.is_hold[:, None] & d.is_hold[None, :]] = False
        return allowed

    def _unary_constraints(self, alive: np.ndarray, ready: np.ndarray, in_range: np.ndarray, dn: np.ndarray,
                           dn_next: np.ndarray, my_range: np.ndarray, wounded: np.ndarray, reach_after: np.ndarray,
                           dc: np.ndarray, dc_next: np.ndarray) -> list[list[ConstraintInstance]]:
        """Each lane's unary constraints, marine by marine in the order of `RtsDomain._constraints`."""
        d = self.domain
        narrowing = d.constraints == "narrowing"
        rule_cc = np.array([CC[name] for name in UNARY_RULES], dtype=np.int64)
        if COMPILED:
            lanes, agents, actions = dn_next.shape
            applies = np.empty((lanes, agents, len(UNARY_RULES)), dtype=np.bool_)
            allowed_by_rule = np.empty((lanes, agents, len(UNARY_RULES), actions), dtype=np.bool_)
            c = np.ascontiguousarray
            _fill_unary_rules(c(alive), c(ready), c(in_range), c(dn), c(dn_next), c(my_range), c(wounded),
                              c(reach_after), c(dc), c(dc_next), c(d.is_hold), narrowing, applies, allowed_by_rule)
            self.unary_rules = (applies, allowed_by_rule, rule_cc)
            found: list[list[ConstraintInstance]] = [[] for _ in range(len(alive))]
            if self.instances:
                for k, agent, r in np.argwhere(applies).tolist():
                    found[k].append(ConstraintInstance(int(rule_cc[r]), "unary", (agent,), allowed_by_rule[k, agent, r]))
            return found
        hold_only, moves = d.is_hold, ~d.is_hold
        away, closer = moves & (dn_next > dn[..., None]), moves & (dn_next < dn[..., None])
        keep_range = hold_only | (moves & reach_after & (dn_next >= dn[..., None]))
        hold_in_range = keep_range if narrowing else np.broadcast_to(hold_only, keep_range.shape)
        cooling = ~ready & in_range
        kite = cooling & (dn < my_range - 2)
        far = dn > my_range + CONTACT
        closer_up = dc_next < dc[..., None] - 0.3
        gathering = (dc > 2.5) & closer_up.any(axis=2)
        if narrowing:
            gather = np.where(gathering[..., None], hold_only | (moves & closer_up),
                              hold_only | (moves & (dn_next >= dn[..., None])))
        else:
            best = np.where(closer_up, dc_next, np.inf).argmin(axis=2)
            step = np.arange(d.n_actions) == best[..., None]
            gather = np.where(gathering[..., None], step, hold_only)
        rules = ((CC["fire_when_ready"], ready & in_range, hold_in_range),
                 (CC["kite_when_cooling"], kite, away),
                 (CC["stand_ground"], cooling & ~kite, hold_in_range),
                 (CC["advance_when_idle"], dn > my_range + 6, closer),
                 (CC["shelter_wounded"], wounded & (dn <= my_range + 2), away),
                 (CC["wait_when_far"], far, gather),
                 (CC["charge_when_near"], ~far & ~in_range, closer))
        applies = np.stack([cond for _, cond, _ in rules], axis=2) & alive[..., None]   # (L, N, rules)
        self.unary_rules = (applies, np.stack([np.broadcast_to(allowed, dn_next.shape) for _, _, allowed in rules], axis=2),
                            np.array([cc for cc, _, _ in rules], dtype=np.int64))
        assert [cc for cc, _, _ in rules] == rule_cc.tolist()
        found = [[] for _ in range(len(alive))]  # (typed above)
        if not self.instances:
            return found
        for k, agent, r in np.argwhere(applies).tolist():
            cc, _, allowed = rules[r]
            found[k].append(ConstraintInstance(cc, "unary", (agent,), allowed[k, agent]))
        return found


UNARY_RULES = ("fire_when_ready", "kite_when_cooling", "stand_ground", "advance_when_idle", "shelter_wounded",
               "wait_when_far", "charge_when_near")
"""The unary constraints in the order `RtsDomain._constraints` grounds them for a marine."""


@kernel
def _fill_unary_rules(alive: np.ndarray, ready: np.ndarray, in_range: np.ndarray, dn: np.ndarray, dn_next: np.ndarray,
                      my_range: np.ndarray, wounded: np.ndarray, reach_after: np.ndarray, dc: np.ndarray,
                      dc_next: np.ndarray, is_hold: np.ndarray, narrowing: bool, applies: np.ndarray,
                      allowed: np.ndarray) -> None:
    """`_unary_constraints`' arrays marine by marine: where each rule of `UNARY_RULES` applies
    (L, N, R) and what it allows (L, N, R, A), the same comparisons as its numpy."""
    lanes, agents, actions = dn_next.shape
    for k in range(lanes):
        for n in range(agents):
            d, r, c = dn[k, n], my_range[k, n], dc[k, n]
            cooling = not ready[k, n] and in_range[k, n]
            kite = cooling and d < r - 2
            far = d > r + CONTACT
            gathering = False
            best, best_value = 0, np.inf  # (v1) the move that gathers most, the first on ties
            for a in range(actions):
                if dc_next[k, n, a] < c - 0.3:
                    gathering = True
                    if dc_next[k, n, a] < best_value:
                        best, best_value = a, dc_next[k, n, a]
            gathering = gathering and c > 2.5
            living = alive[k, n]
            applies[k, n, 0] = living and ready[k, n] and in_range[k, n]
            applies[k, n, 1] = living and kite
            applies[k, n, 2] = living and cooling and not kite
            applies[k, n, 3] = living and d > r + 6
            applies[k, n, 4] = living and wounded[k, n] and d <= r + 2
            applies[k, n, 5] = living and far
            applies[k, n, 6] = living and not far and not in_range[k, n]
            for a in range(actions):
                hold, step = is_hold[a], dn_next[k, n, a]
                away, closer = not hold and step > d, not hold and step < d
                hold_in_range = hold or (not hold and reach_after[k, n, a] and step >= d) if narrowing else hold
                if narrowing:
                    gather = hold or (not hold and (dc_next[k, n, a] < c - 0.3 if gathering else step >= d))
                else:
                    gather = a == best if gathering else hold
                allowed[k, n, 0, a] = hold_in_range
                allowed[k, n, 1, a] = away
                allowed[k, n, 2, a] = hold_in_range
                allowed[k, n, 3, a] = closer
                allowed[k, n, 4, a] = away
                allowed[k, n, 5, a] = gather
                allowed[k, n, 6, a] = closer


def _nearest_pairs_numpy(px: np.ndarray, py: np.ndarray, live: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edges of lanes with as many living marines (`live` (G, c) their agents, ascending): each
    living marine to its `NEIGHBOURS` nearest within `EDGE_RADIUS`, as (agent, agent) rows by lane
    then (i, j), and where each lane's rows end; with numpy (the pure path of `_lane_edges`)."""
    count = live.shape[1]
    lx, ly = np.take_along_axis(px, live, 1), np.take_along_axis(py, live, 1)
    gap = np.hypot(lx[:, :, None] - lx[:, None, :], ly[:, :, None] - ly[:, None, :])
    gap[:, np.arange(count), np.arange(count)] = np.inf
    order = np.argsort(gap, axis=2, kind="stable")[:, :, :NEIGHBOURS]
    close = np.take_along_axis(gap, order, 2) <= EDGE_RADIUS
    chosen = np.zeros((len(live), count, count), dtype=bool)
    g, r, k = np.nonzero(close)
    chosen[g, r, order[g, r, k]] = True
    chosen |= chosen.transpose(0, 2, 1)
    g, r, m = np.nonzero(np.triu(chosen, 1))                                           # by lane, then (r, m)
    return np.stack([live[g, r], live[g, m]], axis=1), np.cumsum(np.bincount(g, minlength=len(live)))


@kernel
def _lane_edges(alive: np.ndarray, px: np.ndarray, py: np.ndarray, grounded: np.ndarray, pairs: np.ndarray,
                ends: np.ndarray, hypot_table: np.ndarray) -> None:
    """`_nearest_pairs_numpy`'s edges of every grounded lane into `pairs` (lane by lane, each lane's
    (i, j) ascending), `ends[k]` where lane k's end: each living marine's `NEIGHBOURS` nearest in
    a stable order (the lowest index first among equal distances: what a stable argsort's first
    entries are), kept within `EDGE_RADIUS`."""
    lanes, agents = alive.shape
    live = np.empty(agents, dtype=np.int64)
    gap = np.empty((agents, agents))
    chosen = np.zeros((agents, agents), dtype=np.bool_)
    taken = np.zeros(agents, dtype=np.bool_)
    n = 0
    for k in range(lanes):
        count = 0
        for a in range(agents):
            if alive[k, a]:
                live[count] = a
                count += 1
        if grounded[k] and count >= 2:
            for r in range(count):
                for m in range(count):
                    a, b = live[r], live[m]
                    gap[r, m] = np.inf if r == m else _hypot_cells(hypot_table, px[k, a] - px[k, b], py[k, a] - py[k, b])
            chosen[:count, :count] = False
            for r in range(count):
                taken[:count] = False
                for _ in range(min(NEIGHBOURS, count)):
                    best = take_nearest(gap[r], taken, count)
                    if gap[r, best] <= EDGE_RADIUS:
                        chosen[r, best] = chosen[best, r] = True
            for r in range(count):
                for m in range(r + 1, count):
                    if chosen[r, m]:
                        pairs[n, 0], pairs[n, 1] = live[r], live[m]
                        n += 1
        ends[k] = n


def _edge_terms(lane: np.ndarray, i: np.ndarray, j: np.ndarray, px: np.ndarray, py: np.ndarray, nx: np.ndarray,
                ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray, dn_next: np.ndarray, ready: np.ndarray,
                in_range: np.ndarray, near: np.ndarray, my_range: np.ndarray,
                pair_features: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The edges' (marines i and j of lane `lane`) pair features (E, A, A, Kp), whether each
    grounds `keep_spacing` and `align` (E,), and `keep_spacing`'s allowed pairs (E, A, A), with
    numpy (the pure path; `_fill_edge_terms` is the same, compiled, element for element)."""
    actions = nx.shape[2]
    nxi, nxj, nyi, nyj = nx[lane, i], nx[lane, j], ny[lane, i], ny[lane, j]
    dni, dnj, dnni, dnnj = dn[lane, i], dn[lane, j], dn_next[lane, i], dn_next[lane, j]
    ri, rj = my_range[lane, i], my_range[lane, j]
    same_target = nearest[lane, i] == nearest[lane, j]
    closer_i = (dnni < dni[:, None]).astype(float)
    closer_j = (dnnj < dnj[:, None]).astype(float)
    away_i = (dnni > dni[:, None]).astype(float)
    away_j = (dnnj > dnj[:, None]).astype(float)
    gap = np.hypot(px[lane, i] - px[lane, j], py[lane, i] - py[lane, j])
    focus = same_target & ready[lane, i] & ready[lane, j] & in_range[lane, i] & in_range[lane, j]
    oncoming = same_target & (dni > ri) & (dni <= ri + 8)
    engaged = in_range[lane, i] | in_range[lane, j]
    g = np.empty((len(lane), actions, actions, pair_features))
    _pair_feature_planes(g, nxi, nxj, nyi, nyj, closer_i, closer_j, away_i, away_j, gap, focus.astype(np.float64),
                         oncoming.astype(np.float64), engaged.astype(np.float64))
    fighting = (near[lane, i] | in_range[lane, i]) & (near[lane, j] | in_range[lane, j])
    spacing = fighting & (gap >= 2.0)
    aligning = same_target & (ri < dni) & (dni <= ri + 10) & (rj < dnj) & (dnj <= rj + 10) & (gap <= 4)
    spacing_allowed = g[..., 4] == 0.0  # crowd: the marines would end up less than 2 cells apart
    return g, spacing, aligning, spacing_allowed


def _pair_feature_planes(g: np.ndarray, nxi: np.ndarray, nxj: np.ndarray, nyi: np.ndarray, nyj: np.ndarray,
                         closer_i: np.ndarray, closer_j: np.ndarray, away_i: np.ndarray, away_j: np.ndarray,
                         gap: np.ndarray, focus: np.ndarray, oncoming: np.ndarray, engaged: np.ndarray) -> None:
    """The pair features (E, A, A, Kp) into `g` from their terms, with numpy: plane by plane, then
    one transposing copy (`_fill_edge_terms` writes the same, compiled, in one pass)."""
    h = np.zeros((g.shape[3],) + g.shape[:3])
    d_after = np.hypot(nxi[:, :, None] - nxj[:, None, :], nyi[:, :, None] - nyj[:, None, :])
    h[0] = (nxi[:, :, None] == nxj[:, None, :]) & (nyi[:, :, None] == nyj[:, None, :])
    h[1, :, 0, 0] = focus
    h[2] = closer_i[:, :, None] * closer_j[:, None, :]
    h[3] = closer_i[:, :, None] * away_j[:, None, :] + away_i[:, :, None] * closer_j[:, None, :]
    h[4] = d_after < 2.0
    h[5] = np.clip(d_after - gap[:, None, None], -1, 1) * oncoming[:, None, None]
    h[6] = 1.0
    h[7] = (gap < 2.0)[:, None, None]
    h[8] = engaged[:, None, None]
    g[...] = np.moveaxis(h, 0, -1)


def _fill_edge_terms_compiled(lane: np.ndarray, i: np.ndarray, j: np.ndarray, px: np.ndarray, py: np.ndarray,
                              nx: np.ndarray, ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray,
                              dn_next: np.ndarray, ready: np.ndarray, in_range: np.ndarray, near: np.ndarray,
                              my_range: np.ndarray,
                              pair_features: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`_edge_terms` by `_fill_edge_terms`: the outputs allocated here, filled in one compiled pass."""
    g, _, spacing, aligning, spacing_allowed = _edge_pass(
        (lane, i, j, px, py, nx, ny, nearest, dn, dn_next, ready, in_range, near, my_range), pair_features, None)
    return g, spacing, aligning, spacing_allowed


EdgeInputs = tuple[np.ndarray, ...]
"""What the edge kernels read: (lane, i, j) of every edge, then px, py (L, N), nx, ny (L, N, A),
nearest, dn (L, N), dn_next (L, N, A), ready, in_range, near, my_range (L, N)."""


def _edge_pass(inputs: EdgeInputs, pair_features: int,
               pair_weights: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`_fill_edge_terms` over `inputs`: (pair features (E, A, A, Kp), or none (0, A, A, Kp) when
    `pair_weights` is given, the payoffs ``features @ pair_weights`` (E, A, A) then (else none),
    spacing, aligning, spacing's allowed pairs)."""
    edges, actions = len(inputs[0]), inputs[5].shape[2]
    fused = pair_weights is not None
    g = np.empty((0 if fused else edges, actions, actions, pair_features))
    q = np.empty((edges, actions, actions) if fused else (0, actions, actions))
    weights = np.zeros(pair_features) if pair_weights is None else np.ascontiguousarray(pair_weights, dtype=np.float64)
    spacing, aligning = np.empty(edges, dtype=bool), np.empty(edges, dtype=bool)
    spacing_allowed = np.empty((edges, actions, actions), dtype=bool)
    # Contiguous arguments: one compiled signature, not one per layout numpy happens to give a view.
    _fill_edge_terms(*(np.ascontiguousarray(a) for a in inputs), g, spacing, aligning, spacing_allowed, weights, q,
                     HYPOT_TABLE)
    return g, q, spacing, aligning, spacing_allowed


def inline_kernel(fn: Any) -> Any:
    """`kernel` for a small helper of other kernels: inlined into each (a call per element costs
    more than the element's work)."""
    if COMPILED:
        import numba

        return numba.njit(inline="always", cache=True, nogil=True)(fn)
    return fn


if COMPILED:
    from numba import types as _types
    from numba.extending import intrinsic as _intrinsic

    @_intrinsic
    def _fma(typingctx: Any, a: Any, b: Any, c: Any) -> Any:
        """``a * b + c`` rounded once (LLVM's fma), as a fused multiply-add instruction makes it."""
        signature = _types.float64(_types.float64, _types.float64, _types.float64)

        def codegen(context: Any, builder: Any, sig: Any, args: Any) -> Any:
            return builder.fma(*args)
        return signature, codegen
else:
    def _fma(a: float, b: float, c: float) -> float:
        raise RuntimeError("fused payoffs need numba")  # `fused_payoffs` is False without it


@inline_kernel
def _payoff(v0: float, v1: float, v2: float, v3: float, v4: float, v5: float, v6: float, v7: float, v8: float,
            w: np.ndarray, last: bool) -> float:
    """``row @ w`` for one row (v0 .. v8) of a 9 x 9 matrix times a vector as numpy's matmul
    (OpenBLAS's gemv) rounds it: four partial sums over the first eight terms, fused
    multiply-adds in rows 0 to 7 and not in the `last` (the kernel's tail row), added in pairs
    (0 + 2) + (1 + 3), then the ninth term fused, then added to the output's 0.  `fused_payoffs` checks it against numpy
    before the trainer relies on it."""
    s0, s1, s2, s3 = v0 * w[0], v1 * w[1], v2 * w[2], v3 * w[3]
    if last:
        s0, s1, s2, s3 = s0 + v4 * w[4], s1 + v5 * w[5], s2 + v6 * w[6], s3 + v7 * w[7]
    else:
        s0, s1, s2, s3 = _fma(v4, w[4], s0), _fma(v5, w[5], s1), _fma(v6, w[6], s2), _fma(v7, w[7], s3)
    return 0.0 + _fma(v8, w[8], (s0 + s2) + (s1 + s3))  # (added to the zeroed output: -0.0 comes out 0.0)


@kernel
def _payoffs(P: np.ndarray, w: np.ndarray, out: np.ndarray) -> None:
    """`out` (M, 9) = ``P @ w`` for P (M, 9, 9), row by row as `_payoff` rounds it."""
    for m in range(P.shape[0]):
        for r in range(P.shape[1]):
            v = P[m, r]
            out[m, r] = _payoff(v[0], v[1], v[2], v[3], v[4], v[5], v[6], v[7], v[8], w, r == P.shape[1] - 1)


_FUSED: list[bool] = []


def fused_payoffs() -> bool:
    """Whether `_payoff` rounds as numpy's matmul does on this machine (checked once, on random
    9 x 9 x 9 products of features' magnitudes): the trainer then takes the pair payoffs from the
    edge kernel and never builds the pair features (`RtsBatchFeatures.decisions`)."""
    if not _FUSED:
        ok = COMPILED
        if ok:
            g = np.random.default_rng(0)
            for scale in (0, 1, 3):
                P = np.round(g.standard_normal((400, 9, 9)) * 10.0 ** g.integers(-scale, scale + 1, (400, 9, 1)), 2)
                P[:20] = -0.0 * g.random((20, 9, 9))  # rows of negative zeros: numpy's products are 0.0
                w = g.standard_normal(9) * 10.0 ** -scale
                out = np.empty((400, 9))
                _payoffs(P, w, out)
                want = P @ w
                ok = ok and bool(np.array_equal(out, want) and np.array_equal(np.signbit(out), np.signbit(want)))
        _FUSED.append(ok)
    return _FUSED[0]


@kernel
def _fill_edge_terms(lane: np.ndarray, i: np.ndarray, j: np.ndarray, px: np.ndarray, py: np.ndarray, nx: np.ndarray,
                     ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray, dn_next: np.ndarray, ready: np.ndarray,
                     in_range: np.ndarray, near: np.ndarray, my_range: np.ndarray, g: np.ndarray, spacing: np.ndarray,
                     aligning: np.ndarray, spacing_allowed: np.ndarray, w: np.ndarray, q: np.ndarray,
                     hypot_table: np.ndarray) -> None:
    """`_edge_terms`, element for element the same arithmetic (numba's hypot is the C library's, as
    numpy's; looked up in `hypot_table`: `_hypot_cells`), edge by edge, for marines on integer-valued cells; the features into `g`, or, when `q` has rows, only their payoffs
    ``features @ w`` into `q` (as numpy's matmul rounds them, `_payoff`).  `_chosen_edge_terms`
    repeats the features' formulas for one action pair: change them together."""
    actions = nx.shape[2]
    fused = q.shape[0] > 0
    for e in range(len(lane)):
        k, a, b = lane[e], i[e], j[e]
        gx, gy = px[k, a] - px[k, b], py[k, a] - py[k, b]
        gap, gap2 = _hypot_cells(hypot_table, gx, gy), gx * gx + gy * gy
        same_target = nearest[k, a] == nearest[k, b]
        ri, rj, dni, dnj = my_range[k, a], my_range[k, b], dn[k, a], dn[k, b]
        focus = 1.0 if same_target and ready[k, a] and ready[k, b] and in_range[k, a] and in_range[k, b] else 0.0
        oncoming = 1.0 if same_target and dni > ri and dni <= ri + 8 else 0.0
        engaged = 1.0 if in_range[k, a] or in_range[k, b] else 0.0
        close_now = 1.0 if gap < 2.0 else 0.0
        fighting = (near[k, a] or in_range[k, a]) and (near[k, b] or in_range[k, b])
        spacing[e] = fighting and gap >= 2.0
        aligning[e] = same_target and ri < dni and dni <= ri + 10 and rj < dnj and dnj <= rj + 10 and gap <= 4
        for x in range(actions):
            closer_i = 1.0 if dn_next[k, a, x] < dni else 0.0
            away_i = 1.0 if dn_next[k, a, x] > dni else 0.0
            for y in range(actions):
                closer_j = 1.0 if dn_next[k, b, y] < dnj else 0.0
                away_j = 1.0 if dn_next[k, b, y] > dnj else 0.0
                ox, oy = nx[k, a, x] - nx[k, b, y], ny[k, a, x] - ny[k, b, y]
                # On integer-valued cells the distances compare as their (exact) squares: the
                # distance itself is taken only where its value or a tie matters.
                after2 = ox * ox + oy * oy
                crowd = 1.0 if after2 < 4.0 else 0.0
                same_cell = 1.0 if nx[k, a, x] == nx[k, b, y] and ny[k, a, x] == ny[k, b, y] else 0.0
                focused = focus if x == 0 and y == 0 else 0.0
                together = closer_i * closer_j
                split = closer_i * away_j + away_i * closer_j
                if oncoming != 0.0 or after2 == gap2:
                    spread = min(max(_hypot_cells(hypot_table, ox, oy) - gap, -1.0), 1.0) * oncoming
                else:  # the product with 0 is a zero with the difference's sign
                    spread = -0.0 if after2 < gap2 else 0.0
                if fused:
                    q[e, x, y] = _payoff(same_cell, focused, together, split, crowd, spread, 1.0, close_now, engaged,
                                         w, y == actions - 1)
                else:
                    row = g[e, x, y]
                    row[0] = same_cell
                    row[1] = focused
                    row[2] = together
                    row[3] = split
                    row[4] = crowd
                    row[5] = spread
                    row[6] = 1.0
                    row[7] = close_now
                    row[8] = engaged
                spacing_allowed[e, x, y] = crowd == 0.0


@kernel
def _chosen_edge_terms(lane: np.ndarray, i: np.ndarray, j: np.ndarray, px: np.ndarray, py: np.ndarray,
                       nx: np.ndarray, ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray, dn_next: np.ndarray,
                       ready: np.ndarray, in_range: np.ndarray, near: np.ndarray, my_range: np.ndarray,
                       xs: np.ndarray, ys: np.ndarray, out: np.ndarray, hypot_table: np.ndarray) -> None:
    """`out[e]`: edge e's pair features at its marines' actions ``xs[e]``, ``ys[e]``, what
    `_fill_edge_terms` writes at ``g[e, xs[e], ys[e]]`` (its formulas, for one action pair)."""
    for e in range(len(lane)):
        k, a, b, x, y = lane[e], i[e], j[e], xs[e], ys[e]
        gap = _hypot_cells(hypot_table, px[k, a] - px[k, b], py[k, a] - py[k, b])
        same_target = nearest[k, a] == nearest[k, b]
        ri, dni, dnj = my_range[k, a], dn[k, a], dn[k, b]
        closer_i = 1.0 if dn_next[k, a, x] < dni else 0.0
        away_i = 1.0 if dn_next[k, a, x] > dni else 0.0
        closer_j = 1.0 if dn_next[k, b, y] < dnj else 0.0
        away_j = 1.0 if dn_next[k, b, y] > dnj else 0.0
        d_after = _hypot_cells(hypot_table, nx[k, a, x] - nx[k, b, y], ny[k, a, x] - ny[k, b, y])
        row = out[e]
        row[0] = 1.0 if nx[k, a, x] == nx[k, b, y] and ny[k, a, x] == ny[k, b, y] else 0.0
        focus = same_target and ready[k, a] and ready[k, b] and in_range[k, a] and in_range[k, b]
        row[1] = 1.0 if focus and x == 0 and y == 0 else 0.0
        row[2] = closer_i * closer_j
        row[3] = closer_i * away_j + away_i * closer_j
        row[4] = 1.0 if d_after < 2.0 else 0.0
        oncoming = 1.0 if same_target and dni > ri and dni <= ri + 8 else 0.0
        row[5] = min(max(d_after - gap, -1.0), 1.0) * oncoming
        row[6] = 1.0
        row[7] = 1.0 if gap < 2.0 else 0.0
        row[8] = 1.0 if in_range[k, a] or in_range[k, b] else 0.0


PairInstances = tuple[np.ndarray, np.ndarray, np.ndarray]
"""Pair constraint instances: their edges (P,), constraint indices (P,) and allowed pairs (P, A, A)."""


def _no_pair_instances(actions: int) -> PairInstances:
    return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros((0, actions, actions), dtype=bool)


UnaryTerms = tuple[np.ndarray, ...]
"""What `_unary_terms` returns: unary (L, N, A, Ku), local_top (L, N, Kl), top (L, 9), nx, ny (L, N, A),
nearest, dn (L, N), dn_next (L, N, A), ready, in_range, near, wounded (L, N), reach_after, dc (L, N),
dc_next (L, N, A), grounded (L,) (marines and enemies alive): the features and the terms the pair
features and the constraints are grounded from."""


def _unary_terms(x: np.ndarray, y: np.ndarray, hp_units: np.ndarray, cooldown: np.ndarray, max_hp: np.ndarray,
                 reach: np.ndarray, geometry: np.ndarray, own: np.ndarray, foe: np.ndarray, dx: np.ndarray,
                 dy: np.ndarray, is_hold: np.ndarray, unary_features: int, local_features: int) -> UnaryTerms:
    """The unary, local top-level and top-level features of `own`'s marines in every lane (rows of
    x, y, hp, cooldown, max_hp, reach and geometry), with numpy over (lanes, marines, actions,
    enemies): the pure path (`_fill_unary_terms` is the same, compiled, element for element)."""
    hp = hp_units.astype(np.float64)
    living = hp_units > 0                                                              # (L, U)
    width, height = geometry[:, 0].astype(np.float64), geometry[:, 1].astype(np.float64)
    alive, foe_alive = living[:, own], living[:, foe]                                  # (L, N), (L, F)
    px, py = x[:, own].astype(np.float64), y[:, own].astype(np.float64)
    fx, fy = x[:, foe].astype(np.float64), y[:, foe].astype(np.float64)
    my_range, foe_range = reach[:, own], reach[:, foe]
    nx = np.clip(px[:, :, None] + dx, 0, (width - 1)[:, None, None])                  # (L, N, A)
    ny = np.clip(py[:, :, None] + dy, 0, (height - 1)[:, None, None])
    d_now = np.where(foe_alive[:, None, :], np.hypot(px[:, :, None] - fx[:, None, :], py[:, :, None] - fy[:, None, :]),
                     np.inf)                                                           # (L, N, F)
    d_next = np.where(foe_alive[:, None, None, :],
                      np.hypot(nx[..., None] - fx[:, None, None, :], ny[..., None] - fy[:, None, None, :]),
                      np.inf)                                                          # (L, N, A, F)
    nearest = d_now.argmin(axis=2)                                                     # (L, N), a foe slot
    dn = np.take_along_axis(d_now, nearest[..., None], axis=2)[..., 0]
    dn_next = np.take_along_axis(d_next, np.broadcast_to(nearest[:, :, None, None], nx.shape + (1,)), axis=3)[..., 0]
    ready: np.ndarray = cooldown[:, own] == 0
    in_range = np.asarray((d_now <= my_range[:, :, None]).any(axis=2))
    wounded: np.ndarray = hp[:, own] / max_hp[:, own] < 0.4
    hold = is_hold.astype(np.float64)
    move = 1.0 - hold
    delta = np.clip((dn_next - dn[..., None]) / 1.5, -1.0, 1.0)
    threat = (d_next <= foe_range[:, None, None, :]).sum(axis=3) / 4.0
    reach_after = np.asarray((d_next <= my_range[:, :, None, None]).any(axis=3))
    count = alive.sum(axis=1)
    # Sums of integer-valued coordinates are exact in any order: the mean of the living marines.
    cx = np.where(alive, px, 0.0).sum(axis=1) / np.maximum(count, 1)
    cy = np.where(alive, py, 0.0).sum(axis=1) / np.maximum(count, 1)
    dc = np.hypot(px - cx[:, None], py - cy[:, None])                                  # (L, N)
    dc_next = np.hypot(nx - cx[:, None, None], ny - cy[:, None, None])
    cohesion = np.where(dc[..., None] > 2.5, np.clip((dc[..., None] - dc_next) / 1.5, -1, 1), 0.0)
    tx = x[:, own][:, :, None] + dx
    ty = y[:, own][:, :, None] + dy
    off_map = (tx < 0) | (tx >= width[:, None, None]) | (ty < 0) | (ty >= height[:, None, None])
    cells = y * geometry[:, :1] + x                                                    # (L, U)
    target = ty * geometry[:, 0, None, None] + tx
    taken = ((target[..., None] == cells[:, None, None, :]) & living[:, None, None, :]).any(axis=3)
    blocked = (off_map | taken).astype(np.float64)
    blocked[:, :, is_hold] = 0.0
    far = dn > my_range + CONTACT
    near = ~in_range & ~far
    threatened = (d_now <= foe_range[:, None, :]).sum(axis=2) / 4.0

    # The top level's features, lane by lane as `RtsDomain._top` (over the living marines and enemies).
    foes_alive = foe_alive.sum(axis=1)
    either = (count > 0) & (foes_alive > 0)
    gap = np.where(either, np.minimum(1.0, np.where(alive[:, :, None], d_now, np.inf).min(axis=(1, 2)) / 100.0), 1.0)
    share = np.maximum(count, 1)
    engaged = np.where(either, (alive & (dn <= my_range)).sum(axis=1) / share, 0.0)
    far_share = np.where(either, (alive & (dn > my_range + CONTACT)).sum(axis=1) / share, 0.0)
    near_share = np.where(either, 1.0 - engaged - far_share, 0.0)
    own_hp = np.where(alive, hp[:, own], 0.0).sum(axis=1) / np.maximum(1.0, max_hp[:, own].sum(axis=1))
    foe_max = np.where(foe_alive, max_hp[:, foe], 0.0).sum(axis=1)
    foe_hp = np.where(foe_alive, hp[:, foe], 0.0).sum(axis=1) / np.maximum(1.0, np.where(foes_alive > 0, foe_max, 1.0))
    top = np.stack([np.ones(len(x)), count / max(1, len(own)), foes_alive / max(1, len(foe)), own_hp, foe_hp,
                    gap, engaged, far_share, near_share], axis=1)

    # Feature by feature into contiguous planes, then one transposing copy: (L, N, A, Ku).
    f = np.zeros((unary_features,) + nx.shape)
    f[0] = hold
    f[1] = move
    f[2] = hold * (ready & in_range)[..., None]
    f[3] = hold * (~ready & in_range)[..., None]
    f[4] = hold * far[..., None]
    f[5] = hold * near[..., None]
    f[6] = move * -delta * far[..., None]
    f[7] = move * -delta * near[..., None]
    f[8] = move * delta * (~ready & in_range)[..., None]
    f[9] = move * delta * wounded[..., None]
    f[10] = threat
    f[11] = reach_after
    f[12] = threat * wounded[..., None]
    f[13] = move * cohesion
    f[14] = blocked
    f[15] = 1.0
    f[16] = far[..., None]
    f[17] = near[..., None]
    f[18] = in_range[..., None]
    f[19] = wounded[..., None]
    f[20] = threatened[..., None]
    f[21] = top[:, 3, None, None]
    f[22] = top[:, 4, None, None]
    f[:, ~alive] = 0.0  # a dead marine's features are zero
    unary = np.ascontiguousarray(np.moveaxis(f, 0, -1))
    local_top = np.stack([np.ones_like(dc), hp[:, own] / max_hp[:, own], wounded, ready, in_range, near, far,
                          threatened, np.minimum(1.0, dc / 10.0)], axis=2).astype(np.float64)
    local_top = np.where(alive[..., None], local_top, np.eye(1, local_features)[0])
    return (unary, local_top, top, nx, ny, nearest, dn, dn_next, ready, in_range, near, wounded, reach_after, dc,
            dc_next, either)


def _fill_unary_terms_compiled(x: np.ndarray, y: np.ndarray, hp_units: np.ndarray, cooldown: np.ndarray,
                               max_hp: np.ndarray, reach: np.ndarray, geometry: np.ndarray, own: np.ndarray,
                               foe: np.ndarray, dx: np.ndarray, dy: np.ndarray, is_hold: np.ndarray,
                               unary_features: int, local_features: int) -> UnaryTerms:
    """`_unary_terms` by `_fill_unary_terms`: the outputs allocated here, filled in one compiled pass."""
    lanes, marines, actions = len(x), len(own), len(dx)
    terms = (np.empty((lanes, marines, actions, unary_features)), np.zeros((lanes, marines, local_features)),
             np.zeros((lanes, 9)), np.empty((lanes, marines, actions)), np.empty((lanes, marines, actions)),
             np.empty((lanes, marines), dtype=np.int64), np.empty((lanes, marines)), np.empty((lanes, marines, actions)),
             np.empty((lanes, marines), dtype=bool), np.empty((lanes, marines), dtype=bool),
             np.empty((lanes, marines), dtype=bool), np.empty((lanes, marines), dtype=bool),
             np.empty((lanes, marines, actions), dtype=bool), np.empty((lanes, marines)),
             np.empty((lanes, marines, actions)), np.empty(lanes, dtype=bool))
    # The integer squared ranges the reaches are the roots of (-1 where one is not: `_within` then
    # compares the distances themselves).
    range2 = np.rint(reach * reach)
    range2[np.sqrt(range2) != reach] = -1.0
    c = np.ascontiguousarray  # one compiled signature, whatever layout numpy gave the views
    _fill_unary_terms(c(x), c(y), c(hp_units), c(cooldown), c(max_hp), c(reach), range2, c(geometry), c(own), c(foe),
                      c(dx), c(dy), c(is_hold), *terms, HYPOT_TABLE)
    return terms


@inline_kernel
def _within(gx: float, gy: float, squared: float, range2: float, reach: float) -> bool:
    """``np.hypot(gx, gy) <= reach`` for integer-valued offsets (`squared` = gx**2 + gy**2, exact)
    and ``reach = sqrt(range2)`` of an integer `range2` (-1: none): where the squares differ, the
    roots of two integers below 2**40 are farther apart than hypot's rounding, so only a tie (or
    no integer range) needs the distance itself."""
    if range2 >= 0.0 and squared != range2:
        return squared < range2
    return bool(np.hypot(gx, gy) <= reach)


HYPOT_CELLS = 256
"""The integer offsets (0 .. HYPOT_CELLS - 1 on each axis) whose distances `HYPOT_TABLE` holds."""
_cells = np.arange(HYPOT_CELLS, dtype=np.float64)
HYPOT_TABLE = np.hypot(_cells[:, None], _cells[None, :])
"""``np.hypot(i, j)`` of every pair of integer offsets below HYPOT_CELLS, numpy's own values (the
C library's hypot, which the kernels call too): looked up, not taken again, by `_hypot_cells`."""


@inline_kernel
def _hypot_cells(table: np.ndarray, gx: float, gy: float) -> float:
    """``np.hypot(gx, gy)`` of integer-valued offsets: the table's value of (|gx|, |gy|) where it
    holds them (hypot is of the magnitudes alone), else hypot itself."""
    ax, ay = abs(gx), abs(gy)
    if ax < table.shape[0] and ay < table.shape[1]:
        return table[int(ax), int(ay)]
    return float(np.hypot(gx, gy))


def _clip(value: float, low: float, high: float) -> float:
    """np.clip of one value (NaN stays NaN, as numpy's)."""
    if value < low:
        return low
    if value > high:
        return high
    return value


_clip_value = kernel(_clip)


@kernel
def _fill_unary_terms(x: np.ndarray, y: np.ndarray, hp_units: np.ndarray, cooldown: np.ndarray, max_hp: np.ndarray,
                      reach: np.ndarray, range2: np.ndarray, geometry: np.ndarray, own: np.ndarray, foe: np.ndarray, dx: np.ndarray,
                      dy: np.ndarray, is_hold: np.ndarray, unary: np.ndarray, local_top: np.ndarray, top: np.ndarray,
                      nx: np.ndarray, ny: np.ndarray, nearest: np.ndarray, dn: np.ndarray, dn_next: np.ndarray,
                      ready: np.ndarray, in_range: np.ndarray, near: np.ndarray, wounded: np.ndarray,
                      reach_after: np.ndarray, dc: np.ndarray, dc_next: np.ndarray, grounded: np.ndarray,
                      hypot_table: np.ndarray) -> None:
    """`_unary_terms`, element for element the same arithmetic (the same C library's hypot, looked up
    in `hypot_table` for the integer offsets between cells: `_hypot_cells`; sums of
    integer-valued floats, exact in any order), lane by lane; `local_top` comes zeroed.
    `reach` is ``sqrt(range2)`` (-1 where a reach is not a root); whether a step's enemy is within
    a range is decided on the exact squared distance (`_within`)."""
    lanes, marines, actions = nx.shape
    units, foes = x.shape[1], len(foe)
    d_now = np.empty(foes)
    foe_x, foe_y, foe_reach, foe_range2 = np.empty(foes), np.empty(foes), np.empty(foes), np.empty(foes)
    for k in range(lanes):
        width, height = geometry[k, 0], geometry[k, 1]
        living = 0
        for f in range(foes):
            v = foe[f]
            if hp_units[k, v] > 0:
                foe_x[living], foe_y[living] = float(x[k, v]), float(y[k, v])
                foe_reach[living], foe_range2[living] = reach[k, v], range2[k, v]
                living += 1
        count, foes_alive = 0, 0
        sum_x, sum_y, own_hp, own_max, foe_hp, foe_max = 0.0, 0.0, 0.0, 0.0, 0.0, 0.0
        for n in range(marines):
            u = own[n]
            own_max += max_hp[k, u]
            if hp_units[k, u] > 0:
                count += 1
                sum_x += float(x[k, u])
                sum_y += float(y[k, u])
                own_hp += float(hp_units[k, u])
        for f in range(foes):
            u = foe[f]
            if hp_units[k, u] > 0:
                foes_alive += 1
                foe_max += max_hp[k, u]
                foe_hp += float(hp_units[k, u])
        share = max(count, 1)
        cx, cy = sum_x / share, sum_y / share
        either = count > 0 and foes_alive > 0
        grounded[k] = either
        closest = np.inf
        engaged_count, far_count = 0, 0
        for n in range(marines):
            u = own[n]
            px, py = float(x[k, u]), float(y[k, u])
            my_range, my_range2 = reach[k, u], range2[k, u]
            is_alive = hp_units[k, u] > 0
            best, best_d, in_reach, threats = 0, np.inf, False, 0
            for f in range(foes):
                v = foe[f]
                if hp_units[k, v] > 0:
                    d_now[f] = _hypot_cells(hypot_table, px - float(x[k, v]), py - float(y[k, v]))
                else:
                    d_now[f] = np.inf
                if d_now[f] < best_d:
                    best, best_d = f, d_now[f]
                if d_now[f] <= my_range:
                    in_reach = True
                if d_now[f] <= reach[k, v]:
                    threats += 1
            if is_alive and best_d < closest:
                closest = best_d
            nearest[k, n], dn[k, n], in_range[k, n] = best, best_d, in_reach
            is_ready = cooldown[k, u] == 0
            ready[k, n] = is_ready
            is_wounded = float(hp_units[k, u]) / max_hp[k, u] < 0.4
            wounded[k, n] = is_wounded
            is_far = best_d > my_range + CONTACT
            is_near = not in_reach and not is_far
            near[k, n] = is_near
            if is_alive and best_d <= my_range:
                engaged_count += 1
            if is_alive and is_far:
                far_count += 1
            threatened = threats / 4.0
            centre = np.hypot(px - cx, py - cy)
            dc[k, n] = centre
            if is_alive:
                local_top[k, n, 0] = 1.0
                local_top[k, n, 1] = float(hp_units[k, u]) / max_hp[k, u]
                local_top[k, n, 2] = 1.0 if is_wounded else 0.0
                local_top[k, n, 3] = 1.0 if is_ready else 0.0
                local_top[k, n, 4] = 1.0 if in_reach else 0.0
                local_top[k, n, 5] = 1.0 if is_near else 0.0
                local_top[k, n, 6] = 1.0 if is_far else 0.0
                local_top[k, n, 7] = threatened
                local_top[k, n, 8] = min(1.0, centre / 10.0)
            else:
                local_top[k, n, 0] = 1.0
            for a in range(actions):
                ax = _clip_value(px + dx[a], 0.0, float(width - 1))
                ay = _clip_value(py + dy[a], 0.0, float(height - 1))
                nx[k, n, a], ny[k, n, a] = ax, ay
                reach_next, threat_next = False, 0
                for m in range(living):  # the living enemies (a dead one is infinitely far)
                    gx, gy = ax - foe_x[m], ay - foe_y[m]
                    squared = gx * gx + gy * gy
                    if _within(gx, gy, squared, my_range2, my_range):
                        reach_next = True
                    if _within(gx, gy, squared, foe_range2[m], foe_reach[m]):
                        threat_next += 1
                reach_after[k, n, a] = reach_next
                v = foe[best]
                dn_next[k, n, a] = (_hypot_cells(hypot_table, ax - float(x[k, v]), ay - float(y[k, v]))
                                    if hp_units[k, v] > 0 else np.inf)
                centre_next = np.hypot(ax - cx, ay - cy)
                dc_next[k, n, a] = centre_next
                if not is_alive:  # a dead marine's features are zero
                    for feature in range(unary.shape[3]):
                        unary[k, n, a, feature] = 0.0
                    continue
                hold = 1.0 if is_hold[a] else 0.0
                move = 1.0 - hold
                delta = _clip_value((dn_next[k, n, a] - best_d) / 1.5, -1.0, 1.0)
                threat = threat_next / 4.0
                cooling_in_range = 1.0 if (not is_ready) and in_reach else 0.0
                far_f, near_f = (1.0 if is_far else 0.0), (1.0 if is_near else 0.0)
                wounded_f = 1.0 if is_wounded else 0.0
                cohesion = _clip_value((centre - centre_next) / 1.5, -1.0, 1.0) if centre > 2.5 else 0.0
                tx, ty = x[k, u] + dx[a], y[k, u] + dy[a]
                blocked = tx < 0 or tx >= width or ty < 0 or ty >= height
                target = ty * width + tx
                for w in range(units):
                    if hp_units[k, w] > 0 and y[k, w] * width + x[k, w] == target:
                        blocked = True
                f_row = unary[k, n, a]
                f_row[0] = hold
                f_row[1] = move
                f_row[2] = hold * (1.0 if is_ready and in_reach else 0.0)
                f_row[3] = hold * cooling_in_range
                f_row[4] = hold * far_f
                f_row[5] = hold * near_f
                f_row[6] = move * -delta * far_f
                f_row[7] = move * -delta * near_f
                f_row[8] = move * delta * cooling_in_range
                f_row[9] = move * delta * wounded_f
                f_row[10] = threat
                f_row[11] = 1.0 if reach_next else 0.0
                f_row[12] = threat * wounded_f
                f_row[13] = move * cohesion
                f_row[14] = 0.0 if is_hold[a] else (1.0 if blocked else 0.0)
                f_row[15] = 1.0
                f_row[16] = far_f
                f_row[17] = near_f
                f_row[18] = 1.0 if in_reach else 0.0
                f_row[19] = wounded_f
                f_row[20] = threatened
        own_share = own_hp / max(1.0, own_max)
        foe_share = foe_hp / max(1.0, foe_max if foes_alive > 0 else 1.0)
        top[k, 0] = 1.0
        top[k, 1] = count / max(1, marines)
        top[k, 2] = foes_alive / max(1, foes)
        top[k, 3] = own_share
        top[k, 4] = foe_share
        top[k, 5] = min(1.0, closest / 100.0) if either else 1.0
        engaged = engaged_count / share if either else 0.0
        far_share = far_count / share if either else 0.0
        top[k, 6] = engaged
        top[k, 7] = far_share
        top[k, 8] = 1.0 - engaged - far_share if either else 0.0
        for n in range(marines):
            if hp_units[k, own[n]] > 0:
                for a in range(actions):
                    unary[k, n, a, 21] = own_share
                    unary[k, n, a, 22] = foe_share
