"""The registry of teams: spec strings -> Team objects, per game.

A team is registered for one or more games under a name; `make_team("scripted(seed=3)", "rts")`
parses the spec, finds the entry and checks the arguments against the factory's signature, so a
typo is a clear `SpecError` instead of a crash mid-match.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, replace
from typing import Callable, Iterable

from ai.spec import SpecError, TeamSpec, parse_spec
from ai.team import Team

TeamFactory = Callable[..., Team]


@dataclass(frozen=True)
class TeamEntry:
    """One registered team: its name, the game it plays and how to build it."""

    name: str
    game: str
    factory: TeamFactory
    doc: str

    def parameters(self) -> list[str]:
        return [p for p in inspect.signature(self.factory).parameters if p not in ("self",)]


_TEAMS: dict[tuple[str, str], TeamEntry] = {}


ANY_GAME = "*"
"""The game of a team that plays every game (one that needs nothing but the legal-action masks)."""


def register_team(name: str, games: Iterable[str], doc: str = "") -> Callable[[TeamFactory], TeamFactory]:
    """Decorator: register a Team class (or factory taking keyword arguments) for `games`
    (`ANY_GAME` among them: for any game, including those plugged in later)."""

    def decorate(factory: TeamFactory) -> TeamFactory:
        text = doc or (inspect.getdoc(factory) or "").split("\n")[0]
        for game in games:
            _TEAMS[(name, game)] = TeamEntry(name, game, factory, text)
        return factory

    return decorate


def unregister_team(name: str) -> None:
    """Remove a team from every game (for tests and plugins that clean up after themselves)."""
    for key in [k for k in _TEAMS if k[0] == name]:
        del _TEAMS[key]


def _load_builtin() -> None:
    import ai.builtin  # noqa: F401  (registers the built-in teams)
    from arena.games import list_games

    list_games()  # games plugged in from outside (ARENA_GAME_PATH, entry points) may register teams


def list_teams(game: str | None = None) -> list[TeamEntry]:
    """Every registered team (of one game, if given), sorted by name then game; a team of
    `ANY_GAME` is listed once for each registered game."""
    _load_builtin()
    from arena.games import list_games

    games = [game] if game is not None else sorted({g.name for g in list_games()})
    entries = [e for e in _TEAMS.values() if e.game in games]
    entries += [replace(e, game=g) for e in _TEAMS.values() if e.game == ANY_GAME
                for g in games if (e.name, g) not in _TEAMS]
    return sorted(entries, key=lambda e: (e.name, e.game))


def make_team(spec: str | TeamSpec, game: str) -> Team:
    """Build a team from its spec for `game` (a family name such as ``"rts"``)."""
    _load_builtin()
    parsed = parse_spec(spec) if isinstance(spec, str) else spec
    entry = _TEAMS.get((parsed.name, game)) or _TEAMS.get((parsed.name, ANY_GAME))
    if entry is None:
        names = sorted({n for n, g in _TEAMS if g in (game, ANY_GAME)})
        other = sorted(g for n, g in _TEAMS if n == parsed.name)
        if other:
            raise SpecError(f"team {parsed.name!r} does not play {game} (it plays: {', '.join(other)})")
        raise SpecError(f"unknown team {parsed.name!r} for {game} (known: {', '.join(names)})")
    signature = inspect.signature(entry.factory)
    accepts_any = any(p.kind is p.VAR_KEYWORD for p in signature.parameters.values())
    known = [p for p in signature.parameters if p != "self"]
    for key, _ in parsed.args:
        if key not in known and not accepts_any:
            listed = ", ".join(known) or "none"
            raise SpecError(f"team {parsed.name!r} has no argument {key!r} (its arguments: {listed})")
    try:
        team = entry.factory(**parsed.kwargs)
    except (TypeError, ValueError) as exc:
        raise SpecError(f"team {str(parsed)!r}: {exc}") from None
    team.spec = str(parsed)
    return team
