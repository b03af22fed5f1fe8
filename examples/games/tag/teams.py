"""`dash`, a tiny scripted tag team: run for the far edge by the safest step.

Each living player scores its legal steps by danger first (in the other team's home half, the
opponents within two cells, who could tag it after their next step), then by progress (forward,
sideways, waiting, back), and takes the best.  A player at home with an intruder next to it
waits, which keeps the intruder tagged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.registry import register_team
from ai.team import MatchInfo, Team

from .rules import EAST, NORTH, SOUTH, STAY, STEPS, WEST


@register_team("dash", games=("tag",))
class DashTeam(Team):
    """Run for the far edge by the safest step."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.side = info.team
        forward, back = (EAST, WEST) if info.team == 0 else (WEST, EAST)
        self.progress = {forward: 0, NORTH: 1, SOUTH: 1, STAY: 2, back: 3}

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        xs, ys, alive, teams = observation["x"], observation["y"], observation["alive"], observation["unit_team"]
        width, half = int(observation["width"]), int(observation["half_width"])
        opponents = [(int(xs[o]), int(ys[o])) for o in range(len(xs)) if teams[o] != self.side and alive[o]]

        def across(x: int) -> bool:
            return x >= width - half if self.side == 0 else x < half

        def danger(x: int, y: int) -> int:
            return sum(1 for ox, oy in opponents if across(ox) and abs(ox - x) + abs(oy - y) <= 2) if across(x) else 0

        actions = []
        for row, unit in enumerate(observation["units"].tolist()):
            legal = observation["mask"][row]
            x, y = int(xs[unit]), int(ys[unit])
            if not across(x) and any(abs(ox - x) + abs(oy - y) == 1 for ox, oy in opponents if not across(ox)):
                actions.append(STAY)
                continue
            options = [a for a in self.progress if legal[a]]
            actions.append(min(options, key=lambda a: (danger(x + STEPS[a][0], y + STEPS[a][1]), self.progress[a])))
        return np.array(actions, dtype=np.int64)
