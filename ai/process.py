"""`process(cmd=...)`: a team run as a separate program that speaks JSON lines (docs/bot-protocol.md).

The program runs in its own process group with an address-space cap; every exchange (write,
drain, read) has a deadline; replies are capped in size without buffering more; stderr is kept
up to 1 MiB for error messages.  Closing the team kills the whole process group and reaps it,
which takes well under a second even when the bot's pipes are full.
"""

from __future__ import annotations

import json
import os
import select
import shlex
import signal
import subprocess
import threading
import time
from collections import deque
from typing import Any

import numpy as np

from ai.registry import register_team
from ai.team import MatchInfo, Team
from arena.games.config import config_to_data

PROTOCOL_VERSION = 1


class BotError(RuntimeError):
    """The bot process broke the protocol, exited, or did not answer in time."""


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, tuple):
        return list(value)
    raise TypeError(f"cannot encode {type(value).__name__}")


@register_team("process", games=("rts", "soccer"))
class ProcessTeam(Team):
    """A team run as a separate program speaking JSON lines on stdin/stdout."""

    def __init__(self, cmd: str, cwd: str | None = None, memory_mb: int = 512, max_reply_kb: int = 64,
                 timeout_s: float = 30.0):
        if not cmd.strip():
            raise ValueError("cmd is empty")
        self.argv = shlex.split(cmd)
        self.cwd = cwd
        self.memory_bytes = int(memory_mb) << 20
        self.max_reply = int(max_reply_kb) << 10
        self.timeout_s = float(timeout_s)
        self.proc: subprocess.Popen | None = None
        self._buffer = b""
        self._discarding = False
        self._stderr_tail: deque[str] = deque(maxlen=5)
        self._lock = threading.Lock()

    # -- the process -------------------------------------------------------------------------
    def _start(self) -> None:
        memory = self.memory_bytes

        def limit_resources() -> None:  # runs in the child between fork and exec
            import resource

            if memory > 0:
                resource.setrlimit(resource.RLIMIT_AS, (memory, memory))
            resource.setrlimit(resource.RLIMIT_CORE, (0, 0))

        try:
            self.proc = subprocess.Popen(
                self.argv, cwd=self.cwd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                start_new_session=True, preexec_fn=limit_resources, bufsize=0, close_fds=True,
            )
        except OSError as exc:
            raise BotError(f"cannot start {self.argv[0]!r}: {exc.strerror or exc}") from None
        os.set_blocking(self.proc.stdin.fileno(), False)
        self._stderr_reader = threading.Thread(target=self._drain_stderr, args=(self.proc.stderr,), daemon=True)
        self._stderr_reader.start()

    def _drain_stderr(self, stream: Any) -> None:
        kept = 0
        partial = b""
        try:
            while chunk := stream.read(65536):
                if kept < 1 << 20:
                    kept += len(chunk)
                    lines = (partial + chunk).split(b"\n")
                    partial = lines.pop()[-200:]
                    for line in lines:
                        if line.strip():
                            self._stderr_tail.append(line[-200:].decode("utf-8", "replace"))
        except (OSError, ValueError):
            pass  # the pipe closed under us: the bot is gone

    def _why_dead(self) -> str:
        """Why the bot stopped answering; gives an exiting bot a moment to be reaped and its last
        words on stderr to be read, so the reason names them."""
        code = None
        if self.proc is not None:
            try:
                code = self.proc.wait(timeout=0.5)
            except subprocess.TimeoutExpired:
                pass
            self._stderr_reader.join(timeout=0.5)
        tail = f": {self._stderr_tail[-1]}" if self._stderr_tail else ""
        if code is None:
            return f"bot closed its output{tail}"
        if code < 0:
            return f"bot was killed by signal {-code}{tail}"
        return f"bot exited with code {code}{tail}"

    def _send(self, message: dict[str, Any], deadline: float) -> None:
        data = (json.dumps(message, default=_jsonable, separators=(",", ":")) + "\n").encode()
        fd = self.proc.stdin.fileno()
        while data:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BotError("bot is not reading its input")
            _, writable, _ = select.select([], [fd], [], remaining)
            if not writable:
                continue
            try:
                data = data[os.write(fd, data):]
            except BlockingIOError:
                continue
            except (BrokenPipeError, OSError):
                raise BotError(self._why_dead()) from None

    def _receive(self, deadline: float) -> Any:
        fd = self.proc.stdout.fileno()
        while True:
            newline = self._buffer.find(b"\n")
            if newline >= 0:
                line, self._buffer = self._buffer[:newline], self._buffer[newline + 1:]
                if self._discarding:
                    self._discarding = False
                    continue
                if line.strip():
                    return _parse_reply(line)
                continue
            if len(self._buffer) > self.max_reply:
                self._buffer = b""
                self._discarding = True
                raise BotError(f"reply longer than {self.max_reply >> 10} KiB")
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                raise BotError("no reply in time")
            readable, _, _ = select.select([fd], [], [], remaining)
            if not readable:
                continue
            chunk = os.read(fd, 65536)
            if not chunk:
                raise BotError(self._why_dead())
            if self._discarding and b"\n" not in chunk:
                continue
            self._buffer += chunk

    def _exchange(self, message: dict[str, Any]) -> Any:
        if self.proc is None:
            raise BotError("bot is not running")
        deadline = time.monotonic() + self.timeout_s
        self._buffer = self._buffer if self._discarding else b""  # drop unsolicited output
        self._send(message, deadline)
        return self._receive(deadline)

    # -- the Team interface ------------------------------------------------------------------
    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.close()
        self._start()
        reply = self._exchange({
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
        if not (isinstance(reply, dict) and reply.get("type") == "ready"):
            raise BotError(f"expected {{\"type\": \"ready\"}} after start, got {str(reply)[:80]}")

    def act(self, observation: dict[str, Any]) -> Any:
        reply = self._exchange({"type": "observation", **observation})
        if isinstance(reply, dict):
            if "actions" not in reply:
                raise BotError("reply has no \"actions\"")
            return reply["actions"]
        return reply

    def end(self, result: dict[str, Any]) -> None:
        if self.proc is not None and self.proc.poll() is None:
            try:
                self._send({"type": "end", "result": result}, time.monotonic() + 0.2)
            except BotError:
                pass  # a bot that cannot take the result is closed anyway

    def close(self) -> None:
        with self._lock:
            proc, self.proc = self.proc, None
        if proc is None:
            return
        # The pipes are left to close with the Popen object: a worker thread may still be
        # blocked on them, and closing an fd under it could let a reused fd be read.
        try:
            proc.wait(timeout=0.1)
        except subprocess.TimeoutExpired:
            pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except (ProcessLookupError, PermissionError):
            pass
        try:
            proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            pass  # unkillable (uninterruptible sleep): leave it to init rather than hang


def _parse_reply(line: bytes) -> Any:
    try:
        return json.loads(line)
    except (ValueError, RecursionError) as exc:
        raise BotError(f"reply is not JSON: {str(exc)[:80]}") from None
