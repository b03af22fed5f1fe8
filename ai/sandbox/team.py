"""`bot(path=DIR)`: a bot folder (`bot.toml`) played in the sandbox, the way to run code nobody
here wrote.  ``bot:NAME`` is the bot folder NAME of the bots directory (``$ARENA_BOTS_DIR``,
default ``bots``), the form a lobby client may pick."""

from __future__ import annotations

import os
import re
from pathlib import Path

from ai.process import BotError, ProcessTeam
from ai.registry import register_team
from ai.sandbox.build import BuildResult, prepare
from ai.sandbox.jail import BWRAP_ENVIRONMENT, Jail, require_sandbox
from ai.sandbox.manifest import BotManifest, load_manifest

SANDBOX_PROCESSES = 2
"""Processes of bubblewrap itself in a bot's cgroup (its monitor and the pid namespace's init)."""


def bots_dir() -> Path:
    return Path(os.environ.get("ARENA_BOTS_DIR") or "bots")


def installed_bots() -> list[str]:
    """The ``bot:NAME`` specs of the bot folders in the bots directory."""
    root = bots_dir()
    if not root.is_dir():
        return []
    return [f"bot:{entry.name}" for entry in sorted(root.iterdir()) if (entry / "bot.toml").is_file()
            and re.fullmatch(r"[A-Za-z0-9_]{1,60}", entry.name)]


@register_team("bot", games=("rts", "soccer"))
class BotTeam(ProcessTeam):
    """A bot folder with a bot.toml, run in the sandbox (docs/bot-protocol.md)."""

    def __init__(self, path: str | None = None, name: str | None = None, max_reply_kb: int = 64,
                 timeout_s: float = 30.0):
        if (path is None) == (name is None):
            raise ValueError("give path=DIR (a bot folder) or name=NAME (one of the bots directory)")
        if name is not None:
            if not re.fullmatch(r"[A-Za-z0-9_]{1,60}", name):
                raise ValueError(f"bot name {name!r} is not a plain word")
            path = str(bots_dir() / name)
        self.manifest: BotManifest = load_manifest(str(path))
        self.sandboxed = require_sandbox(f"bot {self.manifest.name!r}")
        limits = self.manifest.resources
        super().__init__(self.manifest.run, cwd=str(self.manifest.folder), memory_mb=limits.memory_mb,
                         max_reply_kb=max_reply_kb, timeout_s=timeout_s,
                         max_processes=limits.max_processes + SANDBOX_PROCESSES)
        self.cpus = limits.cpus if self.sandboxed else 0.0
        self.build: BuildResult | None = None
        """The build of the bot's folder, once made (or found in the cache)."""
        self._jail: Jail | None = None

    def prepare(self) -> BuildResult:
        """Build the bot (once; the result is cached) and return the build."""
        if self.build is None:
            self.build = prepare(self.manifest, sandboxed=self.sandboxed)
        return self.build

    def _launch(self) -> tuple[list[str], str | None, list[int], dict[str, str] | None]:
        build = self.prepare()
        if not build.ok:
            last = next((line for line in reversed(build.log.splitlines()) if line.strip()), "")
            raise BotError(f"build failed: {build.reason}" + (f": {last[-200:]}" if last else ""))
        if not self.sandboxed:
            return self.manifest.run_argv, str(build.folder), [], None
        self._jail = Jail(build.folder, self.manifest.resources.scratch_mb)
        argv, fds = self._jail.command(self.manifest.run_argv)
        return argv, None, fds, BWRAP_ENVIRONMENT

    def _bot_status(self, code: int | None) -> int | None:
        # bwrap exits with the bot's status, or 128 + the signal that killed it
        if self.sandboxed and code is not None and code > 128:
            return -(code - 128)
        return code

    def _launched(self) -> None:
        if self._jail is not None:
            self._jail.close()
            self._jail = None
