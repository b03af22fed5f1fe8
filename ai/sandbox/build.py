"""Building a bot folder: its ``build`` command, run once in the sandbox, its result cached.

The folder is copied into the build cache (``$ARENA_BOT_CACHE``, default ``~/.cache/arena/bots``)
under a name made of the bot's name and a hash of every file, and the build runs in that copy,
with the copy writable and the network cut as always; runs then see the built copy read-only at
/bot.  The result (ok or not, the log, the time) is cached with it, so a tournament builds each
bot once and a broken build fails every match at once with the same reason.  Matches of one bot
that start together wait for each other's build (a file lock), not build twice.
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import resource
import select
import shutil
import signal
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path

from ai.process_cap import ProcessCap
from ai.sandbox.jail import BWRAP_ENVIRONMENT, Jail
from ai.sandbox.manifest import BotManifest

LOG_CAP = 256 << 10
"""Bytes of a build's output kept (the end of it)."""
_RESULT = "build.json"


@dataclass(frozen=True)
class BuildResult:
    """What a bot's build gave: the folder its runs use, and whether (and how) the build went."""

    folder: Path
    ok: bool
    log: str = ""
    seconds: float = 0.0
    reason: str = ""
    cached: bool = False


def cache_root() -> Path:
    return Path(os.environ.get("ARENA_BOT_CACHE") or Path.home() / ".cache" / "arena" / "bots")


def folder_hash(folder: Path) -> str:
    """A hash of every file of `folder` (paths, contents, link targets), in a stable order."""
    digest = hashlib.sha256()
    for path in sorted(folder.rglob("*")):
        relative = path.relative_to(folder).as_posix().encode()
        if path.is_symlink():
            digest.update(b"L" + relative + b"\0" + os.readlink(path).encode() + b"\0")
        elif path.is_file():
            digest.update(b"F" + relative + b"\0")
            with path.open("rb") as data:
                for block in iter(lambda: data.read(1 << 20), b""):
                    digest.update(block)
            digest.update(b"\0")
    return digest.hexdigest()[:16]


def prepare(manifest: BotManifest, sandboxed: bool = True) -> BuildResult:
    """The folder a run of the bot uses: its own folder when it has no build, else its built copy
    (building it now unless a build of these very files is cached)."""
    if manifest.build_argv is None:
        return BuildResult(manifest.folder, ok=True)
    root = cache_root()
    root.mkdir(parents=True, exist_ok=True)
    entry = root / f"{manifest.name}-{folder_hash(manifest.folder)}{'' if sandboxed else '-unsafe'}"
    with open(f"{entry}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        cached = _read_cached(entry)
        if cached is not None:
            return cached
        if entry.exists():
            shutil.rmtree(entry)  # a build that died half way
        source = entry / "bot"
        shutil.copytree(manifest.folder, source, symlinks=True)
        result = run_build(manifest, source, sandboxed)
        (entry / _RESULT).write_text(json.dumps({"ok": result.ok, "log": result.log, "seconds": result.seconds,
                                                 "reason": result.reason}))
        return result


def _read_cached(entry: Path) -> BuildResult | None:
    try:
        data = json.loads((entry / _RESULT).read_text())
        return BuildResult(entry / "bot", bool(data["ok"]), str(data["log"]), float(data["seconds"]),
                           str(data["reason"]), cached=True)
    except (OSError, ValueError, KeyError, TypeError):
        return None


def run_build(manifest: BotManifest, folder: Path, sandboxed: bool) -> BuildResult:
    """Run the build command in `folder` (writable), in the sandbox unless `sandboxed` is False,
    with the bot's caps and its build time limit; its output (stdout and stderr) is the log."""
    limits = manifest.resources
    memory = limits.memory_mb << 20
    cap = ProcessCap(limits.max_processes + 2, memory_bytes=memory, cpus=limits.cpus if sandboxed else 0.0)
    jail = Jail(folder, limits.scratch_mb, writable_folder=True) if sandboxed else None
    argv, fds = jail.command(manifest.build_argv or []) if jail else (manifest.build_argv or [], [])
    parent = os.getpid()

    def limit_resources() -> None:  # in the child, between fork and exec
        from ai.process import _PR_SET_PDEATHSIG, _prctl

        if _prctl is not None:
            _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
            if os.getppid() != parent:
                os._exit(1)
        cap.enter_in_child()
        resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
        resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
        # The folder is on the host's disk: one file may not be larger than the bot's memory.
        resource.setrlimit(resource.RLIMIT_FSIZE, (memory, memory))

    started = time.monotonic()
    reason = ""
    try:
        proc = subprocess.Popen(argv, cwd=None if jail else folder, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, start_new_session=True, preexec_fn=limit_resources,
                                close_fds=True, pass_fds=fds, env=BWRAP_ENVIRONMENT if jail else None)
    except OSError as exc:
        cap.remove(time.monotonic())
        return BuildResult(folder, False, "", 0.0, f"cannot start the build: {exc.strerror or exc}")
    finally:
        if jail:
            jail.close()
    log = bytearray()
    assert proc.stdout is not None
    deadline = started + limits.build_timeout_s
    exited_at: float | None = None
    while True:
        now = time.monotonic()
        if now >= deadline:
            reason = f"the build took longer than its limit of {limits.build_timeout_s:g} s"
            break
        if exited_at is None and proc.poll() is not None:
            exited_at = now
        if exited_at is not None and now - exited_at > 0.2:
            break  # exited, and what it started still holds the pipe open: that is not waited for
        readable, _, _ = select.select([proc.stdout], [], [], min(0.05, deadline - now))
        if readable:
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:
                break  # every process of the build closed its output: the build is over
            log += chunk
            del log[:-LOG_CAP]
    if not reason:
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            reason = f"the build took longer than its limit of {limits.build_timeout_s:g} s"
    _kill(proc, cap)
    code = proc.returncode
    if not reason and code != 0:
        reason = f"the build exited with code {code}" if code is not None and code >= 0 else f"the build was killed by signal {-(code or 0)}"
        if cap.memory_kills():
            reason += f" (its processes together reached their memory cap of {limits.memory_mb} MiB)"
    return BuildResult(folder, not reason, log.decode("utf-8", "replace"), time.monotonic() - started, reason)


def _kill(proc: subprocess.Popen, cap: ProcessCap) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    cap.kill_members()
    try:
        proc.wait(timeout=2)
    except subprocess.TimeoutExpired:
        pass
    if proc.stdout is not None:
        proc.stdout.close()
    cap.remove(time.monotonic() + 1.0)
