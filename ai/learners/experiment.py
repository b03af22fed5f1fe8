"""The thesis's experiments: every learner x several seeds on one setting, in parallel workers.

`run_experiment("soccer-4v4-defensive", out)` trains each learner of the setting (the centralized
settings: independent, cg, unary, cgrl; the distributed ones: cgrl, distcgrl, distrel, or the
distributed learners alone, relational against propositional) with each seed through
`ai.learners.train` (so every run is reproducible, checkpointed and resumable), then writes in
`out`: `curves.csv` (every evaluation of every run), `curve.png` (the mean learning curve of each
learner with its 95% confidence band), and `summary.md` / `summary.json` (area under the curve,
final performance with its 95% interval, learned weights, seconds per episode, messages between
agents per tick).  A run that finished is not run again; a killed experiment resumes.
"""

from __future__ import annotations

import csv
import json
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ai.learners.config import CENTRALIZED, LEARNERS, LearnerConfig
from ai.learners.train import TrainSetup, train
from arena.games.base import ArenaError


@dataclass(frozen=True)
class Setting:
    """One experiment of the thesis: a game, a scenario and the opponent the learners face."""

    game: str
    scenario: str
    opponent: str
    episodes: int
    metric: str = "score_diff"
    """The curve's measure: goal difference (soccer) or living-marine difference (RTS)."""
    max_ticks: int | None = None
    """Episode length, if shorter than the scenario's (the budget's own limit wins)."""
    learner_settings: tuple[tuple[str, Any], ...] = ()
    """`LearnerConfig` fields that differ from the defaults, the same for every learner."""
    learners: tuple[str, ...] = CENTRALIZED
    """The learners compared (the default of `run_experiment`)."""


CENTRALIZED_VS_DISTRIBUTED = ("cgrl", "distcgrl", "distrel")
RELATIONAL_VS_PROPOSITIONAL = ("distcgrl", "distrel")


_SOCCER = (("alpha", 0.03), ("alpha_top", 0.03))
"""Soccer's value estimates oscillate with the default steps; these made `cgrl:soccer_4v4`."""
_RTS = (("alpha", 0.05), ("alpha_top", 0.02))
"""Smaller steps than the defaults, the top level's smallest: these made `cgrl:rts_10v10`."""

SETTINGS = {
    "soccer-4v4-random": Setting("soccer", "4v4", "random", 1000, max_ticks=200, learner_settings=_SOCCER),
    "soccer-4v4-defensive": Setting("soccer", "4v4", "defensive", 1500, max_ticks=200, learner_settings=_SOCCER),
    "soccer-4v4-aggressive": Setting("soccer", "4v4", "aggressive", 1500, max_ticks=200, learner_settings=_SOCCER),
    "rts-10v10-aggressive": Setting("rts", "10v10", "aggressive", 800, learner_settings=_RTS),
    "rts-10v13-unpredictable": Setting("rts", "10v13", "unpredictable", 800, learner_settings=_RTS),
    "rts-10v13-aggressive": Setting("rts", "10v13", "aggressive", 800, learner_settings=_RTS),
    "rts-10v13-super": Setting("rts", "10v13_super", "unpredictable", 800, learner_settings=_RTS),
}
_SOCCER_8V8 = {"max_ticks": 200, "learner_settings": _SOCCER}
SETTINGS |= {
    # Distributed [thesis, chapters 5 and 6]: centralized CGRL against DistCGRL and distributed
    # relational TD; then the distributed learners alone, relational against propositional.
    "soccer-8v8-defensive": Setting("soccer", "8v8", "defensive", 1000, **_SOCCER_8V8, learners=CENTRALIZED_VS_DISTRIBUTED),
    "soccer-8v8-aggressive": Setting("soccer", "8v8", "aggressive", 1000, **_SOCCER_8V8, learners=CENTRALIZED_VS_DISTRIBUTED),
    "rts-10v10-unpredictable": Setting("rts", "10v10", "unpredictable", 800, learner_settings=_RTS,
                                       learners=CENTRALIZED_VS_DISTRIBUTED),
    "rts-10v10-aggressive-distributed": Setting("rts", "10v10", "aggressive", 800, learner_settings=_RTS,
                                                learners=CENTRALIZED_VS_DISTRIBUTED),
    "soccer-8v8-relational": Setting("soccer", "8v8", "defensive", 1000, **_SOCCER_8V8, learners=RELATIONAL_VS_PROPOSITIONAL),
    "rts-10v10-relational": Setting("rts", "10v10", "unpredictable", 800, learner_settings=_RTS,
                                    learners=RELATIONAL_VS_PROPOSITIONAL),
}


@dataclass(frozen=True)
class Budget:
    """How much of a setting to run: `full` as the thesis-sized run, `report` (the same with 40% of the
    episodes and half the evaluations, what fits a 2-core machine in a session), `smoke` for CI."""

    episodes: int | None
    """None: the setting's own episode count."""
    evaluations: int
    eval_matches: int
    max_ticks: int | None
    seeds: int
    share: float = 1.0
    """Of the setting's episodes, when `episodes` is None."""


BUDGETS = {
    "full": Budget(None, 20, 20, None, 5),
    "report": Budget(None, 10, 10, None, 5, share=0.4),
    "smoke": Budget(4, 2, 2, 40, 5),
}

# Two-sided 95% Student t quantiles by degrees of freedom (1..30); beyond, the normal 1.96.
_T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def interval95(values: np.ndarray) -> float:
    """Half-width of the 95% confidence interval of the mean of `values`."""
    n = len(values)
    if n < 2:
        return 0.0
    t = _T95[n - 2] if n - 1 <= len(_T95) else 1.96
    return float(t * np.std(values, ddof=1) / math.sqrt(n))


def _run_one(args: tuple[TrainSetup, bool]) -> dict[str, Any]:
    setup, resume = args
    return train(setup, resume=resume)


def run_experiment(name: str, out: str | Path, *, budget: str = "full", workers: int | None = None,
                   learners: tuple[str, ...] | None = None, progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run (or resume) every learner (default: the setting's) x seed of a setting and write its
    curves, plot and summary."""
    if name not in SETTINGS:
        raise ArenaError(f"unknown experiment {name!r} (known: {', '.join(SETTINGS)})")
    if budget not in BUDGETS:
        raise ArenaError(f"unknown budget {budget!r} (known: {', '.join(BUDGETS)})")
    setting, plan = SETTINGS[name], BUDGETS[budget]
    learners = tuple(learners or setting.learners)
    unknown = [learner for learner in learners if learner not in LEARNERS]
    if unknown:
        raise ArenaError(f"unknown learner {unknown[0]!r} (known: {', '.join(LEARNERS)})")
    episodes = plan.episodes or max(1, round(setting.episodes * plan.share))
    out = Path(out)
    jobs = []
    for learner in learners:
        for seed in range(1, plan.seeds + 1):
            folder = out / "runs" / learner / f"seed{seed}"
            setup = TrainSetup(setting.game, setting.scenario, learner, setting.opponent, episodes, seed, folder,
                               eval_every=max(1, episodes // plan.evaluations), eval_matches=plan.eval_matches,
                               max_ticks=plan.max_ticks or setting.max_ticks,
                               learner_config=LearnerConfig(**dict(setting.learner_settings)))
            if (folder / "team.npz").exists():
                continue
            jobs.append((setup, (folder / "run.json").exists()))
    workers = workers or os.cpu_count() or 1
    if jobs:
        context = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=context) as pool:
            futures = {pool.submit(_run_one, job): job[0] for job in jobs}
            for future in as_completed(futures):
                future.result()
                if progress:
                    setup = futures[future]
                    progress(f"{setup.learner} seed {setup.seed} done")
    return summarize(name, out, learners, seeds=plan.seeds)


def summarize(name: str, out: Path, learners: tuple[str, ...], seeds: int) -> dict[str, Any]:
    """Gather every run's curve into curves.csv, curve.png, summary.md and summary.json."""
    setting = SETTINGS[name]
    rows = []
    table = []
    for learner in learners:
        runs = []
        for seed in range(1, seeds + 1):
            folder = out / "runs" / learner / f"seed{seed}"
            state = json.loads((folder / "run.json").read_text())
            meta = json.loads(str(np.load(folder / "team.npz")["meta"]))
            curve = state["curve"]
            runs.append({"curve": curve, "weights": meta["weight_count"],
                         "seconds_per_episode": state["seconds"] / max(1, state["episode"]),
                         "messages_per_tick": np.mean([row.get("messages_per_tick", 0.0) for row in curve])})
            rows += [{"setting": name, "learner": learner, "seed": seed, **row} for row in curve]
        episodes = np.array([row["episode"] for row in runs[0]["curve"]])
        values = np.array([[row[setting.metric] for row in run["curve"]] for run in runs])
        wins = np.array([[row["win_rate"] for row in run["curve"]] for run in runs])
        span = episodes[-1] - episodes[0] if len(episodes) > 1 else 1.0
        auc = np.array([np.trapezoid(v, episodes) / span if len(episodes) > 1 else v[0] for v in values])
        table.append({
            "learner": learner,
            "auc": round(float(auc.mean()), 3), "auc_ci95": round(interval95(auc), 3),
            "final": round(float(values[:, -1].mean()), 3), "final_ci95": round(interval95(values[:, -1]), 3),
            "final_win_rate": round(float(wins[:, -1].mean()), 3),
            "weights": int(runs[0]["weights"]),
            "seconds_per_episode": round(float(np.mean([r["seconds_per_episode"] for r in runs])), 4),
            "messages_per_tick": round(float(np.mean([r["messages_per_tick"] for r in runs])), 2),
            "episodes": episodes.tolist(), "mean": values.mean(axis=0).round(4).tolist(),
            "ci95": [round(interval95(values[:, k]), 4) for k in range(values.shape[1])],
        })
    _write_curves(out / "curves.csv", rows)
    _plot(out / "curve.png", name, setting, table)
    summary = {"experiment": name, "game": setting.game, "scenario": setting.scenario, "opponent": setting.opponent,
               "metric": setting.metric, "seeds": seeds, "learners": table}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "summary.md").write_text(summary_markdown(summary))
    return summary


def summary_markdown(summary: dict[str, Any]) -> str:
    lines = [f"### {summary['experiment']}: {summary['game']} {summary['scenario']} vs {summary['opponent']}",
             "", f"{summary['seeds']} seeds; measure: {summary['metric']} of the greedy policy.", "",
             "| learner | area under curve | final (95% CI) | final win rate | weights | s / episode | messages / tick |",
             "|---|---|---|---|---|---|---|"]
    for row in summary["learners"]:
        lines.append(f"| {row['learner']} | {row['auc']:+.2f} ± {row['auc_ci95']:.2f} | {row['final']:+.2f} ± "
                     f"{row['final_ci95']:.2f} | {row['final_win_rate']:.2f} | {row['weights']} | "
                     f"{row['seconds_per_episode']:.3f} | {row.get('messages_per_tick', 0.0):.1f} |")
    return "\n".join(lines) + "\n"


def _write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _plot(path: Path, name: str, setting: Setting, table: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4.2), dpi=110)
    for row in table:
        episodes, mean, ci = np.array(row["episodes"]), np.array(row["mean"]), np.array(row["ci95"])
        axes.plot(episodes, mean, label=row["learner"])
        axes.fill_between(episodes, mean - ci, mean + ci, alpha=0.2)
    axes.axhline(0, color="grey", linewidth=0.6)
    axes.set_xlabel("training episodes")
    axes.set_ylabel("goal difference" if setting.game == "soccer" else "living marines, own - enemy")
    # Two lines, so that the longer setting names fit the figure's width.
    axes.set_title(f"{name}\ngreedy policy vs {setting.opponent} (mean, 95% band)", fontsize=10)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
