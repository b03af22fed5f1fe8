#!/usr/bin/env python3
"""The bot.py of every hostile bot folder: it runs its case's attack (case.py) once, when the
match starts, then plays HOLD for every unit.  An attack that gets out of the sandbox calls
`hostile.escaped`, which exits at once with ``ESCAPED: ...`` on stderr: the fault names it."""

import json
import sys

import case


def main() -> None:
    with open("params.json") as file:
        params = json.load(file)
    for line in sys.stdin:
        message = json.loads(line)
        if message["type"] == "start":
            case.attack(params)
            print(json.dumps({"type": "ready"}), flush=True)
        elif message["type"] == "observation":
            if hasattr(case, "every_tick"):
                case.every_tick(params)
            print(json.dumps({"actions": [0] * len(message["units"])}), flush=True)
        elif message["type"] == "end":
            return


if __name__ == "__main__":
    main()
