"""`arena winprob fit|eval|info`: fit a win-probability model on replays, score it, show a file.

Errors are `WinProbError`s or `ReplayError`s (both `ArenaError`s): `arena.cli.main` prints them as
one line and exits 2.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

from arena.winprob.model import SHIPPED_DIR


def add_commands(subparsers: Any) -> None:
    """Add ``arena winprob ...`` to the `arena` command's subparsers."""
    p = subparsers.add_parser("winprob", help="fit and score win-probability models on replays",
                              description=f"Fit and score the per-game win-probability models "
                                          f"(the shipped ones: {SHIPPED_DIR}/<game>.npz).")
    actions = p.add_subparsers(dest="winprob_command", required=True, metavar="ACTION")

    q = actions.add_parser("fit", help="fit a model file on finished replays (needs the winprob extra)")
    q.add_argument("replays", nargs="+", metavar="REPLAY_DIR", help="replay files or folders of them (searched for *.mcap)")
    q.add_argument("--out", required=True, metavar="FILE", help="the model file to write (.npz)")
    q.add_argument("--scenario", help="fit only this scenario of the replays (default: one model per scenario in them)")
    q.add_argument("--json", action="store_true", help="print one JSON object")

    q = actions.add_parser("eval", help="score a model file on held-out replays: Brier, log loss, ECE, AUC, PNG")
    q.add_argument("model", metavar="FILE", help="a model file (.npz)")
    q.add_argument("replays", nargs="+", metavar="REPLAY_DIR", help="replay files or folders of them (searched for *.mcap)")
    q.add_argument("--png", default="runs/winprob/reliability.png",
                   help="where to draw the reliability diagram (default runs/winprob/reliability.png)")
    q.add_argument("--json", action="store_true", help="print one JSON object")

    q = actions.add_parser("info", help="the game, scenarios and fit of a model file")
    q.add_argument("model", metavar="FILE")
    q.add_argument("--json", action="store_true", help="print one JSON object")


def cmd_winprob(args: argparse.Namespace) -> int:
    return {"fit": cmd_fit, "eval": cmd_eval, "info": cmd_info}[args.winprob_command](args)


def cmd_fit(args: argparse.Namespace) -> int:
    from arena.winprob.data import replay_files
    from arena.winprob.fit import fit_replays

    model = fit_replays(replay_files(args.replays), args.scenario)
    path = model.save(args.out)
    summary = {"out": str(path), **model.describe()}
    summary.pop("source")
    if args.json:
        print(json.dumps(summary))
        return 0
    print(f"wrote {path}: {model.game} ({model.rules})")
    for name, fitted in summary["scenarios"].items():
        print(f"  {name}: {fitted['matches']} matches, {fitted['samples']} states, "
              f"team 0 scores {fitted['team0_score']:.3f} on average, {fitted['draws']} draws")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    from arena.winprob.data import replay_files
    from arena.winprob.evaluate import evaluate_replays, reliability_png
    from arena.winprob.model import load

    model = load(args.model)
    report = evaluate_replays(model, replay_files(args.replays))
    report["png"] = str(reliability_png(report, args.png))
    if args.json:
        print(json.dumps(report))
        return 0
    print(f"{report['game']}: {report['matches']} matches, {report['samples']} states, {report['draws']} draws"
          + (f" ({report['skipped_short']} under 20 ticks left out)" if report["skipped_short"] else ""))
    print(f"  {'':12} {'brier':>8} {'log loss':>9} {'ece':>7} {'auc@25%':>8}")
    for key in ("model", "baseline"):
        s = report[key]
        auc = "n/a" if s["auc_25"] is None else f"{s['auc_25']:.3f}"
        print(f"  {key:12} {s['brier']:8.4f} {s['log_loss']:9.4f} {s['ece']:7.4f} {auc:>8}")
    for name, scenario in report["scenarios"].items():
        s = scenario["model"]
        auc = "n/a" if s["auc_25"] is None else f"{s['auc_25']:.3f}"
        print(f"  {name}: {scenario['matches']} matches, brier {s['brier']:.4f} "
              f"(baseline {scenario['baseline']['brier']:.4f}), ece {s['ece']:.4f}, auc@25% {auc}")
    for name, target in report["targets"].items():
        bound = f"<= {target['at_most']}" if "at_most" in target else f">= {target['at_least']}"
        print(f"  target {name} {bound}: {target['value']} {'met' if target['met'] else 'NOT met'}")
    print(f"  reliability diagram: {report['png']}")
    return 0


def cmd_info(args: argparse.Namespace) -> int:
    from arena.winprob.model import load

    description = load(args.model).describe()
    if args.json:
        print(json.dumps(description))
        return 0
    print(f"{description['source']}: {description['game']} ({description['rules']}), "
          f"{len(description['features'])} features")
    for name, fitted in description["scenarios"].items():
        print(f"  {name}: fitted on {fitted.get('matches')} matches ({fitted.get('samples')} states), "
              f"config {fitted['config_digest']}")
    return 0
