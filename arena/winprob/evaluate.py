"""Scoring a win-probability model on held-out replays: Brier, log loss, ECE, AUC, a reliability PNG.

Every match is sampled at `EVAL_FRACTIONS` of its length (20 states, so each match weighs the
same) and the model and its baseline are scored on the same states.  Labels are team 0's score
(1, 1/2, 0): Brier and log loss take a draw as 1/2; the ROC AUC at 25% of a match's length (one
state per match) leaves draws out, since it ranks wins against losses.  The expected calibration
error uses 10 equal-width bins.  Plain numpy, no scikit-learn.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from arena.winprob.data import EVAL_FRACTIONS, QUARTER, MatchSamples, iter_samples
from arena.winprob.model import ScenarioModel, WinProbError, WinProbModel

BINS = 10
TARGETS = {"ece": 0.03, "brier_ratio": 0.8, "auc_25": 0.75}
"""The targets of issue 20: ECE at most, Brier over the baseline's at most, AUC at 25% at least."""
_EPS = 1e-6


def brier(p: np.ndarray, y: np.ndarray) -> float:
    return float(np.mean((p - y) ** 2))


def log_loss(p: np.ndarray, y: np.ndarray) -> float:
    q = np.clip(p, _EPS, 1 - _EPS)
    return float(np.mean(-(y * np.log(q) + (1 - y) * np.log(1 - q))))


def reliability(p: np.ndarray, y: np.ndarray, bins: int = BINS) -> list[dict[str, float]]:
    """Per equal-width bin of p: how many samples, their mean p and their mean label."""
    index = np.minimum((p * bins).astype(np.int64), bins - 1)
    rows = []
    for b in range(bins):
        inside = index == b
        n = int(inside.sum())
        rows.append({"low": b / bins, "high": (b + 1) / bins, "n": n,
                     "mean_p": float(p[inside].mean()) if n else float("nan"),
                     "mean_y": float(y[inside].mean()) if n else float("nan")})
    return rows


def ece(p: np.ndarray, y: np.ndarray, bins: int = BINS) -> float:
    """Expected calibration error: the sample-weighted mean gap between mean p and mean label per bin."""
    total = len(p)
    return float(sum(r["n"] / total * abs(r["mean_p"] - r["mean_y"]) for r in reliability(p, y, bins) if r["n"]))


def roc_auc(p: np.ndarray, y: np.ndarray) -> float | None:
    """The ROC AUC of p for wins (y = 1) against losses (y = 0), draws left out; None without both."""
    keep = (y == 0) | (y == 1)
    p, y = p[keep], y[keep]
    wins, losses = int((y == 1).sum()), int((y == 0).sum())
    if not wins or not losses:
        return None
    # Mann-Whitney U with tied scores given their average rank.
    order = np.argsort(p, kind="mergesort")
    ranks = np.empty(len(p))
    sorted_p = p[order]
    starts = np.flatnonzero(np.r_[True, sorted_p[1:] != sorted_p[:-1]])
    ends = np.r_[starts[1:], len(p)]
    for start, end in zip(starts, ends):
        ranks[order[start:end]] = (start + end + 1) / 2.0
    return float((ranks[y == 1].sum() - wins * (wins + 1) / 2.0) / (wins * losses))


def scores(p: np.ndarray, y: np.ndarray, p_quarter: np.ndarray, y_quarter: np.ndarray) -> dict[str, Any]:
    auc = roc_auc(p_quarter, y_quarter)
    return {"brier": round(brier(p, y), 5), "log_loss": round(log_loss(p, y), 5), "ece": round(ece(p, y), 5),
            "auc_25": None if auc is None else round(auc, 5)}


def evaluate_matches(model: WinProbModel, matches: list[MatchSamples]) -> dict[str, Any]:
    """Scores of the model and its baseline on the matches (all of scenarios the model has)."""
    if not matches:
        raise WinProbError("no matches to evaluate on")
    rows: dict[str, list[np.ndarray]] = defaultdict(list)
    per_scenario: dict[str, dict[str, list[np.ndarray]]] = defaultdict(lambda: defaultdict(list))
    predictors: dict[str, tuple[ScenarioModel, Any]] = {}
    short = 0
    for match in matches:
        if len(match.ticks) != len(EVAL_FRACTIONS):
            short += 1  # under 20 ticks long: no distinct state at each fraction (none at 25%)
            continue
        if match.scenario not in predictors:
            entry = model.scenario_model(match.scenario, match.config, match.game)
            predictors[match.scenario] = (entry, entry.baseline)
        entry, baseline = predictors[match.scenario]
        p = entry.model.probability(entry.inputs(match.features, match.teams))
        b = baseline.probability(match.baseline)
        y = np.full(len(p), match.label)
        for target in (rows, per_scenario[match.scenario]):
            target["p"].append(p)
            target["b"].append(b)
            target["y"].append(y)
            target["pq"].append(p[QUARTER:QUARTER + 1])
            target["bq"].append(b[QUARTER:QUARTER + 1])
            target["yq"].append(y[:1])
    if not rows:
        raise WinProbError("none of the matches is long enough to sample (at least 20 ticks)")

    def summary(data: dict[str, list[np.ndarray]]) -> dict[str, Any]:
        p, b, y = (np.concatenate(data[k]) for k in ("p", "b", "y"))
        pq, bq, yq = (np.concatenate(data[k]) for k in ("pq", "bq", "yq"))
        fitted_scores, baseline_scores = scores(p, y, pq, yq), scores(b, y, bq, yq)
        return {"matches": len(data["yq"]), "samples": len(p), "draws": int((yq == 0.5).sum()),
                "team0_score": round(float(yq.mean()), 4), "model": fitted_scores, "baseline": baseline_scores,
                "brier_ratio": round(fitted_scores["brier"] / baseline_scores["brier"], 4) if baseline_scores["brier"] else None}

    report = {"game": model.game, "model_file": model.source, **summary(rows), "skipped_short": short,
              "scenarios": {name: summary(data) for name, data in sorted(per_scenario.items())}}
    m = report["model"]
    report["targets"] = {
        "ece": {"value": m["ece"], "at_most": TARGETS["ece"], "met": m["ece"] <= TARGETS["ece"]},
        "brier_ratio": {"value": report["brier_ratio"], "at_most": TARGETS["brier_ratio"],
                        "met": report["brier_ratio"] is not None and report["brier_ratio"] <= TARGETS["brier_ratio"]},
        "auc_25": {"value": m["auc_25"], "at_least": TARGETS["auc_25"],
                   "met": m["auc_25"] is not None and m["auc_25"] >= TARGETS["auc_25"]},
    }
    p, b, y = (np.concatenate(rows[k]) for k in ("p", "b", "y"))
    report["reliability"] = {"model": reliability(p, y), "baseline": reliability(b, y)}
    return report


def evaluate_replays(model: WinProbModel, files: Iterable[Any]) -> dict[str, Any]:
    """Read the replays (sampled at `EVAL_FRACTIONS`) and score the model on them."""
    return evaluate_matches(model, list(iter_samples(files, EVAL_FRACTIONS)))


def reliability_png(report: dict[str, Any], path: str | os.PathLike[str]) -> Path:
    """Draw the report's reliability diagram (model and baseline) and sample histogram to a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure, (curve, counts) = plt.subplots(2, 1, figsize=(5.5, 7), height_ratios=[3, 1], sharex=True)
    curve.plot([0, 1], [0, 1], color="0.6", linestyle="--", linewidth=1, label="perfectly calibrated")
    for key, colour in (("model", "tab:blue"), ("baseline", "tab:orange")):
        bins = [r for r in report["reliability"][key] if r["n"]]
        scored = report[key]
        curve.plot([r["mean_p"] for r in bins], [r["mean_y"] for r in bins], marker="o", color=colour,
                   label=f"{key}: ECE {scored['ece']:.3f}, Brier {scored['brier']:.3f}")
        centres = [(r["low"] + r["high"]) / 2 for r in report["reliability"][key]]
        offset = -0.02 if key == "model" else 0.02
        counts.bar([c + offset for c in centres], [r["n"] for r in report["reliability"][key]], width=0.04,
                   color=colour)
    curve.set_ylabel("observed score of team 0 (win 1, draw 1/2)")
    curve.set_title(f"{report['game']}: {report['matches']} held-out matches, {report['samples']} states")
    curve.legend(loc="upper left", fontsize=8)
    curve.set_xlim(0, 1)
    curve.set_ylim(0, 1)
    counts.set_xlabel("predicted win probability of team 0")
    counts.set_ylabel("states")
    figure.tight_layout()
    figure.savefig(path, dpi=100)
    plt.close(figure)
    return path
