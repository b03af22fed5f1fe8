"""Small recorded matches for the win-probability tests (played once per session, a few seconds)."""

from __future__ import annotations

import itertools
from pathlib import Path

import pytest

from arena.match import TimeBudget
from arena.matches import play_match
from arena.testing.skips import require_modules
from replays import ReplayWriter

RTS_TEAMS = ("scripted", "aggressive", "random", "defensive")
SOCCER_TEAMS = ("scripted", "aggressive", "random", "defensive")


def record(folder: Path, game: str, scenario: str, teams: tuple[str, ...], count: int, **overrides: int) -> Path:
    """Play `count` matches over the ordered pairings of `teams` and write their replays to `folder`."""
    pairs = [p for p in itertools.product(teams, teams) if p[0] != p[1]]
    for seed in range(count):
        pair = pairs[seed % len(pairs)]
        play_match(game, pair, scenario=scenario, seed=seed, budget=TimeBudget(enforce=False),
                   overrides=dict(overrides), sinks=[ReplayWriter(folder, name=f"{scenario}_{seed}", scene_hz=0)])
    return folder


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("winprob")
    return {
        "rts_10v10": record(root / "rts_10v10", "rts", "10v10", RTS_TEAMS, 12),
        "rts_10v13": record(root / "rts_10v13", "rts", "10v13", RTS_TEAMS, 8),
        "rts_10v10_short": record(root / "rts_10v10_short", "rts", "10v10", RTS_TEAMS, 2, max_ticks=60),
        "soccer_4v4": record(root / "soccer_4v4", "soccer", "4v4", SOCCER_TEAMS, 10, max_ticks=150),
    }


@pytest.fixture(scope="session")
def sklearn_needed() -> None:
    """Skip a test without scikit-learn (the `winprob` extra), except under CI=true, where it must run."""
    require_modules("sklearn", extra="winprob")


@pytest.fixture(scope="session")
def fitted(recorded: dict[str, Path], tmp_path_factory: pytest.TempPathFactory, sklearn_needed: None) -> Path:
    """A model file fitted on the recorded RTS 10 v 10 matches."""
    from arena.winprob.data import replay_files
    from arena.winprob.fit import fit_replays

    return fit_replays(replay_files([recorded["rts_10v10"]])).save(tmp_path_factory.mktemp("model") / "rts.npz")
