"""Ready-made environments for Stable-Baselines3, sb3-contrib's MaskablePPO, TorchRL and RLlib.

Two SB3 vector envs with the same conventions (one environment per agent, one shared policy,
action masks, auto-reset):
- `batched_vec_env`: lanes of the batched engines (`arena.vector`), the fast one;
- `vec_env`: copies of the PettingZoo adapter, whose observations, options (targeted holds,
  rewards, self-play with ``opponent=None``) and every opponent team are those of a match.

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

`batched_vec_env(game, scenario, num_envs=B, opponent=..., seed=...)` does the same over B lanes
of `arena.vector`: SB3's `num_envs` is B x the controlled team's units, lane b plays the seeds
``seed + b``, ``seed + b + B``, ..., and the observations are the vector env's rows (dead RTS
units keep a zero row and a NOOP-only mask until their match ends).

`torchrl_env` is the same adapter wrapped in TorchRL's `PettingZooWrapper` (one group per team,
the masks in ``(group, "action_mask")``, random actions of its `rollout` drawn within them).

`rllib_ppo_config` is RLlib's parameter-shared PPO on the adapter (its new API stack): every agent
plays one policy, RLlib's `ActionMaskingTorchRLModule`, whose observations `rllib_env` gives as
``{"observations": vector, "action_mask": mask}``, so masked actions are never sampled
(examples/rl/rllib_ppo.py; the ``rllib`` extra, which downgrades gymnasium to RLlib's pin).

Needs the ``rl`` extra (which brings numba and gymnasium for the batched one): ``pip install -e '.[rl]'`` (on a CPU-only machine, install PyTorch's CPU
build first; PyPI's default torch wheel pulls several GB of CUDA libraries).
"""

from __future__ import annotations

import functools
from abc import abstractmethod
from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvObs, VecEnvStepReturn
except ImportError as exc:  # pragma: no cover - exercised by a test that hides the packages
    raise ImportError(
        f"arena.rl needs the optional packages stable-baselines3 and sb3-contrib ({exc}); "
        "install them with: pip install arena[rl]"
    ) from exc

from arena.pettingzoo import ArenaParallelEnv
from arena.seeding import derive_seed

if TYPE_CHECKING:
    from arena.vector import ArenaVectorEnv

__all__ = ["ArenaVecEnv", "BatchedVecEnv", "batched_vec_env", "rllib_env", "rllib_masked_actions_played",
           "rllib_ppo_config", "torchrl_env", "vec_env"]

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


def batched_vec_env(game: str, scenario: str | None = None, num_envs: int = 64, **kwargs: Any) -> "BatchedVecEnv":
    """An SB3 `VecEnv` over `num_envs` lanes of the batched engines (`kwargs` go to
    `arena.vector.make`: ``opponent``, ``seed``, ``overrides``, ...)."""
    from arena.vector import make

    return BatchedVecEnv(make(game, scenario, num_envs, **kwargs))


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


class _RowsVecEnv(VecEnv):
    """What both vector envs share: actions checked as SB3 hands them over, the masks MaskablePPO
    reads, a count of masked actions played, and SB3's per-environment access, where every
    environment is a row of one object (`_owners` says whose)."""

    _masks: np.ndarray
    _actions: np.ndarray
    masked_actions_played: int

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
        in_space = (self._actions >= 0) & (self._actions < self._masks.shape[1])
        legal = np.zeros(self.num_envs, dtype=bool)
        legal[in_space] = self._masks[np.flatnonzero(in_space), self._actions[in_space]]
        self.masked_actions_played += int(np.count_nonzero(~legal))

    def action_masks(self) -> np.ndarray:
        """The legal actions of every environment now, shape (num_envs, actions), bool."""
        return self._masks.copy()

    @abstractmethod
    def _owners(self, indices: VecEnvIndices) -> list[Any]:
        """The object each indexed environment is a row of."""

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        if attr_name == "action_masks":
            return [self.action_masks] * len(list(self._get_indices(indices)))
        return [getattr(owner, attr_name) for owner in self._owners(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for owner in {id(owner): owner for owner in self._owners(indices)}.values():
            setattr(owner, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "action_masks":  # what MaskablePPO calls: one mask per environment
            return [self._masks[i].copy() for i in self._get_indices(indices)]
        results: dict[int, Any] = {}  # a method runs once per owner, however many of its rows are named
        answers = []
        for owner in self._owners(indices):
            if id(owner) not in results:
                results[id(owner)] = getattr(owner, method_name)(*method_args, **method_kwargs)
            answers.append(results[id(owner)])
        return answers

    def env_is_wrapped(self, wrapper_class: type[gymnasium.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]

    def _get_indices(self, indices: VecEnvIndices) -> Iterable[int]:
        if indices is None:
            return range(self.num_envs)
        if isinstance(indices, int):
            return [indices]
        return indices


class ArenaVecEnv(_RowsVecEnv):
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

    def step_wait(self) -> VecEnvStepReturn:
        actions = self._actions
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

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Restart the copies' matches from `seed` at the next reset (None keeps the current one)."""
        if seed is not None:
            self._base_seed = int(seed)
            self._seed_pending = True
        return [derive_seed(self._base_seed, copy) for copy in range(len(self.envs))]

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _owners(self, indices: VecEnvIndices) -> list[Any]:
        return [self.envs[i // self.agents_per_copy] for i in self._get_indices(indices)]


class BatchedVecEnv(_RowsVecEnv):
    """An SB3 `VecEnv` of one environment per (lane, unit) over an `arena.vector` env."""

    def __init__(self, env: ArenaVectorEnv):
        self.env = env
        self.lanes, self.units = env.num_envs, len(env.units)
        self.render_mode = None
        super().__init__(self.lanes * self.units, spaces.Box(-1.0, 1.0, (env.observation_size,), np.float32),
                         spaces.Discrete(env.batch.num_actions))
        self.masked_actions_played = 0
        """Actions stepped that the masks of the last observation ruled out."""
        self._masks = np.zeros((self.num_envs, env.batch.num_actions), dtype=bool)
        self._actions = np.zeros(self.num_envs, dtype=np.int64)

    def reset(self) -> VecEnvObs:
        """Start every lane's match: from the seed given to `seed` if any, else the env's seed."""
        obs, infos = self.env.reset(seed=self._seeds[0])
        self._reset_seeds()
        self._masks = infos["action_mask"].reshape(self.num_envs, -1)
        return obs.reshape(self.num_envs, -1)

    def step_wait(self) -> VecEnvStepReturn:
        obs, rewards, terminations, truncations, infos = self.env.step(self._actions.reshape(self.lanes, self.units))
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

    def seed(self, seed: int | None = None) -> Sequence[int | None]:
        """Restart the lanes' matches from `seed` at the next reset (None keeps the current one)."""
        if seed is None:
            return self._seeds
        self._seeds = [int(seed)] + [None] * (self.num_envs - 1)
        return [int(seed) + lane for lane in range(self.lanes) for _ in range(self.units)]

    def close(self) -> None:
        self.env.close()

    def _owners(self, indices: VecEnvIndices) -> list[Any]:
        return [self for _ in self._get_indices(indices)]


# -- RLlib --------------------------------------------------------------------------------------
RLLIB_POLICY = "shared"
"""The one policy every agent of an `rllib_ppo_config` plays (parameter sharing)."""
RLLIB_ENV = "arena"
"""The name `rllib_ppo_config` registers `rllib_env` under with RLlib (``config.environment``)."""


def rllib_env(env_config: Mapping[str, Any]) -> Any:
    """RLlib's `MultiAgentEnv` over the adapter, built from an RLlib ``env_config`` (a dict, or the
    `EnvContext` RLlib hands its env runners): ``game``, ``scenario``, ``opponent``, ``seed`` and
    any option of `arena.pettingzoo.parallel_env` (``max_ticks``, ``reward``, ``config_overrides``,
    ``targeted_holds``, ...).  The env of env runner w, vector index v plays the matches of
    ``derive_seed(seed, w, v)``, and ``reset(seed=s)`` those of ``derive_seed(s, w, v)`` (the
    seeds RLlib gives its envs, ``seed + w + v``, would repeat across runners).

    Every agent's observation is ``{"observations": the flat vector, "action_mask": 0/1 float32}``,
    the layout RLlib's `ActionMaskingTorchRLModule` reads; dead units stay agents with a zero
    observation and a NOOP-only mask, and the tick limit is a truncation.
    `masked_actions_played` counts the actions stepped that the last masks ruled out."""
    return _rllib_env_type()(env_config)


def rllib_ppo_config(game: str, scenario: str | None = None, opponent: str | None = None, *, seed: int = 0,
                     env_runners: int = 1, **options: Any) -> Any:
    """RLlib's `PPOConfig` (new API stack) for parameter-shared, action-masked PPO on `game`:
    every agent plays the one policy `RLLIB_POLICY`, an `ActionMaskingTorchRLModule`, against
    `opponent` (a team spec; None: the policy plays both teams), with `env_runners` env runners
    (0 samples in the driver) and RLlib's seed `seed`.  `options` go to `rllib_env`.  Tune its
    ``.training(...)`` (batch sizes, epochs) and ``.build_algo()`` it.  Needs the ``rllib`` extra."""
    try:
        from ray.rllib.algorithms.ppo import PPOConfig
        from ray.rllib.core.rl_module.multi_rl_module import MultiRLModuleSpec
        from ray.rllib.core.rl_module.rl_module import RLModuleSpec
        # RLlib's masking RLModule ships in its examples package (its core API has none); the
        # rllib extra holds ray to a minor version for that reason.
        from ray.rllib.examples.rl_modules.classes.action_masking_rlm import ActionMaskingTorchRLModule
        from ray.tune.registry import register_env
    except ImportError as exc:
        raise ImportError(f"arena.rl.rllib_ppo_config needs RLlib ({exc}); install it with: pip install arena[rllib]"
                          ) from None
    if isinstance(env_runners, bool) or not isinstance(env_runners, int) or env_runners < 0:
        raise ValueError(f"env_runners must be an integer >= 0, got {env_runners!r}")
    env_config = {"game": game, "scenario": scenario, "opponent": opponent, "seed": int(seed), **options}
    _rllib_env_type()(env_config).close()  # bad options fail here, with the adapter's own message
    register_env(RLLIB_ENV, rllib_env)
    return (
        PPOConfig()  # type: ignore[no-untyped-call]
        .environment(RLLIB_ENV, env_config=env_config)
        .multi_agent(policies={RLLIB_POLICY}, policy_mapping_fn=_shared_policy)
        .rl_module(rl_module_spec=MultiRLModuleSpec(
            rl_module_specs={RLLIB_POLICY: RLModuleSpec(module_class=ActionMaskingTorchRLModule)}))
        .env_runners(num_env_runners=env_runners)
        .debugging(seed=int(seed))
    )


def rllib_masked_actions_played(algo: Any, *, reset: bool = False) -> int:
    """The masked actions played so far by the `rllib_env` envs of every env runner of `algo`
    (an RLlib `Algorithm`); `reset` zeroes the counts after reading them.  RLlib's env check
    steps every new env once with unmasked random actions: zero the counts after
    ``build_algo()`` to count only what the policy played."""
    def count(runner: Any) -> int:
        vector = getattr(runner, "env", None)
        played = 0
        for env in getattr(vector, "envs", None) or []:
            played += env.unwrapped.masked_actions_played
            if reset:
                env.unwrapped.masked_actions_played = 0
        return played

    return int(sum(algo.env_runner_group.foreach_env_runner(count)))


def _whole(action: Any) -> int | None:
    """An action as an int, or None when it is none (a NaN, a fraction, a string, ...)."""
    try:
        value = float(action)
    except (TypeError, ValueError):
        return None
    return int(value) if np.isfinite(value) and value == int(value) else None


def _shared_policy(agent_id: Any, episode: Any, **kwargs: Any) -> str:
    return RLLIB_POLICY


@functools.cache
def _rllib_env_type() -> type:
    """The `MultiAgentEnv` class of `rllib_env`, defined on first use so that `arena.rl` imports
    without ray (RLlib builds its envs inside its env runners, so the class is never pickled)."""
    from ray.rllib.env.multi_agent_env import MultiAgentEnv

    class ArenaRllibEnv(MultiAgentEnv):
        """See `rllib_env`."""

        def __init__(self, env_config: Mapping[str, Any]):
            super().__init__()  # type: ignore[no-untyped-call]
            options = dict(env_config)
            game = options.pop("game")
            scenario, opponent = options.pop("scenario", None), options.pop("opponent", None)
            seed = int(options.pop("seed", 0))
            fixed = sorted(set(options) & (set(RL_OPTIONS) | {"outcome_info"}))
            if fixed:
                raise ValueError(f"{fixed[0]} is fixed by arena.rl")
            self.par_env = ArenaParallelEnv(game, scenario, opponent, observation="flat", dead_agents="zero",
                                            tick_limit="truncation", outcome_info=False, **options)
            self.slot = (int(getattr(env_config, "worker_index", 0)), int(getattr(env_config, "vector_index", 0)))
            """(env runner, vector index): the matches this env plays are derived from it."""
            self.par_env.seed(derive_seed(seed, *self.slot))
            self.possible_agents = list(self.par_env.possible_agents)
            self.agents = list(self.possible_agents)
            inner = self.par_env
            self.observation_spaces = {agent: spaces.Dict({
                "observations": inner.observation_space(agent),
                "action_mask": spaces.Box(0.0, 1.0, (inner.num_actions,), np.float32)}) for agent in inner.possible_agents}
            self.action_spaces = {agent: inner.action_space(agent) for agent in inner.possible_agents}
            self.masked_actions_played = 0
            """Actions stepped that the masks of the last observation ruled out."""
            self._masks = np.ones((len(self.possible_agents), inner.num_actions), dtype=bool)

        def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None
                  ) -> tuple[dict[Any, Any], dict[Any, Any]]:
            # RLlib seeds env i of runner w with seed + w + i, the same for (w + 1, i) as for
            # (w, i + 1): deriving from the slot keeps every env's matches apart.
            match_seed = None if seed is None else derive_seed(seed, *self.slot)
            observations, infos = self.par_env.reset(seed=match_seed, options=options)
            self.agents = list(self.par_env.agents)
            return self._with_masks(observations), infos

        def step(self, action_dict: dict[Any, Any]  # type: ignore[override]  # RLlib's own signature
                 ) -> tuple[dict[Any, Any], dict[Any, Any], dict[Any, Any], dict[Any, Any], dict[Any, Any]]:
            index = {agent: k for k, agent in enumerate(self.possible_agents)}
            for agent, action in action_dict.items():
                value = _whole(action)
                if agent in index and not (value is not None and 0 <= value < self._masks.shape[1]
                                           and self._masks[index[agent], value]):
                    self.masked_actions_played += 1
            observations, rewards, terminations, truncations, infos = self.par_env.step(action_dict)
            self.agents = list(self.par_env.agents)
            terminations["__all__"] = all(terminations.values())
            truncations["__all__"] = all(truncations.values())
            return self._with_masks(observations), rewards, terminations, truncations, infos

        def _with_masks(self, observations: dict[str, np.ndarray]) -> dict[str, Any]:
            self._masks = self.par_env.action_masks()
            masks = self._masks.astype(np.float32)
            rows = {agent: k for k, agent in enumerate(self.possible_agents)}
            return {agent: {"observations": obs, "action_mask": masks[rows[agent]]}
                    for agent, obs in observations.items()}

        def close(self) -> None:
            self.par_env.close()

    return ArenaRllibEnv
