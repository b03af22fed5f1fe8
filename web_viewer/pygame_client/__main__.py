"""``python -m web_viewer.pygame_client REPLAY.mcap``: watch a replay file in the pygame window, with
its win-probability bar and, at the end, its summary.  (``arena play`` plays and watches live matches.)"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from arena.games.base import ArenaError
from web_viewer.pygame_client.app import play_replay


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m web_viewer.pygame_client",
                                     description="watch an Arena replay file in a pygame window")
    parser.add_argument("replay", help="a replay file (.mcap)")
    parser.add_argument("--speed", type=float, default=1.0, help="playback speed, times the match's rate (default 1)")
    parser.add_argument("--size", default="1280x800", help="window size WIDTHxHEIGHT (default 1280x800)")
    args = parser.parse_args(argv)
    try:
        result, error = play_replay(args.replay, speed=args.speed, size=args.size)
    except ArenaError as exc:  # a missing or damaged file, a bad --speed or --size
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
