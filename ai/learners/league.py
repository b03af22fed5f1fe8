"""Leagues and curricula: which opponent each training episode plays.

A league is a list of opponents with weights, ``aggressive:1,scripted:2,self:1``: a team spec
(any registered team, a trained team file included) or ``self``, the learner's own past selves.
Every `snapshot_every` episodes the learner's weights are saved into a pool of at most
`pool_size` snapshots (the oldest leaves first; the untrained learner is the pool's first
member), and an episode that draws ``self`` plays a snapshot drawn uniformly from the pool.

A curriculum is a list of phases by episode count, each with its own league (the last phase
lasts to the end of the run), from a TOML file::

    learner = "cgrl"          # optional: must agree with --learner
    snapshot_every = 50       # optional (default 50)
    pool_size = 5             # optional (default 5)

    [[phase]]
    episodes = 200
    league = "aggressive"

    [[phase]]
    league = "aggressive:1,scripted:2,self:1"

Each episode's opponent is drawn from one seeded generator whose state is checkpointed with the
run, so a run, killed and resumed or not, is a pure function of its setup and seed.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ai.learners.config import LEARNERS
from ai.spec import SpecError, parse_spec
from arena.games.base import ArenaError

SELF = "self"
"""The league entry that stands for the learner's own past selves (the snapshot pool)."""
DEFAULT_SNAPSHOT_EVERY = 50
DEFAULT_POOL_SIZE = 5


class LeagueError(ArenaError, ValueError):
    """A league or curriculum that names an unknown team, holds impossible weights or cannot be read."""


@dataclass(frozen=True)
class Opponent:
    """One league entry: a team spec (or ``self``) and its weight."""

    spec: str
    weight: float


@dataclass(frozen=True)
class Phase:
    """A span of training episodes and the league its episodes draw from."""

    league: tuple[Opponent, ...]
    episodes: int | None = None
    """Episodes in the phase (None: to the end of the run; only the last phase)."""

    @property
    def probabilities(self) -> np.ndarray:
        weights = np.array([entry.weight for entry in self.league], dtype=np.float64)
        probabilities: np.ndarray = weights / weights.sum()
        return probabilities


@dataclass(frozen=True)
class Curriculum:
    """Phases of leagues, and the self-play pool they share."""

    phases: tuple[Phase, ...]
    snapshot_every: int = DEFAULT_SNAPSHOT_EVERY
    pool_size: int = DEFAULT_POOL_SIZE
    learner: str | None = None
    """The learner the curriculum is written for (None: any)."""

    def __post_init__(self) -> None:
        if not self.phases:
            raise LeagueError("a curriculum needs at least one phase")
        for k, phase in enumerate(self.phases):
            if phase.episodes is None and k != len(self.phases) - 1:
                raise LeagueError(f"phase {k + 1} needs `episodes` (only the last phase may run to the end)")
            if phase.episodes is not None and phase.episodes < 1:
                raise LeagueError(f"phase {k + 1}: episodes must be >= 1, got {phase.episodes}")
        if self.snapshot_every < 1:
            raise LeagueError(f"snapshot_every must be >= 1, got {self.snapshot_every}")
        if self.pool_size < 1:
            raise LeagueError(f"pool_size must be >= 1, got {self.pool_size}")
        if self.learner is not None and self.learner not in LEARNERS:
            raise LeagueError(f"unknown learner {self.learner!r} in the curriculum (known: {', '.join(LEARNERS)})")

    @classmethod
    def single(cls, league: tuple[Opponent, ...], snapshot_every: int = DEFAULT_SNAPSHOT_EVERY,
               pool_size: int = DEFAULT_POOL_SIZE) -> "Curriculum":
        """One league for the whole run."""
        return cls((Phase(league),), snapshot_every, pool_size)

    @property
    def self_play(self) -> bool:
        return any(entry.spec == SELF for phase in self.phases for entry in phase.league)

    def phase_of(self, episode: int) -> int:
        """The index of the phase that training episode `episode` (0-based) belongs to."""
        start = 0
        for k, phase in enumerate(self.phases):
            if phase.episodes is None or episode < start + phase.episodes:
                return k
            start += phase.episodes
        return len(self.phases) - 1

    def opponents(self) -> list[str]:
        """Every team spec the curriculum names (``self`` apart), in order, once each."""
        return list(dict.fromkeys(e.spec for phase in self.phases for e in phase.league if e.spec != SELF))

    def to_data(self) -> dict[str, Any]:
        """A JSON-able form (kept in run.json, so a resume can check it trains the same way)."""
        return {"snapshot_every": self.snapshot_every, "pool_size": self.pool_size, "learner": self.learner,
                "phases": [{"episodes": p.episodes, "league": [[e.spec, e.weight] for e in p.league]}
                           for p in self.phases]}


def parse_league(text: str, where: str = "--league") -> tuple[Opponent, ...]:
    """``"aggressive:1,scripted(seed=3):2,self"`` -> opponents with weights (a missing weight is 1).

    Commas inside a spec's parentheses do not split; a weight is what follows the last colon
    when it is a number (``cgrl:soccer_4v4`` is a spec, ``cgrl:soccer_4v4:2`` that spec at 2)."""
    entries = []
    for part in _split_top_level(text):
        part = part.strip()
        if not part:
            raise LeagueError(f"{where}: an empty entry in {text!r}")
        spec, weight = part, 1.0
        head, sep, tail = part.rpartition(":")
        if sep and ")" not in tail:
            try:
                weight = float(tail)
                spec = head.strip()
            except ValueError:
                pass  # `cgrl:soccer_4v4`: the colon belongs to the spec
        entries.append(Opponent(spec, weight))
    return check_league(entries, where)


def check_league(entries: list[Opponent], where: str) -> tuple[Opponent, ...]:
    """The entries, or a `LeagueError` naming the first impossible weight or malformed spec."""
    if not entries:
        raise LeagueError(f"{where}: a league needs at least one opponent")
    for entry in entries:
        if not math.isfinite(entry.weight) or entry.weight < 0:
            raise LeagueError(f"{where}: the weight of {entry.spec!r} must be a finite number >= 0, got {entry.weight}")
        if entry.spec != SELF:
            try:
                parse_spec(entry.spec)
            except SpecError as exc:
                raise LeagueError(f"{where}: {exc}") from None
    if sum(entry.weight for entry in entries) <= 0:
        raise LeagueError(f"{where}: every weight is 0; at least one opponent needs a weight > 0")
    return tuple(entries)


def _split_top_level(text: str) -> list[str]:
    parts: list[str] = []
    current: list[str] = []
    depth = 0
    for char in text:
        depth += (char == "(") - (char == ")")
        if char == "," and depth == 0:
            parts.append("".join(current))
            current = []
        else:
            current.append(char)
    parts.append("".join(current))
    return parts


def load_curriculum(path: str | Path) -> Curriculum:
    """A curriculum from a TOML file (see the module's docs); `LeagueError` names what is wrong."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise LeagueError(f"cannot read curriculum {path}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise LeagueError(f"curriculum {path} is not valid TOML: {exc}") from None
    unknown = sorted(set(data) - {"learner", "snapshot_every", "pool_size", "phase"})
    if unknown:
        raise LeagueError(f"curriculum {path}: unknown key {unknown[0]!r} (known: learner, snapshot_every, pool_size, phase)")
    phases_data = data.get("phase")
    if not isinstance(phases_data, list) or not phases_data:
        raise LeagueError(f"curriculum {path}: needs at least one [[phase]] with a league")
    phases = []
    for k, item in enumerate(phases_data):
        where = f"curriculum {path}, phase {k + 1}"
        extra = sorted(set(item) - {"episodes", "league"})
        if extra:
            raise LeagueError(f"{where}: unknown key {extra[0]!r} (known: episodes, league)")
        episodes = item.get("episodes")
        if episodes is not None and (not isinstance(episodes, int) or isinstance(episodes, bool)):
            raise LeagueError(f"{where}: episodes must be an integer, got {episodes!r}")
        phases.append(Phase(_league_data(item.get("league"), where), episodes))
    try:
        return Curriculum(tuple(phases), _int(data, "snapshot_every", DEFAULT_SNAPSHOT_EVERY, path),
                          _int(data, "pool_size", DEFAULT_POOL_SIZE, path), data.get("learner"))
    except LeagueError as exc:
        raise LeagueError(f"curriculum {path}: {exc}") from None


def _league_data(value: Any, where: str) -> tuple[Opponent, ...]:
    """A phase's league: a string like --league's, or a table of spec = weight."""
    if isinstance(value, str):
        return parse_league(value, where)
    if isinstance(value, dict):
        entries = []
        for spec, weight in value.items():
            if isinstance(weight, bool) or not isinstance(weight, (int, float)):
                raise LeagueError(f"{where}: the weight of {spec!r} must be a number, got {weight!r}")
            entries.append(Opponent(spec, float(weight)))
        return check_league(entries, where)
    raise LeagueError(f"{where}: league must be a string (\"scripted:2,self:1\") or a table of spec = weight")


def _int(data: dict[str, Any], key: str, default: int, path: Path) -> int:
    value = data.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int):
        raise LeagueError(f"curriculum {path}: {key} must be an integer, got {value!r}")
    return value


@dataclass
class LeagueState:
    """What a run's league carries from episode to episode: the opponent generator and the pool.

    `pool` lists snapshot episodes (0: the untrained learner, which has no file); the snapshot
    of episode e is ``league/self_<e>.npz`` in the run's folder."""

    generator: np.random.Generator
    pool: list[int] = field(default_factory=lambda: [0])

    @classmethod
    def fresh(cls, seed: int) -> "LeagueState":
        return cls(np.random.default_rng(seed))

    def to_data(self) -> dict[str, Any]:
        return {"generator": self.generator.bit_generator.state, "pool": list(self.pool)}

    @classmethod
    def from_data(cls, data: dict[str, Any]) -> "LeagueState":
        generator = np.random.default_rng()
        try:
            generator.bit_generator.state = data["generator"]
            pool = [int(e) for e in data["pool"]]
        except (KeyError, TypeError, ValueError) as exc:
            raise LeagueError(f"the run's league state is damaged: {exc}") from None
        return cls(generator, pool)

    def draw(self, phase: Phase) -> str:
        """The opponent of the next episode: a team spec, or ``self@E`` (the snapshot of episode E)."""
        entry = phase.league[int(self.generator.choice(len(phase.league), p=phase.probabilities))]
        if entry.spec != SELF:
            return entry.spec
        return f"{SELF}@{self.pool[int(self.generator.integers(len(self.pool)))]}"

    def add_snapshot(self, episode: int, pool_size: int) -> list[int]:
        """Put the snapshot of `episode` in the pool; the snapshots that leave it (oldest first)."""
        self.pool.append(episode)
        dropped = self.pool[:-pool_size] if len(self.pool) > pool_size else []
        self.pool = self.pool[len(dropped):]
        return dropped


def snapshot_path(out: Path, episode: int) -> Path:
    """The file of the learner's snapshot after `episode` training episodes."""
    return Path(out) / "league" / f"self_{episode}.npz"
