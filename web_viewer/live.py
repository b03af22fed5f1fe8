"""Live matches in processes of their own, so the tick loop never shares a GIL with the fan-out.

The server starts each live match in a child process (`multiprocessing`, spawn).  The child plays
the match in real time, writes its replay, and sends every message of the live protocol
(header, frame, stats, result), already JSON-encoded once, up a pipe; every second it also sends
a ``health`` message with its tick lateness.  The parent reads the pipe on a thread and hands the
messages to the event loop.  Down the pipe go ``stop`` (and, for human seats, commands).

The child's tick loop asks for real-time scheduling (`arena.match.realtime`) unless told not
to, and says in its ``health`` messages whether it got it.

A team that hangs, leaks or crashes the interpreter takes down its match process, never the
server; a match process that dies takes its subprocess bots along (they die with it, and what
they started is killed with their cgroups); and a child whose parent dies stops its match, so
the replay is still finished.
"""

from __future__ import annotations

import json
import multiprocessing
import signal
import threading
import time
from typing import Any, Callable

from ai.process_cap import sweep_stale
from arena.match import LoopHealth, MatchSetup, TickRecord
from arena.matches import new_match
from arena.match.realtime import request_realtime
from web_viewer.hub import encode

_CONTEXT = multiprocessing.get_context("spawn")


def check_setup(setup: MatchSetup) -> tuple[str, str, Any]:
    """Resolve a setup's game, scenario, config and teams in the parent, so that a bad request
    is an `ArenaError` at once rather than a crashed process; returns (game, scenario, config)."""
    from ai.registry import make_team
    from arena.games import get_game

    game = get_game(setup.game)
    scenario = setup.scenario or next(iter(game.scenarios()))
    config = game.make_config(scenario, setup.overrides)
    for spec in setup.teams:
        make_team(spec, game.name).close()
    return game.name, scenario, config


class MatchProcess:
    """The parent's handle on one match process.  `on_message(message, text)` runs on a reader
    thread for every message the child sends.  `realtime`: the child's loop asks for real-time
    scheduling."""

    def __init__(self, setup: MatchSetup, replay_dir: str | None, on_message: Callable[[dict[str, Any], str], None],
                 realtime: bool = True):
        self.setup = setup
        self.on_message = on_message
        self._conn, child_conn = _CONTEXT.Pipe(duplex=True)
        self._send_lock = threading.Lock()
        self.process = _CONTEXT.Process(target=_child_main, args=(setup, replay_dir, child_conn, realtime), daemon=True,
                                        name="arena-match")
        self.result: dict[str, Any] | None = None
        self.pid: int | None = None
        """The match process's id, once started."""
        self.exitcode: int | None = None
        """The match process's exit code (negative: killed by that signal), once it is gone."""
        self._lifecycle = threading.Lock()
        self._released = False

    def start(self) -> None:
        self.process.start()
        self.pid = self.process.pid
        threading.Thread(target=self._read, name="match-reader", daemon=True).start()

    def _read(self) -> None:
        while True:
            try:
                text = self._conn.recv_bytes().decode()
            except (EOFError, OSError):
                break
            message = json.loads(text)
            if message.get("type") == "result":
                self.result = message["result"]
            self.on_message(message, text)
        self.process.join(timeout=5)
        if self.result is None:
            sweep_stale()  # what its bots started: the bots themselves died with it (ai/process.py)
            self.result = {"winner": None, "end_reason": f"crashed: the match process exited with code {self.process.exitcode}",
                           "score": [0, 0], "ticks": 0}
            self.on_message({"type": "result", "result": self.result}, encode({"type": "result", "result": self.result}))
        self._release()

    def _release(self) -> None:
        """Once the match process is gone: close the pipe and the process handle, and drop the
        callback.  Left to the garbage collector, their fds (three a match) would wait for a full
        collection, because the callback usually refers back to the owner of this handle, and a
        busy server would run out of them (bench/README.md, "Soak")."""
        with self._send_lock:
            self._conn.close()
        with self._lifecycle:
            if self.process.exitcode is not None:
                self.exitcode = self.process.exitcode
                self.process.close()
                self._released = True
        self.on_message = _ignore

    def send(self, message: dict[str, Any]) -> bool:
        """Send a control message to the match; False if it is gone."""
        with self._send_lock:
            try:
                self._conn.send_bytes(encode(message).encode())
                return True
            except (OSError, ValueError):
                return False

    def stop(self, reason: str = "stopped") -> None:
        self.send({"type": "stop", "reason": reason})

    def join(self, timeout: float) -> None:
        """Wait for the match process to end, at most `timeout` s, then kill it."""
        with self._lifecycle:
            if self._released:
                return
            self.process.join(timeout)
            if self.process.is_alive():
                self.process.kill()
                self.process.join(1)


def _ignore(message: dict[str, Any], text: str) -> None:
    return None


class _PipeSink:
    """The child's sink: every message encoded once and sent up the pipe, and once a second the
    loop's health (`health`, the match's `Match.health`)."""

    def __init__(self, conn: Any, realtime: bool):
        self.conn = conn
        self.realtime = realtime
        self.health: Callable[[], LoopHealth] | None = None
        self._last_health = time.monotonic()
        self._lateness_sent = 0

    def _send(self, message: dict[str, Any]) -> None:
        self.conn.send_bytes(encode(message).encode())

    def start(self, header: dict[str, Any]) -> None:
        self._send({"type": "header", "header": header})

    def take_tick(self, record: TickRecord) -> None:
        # The record encodes the frame once, for this message and the replay writer alike.
        self.conn.send_bytes(b'{"type":"frame","frame":' + record.frame_json() + b"}")
        now = time.monotonic()
        if self.health is not None and now - self._last_health >= 1.0:
            self._last_health = now
            health = self.health()
            self._send({"type": "stats", "teams": list(health.teams)})
            fresh = min(health.ticks_timed - self._lateness_sent, len(health.lateness_ms))
            self._lateness_sent = health.ticks_timed
            samples = health.lateness_ms[-fresh:] if fresh > 0 else ()
            self._send({"type": "health", "lateness_ms": [round(x, 3) for x in samples], "realtime": self.realtime})

    def finish(self, result: dict[str, Any]) -> None:
        return None


def _child_main(setup: MatchSetup, replay_dir: str | None, conn: Any, realtime: bool) -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when matches stop
    pipe_sink = _PipeSink(conn, realtime=False)
    sinks: list[Any] = [pipe_sink]  # first: the writer then takes the frames it encoded
    if replay_dir is not None:
        from replays import ReplayWriter

        sinks.append(ReplayWriter(replay_dir))
    match = new_match(setup, sinks)
    pipe_sink.health = match.health

    def listen() -> None:
        while True:
            try:
                message = json.loads(conn.recv_bytes())
            except (EOFError, OSError, ValueError):
                match.stop("server gone")
                return
            kind = message.get("type")
            if kind == "stop":
                match.stop(str(message.get("reason", "stopped")))
            elif kind == "pause":
                match.pause(bool(message.get("paused")))
            elif kind == "command":
                match.command(int(message["seat"]), message["command"])

    threading.Thread(target=listen, name="control", daemon=True).start()
    # Asked for last, on the loop's own thread: the threads started from here on (the teams'
    # workers) run at normal priority.
    pipe_sink.realtime = realtime and request_realtime()
    result = match.run()
    try:
        conn.send_bytes(encode({"type": "result", "result": result}).encode())
    except OSError:
        pass  # the parent is gone; the replay is written all the same
