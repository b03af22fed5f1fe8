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
from arena.games.kit import GameKit, get_kit

_GAMES: dict[str, Game[Any, Any]] = {}
_KITS: dict[str, GameKit] = {}
_NEUTRAL_KIT = GameKit()


def register(game: Game[Any, Any], kit: GameKit | None = None) -> Game[Any, Any]:
    """Add a rules version to the registry, with its family's kit (done by each game package on import)."""
    _GAMES[game.rules_id] = game
    if kit is not None:
        _KITS[game.name] = kit
    return game


def kit_of(game: Game[Any, Any]) -> GameKit:
    """The kit of a game's family (`GameKit`, the game-neutral one, when it registered none)."""
    return _KITS.get(game.name, _NEUTRAL_KIT)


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
    "NOOP", "ArenaError", "ConfigError", "Event", "Game", "GameKit", "GameOverError", "InvalidActionError",
    "Outcome", "TickRng", "get_game", "get_kit", "kit_of", "list_games", "register",
]
