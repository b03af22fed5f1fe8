"""The SB3 vector envs of `arena.rl` (the optional ``rl`` extra; required when CI=true)."""

from __future__ import annotations

import numpy as np
import pytest

from arena.testing.skips import require_modules

require_modules("stable_baselines3", "sb3_contrib", "pettingzoo", extra="rl", module=True)

from arena.rl import batched_vec_env, vec_env  # noqa: E402

MELEE = {
    "width": 30,
    "height": 20,
    "unit_types": {"marine": {"max_hp": 6, "damage": 6, "range": 16.0, "cooldown": 2}},
    "squads": [
        {"count": 10, "unit": "marine", "spawn": [0, 0, 10, 20]},
        {"count": 10, "unit": "marine", "spawn": [20, 0, 10, 20]},
    ],
}


def _legal_random(env, rng):
    return np.array([rng.choice(np.flatnonzero(row)) for row in env.action_masks()])


def test_shapes_masks_and_auto_reset():
    env = vec_env("soccer", "4v4", "defensive", copies=3, seed=2, max_ticks=20)
    assert env.num_envs == 3 * 4 and env.agents_per_copy == 4
    observations = env.reset()
    assert observations.shape == (12,) + env.observation_space.shape and observations.dtype == np.float32
    assert env.action_masks().shape == (12, env.action_space.n)
    assert np.stack(env.env_method("action_masks")).shape == (12, env.action_space.n)  # what MaskablePPO calls
    assert env.has_attr("action_masks") and env.get_attr("render_mode") == [None] * 12
    rng = np.random.default_rng(0)
    for tick in range(20):
        observations, rewards, dones, infos = env.step(_legal_random(env, rng))
        assert rewards.shape == dones.shape == (12,)
        assert bool(dones.all()) == (tick == 19)
    assert all(info["TimeLimit.truncated"] for info in infos)  # the tick limit is a truncation
    assert all(info["terminal_observation"].shape == env.observation_space.shape for info in infos)
    assert [env.envs[c].game.tick(env.envs[c].game_state) for c in range(3)] == [0, 0, 0]  # restarted
    assert env.masked_actions_played == 0


def test_copies_play_different_matches_and_a_seed_replays_them():
    env = vec_env("rts", "10v10", "random", copies=4, seed=7)
    env.reset()
    seeds = [copy.match_seed for copy in env.envs]
    assert len(set(seeds)) == 4
    first = env.reset()  # later resets go on to new matches
    assert [copy.match_seed for copy in env.envs] != seeds
    env.seed(7)
    again = env.reset()
    assert [copy.match_seed for copy in env.envs] == seeds
    other = vec_env("rts", "10v10", "random", copies=4, seed=7)
    np.testing.assert_array_equal(other.reset(), again)
    assert not np.array_equal(first, again)


def test_dead_agents_stay_with_a_noop_mask_and_an_elimination_terminates():
    env = vec_env("rts", "10v10", "aggressive", copies=1, seed=3, config_overrides=MELEE)
    env.reset()
    rng = np.random.default_rng(1)
    for _ in range(200):
        _, _, dones, infos = env.step(_legal_random(env, rng))
        dead = ~env.envs[0].game.alive(env.envs[0].game_state)[:10]
        if dones.any():
            break
        masks = env.action_masks()
        assert (masks[dead] == np.eye(1, 9, 0, dtype=bool)).all()
    assert dones.all() and not any(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["outcome"]["reason"] == "elimination"


def test_masked_actions_are_counted_and_bad_input_is_refused():
    env = vec_env("soccer", "4v4", "defensive", copies=1, seed=0)
    env.reset()
    masks = env.action_masks()
    illegal = [int(np.flatnonzero(~row)[0]) if (~row).any() else -1 for row in masks]
    env.step(np.array([a if a >= 0 else 0 for a in illegal]))
    assert env.masked_actions_played == sum(a >= 0 for a in illegal) > 0
    with pytest.raises(ValueError, match="expected 4 actions"):
        env.step(np.zeros(3, dtype=np.int64))
    with pytest.raises(ValueError, match="actions must be integers"):
        env.step(np.array(["N", "E", "S", "W"]))
    before = env.masked_actions_played
    env.step(np.array([np.nan, 1.5, np.inf, 0.0]))  # three invalid actions: no-ops, counted
    assert env.masked_actions_played == before + 3
    with pytest.raises(ValueError, match="copies must be"):
        vec_env("rts", copies=0)
    with pytest.raises(ValueError, match="observation is fixed"):
        vec_env("rts", observation="dict")


@pytest.mark.slow
@pytest.mark.parametrize("game, scenario, opponent, overrides", [
    ("rts", "10v10", "aggressive", MELEE),
    ("soccer", "4v4", "defensive", None),
])
def test_maskable_ppo_trains_through_the_factory_and_never_plays_a_masked_action(game, scenario, opponent, overrides):
    import torch
    from sb3_contrib import MaskablePPO
    from sb3_contrib.common.maskable.utils import is_masking_supported

    torch.set_num_threads(1)
    env = vec_env(game, scenario, opponent, copies=2, seed=5, config_overrides=overrides)
    assert is_masking_supported(env)
    model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=128, n_epochs=2, seed=5, verbose=0)
    model.learn(total_timesteps=3_000)
    assert model.num_timesteps >= 3_000
    assert env.masked_actions_played == 0
    # The trained policy's greedy actions with the masks are legal too.
    observations = env.reset()
    actions, _ = model.predict(observations, action_masks=env.action_masks(), deterministic=True)
    assert env.action_masks()[np.arange(env.num_envs), actions].all()


@pytest.mark.slow
def test_plain_ppo_trains_through_the_factory_and_its_masked_actions_are_counted():
    import torch
    from stable_baselines3 import PPO

    torch.set_num_threads(1)
    env = vec_env("soccer", "4v4", "defensive", copies=2, seed=1)
    model = PPO("MlpPolicy", env, n_steps=32, batch_size=64, n_epochs=1, seed=1, verbose=0).learn(512)
    assert model.num_timesteps >= 512
    assert env.masked_actions_played > 0  # without masks it plays shots and passes of non-carriers


@pytest.mark.parametrize("game, scenario, opponent, overrides", [
    ("rts", "10v10", "aggressive", MELEE),
    ("soccer", "4v4", "defensive", {"max_ticks": 40}),
])
def test_torchrl_example_rolls_out_within_the_masks_across_episodes(game, scenario, opponent, overrides):
    require_modules("torchrl", extra="rl")
    import warnings

    from arena.rl import torchrl_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # TorchRL names the PettingZoo version it tested
        env = torchrl_env(game, scenario, opponent, seed=3, config_overrides=overrides)
    assert list(env.group_map) == ["team0"]
    rollout = env.rollout(150, break_when_any_done=False)
    masks, actions = rollout["team0", "action_mask"], rollout["team0", "action"]
    assert masks.shape[:2] == actions.shape == (150, len(env.group_map["team0"]))
    assert masks.gather(-1, actions.unsqueeze(-1)).all()  # every action it drew was legal
    assert rollout["next", "done"].sum() >= 2  # episodes ended and started again
    assert (masks.sum(-1) < masks.shape[-1]).any()  # and the masks did rule actions out
    with pytest.raises(ValueError, match="fixed by arena.rl"):
        torchrl_env(game, scenario, opponent, outcome_info=True)


def test_import_without_stable_baselines3_names_the_extra(monkeypatch):
    import importlib
    import sys

    for name in [m for m in sys.modules if m == "stable_baselines3" or m.startswith("stable_baselines3.")]:
        monkeypatch.setitem(sys.modules, name, None)
    monkeypatch.setitem(sys.modules, "stable_baselines3", None)
    monkeypatch.delitem(sys.modules, "arena.rl")
    with pytest.raises(ImportError, match=r"pip install arena\[rl\]"):
        importlib.import_module("arena.rl")


def test_batched_rows_masks_and_terminal_observations():
    env = batched_vec_env("soccer", "4v4", num_envs=3, opponent="noop", overrides={"max_ticks": 4}, seed=5)
    assert env.num_envs == 12
    obs = env.reset()
    assert obs.shape == (12,) + env.observation_space.shape and obs.dtype == np.float32
    masks = env.action_masks()
    assert masks.shape == (12, env.action_space.n) and masks[:, 0].all()
    assert np.array_equal(np.stack(env.env_method("action_masks")), masks)
    assert env.has_attr("action_masks")
    env.step(np.full(12, 5))  # SHOOT: legal for our carriers only
    assert 0 < env.masked_actions_played == int((~masks[:, 5]).sum())
    for _ in range(3):
        obs, rewards, dones, infos = env.step(np.zeros(12, np.int64))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    assert infos[0]["terminal_observation"].shape == env.observation_space.shape
    assert env.env.batch.seeds.tolist() == [8, 9, 10]


def test_batched_seed_restarts_the_lanes_apart():
    env = batched_vec_env("rts", "10v10", num_envs=2, opponent="random", seed=0)
    env.seed(40)
    env.reset()
    assert env.env.batch.seeds.tolist() == [40, 41]


@pytest.mark.slow
@pytest.mark.parametrize("game,scenario", [("rts", "10v10"), ("soccer", "4v4")])
def test_maskable_ppo_trains_through_the_batch_and_never_plays_a_masked_action(game, scenario):
    from sb3_contrib import MaskablePPO

    overrides = {"max_ticks": 60}
    env = batched_vec_env(game, scenario, num_envs=8, opponent="aggressive" if game == "rts" else "random",
                  overrides=overrides, seed=1)
    model = MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=256, n_epochs=1, seed=1, device="cpu")
    model.learn(total_timesteps=3 * env.num_envs * 32)
    assert model.num_timesteps >= 3 * env.num_envs * 32
    assert env.masked_actions_played == 0
