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
    add_unsafe_bots_argument(p)
    p.add_argument("--json", action="store_true", help="print the result as one JSON object")
    p.add_argument("--ticks-per-second", type=float, default=None, help="play in real time at this rate (default: headless)")
    add_replay_arguments(p)
    p.add_argument("--from-replay", metavar="FILE", help="start from a state of this replay instead of the scenario's start")
    p.add_argument("--at-tick", type=int, default=None, help="with --from-replay: the tick to fork from (default: the last)")

    p = sub.add_parser("tournament", help="play a round robin, gauntlet or Swiss tournament (resumable)",
                       description="Play a tournament from a TOML file (docs/tournaments.md) or from flags; "
                                   "flags override the file's fields.")
    p.add_argument("file", nargs="?", help="a tournament TOML file")
    p.add_argument("--name", help="the tournament's name (default: the file's stem, or GAME-SCENARIO-FORMAT)")
    p.add_argument("--game", help="rts or soccer (or an exact rules id)")
    p.add_argument("--scenario", help="a scenario name or the path of a scenario TOML file")
    p.add_argument("--teams", nargs="+", metavar="TEAM", help="two or more team spec strings")
    p.add_argument("--format", choices=("round_robin", "gauntlet", "swiss"), help="the schedule (default round_robin)")
    p.add_argument("--games", type=int, help="matches per pairing, even: each seed is played from both sides (default 2)")
    p.add_argument("--rounds", type=int, help="swiss: the number of rounds (default ceil(log2(teams)))")
    p.add_argument("--challenger", help="gauntlet: the team that plays every other (default the first)")
    p.add_argument("--seed", type=int, help="the tournament seed (default 0)")
    p.add_argument("--max-ticks", type=int, help="override the scenario's max_ticks")
    p.add_argument("--tick-ms", type=float, help="per-team time budget per tick (default 100)")
    p.add_argument("--bank-s", type=float, help="per-team overage bank per match (default 10)")
    p.add_argument("--max-faults", type=int, help="faults before a team forfeits (default 3)")
    p.add_argument("--runner", choices=("serial", "pool", "ray"), default="pool", help="where matches run (default pool)")
    p.add_argument("--workers", type=int, help="worker processes (default: one per core; ray: the cluster's CPUs)")
    p.add_argument("--address", help="with --runner ray: the Ray cluster to connect to (default: start a local one)")
    p.add_argument("--match-timeout", type=float, help="pool, ray: kill a match still running after this many seconds")
    p.add_argument("--out", help="the tournament folder (default runs/tournaments/NAME)")
    p.add_argument("--resume", action="store_true", help="continue the tournament in --out, keeping its results")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object (no progress bar)")
    p.add_argument("--progress", action=argparse.BooleanOptionalAction, default=None,
                   help="show a progress bar on stderr (default: when stderr is a terminal and not --json)")
    add_unsafe_bots_argument(p)

    p = sub.add_parser("serve", help="serve live matches and replays to the browser")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default loopback only)")
    p.add_argument("--port", type=int, default=8765)
    p.add_argument("--replay-dir", default="runs/replays", help="where replays are written and read")
    p.add_argument("--no-replay", action="store_true", help="do not write replays of the server's matches")
    p.add_argument("--demo", action="store_true", help="play demo matches back to back")
    p.add_argument("--tournament-dir", default="runs/tournaments", help="tournaments listed in the lobby")
    p.add_argument("--max-matches", type=int, default=8, help="live matches at once (default 8)")
    p.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                   help="run each match's tick loop under real-time scheduling where the OS allows it (default on)")
    p.add_argument("--bots-dir", help="bot folders the lobby offers as bot:NAME, sandboxed (default bots, or $ARENA_BOTS_DIR)")
    add_unsafe_bots_argument(p)

    p = sub.add_parser("train", help="train a learning team against an opponent")
    p.add_argument("--game", required=True)
    p.add_argument("--scenario", required=True)
    p.add_argument("--learner", required=True, help="cgrl, cg, unary, independent, distcgrl or distrel")
    p.add_argument("--opponent", required=True,
                   help="the evaluation opponent's team spec (and the training opponent without --league/--curriculum)")
    p.add_argument("--league", metavar="SPEC:WEIGHT,...",
                   help="the training opponents with weights, e.g. \"aggressive:1,scripted:2,self:1\" (self: the "
                        "learner's past selves)")
    p.add_argument("--curriculum", metavar="FILE.toml",
                   help="phases by episode count, each with its own league (see ai/learners/league.py)")
    p.add_argument("--snapshot-every", type=int, default=None,
                   help="self-play: episodes between two snapshots of the learner (default 50, or the curriculum's)")
    p.add_argument("--pool-size", type=int, default=None,
                   help="self-play: snapshots kept, the oldest leaving first (default 5, or the curriculum's)")
    p.add_argument("--imitate", metavar="TEACHER",
                   help="first fit the learner to a teacher's play, e.g. scripted (see ai/learners/imitation.py)")
    p.add_argument("--imitate-episodes", type=int, default=0,
                   help="demonstration matches of the teacher against --opponent (the last fifth held out)")
    p.add_argument("--episodes", type=int, required=True)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", required=True, help="the run's folder: team.npz, curve.csv, run.json, checkpoint.npz")
    p.add_argument("--eval-every", type=int, default=0, help="episodes between greedy evaluations (default: 20 in all)")
    p.add_argument("--eval-matches", type=int, default=10,
                   help="evaluation matches per curve point, the learner's side alternating (default 10)")
    p.add_argument("--select-matches", type=int, default=None,
                   help="matches on other seeds per curve point that pick best.npz (default: as many as --eval-matches)")
    p.add_argument("--max-ticks", type=int, help="override the scenario's max_ticks")
    p.add_argument("--envs", type=int, default=None, metavar="B",
                   help="train on B lanes of the game's batched engine at once (one opponent; B = 1 trains exactly "
                        "as without it; see ai/learners/batched.py and batched_distributed.py)")
    p.add_argument("--runner", choices=("serial", "pool", "ray"), default=None,
                   help="play the greedy matches (the search's rounds with --set fine_tune=search, the evaluations) "
                        "on a runner: serial, pool (local processes) or ray; same results (default: in this process)")
    p.add_argument("--workers", type=int, default=None,
                   help="with --runner pool or ray: matches at once (default: one per core; ray: the cluster's CPUs)")
    p.add_argument("--address", help="with --runner ray: the Ray cluster to connect to (default: start a local one)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its checkpoint")
    p.add_argument("--force", action="store_true", help="overwrite the run already in --out")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a learner hyperparameter, e.g. --set alpha=0.05 (see ai/learners/config.py)")
    p.add_argument("--json", action="store_true", help="print the run's summary as JSON")

    p = sub.add_parser("play", help="play against a team in a pygame window, locally or on a server seat",
                       description="Play a real-time match against a team in a pygame-ce window (--game ...), or join a "
                                   "server seat (--connect URL) or watch a server match (--watch URL).")
    p.add_argument("--game", help="rts or soccer: play locally")
    p.add_argument("--scenario", help="a scenario name or the path of a scenario TOML file")
    p.add_argument("--vs", default="scripted", metavar="TEAM", help="the opponent's team spec (default scripted)")
    add_unsafe_bots_argument(p)
    p.add_argument("--side", type=int, choices=(0, 1), default=0, help="your team: 0 (blue, west) or 1 (red, east)")
    p.add_argument("--ticks-per-second", type=float, default=None, help="the tick rate (default 10 for rts, 5 for soccer)")
    p.add_argument("--assist", default="scripted", metavar="TEAM",
                   help="the team that runs the soccer players you do not control (default scripted)")
    p.add_argument("--name", default="human", help="your name in the team spec (letters, digits, - and _)")
    p.add_argument("--seed", type=int, default=None, help="the match seed (default random)")
    add_replay_arguments(p)
    p.add_argument("--connect", metavar="URL", help="join a server seat: ws://HOST:PORT/ws/play/ID?token=T or the page's "
                                                    "http://HOST:PORT/play/ID?token=T")
    p.add_argument("--watch", metavar="URL", help="watch a server match: ws://HOST:PORT/ws/watch/ID or http://HOST:PORT/watch/ID")
    p.add_argument("--size", default="1280x800", help="the window size (default 1280x800; the window is resizable)")

    p = sub.add_parser("experiment", help="run a thesis experiment: every learner x seeds, curves, plot, summary")
    p.add_argument("name", help="soccer-4v4-random, soccer-4v4-defensive, soccer-4v4-aggressive, rts-10v10-aggressive, "
                                "rts-10v13-unpredictable, rts-10v13-aggressive, rts-10v13-super; distributed: "
                                "soccer-8v8-defensive, soccer-8v8-aggressive, rts-10v10-unpredictable, "
                                "rts-10v10-aggressive-distributed, soccer-8v8-relational, rts-10v10-relational")
    p.add_argument("--out", required=True, help="the experiment's folder (a killed run resumes from it)")
    p.add_argument("--budget", default="full", choices=("full", "report", "smoke"),
                   help="report: 40%% of the episodes; smoke: the same code, tiny (for CI)")
    p.add_argument("--runner", choices=("serial", "pool", "ray"), default=None,
                   help="where the training runs go: serial, pool (local processes) or ray (default: pool; serial "
                        "with --workers 1)")
    p.add_argument("--workers", type=int, default=None,
                   help="training runs at once (default: one per core; ray: the cluster's CPUs)")
    p.add_argument("--address", help="with --runner ray: the Ray cluster to connect to (default: start a local one)")
    p.add_argument("--learners", nargs="+", default=None,
                   help="learners to run (default: the setting's): independent cg unary cgrl distcgrl distrel")
    p.add_argument("--force", action="store_true", help="start afresh, overwriting the runs already in --out")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a learner hyperparameter for every learner, e.g. --set constraints=random --set aim_targets=3")
    p.add_argument("--envs", type=int, default=None, metavar="B",
                   help="every run trains on B lanes of the batched engine (see arena train --envs)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("claims", help="the thesis's claims across experiments: a table per claim from their summaries")
    p.add_argument("folders", nargs="+", help="experiment folders (each holding the summary.json arena experiment wrote)")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("ratings", help="rate the players of a folder of replays (humans by their name)")
    p.add_argument("replay_dir", nargs="?", default="runs/replays")
    p.add_argument("--game", help="only matches of this game")
    p.add_argument("--scenario", help="only matches of this scenario")
    p.add_argument("--json", action="store_true")

    p = sub.add_parser("bot", help="bot folders: check one before submitting it (docs/bot-protocol.md)")
    bot_sub = p.add_subparsers(dest="bot_command", required=True, metavar="ACTION")
    p = bot_sub.add_parser("check", help="validate DIR/bot.toml, build the bot in the sandbox, play a smoke match",
                           description="Validate the manifest, run the build in the sandbox within its time limit, "
                                       "play a short match, and print the build log, the first fault and the "
                                       "decision times.  Exit status 0 when all went well, 1 otherwise.")
    p.add_argument("dir", metavar="DIR", help="the bot folder (holding bot.toml)")
    p.add_argument("--game", default="rts", help="the smoke match's game (default rts)")
    p.add_argument("--scenario", help="the smoke match's scenario (default the game's first)")
    p.add_argument("--vs", default="random", metavar="TEAM", help="the smoke match's opponent (default random)")
    p.add_argument("--max-ticks", type=int, default=50, help="length of the smoke match (default 50 ticks)")
    p.add_argument("--tick-ms", type=float, default=100.0, help="per-tick time budget (default 100)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print the report as one JSON object")
    add_unsafe_bots_argument(p)

    import replays.cli

    replays.cli.add_commands(sub)

    import arena.winprob.cli

    arena.winprob.cli.add_commands(sub)
    return parser


def add_unsafe_bots_argument(p: argparse.ArgumentParser) -> None:
    """--unsafe-bots, for every command that runs bots."""
    p.add_argument("--unsafe-bots", action="store_true",
                   help="run bots even where they cannot be sandboxed, and allow process(cmd=...) entrants in "
                        "tournaments (a warning says what is missing): for your own code only")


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
    p.add_argument("--bots-see-win-prob", action="store_true",
                   help="add each team's own win probability (`win_prob`) to its observations (off by default: "
                        "it is the spectators' information)")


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
        bots_see_win_prob=bool(getattr(args, "bots_see_win_prob", False)),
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
    from arena.matches import new_match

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
    match = new_match(setup, sinks)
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
    summary = result.get("summary") or {}
    for team_summary_key, label in (("hit_rate", "hit rate"), ("possession_pct", "possession %")):
        per_team = (summary.get("stats") or {}).get("teams") or []
        if len(per_team) == 2 and team_summary_key in per_team[0]:
            rows.append((label, *("-" if t[team_summary_key] is None else f"{t[team_summary_key]:.3g}" for t in per_team)))
    for key in ("overruns", "timeouts", "faults"):
        rows.append((key, *(s[key] for s in team_stats)))
    for label, a, b in rows:
        lines.append(f"  {label:18s}{str(a):>{width}s}{str(b):>{width}s}")
    points = summary.get("turning_points")
    if points:
        turns = ", ".join(f"tick {p['tick']} ({100 * p['before']:.0f}% -> {100 * p['after']:.0f}%)" for p in points)
        lines.append(f"  turning points (team 0's win probability): {turns}")
    if result.get("forfeit"):
        lines.append(f"  forfeit: team {result['forfeit']['team']}: {result['forfeit']['reason']}")
    if result.get("replay"):
        lines.append(f"  replay: {result['replay']}")
    return "\n".join(lines)


@command("experiment")
def cmd_experiment(args: argparse.Namespace) -> int:
    from ai.learners.experiment import run_experiment

    learners = tuple(args.learners) if args.learners else None
    if args.address and args.runner != "ray":
        raise ArenaError("--address is for --runner ray")
    summary = run_experiment(args.name, args.out, budget=args.budget, workers=args.workers, learners=learners,
                             progress=None if args.json else lambda line: print(line, flush=True), force=args.force,
                             learner_settings=_learner_settings(args.set), runner=args.runner, address=args.address,
                             envs=args.envs)
    if args.json:
        print(json.dumps({k: v for k, v in summary.items()}))
    else:
        from ai.learners.experiment import summary_markdown

        print(summary_markdown(summary))
        print(f"curves, plot and summary in {args.out}")
    return 0


@command("claims")
def cmd_claims(args: argparse.Namespace) -> int:
    from ai.learners.claims import claims_markdown, claims_report, load_summaries

    report = claims_report(load_summaries(args.folders))
    print(json.dumps(report) if args.json else claims_markdown(report))
    return 0


@command("ratings")
def cmd_ratings(args: argparse.Namespace) -> int:
    from arena.tournament.replay_ratings import rate_replays

    summary = rate_replays(args.replay_dir, args.game, args.scenario)
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"{summary['matches_played']} rated matches in {args.replay_dir}")
    for rank, row in enumerate(summary["standings"], 1):
        print(f"{rank:3d}. {row['team']:36s} {row['rating']:7.2f} +- {row['uncertainty']:5.2f}   "
              f"{row['wins']}-{row['draws']}-{row['losses']}")
    return 0


def _learner_settings(items: list[str]) -> dict[str, Any]:
    """`--set KEY=VALUE` items as LearnerConfig fields (values read as JSON, else as words)."""
    values: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep:
            raise ArenaError(f"--set takes KEY=VALUE, got {item!r}")
        try:
            values[key] = json.loads(raw)
        except ValueError:
            values[key] = raw  # a bare word: exact, maxplus, cg, ...
    return values


@command("train")
def cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from ai.learners.config import LearnerConfig
    from ai.learners.train import TrainSetup, train
    from arena.games import get_game
    from arena.games.config import config_from_data

    game = get_game(args.game)
    game.make_config(args.scenario)
    learner_config = config_from_data(LearnerConfig, _learner_settings(args.set))
    from ai.registry import make_team

    make_team(args.opponent, game.name)
    setup = TrainSetup(game=game.name, scenario=args.scenario, learner=args.learner, opponent=args.opponent,
                       episodes=args.episodes, seed=args.seed, out=Path(args.out), eval_every=args.eval_every,
                       eval_matches=args.eval_matches, max_ticks=args.max_ticks, learner_config=learner_config,
                       select_matches=args.select_matches, curriculum=_curriculum(args), envs=args.envs,
                       imitate=args.imitate, imitate_episodes=args.imitate_episodes)
    runner = _train_runner(args, setup)
    bar = _progress_bar(args.episodes, disable=args.json)

    def progress(done: int, total: int, row: dict[str, Any]) -> None:
        bar.update(done - bar.n)
        bar.set_postfix(win=f"{row['win_rate']:.2f}", diff=f"{row['score_diff']:+.2f}")

    try:
        summary = train(setup, resume=args.resume, progress=progress, force=args.force, runner=runner)
    finally:
        bar.close()
        if runner is not None:
            runner.close()
    if args.json:
        print(json.dumps(summary))
    else:
        if not summary["curve"]:
            print(f"trained {args.learner} for {args.episodes} episodes (no evaluations): mean training score "
                  f"difference {summary['train_score']:+.2f}")
            return 0
        last = summary["curve"][-1]
        print(f"trained {args.learner} for {args.episodes} episodes: greedy win rate {last['win_rate']:.2f}, "
              f"score difference {last['score_diff']:+.2f}, {summary['weights']} weights")
        print(f"team file: {summary['team']}   (use it as --teams \"{args.learner}(path={summary['team']})\")")
        if "imitation" in summary:
            fit = summary["imitation"]
            print(f"imitation of {fit['teacher']} ({fit['episodes']} matches, {fit['samples']} choices): agreement on "
                  f"held-out choices {fit['agreement_held_out']:.3f} (untrained {fit['agreement_untrained']:.3f}); "
                  f"the fitted start is {summary['out']}/imitated.npz")
        if setup.curriculum is not None:
            played = ", ".join(f"{name} {count}" for name, count in summary["opponents"].items())
            print(f"training episodes by opponent: {played} (each episode's in {summary['out']}/episodes.csv)")
    return 0


def _train_runner(args: argparse.Namespace, setup: Any) -> Any:
    """The runner of `arena train --runner` (None: in this process), its options checked first."""
    from ai.learners.train import check_runner
    from arena.tournament import make_runner

    if args.address and args.runner != "ray":
        raise ArenaError("--address is for --runner ray")
    if args.workers is not None:
        if args.runner not in ("pool", "ray"):
            raise ArenaError("--workers is for --runner pool or ray (without --runner, the matches are played in "
                             "this process)")
        if args.workers < 1:
            raise ArenaError(f"--workers must be at least 1, got {args.workers}")
    if args.runner is None:
        return None
    check_runner(setup, args.runner)  # before a pool or a Ray cluster is started for nothing
    return make_runner(args.runner, args.workers, address=args.address)


def _curriculum(args: argparse.Namespace) -> Any:
    """The training run's curriculum from --league or --curriculum (None: train against --opponent)."""
    from dataclasses import replace

    from ai.learners.league import Curriculum, LeagueError, load_curriculum, parse_league

    if args.league and args.curriculum:
        raise LeagueError("give --league or --curriculum, not both (a curriculum's phases hold their leagues)")
    if not (args.league or args.curriculum):
        if args.snapshot_every is not None or args.pool_size is not None:
            raise LeagueError("--snapshot-every and --pool-size are for self-play: give a --league or --curriculum")
        return None
    curriculum = load_curriculum(args.curriculum) if args.curriculum else Curriculum.single(parse_league(args.league))
    changes = {k: v for k, v in (("snapshot_every", args.snapshot_every), ("pool_size", args.pool_size)) if v is not None}
    return replace(curriculum, **changes) if changes else curriculum


def _progress_bar(total: int, disable: bool) -> Any:
    from tqdm import tqdm

    return tqdm(total=total, unit="episode", disable=disable, dynamic_ncols=True)


@command("bot")
def cmd_bot(args: argparse.Namespace) -> int:
    from ai.sandbox.check import check_bot, report_text

    if args.max_ticks < 1:
        raise ArenaError("--max-ticks must be at least 1")
    report = check_bot(args.dir, game=args.game, scenario=args.scenario, opponent=args.vs, max_ticks=args.max_ticks,
                       tick_ms=args.tick_ms, seed=args.seed)
    print(json.dumps(report, sort_keys=True) if args.json else report_text(report))
    return 0 if report["ok"] else 1


def _refuse_unsandboxed_entrants(specs: Sequence[str], unsafe: bool) -> None:
    """Tournaments take other people's code: a `process(cmd=...)` entrant runs unsandboxed, so it
    needs --unsafe-bots (a `bot(path=DIR)` entrant is sandboxed)."""
    from ai.spec import parse_spec

    for spec in specs:
        if parse_spec(spec).name == "process" and not unsafe:
            raise ArenaError(f"entrant {spec!r} runs unsandboxed: tournaments take bot(path=DIR) entrants "
                             "(or pass --unsafe-bots for your own code)")


def _build_bots(specs: Sequence[str], game: str) -> None:
    """Build the `bot(...)` entrants now, once (the build cache keeps them), so that no match
    spends its teams' setup time on a build; a failed build is a warning: that bot forfeits."""
    from ai.registry import make_team
    from ai.sandbox.team import BotTeam
    from arena.games import get_game

    for spec in specs:
        team = make_team(spec, get_game(game).name)
        if isinstance(team, BotTeam):
            build = team.prepare()
            if not build.ok:
                print(f"arena: warning: {spec}: build failed: {build.reason} (it forfeits its matches)", file=sys.stderr)
        team.close()


@command("tournament")
def cmd_tournament(args: argparse.Namespace) -> int:
    from pathlib import Path

    from arena.tournament import leaderboard_text, load_plan, make_runner, plan_from_data, read_plan, run_tournament

    overrides = {"max_ticks": args.max_ticks} if args.max_ticks is not None else None
    budget = {k: v for k, v in (("tick_ms", args.tick_ms), ("bank_s", args.bank_s), ("max_faults", args.max_faults))
              if v is not None} or None
    changes = {"name": args.name, "game": args.game, "scenario": args.scenario, "teams": args.teams,
               "format": args.format, "games": args.games, "rounds": args.rounds, "challenger": args.challenger,
               "seed": args.seed, "overrides": overrides, "budget": budget}
    if args.address and args.runner != "ray":
        raise ArenaError("--address is for --runner ray")
    if args.file:
        plan = load_plan(args.file, **changes)
    elif args.resume and args.out and not args.game and not args.teams:
        plan = read_plan(args.out)
    else:
        if not args.game or not args.teams:
            raise ArenaError("give a tournament TOML file, or --game and --teams (or --resume --out DIR)")
        if args.name is None:
            from replays.naming import slug

            scenario = Path(args.scenario).stem if args.scenario else "default"
            changes["name"] = slug(f"{args.game}-{scenario}-{args.format or 'round_robin'}", 60)
        plan = plan_from_data({k: v for k, v in changes.items() if v is not None})
    _refuse_unsandboxed_entrants([entrant.spec for entrant in plan.teams], args.unsafe_bots)
    _build_bots([entrant.spec for entrant in plan.teams if entrant.spec.startswith("bot")], plan.game)
    out = Path(args.out) if args.out else Path("runs/tournaments") / plan.name
    progress = args.progress if args.progress is not None else (not args.json and sys.stderr.isatty())
    runner = make_runner(args.runner, args.workers, address=args.address, match_timeout_s=args.match_timeout)
    try:
        summary = run_tournament(plan, out, runner, resume=args.resume, progress=progress)
    finally:
        runner.close()
    if args.json:
        print(json.dumps(summary, sort_keys=True))
    else:
        print(leaderboard_text(summary))
        print(f"results: {out / 'results.jsonl'}; leaderboard: {summary['files']['markdown']}")
    return 0


@command("replay")
def cmd_replay(args: argparse.Namespace) -> int:
    import replays.cli

    return replays.cli.cmd_replay(args)


@command("winprob")
def cmd_winprob(args: argparse.Namespace) -> int:
    import arena.winprob.cli

    return arena.winprob.cli.cmd_winprob(args)


@command("serve")
def cmd_serve(args: argparse.Namespace) -> int:
    import asyncio
    import logging
    from pathlib import Path

    from web_viewer.server import ArenaServer, ServerOptions

    if args.bots_dir:
        import os

        os.environ["ARENA_BOTS_DIR"] = args.bots_dir  # read by the lobby and by the match processes
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(message)s")
    logging.getLogger("websockets").setLevel(logging.WARNING)
    options = ServerOptions(host=args.host, port=args.port, replay_dir=Path(args.replay_dir), demo=args.demo,
                            write_replays=not args.no_replay, max_matches=args.max_matches,
                            tournament_dir=Path(args.tournament_dir), realtime=args.realtime)
    server = ArenaServer(options)
    print(f"arena: serving on http://{args.host}:{args.port}/" + ("  (demo matches running: /watch/demo)" if args.demo else ""),
          flush=True)
    try:
        asyncio.run(server.serve())
    except OSError as exc:
        raise ArenaError(f"cannot serve on {args.host}:{args.port}: {exc.strerror or exc}") from None
    return 0


@command("play")
def cmd_play(args: argparse.Namespace) -> int:
    try:
        from web_viewer import pygame_client
    except ImportError as exc:
        raise ArenaError(f"arena play needs pygame-ce ({exc}): pip install pygame-ce") from None

    url = args.connect or args.watch
    if args.connect and args.watch:
        raise ArenaError("give --connect URL or --watch URL, not both")
    if url:
        if args.game:
            raise ArenaError("--game plays locally; with --connect or --watch the server's match decides the game")
        mode = pygame_client.websocket_url(url)[1]
        if args.connect and mode != "play":
            raise ArenaError(f"--connect needs a play URL (/play/<id>?token=...), got {url!r}; use --watch to watch")
        result, error = pygame_client.play_remote(url, size=args.size)
        if result:
            print(format_result(result))
        elif error:
            raise ArenaError(error)
        else:
            print("arena: left the match" + (" (the server keeps the seat for 30 s: reconnect with the same URL)"
                                            if mode == "play" else ""))
        return 0
    if not args.game:
        raise ArenaError("give --game to play locally (e.g. --game rts --vs scripted), or --connect URL to join a server seat")
    result = pygame_client.play_local(
        args.game, args.scenario, args.vs, side=args.side, ticks_per_second=args.ticks_per_second, assist=args.assist,
        name=args.name, seed=args.seed, replay_dir=None if args.no_replay else args.replay_dir, size=args.size)
    if result is None:
        print("arena: the match did not run")
        return 1
    print(format_result(result))
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    import warnings

    warnings.showwarning = _one_line_warning
    try:
        if getattr(args, "unsafe_bots", False):
            from ai.sandbox.jail import allow_unsafe_bots

            allow_unsafe_bots()
        return COMMANDS[args.command](args)
    except ArenaError as exc:
        print(f"arena: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("arena: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0


def _one_line_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                      file: Any = None, line: str | None = None) -> None:
    print(f"arena: warning: {message}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
