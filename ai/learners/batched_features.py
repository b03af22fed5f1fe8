"""The learners' features for every lane of a batch at once, equal lane by lane to `Domain.decide`.

`RtsBatchFeatures` computes the RTS domain's unary features, top-level and per-agent top-level
features with numpy over (lanes, marines, actions, enemies), straight from an `RtsBatch`'s arrays
(no single-engine state or observation is built), and grounds each lane's coordination graph and
constraints with the domain's own per-lane code.  Dead marines and dead enemies are masked (an
enemy at infinite distance) instead of dropped, and every reduction over them is exact (sums of
integer-valued coordinates and hit points, counts, minima), so the decisions equal
`RtsDomain.decide` of the lane's observation to the bit (a test, on random states).

It covers the RTS domain as `ai.learners.linear.make_domain` builds it without aiming and with the
`narrowing` or `v1` library (`supports`); the trainer falls back to `decide` lane by lane for
aiming, the `random` control library and soccer.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from ai.learners.domain import Decision
from ai.learners.rts_domain import CONTACT, RtsDomain


def supports(domain: Any) -> bool:
    """Whether `RtsBatchFeatures` computes this domain's decisions."""
    return type(domain) is RtsDomain and domain.aim == 0


class RtsBatchFeatures:
    """The decisions of `side`'s marines in the playing lanes of an `RtsBatch` (see the module's docs)."""

    def __init__(self, domain: RtsDomain, batch: Any, side: int):
        if not supports(domain):
            raise ValueError("batched RTS features are for the RtsDomain without aiming")
        self.domain, self.batch = domain, batch
        statics = [batch.game.initial_state(config, 0).static for config in batch.configs]
        self.max_hp = np.stack([s.max_hp for s in statics]).astype(np.float64)       # (scenarios, units)
        self.reach = np.sqrt(batch.range2.astype(np.float64))                          # (scenarios, units)
        self.units = np.flatnonzero(batch.unit_team == side).astype(np.int64)
        self.foes = np.flatnonzero(batch.unit_team != side).astype(np.int64)

    def decisions(self, lanes: Sequence[int]) -> list[Decision]:
        """One `Decision` per lane of `lanes`, in that order."""
        with np.errstate(invalid="ignore"):  # a lane without living enemies: inf - inf, then the early return
            return self._decisions(np.asarray(lanes, dtype=np.int64))

    def _decisions(self, lanes: np.ndarray) -> list[Decision]:
        d, batch, own, foe = self.domain, self.batch, self.units, self.foes
        scenario = batch.scenario[lanes]
        x, y = batch.x[lanes].astype(np.float64), batch.y[lanes].astype(np.float64)
        hp = batch.hp[lanes].astype(np.float64)
        living = batch.hp[lanes] > 0                                                   # (L, U)
        max_hp, reach = self.max_hp[scenario], self.reach[scenario]
        geometry = batch.geometry[scenario]
        width, height = geometry[:, 0].astype(np.float64), geometry[:, 1].astype(np.float64)
        alive, foe_alive = living[:, own], living[:, foe]                              # (L, N), (L, F)
        px, py, fx, fy = x[:, own], y[:, own], x[:, foe], y[:, foe]
        my_range, foe_range = reach[:, own], reach[:, foe]
        nx = np.clip(px[:, :, None] + d.dx, 0, (width - 1)[:, None, None])            # (L, N, A)
        ny = np.clip(py[:, :, None] + d.dy, 0, (height - 1)[:, None, None])
        d_now = np.where(foe_alive[:, None, :], np.hypot(px[:, :, None] - fx[:, None, :], py[:, :, None] - fy[:, None, :]),
                         np.inf)                                                       # (L, N, F)
        d_next = np.where(foe_alive[:, None, None, :],
                          np.hypot(nx[..., None] - fx[:, None, None, :], ny[..., None] - fy[:, None, None, :]),
                          np.inf)                                                      # (L, N, A, F)
        nearest = d_now.argmin(axis=2)                                                 # (L, N), a foe slot
        dn = np.take_along_axis(d_now, nearest[..., None], axis=2)[..., 0]
        dn_next = np.take_along_axis(d_next, np.broadcast_to(nearest[:, :, None, None], nx.shape + (1,)), axis=3)[..., 0]
        ready = batch.cooldown[lanes][:, own] == 0
        in_range = (d_now <= my_range[:, :, None]).any(axis=2)
        wounded = hp[:, own] / max_hp[:, own] < 0.4
        hold = d.is_hold.astype(np.float64)
        move = 1.0 - hold
        delta = np.clip((dn_next - dn[..., None]) / 1.5, -1.0, 1.0)
        threat = (d_next <= foe_range[:, None, None, :]).sum(axis=3) / 4.0
        reach_after = (d_next <= my_range[:, :, None, None]).any(axis=3)
        count = alive.sum(axis=1)
        # Sums of integer-valued coordinates are exact in any order: the mean of the living marines.
        cx = np.where(alive, px, 0.0).sum(axis=1) / np.maximum(count, 1)
        cy = np.where(alive, py, 0.0).sum(axis=1) / np.maximum(count, 1)
        dc = np.hypot(px - cx[:, None], py - cy[:, None])                              # (L, N)
        dc_next = np.hypot(nx - cx[:, None, None], ny - cy[:, None, None])
        cohesion = np.where(dc[..., None] > 2.5, np.clip((dc[..., None] - dc_next) / 1.5, -1, 1), 0.0)
        tx = px.astype(np.int64)[:, :, None] + d.dx
        ty = py.astype(np.int64)[:, :, None] + d.dy
        w = width[:, None, None]
        off_map = (tx < 0) | (tx >= w) | (ty < 0) | (ty >= height[:, None, None])
        cells = batch.y[lanes] * geometry[:, :1] + batch.x[lanes]                       # (L, U)
        target = ty * geometry[:, 0, None, None] + tx
        taken = ((target[..., None] == cells[:, None, None, :]) & living[:, None, None, :]).any(axis=3)
        blocked = (off_map | taken).astype(np.float64)
        blocked[:, :, d.is_hold] = 0.0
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
        top = np.stack([np.ones(len(lanes)), count / max(1, len(own)), foes_alive / max(1, len(foe)), own_hp, foe_hp,
                        gap, engaged, far_share, near_share], axis=1)

        f = np.zeros(nx.shape + (len(d.unary_names),))
        f[..., 0] = hold
        f[..., 1] = move
        f[..., 2] = hold * (ready & in_range)[..., None]
        f[..., 3] = hold * (~ready & in_range)[..., None]
        f[..., 4] = hold * far[..., None]
        f[..., 5] = hold * near[..., None]
        f[..., 6] = move * -delta * far[..., None]
        f[..., 7] = move * -delta * near[..., None]
        f[..., 8] = move * delta * (~ready & in_range)[..., None]
        f[..., 9] = move * delta * wounded[..., None]
        f[..., 10] = threat
        f[..., 11] = reach_after
        f[..., 12] = threat * wounded[..., None]
        f[..., 13] = move * cohesion
        f[..., 14] = blocked
        f[..., 15] = 1.0
        f[..., 16] = far[..., None]
        f[..., 17] = near[..., None]
        f[..., 18] = in_range[..., None]
        f[..., 19] = wounded[..., None]
        f[..., 20] = threatened[..., None]
        f[..., 21] = top[:, 3, None, None]
        f[..., 22] = top[:, 4, None, None]
        unary = np.where(alive[:, :, None, None], f, 0.0)
        local_top = np.stack([np.ones_like(dc), hp[:, own] / max_hp[:, own], wounded, ready, in_range, near, far,
                              threatened, np.minimum(1.0, dc / 10.0)], axis=2).astype(np.float64)
        bias = np.eye(1, local_top.shape[2])[0]  # a dead marine's local features: the bias alone
        local_top = np.where(alive[..., None], local_top, bias)
        positions = np.stack([px, py], axis=2)
        n_actions, pair_features = d.n_actions, len(d.pair_names)
        decisions = []
        for k in range(len(lanes)):
            mask = np.zeros((len(own), n_actions), dtype=bool)
            mask[:, 0] = True
            mask[alive[k]] = True
            if not either[k]:
                decisions.append(Decision(self.units, mask, np.zeros_like(unary[k]), np.zeros((0, 2), dtype=np.int64),
                                          np.zeros((0, n_actions, n_actions, pair_features)), [], top[k], alive[k],
                                          positions[k], np.tile(bias, (len(own), 1)), None))
                continue
            live = np.flatnonzero(alive[k])
            edges, pair = d._pairs(live, px[k, live], py[k, live], nx[k, live], ny[k, live], nearest[k, live],
                                   dn[k, live], dn_next[k, live], ready[k, live], in_range[k, live], my_range[k, live])
            closer_up = dc_next[k, live] < dc[k, live][:, None] - 0.3
            constraints = d._constraints(live, px[k, live], py[k, live], fx[k], fy[k], nearest[k, live], dn[k, live],
                                         dn_next[k, live], ready[k, live], in_range[k, live], wounded[k, live],
                                         my_range[k, live], edges, closer_up, dc[k, live], dc_next[k, live],
                                         nx[k, live], ny[k, live], near[k, live], reach_after[k, live])
            decisions.append(Decision(self.units, mask, unary[k], edges, pair, constraints, top[k], alive[k],
                                      positions[k], local_top[k], None))
        return decisions
