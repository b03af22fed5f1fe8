"""The contract every game implements, and the pieces all games share.

A game is a stateless object (one instance per rules version) whose methods are pure functions of
their arguments: no I/O, no clock, no global random state.  The match loop, the replay writer, the
PettingZoo adapter and the learners only ever talk to games through this interface.

Actions are one integer per unit, for every unit of both teams, in unit-id order.  Action 0 is
every game's no-op.  Randomness comes only from the generator the caller passes to `step`, which
`TickRng` derives from (match seed, tick) so that any tick can be re-simulated on its own.
"""

from __future__ import annotations

import hashlib
import struct
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

import numpy as np

NOOP = 0
"""Action 0 is the no-op of every game (RTS `HOLD`, soccer `STAY`)."""


class ArenaError(Exception):
    """Base of every error Arena raises on purpose (a user's mistake or bad input)."""


class ConfigError(ArenaError, ValueError):
    """A game config or scenario names an unknown field or holds an impossible value."""

    def __init__(self, field: str, message: str):
        super().__init__(f"{field}: {message}" if field else message)
        self.field = field


class InvalidActionError(ArenaError, ValueError):
    """Raised in strict mode for an action that the lenient mode would turn into a no-op."""


class GameOverError(ArenaError, RuntimeError):
    """`step` was called on a state that is already terminal."""


Event = dict[str, Any]
"""An event: a plain JSON-ready dict with a ``"type"`` key (``"shot"``, ``"goal"``, ...)."""


@dataclass(frozen=True)
class Outcome:
    """How a finished game ended.

    `winner` is 0 or 1, or None for a draw; `score` is per team (living marines, or goals);
    `reason` says why it ended (``"elimination"``, ``"max_ticks"``, ...).
    """

    winner: int | None
    score: tuple[int, int]
    reason: str

    def to_data(self) -> dict[str, Any]:
        return {"winner": self.winner, "score": list(self.score), "reason": self.reason}


class TickRng:
    """Per-tick random generators derived from one match seed.

    The generator for tick t is a Philox stream keyed by the seed with counter (0, t, stream, 0),
    so every tick owns 2**64 blocks of its own and can be re-created alone.  Resetting the one
    bit generator's state costs about a microsecond, against ~10 us for building a new Generator.
    """

    SETUP_STREAM = 1

    def __init__(self, seed: int):
        key = np.random.SeedSequence(int(seed)).generate_state(2, np.uint64)
        self._bit_generator = np.random.Philox(key=key)
        self._generator = np.random.Generator(self._bit_generator)
        self._state = self._bit_generator.state

    def _at(self, tick: int, stream: int) -> np.random.Generator:
        counter = self._state["state"]["counter"]
        counter[:] = (0, tick, stream, 0)
        self._state["buffer_pos"] = 4
        self._state["has_uint32"] = 0
        self._bit_generator.state = self._state
        return self._generator

    def for_tick(self, tick: int) -> np.random.Generator:
        """The generator for the step that starts at `tick` (valid until the next call)."""
        return self._at(tick, 0)

    def for_setup(self) -> np.random.Generator:
        """The generator for building the initial state."""
        return self._at(0, self.SETUP_STREAM)


ConfigT = TypeVar("ConfigT")
StateT = TypeVar("StateT")


class Game(ABC, Generic[ConfigT, StateT]):
    """One rules version of one game.  Subclasses implement the underscored hooks.

    The public methods check the invariants shared by every game (a finished game refuses to
    step, the action array has one entry per unit, the tick advances by one), so each game's
    rules only deal with its own logic.
    """

    name: str
    """The game's family name, as users type it: ``"rts"`` or ``"soccer"``."""
    version: int
    """The rules version; bumped whenever a rule changes so old replays are refused clearly."""
    config_type: type[ConfigT]
    """The frozen dataclass holding every parameter of the rules."""

    @property
    def rules_id(self) -> str:
        """The exact rules version, e.g. ``"rts_v1"``."""
        return f"{self.name}_v{self.version}"

    # -- configs -------------------------------------------------------------------------------
    @abstractmethod
    def scenarios(self) -> dict[str, dict[str, Any]]:
        """Every scenario known to this game: name -> scenario data (see `arena.games.scenarios`)."""

    def make_config(self, scenario: str | None = None, overrides: dict[str, Any] | None = None) -> ConfigT:
        """The validated config of a scenario (default: the game's first), with `overrides`."""
        from arena.games.scenarios import resolve_scenario
        from arena.games.config import config_from_data

        data = resolve_scenario(self, scenario)
        merged = _deep_merge(data.get("config", {}), overrides or {})
        return config_from_data(self.config_type, merged)

    def config_to_data(self, config: ConfigT) -> dict[str, Any]:
        """The config as plain data (round-trips through `config_from_data`)."""
        from arena.games.config import config_to_data

        data: dict[str, Any] = config_to_data(config)
        return data

    def config_from_data(self, data: dict[str, Any]) -> ConfigT:
        from arena.games.config import config_from_data

        return config_from_data(self.config_type, data)

    # -- the rules -----------------------------------------------------------------------------
    @abstractmethod
    def num_units(self, config: ConfigT) -> int:
        """Units of both teams; unit ids are 0..num_units-1, team 0's first."""

    @abstractmethod
    def num_actions(self, config: ConfigT) -> int:
        """Size of each unit's discrete action space (what the legal-action masks cover)."""

    @abstractmethod
    def action_names(self, config: ConfigT) -> tuple[str, ...]:
        """The name of every action 0..num_actions-1 (the RTS also has encoded targeted holds)."""

    @abstractmethod
    def unit_teams(self, config: ConfigT) -> np.ndarray:
        """The team (0 or 1) of every unit id."""

    def team_units(self, config: ConfigT, team: int) -> np.ndarray:
        """The unit ids of one team, in id order."""
        return np.flatnonzero(self.unit_teams(config) == team)

    @abstractmethod
    def initial_state(self, config: ConfigT, seed: int) -> StateT:
        """The state at tick 0; everything random in it is drawn from `seed`."""

    def step(
        self, state: StateT, actions: Any, rng: np.random.Generator, *, strict: bool = False
    ) -> tuple[StateT, list[Event]]:
        """Apply one joint action (one int per unit) and return the next state and its events.

        `state` is not modified.  Out-of-range actions, actions of dead units and actions that
        are not legal for the unit become the no-op with an ``invalid_action`` event, or raise
        `InvalidActionError` when `strict`.
        """
        if self.is_terminal(state):
            raise GameOverError(f"{self.rules_id}: the game ended at tick {self.tick(state)}; it cannot step")
        n = self.num_units(self.config(state))
        try:
            joint = np.asarray(actions, dtype=np.int64).reshape(-1)
        except (TypeError, ValueError, OverflowError) as exc:
            raise InvalidActionError(f"actions must be {n} integers: {exc}") from None
        if joint.shape[0] != n:
            raise InvalidActionError(f"expected {n} actions (one per unit), got {joint.shape[0]}")
        events: list[Event] = []
        joint = self._validate(state, joint, events, strict)
        new_state = self._step(state, joint, rng, events)
        assert self.tick(new_state) == self.tick(state) + 1
        return new_state, events

    def _validate(self, state: StateT, joint: np.ndarray, events: list[Event], strict: bool) -> np.ndarray:
        legal = self.legal_actions(state)
        n_actions = legal.shape[1]
        in_range = (joint >= 0) & (joint < n_actions)
        ok = in_range.copy()
        ok[in_range] = legal[np.flatnonzero(in_range), joint[in_range]]
        ok |= self._extra_legal(state, joint)
        if ok.all():
            return joint
        joint = joint.copy()
        alive = self.alive(state)
        for unit in np.flatnonzero(~ok).tolist():
            action = int(joint[unit])
            if not alive[unit]:
                reason = "unit is dead"
            elif not in_range[unit] and not self._encoded_action_in_range(state, action):
                reason = "action out of range"
            else:
                reason = self._illegal_reason(state, unit, action)
            if strict:
                raise InvalidActionError(f"unit {unit}: action {action}: {reason}")
            events.append({"type": "invalid_action", "unit": unit, "action": action, "reason": reason})
            joint[unit] = NOOP
        return joint

    def _extra_legal(self, state: StateT, joint: np.ndarray) -> np.ndarray:
        """Actions legal beyond the mask (RTS targeted holds); none by default."""
        return np.zeros(joint.shape[0], dtype=bool)

    def _encoded_action_in_range(self, state: StateT, action: int) -> bool:
        return False

    def _illegal_reason(self, state: StateT, unit: int, action: int) -> str:
        return "action not legal for this unit now"

    @abstractmethod
    def _step(self, state: StateT, joint: np.ndarray, rng: np.random.Generator, events: list[Event]) -> StateT:
        """The rules proper: `joint` is already validated; append events, return the new state."""

    @abstractmethod
    def legal_actions(self, state: StateT) -> np.ndarray:
        """Boolean mask (num_units, num_actions); a dead unit or a finished game allows only the no-op."""

    # -- reading a state -----------------------------------------------------------------------
    # A state carries its `config`, its `tick` and its `outcome` (None until the game ends); a
    # game whose states are shaped otherwise overrides these four readers.
    def config(self, state: StateT) -> ConfigT:
        """The config a state was built with."""
        return state.config  # type: ignore[attr-defined,no-any-return]

    def tick(self, state: StateT) -> int:
        return state.tick  # type: ignore[attr-defined,no-any-return]

    def is_terminal(self, state: StateT) -> bool:
        return state.outcome is not None  # type: ignore[attr-defined]

    def outcome(self, state: StateT) -> Outcome | None:
        """The outcome of a terminal state, else None."""
        return state.outcome  # type: ignore[attr-defined,no-any-return]

    @abstractmethod
    def alive(self, state: StateT) -> np.ndarray:
        """Boolean per unit."""

    @abstractmethod
    def observe(self, state: StateT, team: int | None) -> dict[str, Any]:
        """A team's view (with ``"units"``, its unit ids, and ``"mask"``, their legal actions),
        or with `team=None` the spectator view.  Values are numpy arrays and plain scalars."""

    @abstractmethod
    def render_text(self, state: StateT) -> str:
        """A text board of the state, for debugging and golden playthroughs."""

    @abstractmethod
    def rewards(self, prev: StateT, state: StateT, events: list[Event]) -> np.ndarray:
        """The default team rewards of the transition prev -> state, shape (2,)."""

    @abstractmethod
    def local_rewards(self, prev: StateT, state: StateT, events: list[Event]) -> np.ndarray:
        """The default per-unit rewards of the transition, shape (num_units,)."""

    @abstractmethod
    def statistics(self, events: list[Event], stats: dict[str, Any] | None) -> dict[str, Any]:
        """Fold one tick's events into running per-game statistics (start with `stats=None`)."""

    # -- plain data and hashing ----------------------------------------------------------------
    # A state is an immutable value, so a snapshot is the state itself; `state_to_data` gives it as
    # plain data (files, the wire), and states pickle and deepcopy.  Restored any of these ways it
    # continues exactly like the original (`arena.testing.check_game` checks all three).
    @abstractmethod
    def state_to_data(self, state: StateT) -> dict[str, Any]:
        """The state as JSON-ready plain data, without the config (it travels separately)."""

    @abstractmethod
    def state_from_data(self, config: ConfigT, data: dict[str, Any]) -> StateT:
        """Rebuild a state from `state_to_data` output; raises `ConfigError` on malformed data."""

    @abstractmethod
    def _hash_parts(self, state: StateT) -> list[bytes | np.ndarray]:
        """What defines a state, in a fixed order, as buffers: arrays through `le_array`, ints
        through `hash_ints`.  Their sizes follow from the config, whose digest should be a part."""

    def state_hash(self, state: StateT) -> str:
        """A canonical hash of the state: equal states hash equal on every run and platform.

        The parts are hashed as they lie in memory (a state's int64 arrays with no conversion),
        because this runs every tick of every recorded match."""
        # numpy declares ndarray's buffer protocol to type checkers for Python >= 3.12 only.
        return hashlib.blake2b(b"".join([self.rules_id.encode(), *self._hash_parts(state)]),  # type: ignore[list-item]
                               digest_size=16).hexdigest()


def _deep_merge(base: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    merged = dict(base)
    for key, value in overrides.items():
        if isinstance(value, dict) and isinstance(merged.get(key), dict):
            merged[key] = _deep_merge(merged[key], value)
        else:
            merged[key] = value
    return merged


_INT64 = np.dtype("<i8")
"""On a little-endian machine, the very object that is a native int64 array's dtype."""


def le_array(array: np.ndarray, dtype: np.dtype = _INT64) -> np.ndarray:
    """`array` as a contiguous little-endian buffer of `dtype` (default int64), for hashing: the
    array itself when it already is one (a state's arrays on a little-endian machine), else a
    converted copy."""
    if array.dtype is dtype and array.flags.c_contiguous:
        return array
    return np.ascontiguousarray(array, dtype=dtype.newbyteorder("<"))


_INT64S = [struct.Struct(f"<{n}q") for n in range(17)]


def hash_ints(*values: int) -> bytes:
    """Up to 16 ints as 8 little-endian bytes each (signed), for hashing."""
    return _INT64S[len(values)].pack(*values)
