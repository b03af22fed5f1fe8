"""The sandbox around a bot's processes: bubblewrap (`bwrap`), a seccomp filter, cgroups.

Why bubblewrap: it is a small, audited setuid-free tool (Flatpak's) that does exactly the
namespace and mount work a sandbox needs, in a few milliseconds, and it is packaged everywhere
(Debian: ``bubblewrap``).  Doing the same from Python (unshare, pivot_root, mounts between fork
and exec) would be more code of our own on the security boundary, not less.

What a bot sees (`jail_argv`):

- its own user, mount, pid, network, ipc, uts and cgroup namespaces (``--unshare-all``), as uid
  and gid 65534 with no capabilities, in a session of its own (no terminal to push input into);
- read-only: /usr (and /bin, /lib..., as the host has them), the Python the server runs on, a
  minimal /etc (the loader's cache and a passwd and group naming only the bot), its own folder
  at /bot, and the root and /dev themselves; writable: a tmpfs at /tmp and one at /dev/shm, each
  of ``scratch_mb`` (their pages count toward the bot's memory cgroup too); a fresh /proc of its
  pid namespace (without /proc/sys), a minimal /dev (null, zero, full, random, urandom, tty, pts);
- no network interface but its own loopback, which is down: no connection goes anywhere;
- an environment of PATH, HOME, TMPDIR and LANG only;
- the seccomp filter of `ai.sandbox.seccomp`.

The cgroups (memory, pids, cpu: `ai.process_cap`) are joined by the launching process before it
runs bwrap, so they hold bwrap and everything the bot starts.  bwrap dies with the process that
started it, and the bot with bwrap (``--die-with-parent``); when the bot's first process exits,
bwrap's init exits and the kernel kills what is left in the pid namespace.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings
from functools import lru_cache
from pathlib import Path

from ai.process_cap import cpu_enforcement, enforcement, memory_enforcement
from ai.sandbox.seccomp import SeccompUnavailable, filter_fd, filter_program
from arena.games.base import ArenaError

BOT_UID = 65534
BOT_DIR = "/bot"
UNSAFE_ENV = "ARENA_UNSAFE_BOTS"
"""Set to 1 (by ``--unsafe-bots``) to run bots without the sandbox where it is not available;
an environment variable so that it reaches the processes that play the matches."""
BWRAP_ENVIRONMENT = {"PATH": "/usr/bin:/bin"}
"""The environment bwrap itself runs with: its init process (pid 1 of the bot's pid namespace)
keeps it, and the bot can read /proc/1/environ, so it must hold none of the server's."""
_ETC_FILES = ("ld.so.cache", "ld.so.conf", "ld.so.conf.d", "localtime", "alternatives", "nsswitch.conf")
_PASSWD = f"bot:x:{BOT_UID}:{BOT_UID}:bot:/tmp:/bin/sh\n".encode()
_GROUP = f"bot:x:{BOT_UID}:\n".encode()


class SandboxUnavailable(ArenaError):
    """This host cannot sandbox bots; the message names what is missing and the way out."""


def unsafe_bots_allowed() -> bool:
    """Whether ``--unsafe-bots`` (``ARENA_UNSAFE_BOTS=1``) lets bots run without the sandbox."""
    return os.environ.get(UNSAFE_ENV, "") == "1"


def allow_unsafe_bots() -> None:
    """What ``--unsafe-bots`` does: let this process and its children run bots unsandboxed where the
    sandbox is missing, with a warning on stderr."""
    os.environ[UNSAFE_ENV] = "1"
    problems = missing()
    if problems:
        print(f"arena: warning: --unsafe-bots: bots run WITHOUT a sandbox ({'; '.join(problems)}); "
              "they can read, write and connect to anything this user can", file=sys.stderr)


def bwrap_path() -> str | None:
    return shutil.which("bwrap")


@lru_cache(maxsize=1)
def missing() -> tuple[str, ...]:
    """What this host lacks to sandbox a bot (empty: it can); checked once, by trying."""
    problems = []
    bwrap = bwrap_path()
    if bwrap is None:
        problems.append("no bwrap (apt-get install bubblewrap)")
    try:
        filter_program()
    except SeccompUnavailable as exc:
        problems.append(str(exc))
    if bwrap is not None and not problems:
        trial = subprocess.run([bwrap, *_namespace_args(), "--ro-bind", "/", "/", "--", "/bin/true"],
                               capture_output=True, timeout=10)
        if trial.returncode != 0:
            detail = trial.stderr.decode("utf-8", "replace").strip().splitlines()[-1:] or ["no reason given"]
            problems.append(f"bwrap cannot make the namespaces ({detail[0]}; are user namespaces enabled?)")
    for what, mode in (("pids", enforcement()), ("memory", memory_enforcement()), ("cpu", cpu_enforcement())):
        if mode not in ("cgroup", "cgroup2"):
            problems.append(f"no writable {what} cgroup (cgroup v2 with {what} delegated, or v1 as root)")
    return tuple(problems)


def require_sandbox(what: str) -> bool:
    """True when bots can be sandboxed here; False when they cannot but ``--unsafe-bots`` is given
    (the caller then runs `what` unsandboxed); `SandboxUnavailable` otherwise."""
    problems = missing()
    if not problems:
        return True
    if unsafe_bots_allowed():
        warnings.warn(f"{what} runs without a sandbox (--unsafe-bots): {'; '.join(problems)}", stacklevel=2)
        return False
    raise SandboxUnavailable(f"cannot sandbox {what} on this host: {'; '.join(problems)} "
                             "(--unsafe-bots runs it anyway, unsandboxed)")


def _namespace_args() -> list[str]:
    return ["--unshare-all", "--unshare-user", "--disable-userns", "--die-with-parent", "--new-session", "--cap-drop", "ALL",
            "--uid", str(BOT_UID), "--gid", str(BOT_UID), "--hostname", "bot"]


def _system_mounts() -> list[str]:
    """/usr read-only and the top-level folders that are links into it (or binds of their own)."""
    args = ["--ro-bind", "/usr", "/usr"]
    for top in ("bin", "sbin", "lib", "lib32", "lib64", "libx32"):
        path = Path("/") / top
        if path.is_symlink():
            args += ["--symlink", os.readlink(path), str(path)]
        elif path.is_dir():
            args += ["--ro-bind", str(path), str(path)]
    for name in _ETC_FILES:
        if os.path.lexists(f"/etc/{name}"):
            args += ["--ro-bind", f"/etc/{name}", f"/etc/{name}"]
    prefix = Path(sys.base_prefix).resolve()
    if not str(prefix).startswith("/usr"):
        args += ["--ro-bind", str(prefix), str(prefix)]
    return args


def search_path() -> str:
    """The PATH inside: the system's programs, then the server's Python, so that ``python3`` is
    the system's where it has one (the host's own packages, not the server's) and the server's
    otherwise."""
    prefix = Path(sys.base_prefix).resolve()
    return ":".join(dict.fromkeys(["/usr/local/bin", "/usr/bin", "/bin", f"{prefix}/bin"]))


class Jail:
    """The bwrap command line for one run of a bot's program, with the fds it must inherit.

    Use as ``argv, fds = jail.command(program)`` then start the process with ``pass_fds=fds``;
    call `close` once it has started (bwrap has read what the fds hold by then)."""

    def __init__(self, folder: Path, scratch_mb: int, writable_folder: bool = False):
        self.folder = folder
        self.scratch_mb = scratch_mb
        self.writable_folder = writable_folder
        self._fds: list[int] = []

    def command(self, program: list[str]) -> tuple[list[str], list[int]]:
        bwrap = bwrap_path()
        if bwrap is None:
            raise SandboxUnavailable("no bwrap (apt-get install bubblewrap)")
        self.close()
        seccomp = filter_fd()
        passwd, group = _data_fd(_PASSWD), _data_fd(_GROUP)
        self._fds = [seccomp, passwd, group]
        folder_bind = "--bind" if self.writable_folder else "--ro-bind"
        argv = [bwrap, *_namespace_args(), *_system_mounts(),
                "--ro-bind-data", str(passwd), "/etc/passwd", "--ro-bind-data", str(group), "/etc/group",
                # the kernel's settings are hidden: in its own namespaces the bot could write some
                "--proc", "/proc", "--tmpfs", "/proc/sys", "--remount-ro", "/proc/sys", "--dev", "/dev",
                "--size", str(self.scratch_mb << 20), "--tmpfs", "/tmp",
                "--size", str(self.scratch_mb << 20), "--tmpfs", "/dev/shm",
                folder_bind, str(self.folder), BOT_DIR,
                # bwrap's root and /dev are tmpfs of its own: read-only too, once everything is mounted
                "--remount-ro", "/dev", "--remount-ro", "/", "--chdir", BOT_DIR,
                "--clearenv", "--setenv", "PATH", search_path(), "--setenv", "HOME", "/tmp",
                "--setenv", "TMPDIR", "/tmp", "--setenv", "LANG", "C.UTF-8",
                "--seccomp", str(seccomp), "--", *program]
        return argv, list(self._fds)

    def close(self) -> None:
        for fd in self._fds:
            try:
                os.close(fd)
            except OSError:
                pass
        self._fds = []


def _data_fd(data: bytes) -> int:
    fd = os.memfd_create("arena-sandbox-file", 0)
    os.write(fd, data)
    os.lseek(fd, 0, os.SEEK_SET)
    return fd
