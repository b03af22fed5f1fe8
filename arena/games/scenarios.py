"""Scenarios are data: TOML files holding a name, a description and config overrides.

Each game ships its scenarios in `arena/games/<game>/scenarios/*.toml`.  Users add their own
without code, either by pointing `ARENA_SCENARIO_PATH` (folders, separated like PATH) at TOML
files that say which game they are for (`game = "rts"`), or by passing the path of a file
wherever a scenario name is expected.
"""

from __future__ import annotations

import copy
import functools
import os
import tomllib
from pathlib import Path
from typing import TYPE_CHECKING, Any

from arena.games.base import ConfigError

if TYPE_CHECKING:
    from arena.games.base import Game


def load_scenario_file(path: Path) -> dict[str, Any]:
    """Read one scenario file; a malformed one is a `ConfigError` naming the file."""
    try:
        stat = path.stat()
    except OSError as exc:
        raise ConfigError(str(path), f"cannot read scenario: {exc}") from None
    # Keyed by the file's modification time and size too, so an edited file is read again.
    return copy.deepcopy(_parsed_scenario_file(str(path), stat.st_mtime_ns, stat.st_size))


@functools.lru_cache(maxsize=256)
def _parsed_scenario_file(name: str, mtime_ns: int, size: int) -> dict[str, Any]:
    path = Path(name)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise ConfigError(str(path), f"cannot read scenario: {exc}") from None
    unknown = sorted(set(data) - {"name", "game", "description", "config"})
    if unknown:
        raise ConfigError(f"{path}: {unknown[0]}", "unknown scenario key (known: name, game, description, config)")
    data.setdefault("name", path.stem)
    data.setdefault("description", "")
    data.setdefault("config", {})
    return data


def packaged_scenarios(package_dir: Path, game: str) -> dict[str, dict[str, Any]]:
    """The scenarios shipped beside a game's rules plus those on ARENA_SCENARIO_PATH, by name."""
    found: dict[str, dict[str, Any]] = {}
    for path in sorted((package_dir / "scenarios").glob("*.toml")):
        data = load_scenario_file(path)
        found[data["name"]] = data
    for folder in filter(None, os.environ.get("ARENA_SCENARIO_PATH", "").split(os.pathsep)):
        for path in sorted(Path(folder).glob("*.toml")):
            data = load_scenario_file(path)
            if data.get("game") == game:
                found[data["name"]] = data
    return found


def resolve_scenario(game: Game[Any, Any], scenario: str | None) -> dict[str, Any]:
    """The data of a scenario given by name, or by the path of a TOML file."""
    known = game.scenarios()
    if scenario is None:
        return next(iter(known.values()))
    if scenario in known:
        return known[scenario]
    if scenario.endswith(".toml"):
        path = Path(scenario)
        if not path.is_file():
            raise ConfigError("scenario", f"no scenario file {scenario}")
        data = load_scenario_file(path)
        if data.get("game", game.name) != game.name:
            raise ConfigError("scenario", f"{scenario} is a scenario of {data['game']}, not {game.name}")
        return data
    raise ConfigError("scenario", f"unknown {game.name} scenario {scenario!r} (known: {', '.join(known)})")
