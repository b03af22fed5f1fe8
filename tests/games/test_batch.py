"""Batched engines: lane for lane equal to the single engine, and the single engine's treatment
of bad input, lane by lane."""

from __future__ import annotations

import os
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from arena.games import ConfigError, InvalidActionError, TickRng, get_game
from arena.games.batch import COMPILED, NOT_OVER, BatchGame, random_actions, verify_against_single_engine
from arena.games.rts.batch import RtsBatch
from arena.games.soccer import SHOOT
from arena.games.soccer.batch import SoccerBatch
from arena.testing.playthrough import CLOSE_SQUADS
from arena.testing.skips import missing

# Two squads of 10 packed within firing range of each other: holding, they fight to the end.
BRAWL = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 100, 5, 4]},
                    {"count": 10, "unit": "marine", "spawn": [106, 100, 5, 4]}]}
ROOT = Path(__file__).resolve().parents[2]
BATCHES: dict[str, type[BatchGame]] = {"rts": RtsBatch, "soccer": SoccerBatch}
SCENARIOS = [(game, scenario) for game in BATCHES for scenario in get_game(game).scenarios()]


def staggered(game: str, scenario: str, ends: tuple[int, ...] = (25, 40, 61, 90)) -> list:
    """Lane configs of one scenario whose matches end at different ticks."""
    return [get_game(game).make_config(scenario, {"max_ticks": end}) for end in ends]


def test_numba_compiles_the_kernels_and_ci_has_it():
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): the kernels run "
                "interpreted, and CI must run them compiled")
    from numba.core.registry import CPUDispatcher

    from arena.games.rts import batch as rts_batch
    from arena.games.soccer import batch as soccer_batch

    assert isinstance(rts_batch._step_lanes, CPUDispatcher) and isinstance(soccer_batch._step_lanes, CPUDispatcher)
    batch = RtsBatch(get_game("rts").make_config(), 2)
    batch.step(np.zeros((2, 20), np.int64))
    assert rts_batch._step_lanes.signatures, "the compiled kernel did not run"


@pytest.mark.parametrize("game,scenario", SCENARIOS, ids=[f"{g}-{s}" for g, s in SCENARIOS])
def test_lanes_equal_the_single_engine_over_random_playouts(game, scenario):
    batch = BATCHES[game](staggered(game, scenario), seed=11, auto_reset=True)
    compared = verify_against_single_engine(batch, 150, policy_seed=1, junk_rate=0.03)
    assert compared == 150 * batch.batch_size
    # Lanes ended at different ticks and started their next seeds.
    assert batch.episodes.tolist() == [1 + 150 // end for end in (25, 40, 61, 90)]
    assert batch.seeds.tolist() == [11 + lane + 4 * (e - 1) for lane, e in enumerate(batch.episodes.tolist())]


def test_rts_lanes_of_several_scenarios_fight_to_elimination_and_stay_over():
    rts = get_game("rts")
    configs = [rts.make_config("10v10", {**BRAWL, "max_ticks": end}) for end in (500, 12, 500, 20)]
    configs[2] = rts.make_config("10v10", {**CLOSE_SQUADS, "max_ticks": 60})
    batch = RtsBatch(configs, seed=2)
    verify_against_single_engine(batch, 80, policy_seed=3, noop_rate=0.9)
    assert batch.done.all()
    reasons = {RtsBatch.REASONS[r] for r in batch.reason.tolist()}
    assert reasons == {"elimination", "max_ticks"}, reasons
    assert len(set(batch.tick.tolist())) == 4


def test_soccer_shots_goals_kick_offs_and_tackles_equal_the_single_engine():
    soccer = get_game("soccer")
    variants = ({}, {"end_on_goal": True}, {"kickoff_jitter": 0, "tackle_p": 0.9}, {"kickoff_jitter": 2, "shoot_range": 8})
    batch = SoccerBatch([soccer.make_config(s, v) for s in ("4v4", "4v4") for v in variants], seed=30, auto_reset=True)

    def shoot_often(policy: np.random.Generator) -> np.ndarray:
        joint = random_actions(batch, policy)
        lanes = np.flatnonzero(policy.random(batch.batch_size) < 0.3)
        joint[lanes, batch.ball_holder[lanes]] = SHOOT
        return joint

    verify_against_single_engine(batch, 300, policy_seed=2, junk_rate=0.02, choose=shoot_often)
    assert batch.episodes[[1, 5]].min() > 1  # end_on_goal lanes scored and restarted
    assert batch.goals[[0, 2, 3, 4, 6, 7]].sum() > 0


def test_mixed_scenarios_with_equal_unit_counts_share_a_batch():
    rts = get_game("rts")
    batch = RtsBatch([rts.make_config("10v13"), rts.make_config("10v13_super")] * 2, seed=5)
    assert len(batch.configs) == 2 and batch.scenario.tolist() == [0, 1, 0, 1]
    verify_against_single_engine(batch, 60, policy_seed=5)


def test_the_interpreted_kernels_equal_the_single_engine_too():
    probe = (
        "from arena.games import get_game\n"
        "from arena.games.batch import COMPILED, verify_against_single_engine\n"
        "from arena.games.rts.batch import RtsBatch\n"
        "from arena.games.soccer.batch import SoccerBatch\n"
        "from arena.testing.playthrough import CLOSE_SQUADS\n"
        "assert not COMPILED\n"
        "rts, soccer = get_game('rts'), get_game('soccer')\n"
        "b = RtsBatch([rts.make_config('10v10', {**CLOSE_SQUADS, 'max_ticks': m}) for m in (15, 30)], seed=1, auto_reset=True)\n"
        "verify_against_single_engine(b, 40, noop_rate=0.5, junk_rate=0.05)\n"
        "b = SoccerBatch([soccer.make_config('4v4', {'max_ticks': m}) for m in (20, 35)], seed=1, auto_reset=True)\n"
        "verify_against_single_engine(b, 60, junk_rate=0.05)\n"
        "print('ok')\n"
    )
    env = {**os.environ, "ARENA_BATCH_PURE": "1", "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", probe], env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0 and out.stdout.strip() == "ok", out.stderr[-2000:]


# -- bad input ------------------------------------------------------------------------------------
@pytest.mark.parametrize("size", [0, -3])
def test_a_batch_needs_at_least_one_lane(size):
    with pytest.raises(ConfigError, match="at least 1 lane"):
        RtsBatch(get_game("rts").make_config("10v10"), size)
    with pytest.raises(ConfigError, match="at least 1 lane"):
        SoccerBatch([])


def test_lanes_of_other_unit_counts_are_refused_naming_the_lane():
    rts = get_game("rts")
    with pytest.raises(ConfigError, match="lane 2"):
        RtsBatch([rts.make_config("10v13"), rts.make_config("10v13"), rts.make_config("10v10")])


def test_configs_of_another_game_and_bad_seeds_are_refused():
    with pytest.raises(ConfigError, match="lane 1: expected a RtsConfig"):
        RtsBatch([get_game("rts").make_config(), get_game("soccer").make_config()])
    for seed in (-1, 1.5, "7", True):
        with pytest.raises(ConfigError, match="seed: must be a non-negative integer"):
            SoccerBatch(get_game("soccer").make_config(), 2, seed=seed)


@pytest.mark.parametrize("game", BATCHES)
def test_actions_of_the_wrong_shape_or_dtype_are_refused(game):
    batch = BATCHES[game](get_game(game).make_config(), 3)
    n = batch.num_units
    for bad in (np.zeros((3, n + 1), np.int64), np.zeros((2, n), np.int64), np.zeros(3 * n, np.int64)):
        with pytest.raises(InvalidActionError, match=r"shape \(3, %d\)" % n):
            batch.step(bad)
    for bad in (np.full((3, n), "a"), np.full((3, n), None, dtype=object), np.zeros((3, n), complex)):
        with pytest.raises(InvalidActionError, match="must be integers"):
            batch.step(bad)
    assert (batch.tick == 0).all()


@pytest.mark.parametrize("game", BATCHES)
def test_nan_and_illegal_actions_in_one_lane_are_no_ops_flagged_there_alone(game):
    single = get_game(game)
    batch = BATCHES[game](single.make_config(), 4, seed=7)
    policy = np.random.default_rng(0)
    joint = random_actions(batch, policy).astype(np.float64)
    joint[1, 0] = np.nan
    joint[1, 2] = np.inf
    joint[2, 1] = batch.num_actions + 5  # out of range for everyone
    joint[3, :] = batch.num_actions - 1  # legal for the soccer carrier only; 8 = NW for marines
    states = [batch.lane_state(lane) for lane in range(4)]
    result = batch.step(joint)
    for lane, state in enumerate(states):
        with np.errstate(invalid="ignore"):  # the single engine's cast of NaN warns
            expected, events = single.step(state, joint[lane], TickRng(7 + lane).for_tick(0))
        flagged = sorted(e["unit"] for e in events if e["type"] == "invalid_action")
        assert np.flatnonzero(result.invalid[lane]).tolist() == flagged
        assert single.state_hash(batch.lane_state(lane)) == single.state_hash(expected)
    assert np.flatnonzero(result.invalid[1]).tolist() == [0, 2]
    assert np.flatnonzero(result.invalid[2]).tolist() == [1]
    assert not result.invalid[0].any()


@pytest.mark.parametrize("game", BATCHES)
def test_strict_mode_names_the_lane_and_moves_no_lane(game):
    batch = BATCHES[game](get_game(game).make_config(), 4, seed=7, strict=True)
    before = batch.state_hashes()
    joint = np.zeros((4, batch.num_units), np.int64)
    joint[2, 3] = -1
    with pytest.raises(InvalidActionError, match=r"^lane 2: unit 3: action -1: action out of range"):
        batch.step(joint)
    assert batch.state_hashes() == before and (batch.tick == 0).all()
    joint[2, 3] = 0
    batch.step(joint)
    assert (batch.tick == 1).all()


def test_a_finished_lane_stays_terminal_and_ignores_its_actions():
    soccer = get_game("soccer")
    batch = SoccerBatch([soccer.make_config("4v4", {"max_ticks": 3}), soccer.make_config("4v4")], seed=0)
    for _ in range(3):
        batch.step(np.zeros((2, 8), np.int64))
    assert batch.done.tolist() == [True, False] and batch.winner[1] == NOT_OVER
    frozen = batch.state_hashes()[0]
    result = batch.step(np.full((2, 8), 99, np.int64))
    assert batch.state_hashes()[0] == frozen and batch.tick.tolist() == [3, 4]
    assert not result.invalid[0].any() and result.invalid[1].all() and not result.ended.any()
    assert soccer.is_terminal(batch.lane_state(0)) and batch.lane_state(0).outcome.reason == "max_ticks"


# -- memory -----------------------------------------------------------------------------------
def test_1024_rts_10v10_lanes_take_at_most_50_mb():
    config = get_game("rts").make_config("10v10")
    tracemalloc.start()
    try:
        batch = RtsBatch(config, 1024)
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert batch.memory_bytes() <= held
    assert held <= 50 * 2 ** 20, f"{held / 2 ** 20:.1f} MiB"


def test_the_check_catches_a_lane_that_drifts():
    batch = SoccerBatch(get_game("soccer").make_config("4v4"), 3, seed=0)

    class Drifting(SoccerBatch):
        def _step(self, joint, result):
            super()._step(joint, result)
            self.goals[1, 0] += 1

    drifting = Drifting(get_game("soccer").make_config("4v4"), 3, seed=0)
    verify_against_single_engine(batch, 5)
    with pytest.raises(AssertionError, match="lane 1 .*state hash"):
        verify_against_single_engine(drifting, 5)
