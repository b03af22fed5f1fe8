"""Parameter-shared, action-masked PPO from RLlib on an Arena game (the PettingZoo adapter).

    pip install torch==2.13.0            # PyTorch's CPU build first, on a machine without a GPU
    pip install -e '.[rllib]'
    python examples/rl/rllib_ppo.py --game soccer --scenario 4v4 --opponent defensive --iterations 20
    python examples/rl/rllib_ppo.py --game rts --scenario 10v10 --opponent aggressive --max-ticks 200

Every unit of team 0 is an agent of one shared policy, RLlib's `ActionMaskingTorchRLModule`, so
no action its mask rules out is ever sampled; the script prints each iteration's mean episode
return and, at the end, how many masked actions were played (0) and where the checkpoint is.
See `arena.rl.rllib_ppo_config` for what the config holds.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
from typing import Any

from arena.rl import rllib_masked_actions_played, rllib_ppo_config


def ppo_config(game: str, scenario: str | None, opponent: str | None, *, seed: int = 0, env_runners: int = 1,
               batch: int = 1000, max_ticks: int | None = None, **options: Any) -> Any:
    """The PPO config: `arena.rl.rllib_ppo_config` with small batches (`batch` env steps per
    iteration); a bad game, scenario, opponent or option raises a ValueError here."""
    if max_ticks is not None:
        options["max_ticks"] = max_ticks
    return (
        rllib_ppo_config(game, scenario, opponent, seed=seed, env_runners=env_runners, **options)
        .training(train_batch_size_per_learner=batch, minibatch_size=min(batch, 256), num_epochs=2, lr=3e-4)
    )


def train(config: Any, iterations: int) -> tuple[Any, list[float]]:
    """Build the algorithm and train `iterations` iterations; returns it and each iteration's mean
    episode return (NaN while no episode has ended yet)."""
    algo = config.build_algo()
    rllib_masked_actions_played(algo, reset=True)  # RLlib's env check stepped each env with random actions
    returns = []
    for _ in range(iterations):
        result = algo.train()
        returns.append(float(result["env_runners"].get("episode_return_mean", math.nan)))
    return algo, returns


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--game", default="soccer")
    parser.add_argument("--scenario", default=None)
    parser.add_argument("--opponent", default="random", help="a team spec; 'none' lets the policy play both teams")
    parser.add_argument("--iterations", type=int, default=10)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--env-runners", type=int, default=1, help="RLlib env runners (0: sample in this process)")
    parser.add_argument("--batch", type=int, default=1000, help="env steps per training iteration")
    parser.add_argument("--max-ticks", type=int, default=None, help="shorter matches than the scenario's")
    parser.add_argument("--out", default=None, help="checkpoint folder (default: a new temporary one)")
    args = parser.parse_args(argv)
    if args.iterations < 1 or args.batch < 1:
        parser.error("--iterations and --batch must be >= 1")
    opponent = None if args.opponent.lower() == "none" else args.opponent
    try:
        config = ppo_config(args.game, args.scenario, opponent, seed=args.seed, env_runners=args.env_runners,
                            batch=args.batch, max_ticks=args.max_ticks)
    except ValueError as exc:
        parser.error(str(exc))
    import ray

    ray.init(num_cpus=max(2, args.env_runners + 1), include_dashboard=False, log_to_driver=False)
    try:
        algo, returns = train(config, args.iterations)
        for iteration, value in enumerate(returns, 1):
            print(f"iteration {iteration}: mean episode return {value:.3f}")
        print(f"masked actions played: {rllib_masked_actions_played(algo)}")
        out = os.path.abspath(args.out or tempfile.mkdtemp(prefix="arena-rllib-"))
        algo.save_to_path(out)
        print(f"checkpoint: {out}")
        algo.stop()
    finally:
        ray.shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
