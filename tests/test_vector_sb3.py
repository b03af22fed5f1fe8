"""arena.vector_sb3: SB3's VecEnv over the batched engines (needs the rl extra; required when CI=true)."""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

if any(importlib.util.find_spec(name) is None for name in ("stable_baselines3", "sb3_contrib", "gymnasium")):
    if os.environ.get("CI") == "true":
        pytest.fail("stable-baselines3 or sb3-contrib is not installed, but CI must run the RL tests "
                    "(pip install -e '.[rl]')", pytrace=False)
    pytest.skip(reason="stable-baselines3 and sb3-contrib are not installed (the optional rl extra)",
                allow_module_level=True)

from arena.vector_sb3 import vec_env  # noqa: E402


def test_rows_masks_and_terminal_observations():
    env = vec_env("soccer", "4v4", num_envs=3, opponent="noop", overrides={"max_ticks": 4}, seed=5)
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


def test_seed_restarts_the_lanes_apart():
    env = vec_env("rts", "10v10", num_envs=2, opponent="random", seed=0)
    env.seed(40)
    env.reset()
    assert env.env.batch.seeds.tolist() == [40, 41]


@pytest.mark.slow
@pytest.mark.parametrize("game,scenario", [("rts", "10v10"), ("soccer", "4v4")])
def test_maskable_ppo_trains_through_the_batch_and_never_plays_a_masked_action(game, scenario):
    from sb3_contrib import MaskablePPO

    overrides = {"max_ticks": 60}
    env = vec_env(game, scenario, num_envs=8, opponent="aggressive" if game == "rts" else "random",
                  overrides=overrides, seed=1)
    model = MaskablePPO("MlpPolicy", env, n_steps=32, batch_size=256, n_epochs=1, seed=1, device="cpu")
    model.learn(total_timesteps=3 * env.num_envs * 32)
    assert model.num_timesteps >= 3 * env.num_envs * 32
    assert env.masked_actions_played == 0
