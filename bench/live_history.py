"""The cost of a live match's timeline history for late spectators (issue 20): per frame and per join.

    python bench/live_history.py [--rounds 5] [--reference CHECKOUT] [--json]

Plays one headless match per game (RTS 10 v 13 and soccer 4 v 4, `scripted` against `aggressive`,
seed 0), keeps the messages its match process would send (header and frames, parsed as the
server's reader thread parses them), then feeds them through `web_viewer.lobby.LiveMatch.receive`
with one spectator subscribed whose messages are taken as the socket shell takes them, timing each
frame (`frame_us_p50`, `frame_us_p99`: what the server's event loop spends per tick on a match).
At the match's end it times a late join: a subscribe and its messages taken (`join_us`, the best
of 20; the history encoded afresh each time, as for a joiner a tick after the last) and the size of its `history` message (`history_bytes`);
`long_match`, the same for a 100,000-tick match's history, at its bound (this code only).

`--reference CHECKOUT`: the same figures of another checkout of the project (the code before the
history, say), each round in a process of its own, the two interleaved with the order alternating;
the ratios are this code's over the reference's.  Prints the figures, or one JSON object with
`--json`.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CASES = (("rts", "10v13"), ("soccer", "4v4"))
TEAMS = ("scripted", "aggressive")
JOIN_REPEAT = 20
LONG_MATCH_TICKS = 100_000


def _percentile(values: list[float], share: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(len(ordered) * share))]


def worker(root: Path) -> dict[str, Any]:
    """This round's figures of the checkout at `root` (imported from it)."""
    sys.path.insert(0, str(root))
    from arena.match import MatchSetup, TickRecord, TimeBudget
    from arena.matches import new_match
    from web_viewer.hub import Channel, encode
    from web_viewer.lobby import LiveMatch

    class Keep:
        def __init__(self) -> None:
            self.texts: list[str] = []

        def start(self, header: dict[str, Any]) -> None:
            self.texts.append(encode({"type": "header", "header": header}))

        def take_tick(self, record: TickRecord) -> None:
            self.texts.append((b'{"type":"frame","frame":' + record.frame_json() + b"}").decode())

        def finish(self, result: dict[str, Any]) -> None:
            return None

    figures: dict[str, Any] = {}
    for game, scenario in CASES:
        keep = Keep()
        setup = MatchSetup(game=game, teams=TEAMS, scenario=scenario, seed=0, budget=TimeBudget(enforce=False))
        new_match(setup, [keep]).run()
        messages = [(json.loads(text), text) for text in keep.texts]
        live = LiveMatch("m1", game, scenario, list(TEAMS), 10_000, 20.0, Channel("m1"))
        spectator = live.channel.subscribe()
        frame_us = []
        for message, text in messages:
            start = time.perf_counter_ns()
            live.receive(message, text, 0.0)
            while spectator.take() is not None:
                pass
            if message["type"] == "frame":
                frame_us.append((time.perf_counter_ns() - start) / 1000.0)
        join_us = float("inf")
        sizes: dict[str, int] = {}
        for _ in range(JOIN_REPEAT):
            _forget_encoding(live.channel)
            start = time.perf_counter_ns()
            late = live.channel.subscribe()
            texts = []
            while (sent := late.take()) is not None:
                texts.append(sent)
            join_us = min(join_us, (time.perf_counter_ns() - start) / 1000.0)
            live.channel.unsubscribe(late)
            sizes.update((json.loads(text)["type"], len(text)) for text in texts)
        figures[f"{game}_{scenario}"] = {"frames": len(frame_us), "frame_us_p50": round(_percentile(frame_us, 0.5), 2),
                                         "frame_us_p99": round(_percentile(frame_us, 0.99), 2),
                                         "join_us": round(join_us, 1), "history_bytes": sizes.get("history", 0)}
    import web_viewer.hub as hub

    if hasattr(hub, "TimelineHistory"):
        figures["long_match"] = _long_match(hub)
    return figures


def _forget_encoding(channel: Any) -> None:
    """Drop the history's cached encoding: each timed join encodes it, as a join a tick after the
    last one does (the worst case)."""
    history = getattr(channel, "history", None)
    if history is not None:
        history._text = None


def _long_match(hub: Any) -> dict[str, Any]:
    """A late join to a match of `LONG_MATCH_TICKS` ticks (a client may ask for up to a million): its
    history at its bound, as the soccer's points and goals would fill it."""
    channel = hub.Channel("m1")
    channel.publish_header({"game": "soccer"})
    channel.history = history = hub.TimelineHistory(["goal"])
    for tick in range(LONG_MATCH_TICKS):
        history.add(tick, round(0.5 + 0.4 * ((tick % 997) / 997 - 0.5), 4), [tick // 5000, tick // 7000],
                    [{"type": "goal", "team": 0}] if tick % 5000 == 0 else [])
    join_us = float("inf")
    size = 0
    for _ in range(JOIN_REPEAT):
        _forget_encoding(channel)
        start = time.perf_counter_ns()
        late = channel.subscribe()
        while (sent := late.take()) is not None:
            size = max(size, len(sent))
        join_us = min(join_us, (time.perf_counter_ns() - start) / 1000.0)
        channel.unsubscribe(late)
    return {"ticks": LONG_MATCH_TICKS, "points": len(history.ticks), "join_us": round(join_us, 1), "history_bytes": size}


def _round(root: Path) -> dict[str, Any]:
    out = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--role", "worker", "--root", str(root)],
                         check=True, capture_output=True, text=True, cwd=root)
    figures: dict[str, Any] = json.loads(out.stdout)
    return figures


def _median_figures(rounds: list[dict[str, Any]]) -> dict[str, Any]:
    """Each case's figures, the median over the rounds (frames and bytes do not vary)."""
    return {case: {key: round(statistics.median(r[case][key] for r in rounds), 2) for key in rounds[0][case]}
            for case in rounds[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5, help="rounds, each in a process of its own (default 5)")
    parser.add_argument("--reference", type=Path, help="another checkout to measure beside this one")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--role", choices=["bench", "worker"], default="bench", help=argparse.SUPPRESS)
    parser.add_argument("--root", type=Path, default=ROOT, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "worker":
        print(json.dumps(worker(args.root)))
        return
    if args.reference is not None and not (args.reference / "web_viewer" / "lobby.py").is_file():
        parser.error(f"--reference {args.reference}: not a checkout of this project (no web_viewer/lobby.py)")
    this: list[dict[str, Any]] = []
    reference: list[dict[str, Any]] = []
    for k in range(args.rounds):
        order = [(ROOT, this), (args.reference, reference)] if args.reference else [(ROOT, this)]
        for root, kept in order if k % 2 == 0 else order[::-1]:
            kept.append(_round(root))
    figures: dict[str, Any] = {"rounds": args.rounds, "this": _median_figures(this)}
    if reference:
        figures["reference"] = _median_figures(reference)
        figures["ratios"] = {case: {key: round(figures["this"][case][key] / max(figures["reference"][case][key], 1e-9), 2)
                                    for key in ("frame_us_p50", "frame_us_p99", "join_us")} for case in figures["reference"]}
    if args.json:
        print(json.dumps(figures))
        return
    for case, mine in figures["this"].items():
        if case == "long_match":
            print(f"a late join to a {mine['ticks']:.0f}-tick match: {mine['points']:.0f} points, {mine['join_us']:.1f} us,"
                  f" history {mine['history_bytes']:.0f} bytes")
            continue
        line = (f"{case:12} {mine['frames']:5.0f} frames: receive p50 {mine['frame_us_p50']:6.2f} p99 {mine['frame_us_p99']:6.2f} us;"
                f" late join {mine['join_us']:7.1f} us, history {mine['history_bytes']:6.0f} bytes")
        if reference:
            ref, ratio = figures["reference"][case], figures["ratios"][case]
            line += (f"  | reference p50 {ref['frame_us_p50']:6.2f} p99 {ref['frame_us_p99']:6.2f} us, join {ref['join_us']:7.1f} us"
                     f"  | ratios {ratio['frame_us_p50']} / {ratio['frame_us_p99']} / {ratio['join_us']}")
        print(line)


if __name__ == "__main__":
    main()
