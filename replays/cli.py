"""`arena replay info|dump|verify|salvage FILE`.

Errors are `ReplayError`s (an `ArenaError`): `arena.cli.main` prints them as one line and exits 2.
`verify` exits 1 when the replay diverges.
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from replays.reader import ReplayError


def add_commands(subparsers: Any) -> None:
    """Add ``arena replay ...`` to the `arena` command's subparsers."""
    p = subparsers.add_parser("replay", help="inspect, verify or salvage replay files",
                              description="Inspect, verify and salvage MCAP replay files (fork one with "
                                          "`arena match ... --from-replay FILE --at-tick T`).")
    actions = p.add_subparsers(dest="replay_command", required=True, metavar="ACTION")

    q = actions.add_parser("info", help="header, result, ticks, size, statistics and turning points of a replay")
    q.add_argument("file")
    q.add_argument("--json", action="store_true", help="print one JSON object")

    q = actions.add_parser("dump", help="the text board of one tick (default: the last)")
    q.add_argument("file")
    q.add_argument("--tick", type=int, default=None, help="the tick to show (default: the last)")
    q.add_argument("--json", action="store_true", help="print the tick's frame as JSON instead")

    q = actions.add_parser("verify", help="re-simulate from the header and actions; exit 1 on divergence")
    q.add_argument("file")
    q.add_argument("--json", action="store_true", help="print one JSON object")

    q = actions.add_parser("salvage", help="turn a partial (.mcap.part) file into a valid replay of its complete ticks")
    q.add_argument("file")
    q.add_argument("--output", help="where to write (default: X.mcap for X.mcap.part, else X.salvaged.mcap)")
    q.add_argument("--keep-partial", action="store_true", help="keep the .part file after salvaging it")
    q.add_argument("--json", action="store_true", help="print one JSON object")


def cmd_replay(args: argparse.Namespace) -> int:
    """Run the ``arena replay ACTION`` that `add_commands` parsed."""
    return {"info": cmd_info, "dump": cmd_dump, "verify": cmd_verify, "salvage": cmd_salvage}[args.replay_command](args)


def _size(n: int) -> str:
    for unit in ("bytes", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n} {unit}" if unit == "bytes" else f"{n:.1f} {unit}"
        n /= 1024  # type: ignore[assignment]
    return str(n)


def describe_result(result: dict[str, Any] | None, teams: list[str]) -> str:
    if not result:
        return "none (the match did not finish in this file)"
    winner, score = result.get("winner"), result.get("score")
    score_text = "-".join(str(s) for s in score) if isinstance(score, list) else str(score)
    if winner is None:
        head = "draw"
    else:
        name = teams[winner] if isinstance(winner, int) and 0 <= winner < len(teams) else "?"
        head = f"{name} (team {winner}) won"
    return f"{head} by {result.get('end_reason')} at tick {result.get('ticks')}, score {score_text}"


def cmd_info(args: argparse.Namespace) -> int:
    import replays

    with replays.open(args.file) as replay:
        info = replay.info()
        try:
            info["summary"] = replay.summary()
            summary_error = None
        except ReplayError as exc:
            info["summary"], summary_error = None, str(exc)
    if args.json:
        print(json.dumps(info, sort_keys=True))
        return 0
    teams = list(info["teams"] or [])
    rate = info["ticks_per_second"]
    pace = f"real time at {rate:g} ticks/s" if rate else "headless (10 ticks/s of game time)"
    per_tick = f", {info['bytes_per_tick']:g} bytes/tick" if info["bytes_per_tick"] else ""
    lines = [
        f"file      {info['path']} ({_size(info['size'])}{per_tick})",
        f"game      {info['game']} (rules {info['rules']}), scenario {info['scenario']}, seed {info['seed']}",
        f"teams     {' vs '.join(teams)}",
        f"recorded  {info['start_time']} by {info['software']}, {pace}",
        f"ticks     {info['first_tick']}..{info['last_tick']} ({info['frames']} frames)",
    ]
    if info["forked_from"]:
        fork = info["forked_from"]
        lines.append(f"forked    from {fork.get('replay')} at tick {fork.get('tick')}")
    lines.append(f"result    {describe_result(info['result'], teams)}")
    if info["salvaged"]:
        s = info["salvaged"]
        lines.append(f"salvaged  from {s.get('source')}: kept {s.get('ticks_kept')} ticks")
    lines += describe_summary(info["summary"], summary_error, info["win_prob"], teams)
    print("\n".join(lines))
    return 0


def _pct(value: Any) -> str:
    return "-" if value is None else f"{100 * value:.0f}%"


def describe_summary(summary: dict[str, Any] | None, error: str | None, initial_win_prob: float | None,
                     teams: list[str]) -> list[str]:
    """The lines `arena replay info` prints about a replay's win probability, turning points and
    statistics."""
    from replays.foxglove import event_text

    if summary is None:
        return [f"summary   unavailable: {error}"]
    points = summary.get("turning_points")
    if points is None:
        lines = ["win prob  none in this replay (written before arena-replay/3, or no model fits its scenario)"]
    else:
        start = f"{_pct(initial_win_prob)} for team 0 at the start; " if initial_win_prob is not None else ""
        lines = [f"win prob  {start}{len(points)} turning point{'s' if len(points) != 1 else ''}"
                 + (" (biggest swing first):" if points else " (no swing of 10 points within 10 ticks)")]
        for point in points:
            happened = "; ".join(f"t{e['tick']} " + event_text({k: v for k, v in e.items() if k != "tick"})
                                 for e in point["events"]) or "no kill or goal"
            lines.append(f"  tick {point['tick']:>5}  team 0 {_pct(point['before'])} -> {_pct(point['after'])} "
                         f"(from tick {point['from_tick']}): {happened}")
    stats = summary.get("stats")
    if stats:
        lines.append("summary")
        for team in stats["teams"]:
            name = teams[team["team"]] if team["team"] < len(teams) else "?"
            lines.append(f"  team {team['team']} {name}: " + _team_line(team))
        for unit in stats["units"]:
            lines.append(f"    unit {unit['unit']:>3} (team {unit['team']}): " + _unit_line(unit))
    return lines


def _team_line(team: dict[str, Any]) -> str:
    if "possession_pct" in team:
        possession = "-" if team["possession_pct"] is None else f"{team['possession_pct']:g}%"
        return (f"possession {possession}, {team['goals']} goals, {team['shots']} shots, {team['passes']} passes "
                f"completed, {team['tackles']} tackles ({team['tackles_won']} won), {team['interceptions']} "
                f"interceptions, {team['steals']} steals")
    return (f"{team['alive']}/{team['units']} alive, {team['kills']} kills, damage {team['damage_dealt']} dealt "
            f"{team['damage_taken']} taken, {team['shots']} shots, hit rate {_pct(team['hit_rate'])}")


def _unit_line(unit: dict[str, Any]) -> str:
    if "passes" in unit:
        return (f"{unit['goals']} goals, {unit['shots']} shots, {unit['passes']} passes, {unit['tackles']} tackles "
                f"({unit['tackles_won']} won), {unit['steals']} steals, {unit['interceptions']} interceptions")
    return (f"{unit['type']}, {'alive' if unit['alive'] else 'dead'}, damage {unit['damage_dealt']} dealt "
            f"{unit['damage_taken']} taken, {unit['kills']} kills, {unit['shots']} shots, "
            f"hit rate {_pct(unit['hit_rate'])}")


def cmd_dump(args: argparse.Namespace) -> int:
    import replays
    from replays.foxglove import event_text

    with replays.open(args.file) as replay:
        tick = replay.ticks if args.tick is None else args.tick
        if not replay.first_tick <= tick <= replay.ticks:
            raise ReplayError(f"{replay.path}: tick {tick} is not in this replay (it has ticks "
                              f"{replay.first_tick}..{replay.ticks})")
        frame = replay.frame_at(tick) if tick != replay.first_tick else None
        if args.json:
            data = frame if frame is not None else {"tick": tick, "state": replay.header["initial"]["state"],
                                                    "hash": replay.header["initial"]["hash"]}
            print(json.dumps(data, sort_keys=True))
            return 0
        state = replay.state_at(tick)
        board = replay.game.render_text(state)
        print(f"{replay.header['rules']} {replay.header['scenario']}: tick {tick} of "
              f"{replay.first_tick}..{replay.ticks} ({replay.path.name})")
        sys.stdout.write(board if board.endswith("\n") else board + "\n")
        if frame is not None and frame.get("events"):
            print("events:")
            for event in frame["events"]:
                print(f"  {event_text(event)}")
    return 0


def cmd_verify(args: argparse.Namespace) -> int:
    import replays

    report = replays.verify(args.file)
    if args.json:
        print(json.dumps(report.to_data(), sort_keys=True))
    else:
        print(report)
    return 0 if report.ok else 1


def cmd_salvage(args: argparse.Namespace) -> int:
    import replays

    report = replays.salvage(args.file, output=args.output, remove_partial=not args.keep_partial)
    if args.json:
        print(json.dumps(report, sort_keys=True))
        return 0
    how = ("the source was complete" if report["source_complete"]
           else f"the source was cut off after tick {report['last_tick']}")
    print(f"salvaged {report['source']} -> {report['output']}: kept {report['ticks_kept']} ticks "
          f"({report['first_tick']}..{report['last_tick']}); {how}"
          + ("; removed the partial file" if report["removed_partial"] else ""))
    return 0
