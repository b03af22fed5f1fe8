"""A JSON-lines bot that holds and writes, a line per observation, the `win_prob` it was given
(or `absent`) to the file named by its argument."""

import json
import sys


def main() -> None:
    with open(sys.argv[1], "w") as out:
        for line in sys.stdin:
            message = json.loads(line)
            if message["type"] == "start":
                print(json.dumps({"type": "ready"}), flush=True)
            elif message["type"] == "observation":
                out.write(f"{message.get('win_prob', 'absent')}\n")
                out.flush()
                print(json.dumps({"actions": [0] * len(message["units"])}), flush=True)
            elif message["type"] == "end":
                return


if __name__ == "__main__":
    main()
