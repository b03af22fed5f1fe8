"""The run-time win-probability model: fitted models evaluated in plain numpy (no scikit-learn).

A model file (``.npz``, read without pickle) holds one game's models, one per scenario, each for
the exact config it was fitted on (a scenario's config digest is checked: a model of 10 v 10 says
nothing about 10 v 13).  A scenario's model reads its game kit's features
(`arena/games/<game>/winprob.py`) and is one of two kinds, both ending in an isotonic calibration
map (a piecewise-linear function of the model's logit): a logistic regression (`Calibrated`:
standardise, a dot product) or gradient-boosted trees (`Boosted`: every tree walked at once, a
level per step).  The same file holds the baseline, a logistic regression over the kit's baseline
features only.

A kit's features are of a state alone: a `Predictor` reads any state of its match, in any order,
and the match loop (live) and `arena.winprob.data` (a replay's states) compute them with the same
kit functions.

The probability is team 0's expected score: a win counts 1, a draw 1/2, a loss 0 (soccer draws
are common; a probability of winning outright would make the two teams' figures not sum to one).
A finished state gets its result exactly.

A kit may also take a team prior (``TEAM_PRIOR = True``): what the fit's matches say about the two
teams named in the match's header before it starts (`TeamPrior`), given to the model as two more
inputs (`PRIOR_FEATURES`).  A live match and a replay name the same specs, so both give one figure.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from arena.games import Game, get_game
from arena.games.base import ArenaError

MODEL_FORMAT = "arena-winprob/2"
READABLE_FORMATS = ("arena-winprob/1", MODEL_FORMAT)
"""Version 2 adds boosted trees (a scenario's ``kind``); a version-1 file's models are all logistic."""
SHIPPED_DIR = Path(__file__).parent / "models"
"""The shipped models, one file per game: ``models/<game>.npz``."""
_PARTS = ("mean", "scale", "coef", "intercept", "calibration_x", "calibration_y")
_TREE_PARTS = ("roots", "feature", "threshold", "left", "right", "value", "offset", "calibration_x", "calibration_y")
_TREE_INDEX_PARTS = ("roots", "feature", "left", "right")
PRIOR_FEATURES = ("rating_diff", "rating_diff_x_left")
"""The inputs a team prior adds after the kit's features: the rating difference, and that times
the time left (from the kit's ``time_gone`` feature): who the teams are counts for less as the
score comes to say it."""


class WinProbError(ArenaError):
    """A model file or a replay that the win-probability model cannot use: one clear line."""


def kit(game: Game | str) -> ModuleType:
    """A game's win-probability kit, the module ``arena.games.<game>.winprob``."""
    name = game if isinstance(game, str) else game.name
    try:
        return importlib.import_module(f"arena.games.{name}.winprob")
    except ModuleNotFoundError:
        raise WinProbError(f"the game {name!r} has no win-probability kit (arena/games/{name}/winprob.py)") from None


def config_digest(game: Game, config: Any) -> str:
    """A short digest of a config's canonical data: what a scenario's model is fitted for."""
    text = json.dumps(game.config_to_data(config), sort_keys=True, separators=(",", ":"))
    return hashlib.blake2b(text.encode(), digest_size=8).hexdigest()


@dataclass(frozen=True)
class Calibrated:
    """A calibrated logistic regression: ``interp((x - mean) / scale . coef + intercept)``."""

    mean: np.ndarray
    scale: np.ndarray
    coef: np.ndarray
    intercept: float
    calibration_x: np.ndarray
    """The logits at which the isotonic map is known (increasing)."""
    calibration_y: np.ndarray
    """The probability at each of them (non-decreasing)."""
    weights: np.ndarray = field(init=False, repr=False)
    offset: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # Fold the standardisation into the weights: one dot product per evaluation.
        object.__setattr__(self, "weights", self.coef / self.scale)
        object.__setattr__(self, "offset", float(self.intercept - np.dot(self.mean / self.scale, self.coef)))

    def logit(self, features: np.ndarray) -> np.ndarray:
        """The regression's logit of one feature vector, or of each row of a matrix."""
        return features @ self.weights + self.offset

    def probability(self, features: np.ndarray) -> np.ndarray:
        """The calibrated probability of one feature vector (a 0-d array), or of each row."""
        return np.interp(self.logit(features), self.calibration_x, self.calibration_y)

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.{part}": np.asarray(getattr(self, part), dtype=np.float64) for part in _PARTS}

    @classmethod
    def from_arrays(cls, arrays: Any, prefix: str, width: int, where: str) -> Calibrated:
        parts = _read_parts(arrays, prefix, _PARTS, (), where)
        if any(parts[p].shape != (width,) for p in ("mean", "scale", "coef")) or (parts["scale"] <= 0).any():
            raise WinProbError(f"{where}: damaged model file ({prefix} does not have {width} features)")
        if parts["intercept"].shape != ():
            raise WinProbError(f"{where}: damaged model file ({prefix}'s intercept is not one number)")
        _check_calibration(parts["calibration_x"], parts["calibration_y"], where, prefix)
        cx, cy = parts["calibration_x"], parts["calibration_y"]
        return cls(parts["mean"], parts["scale"], parts["coef"], float(parts["intercept"]), cx, cy)


def _read_parts(arrays: Any, prefix: str, names: tuple[str, ...], index_names: tuple[str, ...],
                where: str) -> dict[str, np.ndarray]:
    """A model's arrays from a file: int64 for `index_names`, finite float64 for the others, or
    one line naming the first that is missing or of another kind."""
    parts: dict[str, np.ndarray] = {}
    for part in names:
        key = f"{prefix}.{part}"
        if key not in arrays:
            raise WinProbError(f"{where}: damaged model file (no {key})")
        value = np.asarray(arrays[key])
        kind = np.int64 if part in index_names else np.float64
        if value.dtype != kind or (kind == np.float64 and not np.isfinite(value).all()):
            raise WinProbError(f"{where}: damaged model file ({key} is not finite {kind.__name__} data)")
        parts[part] = value
    return parts


def _check_calibration(cx: np.ndarray, cy: np.ndarray, where: str, prefix: str) -> None:
    if (cx.ndim != 1 or cx.shape != cy.shape or len(cx) < 1 or (np.diff(cx) < 0).any() or (np.diff(cy) < 0).any()
            or (cy < 0).any() or (cy > 1).any()):
        raise WinProbError(f"{where}: damaged model file ({prefix}'s calibration is not a rising map into 0..1)")


@dataclass(frozen=True)
class Boosted:
    """Calibrated gradient-boosted trees: ``interp(offset + sum of each tree's leaf, calibration)``.

    The trees' nodes sit in flat arrays; a node's ``left`` and ``right`` are flat indices, and a
    leaf is a node whose children are itself (so walking ``depth`` levels from every root at once
    ends on each tree's leaf, whatever depth it lies at).  Its ``feature`` and ``threshold`` are
    0 (never read).  A feature goes left when it is at most
    the node's threshold, as in scikit-learn.
    """

    roots: np.ndarray
    """The flat index of each tree's root."""
    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    value: np.ndarray
    """A leaf's contribution to the logit (zero at inner nodes)."""
    offset: float
    calibration_x: np.ndarray
    calibration_y: np.ndarray
    depth: int = field(init=False, repr=False)

    def __post_init__(self) -> None:
        # The deepest leaf: how many levels a walk from the roots takes.
        depth, level = 0, self.roots
        while True:
            inner = level[self.left[level] != level]
            if not len(inner):
                break
            level = np.unique(np.concatenate([self.left[inner], self.right[inner]]))
            depth += 1
        object.__setattr__(self, "depth", depth)

    def logit(self, features: np.ndarray) -> np.ndarray:
        """The trees' logit of one feature vector (a 0-d array), or of each row of a matrix."""
        # Every node's test at once, then each node's next node (itself for a leaf): a walk is
        # one gather per level, for every tree together.
        goes_left = features[..., self.feature] <= self.threshold
        following = np.where(goes_left, self.left, self.right)
        if features.ndim == 1:
            node = self.roots
            for _ in range(self.depth):
                node = following[node]
        else:
            node = np.broadcast_to(self.roots, (len(features), len(self.roots)))
            for _ in range(self.depth):
                node = np.take_along_axis(following, node, axis=1)
        return np.asarray(self.offset + self.value[node].sum(axis=-1))

    def probability(self, features: np.ndarray) -> np.ndarray:
        """The calibrated probability of one feature vector (a 0-d array), or of each row."""
        return np.asarray(np.interp(self.logit(features), self.calibration_x, self.calibration_y))

    def arrays(self, prefix: str) -> dict[str, np.ndarray]:
        return {f"{prefix}.{part}": np.asarray(getattr(self, part), dtype=np.int64 if part in _TREE_INDEX_PARTS else np.float64)
                for part in _TREE_PARTS}

    @classmethod
    def from_arrays(cls, arrays: Any, prefix: str, width: int, where: str) -> Boosted:
        parts = _read_parts(arrays, prefix, _TREE_PARTS, _TREE_INDEX_PARTS, where)
        nodes = len(parts["feature"])
        if (parts["offset"].shape != () or parts["roots"].ndim != 1
                or any(parts[p].shape != (nodes,) for p in ("threshold", "left", "right", "value"))
                or ((parts["feature"] < 0) | (parts["feature"] >= width)).any()
                or any(((parts[p] < 0) | (parts[p] >= nodes)).any() for p in ("roots", "left", "right"))):
            raise WinProbError(f"{where}: damaged model file ({prefix}'s trees do not fit {width} features)")
        # Children come after their parent, except a leaf's (itself): so every walk ends on a leaf.
        index = np.arange(nodes)
        for side in ("left", "right"):
            child = parts[side]
            if ((child <= index) & (child != index)).any():
                raise WinProbError(f"{where}: damaged model file ({prefix}'s trees are not trees)")
        _check_calibration(parts["calibration_x"], parts["calibration_y"], where, prefix)
        return cls(parts["roots"], parts["feature"], parts["threshold"], parts["left"], parts["right"], parts["value"],
                   float(parts["offset"]), parts["calibration_x"], parts["calibration_y"])


Model = Calibrated | Boosted
"""A scenario's fitted model, either kind."""
MODEL_KINDS: dict[str, type[Calibrated] | type[Boosted]] = {"logistic": Calibrated, "boosted": Boosted}


@dataclass(frozen=True)
class TeamPrior:
    """What the fit's matches say about two teams before a match: Bradley-Terry ratings by spec.

    The ratings are centred, so a team the fit never saw (a user's bot) gets 0, the mean team's;
    `difference(teams)` is team 0's rating less team 1's, the input the model reads (team 0's side
    advantage, the same for every pairing, is the model's own to learn from the time and score).
    """

    ratings: dict[str, float]

    def difference(self, teams: Sequence[str] | None) -> float:
        """Team 0's rating less team 1's (None, or a spec the fit never saw: the mean team's 0)."""
        if teams is None or len(teams) != 2:
            return 0.0
        return self.ratings.get(str(teams[0]), 0.0) - self.ratings.get(str(teams[1]), 0.0)

    def to_data(self) -> dict[str, Any]:
        return {"ratings": dict(sorted(self.ratings.items()))}

    @classmethod
    def from_data(cls, data: Any, where: str) -> TeamPrior:
        try:
            ratings = {str(k): float(v) for k, v in dict(data["ratings"]).items()}
        except (KeyError, TypeError, ValueError):
            raise WinProbError(f"{where}: damaged model file (a scenario's team ratings)") from None
        if not np.isfinite(list(ratings.values())).all():
            raise WinProbError(f"{where}: damaged model file (a scenario's team ratings are not finite)")
        return cls(ratings)


def with_prior(features: np.ndarray, difference: float, time_index: int) -> np.ndarray:
    """`features` (one vector or rows) followed by the prior's inputs (`PRIOR_FEATURES`)."""
    left = 1.0 - features[..., time_index:time_index + 1]
    return np.concatenate((features, np.full_like(left, difference), difference * left), axis=-1)


@dataclass(frozen=True)
class ScenarioModel:
    """The model and the baseline of one scenario, and what they were fitted on."""

    scenario: str
    config_digest: str
    model: Calibrated | Boosted
    baseline: Calibrated
    fitted_on: dict[str, Any]
    """Matches, samples and draws of the fit (plain data, shown by `describe`)."""
    prior: TeamPrior | None = None
    """The team prior the model reads after the kit's features (a kit with ``TEAM_PRIOR``), or None."""
    time_index: int = 0
    """Where the kit's ``time_gone`` sits among its features (what the prior is scaled by)."""

    def inputs(self, features: np.ndarray, teams: Sequence[str] | None) -> np.ndarray:
        """The model's inputs: the kit's `features` (a vector or rows), with the prior of `teams`
        after them when the model has one."""
        return features if self.prior is None else with_prior(features, self.prior.difference(teams), self.time_index)


class WinProbModel:
    """One game's win-probability models, by scenario; `predictor(...)` gives the per-state function."""

    def __init__(self, game: str, rules: str, features: tuple[str, ...], baseline_features: tuple[str, ...],
                 scenarios: dict[str, ScenarioModel], source: str = "<memory>"):
        self.game = game
        self.rules = rules
        self.features = features
        self.baseline_features = baseline_features
        self.scenarios = scenarios
        self.source = source

    # -- using it ------------------------------------------------------------------------------
    def scenario_model(self, scenario: str | None, config: Any, game: Game | None = None) -> ScenarioModel:
        """The model of `scenario` with `config`; `WinProbError` if this file has none for them."""
        game = game or get_game(self.rules)
        if game.name != self.game:
            raise WinProbError(f"{self.source}: a win-probability model of {self.game}, not of {game.name}")
        if game.rules_id != self.rules:
            raise WinProbError(f"{self.source}: fitted on rules {self.rules}, not {game.rules_id}")
        entry = self.scenarios.get(str(scenario))
        if entry is None:
            have = ", ".join(sorted(self.scenarios)) or "none"
            raise WinProbError(f"{self.source}: no model of the {game.name} scenario {scenario!r} (it has {have})")
        if entry.config_digest != config_digest(game, config):
            raise WinProbError(f"{self.source}: the model of {scenario!r} was fitted on another config of it "
                               f"(a changed scenario file or an override such as --max-ticks); refit it")
        return entry

    def predictor(self, scenario: str | None, config: Any, game: Game | None = None, baseline: bool = False,
                  teams: Sequence[str] | None = None) -> Predictor:
        """A new `Predictor` of one match of `scenario` with `config` (team 0's win probability)
        between `teams` (the two specs, as the match's header names them; None or a spec the fit
        never saw: the neutral prior)."""
        game = game or get_game(self.rules)
        entry = self.scenario_model(scenario, config, game)
        kit_module = kit(game)
        if baseline:
            return Predictor(game, entry.baseline, kit_module.baseline_features)
        prior = None if entry.prior is None else (entry.prior.difference(teams), entry.time_index)
        return Predictor(game, entry.model, kit_module.features, prior)

    # -- files ---------------------------------------------------------------------------------
    def save(self, path: str | os.PathLike[str]) -> Path:
        """Write the model file (``.npz``; the suffix is added when missing)."""
        path = Path(path)
        if path.suffix != ".npz":
            path = path.with_name(path.name + ".npz")
        names = sorted(self.scenarios)
        meta = {
            "format": MODEL_FORMAT, "game": self.game, "rules": self.rules,
            "features": list(self.features), "baseline_features": list(self.baseline_features),
            "scenarios": [_entry_data(self.scenarios[n]) for n in names],
        }
        arrays: dict[str, np.ndarray] = {"meta": np.array(json.dumps(meta, sort_keys=True))}
        for i, name in enumerate(names):
            arrays.update(self.scenarios[name].model.arrays(f"s{i}.model"))
            arrays.update(self.scenarios[name].baseline.arrays(f"s{i}.baseline"))
        path.parent.mkdir(parents=True, exist_ok=True)
        partial = path.with_name(path.name + ".part")
        with open(partial, "wb") as f:
            np.savez_compressed(f, **arrays)  # type: ignore[arg-type]  # numpy's stubs take the names for flags
        os.replace(partial, path)
        return path

    def describe(self) -> dict[str, Any]:
        """The file's contents as plain data (what `arena winprob info` prints)."""
        return {"source": self.source, "game": self.game, "rules": self.rules, "features": list(self.features),
                "baseline_features": list(self.baseline_features),
                "scenarios": {n: {"config_digest": s.config_digest, "kind": _kind_of(s.model), **s.fitted_on}
                              for n, s in sorted(self.scenarios.items())}}


def _entry_data(entry: ScenarioModel) -> dict[str, Any]:
    """A scenario's metadata in the file (its arrays are saved apart)."""
    data = {"name": entry.scenario, "config_digest": entry.config_digest, "kind": _kind_of(entry.model),
            "fitted_on": entry.fitted_on}
    if entry.prior is not None:
        data["prior"] = entry.prior.to_data()
    return data


def _kind_of(model: Model) -> str:
    return "boosted" if isinstance(model, Boosted) else "logistic"


class Predictor:
    """Team 0's win probability of a state of one match (`predictor(state) -> float`): the kit's
    features of the state, followed by the match's team prior when the model reads one.  Any state
    of the match may be given, in any order."""

    def __init__(self, game: Game, model: Model, describe: Callable[[Any], np.ndarray],
                 prior: tuple[float, int] | None = None):
        self.game = game
        self.model = model
        self.describe = describe
        """The kit's features of a state (``features``, or ``baseline_features`` for the baseline)."""
        self.prior = prior
        """The team prior's rating difference for this match and the ``time_gone`` feature's index, or None."""

    def __call__(self, state: Any) -> float:
        outcome = self.game.outcome(state)
        if outcome is not None:
            return 0.5 if outcome.winner is None else float(outcome.winner == 0)
        features = self.describe(state)
        if self.prior is not None:
            features = with_prior(features, *self.prior)
        return float(self.model.probability(features))


def load(path: str | os.PathLike[str]) -> WinProbModel:
    """Read a model file; `WinProbError` with one line for a missing, damaged or foreign file."""
    path = Path(path)
    where = str(path)
    try:
        with np.load(path, allow_pickle=False) as npz:
            arrays = {key: npz[key] for key in npz.files}
    except FileNotFoundError:
        raise WinProbError(f"{where}: no such file") from None
    except IsADirectoryError:
        raise WinProbError(f"{where}: is a directory, not a model file") from None
    except (OSError, ValueError, EOFError, zipfile.BadZipFile, KeyError) as exc:
        raise WinProbError(f"{where}: not a win-probability model file (damaged or another kind of file: "
                           f"{_short(exc)})") from None
    try:
        meta = json.loads(str(arrays["meta"][()]))
    except (KeyError, ValueError, TypeError, IndexError):
        raise WinProbError(f"{where}: not a win-probability model file (no readable metadata)") from None
    if not isinstance(meta, dict) or meta.get("format") not in READABLE_FORMATS:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise WinProbError(f"{where}: not a win-probability model file of format {' or '.join(READABLE_FORMATS)} "
                           f"(found {found!r})")
    try:
        game = get_game(str(meta["rules"]))
        if game.name != meta["game"]:
            raise WinProbError(f"{where}: damaged model file (rules {meta['rules']} are not of {meta['game']})")
        features, baseline = tuple(meta["features"]), tuple(meta["baseline_features"])
        scenario_list = list(meta["scenarios"])
    except WinProbError:
        raise
    except ArenaError:
        raise WinProbError(f"{where}: fitted on rules {meta.get('rules')!r}, which this Arena does not have") from None
    except (KeyError, TypeError, ValueError):
        raise WinProbError(f"{where}: damaged model file (incomplete metadata)") from None
    kit_module = kit(game)
    kit_features = tuple(kit_module.FEATURES)
    # A file whose models read a team prior names its inputs after the kit's (a file without one still reads).
    has_prior = features == kit_features + PRIOR_FEATURES
    if (features != kit_features and not has_prior) or baseline != tuple(kit_module.BASELINE_FEATURES):
        raise WinProbError(f"{where}: fitted on other {game.name} features than this Arena computes "
                           f"(arena/games/{game.name}/winprob.py changed since); refit it")
    time_index = kit_features.index("time_gone") if has_prior else 0
    scenarios: dict[str, ScenarioModel] = {}
    for i, entry in enumerate(scenario_list):
        try:
            name, digest, fitted_on = str(entry["name"]), str(entry["config_digest"]), dict(entry.get("fitted_on") or {})
            kind = MODEL_KINDS[str(entry.get("kind", "logistic"))]
            prior_data = entry["prior"] if has_prior else None
        except (KeyError, TypeError, ValueError):
            raise WinProbError(f"{where}: damaged model file (scenario entry {i})") from None
        scenarios[name] = ScenarioModel(
            name, digest,
            kind.from_arrays(arrays, f"s{i}.model", len(features), where),
            Calibrated.from_arrays(arrays, f"s{i}.baseline", len(baseline), where),
            fitted_on,
            None if prior_data is None else TeamPrior.from_data(prior_data, where),
            time_index,
        )
    return WinProbModel(game.name, game.rules_id, features, baseline, scenarios, source=where)


def shipped(game: Game | str) -> WinProbModel:
    """The model shipped with Arena for a game (every packaged scenario of it)."""
    name = game if isinstance(game, str) else game.name
    path = SHIPPED_DIR / f"{get_game(name).name}.npz"
    try:
        stat = path.stat()
    except OSError:
        raise WinProbError(f"no shipped win-probability model for {name} ({path} is missing)") from None
    model = _load_once(str(path), stat.st_mtime_ns, stat.st_size)
    if model.game != get_game(name).name:
        raise WinProbError(f"{path}: a win-probability model of {model.game}, not of {get_game(name).name}")
    return model


@functools.lru_cache(maxsize=8)
def _load_once(path: str, mtime_ns: int, size: int) -> WinProbModel:
    """`load`, once per process and version of the file: every match of a scenario with a model
    asks for it (reading and checking the file costs milliseconds, a hundred ticks' evaluations).
    A model is not changed once loaded, so the matches share one."""
    return load(path)


def shipped_predictor(game: Game | str, scenario: str | None, config: Any,
                      teams: Sequence[str] | None = None) -> Predictor | None:
    """The shipped model's predictor for a match between `teams` (the header's specs), or None
    when Arena ships none for its scenario and config (a custom scenario, an override such as
    --max-ticks): for live views and frames, which then go without a probability rather than fail."""
    game = get_game(game) if isinstance(game, str) else game
    try:
        return shipped(game).predictor(scenario, config, game, teams=teams)
    except WinProbError:
        return None


def _short(exc: BaseException) -> str:
    text = " ".join((str(exc) or type(exc).__name__).split())
    return text if len(text) <= 120 else text[:117] + "..."
