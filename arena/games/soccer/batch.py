"""The grid soccer (`soccer_v1`) over a batch of lanes: `SoccerBatch`, lane for lane equal to `Soccer`.

The kernels below follow `arena.games.soccer.rules.Soccer._step` phase by phase and draw for
draw (the shot's `random()`, the movers' permutation, each tackle's `random()` in move order,
the kick-off's ``random(2n)``), one lane at a time inside one compiled loop.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from arena.games.base import NOOP
from arena.games.batch import (NOT_OVER, RNG_WORDS, BatchGame, BatchStep, kernel, philox_random, philox_shuffle,
                               rng_for_tick)
from arena.games.soccer import SOCCER_V1, SoccerConfig, SoccerState
from arena.games.soccer.rules import DX, DY, OUTCOME_REASONS, PASS, SHOOT, STAY

_DX = np.array(DX, dtype=np.int64)
_DY = np.array(DY, dtype=np.int64)
MAX_TICKS, GOAL = OUTCOME_REASONS.index("max_ticks"), OUTCOME_REASONS.index("goal")
# Columns of the per-scenario parameter table.
_WIDTH, _HEIGHT, _FIRST, _LAST, _SHOOT_RANGE, _MAX_TICKS, _END_ON_GOAL, _JITTER, _HALF = range(9)


class SoccerBatch(BatchGame[SoccerConfig, SoccerState]):
    """B soccer matches stepped together; see `arena.games.batch.BatchGame`.

    Lane arrays: `x`, `y` (B, units), `ball_holder` (B,) and `goals` (B, 2), int64.
    """

    game = SOCCER_V1
    REASONS = OUTCOME_REASONS

    def _allocate(self, batch_size: int) -> None:
        shape = (batch_size, self.num_units)
        self.x = np.zeros(shape, dtype=np.int64)
        self.y = np.zeros(shape, dtype=np.int64)
        self.ball_holder = np.zeros(batch_size, dtype=np.int64)
        self.goals = np.zeros((batch_size, 2), dtype=np.int64)
        self.params = np.array([
            (c.width, c.height, *c.goal_rows, c.shoot_range, c.max_ticks, int(c.end_on_goal), c.kickoff_jitter,
             c.half_width) for c in self.configs], dtype=np.int64)
        """Per scenario (see `configs`): width, height, the goal rows, shoot_range, max_ticks, end_on_goal,
        kickoff_jitter, half_width."""
        self._tackle_p = np.array([c.tackle_p for c in self.configs], dtype=np.float64)
        self._formation = np.array([SOCCER_V1.initial_state(c, 0).static.formation for c in self.configs],
                                   dtype=np.int64)
        self._rng = np.zeros(RNG_WORDS, dtype=np.uint64)
        self._movers = np.zeros(self.num_units, dtype=np.int64)

    def _load(self, lane: int, state: SoccerState) -> None:
        self.x[lane] = state.x
        self.y[lane] = state.y
        self.ball_holder[lane] = state.ball_holder
        self.goals[lane] = state.score

    def _lane_data(self, lane: int) -> dict[str, Any]:
        return {"x": self.x[lane].tolist(), "y": self.y[lane].tolist(),
                "ball_holder": int(self.ball_holder[lane]), "score": self.goals[lane].tolist()}

    def memory_bytes(self) -> int:
        """Bytes held by the per-lane arrays (state, generator keys, seeds and outcomes)."""
        arrays = (self.x, self.y, self.ball_holder, self.goals, self.tick, self.winner, self.reason, self.score,
                  self.seeds, self.keys, self.episodes, self.scenario)
        return int(sum(a.nbytes for a in arrays))

    def _fill_masks(self, mask: np.ndarray) -> None:
        playing = ~self.done
        mask[:, :, :SHOOT] = playing[:, None, None]
        mask[:, :, STAY] = True
        lanes = np.flatnonzero(playing)
        mask[lanes, self.ball_holder[lanes], :] = True

    def _validate(self, joint: np.ndarray, invalid: np.ndarray) -> None:
        _validate_lanes(joint, invalid, self.ball_holder, self.winner, int(self.num_actions))

    def _step(self, joint: np.ndarray, result: BatchStep) -> None:
        _step_lanes(joint, self.x, self.y, self.ball_holder, self.goals, self.tick, self.winner, self.reason,
                    self.score, self.keys, self.scenario, self.unit_team, self.params, self._tackle_p,
                    self._formation, result.rewards, result.local_rewards, result.winner, self._rng, self._movers)


@kernel
def _validate_lanes(joint: np.ndarray, invalid: np.ndarray, holder: np.ndarray, winner: np.ndarray,
                    num_actions: int) -> None:
    """`Soccer._validate`: moves for everyone, shots and passes for the carrier only."""
    lanes, n = joint.shape
    for b in range(lanes):
        if winner[b] != NOT_OVER:
            continue
        for i in range(n):
            a = joint[b, i]
            top = num_actions if i == holder[b] else SHOOT
            if a < 0 or a >= top:
                joint[b, i] = NOOP
                invalid[b, i] = True


@kernel
def _step_lanes(joint: np.ndarray, x: np.ndarray, y: np.ndarray, ball_holder: np.ndarray, goals: np.ndarray,
                tick: np.ndarray, winner: np.ndarray, reason: np.ndarray, score: np.ndarray, keys: np.ndarray,
                scenario: np.ndarray, team: np.ndarray, params: np.ndarray, tackle_ps: np.ndarray,
                formation: np.ndarray, rewards: np.ndarray, local_rewards: np.ndarray, ended_winner: np.ndarray,
                rs: np.ndarray, movers: np.ndarray) -> None:
    """`Soccer._step` for every lane still playing, in place."""
    lanes, n = joint.shape
    players = n // 2
    for b in range(lanes):
        if winner[b] != NOT_OVER:
            continue
        s = scenario[b]
        width, height = params[s, _WIDTH], params[s, _HEIGHT]
        first, last = params[s, _FIRST], params[s, _LAST]
        rng_for_tick(rs, keys[b, 0], keys[b, 1], tick[b])
        holder = ball_holder[b]
        scorer = -1

        # The carrier's ball action, from the positions at the tick's start.
        action = joint[b, holder]
        if action == SHOOT:
            holder, scored = _shoot(x[b], y[b], team, holder, players, width, first, last,
                                    params[s, _SHOOT_RANGE], rs)
            if scored:
                scorer = holder
        elif action > SHOOT:
            holder = _pass(x[b], y[b], team, holder, action - PASS, players)

        # Movement, one mover at a time in the order of the generator's permutation.
        if scorer < 0:
            count = 0
            for i in range(n):
                if STAY < joint[b, i] < SHOOT:
                    movers[count] = i
                    count += 1
            if count > 1:
                philox_shuffle(rs, movers, np.int64(count))
            for k in range(count):
                i = movers[k]
                nx = x[b, i] + _DX[joint[b, i]]
                ny = y[b, i] + _DY[joint[b, i]]
                if 0 <= nx < width and 0 <= ny < height:
                    occupant = -1
                    for j in range(n):
                        if x[b, j] == nx and y[b, j] == ny:
                            occupant = j
                            break
                    if occupant < 0:
                        x[b, i] = nx
                        y[b, i] = ny
                    elif team[occupant] != team[i]:
                        if i == holder:
                            holder = occupant
                        elif occupant == holder:
                            if philox_random(rs) < tackle_ps[s]:
                                holder = i
                elif i == holder and first <= ny <= last and nx == (width if team[i] == 0 else -1):
                    scorer = i
                    break

        # Goal, end and kick-off.
        for i in range(n):
            local_rewards[b, i] = 0.0
        rewards[b, 0] = 0.0
        rewards[b, 1] = 0.0
        if scorer >= 0:
            scoring = team[scorer]
            goals[b, scoring] += 1
            rewards[b, scoring] = 1.0
            rewards[b, 1 - scoring] = -1.0
            for i in range(n):
                local_rewards[b, i] = 1.0 if team[i] == scoring else -1.0
        tick[b] += 1
        ends = False
        if scorer >= 0 and params[s, _END_ON_GOAL]:
            reason[b] = GOAL
            ends = True
        elif tick[b] >= params[s, _MAX_TICKS]:
            reason[b] = MAX_TICKS
            ends = True
        if ends:
            won = -1 if goals[b, 0] == goals[b, 1] else (0 if goals[b, 0] > goals[b, 1] else 1)
            winner[b] = won
            ended_winner[b] = won
            score[b, 0] = goals[b, 0]
            score[b, 1] = goals[b, 1]
        elif scorer >= 0:
            holder = _kickoff(x[b], y[b], team, formation[s], 1 - team[scorer], width, height,
                              params[s, _HALF], params[s, _JITTER], rs)
        ball_holder[b] = holder


@kernel
def _shoot(xs: np.ndarray, ys: np.ndarray, team: np.ndarray, shooter: int, players: int,
           width: int, first: int, last: int, shoot_range: int,
           rs: np.ndarray) -> tuple[int, bool]:
    """`rules._shoot`: (the new holder, whether it scored)."""
    side = team[shooter]
    x, y = xs[shooter], ys[shooter]
    distance = width - x if side == 0 else x + 1
    low = players if side == 0 else 0
    blocker, gap = -1, width
    for j in range(low, low + players):
        if ys[j] == y:
            ahead = xs[j] - x if side == 0 else x - xs[j]
            if 0 < ahead < gap:
                blocker, gap = j, ahead
    if blocker >= 0:
        return blocker, False
    if first <= y <= last and distance <= shoot_range:
        if philox_random(rs) < 1.0 - (distance - 1) / shoot_range:
            return shooter, True
    # The defender nearest the centre of the goal (doubled coordinates), ties to the lowest id.
    goal_x = 2 * width - 1 if side == 0 else -1
    goal_y = first + last
    keeper, best = -1, -1
    for j in range(low, low + players):
        d = (2 * xs[j] - goal_x) ** 2 + (2 * ys[j] - goal_y) ** 2
        if keeper < 0 or d < best:
            keeper, best = j, d
    return keeper, False


@kernel
def line_start(x0: int, y0: int, x1: int, y1: int) -> tuple[int, int, int, int, int]:
    """The walk of `rules.bresenham` from (x0, y0) to (x1, y1): (dx, sx, dy, sy, err) for `line_step`."""
    dx, sx = abs(x1 - x0), (1 if x0 < x1 else -1)
    dy, sy = -abs(y1 - y0), (1 if y0 < y1 else -1)
    return dx, sx, dy, sy, dx + dy


@kernel
def line_step(x: int, y: int, err: int, dx: int, sx: int, dy: int, sy: int) -> tuple[int, int, int]:
    """The next cell of a `line_start` walk, from (x, y) short of its end: (x, y, err)."""
    e2 = 2 * err
    if e2 >= dy:
        err += dy
        x += sx
    if e2 <= dx:
        err += dx
        y += sy
    return x, y, err


@kernel
def _pass(xs: np.ndarray, ys: np.ndarray, team: np.ndarray, passer: int, slot: int,
          players: int) -> int:
    """`rules._pass` to the `slot`-th other teammate: the first opponent on the Bresenham line
    between them (endpoints excluded) intercepts."""
    base = 0 if team[passer] == 0 else players
    receiver = base + slot if base + slot < passer else base + slot + 1
    low = players if team[passer] == 0 else 0
    x0, y0, x1, y1 = xs[passer], ys[passer], xs[receiver], ys[receiver]
    dx, sx, dy, sy, err = line_start(x0, y0, x1, y1)
    while True:
        x0, y0, err = line_step(x0, y0, err, dx, sx, dy, sy)
        if x0 == x1 and y0 == y1:
            return receiver
        for j in range(low, low + players):
            if xs[j] == x0 and ys[j] == y0:
                return j


@kernel
def _kickoff(xs: np.ndarray, ys: np.ndarray, team: np.ndarray, formation: np.ndarray, kicking: int,
             width: int, height: int, half: int, jitter: int, rs: np.ndarray) -> int:
    """`rules._kickoff`: formation cells moved by seeded jitter, in id order; returns the kicker."""
    units = formation.shape[0]
    for unit in range(units):
        fx, fy = formation[unit, 0], formation[unit, 1]
        if jitter:
            draw = philox_random(rs)
            low, high = (0, half - 1) if team[unit] == 0 else (width - half, width - 1)
            x_lo, x_hi = max(low, fx - jitter), min(high, fx + jitter)
            y_lo, y_hi = max(0, fy - jitter), min(height - 1, fy + jitter)
            count = 0
            for cx in range(x_lo, x_hi + 1):
                for cy in range(y_lo, y_hi + 1):
                    if _kickoff_cell_free(xs, ys, formation, unit, cx, cy):
                        count += 1
            pick = int(draw * count)
            for cx in range(x_lo, x_hi + 1):
                for cy in range(y_lo, y_hi + 1):
                    if _kickoff_cell_free(xs, ys, formation, unit, cx, cy):
                        if pick == 0:
                            fx, fy = cx, cy
                        pick -= 1
        xs[unit] = fx
        ys[unit] = fy
    kicker, best = -1, -1
    for u in range(units):
        if team[u] == kicking:
            d = (2 * xs[u] - (width - 1)) ** 2 + (2 * ys[u] - (height - 1)) ** 2
            if kicker < 0 or d < best:
                kicker, best = u, d
    return kicker


@kernel
def _kickoff_cell_free(xs: np.ndarray, ys: np.ndarray, formation: np.ndarray, unit: int, cx: int,
                       cy: int) -> bool:
    """Neither taken by an earlier unit's kick-off cell nor reserved as a later unit's formation cell."""
    for u in range(unit):
        if xs[u] == cx and ys[u] == cy:
            return False
    for u in range(unit + 1, formation.shape[0]):
        if formation[u, 0] == cx and formation[u, 1] == cy:
            return False
    return True
