"""The tournament definition (`Plan`, from TOML or flags) and its schedule of matches.

A plan names a game, a scenario, the teams and a format:

* ``round_robin``: every unordered pair of teams plays `games` matches;
* ``gauntlet``: the `challenger` (default: the first team) plays every other team `games` times;
* ``swiss``: `rounds` rounds; each round pairs teams with close Swiss points (see `swiss_round`).

`games` is the number of matches per pairing and is always even: each match seed is played twice,
once with each team on side 0, so that the side (which matters in asymmetric scenarios such as
rts 10v13) and the seed's luck cancel out.  An odd `games` is rounded up (`Plan.games_requested`
keeps what was asked for).

Every match has a stable id (``m0000``, ``m0001``, ... in schedule order) and a seed derived from
the tournament seed with `derive_seed`, so a plan is reproducible: the same plan gives the same
matches with the same seeds, whatever runs them and however often it is interrupted.  A Swiss
round depends on the results of the rounds before it; `swiss_round` is a pure function of those
results, so a resumed Swiss tournament re-derives the same pairings.
"""

from __future__ import annotations

import importlib
import importlib.util
import itertools
import math
import sys
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from arena.games.base import ArenaError, ConfigError
from arena.games.config import config_from_data, config_to_data, param
from arena.match.runner import TimeBudget
from arena.seeding import derive_seed

FORMATS = ("round_robin", "gauntlet", "swiss")
PLAN_FORMAT = "arena-tournament/1"


@dataclass(frozen=True)
class Entrant:
    """One team of a tournament: its name in standings and the spec string that builds it."""

    name: str
    spec: str


@dataclass(frozen=True)
class _Fields:
    """The scalar fields of a plan, checked by `config_from_data` (keys, types, bounds)."""

    name: str = param("tournament", "the tournament's name (its folder under runs/tournaments by default)")
    game: str = param("", "rts or soccer, or an exact rules id")
    scenario: str | None = param(None, "a scenario name or a scenario TOML path (default: the game's first)")
    format: str = param("round_robin", "round_robin, gauntlet or swiss")
    games: int = param(2, "matches per pairing; even (odd is rounded up): each seed is played from both sides", min=1)
    rounds: int | None = param(None, "swiss: the number of rounds (default ceil(log2(teams)))", min=1)
    challenger: str | None = param(None, "gauntlet: the team that plays every other (default: the first)")
    seed: int = param(0, "the tournament seed; every match seed derives from it", min=0)
    side_handicap: bool = param(True, "rate the advantage of each side as a pseudo-player (see ratings.py)")
    modules: tuple[str, ...] = param((), "modules (dotted names or .py paths) that register extra teams")


@dataclass(frozen=True)
class Plan:
    """A tournament: what its results are a function of (the runner is not part of it)."""

    name: str
    game: str
    teams: tuple[Entrant, ...]
    scenario: str | None = None
    format: str = "round_robin"
    games: int = 2
    rounds: int | None = None
    challenger: str | None = None
    seed: int = 0
    overrides: Mapping[str, Any] = field(default_factory=dict)
    budget: TimeBudget = field(default_factory=TimeBudget)
    side_handicap: bool = True
    modules: tuple[str, ...] = ()
    games_requested: int | None = None
    """What `games` was before rounding up to even (None when it was even)."""

    # -- derived -------------------------------------------------------------------------------
    @property
    def names(self) -> list[str]:
        return [t.name for t in self.teams]

    def spec_of(self, name: str) -> str:
        for team in self.teams:
            if team.name == name:
                return team.spec
        raise KeyError(name)

    @property
    def swiss_rounds(self) -> int:
        n = len(self.teams)
        return self.rounds if self.rounds is not None else max(1, math.ceil(math.log2(n)))

    @property
    def matches_per_round(self) -> int:
        """Swiss: matches in one round (a team left over gets a bye)."""
        return (len(self.teams) // 2) * self.games

    @property
    def matches_planned(self) -> int:
        n = len(self.teams)
        if self.format == "round_robin":
            return n * (n - 1) // 2 * self.games
        if self.format == "gauntlet":
            return (n - 1) * self.games
        return self.swiss_rounds * self.matches_per_round

    @property
    def challenger_name(self) -> str:
        return self.challenger or self.teams[0].name

    # -- plain data ----------------------------------------------------------------------------
    def to_data(self) -> dict[str, Any]:
        data: dict[str, Any] = {
            "name": self.name,
            "game": self.game,
            "scenario": self.scenario,
            "format": self.format,
            "games": self.games,
            "rounds": self.rounds,
            "challenger": self.challenger,
            "seed": self.seed,
            "side_handicap": self.side_handicap,
            "modules": list(self.modules),
            "teams": [{"name": t.name, "spec": t.spec} for t in self.teams],
            "overrides": dict(self.overrides),
            "budget": config_to_data(self.budget),
        }
        return {k: v for k, v in data.items() if v is not None}

    def differences(self, other: "Plan") -> list[str]:
        """The fields in which two plans differ (for a resume against a stored plan)."""
        mine, theirs = self.to_data(), other.to_data()
        return sorted(k for k in set(mine) | set(theirs) if mine.get(k) != theirs.get(k))


# -- building and checking plans -------------------------------------------------------------

def plan_from_data(data: Mapping[str, Any], *, base_dir: Path | None = None, validate: bool = True) -> Plan:
    """A `Plan` from plain data (a parsed TOML file); `ConfigError` names the faulty field."""
    if not isinstance(data, Mapping):
        raise ConfigError("tournament", f"expected a table, got {type(data).__name__}")
    data = dict(data)
    data.pop("games_requested", None)
    teams_data = data.pop("teams", None)
    overrides = data.pop("overrides", {})
    budget_data = data.pop("budget", {})
    fields = config_from_data(_Fields, data)
    if not fields.game:
        raise ConfigError("game", "missing: name the game (rts or soccer)")
    if fields.format not in FORMATS:
        raise ConfigError("format", f"must be one of {', '.join(FORMATS)}, got {fields.format!r}")
    teams = _entrants(teams_data)
    if not isinstance(overrides, Mapping):
        raise ConfigError("overrides", f"expected a table of config fields, got {type(overrides).__name__}")
    budget = config_from_data(TimeBudget, budget_data, "budget")
    games = fields.games + (fields.games % 2)
    modules = tuple(_resolve_module(m, base_dir) for m in fields.modules)
    plan = Plan(
        name=fields.name, game=fields.game, teams=teams, scenario=fields.scenario, format=fields.format,
        games=games, rounds=fields.rounds, challenger=fields.challenger, seed=fields.seed,
        overrides=dict(overrides), budget=budget, side_handicap=fields.side_handicap, modules=modules,
        games_requested=fields.games if games != fields.games else None,
    )
    if validate:
        validate_plan(plan)
    return plan


def load_plan(path: str | Path, **changes: Any) -> Plan:
    """A plan from a TOML file; `changes` (not None) override its fields (command-line flags)."""
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArenaError(f"no tournament file {path}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ArenaError(f"{path}: not valid TOML: {exc}") from None
    data.setdefault("name", path.stem)
    for key, value in changes.items():
        if value is None:
            continue
        if key == "overrides":
            data["overrides"] = {**data.get("overrides", {}), **value}
        elif key == "budget":
            data["budget"] = {**data.get("budget", {}), **value}
        else:
            data[key] = value
    try:
        return plan_from_data(data, base_dir=path.parent)
    except ConfigError as exc:
        raise ConfigError("", f"{path}: {exc}") from None


def _entrants(value: Any) -> tuple[Entrant, ...]:
    if not isinstance(value, (list, tuple)) or not value:
        raise ConfigError("teams", "expected a list of team specs (or tables with name and spec)")
    entrants = []
    for i, item in enumerate(value):
        where = f"teams[{i}]"
        if isinstance(item, str):
            if not item.strip():
                raise ConfigError(where, "empty team spec")
            entrants.append(Entrant(item.strip(), item.strip()))
        elif isinstance(item, Mapping):
            unknown = sorted(set(item) - {"name", "spec"})
            if unknown:
                raise ConfigError(f"{where}.{unknown[0]}", "unknown field (known: name, spec)")
            spec = item.get("spec")
            if not isinstance(spec, str) or not spec.strip():
                raise ConfigError(f"{where}.spec", "expected a team spec string")
            name = item.get("name", spec)
            if not isinstance(name, str) or not name.strip():
                raise ConfigError(f"{where}.name", "expected a non-empty string")
            entrants.append(Entrant(name.strip(), spec.strip()))
        else:
            raise ConfigError(where, f"expected a spec string or a table, got {type(item).__name__}")
    seen: set[str] = set()
    for i, entrant in enumerate(entrants):
        if entrant.name in seen:
            raise ConfigError(f"teams[{i}]", f"team {entrant.name!r} is listed twice "
                                              "(give the same spec two names with {name = ..., spec = ...})")
        seen.add(entrant.name)
    if len(entrants) < 2:
        raise ConfigError("teams", "a tournament needs at least two teams")
    return tuple(entrants)


def _resolve_module(module: str, base_dir: Path | None) -> str:
    if module.endswith(".py"):
        path = Path(module)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return str(path.resolve())
    return module


def import_modules(modules: Iterable[str]) -> None:
    """Import the plan's team modules (dotted names or .py paths) so that their teams register."""
    for module in modules:
        if module.endswith(".py"):
            name = "arena_tournament_teams_" + Path(module).stem
            if name in sys.modules:
                continue
            spec = importlib.util.spec_from_file_location(name, module)
            if spec is None or spec.loader is None:
                raise ConfigError("modules", f"cannot load {module}")
            loaded = importlib.util.module_from_spec(spec)
            sys.modules[name] = loaded
            try:
                spec.loader.exec_module(loaded)
            except FileNotFoundError:
                del sys.modules[name]
                raise ConfigError("modules", f"no such file {module}") from None
        else:
            try:
                importlib.import_module(module)
            except ImportError as exc:
                raise ConfigError("modules", f"cannot import {module}: {exc}") from None


def validate_plan(plan: Plan) -> None:
    """Check the plan against the game and the team registry: game, scenario, overrides, specs."""
    from ai.registry import make_team
    from arena.games import get_game

    game = get_game(plan.game)
    try:
        game.make_config(plan.scenario, dict(plan.overrides))
    except ConfigError as exc:
        if exc.field in ("scenario", ""):
            raise
        message = str(exc)[len(exc.field) + 2:]
        raise ConfigError(f"overrides.{exc.field}", message) from None
    if plan.format == "gauntlet" and plan.challenger is not None and plan.challenger not in plan.names:
        raise ConfigError("challenger", f"{plan.challenger!r} is not one of the teams ({', '.join(plan.names)})")
    if plan.format != "gauntlet" and plan.challenger is not None:
        raise ConfigError("challenger", "only a gauntlet has a challenger")
    if plan.format != "swiss" and plan.rounds is not None:
        raise ConfigError("rounds", "only a Swiss tournament has rounds")
    import_modules(plan.modules)
    for i, entrant in enumerate(plan.teams):
        try:
            team = make_team(entrant.spec, game.name)
        except ArenaError as exc:
            raise ConfigError(f"teams[{i}]", str(exc)) from None
        try:
            team.close()
        except Exception:
            pass


# -- the schedule ----------------------------------------------------------------------------

@dataclass(frozen=True)
class MatchEntry:
    """One scheduled match."""

    id: str
    index: int
    """Its place in schedule order (ratings are computed in this order)."""
    round: int
    teams: tuple[str, str]
    """The entrants' names: side 0, then side 1."""
    seed: int
    pairing: tuple[str, str]
    """The pairing it belongs to, in plan order (the same for both legs)."""
    leg: int
    """0: the pairing's first team plays side 0; 1: the sides are swapped (same seed)."""

    def to_data(self) -> dict[str, Any]:
        return {"id": self.id, "index": self.index, "round": self.round, "teams": list(self.teams),
                "seed": self.seed}


def match_id(index: int) -> str:
    return f"m{index:04d}"


def _pairing_matches(plan: Plan, pairs: Sequence[tuple[int, int]], round_: int, start: int) -> list[MatchEntry]:
    """`games` matches for each pair (i, j) of team indices: games/2 seeds, each on both sides.

    Seeds come outermost so that a tournament stopped early has played every pairing about as
    often as every other.
    """
    names = plan.names
    entries: list[MatchEntry] = []
    for game in range(plan.games // 2):
        for i, j in pairs:
            a, b = sorted((i, j))
            seed = derive_seed(plan.seed, round_, a, b, game)
            for leg, (x, y) in enumerate(((i, j), (j, i))):
                index = start + len(entries)
                entries.append(MatchEntry(match_id(index), index, round_, (names[x], names[y]), seed,
                                          (names[i], names[j]), leg))
    return entries


def schedule(plan: Plan) -> list[MatchEntry]:
    """The full schedule of a round robin or a gauntlet (Swiss: use `swiss_round`)."""
    n = len(plan.teams)
    if plan.format == "round_robin":
        return _pairing_matches(plan, list(itertools.combinations(range(n), 2)), 0, 0)
    if plan.format == "gauntlet":
        c = plan.names.index(plan.challenger_name)
        return _pairing_matches(plan, [(c, j) for j in range(n) if j != c], 0, 0)
    raise ValueError("a Swiss schedule is built round by round: use swiss_round")


# -- Swiss -----------------------------------------------------------------------------------

def match_points(record: Mapping[str, Any]) -> dict[str, float]:
    """Swiss points of one result: 1 for a win, 1/2 each for a draw, 0 for a loss or a failed match."""
    teams = record["teams"]
    winner = record.get("winner")
    if record.get("failed") and winner is None:
        return {teams[0]: 0.0, teams[1]: 0.0}
    if winner is None:
        return {teams[0]: 0.5, teams[1]: 0.5}
    return {t: (1.0 if t == winner else 0.0) for t in teams}


@dataclass
class SwissTable:
    """Swiss points, opponents met and byes after some rounds."""

    points: dict[str, float]
    met: dict[str, set[str]]
    byes: dict[str, int]

    def buchholz(self, name: str) -> float:
        return sum(self.points[o] for o in self.met[name])

    def ranking(self, names: Sequence[str]) -> list[str]:
        """By points, then Buchholz (opponents' points), then plan order: deterministic."""
        order = {n: i for i, n in enumerate(names)}
        return sorted(names, key=lambda n: (-self.points[n], -self.buchholz(n), order[n]))


def _swiss_history(plan: Plan, records: Iterable[Mapping[str, Any]], upto: int) -> tuple[SwissTable, list[str | None]]:
    """The table before round `upto`, and the bye of each round before it, built round by round."""
    names = plan.names
    by_round: dict[int, list[Mapping[str, Any]]] = {}
    for record in records:
        if record["teams"][0] in names and record["teams"][1] in names:
            by_round.setdefault(int(record.get("round", 0)), []).append(record)
    table = SwissTable({n: 0.0 for n in names}, {n: set() for n in names}, {n: 0 for n in names})
    byes: list[str | None] = []
    for r in range(upto + 1):
        bye = None
        if len(names) % 2 == 1:
            ranking = table.ranking(names)
            fewest = min(table.byes.values())
            bye = next(n for n in reversed(ranking) if table.byes[n] == fewest)
        byes.append(bye)
        if r == upto:
            break
        for record in by_round.get(r, []):
            a, b = record["teams"]
            table.met[a].add(b)
            table.met[b].add(a)
            for team, pts in match_points(record).items():
                table.points[team] += pts
        if bye is not None:
            table.byes[bye] += 1
            table.points[bye] += plan.games  # a bye scores as winning every game of a pairing
    return table, byes


def swiss_table(plan: Plan, records: Iterable[Mapping[str, Any]], before_round: int) -> SwissTable:
    """The table after rounds 0 .. before_round - 1 (records of later rounds are ignored)."""
    return _swiss_history(plan, records, before_round)[0]


def swiss_bye(plan: Plan, records: Iterable[Mapping[str, Any]], round_: int) -> str | None:
    """The team with a bye in `round_` (odd number of teams): the lowest ranked of those with the fewest byes."""
    return _swiss_history(plan, records, round_)[1][round_]


def swiss_pairs(plan: Plan, records: Iterable[Mapping[str, Any]], round_: int) -> list[tuple[str, str]]:
    """The pairs of round `round_`, from the results of the rounds before it.

    Teams are ranked (points, Buchholz, plan order); the top unpaired team meets the next one it
    has not met yet, backtracking when a later team would be left without a new opponent; if no
    pairing without a rematch exists, rematches are allowed (adjacent teams of the ranking).
    """
    table, byes = _swiss_history(plan, records, round_)
    ranking = table.ranking(plan.names)
    bye = byes[round_]
    players = [n for n in ranking if n != bye]
    pairs = _pair_without_rematch(players, table.met)
    if pairs is None:
        pairs = [(players[k], players[k + 1]) for k in range(0, len(players) - 1, 2)]
    return pairs


def _pair_without_rematch(players: list[str], met: Mapping[str, set[str]],
                          budget: list[int] | None = None) -> list[tuple[str, str]] | None:
    budget = budget if budget is not None else [20000]
    if not players:
        return []
    first, rest = players[0], players[1:]
    for k, other in enumerate(rest):
        if other in met[first]:
            continue
        budget[0] -= 1
        if budget[0] < 0:
            return None
        tail = _pair_without_rematch(rest[:k] + rest[k + 1:], met, budget)
        if tail is not None:
            return [(first, other), *tail]
    return None


def swiss_round(plan: Plan, records: Iterable[Mapping[str, Any]], round_: int) -> list[MatchEntry]:
    """The matches of Swiss round `round_`; `records` must hold every result of the rounds before."""
    index = {n: i for i, n in enumerate(plan.names)}
    pairs = [(index[a], index[b]) for a, b in swiss_pairs(plan, records, round_)]
    return _pairing_matches(plan, pairs, round_, round_ * plan.matches_per_round)
