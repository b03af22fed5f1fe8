"""`defensive` (soccer): the player nearest the carrier presses it, the others keep a line between
the ball and their own goal; in possession it passes to the most advanced teammate with a free
lane, else it dribbles forward.

Details the description leaves open: the line stands halfway between the ball and the own goal
line, centred on the segment from the ball to the goal's centre; in possession the others form a
line two columns ahead of the ball (the receivers); a pass goes only to a teammate ahead of the
carrier; the carrier shoots when the shot is unblocked from at most `shoot_from` columns.
"""

from __future__ import annotations

from typing import Any

from ai.registry import register_team
from ai.soccer.tactics import SHOOT, STAY, Pitch, dribble_at_goal, manhattan
from ai.team import MatchInfo, Team


def line_slots(pitch: Pitch, column: int, centre: float, count: int) -> list[tuple[int, int]]:
    """`count` cells of one column, spread evenly (at most two rows apart) around row `centre`."""
    if count == 0:
        return []
    gap = max(1.0, min(2.0, (pitch.height - 1) / max(1, count - 1)))
    first = centre - gap * (count - 1) / 2
    first = min(max(first, 0.0), max(0.0, pitch.height - 1 - gap * (count - 1)))
    rows = [min(pitch.height - 1, max(0, round(first + k * gap))) for k in range(count)]
    return [(column, r) for r in rows]


@register_team("defensive", games=("soccer",))
class DefensiveTeam(Team):
    """The nearest player presses the carrier, the rest hold a line goal-side of the ball; passes forward."""

    def __init__(self, shoot_from: int = 2):
        self.shoot_from = int(shoot_from)
        """Columns from the goal line within which the carrier shoots (d <= shoot_from)."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.shoot_range = int(getattr(info.config, "shoot_range", 4))

    def act(self, observation: dict[str, Any]) -> list[int]:
        pitch = Pitch(observation, self.shoot_range)
        n = len(pitch.mine)
        if pitch.done:
            return [STAY] * n
        actions = [STAY] * n
        goal_centre = (pitch.g0 + pitch.g1) / 2
        if pitch.carrier >= 0:
            c = pitch.carrier
            cell = pitch.mine[c]
            bx, by = cell
            if pitch.width - bx <= self.shoot_from and pitch.shot_chance(cell) > 0:
                actions[c] = SHOOT
            else:
                ahead = [i for i in range(n) if i != c and pitch.mine[i][0] > bx and pitch.lane_free(cell, pitch.mine[i])]
                if ahead:
                    best = max(ahead, key=lambda i: (pitch.mine[i][0], -abs(pitch.mine[i][1] - goal_centre), -i))
                    actions[c] = pitch.pass_action(c, best)
                else:
                    actions[c] = dribble_at_goal(pitch, cell)
            # The others: a line two columns ahead of the ball, ready to receive.
            others = [i for i in range(n) if i != c]
            column = min(pitch.width - 1, bx + 2)
            self._hold_line(pitch, actions, others, line_slots(pitch, column, goal_centre, len(others)))
        else:
            ball = pitch.foes[pitch.foe_carrier]
            bx, by = ball
            presser = min(range(n), key=lambda i: (manhattan(pitch.mine[i], ball), i))
            blocked = [c for c in pitch.mine_at if c != ball]
            actions[presser] = pitch.step_toward(pitch.mine[presser], ball, blocked)
            others = [i for i in range(n) if i != presser]
            # The line: halfway between the ball and the own goal line, centred on the segment.
            column = max(0, bx // 2)
            t = (column + 1) / (bx + 1)
            centre = goal_centre + (by - goal_centre) * t
            self._hold_line(pitch, actions, others, line_slots(pitch, column, centre, len(others)))
        return pitch.real(actions)

    @staticmethod
    def _hold_line(pitch: Pitch, actions: list[int], players: list[int], slots: list[tuple[int, int]]) -> None:
        """Players walk to the line's slots, matched by row order so that they do not cross."""
        players = sorted(players, key=lambda i: (pitch.mine[i][1], i))
        blocked = set(pitch.mine_at) | set(pitch.foe_at)
        for i, slot in zip(players, slots):
            actions[i] = pitch.step_toward(pitch.mine[i], slot, blocked)
