"""Fitting win-probability models on recorded matches, with scikit-learn (the `winprob` extra).

Per scenario: the kit's features, then the kit's kind of model (``MODEL``: ``"logistic"`` by
default, or ``"boosted"``), calibrated by isotonic regression on out-of-fold predictions
(`CalibratedClassifierCV`, ``ensemble=False``, folds that keep each match's states together,
`StratifiedGroupKFold`): one model fitted on every match and one calibration map, which
`arena.winprob.model` evaluates in numpy.  A logistic regression reads standardised features
(`StandardScaler`); boosted trees are `HistGradientBoostingClassifier`'s, exported node by node.
A draw enters as half a win and half a loss (two rows of weight 1/2).  The baseline is a
logistic regression on the baseline features.  Only this module imports scikit-learn.

A kit with ``TEAM_PRIOR`` gets a `TeamPrior` per scenario, fitted on the scenario's matches
(Bradley-Terry ratings of the team specs its matches' headers name), and its model reads
the prior's inputs after the kit's features.  Each training match's prior comes from the other
folds' matches (`PRIOR_FOLDS`), so the model learns how far a prior fitted without the match can
be trusted, as it will be on a new match.
"""

from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np

from arena.winprob.data import FIT_FRACTIONS, MatchSamples, iter_samples
from arena.winprob.model import (
    Boosted,
    Calibrated,
    PRIOR_FEATURES,
    Model,
    ScenarioModel,
    TeamPrior,
    WinProbError,
    WinProbModel,
    kit,
    with_prior,
)

FOLDS = 5
PRIOR_FOLDS = 5
"""Training match i's team prior is fitted on the matches of the other folds (fold = i % PRIOR_FOLDS)."""
BOOSTED = {"max_iter": 150, "learning_rate": 0.05, "max_leaf_nodes": 15, "min_samples_leaf": 200,
           "l2_regularization": 1.0, "early_stopping": False}
"""The boosted trees' settings, chosen on training matches held out from the fit (docs/winprob.md)."""


def _sklearn() -> Any:
    try:
        import sklearn  # type: ignore[import-untyped]
    except ImportError:
        raise WinProbError("fitting a win-probability model needs scikit-learn: pip install -e '.[winprob]'") from None
    return sklearn


@dataclass(frozen=True)
class Fitted:
    """A fitted calibrated regression: scikit-learn's objects and their numpy export."""

    numpy: Model
    """What the run time evaluates (no scikit-learn)."""
    mean: np.ndarray
    scale: np.ndarray
    classifier: Any
    """The fitted `CalibratedClassifierCV` on standardised features; None for a constant model."""

    def sklearn_probability(self, x: np.ndarray) -> np.ndarray:
        """scikit-learn's own probability of each row of `x` (to check the numpy export against)."""
        if self.classifier is None:
            return np.full(len(x), float(self.numpy.calibration_y[0]))
        return np.asarray(self.classifier.predict_proba((x - self.mean) / self.scale)[:, 1])


def fit_calibrated(x: np.ndarray, y: np.ndarray, weight: np.ndarray, groups: np.ndarray, seed: int = 0,
                   regularization: float = 1.0, kind: str = "logistic") -> Fitted:
    """A calibrated model of binary `y` on the rows of `x` (rows of one group stay in one fold): a
    logistic regression, or boosted trees with ``kind="boosted"``."""
    _sklearn()
    from sklearn.calibration import CalibratedClassifierCV  # type: ignore[import-untyped]
    from sklearn.ensemble import HistGradientBoostingClassifier  # type: ignore[import-untyped]
    from sklearn.linear_model import LogisticRegression  # type: ignore[import-untyped]
    from sklearn.model_selection import StratifiedGroupKFold  # type: ignore[import-untyped]
    from sklearn.preprocessing import StandardScaler  # type: ignore[import-untyped]

    width = x.shape[1]
    if len(np.unique(y)) < 2:
        # Every match ended the same way: the model is the (smoothed) rate, whatever the state.
        rate = (float(np.dot(weight, y)) + 1.0) / (float(weight.sum()) + 2.0)
        constant = Calibrated(np.zeros(width), np.ones(width), np.zeros(width), 0.0, np.zeros(1), np.array([rate]))
        return Fitted(constant, np.zeros(width), np.ones(width), None)
    # Every training fold must hold both outcomes: as many folds as the rarer outcome has matches.
    folds = min(FOLDS, *(len(np.unique(groups[y == label])) for label in (0, 1)))
    if folds < 2:
        raise WinProbError("fitting needs at least two matches that team 0 won and two it lost (or drew) "
                           "in each scenario")
    if kind == "boosted":
        # Trees split on raw values: no standardising (mean 0, scale 1 keep `sklearn_probability` one path).
        mean, scale = np.zeros(width), np.ones(width)
        estimator: Any = HistGradientBoostingClassifier(**BOOSTED, random_state=seed)
    elif kind == "logistic":
        scaler = StandardScaler().fit(x, sample_weight=weight)
        mean = np.asarray(scaler.mean_, dtype=np.float64)
        scale = np.where(scaler.scale_ > 1e-12, scaler.scale_, 1.0).astype(np.float64)
        estimator = LogisticRegression(C=regularization, max_iter=5000, random_state=seed)
    else:
        raise WinProbError(f"no kind of model {kind!r} (logistic or boosted)")
    standard = (x - mean) / scale
    splits = list(StratifiedGroupKFold(n_splits=folds, shuffle=True, random_state=seed).split(standard, y, groups))
    classifier = CalibratedClassifierCV(estimator, method="isotonic", cv=splits, ensemble=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", category=UserWarning)
        try:
            classifier.fit(standard, y, sample_weight=weight)
        except ValueError as exc:
            raise WinProbError(f"the fit failed: {exc}") from None
    calibrated = classifier.calibrated_classifiers_[0]
    isotonic = calibrated.calibrators[0]
    calibration_x = np.asarray(isotonic.X_thresholds_, dtype=np.float64)
    calibration_y = np.clip(np.asarray(isotonic.y_thresholds_, dtype=np.float64), 0.0, 1.0)
    exported: Model
    if kind == "boosted":
        exported = export_trees(calibrated.estimator, calibration_x, calibration_y)
    else:
        regression = calibrated.estimator
        exported = Calibrated(
            mean=mean, scale=scale,
            coef=np.asarray(regression.coef_[0], dtype=np.float64), intercept=float(regression.intercept_[0]),
            calibration_x=calibration_x, calibration_y=calibration_y,
        )
    return Fitted(exported, mean, scale, classifier)


def export_trees(boosted: Any, calibration_x: np.ndarray, calibration_y: np.ndarray) -> Boosted:
    """A fitted binary `HistGradientBoostingClassifier` as flat node arrays (`Boosted`).

    scikit-learn keeps the trees in ``_predictors`` (one per iteration, each a ``TreePredictor``
    whose ``nodes`` hold feature, threshold, children and leaf value); it has no public export, so
    `tests/winprob` checks the numpy walk against ``predict_proba``.  Each tree's nodes are
    renumbered so that a child comes after its parent and a leaf points at itself.
    """
    features: list[np.ndarray] = []
    thresholds: list[np.ndarray] = []
    lefts: list[np.ndarray] = []
    rights: list[np.ndarray] = []
    values: list[np.ndarray] = []
    roots: list[int] = []
    for (predictor,) in boosted._predictors:
        nodes = predictor.nodes
        if nodes["is_categorical"].any():
            raise WinProbError("boosted trees with categorical splits cannot be exported")
        base = sum(len(f) for f in features)
        # Breadth-first order from the root: children after parents.
        order: list[int] = []
        queue = [0]
        while queue:
            node = queue.pop(0)
            order.append(node)
            if not nodes["is_leaf"][node]:
                queue += [int(nodes["left"][node]), int(nodes["right"][node])]
        place = {old: base + new for new, old in enumerate(order)}
        leaf = nodes["is_leaf"][order]
        features.append(np.where(leaf, 0, nodes["feature_idx"][order]).astype(np.int64))
        thresholds.append(np.where(leaf, 0.0, nodes["num_threshold"][order]).astype(np.float64))
        lefts.append(np.array([place[o] if nodes["is_leaf"][o] else place[int(nodes["left"][o])] for o in order], dtype=np.int64))
        rights.append(np.array([place[o] if nodes["is_leaf"][o] else place[int(nodes["right"][o])] for o in order], dtype=np.int64))
        values.append(np.where(leaf, nodes["value"][order], 0.0).astype(np.float64))
        roots.append(base)
    offset = float(np.asarray(boosted._baseline_prediction).ravel()[0])
    return Boosted(np.array(roots, dtype=np.int64), np.concatenate(features), np.concatenate(thresholds),
                   np.concatenate(lefts), np.concatenate(rights), np.concatenate(values), offset,
                   calibration_x, calibration_y)


def fit_team_prior(matches: list[MatchSamples], seed: int = 0) -> TeamPrior:
    """Bradley-Terry ratings of the matches' teams, centred: a logistic regression of the result
    on +1 for team 0's spec and -1 for team 1's (its intercept, team 0's side, is left to the
    model), a draw as half a win and half a loss."""
    _sklearn()
    from sklearn.linear_model import LogisticRegression  # type: ignore[import-untyped]

    names = sorted({team for match in matches for team in match.teams})
    column = {name: i for i, name in enumerate(names)}
    xs, ys, ws = [], [], []
    for match in matches:
        row = np.zeros(len(names))
        row[column[match.teams[0]]] += 1.0
        row[column[match.teams[1]]] -= 1.0
        for label, weight in ([(1, 0.5), (0, 0.5)] if match.label == 0.5 else [(int(match.label), 1.0)]):
            xs.append(row)
            ys.append(label)
            ws.append(weight)
    if len(set(ys)) < 2:
        return TeamPrior({name: 0.0 for name in names})
    regression = LogisticRegression(C=1.0, max_iter=2000, random_state=seed)
    regression.fit(np.array(xs), np.array(ys), sample_weight=np.array(ws))
    coef = np.asarray(regression.coef_[0], dtype=np.float64)
    return TeamPrior({name: float(value) for name, value in zip(names, coef - coef.mean())})


def held_out_priors(matches: list[MatchSamples]) -> list[float]:
    """Each match's rating difference from a `TeamPrior` fitted on the other folds' matches."""
    differences = [0.0] * len(matches)
    for fold in range(PRIOR_FOLDS):
        inside = [i for i in range(len(matches)) if i % PRIOR_FOLDS == fold]
        others = [m for i, m in enumerate(matches) if i % PRIOR_FOLDS != fold]
        if not inside or not others:
            continue
        prior = fit_team_prior(others)
        for i in inside:
            differences[i] = prior.difference(matches[i].teams)
    return differences


def training_rows(matches: list[MatchSamples], baseline: bool, priors: list[float] | None = None,
                  time_index: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x, y, weight, group) over the matches' samples, a draw as a half-weight win and loss; with
    `priors` (a rating difference per match), the prior's inputs after the features."""
    xs, ys, ws, gs = [], [], [], []
    for group, match in enumerate(matches):
        rows = match.baseline if baseline else match.features
        if priors is not None and not baseline:
            rows = with_prior(rows, priors[group], time_index)
        outcomes = [(1.0, 0.5), (0.0, 0.5)] if match.label == 0.5 else [(match.label, 1.0)]
        for label, weight in outcomes:
            xs.append(rows)
            ys.append(np.full(len(rows), label))
            ws.append(np.full(len(rows), weight))
            gs.append(np.full(len(rows), group))
    return np.concatenate(xs), np.concatenate(ys).astype(np.int64), np.concatenate(ws), np.concatenate(gs)


def fit_matches(matches: list[MatchSamples], scenario: str | None = None) -> WinProbModel:
    """One model per scenario of `matches` (all of one game), or of `scenario` only."""
    if not matches:
        raise WinProbError("no matches to fit on")
    games = {m.game.rules_id for m in matches}
    if len(games) > 1:
        raise WinProbError(f"the replays are of several games ({', '.join(sorted(games))}): fit one model file per game")
    game = matches[0].game
    kit_module = kit(game)
    team_prior = bool(getattr(kit_module, "TEAM_PRIOR", False))
    time_index = tuple(kit_module.FEATURES).index("time_gone") if team_prior else 0
    by_scenario: dict[str, list[MatchSamples]] = defaultdict(list)
    for match in matches:
        by_scenario[match.scenario].append(match)
    if scenario is not None:
        if scenario not in by_scenario:
            raise WinProbError(f"no replays of scenario {scenario!r} (they hold {', '.join(sorted(by_scenario))})")
        by_scenario = {scenario: by_scenario[scenario]}
    scenarios: dict[str, ScenarioModel] = {}
    for name, group in sorted(by_scenario.items()):
        digests = {m.config_digest for m in group}
        if len(digests) > 1:
            raise WinProbError(f"the replays of scenario {name!r} have {len(digests)} different configs "
                               f"(overrides such as --max-ticks): fit them apart")
        group = [m for m in group if len(m.ticks)]
        if len(group) < 2:
            raise WinProbError(f"scenario {name!r}: fitting needs at least two matches that last beyond their first tick")
        prior, priors = None, None
        if team_prior:
            prior, priors = fit_team_prior(group), held_out_priors(group)
        try:
            rows = training_rows(group, baseline=False, priors=priors, time_index=time_index)
            model = fit_calibrated(*rows, kind=getattr(kit(game), "MODEL", "logistic")).numpy
            baseline = fit_calibrated(*training_rows(group, baseline=True)).numpy
            assert isinstance(baseline, Calibrated)  # the baseline is always a logistic regression
        except WinProbError as exc:
            raise WinProbError(f"scenario {name!r} ({len(group)} matches): {exc}") from None
        labels = np.array([m.label for m in group])
        fitted_on = {"matches": len(group), "samples": int(sum(len(m.ticks) for m in group)),
                     "team0_score": round(float(labels.mean()), 4), "draws": int((labels == 0.5).sum())}
        scenarios[name] = ScenarioModel(name, group[0].config_digest, model, baseline, fitted_on, prior, time_index)
    features = tuple(kit_module.FEATURES) + (PRIOR_FEATURES if team_prior else ())
    return WinProbModel(game.name, game.rules_id, features, tuple(kit_module.BASELINE_FEATURES), scenarios)


def fit_replays(files: Iterable[Any], scenario: str | None = None) -> WinProbModel:
    """Read the replays (sampled at `FIT_FRACTIONS`) and fit a model file's worth of models."""
    _sklearn()
    return fit_matches(list(iter_samples(files, FIT_FRACTIONS)), scenario)
