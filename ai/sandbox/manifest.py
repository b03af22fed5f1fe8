"""`bot.toml`: what a bot folder declares about itself (docs/bot-protocol.md, "Bots as folders").

    name = "nearest"              # required: letters, digits, "_", "-", "."
    language = "python"           # free text, shown to people
    build = "gcc -O2 -o bot bot.c"  # optional, run once in the sandbox with the folder writable
    run = "python3 bot.py"        # required, run in the sandbox with the folder read-only

    [resources]                   # optional requests, each within the server's caps (`SERVER_CAPS`)
    memory_mb = 256
    max_processes = 16
    cpus = 0.5
    scratch_mb = 16
    build_timeout_s = 60
"""

from __future__ import annotations

import re
import shlex
import tomllib
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from arena.games.base import ArenaError

MANIFEST = "bot.toml"
_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}")
_TOP_LEVEL = ("name", "language", "build", "run", "resources")


class ManifestError(ArenaError, ValueError):
    """A bot folder whose manifest is missing or wrong."""


@dataclass(frozen=True)
class Resources:
    """What one sandboxed bot may use; a manifest asks for less (or as much), never more."""

    memory_mb: int = 512
    """Memory of all the bot's processes together (and each one's address space)."""
    max_processes: int = 64
    """Processes and threads running at once, the bot itself included."""
    cpus: float = 1.0
    """CPU time in cores: a bot spinning on every core gets this much, no more."""
    scratch_mb: int = 64
    """Size of the writable scratch space /tmp (a tmpfs; it counts toward memory_mb too)."""
    build_timeout_s: float = 120.0
    """Wall time the build step may take."""


SERVER_CAPS = Resources()
"""The most a manifest may request; also what a bot gets for what it does not request."""


@dataclass(frozen=True)
class BotManifest:
    """A validated bot folder: its manifest's fields and the folder itself (absolute)."""

    folder: Path
    name: str
    run: str
    language: str = ""
    build: str | None = None
    resources: Resources = field(default_factory=Resources)

    @property
    def run_argv(self) -> list[str]:
        return shlex.split(self.run)

    @property
    def build_argv(self) -> list[str] | None:
        return shlex.split(self.build) if self.build else None


def load_manifest(folder: str | Path, caps: Resources = SERVER_CAPS) -> BotManifest:
    """Read and check ``DIR/bot.toml``; `ManifestError` names the first problem in one line."""
    root = Path(folder).expanduser()
    if not root.is_dir():
        raise ManifestError(f"bot folder {str(folder)!r} is not a folder")
    root = root.resolve()
    path = root / MANIFEST
    if not path.is_file():
        raise ManifestError(f"bot folder {str(folder)!r} has no {MANIFEST}")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ManifestError(f"{path}: not valid TOML: {exc}") from None
    unknown = sorted(set(data) - set(_TOP_LEVEL))
    if unknown:
        raise ManifestError(f"{path}: unknown field {unknown[0]!r} (fields: {', '.join(_TOP_LEVEL)})")
    name = _text(data, "name", path, required=True)
    if not _NAME.fullmatch(name):
        raise ManifestError(f"{path}: name {name!r} must be 1-64 letters, digits, '_', '-' or '.'")
    run = _text(data, "run", path, required=True)
    build = _text(data, "build", path) or None
    for key, command in (("run", run), ("build", build)):
        if command is None:
            continue
        try:
            argv = shlex.split(command)
        except ValueError as exc:
            raise ManifestError(f"{path}: {key} {command!r} cannot be split into words: {exc}") from None
        if not argv:
            raise ManifestError(f"{path}: {key} is empty")
    return BotManifest(folder=root, name=name, run=run, language=_text(data, "language", path),
                       build=build, resources=_resources(data.get("resources", {}), path, caps))


def _text(data: dict[str, Any], key: str, path: Path, required: bool = False) -> str:
    value = data.get(key)
    if value is None:
        if required:
            raise ManifestError(f"{path}: {key!r} is required")
        return ""
    if not isinstance(value, str):
        raise ManifestError(f"{path}: {key!r} must be a string, got {type(value).__name__}")
    if required and not value.strip():
        raise ManifestError(f"{path}: {key!r} is empty")
    return value


def _resources(table: Any, path: Path, caps: Resources) -> Resources:
    if not isinstance(table, dict):
        raise ManifestError(f"{path}: [resources] must be a table")
    known = {f.name: f for f in fields(Resources)}
    values: dict[str, Any] = {}
    for key, value in table.items():
        if key not in known:
            raise ManifestError(f"{path}: unknown resource {key!r} (known: {', '.join(known)})")
        cap = getattr(caps, key)
        kind = type(cap)
        if isinstance(value, bool) or not isinstance(value, (int, float)) or (kind is int and not isinstance(value, int)):
            raise ManifestError(f"{path}: resources.{key} must be a{'n integer' if kind is int else ' number'}, got {value!r}")
        if not 0 < value <= cap:
            raise ManifestError(f"{path}: resources.{key} = {value} is outside what the server allows (0 < {key} <= {cap})")
        values[key] = kind(value)
    return Resources(**{**{k: getattr(caps, k) for k in known}, **values})
