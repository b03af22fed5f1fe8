"""The run-time win-probability model: fitted weights evaluated in plain numpy (no scikit-learn).

A model file (``.npz``, read without pickle) holds one game's models, one per scenario, each for
the exact config it was fitted on (a scenario's config digest is checked: a model of 10 v 10 says
nothing about 10 v 13).  A scenario's model is a calibrated logistic regression over its game
kit's features (`arena/games/<game>/winprob.py`): standardise, a dot product, then the isotonic
calibration map (a piecewise-linear function of the logit).  The same file holds the baseline,
the same kind of model over the kit's baseline features only.

The probability is team 0's expected score: a win counts 1, a draw 1/2, a loss 0 (soccer draws
are common; a probability of winning outright would make the two teams' figures not sum to one).
A finished state gets its result exactly.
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
from typing import Any

import numpy as np

from arena.games import Game, get_game
from arena.games.base import ArenaError

MODEL_FORMAT = "arena-winprob/1"
SHIPPED_DIR = Path(__file__).parent / "models"
"""The shipped models, one file per game: ``models/<game>.npz``."""
_PARTS = ("mean", "scale", "coef", "intercept", "calibration_x", "calibration_y")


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
        parts: dict[str, np.ndarray] = {}
        for part in _PARTS:
            key = f"{prefix}.{part}"
            if key not in arrays:
                raise WinProbError(f"{where}: damaged model file (no {key})")
            value = np.asarray(arrays[key])
            if value.dtype != np.float64 or not np.isfinite(value).all():
                raise WinProbError(f"{where}: damaged model file ({key} is not finite float64 data)")
            parts[part] = value
        if any(parts[p].shape != (width,) for p in ("mean", "scale", "coef")) or (parts["scale"] <= 0).any():
            raise WinProbError(f"{where}: damaged model file ({prefix} does not have {width} features)")
        cx, cy = parts["calibration_x"], parts["calibration_y"]
        if (parts["intercept"].shape != () or cx.ndim != 1 or cx.shape != cy.shape or len(cx) < 1
                or (np.diff(cx) < 0).any() or (np.diff(cy) < 0).any() or (cy < 0).any() or (cy > 1).any()):
            raise WinProbError(f"{where}: damaged model file ({prefix}'s calibration is not a rising map into 0..1)")
        return cls(parts["mean"], parts["scale"], parts["coef"], float(parts["intercept"]), cx, cy)


@dataclass(frozen=True)
class ScenarioModel:
    """The model and the baseline of one scenario, and what they were fitted on."""

    scenario: str
    config_digest: str
    model: Calibrated
    baseline: Calibrated
    fitted_on: dict[str, Any]
    """Matches, samples and draws of the fit (plain data, shown by `describe`)."""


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

    def predictor(self, scenario: str | None, config: Any, game: Game | None = None, baseline: bool = False) -> Predictor:
        """The function state -> team 0's win probability for states of `scenario` with `config`."""
        game = game or get_game(self.rules)
        entry = self.scenario_model(scenario, config, game)
        kit_module = kit(game)
        if baseline:
            return Predictor(game, entry.baseline, kit_module.baseline_features)
        return Predictor(game, entry.model, kit_module.features)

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
            "scenarios": [{"name": n, "config_digest": self.scenarios[n].config_digest,
                           "fitted_on": self.scenarios[n].fitted_on} for n in names],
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
                "scenarios": {n: {"config_digest": s.config_digest, **s.fitted_on} for n, s in sorted(self.scenarios.items())}}


class Predictor:
    """Team 0's win probability for states of one scenario: `predictor(state) -> float`."""

    def __init__(self, game: Game, model: Calibrated, features: Any):
        self.game = game
        self.model = model
        self.features = features

    def __call__(self, state: Any) -> float:
        outcome = self.game.outcome(state)
        if outcome is not None:
            return 0.5 if outcome.winner is None else float(outcome.winner == 0)
        return float(self.model.probability(self.features(state)))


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
    if not isinstance(meta, dict) or meta.get("format") != MODEL_FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise WinProbError(f"{where}: not a win-probability model file of format {MODEL_FORMAT} (found {found!r})")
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
    if features != tuple(kit_module.FEATURES) or baseline != tuple(kit_module.BASELINE_FEATURES):
        raise WinProbError(f"{where}: fitted on other {game.name} features than this Arena computes "
                           f"(arena/games/{game.name}/winprob.py changed since); refit it")
    scenarios: dict[str, ScenarioModel] = {}
    for i, entry in enumerate(scenario_list):
        try:
            name, digest, fitted_on = str(entry["name"]), str(entry["config_digest"]), dict(entry.get("fitted_on") or {})
        except (KeyError, TypeError, ValueError):
            raise WinProbError(f"{where}: damaged model file (scenario entry {i})") from None
        scenarios[name] = ScenarioModel(
            name, digest,
            Calibrated.from_arrays(arrays, f"s{i}.model", len(features), where),
            Calibrated.from_arrays(arrays, f"s{i}.baseline", len(baseline), where),
            fitted_on,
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


def shipped_predictor(game: Game | str, scenario: str | None, config: Any) -> Predictor | None:
    """The shipped model's predictor for a match, or None when Arena ships none for its scenario
    and config (a custom scenario, an override such as --max-ticks): for live views and frames,
    which then go without a probability rather than fail."""
    game = get_game(game) if isinstance(game, str) else game
    try:
        return shipped(game).predictor(scenario, config, game)
    except WinProbError:
        return None


def _short(exc: BaseException) -> str:
    text = " ".join((str(exc) or type(exc).__name__).split())
    return text if len(text) <= 120 else text[:117] + "..."
