#!/usr/bin/env python3
"""An example Arena bot speaking the JSON-lines protocol (docs/bot-protocol.md), standard library only.

RTS: every marine walks toward the nearest living enemy and holds (fires) once in range.
Soccer: every player walks toward the ball; the carrier walks toward the goal it attacks and
shoots when close.  Run it with:

    arena match --game rts --teams "bot(path=examples/bots/nearest)" random

or, unsandboxed for local development:

    arena match --game rts --teams "process(cmd='python examples/bots/nearest/bot.py')" random
"""

import json
import sys

RTS_STEPS = {(0, -1): 1, (1, -1): 2, (1, 0): 3, (1, 1): 4, (0, 1): 5, (-1, 1): 6, (-1, 0): 7, (-1, -1): 8}


def sign(v):
    return (v > 0) - (v < 0)


def rts_actions(start, obs):
    actions = []
    for unit in obs["units"]:
        if not obs["alive"][unit]:
            actions.append(0)
            continue
        enemies = [j for j, t in enumerate(obs["unit_team"]) if t != start["team"] and obs["alive"][j]]
        if not enemies:
            actions.append(0)
            continue
        dist2 = lambda j, here=unit: (obs["x"][j] - obs["x"][here]) ** 2 + (obs["y"][j] - obs["y"][here]) ** 2
        target = min(enemies, key=dist2)
        if dist2(target) <= obs["range2"][unit]:
            actions.append(0)
        else:
            step = (sign(obs["x"][target] - obs["x"][unit]), sign(obs["y"][target] - obs["y"][unit]))
            actions.append(RTS_STEPS[step])
    return actions


def soccer_actions(start, obs):
    attack_east = start["team"] == 0
    holder = obs["ball_holder"]
    actions = []
    for unit in obs["units"]:
        x, y = obs["x"][unit], obs["y"][unit]
        if unit == holder:
            goal_x = obs["width"] if attack_east else -1
            if abs(goal_x - x) <= 2 and obs["goal_rows"][0] <= y <= obs["goal_rows"][1]:
                actions.append(5)  # SHOOT
            elif not obs["goal_rows"][0] <= y <= obs["goal_rows"][1]:
                actions.append(3 if y < obs["goal_rows"][0] else 1)  # S or N toward the mouth
            else:
                actions.append(2 if attack_east else 4)  # E or W
        else:
            bx, by = obs["x"][holder], obs["y"][holder]
            if abs(bx - x) >= abs(by - y):
                actions.append(2 if bx > x else 4 if bx < x else 0)
            else:
                actions.append(3 if by > y else 1)
    return actions


def main():
    start = None
    for line in sys.stdin:
        message = json.loads(line)
        if message["type"] == "start":
            start = message
            print(json.dumps({"type": "ready"}), flush=True)
        elif message["type"] == "observation":
            play = rts_actions if start["game"] == "rts" else soccer_actions
            print(json.dumps({"tick": message["tick"], "actions": play(start, message)}), flush=True)
        elif message["type"] == "end":
            return


if __name__ == "__main__":
    main()
