"""`scripted` (soccer): the strongest hand-written tactic we have; the bar the learners must beat.

In the canonical frame of `ai.soccer.tactics` (attacking east).  A tick's plan, recomputed from
the observation alone (stateless, deterministic):

In possession
  * The carrier scores when it can: a shot from the last column of the mouth cannot miss and
    cannot be blocked; a pass to a teammate standing there, who steps over the line on the same
    tick, scores too.  Passes are resolved from the positions at the tick's start, so a pass with
    no opponent on its Bresenham line cannot be intercepted: the carrier compares, by expected
    value, safe passes, dribbles (tackle and steal risks from the opponents next to it) and
    shots (the scoring probability from its cell).
  * Strikers wait in the mouth on the opponents' last column; supports spread out into cells
    with an open lane from the ball, away from opponents and from each other; in large teams a
    back stays behind the ball.
  * A pass receiver moves on the same tick: over the goal line from the mouth, else one sure
    step (into a cell no opponent can reach this tick) if that improves the ball's worth.

Out of possession, jobs in priority order, each to the free player nearest it:
  * a presser goes next to the carrier and tackles; from two cells away it steps into the
    carrier's likely next cell instead (the carrier then runs into it, or it tackles there);
  * a blocker takes the carrier's row on the goal side (it blocks the dribble and the shot);
  * a keeper holds the mouth row nearest the carrier's;
  * the others stand on the passing lanes to the most dangerous receivers (for a receiver about
    to score, on the lane's last cell before it).

The main weights are constructor arguments, so variants play as e.g. ``scripted(goal=30)``.
"""

from __future__ import annotations

from typing import Any

from ai.registry import register_team
from ai.soccer.tactics import EAST, LANES, MOVES, SHOOT, STAY, Pitch, lane_offsets, manhattan
from ai.team import MatchInfo, Team

_DIAMOND3 = tuple((dx, dy, abs(dx) + abs(dy)) for dx in range(-3, 4) for dy in range(-3, 4) if abs(dx) + abs(dy) <= 3)
"""Offsets within three steps, with their distance."""
_RING2 = tuple(o for o in _DIAMOND3 if o[2] <= 2)


@register_team("scripted", games=("soccer",))
class ScriptedTeam(Team):
    """Safe passes into open space, strikers in the mouth, sure shots; presses, blocks goal-side, marks lanes."""

    def __init__(self, goal: float = 20.0, lost: float = -20.0, lost_slope: float = 0.5, stay_cost: float = 1.0,
                 strikers: int = 0, backs: int = -1, deny: int = 2, run_on: bool = True, reach: int = 3):
        self.goal = float(goal)
        """The value of a goal, on the scale of `_ball_value` (minus one per step to a scoring cell)."""
        self.lost = float(lost)
        """The value of losing the ball on the opponents' last column ..."""
        self.lost_slope = float(lost_slope)
        """... and how much worse per column nearer the own goal."""
        self.stay_cost = float(stay_cost)
        """What holding the ball without moving costs (time is goals)."""
        self.strikers = int(strikers)
        """Strikers waiting in the mouth while in possession; 0: one in small teams, two from 5 players."""
        self.backs = int(backs)
        """Players held back while in possession; -1: none in small teams, one from 5 players."""
        self.reach = _DIAMOND3 if int(reach) >= 3 else tuple(o for o in _DIAMOND3 if o[2] <= int(reach))
        """The cells a support considers as its next target: offsets up to `reach` steps away."""
        self.run_on = bool(run_on)
        """A pass receiver dribbles on the same tick when it is safe."""
        self.deny = int(deny)
        """Receivers this many steps or fewer from scoring are marked on the lane's last cell."""
        self.one: dict[tuple[int, int], int] = {}
        self.two: dict[tuple[int, int], int] = {}
        """Scratch of the current tick: opponents at distance 1 / 2 of each cell (`_pressure_map`)."""
        self.outlets: list[tuple[int, int, int, bool]] = []
        """Scratch: the unpressed teammates (index, x, y, in the mouth on the last column), mouth first."""
        self.received: dict[int, tuple[int, float]] = {}
        """Scratch: `_receive`'s answer per teammate."""
        self.options: dict[int, float] = {}
        """The last `plan`'s carrier options: canonical action -> expected value (read by the tactic features)."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        config = info.config
        self.shoot_range = int(getattr(config, "shoot_range", 4))
        self.tackle_p = float(getattr(config, "tackle_p", 0.5))

    def configure(self, shoot_range: int, tackle_p: float) -> ScriptedTeam:
        """Set the rules `reset` reads from a match's config (for planning outside a match)."""
        self.shoot_range = int(shoot_range)
        self.tackle_p = float(tackle_p)
        return self

    def act(self, observation: dict[str, Any]) -> list[int]:
        pitch = Pitch(observation, self.shoot_range)
        return pitch.real(self.plan(pitch))

    def plan(self, pitch: Pitch) -> list[int]:
        """The tick's canonical actions of every own unit; the carrier's weighed options in `options`."""
        self.options = {}
        if pitch.done:
            return [STAY] * len(pitch.mine)
        if pitch.carrier >= 0:
            return self._attack(pitch)
        return self._defend(pitch)

    # -- helpers ---------------------------------------------------------------------------------
    @staticmethod
    def _pressure_map(pitch: Pitch) -> tuple[dict, dict]:
        """Per cell: how many opponents stand at distance exactly 1, and exactly 2."""
        one: dict[tuple[int, int], int] = {}
        two: dict[tuple[int, int], int] = {}
        for fx, fy in pitch.foes:
            for q in ((fx, fy - 1), (fx + 1, fy), (fx, fy + 1), (fx - 1, fy)):
                one[q] = one.get(q, 0) + 1
            for q in ((fx, fy - 2), (fx + 2, fy), (fx, fy + 2), (fx - 2, fy),
                      (fx + 1, fy - 1), (fx + 1, fy + 1), (fx - 1, fy + 1), (fx - 1, fy - 1)):
                two[q] = two.get(q, 0) + 1
        return one, two

    def _ball_value(self, pitch: Pitch, cell: tuple[int, int], holder: int) -> float:
        """How good it is to hold the ball at `cell` (by own unit `holder`) at the next tick's start."""
        one = self.one
        x, y = cell
        value = -1.0 * pitch.to_score(cell) - 4.0 * one.get(cell, 0) - 1.0 * self.two.get(cell, 0)
        # Walls: a carrier on the edge has fewer ways out.
        if x == 0 or x == pitch.width - 1:
            value -= 0.5
        if y == 0 or y == pitch.height - 1:
            value -= 0.7
        # Outlets: safe passes on from there (unpressed teammates, those in the mouth first); a
        # lane to a striker in the mouth is a goal next tick.
        outlets = 0
        finish = False
        foe_at = pitch.foe_at
        for r, rx, ry, scoring in self.outlets:
            if outlets >= 2 and (finish or not scoring):
                break
            if r == holder or (rx == x and ry == y):
                continue
            offsets = LANES.get((rx - x, ry - y))
            if offsets is None:
                offsets = lane_offsets(rx - x, ry - y)
            for ox, oy in offsets:
                if (x + ox, y + oy) in foe_at:
                    break
            else:
                outlets += 1
                finish = finish or scoring
        value += 1.0 * min(outlets, 2)
        if finish:
            value += 6.0
        return value

    def _lost_value(self, pitch: Pitch, cell: tuple[int, int]) -> float:
        return self.lost - self.lost_slope * (pitch.width - 1 - cell[0])

    # -- in possession ---------------------------------------------------------------------------
    def _attack(self, pitch: Pitch) -> list[int]:
        n = len(pitch.mine)
        c = pitch.carrier
        ball = pitch.mine[c]
        actions = [STAY] * n
        tp = self.tackle_p
        W = pitch.width
        self.one, self.two = self._pressure_map(pitch)
        outlets = [(r, rx, ry, rx == W - 1 and pitch.in_mouth(ry)) for r, (rx, ry) in enumerate(pitch.mine)
                   if not self.one.get((rx, ry))]
        self.outlets = sorted(outlets, key=lambda o: (not o[3], o[0]))
        self.received: dict[int, tuple[int, float]] = {}
        receiver = -1

        if ball[0] == W - 1 and pitch.in_mouth(ball[1]):
            actions[c] = SHOOT  # from the last column of the mouth a shot cannot miss
            self.options[SHOOT] = self.goal
        else:
            one = self.one.get(ball, 0)
            # Stay: every adjacent opponent tackles.
            keep = (1 - tp) ** one
            best_value = keep * (self._ball_value(pitch, ball, c) - self.stay_cost) + (1 - keep) * self._lost_value(pitch, ball)
            best_action = STAY
            options = self.options
            options[STAY] = best_value
            # Shoot.
            p = pitch.shot_chance(ball)
            if p > 0:
                value = p * self.goal + (1 - p) * self._lost_value(pitch, ball)
                options[SHOOT] = value
                if value > best_value:
                    best_value, best_action = value, SHOOT
            # Dribble: a tackle from the cell left behind only lands if the tackler moves first; an
            # opponent next to the new cell may step into it first (a steal).
            for a in MOVES:
                q = pitch.step_cell(ball, a)
                if not pitch.inside(*q) or q in pitch.mine_at or q in pitch.foe_at:
                    continue
                keep = (1 - tp / 2) ** one * 0.75 ** self.one.get(q, 0)
                value = keep * self._ball_value(pitch, q, c) + (1 - keep) * self._lost_value(pitch, ball)
                options[a] = value
                if value > best_value:
                    best_value, best_action = value, a
            # Pass: never intercepted on a free lane; the receiver risks a tackle only from an
            # opponent who happens to step into it.
            for r in range(n):
                if r == c:
                    continue
                cell = pitch.mine[r]
                if not pitch.lane_free(ball, cell):
                    continue
                keep = (1 - tp / 4) ** self.one.get(cell, 0)
                if cell[0] == W - 1 and pitch.in_mouth(cell[1]):
                    value = keep * self.goal + (1 - keep) * self._lost_value(pitch, cell)
                else:
                    value = keep * self._receive(pitch, r)[1] + (1 - keep) * self._lost_value(pitch, cell)
                value -= 0.01 * r  # deterministic tie-break
                options[pitch.pass_action(c, r)] = value
                if value > best_value:
                    best_value, best_action, receiver = value, pitch.pass_action(c, r), r
            actions[c] = best_action
            if receiver >= 0:
                actions[receiver] = self._receive(pitch, receiver)[0]

        others = [i for i in range(n) if i != c and i != receiver]
        self._support(pitch, actions, others, pitch.mine[receiver] if receiver >= 0 else ball)
        return actions

    def _receive(self, pitch: Pitch, r: int) -> tuple[int, float]:
        """What the receiver of a pass does on the same tick, and the worth of the ball after it.

        Over the line from the last column of the mouth; else (`run_on`) into the best cell that
        no opponent can enter this tick (a sure step), or stay.
        """
        known = self.received.get(r)
        if known is not None:
            return known
        cell = pitch.mine[r]
        if cell[0] == pitch.width - 1 and pitch.in_mouth(cell[1]):
            best_a, best = EAST, self.goal
        else:
            best, best_a = self._ball_value(pitch, cell, r) - (self.stay_cost if self.run_on else 0.0), STAY
            for a in MOVES if self.run_on else ():
                q = pitch.step_cell(cell, a)
                if not pitch.inside(*q) or q in pitch.mine_at or q in pitch.foe_at or self.one.get(q, 0):
                    continue
                value = self._ball_value(pitch, q, r)
                if value > best:
                    best, best_a = value, a
        self.received[r] = best_a, best
        return best_a, best

    def _support(self, pitch: Pitch, actions: list[int], others: list[int], ball: tuple[int, int]) -> None:
        """Strikers to the mouth of the last column, supports into open cells, a back behind."""
        n = len(pitch.mine)
        W = pitch.width
        strikers_wanted = self.strikers or (1 if n <= 4 else 2)
        backs_wanted = self.backs if self.backs >= 0 else (0 if n <= 4 else 1)
        order = sorted(others, key=lambda i: (pitch.to_score(pitch.mine[i]), i))
        strikers = order[:strikers_wanted]
        rest = order[strikers_wanted:]
        backs = sorted(rest, key=lambda i: (pitch.mine[i][0], i))[:backs_wanted] if backs_wanted else []
        supports = [i for i in rest if i not in backs]
        foe_at, mine_at = pitch.foe_at, pitch.mine_at
        occupied = set(mine_at) | set(foe_at)
        one, two = self.one, self.two
        crowd: dict[tuple[int, int], float] = {}
        """Per cell: the spacing penalty of the targets taken so far."""

        def claim(t: tuple[int, int]) -> None:
            tx, ty = t
            for dx, dy, d in _RING2:
                q = (tx + dx, ty + dy)
                crowd[q] = crowd.get(q, 0.0) + (5.0 if d <= 1 else 2.5)

        def go(i: int, target: tuple[int, int]) -> None:
            cell = pitch.mine[i]
            claim(target)
            if cell == target:
                actions[i] = STAY
                return
            a = pitch.step_toward(cell, target, occupied)
            if a == STAY:
                a = pitch.path_step(cell, [target], occupied - {target})
            actions[i] = a

        base: dict[tuple[int, int], float] = {}
        bx, by = ball
        last = W - 2

        def base_value(q: tuple[int, int]) -> float:
            """The part of a cell's worth that does not depend on who goes there."""
            v = base.get(q)
            if v is None:
                v = 0.5 * min(q[0], last) - 5.0 * one.get(q, 0) - 1.5 * two.get(q, 0)
                if q == ball:
                    v += 4.0
                else:
                    offsets = LANES.get((q[0] - bx, q[1] - by))
                    if offsets is None:
                        offsets = lane_offsets(q[0] - bx, q[1] - by)
                    for ox, oy in offsets:
                        if (bx + ox, by + oy) in foe_at:
                            break
                    else:
                        v += 4.0
                base[q] = v
            return v

        claim(ball)
        # Strikers: the mouth cells of the last column, open ones with a lane from the ball first.
        for i in strikers:
            cell = pitch.mine[i]
            best, target = -1e9, cell
            for r in range(pitch.g0, pitch.g1 + 1):
                q = (W - 1, r)
                if q in foe_at:
                    continue
                value = 5.0 * pitch.lane_free(ball, q) - 3.0 * one.get(q, 0) - 0.5 * manhattan(cell, q)
                value -= 0.8 * crowd.get(q, 0.0)
                if value > best:
                    best, target = value, q
            go(i, target)
        for i in backs:
            go(i, (max(0, min(bx - 4, W // 3)), (pitch.g0 + pitch.g1) // 2))
        # Supports: the best open cell within three steps.
        H = pitch.height
        for i in supports:
            cell = pitch.mine[i]
            cx, cy = cell
            best, target = -1e9, cell
            for dx, dy, d in self.reach:
                x, y = cx + dx, cy + dy
                if not (0 <= x < W and 0 <= y < H):
                    continue
                q = (x, y)
                if d and q in occupied:
                    continue
                v = base.get(q)
                if v is None:
                    v = base_value(q)
                value = v - 0.7 * d - crowd.get(q, 0.0)
                if value > best:
                    best, target = value, q
            go(i, target)

    # -- out of possession -----------------------------------------------------------------------
    def _defend(self, pitch: Pitch) -> list[int]:
        """Jobs in priority order, each taken by the free player nearest its cells."""
        n = len(pitch.mine)
        actions = [STAY] * n
        ball = pitch.foes[pitch.foe_carrier]
        bx, by = ball
        occupied = set(pitch.mine_at) | set(pitch.foe_at)
        free = list(range(n))

        def take(cells: list[tuple[int, int]]) -> int:
            i = min(free, key=lambda i: (min(manhattan(pitch.mine[i], q) for q in cells), pitch.mine[i][0], i))
            free.remove(i)
            return i

        def go(i: int, cells: list[tuple[int, int]], tackle: bool = True) -> None:
            cell = pitch.mine[i]
            if tackle and manhattan(cell, ball) == 1:
                actions[i] = pitch.step_toward(cell, ball)  # into the carrier: a tackle
                return
            if cell in cells:
                actions[i] = STAY
                return
            target = min(cells, key=lambda q: (manhattan(cell, q), q))
            a = pitch.step_toward(cell, target, occupied)
            if a == STAY:
                a = pitch.path_step(cell, cells, occupied - set(cells))
            actions[i] = a

        around = [q for q in ((bx - 1, by), (bx, by - 1), (bx, by + 1), (bx + 1, by))
                  if pitch.inside(*q) and q not in pitch.foe_at]
        # Where the carrier most likely dribbles: the free neighbour nearest the own goal.
        centre2 = pitch.g0 + pitch.g1
        ahead = [q for q in around if q not in pitch.mine_at]
        predicted = min(ahead, key=lambda q: (pitch.to_concede(q), abs(2 * q[1] - centre2), q)) if ahead else None
        # 1. The presser: next to the carrier, then tackling; from two cells away it steps into the
        #    carrier's likely next cell (the carrier then runs into it, or it tackles on arrival).
        if around:
            if predicted is not None:
                i = min(free, key=lambda i: (min(manhattan(pitch.mine[i], q) for q in around),
                                             manhattan(pitch.mine[i], predicted), pitch.mine[i][0], i))
                free.remove(i)
            else:
                i = take(around)
            cell = pitch.mine[i]
            if predicted is not None and manhattan(cell, ball) == 2 and manhattan(cell, predicted) == 1:
                actions[i] = pitch.step_toward(cell, predicted)
            else:
                go(i, around)
        else:
            go(take([ball]), [ball])
        # 2. The goal-side blocker: on the carrier's row between it and the goal (it blocks the
        #    shot and the dribble), nearest the carrier first.
        if free:
            row = [(x, by) for x in range(bx - 1, -1, -1) if (x, by) not in pitch.foe_at]
            row = row[:1] + [q for q in row[1:] if q in pitch.mine_at] if row else row
            if row:
                i = take(row)
                cell = pitch.mine[i]
                if cell[1] == by and cell[0] < bx:
                    # Already on the row: close in along it, tackle once adjacent.
                    go(i, [(bx - 1, by)])
                else:
                    go(i, row)
        # 3. The keeper, on the mouth row nearest the carrier's.
        if free:
            keeper = min(free, key=lambda i: (pitch.to_concede(pitch.mine[i]), i))
            free.remove(keeper)
            go(keeper, [(0, pitch.mouth_row(by))])
        # 4. Markers: the most dangerous receivers, goal-side of them or on the lane to them.
        receivers = sorted((j for j in range(len(pitch.foes)) if j != pitch.foe_carrier),
                           key=lambda j: (pitch.to_concede(pitch.foes[j]), j))
        for j in receivers:
            if not free:
                break
            rx, ry = pitch.foes[j]
            line = [(bx + ox, by + oy) for ox, oy in lane_offsets(rx - bx, ry - by)]
            cells = [q for q in line if q not in pitch.foe_at]
            if pitch.to_concede((rx, ry)) <= self.deny and cells:
                # A receiver about to score: the lane's last cell before it (passes from farther
                # away mostly come in through it).
                cells = cells[-1:]
            elif rx < bx and rx > 0 and (rx - 1, ry) not in pitch.foe_at:
                cells.append((rx - 1, ry))
            if not cells:
                continue
            go(take(cells), cells, tackle=False)
        for i in free:
            go(i, around or [ball])
        return actions
