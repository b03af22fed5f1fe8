"""Samples for fitting and evaluating: states of recorded matches, their features and the result.

Each match gives states at fixed fractions of its length (so that every match weighs the same,
however long it ran), never its final state (a finished state's probability is its result, known
without a model), each decoded from its own frame (`replay.state_at`) and described by the kit's
functions of a state, the ones a live match's `Predictor` reads.  A match's label is team 0's
score in it: 1 for a win, 1/2 for a draw, 0 for a loss.
"""

from __future__ import annotations

import os
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import replays.reader
from arena.games import Game
from arena.winprob.model import WinProbError, config_digest, kit

FIT_FRACTIONS = tuple(i / 40 for i in range(40))
"""Where fitting samples each match: 40 states, from its first tick up to just before its end."""
EVAL_FRACTIONS = tuple(i / 20 for i in range(20))
"""Where evaluation samples each match: 20 states; `QUARTER` is the one at 25% of its length."""
QUARTER = EVAL_FRACTIONS.index(0.25)


@dataclass(frozen=True)
class MatchSamples:
    """The sampled states of one recorded match, as features."""

    path: str
    game: Game
    scenario: str
    config: object
    config_digest: str
    label: float
    """Team 0's score: 1 win, 0.5 draw, 0 loss."""
    teams: tuple[str, str]
    """The two teams' specs as the header names them (what a team prior reads)."""
    ticks: np.ndarray
    features: np.ndarray
    """One row per sampled tick, the kit's `FEATURES`."""
    baseline: np.ndarray
    """One row per sampled tick, the kit's `BASELINE_FEATURES`."""


def replay_files(sources: Iterable[str | os.PathLike[str]]) -> list[Path]:
    """The replay files named by `sources`: files as they are, folders searched for ``*.mcap``."""
    files: list[Path] = []
    for source in sources:
        path = Path(source)
        if path.is_dir():
            found = sorted(path.rglob("*.mcap"))
            if not found:
                raise WinProbError(f"{path}: no replays (.mcap files) in this folder")
            files += found
        elif path.exists():
            files.append(path)
        else:
            raise WinProbError(f"{path}: no such file or folder")
    return files


def match_samples(path: str | os.PathLike[str], fractions: tuple[float, ...]) -> MatchSamples:
    """Open one replay and sample it at `fractions` of its length (`WinProbError` if it cannot be used)."""
    with replays.reader.open(path) as replay:
        result = replay.result
        if result is None:
            raise WinProbError(f"{path}: the match did not finish (no result), so it cannot be scored")
        winner = result.get("winner", "missing")
        if winner not in (0, 1, None):
            raise WinProbError(f"{path}: the replay's result names no winner (0, 1 or null for a draw)")
        kit_module = kit(replay.game)
        first, last = replay.first_tick, replay.ticks
        ticks = sorted({first + int(f * (last - first)) for f in fractions} - {last}) if last > first else []
        feature_rows, baseline_rows, kept = [], [], []
        for tick in ticks:
            state = replay.state_at(tick)
            if replay.game.is_terminal(state):
                break
            feature_rows.append(kit_module.features(state))
            baseline_rows.append(kit_module.baseline_features(state))
            kept.append(tick)
        scenario = str(replay.header.get("scenario"))
        named = replay.header.get("teams")
        teams = (str(named[0]), str(named[1])) if isinstance(named, list) and len(named) == 2 else ("", "")
        width, base_width = len(kit_module.FEATURES), len(kit_module.BASELINE_FEATURES)
        return MatchSamples(
            path=str(path), game=replay.game, scenario=scenario, config=replay.config,
            config_digest=config_digest(replay.game, replay.config),
            label=0.5 if winner is None else float(winner == 0), teams=teams,
            ticks=np.array(kept, dtype=np.int64),
            features=np.array(feature_rows, dtype=np.float64).reshape(len(kept), width),
            baseline=np.array(baseline_rows, dtype=np.float64).reshape(len(kept), base_width),
        )


def iter_samples(files: Iterable[Path], fractions: tuple[float, ...]) -> Iterator[MatchSamples]:
    """`match_samples` of each file, in order."""
    for path in files:
        yield match_samples(path, fractions)
