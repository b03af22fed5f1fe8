"""Multi-step credit and local rewards (issue 16): CGRL's paired gain over its own start with
one-step SARSA, with eligibility traces, with per-unit local rewards, and with both, on one RTS setting.

Every variant trains on the same seeds (each seed: the same training episodes and the same
evaluation matches, both sides, on evaluation seeds disjoint from the training seeds), so the
variants are compared as paired differences over the seeds; ± is a 95% Student t interval.

    python bench/credit.py --seeds 10 --episodes 15 --eval-matches 4 --workers 2 [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ai.learners.config import LearnerConfig  # noqa: E402
from ai.learners.experiment import SETTINGS, curve_measures, mean_interval, paired_difference  # noqa: E402
from ai.learners.train import TrainSetup, train  # noqa: E402

VARIANTS: dict[str, dict[str, Any]] = {"one-step, team reward": {}, "traces lambda 0.8, team reward": {"trace_lambda": 0.8},
            "one-step, local reward": {"reward": "local"},
            "traces lambda 0.8, local reward": {"trace_lambda": 0.8, "reward": "local"}}
SETTING = "rts-10v10-aggressive"


def _run(job: tuple[str, int, int, int, str]) -> tuple[str, int, list[float], float]:
    variant, seed, episodes, eval_matches, out = job
    setting = SETTINGS[SETTING]
    base = LearnerConfig(**dict(setting.learner_settings))
    setup = TrainSetup(setting.game, setting.scenario, "cgrl", setting.opponent, episodes, seed,
                       Path(out) / variant.replace(" ", "_").replace(",", "") / f"seed{seed}", eval_every=episodes,
                       eval_matches=eval_matches, select_matches=0, max_ticks=setting.max_ticks,
                       learner_config=replace(base, **VARIANTS[variant]))
    start = time.perf_counter()
    summary = train(setup)
    return variant, seed, [row[setting.metric] for row in summary["curve"]], time.perf_counter() - start


def ci(value: dict[str, float]) -> str:
    return f"{value['mean']:+.2f} ± {value['ci95']:.2f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--episodes", type=int, default=15)
    parser.add_argument("--eval-matches", type=int, default=4)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as out:
        jobs = [(v, s, args.episodes, args.eval_matches, out) for v in VARIANTS for s in range(1, args.seeds + 1)]
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(_run, jobs))
    episodes = np.array([0, args.episodes])
    measures: dict[str, Any] = {}
    seconds: dict[str, float] = {}
    for variant in VARIANTS:
        rows = sorted((seed, curve, secs) for v, seed, curve, secs in results if v == variant)
        measures[variant] = curve_measures(episodes, np.array([curve for _, curve, _ in rows]))
        seconds[variant] = float(np.mean([secs for _, _, secs in rows]))
    reference = next(iter(VARIANTS))
    report = {"setting": SETTING, "learner": "cgrl", "seeds": args.seeds, "episodes": args.episodes,
              "eval_matches": args.eval_matches,
              "variants": {v: {"start": mean_interval(m["start"]), "final": mean_interval(m["final"]),
                               "gain_final": mean_interval(m["gain_final"]), "seconds_per_run": round(seconds[v], 1)}
                           for v, m in measures.items()},
              "paired_vs_one_step_team": {v: paired_difference(measures[v]["gain_final"], measures[reference]["gain_final"])
                                          for v in VARIANTS if v != reference}}
    if args.json:
        print(json.dumps(report, indent=1))
        return
    print(f"{SETTING}, cgrl, {args.seeds} seeds, {args.episodes} training episodes, {args.eval_matches} evaluation matches per point")
    for variant, row in report["variants"].items():
        print(f"  {variant:34s} start {ci(row['start'])}  final {ci(row['final'])}  gain {ci(row['gain_final'])}  "
              f"({row['seconds_per_run']} s per run)")
    for variant, row in report["paired_vs_one_step_team"].items():
        print(f"  gain of {variant} minus one-step team: {ci(row)}")


if __name__ == "__main__":
    main()
