"""`arena.vector` for Stable-Baselines3 and sb3-contrib's MaskablePPO: every unit of every lane is
one of SB3's environments, all stepped as one batch.

    from sb3_contrib import MaskablePPO
    from arena.vector_sb3 import vec_env
    env = vec_env("rts", "10v10", num_envs=256, opponent="aggressive", seed=1)
    model = MaskablePPO("MlpPolicy", env, seed=1).learn(100_000)

Parameter sharing: one policy plays the controlled team's units of all lanes, in the order lane
0's units, lane 1's, ...; SB3's `num_envs` is lanes x units.  Observations are the vector env's
rows (flat `Box` in [-1, 1]); `action_masks()` gives each environment's legal actions, which
MaskablePPO finds by itself, and `masked_actions_played` counts the stepped actions the masks
ruled out (plain PPO ignores the masks; such an action is then a no-op, as the rules make it).
A finished match starts its next one in the same step, with SB3's ``terminal_observation`` and
``TimeLimit.truncated`` in the infos of its units; dead RTS units stay environments with a zero
observation, a NOOP-only mask and zero reward until their match ends.

Lane b plays the seeds ``seed + b``, ``seed + b + B``, ...; `seed(s)` (which SB3 calls with the
model's seed) restarts them from s at the next reset.  Needs numba, gymnasium, stable-baselines3
and sb3-contrib (the ``vector`` and ``rl`` extras).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
except ImportError as exc:  # pragma: no cover - exercised where the packages are missing
    raise ImportError(f"arena.vector_sb3 needs stable-baselines3 ({exc}); install it with: pip install arena[rl]") from exc

from arena.vector import ArenaVectorEnv, make

__all__ = ["BatchedVecEnv", "vec_env"]


def vec_env(game: str, scenario: str | None = None, num_envs: int = 64, **kwargs: Any) -> "BatchedVecEnv":
    """A `BatchedVecEnv` over `num_envs` lanes (`kwargs` go to `arena.vector.make`)."""
    return BatchedVecEnv(make(game, scenario, num_envs, **kwargs))


class BatchedVecEnv(VecEnv):
    """An SB3 `VecEnv` of one environment per (lane, unit) over an `ArenaVectorEnv`."""

    def __init__(self, env: ArenaVectorEnv):
        self.env = env
        self.lanes, self.units = env.num_envs, len(env.units)
        rows = env.observation_size
        self.num_envs = self.lanes * self.units
        self.render_mode = None
        super().__init__(self.lanes * self.units, spaces.Box(-1.0, 1.0, (rows,), np.float32),
                         spaces.Discrete(env.batch.num_actions))
        self.masked_actions_played = 0
        """Actions stepped that the masks of the last observation ruled out."""
        self._masks = np.zeros((self.num_envs, env.batch.num_actions), dtype=bool)
        self._actions = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> VecEnvObs:
        """Start every lane's match: from the seed given to `seed` if any, else the env's seed."""
        seed = self._seeds[0]
        obs, infos = self.env.reset(seed=seed)
        self._reset_seeds()
        self._masks = infos["action_mask"].reshape(self.num_envs, -1)
        return obs.reshape(self.num_envs, -1)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions).reshape(-1)
        if actions.shape != (self.num_envs,):
            raise ValueError(f"expected {self.num_envs} actions, got shape {np.shape(actions)}")
        self._actions = actions.astype(np.int64)

    def step_wait(self) -> VecEnvStepReturn:
        actions = self._actions
        in_space = (actions >= 0) & (actions < self._masks.shape[1])
        legal = np.zeros(self.num_envs, dtype=bool)
        legal[in_space] = self._masks[np.flatnonzero(in_space), actions[in_space]]
        self.masked_actions_played += int(np.count_nonzero(~legal))
        obs, rewards, terminations, truncations, infos = self.env.step(actions.reshape(self.lanes, self.units))
        dones = (terminations | truncations).reshape(-1)
        details: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if dones.any():
            final = infos["final_obs"]
            for lane in np.flatnonzero(infos["_final_obs"]).tolist():
                winner = int(infos["winner"][lane])
                for k in range(self.units):
                    details[lane * self.units + k] = {
                        "terminal_observation": final[lane, k],
                        "TimeLimit.truncated": bool(truncations[lane, k]),
                        "winner": None if winner < 0 else winner,
                    }
        self._masks = infos["action_mask"].reshape(self.num_envs, -1)
        return obs.reshape(self.num_envs, -1), rewards.reshape(-1), dones, details

    def action_masks(self) -> np.ndarray:
        """The legal actions of every environment now, shape (num_envs, actions), bool."""
        return self._masks.copy()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Restart the lanes' matches from `seed` at the next reset (None keeps the current one)."""
        if seed is None:
            return self._seeds
        self._seeds = [int(seed)] + [None] * (self.num_envs - 1)
        return [int(seed) + lane for lane in range(self.lanes) for _ in range(self.units)]

    def close(self) -> None:
        self.env.close()

    # -- SB3's per-environment access: every environment is a row of this one object ------------
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        value = getattr(self, attr_name)
        return [value for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        if method_name == "action_masks":
            return [self._masks[i].copy() for i in self._get_indices(indices)]
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
