"""The compiled batched `aggressive` answers as the team in every lane, compiled and interpreted."""

from __future__ import annotations

import numpy as np
import pytest

from ai.learners import batched_opponents
from ai.registry import make_team
from arena.games import get_game
from arena.games.batch import COMPILED, random_actions
from arena.games.rts.batch import RtsBatch
from arena.match.actions import read_only_observation
from arena.testing.playthrough import CLOSE_SQUADS
from arena.testing.skips import missing

BRAWL = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 100, 5, 4]},
                    {"count": 10, "unit": "marine", "spawn": [106, 100, 5, 4]}]}
"""Two squads packed side by side: crowded cells, blocked moves and early deaths."""


@pytest.mark.parametrize("compiled", [True, False], ids=["compiled", "interpreted"])
def test_the_compiled_rts_aggressive_answers_as_the_team_in_every_lane(compiled, monkeypatch):
    if compiled and not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): the kernel runs "
                "interpreted only")
    if not compiled and COMPILED:  # the kernel's own Python, as ARENA_BATCH_PURE=1 runs it
        monkeypatch.setattr(batched_opponents, "_aggressive_lanes", batched_opponents._aggressive_lanes.py_func)
    game = get_game("rts")
    configs = [game.make_config("10v10", overrides) for overrides in ({}, CLOSE_SQUADS, BRAWL, {"height": 141})]
    batch = RtsBatch(configs * 2, seed=9, auto_reset=True)
    teams = [make_team("aggressive", "rts") for _ in range(2)]
    policy = np.random.default_rng(9)
    compared, moved, held, dead = 0, 0, 0, 0
    for _ in range(60 if compiled else 25):
        for side, team in enumerate(teams):
            batched = batched_opponents.rts_aggressive(batch, side)
            assert batched.shape == (8, 10) and batched.dtype == np.int64
            for lane in range(batch.batch_size):
                view = read_only_observation(game.observe(batch.lane_state(lane), side))
                expected = np.asarray(team.act(view))
                assert batched[lane].tolist() == expected.tolist(), (lane, side)
                compared += 1
                moved += int((expected != 0).sum())
                held += int(((expected == 0) & view["alive"][view["units"]]).sum())
                dead += int((~view["alive"][view["units"]]).sum())
        joint = random_actions(batch, policy, noop_rate=0.5)
        joint[:, :10] = np.where(policy.random((8, 10)) < 0.5, batched_opponents.rts_aggressive(batch, 0),
                                 joint[:, :10])
        batch.step(joint)
    assert compared == (60 if compiled else 25) * 2 * 8
    assert moved and held and dead, (moved, held, dead)  # marching, shooting and dead marines all compared
