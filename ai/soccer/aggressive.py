"""`aggressive` (soccer): every player chases the ball; the carrier dribbles straight at the goal
and shoots once in range.

Opponents run at the carrier and tackle it.  The carrier's teammates run with it too, but stop
next to it and keep the cell in front of it free: otherwise they box their own carrier in and the
match freezes.
"""

from __future__ import annotations

from typing import Any

from ai.registry import register_team
from ai.soccer.tactics import SHOOT, STAY, Pitch, dribble_at_goal
from ai.team import MatchInfo, Team


@register_team("aggressive", games=("soccer",))
class AggressiveTeam(Team):
    """All players chase the ball; the carrier dribbles straight at goal and shoots once in range."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.shoot_range = int(getattr(info.config, "shoot_range", 4))

    def act(self, observation: dict[str, Any]) -> list[int]:
        pitch = Pitch(observation, self.shoot_range)
        if pitch.done:
            return [STAY] * len(pitch.mine)
        ball = pitch.mine[pitch.carrier] if pitch.carrier >= 0 else pitch.foes[pitch.foe_carrier]
        actions = []
        for i, cell in enumerate(pitch.mine):
            if i == pitch.carrier:
                x, y = cell
                if pitch.in_mouth(y) and pitch.width - x <= pitch.shoot_range:
                    actions.append(SHOOT)
                else:
                    actions.append(dribble_at_goal(pitch, cell))
            elif pitch.carrier >= 0:
                # Run with the own carrier without boxing it in: stop two cells off it, and leave
                # the cell in front of it (its dribble) free.
                bx, by = ball
                front = (bx + 1, by)
                around = {(bx, by - 1), front, (bx, by + 1), (bx - 1, by)}
                occupied = set(pitch.mine_at) | set(pitch.foe_at)
                if cell == front:
                    side = (cell[0], cell[1] + (1 if 2 * cell[1] < pitch.height else -1))
                    actions.append(pitch.step_toward(cell, side, occupied | {ball}))
                elif cell in around:
                    actions.append(STAY)
                else:
                    actions.append(pitch.step_toward(cell, ball, occupied | around))
            else:
                # Toward the ball; into the opposing carrier's cell once adjacent (a tackle).
                blocked = [c for c in pitch.mine_at if c != ball]
                actions.append(pitch.step_toward(cell, ball, blocked))
        return pitch.real(actions)
