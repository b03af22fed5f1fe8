"""Caps on one subprocess bot's processes: how many run at once (a fork bomb fails alone), and
how much memory they hold together (a bot that forks 64 children of 500 MiB each fails alone).

The process cap has two ways to be enforced, the first that works:

- ``"cgroup"``: a pids cgroup of the bot's own (cgroup v1 ``pids`` hierarchy, as root), under
  the server's own cgroup, with ``pids.max`` set to the cap.  The kernel refuses the fork that
  would pass it, counts the refusals (so the fault can name the cap), and the group lists every
  process of the bot, even one that left the bot's process group with ``setsid``.
- ``"rlimit"``: ``RLIMIT_NPROC`` in the child, set to the threads the user runs now plus the cap.
  The kernel counts every process and thread of the user, so the cap is approximate when the
  user's other processes come and go.  Linux does not apply it to root.

When neither applies (root without a writable pids cgroup) `mode` is None and the cap is not
enforced.

The memory cap is a memory cgroup of the bot's own (cgroup v1 ``memory``, as root), with
``memory.limit_in_bytes`` (and, where swap is accounted, ``memory.memsw.limit_in_bytes``) set to
it: when the bot's processes together reach it, the kernel's OOM killer kills one of them, and
the group counts the kills so that the fault names the cap.  Without such a cgroup
(`memory_mode` None) only the per-process address-space cap of `ai.process` applies.

The CPU cap (`cpus`, in cores; sandboxed bots have one) is a cpu cgroup of the bot's own, with
``cpu.cfs_quota_us`` set to that many periods: a bot spinning on every core gets that much CPU
time and no more, so its opponent and the tick loop keep theirs.

Where the host has a cgroup v2 hierarchy that delegates the memory, pids and cpu controllers to
this process's cgroup, one v2 cgroup of the bot's own holds all three caps instead (``pids.max``,
``memory.max`` with ``memory.swap.max`` 0, ``cpu.max``); then every mode reads "cgroup2".
"""

from __future__ import annotations

import itertools
import os
import resource
import signal
import time
from pathlib import Path

_counter = itertools.count()
_roots: dict[str, Path | None] = {}
"""Controller ("pids", "memory", "cpu", or "v2" for the unified hierarchy) -> this process's
writable cgroup of it, or None; looked up once."""
CPU_PERIOD_US = 100_000
"""The period of the CPU cap: the bot's quota of CPU time is refilled every 100 ms."""
V2_CONTROLLERS = ("memory", "pids", "cpu")


class ProcessCap:
    """The caps of one run of a bot: create it before starting the bot, call `enter_in_child`
    between fork and exec, `remove` once the bot's processes are gone.  `limit` processes at once
    (0: no cap); `memory_bytes` for all of them together (0: none)."""

    def __init__(self, limit: int, memory_bytes: int = 0, cpus: float = 0.0):
        self.limit = limit
        self.group: Path | None = None
        """The bot's pids cgroup, if the process cap is enforced with one."""
        self.memory_group: Path | None = None
        self.cpu_group: Path | None = None
        self._nproc: int | None = None
        self.mode: str | None = None
        """How the process cap is enforced: "cgroup", "cgroup2", "rlimit" or None."""
        self.memory_mode: str | None = None
        """How the memory cap of the bot's processes together is enforced: "cgroup", "cgroup2" or None."""
        self.cpu_mode: str | None = None
        """How the CPU cap is enforced: "cgroup", "cgroup2" or None."""
        self._memory_events = ("memory.oom_control", "oom_kill")
        if _find_root("v2") is not None:
            self._enter_v2(limit, memory_bytes, cpus)
            return
        if cpus > 0:
            self.cpu_group = _make_group("cpu", {"cpu.cfs_period_us": CPU_PERIOD_US,
                                                 "cpu.cfs_quota_us": _quota_us(cpus)})
            self.cpu_mode = "cgroup" if self.cpu_group is not None else None
        if memory_bytes > 0:
            self.memory_group = _make_group("memory", {"memory.limit_in_bytes": memory_bytes},
                                            optional={"memory.memsw.limit_in_bytes": memory_bytes})
            self.memory_mode = "cgroup" if self.memory_group is not None else None
        if limit <= 0:
            return
        self.group = _make_group("pids", {"pids.max": limit})
        if self.group is not None:
            self.mode = "cgroup"
            return
        if os.getuid() != 0:
            try:
                self._nproc = _threads_of_user(os.getuid()) + limit
            except OSError:
                return  # no /proc to count with
            self.mode = "rlimit"

    def _enter_v2(self, limit: int, memory_bytes: int, cpus: float) -> None:
        settings: dict[str, int | str] = {}
        if limit > 0:
            settings["pids.max"] = limit
        if memory_bytes > 0:
            settings["memory.max"] = memory_bytes
        if cpus > 0:
            settings["cpu.max"] = f"{_quota_us(cpus)} {CPU_PERIOD_US}"
        group = _make_group("v2", settings, optional={"memory.swap.max": 0} if memory_bytes > 0 else None)
        if group is None:
            return
        self._memory_events = ("memory.events", "oom_kill")
        if limit > 0:
            self.group, self.mode = group, "cgroup2"
        if memory_bytes > 0:
            self.memory_group, self.memory_mode = group, "cgroup2"
        if cpus > 0:
            self.cpu_group, self.cpu_mode = group, "cgroup2"
        if not (limit > 0 or memory_bytes > 0 or cpus > 0):
            _remove_dir(group)

    @property
    def groups(self) -> list[Path]:
        """The bot's cgroups (each lists every process of the bot)."""
        found: list[Path] = []
        for group in (self.group, self.memory_group, self.cpu_group):
            if group is not None and group not in found:
                found.append(group)
        return found

    def enter_in_child(self) -> None:
        """Runs in the child between fork and exec: join the cgroups, or set the rlimit."""
        for group in self.groups:
            fd = os.open(group / "cgroup.procs", os.O_WRONLY)
            try:
                os.write(fd, b"0")
            finally:
                os.close(fd)
        if self.group is None and self._nproc is not None:
            hard = resource.getrlimit(resource.RLIMIT_NPROC)[1]
            soft = self._nproc if hard == resource.RLIM_INFINITY else min(self._nproc, hard)
            resource.setrlimit(resource.RLIMIT_NPROC, (soft, hard))

    def memory_kills(self) -> int:
        """How many of the bot's processes the OOM killer killed at the memory cap (0 without a cgroup)."""
        return _counter_of(self.memory_group, *self._memory_events)

    def refused_forks(self) -> int:
        """How many forks the cap refused so far (known with a cgroup only; else 0)."""
        return _counter_of(self.group, "pids.events", "max")

    def members(self) -> list[int]:
        """The processes in the bot's cgroup (empty without one)."""
        groups = self.groups
        if not groups:
            return []
        try:
            return [int(p) for p in (groups[0] / "cgroup.procs").read_text().split()]
        except (OSError, ValueError):
            return []

    def kill_members(self) -> None:
        """SIGKILL every process in the bot's cgroups (those that left its process group too)."""
        for group in self.groups:
            _kill_members(group)

    def remove(self, deadline: float) -> None:
        """Delete the cgroups once they are empty, trying until `deadline` (monotonic clock)."""
        while True:
            self.group, self.memory_group, self.cpu_group = (
                _still_there(self.group), _still_there(self.memory_group), _still_there(self.cpu_group))
            if not self.groups or time.monotonic() >= deadline:
                return  # done, or still busy (a process in uninterruptible sleep): left for the sweep
            self.kill_members()
            time.sleep(0.005)


def _quota_us(cpus: float) -> int:
    """The CPU time a bot of `cpus` cores gets per period (at least 1 ms, the kernel's minimum)."""
    return max(1000, round(cpus * CPU_PERIOD_US))


def _still_there(group: Path | None) -> Path | None:
    """`group` if it could not be deleted yet, else None."""
    return None if group is None or _remove_dir(group) else group


def _counter_of(group: Path | None, file: str, key: str) -> int:
    """The count named `key` in a cgroup's ``key value`` lines file (0 without the group)."""
    if group is None:
        return 0
    try:
        for line in (group / file).read_text().splitlines():
            name, _, value = line.partition(" ")
            if name == key:
                return int(value)
    except (OSError, ValueError):
        pass
    return 0


def _make_group(controller: str, settings: dict[str, int | str],
                optional: dict[str, int | str] | None = None) -> Path | None:
    """A new bot cgroup under this process's own in the `controller` hierarchy, with `settings`
    written (and those of `optional` that the kernel has), or None when that cannot be done."""
    root = _find_root(controller)
    if root is None:
        return None
    group = root / f"arena-bot-{os.getpid()}-{next(_counter)}"
    try:
        group.mkdir()
        for name, value in settings.items():
            (group / name).write_text(str(value))
        for name, value in (optional or {}).items():
            if (group / name).exists():
                (group / name).write_text(str(value))
    except OSError:
        _remove_dir(group)
        return None
    return group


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


def _find_root(controller: str) -> Path | None:
    """This process's own cgroup in a writable v1 `controller` hierarchy, or None; looked up
    once, when the cgroups left behind by servers that are gone are swept too."""
    if controller not in _roots:
        root = _roots[controller] = _lookup_root(controller)
        if root is not None:
            _sweep(root)
    return _roots[controller]


def _find_pids_root() -> Path | None:
    return _find_root("pids")


def _lookup_root(controller: str) -> Path | None:
    if controller == "v2":
        return _lookup_v2_root()
    if os.getuid() != 0:
        return None
    try:
        own = next((line.split(":", 2)[2] for line in Path("/proc/self/cgroup").read_text().splitlines()
                    if controller in line.split(":", 2)[1].split(",")), None)
        mounts = Path("/proc/self/mountinfo").read_text().splitlines()
    except (OSError, IndexError):
        return None
    if own is None:
        return None
    for line in mounts:
        mount, _, source = line.partition(" - ")
        fields, tail = mount.split(), source.split()
        if len(tail) < 3 or tail[0] != "cgroup" or controller not in tail[2].split(","):
            continue
        mount_root, mount_point = fields[3], fields[4]
        if not own.startswith(mount_root):
            continue
        path = Path(mount_point) / own[len(mount_root):].lstrip("/")
        if os.access(path, os.W_OK) and (path / "cgroup.procs").exists():
            return path
    return None


def _lookup_v2_root(mountinfo: str = "/proc/self/mountinfo", own_cgroup: str = "/proc/self/cgroup") -> Path | None:
    """This process's own cgroup of a cgroup v2 hierarchy when it lets this process make child
    groups with the memory, pids and cpu controllers (enabling them in its ``subtree_control``
    if needed, which the kernel allows only where no process sits in the group itself)."""
    try:
        own = next((line[3:] for line in Path(own_cgroup).read_text().splitlines() if line.startswith("0::")), None)
        mounts = Path(mountinfo).read_text().splitlines()
    except OSError:
        return None
    if own is None:
        return None
    for line in mounts:
        mount, _, source = line.partition(" - ")
        fields, tail = mount.split(), source.split()
        if not tail or tail[0] != "cgroup2" or len(fields) < 5 or not own.startswith(fields[3]):
            continue
        path = Path(fields[4]) / own[len(fields[3]):].lstrip("/")
        try:
            available = (path / "cgroup.controllers").read_text().split()
            if not all(c in available for c in V2_CONTROLLERS) or not os.access(path, os.W_OK):
                continue
            enabled = (path / "cgroup.subtree_control").read_text().split()
            missing = [c for c in V2_CONTROLLERS if c not in enabled]
            if missing:
                (path / "cgroup.subtree_control").write_text(" ".join(f"+{c}" for c in missing))
        except OSError:
            continue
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
    for controller in ("pids", "memory", "cpu", "v2"):
        root = _find_root(controller)
        if root is not None:
            _sweep(root)


def enforcement() -> str | None:
    """How a process cap would be enforced in this process: "cgroup", "cgroup2", "rlimit" or None."""
    if _find_root("v2") is not None:
        return "cgroup2"
    if _find_pids_root() is not None:
        return "cgroup"
    return "rlimit" if os.getuid() != 0 and os.path.isdir("/proc") else None


def memory_enforcement() -> str | None:
    """How the memory cap of a bot's processes together would be enforced here: "cgroup", "cgroup2" or None."""
    if _find_root("v2") is not None:
        return "cgroup2"
    return "cgroup" if _find_root("memory") is not None else None


def cpu_enforcement() -> str | None:
    """How a bot's CPU cap would be enforced here: "cgroup", "cgroup2" or None."""
    if _find_root("v2") is not None:
        return "cgroup2"
    return "cgroup" if _find_root("cpu") is not None else None
