"""Ready-made environments for Stable-Baselines3, sb3-contrib's MaskablePPO and TorchRL.

    from sb3_contrib import MaskablePPO
    from arena.rl import vec_env
    env = vec_env("soccer", "4v4", opponent="defensive", copies=8, seed=1)
    model = MaskablePPO("MlpPolicy", env, seed=1).learn(20_000)

`vec_env` plays `copies` matches of one scenario side by side, each through the PettingZoo adapter
(`arena.pettingzoo`) with the options RL libraries expect: flat `Box` observations, dead agents
kept with a zero observation and a NOOP-only mask (so every match has a fixed number of agents),
the tick limit reported as a truncation.  Every agent of every copy is one of SB3's environments
(parameter sharing: one policy plays all of them), in the order copy 0's agents, copy 1's, ...;
`num_envs` is copies x agents per match.  A finished match starts its next one on its own, with
SB3's ``terminal_observation`` and ``TimeLimit.truncated`` in the infos.

`action_masks()` gives the legal actions of every environment, which MaskablePPO finds by
itself; plain PPO ignores them (an illegal action is then a no-op, as the rules make it).
`masked_actions_played` counts the actions stepped that the masks of the last observation ruled
out.  Copy c plays the matches derived from (seed, c); `seed(s)` (which SB3 calls with the
model's seed) restarts them from s at the next reset.

`torchrl_env` is the same adapter wrapped in TorchRL's `PettingZooWrapper` (one group per team,
the masks in ``(group, "action_mask")``, random actions of its `rollout` drawn within them).

Needs the ``rl`` extra: ``pip install -e '.[rl]'`` (on a CPU-only machine, install PyTorch's CPU
build first; PyPI's default torch wheel pulls several GB of CUDA libraries).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from typing import Any

import numpy as np

try:
    import gymnasium
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
except ImportError as exc:  # pragma: no cover - exercised by a test that hides the packages
    raise ImportError(
        f"arena.rl needs the optional packages stable-baselines3 and sb3-contrib ({exc}); "
        "install them with: pip install arena[rl]"
    ) from exc

from arena.pettingzoo import ArenaParallelEnv
from arena.seeding import derive_seed

__all__ = ["ArenaVecEnv", "torchrl_env", "vec_env"]

RL_OPTIONS = {"observation": "flat", "dead_agents": "zero", "tick_limit": "truncation"}
"""The adapter options every copy uses."""


def vec_env(
    game: str,
    scenario: str | None = None,
    opponent: str | None = None,
    *,
    copies: int = 8,
    seed: int = 0,
    **options: Any,
) -> "ArenaVecEnv":
    """An SB3 `VecEnv` of `copies` matches of `game` and `scenario` against `opponent` (a team
    spec; None lets the policy play both teams).  `options` go to `arena.pettingzoo.parallel_env`
    (``reward``, ``max_ticks``, ``config_overrides``, ``targeted_holds``, ...)."""
    return ArenaVecEnv(game, scenario, opponent, copies=copies, seed=seed, **options)


def torchrl_env(
    game: str,
    scenario: str | None = None,
    opponent: str | None = None,
    *,
    seed: int = 0,
    **options: Any,
) -> Any:
    """TorchRL's `PettingZooWrapper` over the adapter of `game` and `scenario`, with the options of
    `vec_env` (flat observations, dead agents kept, truncation at the tick limit) and the outcome
    left out of the infos; `options` go to `arena.pettingzoo.parallel_env`.  Needs ``torchrl``."""
    try:
        from torchrl.envs.libs.pettingzoo import PettingZooWrapper
    except ImportError as exc:
        raise ImportError(f"arena.rl.torchrl_env needs torchrl ({exc}); install it with: pip install arena[rl]") from None
    fixed = sorted(set(options) & (set(RL_OPTIONS) | {"outcome_info"}))
    if fixed:
        raise ValueError(f"{fixed[0]} is fixed by arena.rl")
    env = ArenaParallelEnv(game, scenario, opponent, observation="flat", dead_agents="zero", tick_limit="truncation",
                           outcome_info=False, **options)
    return PettingZooWrapper(env=env, use_mask=True, seed=seed)


class ArenaVecEnv(VecEnv):
    """Parameter-shared SB3 vector env over copies of an Arena match (see the module docstring)."""

    def __init__(
        self,
        game: str,
        scenario: str | None = None,
        opponent: str | None = None,
        *,
        copies: int = 8,
        seed: int = 0,
        **options: Any,
    ):
        if isinstance(copies, bool) or not isinstance(copies, int) or copies < 1:
            raise ValueError(f"copies must be an integer >= 1, got {copies!r}")
        fixed = sorted(set(options) & set(RL_OPTIONS))
        if fixed:
            raise ValueError(f"{fixed[0]} is fixed by arena.rl to {RL_OPTIONS[fixed[0]]!r}")
        self.envs = [
            ArenaParallelEnv(game, scenario, opponent, observation="flat", dead_agents="zero", tick_limit="truncation",
                             **options)
            for _ in range(copies)
        ]
        first = self.envs[0]
        self.agents_per_copy = len(first.possible_agents)
        self._base_seed = int(seed)
        self._seed_pending = True
        self._actions = np.zeros(copies * self.agents_per_copy, dtype=np.int64)
        self._masks = np.ones((copies * self.agents_per_copy, first.num_actions), dtype=bool)
        self.masked_actions_played = 0
        """Actions stepped that the masks of the last observation ruled out."""
        super().__init__(
            copies * self.agents_per_copy,
            first.observation_space(first.possible_agents[0]),
            first.action_space(first.possible_agents[0]),
        )

    # -- the loop -------------------------------------------------------------------------------
    def reset(self) -> VecEnvObs:
        """Start a match in every copy: the first reset after construction or `seed` plays the
        matches of (seed, copy); later ones continue each copy's stream of matches."""
        for copy, env in enumerate(self.envs):
            env.reset(seed=derive_seed(self._base_seed, copy) if self._seed_pending else None)
        self._seed_pending = False
        self._masks = np.concatenate([env.action_masks() for env in self.envs])
        return np.concatenate([env._matrix for env in self.envs])

    def step_async(self, actions: np.ndarray) -> None:
        """Take one action per environment.  A NaN, an infinity or a fraction is an invalid action
        (the rules' no-op with an ``invalid_action`` event, counted in `masked_actions_played`);
        a wrong shape or a non-numeric dtype is an error."""
        given = np.asarray(actions)
        if given.size != self.num_envs:
            raise ValueError(f"expected {self.num_envs} actions, got shape {given.shape}")
        given = given.reshape(-1)
        if given.dtype.kind == "f":
            whole = np.isfinite(given) & (given == np.round(given)) & (np.abs(given) < 2**62)
            given = np.where(whole, given, -1).astype(np.int64)
        elif given.dtype.kind not in "iub":
            raise ValueError(f"actions must be integers, got dtype {given.dtype}")
        self._actions = given.astype(np.int64)

    def step_wait(self) -> VecEnvStepReturn:
        actions = self._actions
        in_space = (actions >= 0) & (actions < self._masks.shape[1])
        legal = np.zeros(self.num_envs, dtype=bool)
        legal[in_space] = self._masks[np.flatnonzero(in_space), actions[in_space]]
        self.masked_actions_played += int(np.count_nonzero(~legal))
        per = self.agents_per_copy
        observations, rewards, dones = [], [], []
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for copy, env in enumerate(self.envs):
            matrix, reward, terminated, truncated = env._advance(actions[copy * per:(copy + 1) * per])
            over = env.game.is_terminal(env.game_state)
            if over:
                outcome = env.game.outcome(env.game_state)
                data = outcome.to_data() if outcome is not None else None
                for k in range(per):
                    infos[copy * per + k] = {
                        "terminal_observation": matrix[k],
                        "TimeLimit.truncated": bool(truncated[k]),
                        "outcome": data,
                    }
                env.reset()
                matrix = env._matrix
            observations.append(matrix)
            rewards.append(reward)
            dones.append(np.full(per, over))
        self._masks = np.concatenate([env.action_masks() for env in self.envs])
        return (
            np.concatenate(observations),
            np.concatenate(rewards).astype(np.float32),
            np.concatenate(dones),
            infos,
        )

    def action_masks(self) -> np.ndarray:
        """The legal actions of every environment now, shape (num_envs, actions), bool."""
        return self._masks.copy()

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Restart the copies' matches from `seed` at the next reset (None keeps the current one)."""
        if seed is not None:
            self._base_seed = int(seed)
            self._seed_pending = True
        return [derive_seed(self._base_seed, copy) for copy in range(len(self.envs))]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    # -- SB3's attribute plumbing: an index names an agent of a copy ----------------------------
    def _copies_of(self, indices: VecEnvIndices) -> list[ArenaParallelEnv]:
        return [self.envs[i // self.agents_per_copy] for i in self._get_indices(indices)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "action_masks":
            return [self.action_masks] * len(list(self._get_indices(indices)))
        return [getattr(env, attr_name) for env in self._copies_of(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for env in self._copies_of(indices):
            setattr(env, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "action_masks":  # what MaskablePPO calls: one mask per environment
            masks = self._masks
            return [masks[i].copy() for i in self._get_indices(indices)]
        return [getattr(env, method_name)(*method_args, **method_kwargs) for env in self._copies_of(indices)]

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices
