"""A bot for the fault tests: plays HOLD until tick --from, then misbehaves as told.

    python misbehaving_bot.py MODE FROM_TICK
MODE: exit (exits with code 3), junk (prints a non-JSON line), hang (stops answering),
      silent_start (never answers the start message), flood (prints 10 MB without a newline).
"""

import json
import sys
import time

mode, from_tick = sys.argv[1], int(sys.argv[2])
for line in sys.stdin:
    message = json.loads(line)
    if message["type"] == "start":
        if mode == "silent_start":
            time.sleep(3600)
        print(json.dumps({"type": "ready"}), flush=True)
    elif message["type"] == "observation":
        if message["tick"] >= from_tick:
            if mode == "exit":
                print("about to exit", file=sys.stderr, flush=True)
                sys.exit(3)
            if mode == "junk":
                print("this is not json", flush=True)
                continue
            if mode == "hang":
                time.sleep(3600)
            if mode == "flood":
                sys.stdout.write("x" * 10_000_000)
                sys.stdout.flush()
                continue
        print(json.dumps({"actions": [0] * len(message["units"])}), flush=True)
    elif message["type"] == "end":
        break
