"""The distributed learners and the RTS's terminal bonus (issue 16): `distcgrl` on RTS 10 v 10
against `aggressive`, trained on lanes with several sizes of the terminal bonus in its marines'
local rewards, each evaluated greedily as it goes.

The game gives each marine its team's `win_bonus` shared among the team's marines (10 / 10 = 1
by default); `--bonus B` sets `win_bonus` of the training matches to B, so each marine gets
B / 10: `--bonus 100` gives every marine the whole default bonus, as the game did before it
shared it. Only the training matches change: the evaluation matches are the game's own (the
measure, living marines own minus enemy at the end, does not read the bonus). Every variant of a
seed trains on the same episodes and plays the same evaluation matches.

    python bench/terminal_bonus.py --seeds 201 202 203 --bonus 100 10 0 [--json]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from ai.learners.batched import EpisodeResult  # noqa: E402
from ai.learners.batched_distributed import BatchedDistributedTrainer  # noqa: E402
from ai.learners.config import LearnerConfig  # noqa: E402
from ai.learners.distributed import make_learner  # noqa: E402

EVALUATION_SEEDS = list(range(777_000, 777_020))
"""Greedy matches of every curve point; no training episode uses these seeds."""


def _score(results: list[EpisodeResult]) -> float:
    return float(np.mean([r.score[0] - r.score[1] for r in results]))


def curve(bonus: float, seed: int, episodes: int, points: int, lanes: int) -> list[float]:
    """Mean score of the greedy evaluation matches at the start and after every block of episodes."""
    learner = make_learner("distcgrl", LearnerConfig(alpha=0.05, alpha_top=0.02), seed=seed)
    trainer = BatchedDistributedTrainer("rts", "10v10", learner, "aggressive", lanes, overrides={"win_bonus": bonus})
    scores = [_score(trainer.evaluate(EVALUATION_SEEDS))]
    block = episodes // points
    for k in range(points):
        trainer.play([(k * block + e, 500_000 + 1_000 * seed + k * block + e) for e in range(block)])
        scores.append(_score(trainer.evaluate(EVALUATION_SEEDS)))
    return scores


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[201, 202, 203])
    parser.add_argument("--bonus", type=float, nargs="+", default=[100.0, 10.0, 0.0],
                        help="win_bonus of the training matches (each marine gets a tenth)")
    parser.add_argument("--episodes", type=int, default=320)
    parser.add_argument("--points", type=int, default=4, help="evaluations after the start")
    parser.add_argument("--lanes", type=int, default=16)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    results: dict[str, Any] = {f"bonus {bonus:g}": {str(seed): curve(bonus, seed, args.episodes, args.points, args.lanes)
                                                    for seed in args.seeds} for bonus in args.bonus}
    if args.json:
        print(json.dumps(results))
        return
    for variant, by_seed in results.items():
        for seed, scores in by_seed.items():
            print(f"{variant}, seed {seed}: " + " -> ".join(f"{s:+.2f}" for s in scores))


if __name__ == "__main__":
    main()
