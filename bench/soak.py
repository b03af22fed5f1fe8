"""Soak: one real server for M minutes under live matches, churning spectators and misbehaving bots.

    python bench/soak.py --minutes 10 [--json]

Three processes, each in a session of its own, plus what they start:

- the server (`--role server`): a `web_viewer.server.ArenaServer` started as the tests start one,
  every live match in a match process of its own (web_viewer/live.py).  It is also the operator:
  it hosts the misbehaving-bot matrix (tests/fault/bots: matrix_bot.py and garbage_bot.py, run as
  `process(cmd=...)` teams) as live matches through `ArenaServer.start_match`, `--bot-slots` at a
  time, both games.  That is where user bots reach the long-lived process in real use: clients
  cannot start process teams, the operator can, and each such match is a match process with a
  bot process group (and cgroup) below it.  Two faults come from outside: a bot SIGKILLed at a
  random tick, and a match process SIGKILLed while its bot sleeps.
- the clients (`--role clients`), so the load does not share the server's CPU or GIL: keeps
  `--live-matches` matches of built-in teams running through /ws/lobby (both games, 20 ticks/s),
  and `--spectators` websocket clients of /ws/watch/<id> and /ws/lobby that read for a random
  while and leave cleanly or abruptly, stall (a 4 KiB receive buffer, never read), read slowly,
  ask for unknown matches; a few browse replays over HTTP.
- this process: samples the server's RSS, fds and threads from /proc, and at the end verifies
  that no process it started (found by a token in their environment) and no bot cgroup is left.

Figures: RSS drift of the server process (a linear fit of the samples after the warm-up, MiB an
hour), fds and threads (start idle, end idle after the drain, max), unhandled exceptions (server
logging at ERROR, the event loop's exception handler, uncaught exceptions in threads,
unraisable exceptions, tracebacks on the match processes' stderr, sink errors, matches whose
process crashed unasked, built-in teams that raised), the tick lateness p99 of the live matches of
built-in teams (from the match processes' `health` messages, sent once a second; the bot
matches' is shown apart, as their ticks wait on misbehaving bots), beside how late a plain 50 ms
sleep wakes in this process (the machine's own noise), matches completed, spectator connections
made, and pass/fail against the targets for 60 minutes.  After the drain the server reports its
RSS after a full collection and after malloc_trim (held vs fragmented).  `--json` prints one
object; `--trace-memory` adds what tracemalloc sees held of what was allocated after the warm-up.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
BOTS = ROOT / "tests" / "fault" / "bots"

from ai.process import child_pids  # noqa: E402

TOKEN_VARIABLE = "ARENA_SOAK_RUN"
"""Every process of a run carries this variable (a fresh token) in its environment."""

TARGETS = {"rss_drift_mib_per_hour": 50.0, "unhandled_exceptions": 0, "tick_lateness_ms_p99": 5.0,
           "leftover_processes": 0}
"""For a 60-minute run: drift and p99 below, exceptions and leftovers equal."""
LIVE_RATE = 20.0
BOT_RATE = 20.0
BOT_MAX_TICKS = 100
ORPHAN_S = 5.0
"""A bot must be gone this long after its match process was killed."""
LEFTOVER_GRACE_S = 10.0


# == the server ==================================================================================
class Report:
    """JSON lines from the server role to this script, one file, written whole and flushed."""

    def __init__(self, path: Path):
        self._file = open(path, "a", buffering=1)
        self._lock = threading.Lock()

    def write(self, record: dict) -> None:
        line = json.dumps(record, default=str)
        with self._lock:
            self._file.write(line + "\n")
            self._file.flush()


def _capture_exceptions(report: Report) -> None:
    """Every unhandled exception of this process goes to the report: logging at ERROR (not
    echoed to stderr, whose tracebacks are counted apart), uncaught in threads, unraisable."""
    import logging
    import traceback

    class ToReport(logging.Handler):
        def emit(self, record: logging.LogRecord) -> None:
            text = record.getMessage()
            if record.exc_info:
                text += "\n" + "".join(traceback.format_exception(*record.exc_info))
            report.write({"exception": {"source": "log", "logger": record.name, "text": text[:4000]}})

    below_error = logging.StreamHandler(sys.stderr)
    below_error.addFilter(lambda record: record.levelno < logging.ERROR)
    below_error.setFormatter(logging.Formatter("%(asctime)s %(name)s %(levelname)s %(message)s"))
    errors = ToReport(logging.ERROR)
    logging.basicConfig(level=logging.INFO, handlers=[below_error, errors])
    logging.getLogger("websockets").setLevel(logging.WARNING)

    def thread_hook(args: threading.ExceptHookArgs) -> None:
        text = "".join(traceback.format_exception(args.exc_type, args.exc_value, args.exc_traceback))
        report.write({"exception": {"source": "thread", "thread": getattr(args.thread, "name", "?"), "text": text[:4000]}})

    def unraisable_hook(unraisable) -> None:
        text = f"{unraisable.err_msg or 'unraisable'}: {unraisable.object!r}: {unraisable.exc_value!r}"
        report.write({"exception": {"source": "unraisable", "text": text[:4000]}})

    threading.excepthook = thread_hook
    sys.unraisablehook = unraisable_hook


def _loop_exception_handler(report: Report):
    def handle(loop, context: dict) -> None:
        exc = context.get("exception")
        report.write({"exception": {"source": "asyncio", "text": f"{context.get('message')}: {exc!r}"[:4000]}})

    return handle


def _running(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            return stat.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def _is_bot_match(teams) -> bool:
    return any(spec.startswith("process(") for spec in teams)


class BotCase:
    """One case of the matrix as a live match: bot on seat 0 against a built-in team."""

    def __init__(self, name: str, game: str, argv: str, fault: str | None = None, expect: str = "forfeit",
                 extra: str = ""):
        self.name, self.game, self.argv, self.fault, self.expect, self.extra = name, game, argv, fault, expect, extra

    def spec(self, rng: random.Random, workdir: Path) -> str:
        argv = self.argv.format(tick=rng.randint(2, 15), start=rng.randrange(10_000),
                                pid_file=workdir / f"daemon-{rng.randrange(10**9)}.pid")
        return f"process(cmd='{sys.executable} {argv}'{self.extra})"


def bot_cases(enforcement: str | None) -> list[BotCase]:
    """The matrix of tests/fault/test_bot_matrix.py, quick cases first (short runs see most)."""
    matrix, garbage = BOTS / "matrix_bot.py", BOTS / "garbage_bot.py"
    cases = [
        BotCase("exits at a random tick", "rts", f"{matrix} exit {{tick}}"),
        BotCase("garbage replies", "soccer", f"{garbage} 20261212 {{start}}", expect="any"),
        BotCase("match process killed under a sleeping bot", "rts", f"{matrix} sleep 3", fault="kill_match",
                expect="crashed"),
        BotCase("killed from outside at a random tick", "soccer", f"{matrix} play 0", fault="kill_bot"),
        BotCase("floods stdout", "rts", f"{matrix} flood 2"),
        BotCase("allocates 2 GiB", "soccer", f"{matrix} alloc 2"),
        BotCase("garbage replies (rts)", "rts", f"{garbage} 20261212 {{start}}", expect="any"),
        BotCase("floods stdout with lines", "soccer", f"{matrix} flood_lines 2"),
        BotCase("floods stderr", "soccer", f"{matrix} flood_err 0"),
        BotCase("never reads stdin", "rts", f"{matrix} no_stdin 2"),
        BotCase("busy-loops from tick 5", "rts", f"{matrix} spin 5"),
        BotCase("sleeps forever", "soccer", f"{matrix} sleep 3"),
    ]
    if enforcement is not None:
        cases.insert(5, BotCase("fork bomb (cap 24)", "rts", f"{matrix} forkbomb 2", extra=", max_processes=24"))
    if enforcement == "cgroup":  # only a cgroup finds the processes that left the bot's group
        cases.insert(8, BotCase("child leaves the process group", "rts", f"{matrix} daemon 2 {{pid_file}}"))
        cases.insert(9, BotCase("match process killed under a bot with a child", "soccer", f"{matrix} fork_sleep 3",
                                fault="kill_match", expect="crashed"))
    return cases


class Operator:
    """Plays the bot cases as live matches, `slots` at a time, until `drain` is set."""

    def __init__(self, server, report: Report, workdir: Path, seed: int, slots: int, drain: threading.Event):
        from ai.process_cap import enforcement

        self.server, self.report, self.workdir, self.drain = server, report, workdir, drain
        self.cases = bot_cases(enforcement())
        self.rng = random.Random(seed)
        self._next = 0
        self._lock = threading.Lock()
        self.threads = [threading.Thread(target=self._slot, name=f"bot-slot-{k}", daemon=True) for k in range(slots)]

    def start(self) -> None:
        for thread in self.threads:
            thread.start()

    def _slot(self) -> None:
        from arena.games.base import ArenaError

        while not self.drain.is_set():
            with self._lock:
                case = self.cases[self._next % len(self.cases)]
                self._next += 1
                spec, seed, kill_at = case.spec(self.rng, self.workdir), self.rng.randrange(2**31), self.rng.randint(2, 15)
            try:
                live = self.server.start_match(case.game, None, (spec, "scripted"), BOT_RATE, seed=seed,
                                               overrides={"max_ticks": BOT_MAX_TICKS})
            except ArenaError as exc:  # the server is full: wait for a free place
                self.report.write({"note": f"bot match not started: {exc}"})
                self.drain.wait(1.0)
                continue
            self.report.write({"bot_started": live.id, "case": case.name, "expect": case.expect})
            if case.fault == "kill_bot":
                self._kill_bot(live, kill_at)
            elif case.fault == "kill_match":
                self._kill_match(live)
            if not live.done.wait(120):
                self.report.write({"exception": {"source": "operator", "text": f"bot match {live.id} ({case.name}) "
                                                 "did not finish within 120 s"}})
                live.process.join(1)

    def _bots_of(self, live) -> list[int]:
        pid = live.process.pid
        return [p for p in child_pids(pid) if b"_bot.py" in _cmdline(p)]

    def _wait_for_tick(self, live, tick: int) -> bool:
        deadline = time.monotonic() + 30
        while live.tick < tick and not live.done.is_set() and time.monotonic() < deadline:
            time.sleep(0.02)
        return live.tick >= tick and not live.done.is_set()

    def _kill_bot(self, live, tick: int) -> None:
        if self._wait_for_tick(live, tick):
            for pid in self._bots_of(live):
                try:
                    os.kill(pid, signal.SIGKILL)
                except ProcessLookupError:  # its match ended first
                    pass

    def _kill_match(self, live) -> None:
        """SIGKILL a match process while its bot sleeps (from tick 3, its match waiting on it): the
        bot and what it started must be gone within `ORPHAN_S`."""
        if not self._wait_for_tick(live, 3):
            return
        time.sleep(0.5)
        match_pid = live.process.pid
        bots = self._bots_of(live)
        try:
            os.kill(match_pid, signal.SIGKILL)
        except ProcessLookupError:  # it ended first
            return
        self.report.write({"killed_match": live.id})
        deadline = time.monotonic() + ORPHAN_S
        while (running := _still_running(bots, match_pid)) and time.monotonic() < deadline:
            time.sleep(0.05)
        self.report.write({"orphans": {"match": live.id, "bots": len(bots), "running": running}})


def _still_running(bots: list[int], match_pid: int) -> int:
    """The bots, and the processes in the bot cgroups of a match process, still running."""
    from ai.process_cap import _find_pids_root

    root = _find_pids_root()
    members = set()
    for group in root.glob(f"arena-bot-{match_pid}-*") if root is not None else []:
        try:
            members.update(int(p) for p in (group / "cgroup.procs").read_text().split())
        except OSError:
            continue
    return sum(_running(p) for p in members | set(bots))


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as cmdline:
            return cmdline.read()
    except OSError:
        return b""


class _MemoryTrace:
    """tracemalloc in the server: what was allocated after the warm-up and is still held."""

    def __init__(self, warmup_s: float):
        import tracemalloc

        tracemalloc.start(12)
        self.baseline_at = time.monotonic() + warmup_s
        self.baseline = None

    def poll(self) -> None:
        import tracemalloc

        if self.baseline is None and time.monotonic() >= self.baseline_at:
            self.baseline = tracemalloc.take_snapshot()

    def growth(self, top: int = 12) -> dict:
        """The biggest growths since the baseline, before and after a full garbage collection,
        and the collections each generation had."""
        import gc
        import tracemalloc

        if self.baseline is None:
            return {}
        figures = {"collections_per_generation": [g["collections"] for g in gc.get_stats()]}
        for label in ("held", "held_after_full_collection"):
            if label != "held":
                gc.collect()
            stats = tracemalloc.take_snapshot().compare_to(self.baseline, "traceback")
            figures[label + "_kib"] = round(sum(stat.size_diff for stat in stats) / 1024)
            figures[label] = [f"{stat.size_diff / 1024:+.0f} KiB in {stat.count_diff:+d} blocks: "
                              + " < ".join(f"{frame.filename.rsplit('/', 2)[-1]}:{frame.lineno}"
                                           for frame in reversed(stat.traceback[-6:])) for stat in stats[:top]]
        return figures


def _rss_released() -> dict:
    """This process's RSS (MiB) as it is, after a full garbage collection, and after giving the
    heap's free memory back (malloc_trim): what is held apart from what is only fragmented."""
    import ctypes
    import gc

    def rss() -> float:
        with open("/proc/self/status") as status:
            return round(int(next(line for line in status if line.startswith("VmRSS:")).split()[1]) / 1024, 1)

    figures = {"as_is": rss()}
    gc.collect()
    figures["after_full_collection"] = rss()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):  # not glibc
        return figures
    figures["after_malloc_trim"] = rss()
    return figures


def server_role(args: argparse.Namespace) -> int:
    import asyncio

    from web_viewer.server import ArenaServer, ServerOptions

    workdir = Path(args.workdir)
    report = Report(workdir / "server.jsonl")
    _capture_exceptions(report)
    drain, stop = threading.Event(), threading.Event()
    signal.signal(signal.SIGUSR1, lambda *_: drain.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())

    class SoakServer(ArenaServer):
        """The server, reporting what its match processes send: lateness, faults, results."""

        def _deliver(self, live, message, text):
            super()._deliver(live, message, text)
            kind, bot = message["type"], _is_bot_match(live.teams)
            if kind == "health":
                report.write({"lateness": message["lateness_ms"], "bot": bot})
            elif kind == "header":
                report.write({"match": live.id, "pid": live.process.pid, "bot": bot})
            elif kind == "frame":
                for event in message["frame"]["events"]:
                    if (event["type"] == "team_fault" and event["reason"].startswith("raised")
                            and not live.teams[event["team"]].startswith("process(")):
                        report.write({"builtin_team_raised": {"match": live.id, "team": live.teams[event["team"]],
                                                              "reason": event["reason"]}})
            elif kind == "result":
                result = message["result"]
                report.write({"result": {"id": live.id, "bot": bot, "end_reason": result.get("end_reason"),
                                         "ticks": result.get("ticks"), "forfeit": result.get("forfeit"),
                                         "sink_errors": result.get("sink_errors", [])}})

    options = ServerOptions(port=0, replay_dir=workdir / "replays", tournament_dir=workdir / "tournaments",
                            max_matches=args.live_matches + args.bot_slots + 2)
    server = SoakServer(options)
    ready = threading.Event()
    thread = threading.Thread(target=lambda: asyncio.run(server.serve(ready)), name="arena-serve", daemon=True)
    thread.start()
    if not ready.wait(30):
        raise RuntimeError("the server did not start within 30 s")
    server._loop.call_soon_threadsafe(server._loop.set_exception_handler, _loop_exception_handler(report))
    operator = Operator(server, report, workdir, args.seed, args.bot_slots, drain)
    report.write({"ready": server.port, "pid": os.getpid(), "bot_cases": [c.name for c in operator.cases]})
    operator.start()
    memory = _MemoryTrace(args.warmup) if args.trace_memory else None
    while not (drain.wait(0.5) or stop.is_set()):
        if memory is not None:
            memory.poll()
    drain.set()
    for live in list(server.matches.values()):
        if live.result is None:
            live.process.stop("soak over")
    deadline = time.monotonic() + 30
    for thread_ in operator.threads:
        thread_.join(max(0.1, deadline - time.monotonic()))
    for live in list(server.matches.values()):
        live.done.wait(max(0.1, deadline - time.monotonic()))
    time.sleep(2.0)  # closing connections and finishing matches settle
    if memory is not None:
        report.write({"memory_growth": memory.growth()})
    report.write({"drained": {
        "running_matches": sum(1 for m in server.matches.values() if m.result is None),
        "kept_matches": len(server.matches),
        "spectators": sum(len(m.channel.spectators) for m in server.matches.values()),
        "spectator_sockets": len(server._sockets),
        "connections": sum(server._connections.values()),
        "match_processes": sum(b"resource_tracker" not in _cmdline(p) for p in child_pids(os.getpid())),
    }})
    while not stop.wait(0.5):
        pass
    report.write({"rss_after_drain": _rss_released()})
    server.stop()
    thread.join(30)
    report.write({"stopped": not thread.is_alive()})
    return 0


# == the clients =================================================================================
class ClientStats:
    def __init__(self):
        self.connections = Counter()
        self.failures = Counter()
        self.closes = Counter()
        self.frames = 0
        self.messages = 0
        self.matches_started = 0
        self.start_errors: list[str] = []
        self.violations: list[str] = []
        self.unexpected: list[str] = []
        self.http = Counter()
        self.stalled_dropped = 0
        self.unhealthy = 0

    def note(self, bucket: list, text: str) -> None:
        if len(bucket) < 20:
            bucket.append(text[:300])
        else:
            bucket[-1] = f"... and more ({text[:100]})"

    def as_dict(self) -> dict:
        return {"connections": dict(self.connections), "connections_total": sum(self.connections.values()),
                "connect_failures": dict(self.failures), "server_close_codes": dict(self.closes),
                "frames": self.frames, "messages": self.messages, "matches_started": self.matches_started,
                "start_errors": self.start_errors, "protocol_violations": self.violations,
                "unexpected": self.unexpected, "http": dict(self.http), "stalled_dropped_by_server": self.stalled_dropped,
                "healthz_unhealthy": self.unhealthy}


LIVE_MATCHES = [
    {"game": "rts", "scenario": "10v10", "teams": ["scripted", "aggressive"]},
    {"game": "soccer", "scenario": "4v4", "teams": ["scripted", "defensive"], "max_ticks": 400},
    {"game": "rts", "scenario": "10v13", "teams": ["random", "random"], "max_ticks": 600},
    {"game": "soccer", "scenario": "8v8", "teams": ["aggressive", "scripted"], "max_ticks": 600},
]
BEHAVIOURS = [("watch_clean", 30), ("watch_abrupt", 25), ("watch_stalled", 10), ("watch_slow", 10), ("lobby", 13),
              ("unknown_match", 5), ("replay_viewer", 7)]


async def clients_main(args: argparse.Namespace) -> dict:
    import asyncio
    import urllib.error
    import urllib.request

    from websockets.asyncio.client import connect
    from websockets.exceptions import ConnectionClosed, InvalidHandshake
    from websockets.protocol import State

    rng = random.Random(args.seed)
    stats = ClientStats()
    base, http_base = f"ws://127.0.0.1:{args.port}", f"http://127.0.0.1:{args.port}"
    deadline = time.monotonic() + args.seconds
    stopping = asyncio.Event()
    matches: dict[str, dict] = {}
    replays: list[str] = []
    ours: set[str] = set()
    names, weights = zip(*BEHAVIOURS)
    loop = asyncio.get_running_loop()
    loop.set_exception_handler(lambda _loop, context: stats.note(stats.unexpected, f"client loop: {context.get('message')}"
                                                                                   f" {context.get('exception')!r}"))

    def get(path: str) -> tuple[int, bytes]:
        try:
            with urllib.request.urlopen(http_base + path, timeout=10) as response:
                return response.status, response.read()
        except urllib.error.HTTPError as error:
            return error.code, error.read()

    async def http(path: str, label: str) -> tuple[int, bytes]:
        status, body = await asyncio.to_thread(get, path)
        stats.http[f"{label} {status}"] += 1
        if status >= 500 and not (label == "healthz" and status == 503):
            stats.note(stats.unexpected, f"GET {path}: {status} {body[:100]!r}")
        return status, body

    def closed_by_server(kind: str, exc: ConnectionClosed) -> None:
        code = exc.rcvd.code if exc.rcvd else None
        stats.closes[f"{kind} {code}"] += 1
        if code not in (None, 1000, 1001, 4404):
            stats.note(stats.unexpected, f"{kind}: closed by the server with {code} {exc.rcvd.reason if exc.rcvd else ''}")

    async def control() -> None:
        """The lobby connection that discovers matches and keeps `live_matches` of ours running."""
        next_match = 0
        pending = 0
        async with connect(base + "/ws/lobby", max_size=None) as ws:
            stats.connections["control_lobby"] += 1
            while not stopping.is_set():
                try:
                    message = json.loads(await asyncio.wait_for(ws.recv(), 0.5))
                except TimeoutError:
                    continue
                if message["type"] == "lobby":
                    matches.clear()
                    matches.update({m["id"]: m for m in message["matches"]})
                    replays[:] = [r["file"] for r in message["replays"] if "error" not in r]
                    running = sum(1 for i in ours if matches.get(i, {}).get("status") == "running")
                    while running + pending < args.live_matches and time.monotonic() < deadline - 5:
                        request = dict(LIVE_MATCHES[next_match % len(LIVE_MATCHES)], type="start_match",
                                       ticks_per_second=LIVE_RATE)
                        next_match += 1
                        await ws.send(json.dumps(request))
                        pending += 1
                elif message["type"] == "match_started":
                    pending -= 1
                    ours.add(message["id"])
                    stats.matches_started += 1
                elif message["type"] == "error":
                    pending -= 1
                    stats.note(stats.start_errors, message["message"])

    async def health_poll() -> None:
        while not stopping.is_set():
            status, _ = await http("/healthz", "healthz")
            stats.unhealthy += status == 503
            await asyncio.sleep(2.0)

    async def watch(kind: str, match_id: str, lifetime: float, abrupt: bool) -> None:
        if kind == "watch_stalled":
            import socket

            sock = socket.socket()
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
            sock.setblocking(False)
            await loop.sock_connect(sock, ("127.0.0.1", args.port))
            ws = await connect(f"{base}/ws/watch/{match_id}", sock=sock, max_queue=2, open_timeout=10)
        else:
            ws = await connect(f"{base}/ws/watch/{match_id}", open_timeout=10, max_size=None)
        stats.connections[kind] += 1
        end = time.monotonic() + lifetime
        first, last_tick = True, -1
        try:
            if kind == "watch_stalled":
                while time.monotonic() < end and not stopping.is_set() and ws.state is not State.CLOSED:
                    await asyncio.sleep(0.2)
                if ws.state is State.CLOSED:
                    stats.stalled_dropped += 1
                return
            pinged = time.monotonic()
            while time.monotonic() < end and not stopping.is_set():
                try:
                    text = await asyncio.wait_for(ws.recv(), min(0.5, max(0.01, end - time.monotonic())))
                except TimeoutError:
                    continue
                stats.messages += 1
                if text.startswith('{"type":"frame"'):
                    stats.frames += 1
                    tick = int(text[text.index('"tick":') + 7:].split(",", 1)[0])
                    if first or tick <= last_tick:
                        stats.note(stats.violations, f"{match_id}: frame {tick} after {last_tick}"
                                   + (" before the header" if first else ""))
                    last_tick = tick
                elif first and not text.startswith('{"type":"header"'):
                    message = json.loads(text)
                    if message["type"] != "error":
                        stats.note(stats.violations, f"{match_id}: first message {text[:80]}")
                first = False
                if kind == "watch_slow":
                    await asyncio.sleep(0.3)
                if time.monotonic() - pinged > 5:
                    pinged = time.monotonic()
                    await ws.send('{"type":"ping"}')
        except ConnectionClosed as exc:
            closed_by_server(kind, exc)
        finally:
            if abrupt or kind == "watch_stalled":
                if ws.transport is not None:
                    ws.transport.abort()
            else:
                await ws.close()

    async def lobby(lifetime: float, abrupt: bool) -> None:
        ws = await connect(base + "/ws/lobby", open_timeout=10, max_size=None)
        stats.connections["lobby"] += 1
        end = time.monotonic() + lifetime
        try:
            while time.monotonic() < end and not stopping.is_set():
                try:
                    text = await asyncio.wait_for(ws.recv(), min(0.5, max(0.01, end - time.monotonic())))
                except TimeoutError:
                    continue
                stats.messages += 1
                if not text.startswith('{"type":"lobby"'):
                    stats.note(stats.violations, f"lobby: {text[:80]}")
        except ConnectionClosed as exc:
            closed_by_server("lobby", exc)
        finally:
            if abrupt:
                ws.transport.abort()
            else:
                await ws.close()

    async def unknown_match(number: int) -> None:
        async with connect(f"{base}/ws/watch/nonesuch{number}", open_timeout=10) as ws:
            stats.connections["unknown_match"] += 1
            try:
                text = await asyncio.wait_for(ws.recv(), 10)
                if not text.startswith('{"type":"error"'):
                    stats.note(stats.violations, f"unknown match: {text[:80]}")
                await asyncio.wait_for(ws.recv(), 10)
                stats.note(stats.violations, "unknown match: not closed after the error")
            except ConnectionClosed as exc:
                if not (exc.rcvd and exc.rcvd.code == 4404):
                    stats.note(stats.violations, f"unknown match: closed with {exc.rcvd.code if exc.rcvd else None}")

    async def replay_viewer(choice: random.Random) -> None:
        stats.connections["replay_viewer"] += 1
        status, body = await http("/api/replays", "replays")
        files = [r["file"] for r in json.loads(body)["replays"] if "error" not in r] if status == 200 else []
        if not files:
            return
        name = choice.choice(files[:100])
        await http(f"/api/replays/{name}", "replay")
        await http(f"/api/replays/{name}/frames?from=0&to=99", "frames")
        await http(f"/api/replays/{name}/events", "events")
        if choice.random() < 0.3:
            await http(f"/replays/{name}", "raw")

    async def spectator(number: int) -> None:
        kind = rng.choices(names, weights)[0]
        lifetime = min(60.0, max(0.2, rng.expovariate(1.0 / args.mean_lifetime)))
        if kind == "watch_stalled":  # long enough to fill the buffers and pass the server's stall limit
            lifetime = rng.uniform(10.0, 40.0)
        abrupt = rng.random() < 0.5
        try:
            if kind.startswith("watch"):
                running = [i for i, m in matches.items() if m["status"] == "running"]
                finished = [i for i, m in matches.items() if m["status"] != "running"]
                pool = running if running and (not finished or rng.random() < 0.9) else finished
                if not pool:
                    await asyncio.sleep(0.5)
                    return
                await watch(kind, rng.choice(pool), lifetime, abrupt)
            elif kind == "lobby":
                await lobby(lifetime, abrupt)
            elif kind == "unknown_match":
                await unknown_match(number)
            else:
                await replay_viewer(random.Random(rng.random()))
        except ConnectionClosed as exc:
            closed_by_server(kind, exc)
        except (OSError, TimeoutError, InvalidHandshake) as exc:
            stats.failures[f"{kind} {type(exc).__name__}"] += 1
            if not isinstance(exc, (ConnectionResetError, TimeoutError)):
                stats.note(stats.unexpected, f"{kind}: {type(exc).__name__}: {exc}")
        except Exception as exc:  # a client bug or a server answer it cannot read: both worth seeing
            stats.note(stats.unexpected, f"{kind}: {type(exc).__name__}: {exc}")

    control_task = asyncio.create_task(control())
    health_task = asyncio.create_task(health_poll())
    await asyncio.sleep(1.0)
    tasks: set[asyncio.Task] = set()
    number = 0
    while time.monotonic() < deadline:
        while len(tasks) < args.spectators:
            number += 1
            tasks.add(asyncio.create_task(spectator(number)))
            await asyncio.sleep(0.01)
        done, tasks = await asyncio.wait(tasks, timeout=max(0.0, min(0.2, deadline - time.monotonic())),
                                         return_when=asyncio.FIRST_COMPLETED)
        tasks = set(tasks)
    stopping.set()
    if tasks:
        await asyncio.wait(tasks, timeout=20)
    for task in (control_task, health_task):
        try:
            await asyncio.wait_for(task, 10)
        except Exception as exc:
            stats.note(stats.unexpected, f"{task.get_coro().__name__}: {type(exc).__name__}: {exc}")
    return stats.as_dict()


def clients_role(args: argparse.Namespace) -> int:
    import asyncio

    figures = asyncio.run(clients_main(args))
    Path(args.workdir, "clients.json").write_text(json.dumps(figures))
    return 0


# == this process: run, sample, verify ==========================================================
def proc_figures(pid: int) -> dict | None:
    """RSS (MiB), threads, fds and CPU seconds of a process, from /proc; None once it is gone."""
    try:
        with open(f"/proc/{pid}/status") as status:
            fields = dict(line.split(":", 1) for line in status if ":" in line)
        with open(f"/proc/{pid}/stat") as stat:
            times = stat.read().rsplit(")", 1)[1].split()
        fds = len(os.listdir(f"/proc/{pid}/fd"))
    except OSError:
        return None
    return {"rss_mib": int(fields["VmRSS"].split()[0]) / 1024, "threads": int(fields["Threads"]), "fds": fds,
            "cpu_s": (int(times[11]) + int(times[12])) / os.sysconf("SC_CLK_TCK")}


def processes_with_token(token: str) -> list[int]:
    """Live (not zombie) processes whose environment holds this run's token."""
    needle = f"{TOKEN_VARIABLE}={token}".encode()
    found = []
    for entry in os.scandir("/proc"):
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                with open(f"{entry.path}/environ", "rb") as environ:
                    if needle in environ.read().split(b"\0") and _running(int(entry.name)):
                        found.append(int(entry.name))
            except OSError:
                continue
    return found


class SleepLateness:
    """How late a plain 50 ms sleep wakes in this (mostly idle) process: the machine's own
    scheduling noise, to read the matches' tick lateness against."""

    def __init__(self):
        self.samples: list[float] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="sleep-lateness", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            started = time.perf_counter()
            time.sleep(0.05)
            self.samples.append((time.perf_counter() - started - 0.05) * 1000)

    def stop(self) -> list[float]:
        self._stop.set()
        self._thread.join(1)
        return self.samples


def read_report(path: Path) -> list[dict]:
    if not path.exists():
        return []
    records = []
    for line in path.read_text().splitlines():
        try:
            records.append(json.loads(line))
        except ValueError:
            pass  # a line being written
    return records


def wait_for_record(path: Path, key: str, timeout: float, process: subprocess.Popen) -> dict | None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for record in read_report(path):
            if key in record:
                return record
        if process.poll() is not None:
            return None
        time.sleep(0.1)
    return None


def p99(samples: list[float]) -> float | None:
    if not samples:
        return None
    import numpy as np

    return round(float(np.percentile(samples, 99)), 3)


def drift_mib_per_hour(samples: list[tuple[float, float]]) -> float | None:
    if len(samples) < 3:
        return None
    import numpy as np

    t, rss = np.array(samples).T
    return round(float(np.polyfit(t, rss, 1)[0]) * 3600, 2)


def tracebacks(text: str) -> list[str]:
    """Tracebacks and 'Exception ignored' reports in a stderr log, each by its last line."""
    found, lines = [], text.splitlines()
    for index, line in enumerate(lines):
        if line.startswith("Traceback (most recent call last)"):
            tail = next((lines[k] for k in range(index + 1, len(lines)) if lines[k] and not lines[k].startswith(" ")), "?")
            found.append(tail[:300])
        elif line.startswith("Exception ignored"):
            found.append(line[:300])
    return found


def leftover_cgroups(match_pids: list[int]) -> list[str]:
    """Bot cgroups of this run's match processes still holding processes (empty ones are swept by
    the next match process)."""
    from ai.process_cap import _find_pids_root

    root = _find_pids_root()
    if root is None:
        return []
    left = []
    for pid in match_pids:
        for group in root.glob(f"arena-bot-{pid}-*"):
            try:
                if (group / "cgroup.procs").read_text().split():
                    left.append(group.name)
            except OSError:
                continue
    return left


def run(args: argparse.Namespace) -> dict:
    seconds = args.minutes * 60
    warmup = min(120.0, seconds * 0.25) if args.warmup is None else args.warmup
    token = uuid.uuid4().hex
    workdir = Path(tempfile.mkdtemp(prefix="arena-soak-"))
    env = {**os.environ, TOKEN_VARIABLE: token, "PYTHONUNBUFFERED": "1"}
    script = str(Path(__file__).resolve())
    common = ["--workdir", str(workdir), "--seed", str(args.seed), "--live-matches", str(args.live_matches),
              "--bot-slots", str(args.bot_slots), "--warmup", str(warmup)] + (["--trace-memory"] if args.trace_memory else [])
    load_start = os.getloadavg()
    roles: list[subprocess.Popen] = []
    samples: list[dict] = []
    try:
        with open(workdir / "server.out", "wb") as out, open(workdir / "server.err", "wb") as err:
            server = subprocess.Popen([sys.executable, script, "--role", "server", *common], cwd=ROOT, env=env,
                                      stdout=out, stderr=err, start_new_session=True)
        roles.append(server)
        ready = wait_for_record(workdir / "server.jsonl", "ready", 60, server)
        if ready is None:
            raise RuntimeError(f"the server role did not start: {(workdir / 'server.err').read_text()[-2000:]}")
        time.sleep(1.0)
        start = proc_figures(server.pid)
        with open(workdir / "clients.err", "wb") as err:
            clients = subprocess.Popen(
                [sys.executable, script, "--role", "clients", *common, "--port", str(ready["ready"]),
                 "--seconds", str(seconds), "--spectators", str(args.spectators),
                 "--mean-lifetime", str(args.mean_lifetime)],
                cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        roles.append(clients)
        began = time.monotonic()
        sleeper = SleepLateness()
        max_descendants = 0
        while clients.poll() is None and time.monotonic() - began < seconds + 120:
            figures = proc_figures(server.pid)
            if figures is None:
                break
            samples.append({"t": time.monotonic() - began, **figures})
            with open(workdir / "samples.jsonl", "a") as out:
                out.write(json.dumps(samples[-1]) + "\n")
            max_descendants = max(max_descendants, len(child_pids(server.pid)))
            time.sleep(args.sample_s)
        elapsed = time.monotonic() - began
        sleep_lateness = sleeper.stop()
        if clients.poll() is None:
            clients.kill()
        clients.wait(10)
        server.send_signal(signal.SIGUSR1)
        drained = wait_for_record(workdir / "server.jsonl", "drained", 90, server)
        end = proc_figures(server.pid)
        server.send_signal(signal.SIGTERM)
        try:
            server_exit = server.wait(60)
        except subprocess.TimeoutExpired:
            server_exit = None
    finally:
        for role in roles:
            if role.poll() is None:
                os.killpg(role.pid, signal.SIGKILL)
                role.wait(10)
    load_end = os.getloadavg()

    records = read_report(workdir / "server.jsonl")
    match_pids = [r["pid"] for r in records if "match" in r and "pid" in r]
    deadline = time.monotonic() + LEFTOVER_GRACE_S
    left = processes_with_token(token)
    while left and time.monotonic() < deadline:
        time.sleep(0.2)
        left = processes_with_token(token)
    left_cmdlines = [_cmdline(p).replace(b"\0", b" ").decode(errors="replace")[:200] for p in left]
    for pid in left:  # ours (they carry the token): clean up, after counting them
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    cgroups_left = leftover_cgroups(match_pids)
    own_zombies = [p for p in child_pids(os.getpid()) if not _running(p)]

    try:
        client_figures = json.loads((workdir / "clients.json").read_text())
    except (OSError, ValueError):
        client_figures = {"error": (workdir / "clients.err").read_text()[-2000:]}
    stderr_problems = tracebacks((workdir / "server.err").read_text(errors="replace"))
    results = [r["result"] for r in records if "result" in r]
    bot_started = {r["bot_started"]: r for r in records if "bot_started" in r}
    killed = {r["killed_match"] for r in records if "killed_match" in r}
    orphans = [r["orphans"] for r in records if "orphans" in r]
    exceptions = [r["exception"] for r in records if "exception" in r]
    builtin_raised = [r["builtin_team_raised"] for r in records if "builtin_team_raised" in r]
    sink_errors = [e for r in results for e in r["sink_errors"]]
    crashed_unasked = [r for r in results if str(r["end_reason"]).startswith("crashed") and r["id"] not in killed]
    bot_ends: dict[str, Counter] = {}
    unexpected_ends = []
    for result in results:
        started = bot_started.get(result["id"])
        if started is None:
            continue
        reason = str(result["end_reason"])
        bot_ends.setdefault(started["case"], Counter())[reason.split(":")[0]] += 1
        expect = started["expect"]
        ok = (reason.startswith("crashed") if expect == "crashed" else
              (reason == "forfeit" and (result["forfeit"] or {}).get("team") == 0) if expect == "forfeit" else
              not reason.startswith("crashed"))
        if not ok and reason != "soak over":
            unexpected_ends.append(f"{started['case']}: {reason}")
    unhandled = {
        "server_log_errors": sum(e["source"] == "log" for e in exceptions),
        "asyncio_handler": sum(e["source"] == "asyncio" for e in exceptions),
        "thread_exceptions": sum(e["source"] == "thread" for e in exceptions),
        "unraisable": sum(e["source"] == "unraisable" for e in exceptions),
        "operator": sum(e["source"] == "operator" for e in exceptions),
        "stderr_tracebacks": len(stderr_problems),
        "sink_errors": len(sink_errors),
        "match_processes_crashed_unasked": len(crashed_unasked),
        "builtin_teams_raised": len(builtin_raised),
    }
    samples_after = [(s["t"], s["rss_mib"]) for s in samples if s["t"] >= warmup]
    live_lateness = [x for r in records if "lateness" in r and not r["bot"] for x in r["lateness"]]
    bot_lateness = [x for r in records if "lateness" in r and r["bot"] for x in r["lateness"]]
    rss, fds, threads = ([s[key] for s in samples] for key in ("rss_mib", "fds", "threads"))

    def span(key, values):
        return {"start": start and round(start[key], 1), "end": end and round(end[key], 1),
                "max": round(max(values + [start[key] if start else 0, end[key] if end else 0]), 1)}

    figures = {
        "minutes": args.minutes,
        "seconds_run": round(elapsed, 1),
        "warmup_s": warmup,
        "load_average_start": [round(x, 2) for x in load_start],
        "load_average_end": [round(x, 2) for x in load_end],
        "server_cpu_pct": round(100 * (samples[-1]["cpu_s"] - samples[0]["cpu_s"]) / max(1e-9, samples[-1]["t"] - samples[0]["t"]), 1)
        if len(samples) > 1 else None,
        "rss_drift_mib_per_hour": drift_mib_per_hour(samples_after),
        "rss_samples_fitted": len(samples_after),
        "rss_mib": span("rss_mib", rss),
        "fds": span("fds", fds),
        "threads": span("threads", threads),
        "unhandled_exceptions": sum(unhandled.values()),
        "unhandled_by_source": unhandled,
        "unhandled_samples": ([e["text"][:600] for e in exceptions][:10] + stderr_problems[:10] + sink_errors[:5]
                              + [f"{r['team']}: {r['reason']}" for r in builtin_raised][:5]
                              + [f"{r['id']}: {r['end_reason']}" for r in crashed_unasked][:5]),
        "tick_lateness_ms_p99": p99(live_lateness),
        "tick_lateness_samples": len(live_lateness),
        "machine_sleep_lateness_ms_p99": p99(sleep_lateness),
        "bot_match_tick_lateness_ms_p99": p99(bot_lateness),
        "bot_match_tick_lateness_samples": len(bot_lateness),
        "matches_completed": len(results),
        "live_matches_completed": sum(not r["bot"] for r in results),
        "bot_matches_completed": sum(r["bot"] for r in results),
        "bot_match_ends": {case: dict(counts) for case, counts in bot_ends.items()},
        "bot_matches_unexpected_end": unexpected_ends,
        "match_processes_killed": len(killed),
        "bots_orphaned_by_killed_matches": sum(o["running"] for o in orphans),
        "spectator_connections": client_figures.get("connections_total"),
        "clients": client_figures,
        "server_after_drain": drained and drained["drained"],
        "server_rss_after_drain_mib": next((r["rss_after_drain"] for r in records if "rss_after_drain" in r), None),
        "server_exit_code": server_exit,
        "max_server_descendants": max_descendants,
        "leftover_processes": len(left),
        "leftover_process_cmdlines": left_cmdlines,
        "leftover_bot_cgroups": cgroups_left,
        "zombies_of_this_process": len(own_zombies),
    }
    growth = next((r["memory_growth"] for r in records if "memory_growth" in r), None)
    if growth is not None:
        figures["memory_growth_after_warmup"] = growth
    figures["targets"] = targets(figures)
    figures["targets_are_for_minutes"] = 60
    if args.keep:
        figures["workdir"] = str(workdir)
    else:
        import shutil

        shutil.rmtree(workdir, ignore_errors=True)
    return figures


def targets(figures: dict) -> dict:
    def check(name, value, passed):
        return {"target": {"rss_drift_mib_per_hour": "< 50", "unhandled_exceptions": "0", "tick_lateness_ms_p99": "< 5",
                           "leftover_processes": "0"}[name], "value": value, "pass": passed}

    drift, p99_ms = figures["rss_drift_mib_per_hour"], figures["tick_lateness_ms_p99"]
    return {
        "rss_drift_mib_per_hour": check("rss_drift_mib_per_hour", drift,
                                        drift is not None and drift < TARGETS["rss_drift_mib_per_hour"]),
        "unhandled_exceptions": check("unhandled_exceptions", figures["unhandled_exceptions"],
                                      figures["unhandled_exceptions"] == TARGETS["unhandled_exceptions"]),
        "tick_lateness_ms_p99": check("tick_lateness_ms_p99", p99_ms,
                                      p99_ms is not None and p99_ms < TARGETS["tick_lateness_ms_p99"]),
        "leftover_processes": check("leftover_processes", figures["leftover_processes"],
                                    figures["leftover_processes"] == 0 and not figures["leftover_bot_cgroups"]),
    }


def print_text(figures: dict) -> None:
    skip = {"clients", "targets", "unhandled_by_source", "bot_match_ends"}
    for key, value in figures.items():
        if key not in skip:
            print(f"{key:36s} {value}")
    for section, title in (("unhandled_by_source", "unhandled exceptions by source"),
                           ("bot_match_ends", "bot match ends"), ("clients", "clients")):
        print(f"{title}:")
        for key, value in figures[section].items():
            print(f"  {key:34s} {value}")
    print("targets (for 60 minutes):")
    for key, check in figures["targets"].items():
        print(f"  {key:34s} {check['value']} (target {check['target']}): {'pass' if check['pass'] else 'FAIL'}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--minutes", type=float, default=10.0)
    parser.add_argument("--spectators", type=int, default=60, help="concurrent spectator clients (default 60)")
    parser.add_argument("--mean-lifetime", type=float, default=8.0, help="mean seconds a spectator stays (default 8)")
    parser.add_argument("--live-matches", type=int, default=3, help="live matches of built-in teams at once (default 3)")
    parser.add_argument("--bot-slots", type=int, default=2, help="misbehaving-bot matches at once (default 2)")
    parser.add_argument("--warmup", type=float, default=None, help="seconds before the RSS fit (default: a quarter, at most 120)")
    parser.add_argument("--sample-s", type=float, default=2.0, help="seconds between samples of the server (default 2)")
    parser.add_argument("--seed", type=int, default=20261213)
    parser.add_argument("--keep", action="store_true", help="keep the work folder (logs, replays) and print its path")
    parser.add_argument("--trace-memory", action="store_true",
                        help="trace the server's allocations (tracemalloc, slower): what it holds of what it allocated after the warm-up")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--role", choices=("server", "clients"), help=argparse.SUPPRESS)
    parser.add_argument("--workdir", help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--seconds", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.role == "server":
        return server_role(args)
    if args.role == "clients":
        return clients_role(args)
    figures = run(args)
    if args.json:
        print(json.dumps(figures))
    else:
        print_text(figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
