"""RLlib on the PettingZoo adapter: `arena.rl.rllib_env`, `rllib_ppo_config` and the example
examples/rl/rllib_ppo.py (the optional ``rllib`` extra; required when CI=true)."""

from __future__ import annotations

import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from arena.testing.skips import missing

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "rl" / "rllib_ppo.py"

try:  # ray's wheel always holds ray.rllib; without the rllib extra's packages it fails to import
    import ray.rllib.algorithms.ppo  # noqa: F401
    import stable_baselines3  # noqa: F401  (arena.rl imports it)
except ImportError as exc:
    missing(f"RLlib does not import ({exc}): the optional rllib extra, pip install -e '.[rllib]'", module=True)

from arena.rl import rllib_env, rllib_ppo_config  # noqa: E402

FIGHT = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 100, 5, 4]},
                    {"count": 10, "unit": "marine", "spawn": [106, 100, 5, 4]}]}
"""Squads within range of each other, so that units die (and get NOOP-only masks) early."""


@pytest.fixture(scope="module")
def ray_local():
    import ray

    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, logging_level="error")
    yield ray
    ray.shutdown()


def load_example():
    spec = importlib.util.spec_from_file_location("rllib_ppo_example", EXAMPLE)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_env_gives_masks_beside_observations_and_counts_masked_actions():
    env = rllib_env({"game": "soccer", "scenario": "4v4", "opponent": "defensive", "seed": 3})
    observations, _ = env.reset()
    assert sorted(observations) == sorted(env.possible_agents) and len(env.possible_agents) == 4
    for agent, obs in observations.items():
        assert env.observation_spaces[agent].contains(obs)
    masks = env.par_env.action_masks()
    assert np.array_equal(np.stack([observations[a]["action_mask"] for a in env.possible_agents]), masks)
    illegal = {a: int(np.flatnonzero(~masks[k])[0]) if not masks[k].all() else 0
               for k, a in enumerate(env.possible_agents)}
    played = int(sum(not masks[k].all() for k in range(4)))
    assert played == 3  # only the ball's holder may shoot or pass
    observations, rewards, terminations, truncations, _ = env.step(illegal)
    assert env.masked_actions_played == played
    env.step({a: float("nan") for a in env.possible_agents})  # no action at all counts too
    assert env.masked_actions_played == played + 4
    assert terminations["__all__"] is False and truncations["__all__"] is False
    assert set(rewards) == set(env.possible_agents)


def test_dead_units_stay_agents_with_noop_only_masks():
    env = rllib_env({"game": "rts", "scenario": "10v10", "opponent": "aggressive", "seed": 3,
                     "config_overrides": FIGHT})
    env.reset()
    for _ in range(40):
        observations, _, terminations, truncations, _ = env.step({a: 0 for a in env.possible_agents})
        dead = [a for a in env.possible_agents if not observations[a]["observations"].any()]
        if dead or terminations["__all__"]:
            break
    assert dead and len(observations) == 10
    assert all(observations[a]["action_mask"].tolist() == [1.0] + [0.0] * 8 for a in dead)


def test_envs_of_other_runners_and_vector_slots_play_other_matches():
    class Context(dict):
        def __init__(self, worker: int, vector: int):
            super().__init__(game="soccer", scenario="4v4", opponent="random", seed=5)
            self.worker_index, self.vector_index = worker, vector

    seeds, seeded = [], []
    for worker, vector in [(0, 0), (1, 0), (0, 1), (0, 0)]:
        env = rllib_env(Context(worker, vector))
        env.reset()
        seeds.append(env.par_env.match_seed)
        env.reset(seed=5 + worker + vector)  # what RLlib gives env `vector` of runner `worker` with seed 5
        seeded.append(env.par_env.match_seed)
    assert len(set(seeds[:3])) == 3 and seeds[3] == seeds[0]
    assert len(set(seeded[:3])) == 3 and seeded[3] == seeded[0]


def test_bad_options_fail_when_the_config_is_made():
    with pytest.raises(ValueError, match="observation is fixed"):
        rllib_ppo_config("soccer", "4v4", "random", observation="dict")
    with pytest.raises(ValueError, match="env_runners"):
        rllib_ppo_config("soccer", "4v4", "random", env_runners=-1)
    with pytest.raises(ValueError, match="reward"):
        rllib_ppo_config("soccer", "4v4", "random", reward="dense")


@pytest.mark.slow  # starts Ray and builds PPO
@pytest.mark.parametrize("game,scenario,opponent,options", [
    ("soccer", "4v4", "defensive", {}),
    ("rts", "10v10", "aggressive", {"config_overrides": FIGHT}),
])
def test_the_example_trains_ppo_with_masks_on_both_games(ray_local, game, scenario, opponent, options):
    from arena.rl import rllib_masked_actions_played

    example = load_example()
    config = example.ppo_config(game, scenario, opponent, seed=1, env_runners=0, batch=200, max_ticks=40, **options)
    algo, returns = example.train(config, iterations=2)
    try:
        assert len(returns) == 2 and all(math.isfinite(value) for value in returns), returns
        assert rllib_masked_actions_played(algo) == 0
        weights = algo.get_module("shared").state_dict()
        assert weights and all(np.isfinite(w).all() for w in map(np.asarray, weights.values()) if w.dtype.kind == "f")
    finally:
        algo.stop()


@pytest.mark.slow  # starts its own Ray with one remote env runner
def test_the_example_runs_as_a_user_runs_it(tmp_path):
    run = subprocess.run(
        [sys.executable, str(EXAMPLE), "--game", "soccer", "--scenario", "4v4", "--iterations", "1", "--batch", "200",
         "--max-ticks", "40", "--env-runners", "1", "--out", str(tmp_path / "checkpoint")],
        cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "iteration 1: mean episode return" in run.stdout and "nan" not in run.stdout
    assert "masked actions played: 0" in run.stdout
    assert (tmp_path / "checkpoint").is_dir() and any((tmp_path / "checkpoint").iterdir())


@pytest.mark.parametrize("args,message", [(["--game", "chess"], "unknown game"),
                                          (["--opponent", "nobody"], "unknown team"),
                                          (["--iterations", "0"], "must be >= 1")])
def test_the_example_rejects_bad_arguments_in_one_line(args, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        load_example().main(args)
    error = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and message in error[-1] and ": error: " in error[-1], error
