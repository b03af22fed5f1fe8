"""The `arena` command line.  A user's mistake is one clear line on stderr and exit status 2."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any, Callable, Sequence

from arena.games.base import ArenaError

COMMANDS: dict[str, Callable[[argparse.Namespace], int]] = {}


def command(name: str) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    def decorate(fn: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        COMMANDS[name] = fn
        return fn

    return decorate


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="arena", description="Arena: a tick-based game server for multi-agent AI.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sub.add_parser("games", help="list the games and their rules versions")
    p = sub.add_parser("scenarios", help="list the scenarios of each game")
    p.add_argument("--game", help="only this game")
    p.add_argument("--describe", action="store_true", help="also print every config field with its docstring")
    p = sub.add_parser("teams", help="list the registered teams")
    p.add_argument("--game", help="only teams of this game")

    p = sub.add_parser("match", help="play one match and print its result")
    add_match_arguments(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--ticks-per-second", type=float, default=None, help="play in real time at this rate (default: headless)")
    add_replay_arguments(p)
    p.add_argument("--from-replay", metavar="FILE", help="start from a state of this replay instead of the scenario's start")
    p.add_argument("--at-tick", type=int, default=None, help="with --from-replay: the tick to fork from (default: the last)")

    p = sub.add_parser("serve", help="serve live matches and replays to the browser")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback only)")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--replay-dir", default="runs/replays", help="where replays are written and read")
    p.add_argument("--no-replay", action="store_true", help="do not write replays of the server's matches")
    p.add_argument("--demo", action="store_true", help="play demo matches back to back")
    p.add_argument("--max-matches", type=int, default=8, help="live matches at once (default 8)")

    import replays.cli

    replays.cli.add_commands(sub)
    return parser


def add_replay_arguments(p: argparse.ArgumentParser) -> None:
    """--replay-dir and --no-replay, for every command that plays matches."""
    p.add_argument("--replay-dir", default="runs/replays", help="where replays are written (default runs/replays)")
    p.add_argument("--no-replay", action="store_true", help="do not write a replay")


def add_match_arguments(p: argparse.ArgumentParser) -> None:
    """The arguments that define a match, shared by every command that plays one."""
    p.add_argument("--game", required=True, help="rts or soccer (or an exact rules id such as rts_v1)")
    p.add_argument("--scenario", help="a scenario name or the path of a scenario TOML file")
    p.add_argument("--teams", nargs=2, required=True, metavar=("TEAM0", "TEAM1"), help="two team spec strings")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--max-ticks", type=int, help="override the scenario's max_ticks")
    p.add_argument("--tick-ms", type=float, default=100.0, help="per-team time budget per tick (default 100)")
    p.add_argument("--bank-s", type=float, default=10.0, help="per-team overage bank per match (default 10)")
    p.add_argument("--max-faults", type=int, default=3, help="faults before the team forfeits (default 3)")


def match_setup_from_args(args: argparse.Namespace) -> Any:
    from arena.match import MatchSetup, TimeBudget

    overrides = {"max_ticks": args.max_ticks} if args.max_ticks is not None else {}
    budget = TimeBudget(tick_ms=args.tick_ms, bank_s=args.bank_s, max_faults=args.max_faults)
    return MatchSetup(
        game=args.game,
        teams=(args.teams[0], args.teams[1]),
        scenario=args.scenario,
        seed=args.seed,
        overrides=overrides,
        budget=budget,
        ticks_per_second=getattr(args, "ticks_per_second", None),
    )


@command("games")
def cmd_games(args: argparse.Namespace) -> int:
    from arena.games import list_games

    for game in list_games():
        print(f"{game.name:8s} {game.rules_id:12s} {', '.join(game.scenarios())}")
    return 0


@command("scenarios")
def cmd_scenarios(args: argparse.Namespace) -> int:
    from arena.games import get_game, list_games
    from arena.games.config import describe_config

    games = [get_game(args.game)] if args.game else list_games()
    for game in games:
        for name, data in game.scenarios().items():
            print(f"{game.name:8s} {name:14s} {data.get('description', '')}")
        if args.describe:
            print(f"\n{game.rules_id} config fields:")
            print(describe_config(game.config_type, "  "))
    return 0


@command("teams")
def cmd_teams(args: argparse.Namespace) -> int:
    from ai.registry import list_teams

    if args.game:
        from arena.games import get_game

        get_game(args.game)
    for entry in list_teams(args.game and _family(args.game)):
        params = ", ".join(entry.parameters())
        print(f"{entry.name:14s} {entry.game:7s} {('(' + params + ')') if params else '':24s} {entry.doc}")
    return 0


def _family(game: str) -> str:
    from arena.games import get_game

    return get_game(game).name


@command("match")
def cmd_match(args: argparse.Namespace) -> int:
    from arena.match import Match

    setup = match_setup_from_args(args)
    if args.from_replay:
        import replays

        with replays.open(args.from_replay) as replay:
            header = replay.header
            if args.game not in (header["game"], header["rules"]):
                raise ArenaError(f"--from-replay: {args.from_replay} is a {header['rules']} replay, not {args.game}")
            tick = replay.ticks if args.at_tick is None else args.at_tick
            setup.initial_state = replay.state_data_at(tick)
            setup.game = header["rules"]
            setup.scenario = args.scenario or header["scenario"]
            # The replay's full config, so the forked state fits; --max-ticks still applies on top.
            setup.overrides = {**header["config"], **setup.overrides}
            setup.forked_from = {"replay": str(args.from_replay), "tick": tick}
    elif args.at_tick is not None:
        raise ArenaError("--at-tick needs --from-replay FILE")
    sinks = []
    if not args.no_replay:
        from replays import ReplayWriter

        sinks.append(ReplayWriter(args.replay_dir))
    match = Match(setup, sinks)
    result = match.run()
    if args.json:
        print(json.dumps(result, sort_keys=True))
    else:
        print(format_result(result))
    return 0


def format_result(result: dict[str, Any]) -> str:
    """A match result as a short readable table."""
    teams = result["teams"]
    winner = result["winner"]
    if winner is None:
        headline = f"draw between {teams[0]} and {teams[1]}"
    else:
        headline = f"{teams[winner]} (team {winner}) beat {teams[1 - winner]}"
    lines = [
        f"{result['game']} {result['scenario']} seed {result['seed']}: {headline} "
        f"({result['end_reason']}, {result['ticks']} ticks)",
    ]
    width = max(14, *(len(t) + 2 for t in teams))
    rows = [("", teams[0], teams[1]), ("score", *result["score"])]
    game_stats = result["stats"]["game"]
    for key, value in game_stats.items():
        if isinstance(value, list) and len(value) == 2:
            rows.append((key.replace("_", " "), *value))
    team_stats = result["stats"]["teams"]
    timing = result["timing"]["teams"]
    rows.append(("decision ms avg/max", *(f"{t['decision_ms_mean']:.2f} / {t['decision_ms_max']:.1f}" for t in timing)))
    for key in ("overruns", "timeouts", "faults"):
        rows.append((key, *(s[key] for s in team_stats)))
    for label, a, b in rows:
        lines.append(f"  {label:18s}{str(a):>{width}s}{str(b):>{width}s}")
    if result.get("forfeit"):
        lines.append(f"  forfeit: team {result['forfeit']['team']}: {result['forfeit']['reason']}")
    if result.get("replay"):
        lines.append(f"  replay: {result['replay']}")
    return "\n".join(lines)


@command("serve")
def cmd_serve(args: argparse.Namespace) -> int:
    import asyncio
    import logging
    from pathlib import Path

    from web_viewer.server import ArenaServer, ServerOptions

    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    options = ServerOptions(host=args.host, port=args.port, replay_dir=Path(args.replay_dir), demo=args.demo,
                            write_replays=not args.no_replay, max_matches=args.max_matches)
    server = ArenaServer(options)
    print(f"arena: serving on http://{args.host}:{args.port}/" + ("  (demo matches running: /watch/demo)" if args.demo else ""),
          flush=True)
    try:
        asyncio.run(server.serve())
    except OSError as exc:
        raise ArenaError(f"cannot serve on {args.host}:{args.port}: {exc.strerror or exc}") from None
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return COMMANDS[args.command](args)
    except ArenaError as exc:
        print(f"arena: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("arena: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


if __name__ == "__main__":
    sys.exit(main())
