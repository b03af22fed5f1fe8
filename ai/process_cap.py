"""A cap on how many processes one subprocess bot may run at once (a fork bomb fails alone).

Two ways to enforce it, the first that works:

- ``"cgroup"``: a pids cgroup of the bot's own (cgroup v1 ``pids`` hierarchy, as root), under
  the server's own cgroup, with ``pids.max`` set to the cap.  The kernel refuses the fork that
  would pass it, counts the refusals (so the fault can name the cap), and the group lists every
  process of the bot, even one that left the bot's process group with ``setsid``.
- ``"rlimit"``: ``RLIMIT_NPROC`` in the child, set to the threads the user runs now plus the cap.
  The kernel counts every process and thread of the user, so the cap is approximate when the
  user's other processes come and go.  Linux does not apply it to root.

When neither applies (root without a writable pids cgroup) `mode` is None and the cap is not
enforced.
"""

from __future__ import annotations

import itertools
import os
import resource
import signal
import time
from pathlib import Path

_counter = itertools.count()
_pids_root: Path | None | bool = False  # False: not looked up yet


class ProcessCap:
    """The process cap of one run of a bot: create it before starting the bot, call
    `enter_in_child` between fork and exec, `remove` once the bot's processes are gone."""

    def __init__(self, limit: int):
        self.limit = limit
        self.group: Path | None = None
        self._nproc: int | None = None
        self.mode: str | None = None
        if limit <= 0:
            return
        root = _find_pids_root()
        if root is not None:
            group = root / f"arena-bot-{os.getpid()}-{next(_counter)}"
            try:
                group.mkdir()
                (group / "pids.max").write_text(str(limit))
            except OSError:
                _remove_dir(group)
            else:
                self.group, self.mode = group, "cgroup"
                return
        if os.getuid() != 0:
            try:
                self._nproc = _threads_of_user(os.getuid()) + limit
            except OSError:
                return  # no /proc to count with
            self.mode = "rlimit"

    def enter_in_child(self) -> None:
        """Runs in the child between fork and exec: join the cgroup, or set the rlimit."""
        if self.group is not None:
            fd = os.open(self.group / "cgroup.procs", os.O_WRONLY)
            try:
                os.write(fd, b"0")
            finally:
                os.close(fd)
        elif self._nproc is not None:
            hard = resource.getrlimit(resource.RLIMIT_NPROC)[1]
            soft = self._nproc if hard == resource.RLIM_INFINITY else min(self._nproc, hard)
            resource.setrlimit(resource.RLIMIT_NPROC, (soft, hard))

    def refused_forks(self) -> int:
        """How many forks the cap refused so far (known with a cgroup only; else 0)."""
        if self.group is None:
            return 0
        try:
            for line in (self.group / "pids.events").read_text().splitlines():
                key, _, value = line.partition(" ")
                if key == "max":
                    return int(value)
        except (OSError, ValueError):
            pass
        return 0

    def members(self) -> list[int]:
        """The processes in the bot's cgroup (empty without one)."""
        if self.group is None:
            return []
        try:
            return [int(p) for p in (self.group / "cgroup.procs").read_text().split()]
        except (OSError, ValueError):
            return []

    def kill_members(self) -> None:
        """SIGKILL every process in the bot's cgroup (those that left its process group too)."""
        if self.group is not None:
            _kill_members(self.group)

    def remove(self, deadline: float) -> None:
        """Delete the cgroup once it is empty, trying until `deadline` (monotonic clock)."""
        if self.group is None:
            return
        while True:
            if _remove_dir(self.group):
                self.group = None
                return
            if time.monotonic() >= deadline:
                return  # still busy (a process in uninterruptible sleep): left for the sweep
            self.kill_members()
            time.sleep(0.005)


def _kill_members(group: Path) -> None:
    try:
        pids = [int(p) for p in (group / "cgroup.procs").read_text().split()]
    except (OSError, ValueError):
        return
    for pid in pids:
        try:
            os.kill(pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass


def _remove_dir(path: Path) -> bool:
    try:
        path.rmdir()
    except FileNotFoundError:
        return True
    except OSError:
        return False
    return True


def _find_pids_root() -> Path | None:
    """This process's own cgroup in a writable v1 pids hierarchy, or None; looked up once, when
    the cgroups left behind by servers that are gone are swept too."""
    global _pids_root
    if _pids_root is False:
        _pids_root = _lookup_pids_root()
        if _pids_root is not None:
            _sweep(_pids_root)
    return _pids_root


def _lookup_pids_root() -> Path | None:
    if os.getuid() != 0:
        return None
    try:
        own = next((line.split(":", 2)[2] for line in Path("/proc/self/cgroup").read_text().splitlines()
                    if "pids" in line.split(":", 2)[1].split(",")), None)
        mounts = Path("/proc/self/mountinfo").read_text().splitlines()
    except (OSError, IndexError):
        return None
    if own is None:
        return None
    for line in mounts:
        fields, _, tail = line.partition(" - ")
        fields, tail = fields.split(), tail.split()
        if len(tail) < 3 or tail[0] != "cgroup" or "pids" not in tail[2].split(","):
            continue
        mount_root, mount_point = fields[3], fields[4]
        if not own.startswith(mount_root):
            continue
        path = Path(mount_point) / own[len(mount_root):].lstrip("/")
        if os.access(path, os.W_OK) and (path / "cgroup.procs").exists():
            return path
    return None


def _sweep(root: Path) -> None:
    """Delete the bot cgroups of processes that are gone, killing what still runs in them: what a
    bot started, when its match process was killed before it could close the bot."""
    for group in root.glob("arena-bot-*-*"):
        try:
            owner = int(group.name.split("-")[2])
            os.kill(owner, 0)
        except ProcessLookupError:
            deadline = time.monotonic() + 0.5
            while not _remove_dir(group) and time.monotonic() < deadline:
                _kill_members(group)
                time.sleep(0.005)
        except (ValueError, PermissionError, IndexError):
            pass


def _threads_of_user(uid: int) -> int:
    """Threads of every process of `uid` (what RLIMIT_NPROC counts)."""
    total = 0
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            status = Path(entry.path, "status").read_text()
        except OSError:
            continue
        uid_line = threads = None
        for line in status.splitlines():
            if line.startswith("Uid:"):
                uid_line = line.split()[1]
            elif line.startswith("Threads:"):
                threads = int(line.split()[1])
        if uid_line == str(uid) and threads:
            total += threads
    return total


def sweep_stale() -> None:
    """Kill what runs in the bot cgroups of processes that are gone, and delete those cgroups: a
    server calls it when a match process died without closing its bots."""
    root = _find_pids_root()
    if root is not None:
        _sweep(root)


def enforcement() -> str | None:
    """How a process cap would be enforced in this process: "cgroup", "rlimit" or None."""
    if _find_pids_root() is not None:
        return "cgroup"
    return "rlimit" if os.getuid() != 0 and os.path.isdir("/proc") else None
