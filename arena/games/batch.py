"""Batched engines: B matches of one game stepped by one call, lane for lane equal to the single engine.

A batch holds B lanes, each one match of a scenario of one game; the lanes may play different
scenarios as long as they have the same unit counts.  `step` takes a (B, units) array of actions
and advances every lane that is still playing; a lane that ends stays terminal (its actions are
ignored), or with ``auto_reset=True`` starts its next match at once and reports the one that ended
in `BatchStep.final_states`.

Lane ``b`` plays the seeds ``seed + b``, ``seed + b + B``, ``seed + b + 2B``, ... (one per match),
and every match of a lane is the very match the single engine plays from that seed with the same
joint actions: equal state hashes at every tick.  The rules' randomness (`TickRng`, a Philox
stream per (seed, tick)) is re-implemented draw for draw in `_philox_*` below, so the lanes'
generators run inside the compiled step instead of one Python call per lane.

The rules run in kernels written once as plain Python over arrays.  With numba installed (the
``batch`` extra) they are compiled; without it, or with ``ARENA_BATCH_PURE=1`` in the
environment, the same code runs interpreted (exact, but slower than the single engine).
See bench/README.md for why numba and not numpy over the batch axis.

Bad actions get the single engine's treatment, lane by lane: an out-of-range, illegal, NaN or
dead unit's action becomes the no-op and is flagged in `BatchStep.invalid`; with ``strict=True``
the call raises `InvalidActionError` naming the lane (before any lane moves).  An action array of
the wrong shape or of a non-numeric dtype is the caller's bug and raises for the whole batch.
"""

from __future__ import annotations

import os
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Any, Callable, Generic, Sequence, TypeVar, cast

import numpy as np

from arena.games.base import ConfigError, Game, InvalidActionError, TickRng

_numba: Any
try:  # numba is optional (the `batch` extra); the kernels run as plain Python without it.
    import numba as _numba
except ImportError:  # pragma: no cover - exercised by the pure-path test in a subprocess
    _numba = None

COMPILED = _numba is not None and os.environ.get("ARENA_BATCH_PURE", "") != "1"
"""Whether the batch kernels are compiled by numba (else they run as plain Python)."""

F = TypeVar("F", bound=Callable[..., Any])


def kernel(fn: F) -> F:
    """Compile a batch kernel with numba when it is available and not disabled, else leave it."""
    if COMPILED:
        return cast(F, _numba.njit(cache=True, nogil=True)(fn))
    return fn


# -- Philox4x64-10, draw for draw as numpy's `Philox` bit generator ---------------------------------
# A lane's generator state is a row of RNG_WORDS uint64: counter (4), key (2), buffer (4),
# buffer position, "has a spare uint32" flag, the spare uint32.  `rng_for_tick` sets it up exactly
# as `TickRng.for_tick` does: counter (0, tick, 0, 0), empty buffer.
RNG_WORDS = 13
_KEY, _BUF, _POS, _HAS32, _U32 = 4, 6, 10, 11, 12
_M0 = np.uint64(0xD2E7470EE14C6C93)
_M1 = np.uint64(0xCA5A826395121157)
_W0 = np.uint64(0x9E3779B97F4A7C15)
_W1 = np.uint64(0xBB67AE8584CAA73B)
_LOW32 = np.uint64(0xFFFFFFFF)
_S32 = np.uint64(32)
_S11 = np.uint64(11)
_ONE = np.uint64(1)
_ZERO = np.uint64(0)
_FOUR = np.uint64(4)
_TO_DOUBLE = 1.0 / 9007199254740992.0


@kernel
def _mulhi(a: np.uint64, b: np.uint64) -> np.uint64:
    """The high 64 bits of the 128-bit product a * b."""
    a_lo, a_hi = a & _LOW32, a >> _S32
    b_lo, b_hi = b & _LOW32, b >> _S32
    lh = a_lo * b_hi
    hl = a_hi * b_lo
    mid = ((a_lo * b_lo) >> _S32) + (lh & _LOW32) + (hl & _LOW32)
    return a_hi * b_hi + (lh >> _S32) + (hl >> _S32) + (mid >> _S32)


@kernel
def _philox_refill(rs: np.ndarray) -> None:
    """Advance the counter and fill the buffer with the next block (numpy's `philox_next`)."""
    # The first word counts blocks within one tick's stream; it cannot wrap (2**64 blocks).
    rs[0] += _ONE
    c0, c1, c2, c3 = rs[0], rs[1], rs[2], rs[3]
    k0, k1 = rs[_KEY], rs[_KEY + 1]
    for round_ in range(10):
        if round_:
            k0 += _W0
            k1 += _W1
        hi0, lo0 = _mulhi(_M0, c0), _M0 * c0
        hi1, lo1 = _mulhi(_M1, c2), _M1 * c2
        c0, c1, c2, c3 = hi1 ^ c1 ^ k0, lo1, hi0 ^ c3 ^ k1, lo0
    rs[_BUF], rs[_BUF + 1], rs[_BUF + 2], rs[_BUF + 3] = c0, c1, c2, c3
    rs[_POS] = _ZERO


@kernel
def philox_next64(rs: np.ndarray) -> np.uint64:
    """The generator's next uint64."""
    if rs[_POS] >= _FOUR:
        _philox_refill(rs)
    out: np.uint64 = rs[_BUF + np.int64(rs[_POS])]
    rs[_POS] += _ONE
    return out


@kernel
def philox_next32(rs: np.ndarray) -> np.uint64:
    """The next uint32 (low half of a uint64 first, its high half kept for the next call)."""
    if rs[_HAS32]:
        rs[_HAS32] = _ZERO
        kept: np.uint64 = rs[_U32]
        return kept
    value = philox_next64(rs)
    rs[_HAS32] = _ONE
    rs[_U32] = value >> _S32
    return value & _LOW32


@kernel
def philox_random(rs: np.ndarray) -> float:
    """`Generator.random()`: a double in [0, 1) from the top 53 bits of a uint64."""
    return float(philox_next64(rs) >> _S11) * _TO_DOUBLE


@kernel
def philox_interval(rs: np.ndarray, top: np.int64) -> np.int64:
    """A uniform integer in 0..top by masked rejection (numpy's `random_interval`, top < 2**32)."""
    if top == 0:
        return np.int64(0)
    limit = np.uint64(top)
    mask = limit
    mask |= mask >> _ONE
    mask |= mask >> np.uint64(2)
    mask |= mask >> _FOUR
    mask |= mask >> np.uint64(8)
    mask |= mask >> np.uint64(16)
    value = philox_next32(rs) & mask
    while value > limit:
        value = philox_next32(rs) & mask
    return np.int64(value)


@kernel
def take_nearest(distances: np.ndarray, taken: np.ndarray, count: int) -> int:
    """The index of the smallest of `distances[:count]` not yet `taken` (ties to the lower index),
    marked taken: one step of a k-nearest selection that keeps a stable sort's order."""
    best = -1
    for m in range(count):
        if not taken[m] and (best < 0 or distances[m] < distances[best]):
            best = m
    taken[best] = True
    return best


@kernel
def philox_shuffle(rs: np.ndarray, values: np.ndarray, count: np.int64) -> None:
    """Shuffle ``values[:count]`` in place as `Generator.shuffle` does (so `permutation(count)`
    equals shuffling ``arange(count)``): Fisher-Yates from the end."""
    for i in range(count - 1, 0, -1):
        j = philox_interval(rs, np.int64(i))
        values[i], values[j] = values[j], values[i]


@kernel
def rng_for_tick(rs: np.ndarray, key0: np.uint64, key1: np.uint64, tick: np.int64) -> None:
    """Set a lane's generator to `TickRng(seed).for_tick(tick)` (the seed's key given)."""
    rs[0] = _ZERO
    rs[1] = np.uint64(tick)
    rs[2] = _ZERO
    rs[3] = _ZERO
    rs[_KEY] = key0
    rs[_KEY + 1] = key1
    rs[_POS] = _FOUR
    rs[_HAS32] = _ZERO
    rs[_U32] = _ZERO


def philox_key(seed: int) -> tuple[int, int]:
    """The Philox key `TickRng(seed)` uses."""
    key = np.random.SeedSequence(int(seed)).generate_state(2, np.uint64)
    return int(key[0]), int(key[1])


# -- the contract ---------------------------------------------------------------------------------
ConfigT = TypeVar("ConfigT")
StateT = TypeVar("StateT")

NOT_OVER = -2
"""`BatchStep.winner` / `BatchGame.winner` of a lane still playing (-1 is a draw)."""


@dataclass
class BatchStep:
    """What one `BatchGame.step` did, per lane (arrays have the batch as their first axis).

    `rewards` (B, 2) and `local_rewards` (B, units) are the single engine's `rewards` and
    `local_rewards` of the transition (zero for a lane that was already over).  `ended` marks the
    lanes whose match ended on this step; their outcome is in `winner` (-1 a draw), `score` and
    `reason` (an index into the game's `REASONS`).  With auto-reset such a lane already holds its
    next match, and `final_states` maps the lane to the single engine's state at the end.
    """

    invalid: np.ndarray
    rewards: np.ndarray
    local_rewards: np.ndarray
    ended: np.ndarray
    winner: np.ndarray
    score: np.ndarray
    reason: np.ndarray
    final_states: dict[int, Any] = field(default_factory=dict)


class BatchGame(ABC, Generic[ConfigT, StateT]):
    """B matches of one game in arrays with a leading batch axis, stepped together.

    Subclasses own the lane arrays and the kernels; this base holds the lanes' configs, seeds and
    outcomes, coerces and checks actions, and does resets and the conversions to and from the
    single engine's states.
    """

    game: Game[ConfigT, StateT]
    REASONS: tuple[str, ...]
    """The outcome reasons, indexed by `BatchStep.reason` and `reason`."""

    def __init__(self, configs: ConfigT | Sequence[ConfigT], batch_size: int | None = None, *,
                 seed: int = 0, auto_reset: bool = False, strict: bool = False):
        lane_configs = self._lane_configs(configs, batch_size)
        for lane, config in enumerate(lane_configs):
            if not isinstance(config, self.game.config_type):
                raise ConfigError("configs", f"lane {lane}: expected a {self.game.config_type.__name__} "
                                             f"(make one with get_game({self.game.name!r}).make_config), got {type(config).__name__}")
        self.batch_size = len(lane_configs)
        self.configs: list[ConfigT] = []
        """The distinct configs of the batch; lane b plays ``configs[scenario[b]]``."""
        index_of: dict[ConfigT, int] = {}
        for config in lane_configs:
            if config not in index_of:
                index_of[config] = len(self.configs)
                self.configs.append(config)
        scenario = [index_of[config] for config in lane_configs]
        self.scenario = np.array(scenario, dtype=np.int64)
        self.num_units = self.game.num_units(self.configs[0])
        self.num_actions = self.game.num_actions(self.configs[0])
        for index, config in enumerate(self.configs[1:], 1):
            lane = int(np.flatnonzero(self.scenario == index)[0])
            if self.game.num_units(config) != self.num_units or (
                    self.game.unit_teams(config) != self.game.unit_teams(self.configs[0])).any():
                raise ConfigError("configs", f"lane {lane} has other unit counts than lane 0: "
                                             "a batch's lanes must have the same units per team")
        self.auto_reset = auto_reset
        self.strict = strict
        self.unit_team = self.game.unit_teams(self.configs[0]).astype(np.int64)
        b = self.batch_size
        self.tick = np.zeros(b, dtype=np.int64)
        self.winner = np.full(b, NOT_OVER, dtype=np.int64)
        """Per lane: NOT_OVER while playing, else the winner of its last match (-1 a draw)."""
        self.reason = np.full(b, -1, dtype=np.int64)
        self.score = np.zeros((b, 2), dtype=np.int64)
        self.seeds = np.zeros(b, dtype=np.int64)
        """The seed of each lane's current match."""
        self.keys = np.zeros((b, 2), dtype=np.uint64)
        self.episodes = np.zeros(b, dtype=np.int64)
        """How many matches each lane has started since `reset`."""
        self._allocate(b)
        self.reset(seed)

    @staticmethod
    def _lane_configs(configs: Any, batch_size: int | None) -> list[Any]:
        if isinstance(configs, (list, tuple)):
            lane_configs = list(configs)
            if batch_size is not None and batch_size != len(lane_configs):
                raise ConfigError("batch_size", f"{batch_size} given with {len(lane_configs)} lane configs")
        else:
            if batch_size is None:
                raise ConfigError("batch_size", "give the number of lanes with a single config")
            if isinstance(batch_size, bool) or not isinstance(batch_size, (int, np.integer)):
                raise ConfigError("batch_size", f"must be an integer, got {batch_size!r}")
            lane_configs = [configs] * int(batch_size)
        if len(lane_configs) < 1:
            raise ConfigError("batch_size", f"a batch needs at least 1 lane, got {len(lane_configs)}")
        return lane_configs

    # -- lanes ---------------------------------------------------------------------------------
    @property
    def done(self) -> np.ndarray:
        """Per lane: its match is over (never true with auto-reset after a step returns)."""
        done: np.ndarray = self.winner != NOT_OVER
        return done

    def reset(self, seed: int = 0) -> None:
        """Start every lane anew: lane b plays seed ``seed + b`` first."""
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError("seed", f"must be a non-negative integer, got {seed!r}")
        self.base_seed = int(seed)
        self.episodes[:] = 0
        for lane in range(self.batch_size):
            self._start_lane(lane)

    def restart(self, lanes: Sequence[int] | np.ndarray) -> None:
        """Start the next match (the next seed) of each of `lanes` now, finished or not."""
        for lane in np.asarray(lanes, dtype=np.int64).reshape(-1).tolist():
            if not 0 <= lane < self.batch_size:
                raise IndexError(f"lane {lane} out of range 0..{self.batch_size - 1}")
            self._start_lane(lane)

    def _start_lane(self, lane: int) -> None:
        seed = self.base_seed + lane + int(self.episodes[lane]) * self.batch_size
        self.episodes[lane] += 1
        config = self.configs[int(self.scenario[lane])]
        self.load_lane(lane, self.game.initial_state(config, seed))
        self.seeds[lane] = seed
        self.keys[lane] = philox_key(seed)

    def lane_config(self, lane: int) -> ConfigT:
        return self.configs[int(self.scenario[lane])]

    def load_lane(self, lane: int, state: StateT) -> None:
        """Put a single-engine state into a lane (its generator stays the lane's seed's)."""
        self._load(lane, state)
        self.tick[lane] = self.game.tick(state)
        outcome = self.game.outcome(state)
        if outcome is None:
            self.winner[lane], self.reason[lane] = NOT_OVER, -1
            self.score[lane] = 0
        else:
            self.winner[lane] = -1 if outcome.winner is None else outcome.winner
            self.reason[lane] = self.REASONS.index(outcome.reason)
            self.score[lane] = outcome.score

    def lane_state(self, lane: int) -> StateT:
        """The single engine's state of a lane (a copy: stepping the batch does not change it)."""
        if not 0 <= lane < self.batch_size:
            raise IndexError(f"lane {lane} out of range 0..{self.batch_size - 1}")
        data = self._lane_data(lane)
        data["tick"] = int(self.tick[lane])
        if self.winner[lane] == NOT_OVER:
            data["outcome"] = None
        else:
            data["outcome"] = {"winner": None if self.winner[lane] == -1 else int(self.winner[lane]),
                               "score": self.score[lane].tolist(), "reason": self.REASONS[int(self.reason[lane])]}
        return self.game.state_from_data(self.lane_config(lane), data)

    def state_hashes(self) -> list[str]:
        """Every lane's single-engine state hash."""
        return [self.game.state_hash(self.lane_state(lane)) for lane in range(self.batch_size)]

    def legal_actions(self) -> np.ndarray:
        """The legal-action masks (B, units, actions) of the game's fixed actions."""
        mask = np.zeros((self.batch_size, self.num_units, self.num_actions), dtype=bool)
        self._fill_masks(mask)
        return mask

    # -- stepping ------------------------------------------------------------------------------
    def step(self, actions: Any) -> BatchStep:
        """Advance every playing lane by one tick with its row of `actions` (B, units)."""
        joint = self.coerce_actions(actions)
        given = joint.copy() if self.strict else joint
        b, n = self.batch_size, self.num_units
        invalid = np.zeros((b, n), dtype=bool)
        # The interpreted kernels' uint64 products wrap on purpose (as compiled ones do silently).
        with np.errstate(over="ignore"):
            self._validate(joint, invalid)
        if self.strict and invalid.any():
            lane = int(np.flatnonzero(invalid.any(axis=1))[0])
            self._raise_strict(lane, given[lane])
        result = BatchStep(
            invalid=invalid,
            rewards=np.zeros((b, 2)),
            local_rewards=np.zeros((b, n)),
            ended=np.zeros(b, dtype=bool),
            winner=np.full(b, NOT_OVER, dtype=np.int64),
            score=np.zeros((b, 2), dtype=np.int64),
            reason=np.full(b, -1, dtype=np.int64),
        )
        with np.errstate(over="ignore"):
            self._step(joint, result)
        result.ended[:] = (result.winner != NOT_OVER)
        if result.ended.any():
            ended = np.flatnonzero(result.ended)
            result.score[ended] = self.score[ended]
            result.reason[ended] = self.reason[ended]
            if self.auto_reset:
                for lane in ended.tolist():
                    result.final_states[lane] = self.lane_state(lane)
                    self._start_lane(lane)
        return result

    def coerce_actions(self, actions: Any) -> np.ndarray:
        """`actions` as a fresh (B, units) int64 array: NaN and infinities become an invalid
        action (INT64_MIN, as the single engine's cast gives), other floats truncate as there."""
        try:
            array = np.asarray(actions)
        except (TypeError, ValueError) as exc:
            raise InvalidActionError(f"actions must be a ({self.batch_size}, {self.num_units}) integer array: {exc}") from None
        expected = (self.batch_size, self.num_units)
        if array.shape != expected:
            raise InvalidActionError(f"actions must have shape {expected} (lanes, units), got {array.shape}")
        if array.dtype.kind in "iub":
            return array.astype(np.int64)
        if array.dtype.kind == "f":
            finite = np.isfinite(array) & (np.abs(array) < 2.0 ** 63)
            return np.where(finite, np.where(finite, array, 0).astype(np.int64), np.iinfo(np.int64).min)
        raise InvalidActionError(f"actions must be integers, got dtype {array.dtype}")

    def _raise_strict(self, lane: int, joint: np.ndarray) -> None:
        """Raise the single engine's strict-mode error for a lane, naming the lane."""
        state = self.lane_state(lane)
        try:
            self.game.step(state, joint, TickRng(int(self.seeds[lane])).for_tick(int(self.tick[lane])), strict=True)
        except InvalidActionError as exc:
            raise InvalidActionError(f"lane {lane}: {exc}") from None
        raise AssertionError(f"lane {lane}: the batch found an invalid action the single engine accepts")

    # -- per game ------------------------------------------------------------------------------
    @abstractmethod
    def _allocate(self, batch_size: int) -> None:
        """Create the game's lane arrays."""

    @abstractmethod
    def _load(self, lane: int, state: StateT) -> None:
        """Copy a single-engine state's game arrays into a lane."""

    @abstractmethod
    def _lane_data(self, lane: int) -> dict[str, Any]:
        """A lane's game arrays as `state_to_data` gives them (tick and outcome are added)."""

    @abstractmethod
    def _fill_masks(self, mask: np.ndarray) -> None:
        """Write the legal-action masks of every lane into `mask`."""

    @abstractmethod
    def _validate(self, joint: np.ndarray, invalid: np.ndarray) -> None:
        """Turn every invalid action of a playing lane into the no-op in `joint`, flagging it."""

    @abstractmethod
    def _step(self, joint: np.ndarray, result: BatchStep) -> None:
        """Step every playing lane with its validated actions, filling rewards and `result.winner`
        (and `self.winner`, `self.reason`, `self.score`) for the lanes that end."""


def random_actions(batch: BatchGame[Any, Any], rng: np.random.Generator, noop_rate: float = 0.0) -> np.ndarray:
    """Uniform random legal actions (B, units), each the no-op instead with `noop_rate`."""
    mask = batch.legal_actions()
    # The argmax of iid uniforms over the legal entries is uniform over them (the no-op, always
    # legal, also takes the measure-zero case of a zero draw).
    joint: np.ndarray = np.argmax(rng.random(mask.shape) * mask, axis=2)
    if noop_rate:
        joint[rng.random(joint.shape) < noop_rate] = 0
    return joint


def verify_against_single_engine(batch: BatchGame[Any, Any], ticks: int, *, policy_seed: int = 0,
                                 noop_rate: float = 0.0, junk_rate: float = 0.0,
                                 choose: Callable[[np.random.Generator], np.ndarray] | None = None) -> int:
    """Play `ticks` steps of random actions on `batch` beside a single-engine replica of every lane.

    After each step every lane's state hash, rewards, local rewards and invalid-action flags
    must equal the single engine's (from the same seed and joint actions), and so must each
    ended match's final state under auto-reset.  `junk_rate` of the actions are illegal, out of
    range or encoded (RTS targeted holds).  `choose`, given the policy's generator, replaces the
    random legal actions.  Raises AssertionError naming the lane and tick of the first difference;
    returns the number of lane-ticks compared.
    """
    game = batch.game
    policy = np.random.default_rng(policy_seed)
    states = [batch.lane_state(lane) for lane in range(batch.batch_size)]
    seeds = batch.seeds.tolist()
    rngs = [TickRng(seed) for seed in seeds]
    junk_values = np.array([-1, 1 << 40, -(1 << 62), *range(batch.num_actions, batch.num_actions + batch.num_units)],
                           dtype=np.int64)
    compared = 0
    for _ in range(ticks):
        joint = random_actions(batch, policy, noop_rate) if choose is None else choose(policy)
        if junk_rate:
            junk = policy.random(joint.shape) < junk_rate
            joint[junk] = policy.choice(junk_values, int(junk.sum()))
        result = batch.step(joint)
        hashes = batch.state_hashes()
        for lane, state in enumerate(states):
            where = f"lane {lane} (seed {seeds[lane]}) at tick {game.tick(state)}"
            if game.is_terminal(state):
                _same(np.zeros(batch.num_units, dtype=bool), result.invalid[lane], f"{where}: invalid-action flags")
                _same(np.zeros(2), result.rewards[lane], f"{where}: rewards of a finished match")
                _same_hash(game.state_hash(state), hashes[lane], f"{where}: a finished match")
                continue
            new_state, events = game.step(state, joint[lane], rngs[lane].for_tick(game.tick(state)))
            flagged = np.zeros(batch.num_units, dtype=bool)
            flagged[[e["unit"] for e in events if e["type"] == "invalid_action"]] = True
            _same(flagged, result.invalid[lane], f"{where}: invalid-action flags")
            _same(game.rewards(state, new_state, events), result.rewards[lane], f"{where}: rewards")
            _same(game.local_rewards(state, new_state, events), result.local_rewards[lane], f"{where}: local rewards")
            compared += 1
            if lane in result.final_states:
                _same_hash(game.state_hash(new_state), game.state_hash(result.final_states[lane]), f"{where}: final state")
                seeds[lane] = int(batch.seeds[lane])
                rngs[lane] = TickRng(seeds[lane])
                new_state = game.initial_state(batch.lane_config(lane), seeds[lane])
                where = f"lane {lane}: the next match (seed {seeds[lane]})"
            _same_hash(game.state_hash(new_state), hashes[lane], f"{where}: state hash")
            states[lane] = new_state
    return compared


def _same(expected: np.ndarray, got: np.ndarray, what: str) -> None:
    if not np.array_equal(expected, got):
        raise AssertionError(f"{what} differ from the single engine's: {expected.tolist()} != {got.tolist()}")


def _same_hash(expected: str, got: str, what: str) -> None:
    if expected != got:
        raise AssertionError(f"{what}: hash {got} differs from the single engine's {expected}")
