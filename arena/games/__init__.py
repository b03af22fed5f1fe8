"""The registry of games.  `get_game("rts")` is the newest rules, `get_game("rts_v1")` one version."""

from __future__ import annotations

from typing import Any

from arena.games.base import (
    NOOP,
    ArenaError,
    ConfigError,
    Event,
    Game,
    GameOverError,
    InvalidActionError,
    Outcome,
    TickRng,
)

_GAMES: dict[str, Game[Any, Any]] = {}


def register(game: Game[Any, Any]) -> Game[Any, Any]:
    """Add a rules version to the registry (done by each game package on import)."""
    _GAMES[game.rules_id] = game
    return game


def _load_builtin() -> None:
    import arena.games.rts  # noqa: F401  (registers rts_v1)
    import arena.games.soccer  # noqa: F401  (registers soccer_v1)


def get_game(name: str) -> Game[Any, Any]:
    """A game by family name (newest version) or exact rules id; `ConfigError` if unknown."""
    _load_builtin()
    if name in _GAMES:
        return _GAMES[name]
    versions = [g for g in _GAMES.values() if g.name == name]
    if versions:
        return max(versions, key=lambda g: g.version)
    known = sorted({g.name for g in _GAMES.values()} | set(_GAMES))
    raise ConfigError("game", f"unknown game {name!r} (known: {', '.join(known)})")


def list_games() -> list[Game[Any, Any]]:
    """Every registered rules version, sorted by id."""
    _load_builtin()
    return [_GAMES[k] for k in sorted(_GAMES)]


__all__ = [
    "NOOP", "ArenaError", "ConfigError", "Event", "Game", "GameOverError", "InvalidActionError",
    "Outcome", "TickRng", "get_game", "list_games", "register",
]
