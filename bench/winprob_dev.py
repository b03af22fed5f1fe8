"""Choose a win-probability model on a dev split of the training matches (never the held-out set).

Reads the training replays (`bench/winprob_data.py`'s ``OUT/<scenario>/train``), puts every
``--dev-every``-th round (round = seed // 1000; default 4: rounds 3, 7, 11, ...) in the dev
split and fits on the rest, then scores on the dev matches, per scenario, each candidate beside
the baseline fitted on the same matches (the issue's: goal or alive-count difference and time):

* ``state_logistic``: a logistic regression over the kit's features (``FEATURES``);
* ``state_boosted``: boosted trees over them (`arena.winprob.fit.BOOSTED`);
* ``prior_boosted``: boosted trees over them and a team prior (a kit with ``TEAM_PRIOR``: the
  teams' Bradley-Terry ratings, fitted on the fit's matches, as in `arena.winprob.fit`), the
  shipped soccer model's kind.

Brier ratios (model over baseline; the target is at most 0.8) are printed for all dev matches and
apart for mirror matches (the same team on both sides: a coin flip the state cannot call early)
and the rest.  ``--json`` prints one object.  ``--held-out`` fits on every training round and
scores on ``OUT/<scenario>/test`` instead (once, at the end: the held-out set chooses nothing).

    nice -n 19 python bench/winprob_dev.py runs/winprob/soccer --json
    nice -n 19 python bench/winprob_dev.py runs/winprob/soccer --held-out --json
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.winprob.data import EVAL_FRACTIONS, FIT_FRACTIONS, MatchSamples, iter_samples, replay_files
from arena.winprob.evaluate import brier
from arena.winprob.fit import fit_calibrated, fit_team_prior, held_out_priors, training_rows
from arena.winprob.model import kit, with_prior

_SEED = re.compile(r"_seed(\d+)\.mcap$")
EVAL_EVERY = len(FIT_FRACTIONS) // len(EVAL_FRACTIONS)
"""The fit samples 40 states a match, the evaluation 20 (every other one of them)."""


def dev_scores(train: list[MatchSamples], dev: list[MatchSamples], mirror: np.ndarray) -> dict[str, Any]:
    """Each candidate's dev Brier over the baseline's, on all dev matches, mirrors and the rest."""
    kit_module = kit(train[0].game)
    y = np.concatenate([np.full(len(m.ticks[::EVAL_EVERY]), m.label) for m in dev])
    is_mirror = np.concatenate([np.full(len(m.ticks[::EVAL_EVERY]), flag) for m, flag in zip(dev, mirror)])
    baseline = fit_calibrated(*training_rows(train, baseline=True)).numpy
    b = np.concatenate([baseline.probability(m.baseline[::EVAL_EVERY]) for m in dev])
    result: dict[str, Any] = {"fit_matches": len(train), "dev_matches": len(dev), "dev_mirror_matches": int(mirror.sum()),
                              "baseline_brier": round(brier(b, y), 5),
                              "baseline_brier_mirror": round(brier(b[is_mirror], y[is_mirror]), 5),
                              "baseline_brier_other": round(brier(b[~is_mirror], y[~is_mirror]), 5)}
    time_index = tuple(kit_module.FEATURES).index("time_gone")
    prior = fit_team_prior(train) if getattr(kit_module, "TEAM_PRIOR", False) else None
    candidates: dict[str, tuple[str, bool]] = {"state_logistic": ("logistic", False), "state_boosted": ("boosted", False)}
    if prior is not None:
        candidates["prior_boosted"] = ("boosted", True)
    for name, (kind, with_team_prior) in candidates.items():
        priors = held_out_priors(train) if with_team_prior else None
        fitted = fit_calibrated(*training_rows(train, baseline=False, priors=priors, time_index=time_index), kind=kind).numpy
        rows = [m.features[::EVAL_EVERY] for m in dev]
        if with_team_prior and prior is not None:
            rows = [with_prior(r, prior.difference(m.teams), time_index) for r, m in zip(rows, dev)]
        p = np.concatenate([fitted.probability(r) for r in rows])
        result[name] = {part: round(brier(p[mask], y[mask]) / brier(b[mask], y[mask]), 4)
                        for part, mask in (("all", np.ones(len(y), bool)), ("mirror", is_mirror), ("other", ~is_mirror))}
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("data", help="the data folder of one game (it has <scenario>/train/)")
    parser.add_argument("--dev-every", type=int, default=4, help="round r is in the dev split when r %% K == K - 1")
    parser.add_argument("--held-out", action="store_true", help="fit on all of train/, score on test/")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    by_scenario: dict[str, dict[str, list[Any]]] = defaultdict(lambda: defaultdict(list))
    for scenario_dir in sorted(Path(args.data).iterdir()):
        if not (scenario_dir / "train").is_dir():
            continue
        splits = ["train", "test"] if args.held_out else ["train"]
        files = replay_files([scenario_dir / split for split in splits])
        for path, match in zip(files, iter_samples(files, FIT_FRACTIONS)):
            found = _SEED.search(path.name)
            if found is None or not len(match.ticks):
                continue
            if args.held_out:
                dev = path.parent.name == "test"
            else:
                dev = int(found.group(1)) // 1000 % args.dev_every == args.dev_every - 1
            part = by_scenario[match.scenario]
            part["dev" if dev else "train"].append(match)
            if dev:
                part["mirror"].append(match.teams[0] == match.teams[1])
    report = {scenario: dev_scores(parts["train"], parts["dev"], np.array(parts["mirror"], dtype=bool))
              for scenario, parts in sorted(by_scenario.items())}
    if args.json:
        print(json.dumps(report))
        return
    for scenario, figures in report.items():
        print(f"{scenario}: fitted on {figures['fit_matches']} matches, scored on {figures['dev_matches']} "
              f"({figures['dev_mirror_matches']} mirrors); baseline Brier {figures['baseline_brier']} "
              f"(mirrors {figures['baseline_brier_mirror']}, others {figures['baseline_brier_other']})")
        for name, ratios in figures.items():
            if isinstance(ratios, dict):
                print(f"  {name:18} Brier / baseline: all {ratios['all']:.4f}  mirrors {ratios['mirror']:.4f}  "
                      f"others {ratios['other']:.4f}")


if __name__ == "__main__":
    main()
