"""A short league-training demonstration: `cgrl` in soccer 4 v 4 trained on
`examples/curriculum.toml` over several seeds, and its paired gain over its own start.

Each seed's run evaluates the greedy policy against the fixed evaluation opponent before
training (episode 0) and at the end, on the same evaluation seeds, sides alternating; the gain
is final minus start per seed, with a 95% interval over the seeds.  `--control OPPONENT` trains
the same seeds against that one opponent instead of the curriculum (the reference to compare with).

    PYTHONPATH=. python examples/league_demo.py --seeds 10 --episodes 30 --out runs/league-demo [--json]
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ai.learners.config import LearnerConfig
from ai.learners.experiment import mean_interval
from ai.learners.league import Curriculum, Opponent, load_curriculum
from ai.learners.train import TrainSetup, train

CURRICULUM = Path(__file__).with_name("curriculum.toml")


def _run(setup: TrainSetup) -> dict[str, Any]:
    return train(setup, resume=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=30)
    parser.add_argument("--opponent", default="scripted", help="the evaluation opponent")
    parser.add_argument("--eval-matches", type=int, default=10)
    parser.add_argument("--max-ticks", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/league-demo")
    parser.add_argument("--control", metavar="OPPONENT", help="train against this opponent alone, no curriculum")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    curriculum = load_curriculum(CURRICULUM)
    # The soccer step sizes of `arena experiment` (ai.learners.experiment._SOCCER).
    config = LearnerConfig(alpha=0.03, alpha_top=0.03)
    setups = [TrainSetup("soccer", "4v4", "cgrl", args.opponent, args.episodes, seed, Path(args.out) / f"seed{seed}",
                         eval_every=args.episodes, eval_matches=args.eval_matches, select_matches=0,
                         max_ticks=args.max_ticks, learner_config=config,
                         curriculum=Curriculum.single((Opponent(args.control, 1.0),)) if args.control else curriculum)
              for seed in range(args.seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        runs = list(pool.map(_run, setups))
    start = [run["curve"][0] for run in runs]
    final = [run["curve"][-1] for run in runs]
    report = {"training": f"{args.control} alone" if args.control else str(CURRICULUM.name), "seeds": args.seeds, "episodes": args.episodes, "opponent": args.opponent,
              "eval_matches": args.eval_matches,
              "score_diff": {"start": mean_interval([r["score_diff"] for r in start]),
                             "final": mean_interval([r["score_diff"] for r in final]),
                             "gain": mean_interval([f["score_diff"] - s["score_diff"] for s, f in zip(start, final)])},
              "win_rate": {"start": mean_interval([r["win_rate"] for r in start]),
                           "final": mean_interval([r["win_rate"] for r in final]),
                           "gain": mean_interval([f["win_rate"] - s["win_rate"] for s, f in zip(start, final)])},
              "opponents": {name: sum(run["opponents"].get(name, 0) for run in runs)
                            for name in sorted({n for run in runs for n in run["opponents"]})},
              "train_seconds": round(sum(run["seconds"] for run in runs), 1)}
    if args.json:
        print(json.dumps(report))
        return
    for measure in ("score_diff", "win_rate"):
        parts = [f"{key} {value['mean']:+.3f} ± {value['ci95']:.3f}" for key, value in report[measure].items()]
        print(f"{measure} against {args.opponent}: " + ", ".join(parts))
    print(f"training episodes by opponent: {report['opponents']}; {report['train_seconds']} s of training")


if __name__ == "__main__":
    main()
