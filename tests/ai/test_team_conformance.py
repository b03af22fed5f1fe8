"""Every built-in team passes the shipped team conformance check on every scenario of its games."""

import sys
from pathlib import Path

import pytest

from ai.registry import list_teams
from arena.testing import ConformanceError, check_team

BUILT_IN = [(e.name, e.game) for e in list_teams() if e.name not in ("process", "human", "bot")]
EXAMPLE_BOT = Path(__file__).resolve().parents[2] / "examples" / "bots" / "nearest_enemy_bot.py"


@pytest.mark.parametrize("name, game", BUILT_IN, ids=[f"{n}-{g}" for n, g in BUILT_IN])
def test_built_in_team_conforms(name, game):
    report = check_team(name, game, seeds=(0,), max_ticks=60)
    assert report["scenarios"] and all(v == "ok" for v in report["scenarios"].values())


def test_the_example_subprocess_bot_conforms():
    check_team(f"process(cmd='{sys.executable} {EXAMPLE_BOT}')", "rts", ["10v10"], seeds=(0,), max_ticks=40)


def test_the_example_bot_folder_conforms_in_the_sandbox(sandbox_host):
    check_team(f"bot(path={EXAMPLE_BOT.parent / 'nearest'})", "rts", ["10v10"], seeds=(0,), max_ticks=40)


@pytest.fixture
def scratch_teams():
    """Teams registered by a test are removed after it."""
    names = []
    yield names.append
    from ai.registry import unregister_team

    for name in names:
        unregister_team(name)


def test_the_check_catches_a_team_that_plays_illegal_actions(scratch_teams):
    from ai.registry import register_team
    from ai.team import Team

    scratch_teams("test_illegal_shooter")

    @register_team("test_illegal_shooter", games=("soccer",))
    class IllegalShooter(Team):
        def act(self, observation):
            return [5] * len(observation["units"])  # SHOOT, legal only for the carrier

    with pytest.raises(ConformanceError, match="illegal action"):
        check_team("test_illegal_shooter", "soccer", ["4v4"], seeds=(0,), max_ticks=10)


def test_the_check_catches_a_nondeterministic_team(scratch_teams):
    import numpy as np

    from ai.registry import register_team
    from ai.team import Team

    scratch_teams("test_unseeded")

    @register_team("test_unseeded", games=("rts",))
    class Unseeded(Team):
        def reset(self, info, seed):
            self.rng = np.random.default_rng()  # ignores its seed

        def act(self, observation):
            return self.rng.integers(0, 9, len(observation["units"]))

    with pytest.raises(ConformanceError, match="different actions"):
        check_team("test_unseeded", "rts", ["10v10"], seeds=(0,), max_ticks=10)
