"""A PettingZoo `ParallelEnv` over any Arena game: one agent per unit.

    from arena.pettingzoo import parallel_env
    env = parallel_env("rts", "10v10", opponent="random")
    observations, infos = env.reset(seed=7)
    observations, rewards, terminations, truncations, infos = env.step({a: 0 for a in env.agents})

Agents are named ``team{t}_{k}`` (k counts the units of team t in unit-id order).  Without an
`opponent` both teams' units are agents; with one (any team spec string, e.g. ``"random"``) only
team 0's units are agents and the opponent plays team 1.

Observations are ``{"observation": float32 vector, "action_mask": int8 vector}``, or with
``observation="flat"`` the float32 vector alone (a `Box`), its mask then in
``infos[agent]["action_mask"]``, `action_mask(agent)` and `action_masks()` (every mask is in the
infos in both modes).  The vector is built generically from ``game.observe(state, team)``, key by
key in sorted order, so it works for every game whose `observe` follows the contract (numeric
scalars and arrays; per-unit arrays have one entry per unit id):

* booleans become 0/1;
* a unit-team array (``unit_team`` or any key ending in ``_team``) becomes "same team as the
  observer" flags (in the spectator view: the raw 0/1 team);
* a key ``k`` with a ``max_k`` companion becomes ``k / max_k``; ``x``/``*_x`` and ``y``/``*_y``
  are divided by the map's ``width``/``height``; ``tick`` by the config's ``max_ticks``
  (all three clipped to [0, 1]);
* a scalar key ending in ``holder``, ``carrier`` or ``owner`` (a unit id, or -1/None for
  nobody) becomes a one-hot over the units;
* any other number ``v`` (a count with no known maximum, such as a cooldown or a score) is divided
  by a fixed scale ``s = max(1, max |value|)`` over the game's initial state and squashed,
  ``u / (1 + |u|)`` with ``u = v / s``, into (-1, 1) (a constant such as ``max_hp`` becomes 0.5);
* strings and None are skipped, and so are ``units``, ``mask``, ``team``, ``game`` and the
  ``width``/``height`` divisors.

Each agent's vector ends with an "is me" one-hot over all units and its own team (0 or 1).
Every bound of the spaces is finite.  `state()` is the spectator view (``observe(state, None)``)
flattened by the same rules.

Deaths: by default (``dead_agents="remove"``) a unit's agent is terminated on the step it dies and
leaves `agents`.  With ``dead_agents="zero"`` it stays until the game ends: from the step it dies
on, a zero observation, a NOOP-only mask and zero reward (RL libraries that need a fixed set of
agents, as SuperSuit's `black_death_v3` gives, without losing the masks).

The end: when the game ends every remaining agent is terminated.  The game's own ``max_ticks`` end
(which the `max_ticks` argument overrides) decides the winner like any other end, so by default it
is a termination; ``tick_limit="truncation"`` reports it as a truncation instead (the time-limit
convention of Gymnasium and SB3, which then bootstrap the value of the last state).

RTS targeted holds: ``targeted_holds=K`` adds K actions, ``9 + k`` = hold and fire at the k-th
nearest living enemy in range (by the rules' own order: nearest, then lowest hp, then lowest id),
played as the rules' encoded hold ``TARGETED_HOLD + unit``; the mask allows ``9 + k`` while the
unit has more than k enemies in range.  Without it, actions past the 9 plain ones reach the rules
as they are.

Infos: every agent's infos hold its ``unit``, ``team`` and ``action_mask``, and on the game's last
step its ``outcome`` (the game's `Outcome` as data).  ``outcome_info=False`` leaves the outcome out
(read it with ``env.game.outcome(env.game_state)``), so that the infos have the same numeric keys
on every step, as TorchRL's `PettingZooWrapper` needs (`arena.rl.torchrl_env`).

Copies seed apart: `copy.deepcopy` or pickling an env gives a copy whose unseeded resets draw
other matches than the original's and its other copies' (deterministically, from the seed given
before copying and the order of the copies).  `seed(s)` makes the next unseeded reset play seed s
(in a copy: a seed derived from s and the copy).  An explicit ``reset(seed=s)`` plays match s.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Any

import numpy as np

try:
    import gymnasium
    from gymnasium import spaces
    from pettingzoo import ParallelEnv
except ImportError as exc:  # pragma: no cover - exercised by a test that hides the packages
    raise ImportError(
        "arena.pettingzoo needs the optional packages pettingzoo and gymnasium "
        f"({exc}); install them with: pip install arena[pettingzoo]"
    ) from exc

from arena.games import NOOP, Game, TickRng, get_game, kit_of
from arena.match.actions import MalformedReply, read_only_observation, sanitize_actions
from arena.seeding import derive_seed

__all__ = ["ArenaParallelEnv", "parallel_env"]

_SKIPPED_KEYS = frozenset({"units", "mask", "team", "game"})
_UNIT_ID_SUFFIXES = ("holder", "carrier", "owner")
"""Scalar keys that hold a unit id (or -1/None): encoded as a one-hot over the units."""
_INT64 = np.iinfo(np.int64)
OBSERVATION_MODES = ("dict", "flat")
DEAD_AGENT_MODES = ("remove", "zero")
TICK_LIMIT_MODES = ("termination", "truncation")
_RTS_PLAIN_ACTIONS = 9
"""The RTS's plain actions (HOLD and 8 moves); its encoded holds follow (`arena.games.rts`)."""


def parallel_env(
    game: str,
    scenario: str | None = None,
    opponent: str | None = None,
    *,
    max_ticks: int | None = None,
    reward: str = "team",
    render_mode: str | None = None,
    config_overrides: dict | None = None,
    observation: str = "dict",
    dead_agents: str = "remove",
    tick_limit: str = "termination",
    targeted_holds: int = 0,
    outcome_info: bool = True,
) -> "ArenaParallelEnv":
    """A PettingZoo parallel env of `game` (``"rts"``, ``"soccer"`` or a rules id) and `scenario`.

    `opponent` is a team spec string playing team 1 (then only team 0's units are agents);
    `max_ticks` overrides the config's; `reward` is ``"team"`` (each agent gets its team's
    reward) or ``"local"`` (the game's per-unit rewards); `render_mode` is None or ``"ansi"``;
    `config_overrides` are merged into the scenario's config.  `observation` (``"dict"`` or
    ``"flat"``), `dead_agents` (``"remove"`` or ``"zero"``), `tick_limit` (``"termination"`` or
    ``"truncation"``), `targeted_holds` (RTS only, K >= 0) and `outcome_info` are described in
    the module's docstring.
    """
    return ArenaParallelEnv(
        game,
        scenario,
        opponent,
        max_ticks=max_ticks,
        reward=reward,
        render_mode=render_mode,
        config_overrides=config_overrides,
        observation=observation,
        dead_agents=dead_agents,
        tick_limit=tick_limit,
        targeted_holds=targeted_holds,
        outcome_info=outcome_info,
    )


# -- flattening observations --------------------------------------------------------------------
@dataclass(frozen=True)
class _Field:
    key: str
    kind: str  # "bool", "team", "ratio", "tick", "holder", "scaled"
    shape: tuple[int, ...]
    size: int
    divisor: str | None = None  # the key (or config attribute) a "ratio" field is divided by
    scale: float = 1.0


def _numeric(value: Any) -> np.ndarray | None:
    """`value` as a numeric numpy array (bools kept), or None when it is not numeric."""
    if value is None or isinstance(value, (str, bytes)):
        return None
    try:
        array = np.asarray(value)
    except (TypeError, ValueError):
        return None
    if array.dtype.kind not in "biuf":
        return None
    return array


class _Flattener:
    """The fixed layout of one kind of view (a team's, or the spectator's) and its encoder."""

    def __init__(self, sample: dict[str, Any], num_units: int, config: Any, team_view: bool):
        self.num_units = num_units
        self.team_view = team_view
        self.fields: list[_Field] = []
        self._config_divisors: dict[str, float] = {}
        divisor_keys: set[str] = set()
        candidates: list[tuple[str, np.ndarray | None]] = []
        for key in sorted(sample):
            if key in _SKIPPED_KEYS:
                continue
            value = sample[key]
            if key.endswith(_UNIT_ID_SUFFIXES) and (value is None or np.ndim(value) == 0):
                candidates.append((key, None))
                continue
            array = _numeric(value)
            if array is not None:
                candidates.append((key, array))
        for key, array in candidates:
            if array is None:
                self.fields.append(_Field(key, "holder", (), num_units))
                continue
            divisor = self._divisor(key, sample, config)
            if array.dtype.kind == "b":
                kind = "bool"
            elif key == "unit_team" or key.endswith("_team"):
                kind = "team"
            elif key == "tick" and getattr(config, "max_ticks", None):
                kind, divisor = "tick", "max_ticks"
                self._config_divisors["max_ticks"] = float(config.max_ticks)
                divisor_keys.add("max_ticks")
            elif divisor is not None:
                kind = "ratio"
                divisor_keys.add(divisor)
            else:
                kind = "scaled"
            scale = 1.0
            if kind == "scaled":
                finite = array[np.isfinite(array)] if array.dtype.kind == "f" else array
                scale = max(1.0, float(np.abs(finite).max())) if finite.size else 1.0
            self.fields.append(_Field(key, kind, array.shape, int(array.size), divisor, scale))
        # A scalar only used to normalise others (width, height) carries no information.
        self.fields = [
            f for f in self.fields if not (f.key in divisor_keys and f.shape == () and f.kind == "scaled")
        ]
        low, high = [], []
        for f in self.fields:
            low.append(np.full(f.size, -1.0 if f.kind == "scaled" else 0.0, dtype=np.float32))
            high.append(np.ones(f.size, dtype=np.float32))
        if team_view:  # "is me" one-hot and the agent's own team
            low.append(np.zeros(num_units + 1, dtype=np.float32))
            high.append(np.ones(num_units + 1, dtype=np.float32))
        self.low = np.concatenate(low) if low else np.zeros(0, dtype=np.float32)
        self.high = np.concatenate(high) if high else np.zeros(0, dtype=np.float32)
        self.size = int(self.low.shape[0])
        self.base_size = self.size - (num_units + 1 if team_view else 0)
        self._plan()

    def _plan(self) -> None:
        """Where each kind of field lies in the vector, so that `encode` works on all at once."""
        self._divisors = np.ones(self.base_size, dtype=np.float64)
        self._view_divisors: list[tuple[slice, str]] = []
        team: list[int] = []
        clipped: list[int] = []
        squashed: list[int] = []
        at = 0
        for f in self.fields:
            where = slice(at, at + f.size)
            positions = range(at, at + f.size)
            if f.kind == "team":
                team += positions
            elif f.kind in ("ratio", "tick"):
                assert f.divisor is not None
                clipped += positions
                if f.divisor in self._config_divisors:
                    self._divisors[where] = self._config_divisors[f.divisor]
                if f.kind == "ratio":
                    self._view_divisors.append((where, f.divisor))
            elif f.kind == "scaled":
                squashed += positions
                self._divisors[where] = f.scale
            at += f.size
        self._team_at = np.array(team, dtype=np.int64)
        self._clipped_at = np.array(clipped, dtype=np.int64)
        self._squashed_at = np.array(squashed, dtype=np.int64)

    def _divisor(self, key: str, sample: dict[str, Any], config: Any) -> str | None:
        candidates = [f"max_{key}"]
        if key == "x" or key.endswith("_x"):
            candidates.append("width")
        if key == "y" or key.endswith("_y"):
            candidates.append("height")
        for name in candidates:
            if name in sample and _numeric(sample[name]) is not None:
                return name
            value = getattr(config, name, None)
            if isinstance(value, (int, float)) and not isinstance(value, bool) and value > 0:
                self._config_divisors[name] = float(value)
                return name
        return None

    def space(self) -> spaces.Box:
        return spaces.Box(self.low, self.high, shape=(self.size,), dtype=np.float32)

    def encode(self, view: dict[str, Any], team: int | None) -> np.ndarray:
        """The view's features (without the per-agent tail), float32, fixed size."""
        # The fields are gathered into one vector and transformed kind by kind over it: this runs
        # for every team on every step, where numpy calls per field would cost more than the step.
        pieces: list[np.ndarray] = []
        for f in self.fields:
            value = view.get(f.key)
            if f.kind == "holder":
                onehot = np.zeros(f.size)
                holder = _as_int(value)
                if holder is not None and 0 <= holder < self.num_units:
                    onehot[holder] = 1.0
                pieces.append(onehot)
                continue
            array = value if isinstance(value, np.ndarray) and value.dtype.kind in "biuf" else _numeric(value)
            if array is None:  # a field that is None in this state: zeros
                pieces.append(np.zeros(f.size))
                continue
            if array.size != f.size:
                raise ValueError(f"observe() key {f.key!r} has {array.size} values, but {f.size} in the initial state")
            pieces.append(array.reshape(-1))
        raw = np.concatenate(pieces, dtype=np.float64) if pieces else np.zeros(0)
        divisors = self._divisors
        if self._view_divisors:
            divisors = divisors.copy()
            for where, key in self._view_divisors:
                if key in view:
                    divisors[where] = np.asarray(view[key], dtype=np.float64).reshape(-1)
        out = np.zeros_like(raw)
        np.divide(raw, divisors, out=out, where=divisors > 0)  # 0 where a view's divisor is not positive
        if team is not None:
            out[self._team_at] = raw[self._team_at] == team
        else:  # the spectator's view: the raw 0/1 team
            out[self._team_at] = raw[self._team_at]
            clipped = np.concatenate([self._clipped_at, self._team_at])
        clip_at = self._clipped_at if team is not None else clipped
        out[clip_at] = np.minimum(np.maximum(out[clip_at], 0.0), 1.0)
        squashed = out[self._squashed_at]
        out[self._squashed_at] = squashed / (np.abs(squashed) + 1.0)  # into (-1, 1): counts with no known maximum
        return out.astype(np.float32)


def _as_int(value: Any) -> int | None:
    """An integer from an int-like value (ints, numpy ints, integral floats), else None."""
    if value is None or isinstance(value, (bool, np.bool_)):
        return None
    try:
        return operator.index(value)
    except TypeError:
        pass
    try:
        number = float(value)
    except (TypeError, ValueError, OverflowError):
        return None
    return int(number) if np.isfinite(number) and number.is_integer() else None


def _opponent_actions(reply: Any, units: tuple[int, ...], team: int) -> list[int]:
    """A Team's `act` reply as one action per unit, by the match loop's rules
    (`arena.match.actions.sanitize_actions`); a reply that is garbage as a whole is all no-ops."""
    try:
        return sanitize_actions(reply, units, team, [])
    except MalformedReply:
        return [NOOP] * len(units)


# -- the env ------------------------------------------------------------------------------------
def _choice(name: str, value: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"{name} must be one of {', '.join(repr(a) for a in allowed)}, got {value!r}")
    return value


class ArenaParallelEnv(ParallelEnv):
    """A PettingZoo parallel env over one Arena game and scenario (see the module docstring)."""

    def __init__(
        self,
        game: str,
        scenario: str | None = None,
        opponent: str | None = None,
        *,
        max_ticks: int | None = None,
        reward: str = "team",
        render_mode: str | None = None,
        config_overrides: dict | None = None,
        observation: str = "dict",
        dead_agents: str = "remove",
        tick_limit: str = "termination",
        targeted_holds: int = 0,
        outcome_info: bool = True,
    ):
        from arena.games.scenarios import resolve_scenario

        self.game: Game = get_game(game)
        if reward not in ("team", "local"):
            raise ValueError(f"reward must be 'team' or 'local', got {reward!r}")
        self.observation_mode = _choice("observation", observation, OBSERVATION_MODES)
        self.dead_agents = _choice("dead_agents", dead_agents, DEAD_AGENT_MODES)
        self.tick_limit = _choice("tick_limit", tick_limit, TICK_LIMIT_MODES)
        if isinstance(targeted_holds, bool) or not isinstance(targeted_holds, int) or targeted_holds < 0:
            raise ValueError(f"targeted_holds must be an integer >= 0, got {targeted_holds!r}")
        if targeted_holds and kit_of(self.game).targeted_hold is None:
            raise ValueError(f"targeted_holds is an RTS option; {self.game.rules_id} has no targeted holds")
        self.targeted_holds = targeted_holds
        self.outcome_info = bool(outcome_info)
        self.metadata = {"name": self.game.rules_id, "render_modes": ["ansi"], "is_parallelizable": True}
        if render_mode is not None and render_mode != "ansi":
            raise ValueError(f"render_mode must be None or 'ansi', got {render_mode!r}")
        overrides = dict(config_overrides or {})
        if max_ticks is not None:
            overrides["max_ticks"] = max_ticks
        self.scenario = str(resolve_scenario(self.game, scenario).get("name", scenario or ""))
        self.config = self.game.make_config(scenario, overrides)
        self.reward_mode = reward
        self.render_mode = render_mode
        self.opponent_spec = opponent

        g, config = self.game, self.config
        self.num_units = g.num_units(config)
        self.num_actions = g.num_actions(config) + targeted_holds
        self.unit_teams = np.asarray(g.unit_teams(config), dtype=np.int64)
        controlled = (0,) if opponent is not None else (0, 1)
        self._agent_unit: dict[str, int] = {}
        for team in controlled:
            for k, unit in enumerate(g.team_units(config, team).tolist()):
                self._agent_unit[f"team{team}_{k}"] = int(unit)
        self._agent_team = {a: int(self.unit_teams[u]) for a, u in self._agent_unit.items()}
        self.possible_agents = list(self._agent_unit)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._units = np.array([self._agent_unit[a] for a in self.possible_agents], dtype=np.int64)
        self._teams = self.unit_teams[self._units]
        self._controlled_teams = controlled
        self._team_rows = {team: np.flatnonzero(self._teams == team) for team in controlled}
        self._active = np.ones(len(self.possible_agents), dtype=bool)
        """Per possible agent: whether it is in `agents`."""

        self.opponent = None
        self._opponent_units = tuple(int(u) for u in g.team_units(config, 1))
        if opponent is not None:
            from ai.registry import make_team

            self.opponent = make_team(opponent, g.name)

        # The layouts are fixed from the initial state of seed 0 (shapes and scales only).
        sample = g.initial_state(config, 0)
        self._team_flat = _Flattener(g.observe(sample, 0), self.num_units, config, team_view=True)
        check = _Flattener(g.observe(sample, 1), self.num_units, config, team_view=True)
        if [(f.key, f.kind, f.size) for f in check.fields] != [(f.key, f.kind, f.size) for f in self._team_flat.fields]:
            raise ValueError(f"{g.rules_id}: observe() gives the two teams differently shaped views")
        self._spectator_flat = _Flattener(g.observe(sample, None), self.num_units, config, team_view=False)
        obs_box = self._team_flat.space()
        mask_box = spaces.Box(0, 1, shape=(self.num_actions,), dtype=np.int8)
        self.observation_spaces: dict[str, spaces.Space] = {
            a: obs_box if observation == "flat" else spaces.Dict({"observation": obs_box, "action_mask": mask_box})
            for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(self.num_actions) for a in self.possible_agents}
        self.state_space = self._spectator_flat.space()

        self._state: Any = None
        self._rng: TickRng | None = None
        self._base_seed: int | None = None
        self._pending_seed: int | None = None
        self._episode = 0
        self._lineage: tuple[int, ...] = ()
        self._copies = 0
        self._closed = False
        self._masks = np.zeros((len(self.possible_agents), self.num_actions), dtype=np.int8)
        self._matrix = np.zeros((len(self.possible_agents), self._team_flat.size), dtype=np.float32)
        # Every agent's row ends with its "is me" one-hot and its team, the same on every step.
        self._row_tails = np.zeros_like(self._matrix)
        base = self._team_flat.base_size
        self._row_tails[np.arange(len(self._units)), base + self._units] = 1.0
        self._row_tails[:, -1] = self._teams
        self._targets = np.full((self.num_units, targeted_holds), -1, dtype=np.int64)
        self.match_seed: int | None = None
        """The seed of the current match (give it to `game.initial_state` to replay it)."""

    # -- spaces, masks, seeds, copies -------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Space:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        return self.action_spaces[agent]

    def action_mask(self, agent: str) -> np.ndarray:
        """The legal actions of `agent` now (int8 0/1, one per action)."""
        return self._masks[self._index[agent]].copy()

    def action_masks(self) -> np.ndarray:
        """The legal actions of every possible agent now, shape (agents, actions), in
        `possible_agents` order (a finished agent's row allows only the no-op)."""
        return self._masks.astype(bool)

    def seed(self, seed: int | None = None) -> None:
        """Make the next reset without a seed play match `seed` (in a copy, a seed derived from it)."""
        self._pending_seed = None if seed is None else int(seed)

    def __getstate__(self) -> dict[str, Any]:
        # deepcopy and pickle both come here: the copy gets its own place in the copy tree, so
        # its unseeded resets draw other matches.
        self._copies += 1
        state = dict(self.__dict__)
        state["_lineage"] = self._lineage + (self._copies,)
        state["_copies"] = 0
        return state

    def _derive(self, *parts: int) -> int:
        return int(np.random.SeedSequence([*parts, *self._lineage]).generate_state(1, np.uint64)[0])

    def _next_seed(self, seed: int | None) -> int:
        if seed is not None:
            self._base_seed, self._episode = int(seed), 0
            return self._base_seed
        if self._pending_seed is not None:
            pending, self._pending_seed = self._pending_seed, None
            self._base_seed, self._episode = (pending if not self._lineage else self._derive(pending)), 0
            return self._base_seed
        if self._base_seed is None:
            self._base_seed, self._episode = int(np.random.SeedSequence().generate_state(1, np.uint64)[0]), 0
            return self._base_seed
        self._episode += 1
        return self._derive(self._base_seed, self._episode)

    # -- the loop -------------------------------------------------------------------------------
    def reset(self, seed: int | None = None, options: dict | None = None):
        """Start a match; `seed` is the match seed.  Without one, a fresh seed is drawn the first
        time, and later resets continue deterministically from the last seed given."""
        match_seed = self._next_seed(seed)
        self.match_seed = match_seed
        g = self.game
        self._state = g.initial_state(self.config, match_seed)
        self._rng = TickRng(match_seed)
        self.agents = list(self.possible_agents)
        self._active[:] = True
        if self.opponent is not None:
            from ai.team import MatchInfo

            info = MatchInfo(
                game=g.name,
                rules=g.rules_id,
                scenario=self.scenario,
                config=self.config,
                team=1,
                units=self._opponent_units,
                num_actions=g.num_actions(self.config),
                action_names=g.action_names(self.config),
                opponent="pettingzoo",
            )
            # The seed the match loop gives team 1 of a match with this seed.
            self.opponent.reset(info, derive_seed(match_seed, 2))
        matrix = self._observe(self._active)
        return self._observations(self.agents, matrix), self._infos(self.agents)

    def step(self, actions: dict[str, Any]):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.agents:
            return {}, {}, {}, {}, {}
        chosen = np.zeros(len(self.possible_agents), dtype=np.int64)
        for agent, action in (actions or {}).items():
            if agent in self._index:
                value = _as_int(action)
                if value is not None and _INT64.min <= value <= _INT64.max:
                    chosen[self._index[agent]] = value
        stepped = list(self.agents)
        matrix, rewards, terminated, truncated = self._advance(chosen)
        observations = self._observations(stepped, matrix)
        infos = self._infos(stepped)
        index = self._index
        reward_out = {a: float(rewards[index[a]]) for a in stepped}
        terminations = {a: bool(terminated[index[a]]) for a in stepped}
        truncations = {a: bool(truncated[index[a]]) for a in stepped}
        if self.outcome_info and self.game.is_terminal(self._state):
            outcome = self.game.outcome(self._state)
            data = outcome.to_data() if outcome is not None else None
            for agent in stepped:
                infos[agent]["outcome"] = data
        self.agents = [a for a in stepped if not (terminations[a] or truncations[a])]
        if len(self.agents) < len(stepped):
            self._active[(terminated | truncated) & self._active] = False
        return observations, reward_out, terminations, truncations, infos

    def _advance(self, chosen: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Play one tick with `chosen` actions per possible agent (those of agents that are not in
        `agents` are ignored); returns the observation matrix, rewards, terminations and
        truncations, one row or entry per possible agent."""
        g, prev = self.game, self._state
        active = self._active.copy()
        everyone = bool(active.all())
        joint = np.zeros(self.num_units, dtype=np.int64)
        if everyone:
            joint[self._units] = self._rules_actions(chosen, self._units)
        else:
            joint[self._units[active]] = self._rules_actions(chosen[active], self._units[active])
        if self.opponent is not None:
            reply = self.opponent.act(read_only_observation(g.observe(prev, 1)))
            joint[list(self._opponent_units)] = _opponent_actions(reply, self._opponent_units, 1)
        assert self._rng is not None
        state, events = g.step(prev, joint, self._rng.for_tick(g.tick(prev)))
        self._state = state
        terminal = g.is_terminal(state)
        team_rewards = np.asarray(g.rewards(prev, state, events), dtype=np.float64)
        local = None
        if self.reward_mode == "local" or (self.opponent is not None and self.opponent.learns):
            local = np.asarray(g.local_rewards(prev, state, events), dtype=np.float64)
        if self.opponent is not None:
            if self.opponent.learns:
                assert local is not None
                self.opponent.reward(float(team_rewards[1]), local[list(self._opponent_units)], terminal)
            if terminal:
                self._end_opponent()
        if self.reward_mode == "team":
            rewards = team_rewards[self._teams]
        else:
            assert local is not None
            rewards = local[self._units]
        if self.dead_agents == "zero":
            was_alive = np.asarray(g.alive(prev), dtype=bool)[self._units]
            rewards = np.where(was_alive, rewards, 0.0)  # the step a unit dies on still counts
        ends = np.full(len(self.possible_agents), terminal)
        truncated = np.zeros(len(self.possible_agents), dtype=bool)
        if terminal and self.tick_limit == "truncation":
            outcome = g.outcome(state)
            if outcome is not None and outcome.reason == "max_ticks":
                truncated, ends = ends, np.zeros_like(ends)
        if self.dead_agents == "remove":
            alive = np.asarray(g.alive(state), dtype=bool)[self._units]
            ends = ends | ~alive
            truncated = truncated & alive
        matrix = self._observe(active)
        if everyone:
            return matrix, rewards, ends, truncated
        return matrix, rewards * active, ends & active, truncated & active

    def _end_opponent(self) -> None:
        assert self.opponent is not None
        g, state = self.game, self._state
        outcome = g.outcome(state)
        self.opponent.end({  # the main fields of the match loop's result
            "game": g.name,
            "rules": g.rules_id,
            "scenario": self.scenario,
            "teams": ["pettingzoo", self.opponent.spec],
            "seed": self.match_seed,
            "winner": outcome.winner if outcome is not None else None,
            "score": list(outcome.score) if outcome is not None else None,
            "ticks": g.tick(state),
            "end_reason": outcome.reason if outcome is not None else None,
        })

    def _rules_actions(self, chosen: np.ndarray, units: np.ndarray) -> np.ndarray:
        """The agents' actions as the rules read them: with targeted holds, ``9 + k`` becomes the
        encoded hold at the k-th target, and a missing target or an action outside the space
        becomes -1, which the rules turn into a no-op with an ``invalid_action`` event."""
        if not self.targeted_holds:
            return chosen
        hold = kit_of(self.game).targeted_hold
        assert hold is not None  # checked when the environment was made
        k = chosen - _RTS_PLAIN_ACTIONS
        named = (k >= 0) & (k < self.targeted_holds)
        out = np.where((chosen >= 0) & (chosen < _RTS_PLAIN_ACTIONS), chosen, -1)
        if named.any():
            target = self._targets[units[named], k[named]]
            out[named] = np.where(target >= 0, hold + target, -1)
        return out

    # -- views ----------------------------------------------------------------------------------
    def _observe(self, active: np.ndarray) -> np.ndarray:
        """Encode the current state: the observation matrix (one row per possible agent) and,
        into `_masks`, the legal actions; rows of agents that are not `active`, and of dead units
        with ``dead_agents="zero"``, are zero observations with a NOOP-only mask."""
        g, state = self.game, self._state
        flat = self._team_flat
        base = flat.base_size
        matrix = self._row_tails.copy()
        views = {team: g.observe(state, team) for team in self._controlled_teams}
        for team, view in views.items():
            matrix[self._team_rows[team], :base] = flat.encode(view, team)
        legal = np.asarray(g.legal_actions(state), dtype=bool)
        masks = np.zeros((len(self.possible_agents), self.num_actions), dtype=np.int8)
        masks[:, :legal.shape[1]] = legal[self._units]
        if self.targeted_holds:
            self._targets = _targets_in_range(views[self._controlled_teams[0]], self.targeted_holds)
            if not g.is_terminal(state):
                masks[:, legal.shape[1]:] = self._targets[self._units] >= 0
        hidden = ~active
        if self.dead_agents == "zero":
            hidden |= ~np.asarray(g.alive(state), dtype=bool)[self._units]
        if hidden.any():
            matrix[hidden] = 0.0
            masks[hidden] = 0
            masks[hidden, NOOP] = 1
        self._masks = masks
        self._matrix = matrix
        return matrix

    def _observations(self, agents: list[str], matrix: np.ndarray) -> dict[str, Any]:
        index = self._index
        if self.observation_mode == "flat":
            return {a: matrix[index[a]] for a in agents}
        return {a: {"observation": matrix[index[a]], "action_mask": self._masks[index[a]].copy()} for a in agents}

    def _infos(self, agents: list[str]) -> dict[str, dict[str, Any]]:
        index = self._index
        return {
            a: {"unit": self._agent_unit[a], "team": self._agent_team[a], "action_mask": self._masks[index[a]].copy()}
            for a in agents
        }

    def state(self) -> np.ndarray:
        """The spectator's view of the match, flattened: a vector in `state_space`."""
        if self._state is None:
            raise RuntimeError("call reset() before state()")
        return self._spectator_flat.encode(self.game.observe(self._state, None), None)

    @property
    def game_state(self) -> Any:
        """The engine's current state object (for debugging and replays)."""
        return self._state

    def render(self) -> str | None:
        if self.render_mode is None:
            gymnasium.logger.warn("render() was called without a render_mode; use render_mode='ansi'")
            return None
        if self._state is None:
            raise RuntimeError("call reset() before render()")
        return self.game.render_text(self._state)

    def close(self) -> None:
        if self.opponent is not None and not self._closed:
            self._closed = True
            self.opponent.close()


def _targets_in_range(view: dict[str, Any], k: int) -> np.ndarray:
    """Per unit, its k nearest living enemies in range by the rules' order (nearest, lowest hp,
    lowest id), -1 past the last one; a dead unit has none.  From an RTS view."""
    x, y = np.asarray(view["x"], dtype=np.int64), np.asarray(view["y"], dtype=np.int64)
    hp, alive = np.asarray(view["hp"], dtype=np.int64), np.asarray(view["alive"], dtype=bool)
    team, reach = np.asarray(view["unit_team"], dtype=np.int64), np.asarray(view["range2"], dtype=np.int64)
    n = len(x)
    d2 = (x[:, None] - x[None, :]) ** 2 + (y[:, None] - y[None, :]) ** 2
    valid = (d2 <= reach[:, None]) & alive[:, None] & alive[None, :] & (team[:, None] != team[None, :])
    key = np.where(valid, (d2 * 10_001 + hp[None, :]) * n + np.arange(n)[None, :], np.iinfo(np.int64).max)
    order = np.argsort(key, axis=1, kind="stable")[:, :k]
    found = np.take_along_axis(valid, order, axis=1)
    targets = np.where(found, order, -1)
    if targets.shape[1] < k:  # fewer units than K
        targets = np.pad(targets, ((0, 0), (0, k - targets.shape[1])), constant_values=-1)
    return targets
