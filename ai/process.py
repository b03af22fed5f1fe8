"""`process(cmd=...)`: a team run as a separate program that speaks JSON lines (docs/bot-protocol.md).

The program runs in its own process group, with caps on its address space, on the memory of all
its processes together, and on how many processes it runs at once (`ai.process_cap`); every
exchange (write, drain, read) has a deadline; replies are capped in size without buffering more;
of its stderr the last lines are kept, for the reasons of faults.  Closing the team kills the
whole process group (and every process of the bot's cgroups) and reaps it, which takes well
under a second even when the bot's pipes are full.  A bot also dies with the thread that
started it (Linux: ``PR_SET_PDEATHSIG``), so a match process killed or crashed mid-match
(SIGKILL, the OOM killer, a segfault) takes its bots along instead of leaving them running; in a
match that thread is the team's worker, which ends after the team is closed.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import os
import resource
import select
import shlex
import signal
import subprocess
import sys
import termios
import threading
import time
import warnings
from collections import deque
from typing import Any

import numpy as np

from ai.process_cap import ProcessCap
from ai.registry import register_team
from ai.team import MatchInfo, Team
from arena.games.config import config_to_data

PROTOCOL_VERSION = 1
STDERR_CAP = 1 << 20
"""Bytes of standard error a bot may write in one run (one match); then the pipe is closed."""
_OUT_OF_MEMORY = ("MemoryError", "Cannot allocate memory", "bad_alloc", "out of memory")
_PR_SET_PDEATHSIG = 1
try:
    _prctl = ctypes.CDLL(None, use_errno=True).prctl  # loaded here: the child only calls it
except (OSError, AttributeError):  # not Linux
    _prctl = None


class UnsandboxedBotWarning(UserWarning):
    """A bot program runs unsandboxed, as the server's own user (`process(cmd=...)`)."""


class BotError(RuntimeError):
    """The bot process broke the protocol, exited, or did not answer in time."""


class OversizedInteger:
    """What a JSON integer too long to be an action reads as (Python converts at most 4,300 digits)."""

    __slots__ = ("digits",)

    def __init__(self, digits: int):
        self.digits = digits

    def __repr__(self) -> str:
        return f"<integer of {self.digits} digits>"


def _read_int(text: str) -> int | OversizedInteger:
    return int(text) if len(text) <= 20 else OversizedInteger(len(text.lstrip("-")))


def decode_reply(line: bytes) -> Any:
    """The actions in one reply line: the ``"actions"`` of an object, or the line's value itself.

    Raises `BotError` for a line that is not JSON (nested too deep for Python counts as not JSON).
    An integer too long to convert reads as an `OversizedInteger`, so it is one bad entry, not a
    bad reply."""
    try:
        reply = json.loads(line, parse_int=_read_int)
    except RecursionError:
        raise BotError("reply is not JSON: nested deeper than it can be read (RecursionError)") from None
    except ValueError as exc:  # JSONDecodeError, UnicodeDecodeError
        raise BotError(f"reply is not JSON: {str(exc)[:80]}") from None
    if isinstance(reply, dict):
        if "actions" not in reply:
            raise BotError("reply has no \"actions\"")
        return reply["actions"]
    return reply


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot encode {type(value).__name__}")


class _Bot:
    """One run of the bot program: its process, its process cap, what is buffered of its output.

    Exchanges hold a reference to it, so its pipes stay open (their fds cannot be reused by
    another bot) until the last exchange using them has returned."""

    def __init__(self, proc: subprocess.Popen, cap: ProcessCap):
        self.proc = proc
        self.cap = cap
        self.buffer = b""
        self.discarding = False
        self.ended = False
        self.stderr_tail: deque[str] = deque(maxlen=5)
        self.stderr_over_cap = False
        self.stderr_busy = False
        """True while the stderr reader handles a chunk it has read (see `stderr_settled`)."""
        self.death: str | None = None
        """Why the bot stopped, once known (see `ProcessTeam._why_dead`)."""
        try:
            self.pidfd = os.fdopen(os.pidfd_open(proc.pid), "rb", buffering=0)
        except (AttributeError, OSError):
            self.pidfd = None  # no pidfd (old kernel, not Linux): exits are seen on the pipes only
        self.stderr_reader = threading.Thread(target=self._drain_stderr, daemon=True)
        self.stderr_reader.start()

    def watched(self, fd: int) -> list[int]:
        """`fd` and, when there is one, the fd that becomes readable when the bot exits."""
        return [fd] if self.pidfd is None else [fd, self.pidfd.fileno()]

    def _drain_stderr(self) -> None:
        seen = 0
        partial = b""
        stream = self.proc.stderr
        readable = select.poll()
        readable.register(stream.fileno(), select.POLLIN)
        try:
            while True:
                readable.poll()
                # Marked before the read, so that `stderr_settled` never sees the pipe empty and
                # the reader idle while a chunk it took is still being split into lines.
                self.stderr_busy = True
                chunk = stream.read(65536)
                if not chunk:
                    break
                seen += len(chunk)
                lines = (partial + chunk).split(b"\n")
                partial = lines.pop()[-200:]
                for line in lines:
                    if line.strip():
                        self.stderr_tail.append(line[-200:].decode("utf-8", "replace"))
                if seen > STDERR_CAP:
                    # Past the cap the pipe is closed: the bot's next writes to it fail (EPIPE)
                    # rather than keep a thread of the server reading a flood.
                    self.stderr_over_cap = True
                    stream.close()
                    return
                self.stderr_busy = False
            if partial.strip():  # last words without a newline
                self.stderr_tail.append(partial.decode("utf-8", "replace"))
        except (OSError, ValueError):
            return  # the pipe closed under us: the bot is gone
        finally:
            self.stderr_busy = False

    def stderr_settled(self, timeout: float) -> None:
        """Wait (briefly) until what the bot wrote to stderr has been read into the tail: until
        nothing is left unread in the pipe and the reader is not splitting a chunk it took."""
        deadline = time.monotonic() + timeout
        pending = bytearray(4)
        while self.stderr_reader.is_alive() and time.monotonic() < deadline:
            try:
                fcntl.ioctl(self.proc.stderr.fileno(), termios.FIONREAD, pending)
            except (OSError, ValueError):
                return
            if not int.from_bytes(pending, sys.byteorder) and not self.stderr_busy:
                return
            time.sleep(0.002)

    def exit_code(self, wait_s: float) -> int | None:
        """The leader's exit status (negative: killed by that signal), waiting up to `wait_s`;
        looked at without reaping, so the process group cannot be reused before `terminate`."""
        deadline = time.monotonic() + wait_s
        while True:
            if self.proc.returncode is not None:
                return self.proc.returncode
            try:
                info = os.waitid(os.P_PID, self.proc.pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
            except ChildProcessError:
                return self.proc.returncode
            if info is not None:
                return -info.si_status if info.si_code in (os.CLD_KILLED, os.CLD_DUMPED) else info.si_status
            if time.monotonic() >= deadline:
                return None
            time.sleep(0.005)

    def terminate(self) -> None:
        """Kill every process of the bot and reap it; at most about a second, even with full pipes."""
        deadline = time.monotonic() + 1.0
        if self.ended:
            self.exit_code(0.1)  # a bot told the match is over may exit by itself
        pgid = self.proc.pid
        try:
            os.killpg(pgid, signal.SIGKILL)  # before reaping the leader: its pgid cannot be reused yet
        except (ProcessLookupError, PermissionError):
            pass
        self.cap.kill_members()
        try:
            self.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            pass  # unkillable (uninterruptible sleep): leave it to init rather than hang
        # The other processes of the group now belong to init, which reaps them in its own time:
        # wait until none of them is still running, so that nothing of the bot outlives the match.
        while time.monotonic() < deadline and self._running_members():
            try:
                os.killpg(pgid, signal.SIGKILL)
            except (ProcessLookupError, PermissionError):
                pass
            self.cap.kill_members()
            time.sleep(0.002)
        self.cap.remove(deadline)

    def _running_members(self) -> bool:
        """Whether a process of the bot's group (or cgroup) is still running (not a zombie)."""
        if self.cap.group is not None:
            return bool(self.cap.members())
        try:
            os.killpg(self.proc.pid, 0)
        except (ProcessLookupError, PermissionError):
            return False
        return any(state != "Z" for state in _group_states(self.proc.pid))


def process_table() -> list[tuple[int, str, int, int]] | None:
    """(pid, state, parent pid, process group) of every process, from /proc; None without /proc."""
    try:
        entries = os.scandir("/proc")
    except OSError:
        return None
    table = []
    for entry in entries:
        if entry.name.isdigit():
            try:
                with open(f"{entry.path}/stat", "rb") as stat:
                    fields = stat.read().rsplit(b")", 1)[1].split()
                table.append((int(entry.name), fields[0].decode(), int(fields[1]), int(fields[2])))
            except (OSError, IndexError, ValueError):
                continue  # gone meanwhile
    return table


def child_pids(pid: int) -> list[int]:
    """The processes whose parent is `pid` (zombies included)."""
    return [child for child, _, parent, _ in process_table() or () if parent == pid]


def _group_states(pgid: int) -> list[str]:
    """The states (R, S, Z, ...) of the processes in process group `pgid`, from /proc."""
    table = process_table()
    if table is None:
        return ["?"]  # no /proc: cannot tell, assume running (the wait is bounded)
    return [state for _, state, _, group in table if group == pgid]


@register_team("process", games=("rts", "soccer"))
class ProcessTeam(Team):
    """A program speaking JSON lines on stdin/stdout, run unsandboxed (trusted local development).

    Code nobody here wrote runs as `bot(path=DIR)` instead (`ai.sandbox`)."""

    def __init__(self, cmd: str, cwd: str | None = None, memory_mb: int = 512, max_reply_kb: int = 64,
                 timeout_s: float = 30.0, max_processes: int = 64):
        if not cmd.strip():
            raise ValueError("cmd is empty")
        if type(self) is ProcessTeam:
            warnings.warn("process(cmd=...) runs its program unsandboxed, as this user: for code you did not "
                          "write, use bot(path=DIR)", UnsandboxedBotWarning, stacklevel=2)
        self.argv = shlex.split(cmd)
        self.cwd = cwd
        self.memory_mb = int(memory_mb)
        self.max_reply = int(max_reply_kb) << 10
        self.timeout_s = float(timeout_s)
        self.max_processes = int(max_processes)
        self.cpus = 0.0
        """CPU cores the bot may use (0: no cap); `BotTeam` sets it from the bot's manifest."""
        self.pid: int | None = None
        """The process id of the newest run of the bot (also its process group id)."""
        self.process_cap: str | None = None
        """How the process cap of the newest run is enforced: "cgroup", "rlimit" or None."""
        self.memory_cap: str | None = None
        """How the newest run's memory cap for all its processes together is enforced: "cgroup"
        or None (then each process's address space is capped, not their sum)."""
        self.cpu_cap: str | None = None
        """How the newest run's CPU cap is enforced: "cgroup", "cgroup2" or None."""
        self._bot: _Bot | None = None
        self._lock = threading.Lock()

    # -- the process -------------------------------------------------------------------------
    def _launch(self) -> tuple[list[str], str | None, list[int], dict[str, str] | None]:
        """The command line, folder, inherited fds and environment (None: this process's) of the
        next run (`BotTeam` wraps the bot's command in its sandbox here)."""
        return self.argv, self.cwd, [], None

    def _launched(self) -> None:
        """Called once the process has started (or failed to): what `_launch` opened can close."""

    def _bot_status(self, code: int | None) -> int | None:
        """The bot's own exit status from its process's (negative: killed by that signal)."""
        return code

    def _start(self) -> _Bot:
        argv, cwd, fds, env = self._launch()
        memory = self.memory_mb << 20
        cap = ProcessCap(self.max_processes, memory_bytes=memory, cpus=self.cpus)

        parent = os.getpid()

        def limit_resources() -> None:  # runs in the child between fork and exec
            if _prctl is not None:
                _prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
                if os.getppid() != parent:  # the parent died before the death signal was set
                    os._exit(1)
            cap.enter_in_child()
            if memory > 0:
                resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

        try:
            proc = subprocess.Popen(
                argv, cwd=cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                start_new_session=True, preexec_fn=limit_resources, bufsize=0, close_fds=True, pass_fds=fds, env=env,
            )
        except (OSError, subprocess.SubprocessError) as exc:
            cap.remove(time.monotonic())
            raise BotError(f"cannot start {self.argv[0]!r}: {getattr(exc, 'strerror', None) or exc}") from None
        finally:
            self._launched()
        os.set_blocking(proc.stdin.fileno(), False)
        self.pid, self.process_cap, self.memory_cap = proc.pid, cap.mode, cap.memory_mode
        self.cpu_cap = cap.cpu_mode
        return _Bot(proc, cap)

    def _why_dead(self, bot: _Bot) -> str:
        """Why the bot stopped answering; gives an exiting bot a moment to be seen exiting and its
        last words on stderr to be read, so the reason names them (and the cap it hit)."""
        if bot.death is not None:
            return bot.death
        code = bot.exit_code(0.5)
        bot.stderr_settled(0.25)
        tail = list(bot.stderr_tail)
        code = self._bot_status(code)
        if code is None:
            reason = "bot closed its output"
        elif code < 0:
            reason = f"bot was killed by signal {-code}"
        else:
            reason = f"bot exited with code {code}"
        if self.memory_mb > 0 and any(word in line for line in tail for word in _OUT_OF_MEMORY):
            reason += f" (its address space is capped at {self.memory_mb} MiB)"
        if bot.cap.memory_kills():
            reason += f" (its processes together reached their memory cap of {self.memory_mb} MiB)"
        if bot.cap.refused_forks():
            reason += f" (it reached its cap of {self.max_processes} processes)"
        if bot.stderr_over_cap:
            reason += f" (it wrote more than {STDERR_CAP >> 20} MiB to stderr, which was then closed)"
        if tail:
            reason += f": {tail[-1]}"
        if code is not None:
            bot.death = reason
        return reason

    def _send(self, bot: _Bot, message: dict[str, Any], deadline: float) -> None:
        data = (json.dumps(message, default=_jsonable, separators=(",", ":")) + "\n").encode()
        fd = bot.proc.stdin.fileno()
        exited = bot.watched(fd)[1:]
        while data:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BotError("bot is not reading its input")
            readable, writable, _ = select.select(exited, [fd], [], remaining)
            if readable:  # the bot exited (while other processes of it may keep the pipe open)
                raise BotError(self._why_dead(bot))
            if not writable:
                continue
            try:
                data = data[os.write(fd, data):]
            except BlockingIOError:
                continue
            except OSError:  # BrokenPipeError: the bot is gone
                raise BotError(self._why_dead(bot)) from None

    def _receive(self, bot: _Bot, deadline: float) -> bytes:
        """The next reply line: at most `max_reply` bytes are buffered of a line, a longer one is
        refused and the rest of it dropped as it arrives."""
        fd = bot.proc.stdout.fileno()
        watched = bot.watched(fd)
        while True:
            newline = bot.buffer.find(b"\n")
            if newline >= 0:
                line, bot.buffer = bot.buffer[:newline], bot.buffer[newline + 1:]
                if bot.discarding:
                    bot.discarding = False
                    continue
                if len(line) > self.max_reply:
                    raise BotError(f"reply longer than {self.max_reply >> 10} KiB")
                if line.strip():
                    return line
                continue
            if bot.discarding:
                bot.buffer = b""
            elif len(bot.buffer) > self.max_reply:
                bot.buffer = b""
                bot.discarding = True
                raise BotError(f"reply longer than {self.max_reply >> 10} KiB")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BotError("no reply in time")
            readable, _, _ = select.select(watched, [], [], remaining)
            if fd in readable:
                chunk = os.read(fd, 65536)
                if not chunk:
                    raise BotError(self._why_dead(bot))
                bot.buffer += chunk
            elif readable:  # the bot exited, while other processes of it keep the pipe open
                raise BotError(self._why_dead(bot))

    def _exchange(self, message: dict[str, Any]) -> bytes:
        bot = self._bot
        if bot is None:
            raise BotError("bot is not running")
        deadline = time.monotonic() + self.timeout_s
        if not bot.discarding:
            bot.buffer = b""  # drop unsolicited output
        self._send(bot, message, deadline)
        return self._receive(bot, deadline)

    # -- the Team interface ------------------------------------------------------------------
    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.close()
        self._bot = self._start()
        line = self._exchange({
            "type": "start",
            "protocol": PROTOCOL_VERSION,
            "game": info.game,
            "rules": info.rules,
            "scenario": info.scenario,
            "team": info.team,
            "units": list(info.units),
            "num_actions": info.num_actions,
            "action_names": list(info.action_names),
            "config": config_to_data(info.config),
            "seed": seed,
        })
        try:
            reply = json.loads(line)
        except (ValueError, RecursionError):
            reply = line
        if not (isinstance(reply, dict) and reply.get("type") == "ready"):
            raise BotError(f"expected {{\"type\": \"ready\"}} after start, got {str(reply)[:80]}")

    def act(self, observation: dict[str, Any]) -> Any:
        return decode_reply(self._exchange({"type": "observation", **observation}))

    def end(self, result: dict[str, Any]) -> None:
        bot = self._bot
        if bot is not None and bot.exit_code(0.0) is None:
            bot.ended = True
            try:
                self._send(bot, {"type": "end", "result": result}, time.monotonic() + 0.2)
            except BotError:
                pass  # a bot that cannot take the result is closed anyway

    def close(self) -> None:
        with self._lock:
            bot, self._bot = self._bot, None
        if bot is not None:
            bot.terminate()
