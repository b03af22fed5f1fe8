"""The tactical RTS (`rts_v1`) over a batch of lanes: `RtsBatch`, lane for lane equal to `Rts`.

The kernels below follow `arena.games.rts.rules.Rts._step` phase by phase (validate; combat from
the tick's starting positions, all damage at once; deaths; movement in the order of the tick
generator's permutation; cooldowns; end check), one lane at a time inside one compiled loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arena.games.base import NOOP
from arena.games.batch import NOT_OVER, RNG_WORDS, BatchGame, BatchStep, kernel, philox_shuffle, rng_for_tick
from arena.games.rts import RTS_V1, RtsConfig, RtsState
from arena.games.rts.rules import DX, DY, NUM_ACTIONS, TARGETED_HOLD, local_win_bonus

_DX = np.array(DX, dtype=np.int64)
_DY = np.array(DY, dtype=np.int64)
ELIMINATION, MAX_TICKS = 0, 1
_INT64_MAX = np.iinfo(np.int64).max


class RtsBatch(BatchGame[RtsConfig, RtsState]):
    """B RTS matches stepped together; see `arena.games.batch.BatchGame`.

    Lane arrays (B, units), int64 like the single engine's: `x`, `y`, `hp`, `cooldown`.
    """

    game = RTS_V1
    REASONS = ("elimination", "max_ticks")

    def _allocate(self, batch_size: int) -> None:
        shape = (batch_size, self.num_units)
        self.x = np.zeros(shape, dtype=np.int64)
        self.y = np.zeros(shape, dtype=np.int64)
        self.hp = np.zeros(shape, dtype=np.int64)
        self.cooldown = np.zeros(shape, dtype=np.int64)
        statics = [RTS_V1.initial_state(config, 0).static for config in self.configs]
        self._damage = np.stack([s.damage for s in statics]).astype(np.int64)
        self.range2 = np.stack([s.range2 for s in statics]).astype(np.int64)
        """Per scenario (see `configs`) and unit: the squared firing range."""
        self._reload = np.stack([s.reload for s in statics]).astype(np.int64)
        self.geometry = np.array([(c.width, c.height, c.max_ticks) for c in self.configs], dtype=np.int64)
        """Per scenario (see `configs`): width, height, max_ticks."""
        self._reward_scales = np.array([(c.reward_hp_scale, c.win_bonus, *local_win_bonus(c)) for c in self.configs],
                                       dtype=np.float64)
        """Per scenario: the damage divisor, the team's terminal bonus and each team's marines' share of it."""
        self._rng = np.zeros(RNG_WORDS, dtype=np.uint64)
        self._scratch = np.zeros((4, self.num_units), dtype=np.int64)

    def _load(self, lane: int, state: RtsState) -> None:
        self.x[lane] = state.x
        self.y[lane] = state.y
        self.hp[lane] = state.hp
        self.cooldown[lane] = state.cooldown

    def _lane_data(self, lane: int) -> dict[str, Any]:
        return {"x": self.x[lane].tolist(), "y": self.y[lane].tolist(), "hp": self.hp[lane].tolist(),
                "cooldown": self.cooldown[lane].tolist()}

    def memory_bytes(self) -> int:
        """Bytes held by the per-lane arrays (state, generator keys, seeds and outcomes)."""
        arrays = (self.x, self.y, self.hp, self.cooldown, self.tick, self.winner, self.reason, self.score,
                  self.seeds, self.keys, self.episodes, self.scenario)
        return int(sum(a.nbytes for a in arrays))

    def alive(self) -> np.ndarray:
        """(B, units): living units."""
        return self.hp > 0

    def _fill_masks(self, mask: np.ndarray) -> None:
        mask[:, :, NOOP] = True
        mask |= ((self.hp > 0) & ~self.done[:, None])[:, :, None]

    def _validate(self, joint: np.ndarray, invalid: np.ndarray) -> None:
        _validate_lanes(joint, invalid, self.hp, self.winner, self.unit_team)

    def _step(self, joint: np.ndarray, result: BatchStep) -> None:
        _step_lanes(joint, self.x, self.y, self.hp, self.cooldown, self.tick, self.winner, self.reason, self.score,
                    self.keys, self.scenario, self.unit_team, self._damage, self.range2, self._reload,
                    self.geometry, self._reward_scales, result.rewards, result.local_rewards, result.winner,
                    self._rng, self._scratch)


@kernel
def can_step_to(x: np.ndarray, y: np.ndarray, hp: np.ndarray, lane: int, cx: int, cy: int, width: int,
                height: int) -> bool:
    """Whether cell (cx, cy) of `lane` is on the map and no living unit stands on it (a move's rule)."""
    if cx < 0 or cx >= width or cy < 0 or cy >= height:
        return False
    for unit in range(hp.shape[1]):
        if hp[lane, unit] > 0 and x[lane, unit] == cx and y[lane, unit] == cy:
            return False
    return True


@kernel
def _validate_lanes(joint: np.ndarray, invalid: np.ndarray, hp: np.ndarray, winner: np.ndarray,
                    team: np.ndarray) -> None:
    """`Rts._validate`: the 9 fixed actions for the living (HOLD only for the dead), and the
    targeted holds ``9 + t`` of a living unit at a living enemy t."""
    lanes, n = joint.shape
    for b in range(lanes):
        if winner[b] != NOT_OVER:
            continue
        for i in range(n):
            a = joint[b, i]
            if a == NOOP:
                continue
            if 0 < a < NUM_ACTIONS:
                ok = hp[b, i] > 0
            elif a >= TARGETED_HOLD and a - TARGETED_HOLD < n:
                t = a - TARGETED_HOLD
                ok = hp[b, i] > 0 and hp[b, t] > 0 and team[i] != team[t]
            else:
                ok = False
            if not ok:
                joint[b, i] = NOOP
                invalid[b, i] = True


@kernel
def _step_lanes(joint: np.ndarray, x: np.ndarray, y: np.ndarray, hp: np.ndarray, cooldown: np.ndarray,
                tick: np.ndarray, winner: np.ndarray, reason: np.ndarray, score: np.ndarray, keys: np.ndarray,
                scenario: np.ndarray, team: np.ndarray, damage: np.ndarray, range2: np.ndarray,
                reload: np.ndarray, geometry: np.ndarray, reward_scales: np.ndarray, rewards: np.ndarray,
                local_rewards: np.ndarray, ended_winner: np.ndarray, rs: np.ndarray, scratch: np.ndarray) -> None:
    """`Rts._step` for every lane still playing, in place."""
    lanes, n = joint.shape
    target = scratch[0]
    movers = scratch[1]
    new_hp = scratch[2]
    dealt = scratch[3]
    for b in range(lanes):
        if winner[b] != NOT_OVER:
            continue
        s = scenario[b]
        width, height, max_ticks = geometry[s, 0], geometry[s, 1], geometry[s, 2]

        # Combat: every living holder with a ready weapon shoots its target, all at once.
        for i in range(n):
            new_hp[i] = hp[b, i]
            dealt[i] = 0
            target[i] = -1
            a = joint[b, i]
            if hp[b, i] <= 0 or cooldown[b, i] != 0 or not (a == 0 or a >= TARGETED_HOLD):
                continue
            best_key = _INT64_MAX
            for j in range(n):
                if hp[b, j] > 0 and team[j] != team[i]:
                    dx = x[b, i] - x[b, j]
                    dy = y[b, i] - y[b, j]
                    d2 = dx * dx + dy * dy
                    if d2 <= range2[s, i]:
                        key = (d2 * 10_001 + hp[b, j]) * n + j
                        if key < best_key:
                            best_key = key
                            target[i] = j
            if target[i] >= 0 and a >= TARGETED_HOLD:
                wanted = a - TARGETED_HOLD
                dx = x[b, i] - x[b, wanted]
                dy = y[b, i] - y[b, wanted]
                if dx * dx + dy * dy <= range2[s, i]:
                    target[i] = wanted
        for i in range(n):
            if target[i] >= 0:
                new_hp[target[i]] -= damage[s, i]
                dealt[i] = damage[s, i]
                cooldown[b, i] = reload[s, i]
        for i in range(n):
            if new_hp[i] < 0:
                new_hp[i] = 0

        # Rewards of the damage (the terminal bonus is added at the end check).
        hp_scale = reward_scales[s, 0]
        lost0 = 0.0
        lost1 = 0.0
        for i in range(n):
            taken = float(hp[b, i] - new_hp[i])
            if team[i] == 0:
                lost0 += taken
            else:
                lost1 += taken
            local_rewards[b, i] = (float(dealt[i]) - taken) / hp_scale
            hp[b, i] = new_hp[i]
        rewards[b, 0] = (lost1 - lost0) / hp_scale
        rewards[b, 1] = (lost0 - lost1) / hp_scale

        # Movement in the order of the tick generator's permutation of the movers (id order).
        count = 0
        for i in range(n):
            a = joint[b, i]
            if hp[b, i] > 0 and 1 <= a < TARGETED_HOLD:
                movers[count] = i
                count += 1
        if count:
            rng_for_tick(rs, keys[b, 0], keys[b, 1], tick[b])
            philox_shuffle(rs, movers, np.int64(count))
            for k in range(count):
                i = movers[k]
                nx = x[b, i] + _DX[joint[b, i]]
                ny = y[b, i] + _DY[joint[b, i]]
                if can_step_to(x, y, hp, b, nx, ny, width, height):
                    x[b, i] = nx
                    y[b, i] = ny

        for i in range(n):
            if cooldown[b, i] > 0:
                cooldown[b, i] -= 1
        tick[b] += 1

        # End check: elimination, or at max_ticks more marines, then more hp.
        alive0 = 0
        alive1 = 0
        hp0 = 0
        hp1 = 0
        for i in range(n):
            if hp[b, i] > 0:
                if team[i] == 0:
                    alive0 += 1
                    hp0 += hp[b, i]
                else:
                    alive1 += 1
                    hp1 += hp[b, i]
        won = NOT_OVER
        if alive0 == 0 or alive1 == 0:
            won = -1 if alive0 == alive1 else (0 if alive0 else 1)
            reason[b] = ELIMINATION
        elif tick[b] >= max_ticks:
            if alive0 != alive1:
                won = 0 if alive0 > alive1 else 1
            else:
                won = -1 if hp0 == hp1 else (0 if hp0 > hp1 else 1)
            reason[b] = MAX_TICKS
        if won != NOT_OVER:
            winner[b] = won
            ended_winner[b] = won
            score[b, 0] = alive0
            score[b, 1] = alive1
            if won >= 0:
                bonus = reward_scales[s, 1]
                rewards[b, won] += bonus
                rewards[b, 1 - won] -= bonus
                for i in range(n):
                    share = reward_scales[s, 2 + team[i]]
                    local_rewards[b, i] += share if team[i] == won else -share
