"""arena.vector: batched RL environments with array observations, masks and auto-reset."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("gymnasium", reason="arena.vector needs gymnasium (the pettingzoo extra)")

from ai.registry import make_team  # noqa: E402
from ai.team import MatchInfo  # noqa: E402
from arena.games import NOOP, InvalidActionError, TickRng, get_game  # noqa: E402
from arena.match.actions import read_only_observation  # noqa: E402
from arena.seeding import derive_seed  # noqa: E402
from arena.testing.playthrough import CLOSE_SQUADS  # noqa: E402
from arena.vector import make  # noqa: E402

BRAWL = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 100, 5, 4]},
                    {"count": 10, "unit": "marine", "spawn": [106, 100, 5, 4]}]}


def random_legal(mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    picks = (rng.random(mask.shape[:2]) * mask.sum(axis=2)).astype(np.int64)
    return (mask.cumsum(axis=2) <= picks[..., None]).sum(axis=2)


@pytest.mark.parametrize("game,scenario,units", [("rts", "10v10", 10), ("soccer", "4v4", 4), ("soccer", "8v8", 8)])
def test_arrays_have_the_batch_and_unit_axes_and_stay_in_bounds(game, scenario, units):
    env = make(game, scenario, num_envs=16, opponent="random", seed=1)
    obs, infos = env.reset()
    assert obs.shape == (16, units, env.single_observation_space.shape[1]) and obs.dtype == np.float32
    assert env.observation_space.contains(obs)
    assert infos["action_mask"].shape == (16, units, env.batch.num_actions)
    rng = np.random.default_rng(0)
    for _ in range(50):
        assert env.action_space.contains(random_legal(infos["action_mask"], rng))
        obs, rewards, terminations, truncations, infos = env.step(random_legal(infos["action_mask"], rng))
        assert env.observation_space.contains(obs)
        assert rewards.shape == terminations.shape == truncations.shape == (16, units)
        assert rewards.dtype == np.float32
        assert (infos["action_mask"] == env.batch.legal_actions()[:, env.units]).all()
        assert not infos["invalid"].any()


@pytest.mark.parametrize("opponent", ["aggressive", "unpredictable"])
def test_an_opponent_plays_exactly_as_in_a_match(opponent):
    """`aggressive` acts over the batch, `unpredictable` (which draws from its seed) lane by lane."""
    game = get_game("rts")
    env = make("rts", "10v10", num_envs=3, opponent=opponent, overrides=CLOSE_SQUADS, seed=20)
    config = env.config
    _, infos = env.reset()
    policy = np.random.default_rng(4)
    states, rngs, teams = [None] * 3, [None] * 3, [make_team(opponent, "rts") for _ in range(3)]

    def start(lane: int, seed: int) -> None:
        states[lane], rngs[lane] = game.initial_state(config, seed), TickRng(seed)
        teams[lane].reset(MatchInfo(game="rts", rules=game.rules_id, scenario="10v10", config=config, team=1,
                                    units=tuple(range(10, 20)), num_actions=9,
                                    action_names=game.action_names(config)), derive_seed(seed, 2))

    for lane in range(3):
        start(lane, 20 + lane)
    ends = 0
    for _ in range(150):
        own = random_legal(infos["action_mask"], policy)
        _, _, terminations, truncations, infos = env.step(own)
        for lane in range(3):
            reply = np.asarray(teams[lane].act(read_only_observation(game.observe(states[lane], 1))))
            joint = np.concatenate([own[lane], reply])
            states[lane], _ = game.step(states[lane], joint, rngs[lane].for_tick(states[lane].tick))
            assert bool(terminations[lane, 0]) == game.is_terminal(states[lane])
            if terminations[lane, 0]:
                ends += 1
                start(lane, int(infos["seed"][lane]))
            assert game.state_hash(env.batch.lane_state(lane)) == game.state_hash(states[lane])
    assert ends >= (3 if opponent == "aggressive" else 0)
    assert bool(env._lane_opponents) == (opponent == "unpredictable")


def test_the_batched_rts_aggressive_answers_as_the_team_in_every_lane():
    from arena.games.batch import random_actions
    from arena.games.rts.batch import RtsBatch
    from arena.vector import rts_aggressive

    game = get_game("rts")
    configs = [game.make_config("10v10", overrides) for overrides in ({}, CLOSE_SQUADS, BRAWL, {"height": 141})]
    batch = RtsBatch(configs * 2, seed=9, auto_reset=True)
    teams = [make_team("aggressive", "rts") for _ in range(2)]
    policy = np.random.default_rng(9)
    compared = 0
    for _ in range(80):
        for side, team in enumerate(teams):
            batched = rts_aggressive(batch, side)
            for lane in range(batch.batch_size):
                view = read_only_observation(game.observe(batch.lane_state(lane), side))
                assert batched[lane].tolist() == np.asarray(team.act(view)).tolist(), (lane, side)
                compared += 1
        joint = random_actions(batch, policy, noop_rate=0.5)
        joint[:, :10] = np.where(policy.random((8, 10)) < 0.5, rts_aggressive(batch, 0), joint[:, :10])
        batch.step(joint)
    assert compared == 80 * 2 * 8


def test_matches_auto_reset_with_the_next_seed_and_truncate_at_the_tick_limit():
    env = make("soccer", "4v4", num_envs=4, opponent="noop", overrides={"max_ticks": 5}, seed=7)
    obs, infos = env.reset()
    for _ in range(5):
        before = obs
        obs, rewards, terminations, truncations, infos = env.step(np.full((4, 4), 2))  # all run east
    assert truncations.all() and not terminations.any()
    assert infos["_final_obs"].all() and not np.array_equal(infos["final_obs"], obs)
    assert infos["seed"].tolist() == [11, 12, 13, 14] and (env.batch.tick == 0).all()
    assert (obs[:, :, -4] == 0).all()  # the tick feature of the new matches
    assert infos["reason"].tolist() == [0] * 4
    assert before.shape == obs.shape


def test_rts_dead_units_are_zero_rows_with_noop_masks_and_terminate_at_the_end():
    env = make("rts", "10v10", num_envs=2, opponent="noop", overrides=BRAWL, seed=3)
    obs, infos = env.reset()
    ended = False
    dead_seen = False
    for _ in range(200):
        alive = env.batch.hp[:, env.units] > 0
        obs, rewards, terminations, truncations, infos = env.step(np.zeros((2, 10), np.int64))
        assert (rewards[~alive] == 0).all()
        if terminations.any():
            lane = int(np.flatnonzero(terminations[:, 0])[0])
            assert terminations[lane].all() and not truncations[lane].any()
            assert infos["winner"][lane] in (-1, 0, 1) and infos["reason"][lane] == 0  # elimination
            ended = True
            break
        dead = env.batch.hp[:, env.units] <= 0
        if dead.any():
            dead_seen = True
            assert (obs[dead] == 0).all()
            masks = infos["action_mask"][dead]
            assert masks[:, 0].all() and not masks[:, 1:].any()
    assert dead_seen and ended


def test_team_rewards_go_to_every_unit_and_local_rewards_to_each():
    team_env = make("rts", "10v10", num_envs=2, opponent="noop", overrides=BRAWL, reward="team", seed=3)
    local_env = make("rts", "10v10", num_envs=2, opponent="noop", overrides=BRAWL, seed=3)
    team_env.reset()
    local_env.reset()
    differed = False
    for _ in range(30):
        alive = team_env.batch.hp[:, :10] > 0
        hp_before = team_env.batch.hp.copy()
        _, team_rewards, *_ = team_env.step(np.zeros((2, 10), np.int64))
        _, local_rewards, *_ = local_env.step(np.zeros((2, 10), np.int64))
        assert team_env.batch.state_hashes() == local_env.batch.state_hashes()
        lost = (hp_before - team_env.batch.hp).astype(np.float64)
        expected = (lost[:, 10:].sum(axis=1) - lost[:, :10].sum(axis=1)) / 40.0
        for lane in range(2):
            if not team_env.batch.done[lane] and team_env.batch.tick[lane]:
                assert np.allclose(team_rewards[lane][alive[lane]], expected[lane])
        assert (team_rewards[~alive] == 0).all()
        differed |= bool((local_rewards != local_rewards[:, :1]).any())
    assert differed


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    def run(seed: int) -> list[np.ndarray]:
        env = make("soccer", "4v4", num_envs=8, opponent="random", seed=seed)
        obs, infos = env.reset()
        rng = np.random.default_rng(0)
        seen = [obs]
        for _ in range(30):
            obs, *_, infos = env.step(random_legal(infos["action_mask"], rng))
            seen.append(obs)
        return seen

    first, again, other = run(5), run(5), run(6)
    assert all(np.array_equal(a, b) for a, b in zip(first, again))
    assert not all(np.array_equal(a, b) for a, b in zip(first, other))


def test_bad_actions():
    env = make("soccer", "4v4", num_envs=3, opponent="noop")
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros((3, 4), np.int64))
    env.reset()
    with pytest.raises(InvalidActionError, match=r"shape \(3, 4\)"):
        env.step(np.zeros((3, 8), np.int64))
    with pytest.raises(InvalidActionError, match="integers"):
        env.step(np.full((3, 4), "x"))
    actions = np.zeros((3, 4))
    actions[1, 2] = np.nan
    *_, infos = env.step(actions)
    assert np.flatnonzero(infos["invalid"].reshape(-1)).tolist() == [1 * 4 + 2]


def test_bad_arguments():
    from arena.games import ConfigError

    with pytest.raises(ConfigError, match="at least 1 lane"):
        make("rts", num_envs=0)
    with pytest.raises(ConfigError, match="reward"):
        make("rts", num_envs=1, reward="dense")
    with pytest.raises(ConfigError, match="team"):
        make("rts", num_envs=1, team=2)
    with pytest.raises(ConfigError, match="unknown game"):
        make("chess", num_envs=1)


def mirrored_data(game_name: str, data: dict, units: np.ndarray, width: int) -> dict:
    """A single-engine state's data mirrored east-west with the teams swapped: unit k of the
    result is unit `units[k]` of `data` (team 1's units first), so team 0 of the result stands
    where team 1 stood, seen in a mirror."""
    mirrored = dict(data)
    order = units.tolist()
    mirrored["x"] = [width - 1 - data["x"][u] for u in order]
    for key in ("y", "hp", "cooldown"):
        if key in data:
            mirrored[key] = [data[key][u] for u in order]
    if game_name == "soccer":
        mirrored["ball_holder"] = order.index(data["ball_holder"])
        mirrored["score"] = data["score"][::-1]
    return mirrored


@pytest.mark.parametrize("game_name,scenario,overrides", [("rts", "10v10", BRAWL), ("soccer", "4v4", {})])
def test_a_mirrored_team_1_sees_what_team_0_sees_of_the_mirrored_match(game_name, scenario, overrides):
    """Over random playouts (RTS: a brawl, with shots and deaths), every lane of a mirrored team-1
    env shows the observations and masks a team-0 env shows of that lane's mirror image."""
    game = get_game(game_name)
    mirrored = make(game_name, scenario, num_envs=4, opponent="random", team=1, mirror=True, overrides=overrides,
                    seed=2)
    plain = make(game_name, scenario, num_envs=4, opponent="random", team=1, overrides=overrides, seed=2)
    reference = make(game_name, scenario, num_envs=4, opponent="noop", team=0, overrides=overrides, seed=0)
    reference.reset()
    obs, infos = mirrored.reset()
    plain_obs, _ = plain.reset()
    policy = np.random.default_rng(3)
    width = mirrored.config.width
    differed = 0
    for _ in range(60):
        for lane in range(4):
            data = game.state_to_data(mirrored.batch.lane_state(lane))
            reference.batch.load_lane(lane, game.state_from_data(reference.config,
                                                                  mirrored_data(game_name, data, mirrored.view_order,
                                                                                width)))
        assert np.array_equal(obs, reference.observations())
        assert np.array_equal(infos["action_mask"], reference.batch.legal_actions()[:, reference.units])
        differed += int(not np.array_equal(obs, plain_obs))
        actions = random_legal(infos["action_mask"], policy)
        obs, _, _, _, infos = mirrored.step(actions)
        plain_obs, *_ = plain.step(mirrored.mirror_actions[actions])
        assert mirrored.batch.state_hashes() == plain.batch.state_hashes()  # the same match, mirrored view
    assert differed == 60


@pytest.mark.parametrize("game_name,scenario", [("rts", "10v10"), ("soccer", "4v4")])
def test_a_mirrored_policys_moves_go_the_mirrored_way_in_the_engine(game_name, scenario):
    env = make(game_name, scenario, num_envs=1, opponent="noop", team=1, mirror=True, seed=4)
    names = env.game.action_names(env.config)
    east, west, north = names.index("E"), names.index("W"), names.index("N")
    assert env.mirror_actions[east] == west and env.mirror_actions[west] == east and env.mirror_actions[north] == north
    _, infos = env.reset()
    batch = env.batch
    occupied = set(zip(batch.x[0].tolist(), batch.y[0].tolist()))
    # A team-1 unit with a free cell to its west (the mirrored view's east) moves there on "E".
    k = next(k for k, u in enumerate(env.units.tolist()) if (batch.x[0, u] - 1, batch.y[0, u]) not in occupied)
    unit = int(env.units[k])
    x, y = int(batch.x[0, unit]), int(batch.y[0, unit])
    assert infos["action_mask"][0, k, east]
    actions = np.full((1, len(env.units)), NOOP, dtype=np.int64)
    actions[0, k] = east
    obs, *_ = env.step(actions)
    assert (int(batch.x[0, unit]), int(batch.y[0, unit])) == (x - 1, y)
    assert obs[0, k, 0] == pytest.approx((env.config.width - 1 - (x - 1)) / (env.config.width - 1))


def test_mirroring_leaves_team_0_as_it_is():
    env, same = make("rts", "10v10", num_envs=2, mirror=True, seed=1), make("rts", "10v10", num_envs=2, seed=1)
    assert not env.mirrored and env.mirror_actions.tolist() == list(range(9))
    assert np.array_equal(env.reset()[0], same.reset()[0])


@pytest.mark.parametrize("game_name,scenario", [("rts", "10v13"), ("soccer", "8v8")])
def test_a_mirrored_team_1_stays_in_bounds_with_the_engines_masks_mapped(game_name, scenario):
    """Also where the teams differ in size (10 v 13): team 1's own units come first."""
    env = make(game_name, scenario, num_envs=4, opponent="random", team=1, mirror=True, seed=6)
    obs, infos = env.reset()
    assert obs.shape == (4, len(env.units), env.observation_size)
    assert env.view_order.tolist() == env.units.tolist() + env.opponent_units.tolist()
    policy = np.random.default_rng(6)
    for _ in range(30):
        engine_masks = env.batch.legal_actions()[:, env.units]
        assert np.array_equal(infos["action_mask"], engine_masks[:, :, env.mirror_actions])
        obs, _, _, _, infos = env.step(random_legal(infos["action_mask"], policy))
        assert env.observation_space.contains(obs) and not infos["invalid"].any()
