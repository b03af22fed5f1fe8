"""A JSON-lines bot that answers observation k with item START + k of the garbage corpus.

    python garbage_bot.py SEED START

Standard library only; it builds the corpus itself (garbage_corpus.py, beside it).
"""

import json
import sys

from garbage_corpus import item

seed, start = int(sys.argv[1]), int(sys.argv[2])
out = sys.stdout.buffer
for line in sys.stdin:
    message = json.loads(line)
    if message["type"] == "start":
        out.write(b'{"type": "ready"}\n')
    elif message["type"] == "observation":
        out.write(item(seed, start + message["tick"]).line + b"\n")
    elif message["type"] == "end":
        break
    out.flush()
