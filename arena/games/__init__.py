"""The registry of games.  `get_game("rts")` is the newest rules, `get_game("rts_v1")` one version.

Games besides the built-in two plug in without an edit to Arena, found on first use in two ways:

- ``ARENA_GAME_PATH``: folders separated like PATH, each either a game package (a folder with an
  ``__init__.py`` that calls `register`) or a folder of such packages.  The package's parent goes on
  ``sys.path`` and the package is imported by its folder name, so its states pickle between
  processes that share the variable (tournament workers inherit it).
- the ``arena.games`` entry-point group of installed distributions: each entry point names a
  module that registers its game when imported (``tag = "my_games.tag"`` in a pyproject's
  ``[project.entry-points."arena.games"]``).
"""

from __future__ import annotations

import importlib
import os
import sys
from importlib.metadata import entry_points
from pathlib import Path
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


GAME_PATH_VARIABLE = "ARENA_GAME_PATH"
ENTRY_POINT_GROUP = "arena.games"
_plugins_loaded: set[str] = set()
"""The plug-in sources already imported: ``path:<folder>`` and ``entry:<name>``."""
_scanned: dict[str, object] = {"path": None, "entry_points": False}
"""The ``ARENA_GAME_PATH`` value last loaded in full, and whether the entry points were: `get_game`
runs for every match and replay, so the folders are listed again only when the variable changes,
and the installed distributions once."""


def _load_builtin() -> None:
    import arena.games.rts  # noqa: F401  (registers rts_v1)
    import arena.games.soccer  # noqa: F401  (registers soccer_v1)

    _load_plugins()


def _game_packages(folder: Path) -> list[Path]:
    """The game packages an ``ARENA_GAME_PATH`` entry names: itself, or the packages inside it."""
    if not folder.is_dir():
        raise ConfigError(GAME_PATH_VARIABLE, f"{folder} is not a folder")
    if (folder / "__init__.py").is_file():
        return [folder]
    return sorted(p for p in folder.iterdir() if (p / "__init__.py").is_file())


def _import_plugin(module: str, source: str) -> None:
    try:
        importlib.import_module(module)
    except ArenaError:
        raise
    except Exception as exc:
        raise ConfigError(GAME_PATH_VARIABLE if source.startswith("path:") else ENTRY_POINT_GROUP,
                          f"the game {module!r} ({source[5:]}) failed to load: {type(exc).__name__}: {exc}") from exc


def _load_plugins() -> None:
    """Import the games on ``ARENA_GAME_PATH`` and in the ``arena.games`` entry points (each once)."""
    path = os.environ.get(GAME_PATH_VARIABLE, "")
    if path != _scanned["path"]:
        _load_game_path(path)
        _scanned["path"] = path
    if not _scanned["entry_points"]:
        _load_entry_points()
        _scanned["entry_points"] = True


def _load_game_path(path: str) -> None:
    for entry in filter(None, path.split(os.pathsep)):
        for package in _game_packages(Path(entry).resolve()):
            key = f"path:{package}"
            if key in _plugins_loaded:
                continue
            loaded = sys.modules.get(package.name)
            if loaded is not None and Path(getattr(loaded, "__file__", "") or "").parent != package:
                raise ConfigError(GAME_PATH_VARIABLE, f"the game folder {package} is named like the loaded module "
                                                      f"{package.name!r}; rename the folder")
            if str(package.parent) not in sys.path:
                sys.path.append(str(package.parent))
            _import_plugin(package.name, key)
            _plugins_loaded.add(key)


def _load_entry_points() -> None:
    for point in entry_points(group=ENTRY_POINT_GROUP):
        key = f"entry:{point.name}"
        if key not in _plugins_loaded:
            _import_plugin(point.value.split(":")[0], key)
            _plugins_loaded.add(key)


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
