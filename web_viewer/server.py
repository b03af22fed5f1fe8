"""`arena serve`: one process serving the pages, replay files, the API and the websockets.

Matches run on threads of their own (the tick loop never waits for a socket); their frames go
through `web_viewer.hub` to the spectators' outboxes, which one task per connection drains.  A
spectator whose send stays blocked past `stall_limit_s` is dropped.  Routes and messages are
documented in docs/live-protocol.md.
"""

from __future__ import annotations

import asyncio
import functools
import http
import json
import logging
import mimetypes
import re
import secrets
import sys
import threading
import time
import urllib.parse
from collections import deque
from dataclasses import dataclass, field
from stat import S_ISREG
from email.utils import formatdate
from pathlib import Path
from typing import Any

from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from arena.games import get_kit
from arena.games.base import ArenaError
from arena.match import MatchSetup
from web_viewer.hub import Channel, FloodGuard, Spectator, client_model, encode
from web_viewer.live import MatchProcess, check_setup

log = logging.getLogger("arena.serve")

STATIC = Path(__file__).parent / "static"
REPLAY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap")
MATCH_ID = re.compile(r"[A-Za-z0-9_-]{1,40}")
"""Both are used with fullmatch: `$` would let a name end in a newline."""
SPECTATOR_MAX_BYTES = 4096
PLAYER_MAX_BYTES = 16384
SPECTATOR_MESSAGES = 50
PLAYER_MESSAGES = 300
"""Messages a connection may send in 20 s (lila: 50 for watchers, 100 for players)."""
MAX_MESSAGE_DEPTH = 32
"""Objects and lists in a client message nest at most this deep (real ones: 3)."""
CLIENT_TEAM_EXCLUDED = ("process", "human")
"""Teams a client cannot start: `process` runs a program of the client's choosing, `human` seats
are handed out by the lobby's `play`."""
CLOSE_UNSUPPORTED = 1003
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
CLOSE_NO_SEAT = 4403
CLOSE_NOT_FOUND = 4404
"""Close codes; docs/live-protocol.md lists these and those the websocket layer sends."""
CLOSING_TIMEOUT_S = 2.0
"""How long a closing connection waits for the client's side of the close before dropping it (the
websocket layer's default, 10 s, kept connections of vanished clients open that long: once it
stops reading a client's frames it does not see the client's TCP close)."""

EVENTS_CACHED = 32
"""Replays whose event lists the server keeps (the newest asked for), so that a long-running
server's memory stays bounded (bench/README.md, "Soak")."""

DEMO_MATCHES = [
    ("rts", "10v10", ("scripted", "aggressive"), 10.0),
    ("soccer", "4v4", ("scripted", "defensive"), 10.0),
    ("rts", "10v13", ("scripted", "unpredictable"), 10.0),
    ("soccer", "8v8", ("scripted", "aggressive"), 10.0),
]


@dataclass
class ServerOptions:
    """How `arena serve` runs."""

    host: str = "127.0.0.1"
    port: int = 8765
    replay_dir: Path = Path("runs/replays")
    tournament_dir: Path = Path("runs/tournaments")
    """The lobby lists the tournaments in this folder (running and finished, with standings)."""
    demo: bool = False
    write_replays: bool = True
    max_matches: int = 8
    max_connections_per_address: int = 1024
    """Open TCP connections (websockets and plain HTTP) one address may hold; the next are answered
    HTTP 429, and beyond twice as many they are dropped unanswered.  1024 lets one address (a
    classroom behind a NAT, `bench/spectators.py`, the 1,000-connection storm test) hold a
    thousand spectators while one client alone cannot use up the process's file descriptors."""
    stall_limit_s: float = 5.0
    finished_kept: int = 20
    realtime: bool = True
    """Match processes ask for real-time scheduling of their tick loops (arena/match/realtime.py)."""


EVEN_MATCH_MARGIN = 0.15
"""A running match is "close" in the lobby while team 0's win probability is within this of 1/2."""


def _probability(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value <= 1 else None


@dataclass
class LiveMatch:
    """A match the server runs in its own process, with its stream."""

    id: str
    game: str
    scenario: str
    teams: list[str]
    max_ticks: int
    ticks_per_second: float
    channel: Channel
    process: MatchProcess | None = None
    tick: int = 0
    score: list[int] = field(default_factory=lambda: [0, 0])
    unit_teams: list[int] = field(default_factory=list)
    result: dict[str, Any] | None = None
    started_at: float = field(default_factory=time.monotonic)
    last_frame_at: float = field(default_factory=time.monotonic)
    finished_at: float | None = None
    lateness_ms: deque = field(default_factory=lambda: deque(maxlen=1000))
    realtime: bool = False
    """Whether the match process's tick loop got real-time scheduling (from its health messages)."""
    done: threading.Event = field(default_factory=threading.Event)
    seats: dict[int, str] = field(default_factory=dict)
    """Human seats: team index -> the token that commands it."""
    players: dict[int, int] = field(default_factory=dict)
    """Human seats: team index -> connections holding it now."""
    paused: bool = False
    win_prob: float | None = None
    """Team 0's win probability at the newest frame, or None (no model fits the match)."""

    def summary(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "game": self.game,
            "scenario": self.scenario,
            "teams": self.teams,
            "tick": self.tick,
            "max_ticks": self.max_ticks,
            "score": self.score,
            "ticks_per_second": self.ticks_per_second,
            "status": "finished" if self.result is not None else "running",
            "winner": self.result.get("winner") if self.result else None,
            "watch": f"/watch/{self.id}",
            "spectators": len(self.channel.spectators),
            "human_seats": sorted(self.seats),
            "paused": self.paused,
            "win_prob": self.win_prob,
            "close": self.win_prob is not None and self.result is None and abs(self.win_prob - 0.5) <= EVEN_MATCH_MARGIN,
        }

    def receive(self, message: dict[str, Any], text: str) -> None:
        """One message from the match process (on the event loop)."""
        kind = message["type"]
        if kind == "frame":
            frame = message["frame"]
            self.tick = frame["tick"]
            self.last_frame_at = time.monotonic()
            self.score = get_kit(self.game).score(frame["state"], self.unit_teams)
            self.win_prob = _probability(frame.get("win_prob"))
            self.channel.publish_frame(frame, text)
        elif kind == "header":
            self.unit_teams = message["header"]["unit_teams"]
            self.win_prob = _probability(message["header"]["initial"].get("win_prob"))
            self.channel.publish_header(message["header"])
        elif kind == "health":
            self.lateness_ms.extend(message["lateness_ms"])
            self.realtime = bool(message.get("realtime"))
        else:
            if kind == "result":
                self.result = message["result"]
                self.finished_at = time.monotonic()
                self.done.set()
            self.channel.publish_control(message)


class ArenaServer:
    """The live server: matches, their channels, and the HTTP and websocket routes."""

    def __init__(self, options: ServerOptions):
        self.options = options
        self.matches: dict[str, LiveMatch] = {}
        self.dropped_spectators = 0
        self.started_at = time.monotonic()
        self._next_id = 0
        self._lock = threading.Lock()
        self._connections: dict[str, int] = {}
        """Open TCP connections by address (see `_CountedConnection`)."""
        self._sockets: dict[Spectator, ServerConnection] = {}
        self._lobby_version = 0
        self._lobby_cache: tuple[float, int, dict[str, Any]] | None = None
        self.demo_id: str | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Any = None
        self._stopping = threading.Event()
        self._replay_entries: dict[tuple[str, float, int], dict[str, Any]] = {}
        self._events_cache: dict[tuple[str, float, int], list[dict[str, Any]]] = {}
        self._summary_cache: dict[tuple[str, float, int], dict[str, Any]] = {}
        self._damage: dict[tuple[str, int, int], str | None] = {}
        self.static_files = {p.name: p for p in STATIC.glob("*") if p.is_file()} if STATIC.is_dir() else {}
        self.port: int | None = None

    # -- matches -------------------------------------------------------------------------------
    def live_matches(self) -> list[LiveMatch]:
        """The matches kept, as a list: `start_match` (from any thread: the demo's, an operator's)
        and `lobby_message` (on a worker thread) run beside the event loop, and iterating the dict
        itself raised "dictionary changed size during iteration" there."""
        return list(self.matches.values())

    def start_match(self, game: str, scenario: str | None, teams: tuple[str, str], ticks_per_second: float,
                    seed: int | None = None, overrides: dict[str, Any] | None = None) -> LiveMatch:
        """Start a real-time match on its own thread; `ArenaError` for a bad game, scenario or team."""
        if not 0.1 <= ticks_per_second <= 200:
            raise ArenaError(f"ticks_per_second must lie in 0.1..200, got {ticks_per_second}")
        running = sum(1 for m in self.live_matches() if m.result is None)
        if running >= self.options.max_matches:
            raise ArenaError(f"the server already runs {running} matches (at most {self.options.max_matches})")
        setup = MatchSetup(game=game, teams=teams, scenario=scenario, seed=seed if seed is not None else secrets.randbelow(2**31),
                           overrides=overrides or {}, ticks_per_second=ticks_per_second)
        family, scenario_name, config = check_setup(setup)
        with self._lock:
            self._next_id += 1
            match_id = f"m{self._next_id}"
        live = LiveMatch(match_id, family, scenario_name, list(teams), config.max_ticks, ticks_per_second, Channel(match_id))
        loop = self._loop

        def deliver(message: dict[str, Any], text: str) -> None:
            if not loop.is_closed():
                loop.call_soon_threadsafe(self._deliver, live, message, text)

        replay_dir = str(self.options.replay_dir) if self.options.write_replays else None
        live.process = MatchProcess(setup, replay_dir, deliver, realtime=self.options.realtime)
        self.matches[match_id] = live
        live.process.start()
        self._touch_lobby()
        return live

    def _deliver(self, live: LiveMatch, message: dict[str, Any], text: str) -> None:
        live.receive(message, text)
        if message["type"] == "result":
            self._match_finished(live)

    def _match_finished(self, live: LiveMatch) -> None:
        finished = sorted((m for m in self.live_matches() if m.finished_at), key=lambda m: m.finished_at)
        for old in finished[: max(0, len(finished) - self.options.finished_kept)]:
            if not old.channel.spectators:
                self.matches.pop(old.id, None)
        self._touch_lobby()

    def _demo_loop(self) -> None:
        index = 0
        while not self._stopping.is_set():
            game, scenario, teams, rate = DEMO_MATCHES[index % len(DEMO_MATCHES)]
            index += 1
            try:
                live = self.start_match(game, scenario, teams, rate, seed=index)
            except ArenaError as exc:
                log.warning("demo match not started: %s", exc)
                self._stopping.wait(5)
                continue
            self.demo_id = live.id
            while not live.done.wait(0.5) and not self._stopping.is_set():
                pass
            self._stopping.wait(3)

    def _touch_lobby(self) -> None:
        self._lobby_version += 1

    # -- health --------------------------------------------------------------------------------
    def health(self) -> tuple[bool, dict[str, Any]]:
        running = [m for m in self.live_matches() if m.result is None]
        samples = sorted(x for m in running for x in m.lateness_ms)
        p99 = samples[min(len(samples) - 1, int(len(samples) * 0.99))] if samples else 0.0
        now = time.monotonic()
        # A match that has not sent a frame for 2 s (or two periods, for slow ones) has stalled;
        # the first 15 s of a match are spent starting its process and resetting its teams.
        stalled = [m.id for m in running if now - m.started_at > 15 and not m.paused
                   and now - m.last_frame_at > max(2.0, 2.0 / m.ticks_per_second)]
        body = {
            "ok": not stalled,
            "matches": len(running),
            "spectators": sum(len(m.channel.spectators) for m in self.live_matches()),
            "tick_lateness_ms_p99": round(p99, 3),
            "realtime_matches": sum(1 for m in running if m.realtime),
            "dropped_spectators": self.dropped_spectators,
            "stalled_matches": stalled,
            "uptime_s": round(now - self.started_at, 1),
        }
        return not stalled, body

    # -- HTTP ------------------------------------------------------------------------------------
    async def process_request(self, connection: "_CountedConnection", request: Request) -> Response | None:
        if not connection.admitted:
            return _text(http.HTTPStatus.TOO_MANY_REQUESTS, "too many connections from your address\n")
        try:
            parts = urllib.parse.urlsplit(request.path)
        except ValueError:  # e.g. "//[x": a netloc that is not a valid IPv6 address
            return _text(http.HTTPStatus.BAD_REQUEST, "malformed request path\n")
        path = parts.path
        if path.startswith("/ws/"):
            return None
        try:
            return await self._route(path, urllib.parse.parse_qs(parts.query))
        except Exception:
            log.exception("error serving %s", request.path[:200])
            return _text(http.HTTPStatus.INTERNAL_SERVER_ERROR, "internal error\n")

    async def _route(self, path: str, query: dict[str, list[str]]) -> Response:
        if path == "/":
            return self._static("index.html")
        if path.startswith("/watch/") or path.startswith("/play/"):
            match_id = path.split("/", 2)[2]
            if match_id != "demo" and match_id not in self.matches:
                return _text(http.HTTPStatus.NOT_FOUND, "no such match\n")
            return self._static("view.html")
        if path.startswith("/replay/"):
            if self.replay_path(urllib.parse.unquote(path[len("/replay/"):])) is None:
                return _text(http.HTTPStatus.NOT_FOUND, "no such replay\n")
            return self._static("view.html")
        if path.startswith("/static/"):
            return self._static(path[len("/static/"):])
        if path == "/healthz":
            ok, body = self.health()
            return _json(body, http.HTTPStatus.OK if ok else http.HTTPStatus.SERVICE_UNAVAILABLE)
        if path == "/api/matches":
            return _json({"matches": [m.summary() for m in self.live_matches()]})
        if path == "/api/tournaments":
            from arena.tournament import list_tournaments

            return _json({"tournaments": await asyncio.to_thread(list_tournaments, self.options.tournament_dir)})
        if path == "/api/replays":
            return _json({"replays": await asyncio.to_thread(self.list_replays)})
        if path.startswith("/api/replays/"):
            return await self._replay_api(path[len("/api/replays/"):], query)
        if path.startswith("/replays/"):
            replay = self.replay_path(urllib.parse.unquote(path[len("/replays/"):]))
            if replay is None:
                return _text(http.HTTPStatus.NOT_FOUND, "no such replay\n")
            damage = await asyncio.to_thread(self.replay_damage, replay)
            if damage:
                return _text(http.HTTPStatus.UNPROCESSABLE_ENTITY, damage + "\n")
            data = await asyncio.to_thread(replay.read_bytes)
            return _response(http.HTTPStatus.OK, data, "application/octet-stream")
        return _text(http.HTTPStatus.NOT_FOUND, "not found\n")

    def _static(self, name: str) -> Response:
        path = self.static_files.get(name)
        if path is None:
            return _text(http.HTTPStatus.NOT_FOUND, "not found\n")
        kind = mimetypes.guess_type(name)[0] or "application/octet-stream"
        if name.endswith(".js"):
            kind = "text/javascript"
        return _response(http.HTTPStatus.OK, path.read_bytes(), f"{kind}; charset=utf-8")

    def replay_path(self, name: str) -> Path | None:
        """The replay file of that name inside the replay folder, or None (never outside it).

        Links are refused: a symlink, and a hard link (a file with more than one name), which
        could be a name in the folder for a file anywhere else on the same file system."""
        if not REPLAY_NAME.fullmatch(name):
            return None
        folder = self.options.replay_dir.resolve()
        candidate = folder / name
        try:
            info = candidate.lstat()
        except (OSError, ValueError):
            return None
        if not S_ISREG(info.st_mode) or info.st_nlink != 1 or candidate.resolve().parent != folder:
            return None
        return candidate

    async def _replay_api(self, rest: str, query: dict[str, list[str]]) -> Response:
        name, _, what = urllib.parse.unquote(rest).partition("/")
        path = self.replay_path(name)
        if path is None:
            return _json({"error": "no such replay"}, http.HTTPStatus.NOT_FOUND)
        damage = await asyncio.to_thread(self.replay_damage, path)
        if damage:
            return _json({"error": damage}, http.HTTPStatus.UNPROCESSABLE_ENTITY)
        try:
            if what == "":
                return _json(await asyncio.to_thread(self._replay_meta, path))
            if what == "frames":
                start = _int_arg(query, "from", 0)
                end = _int_arg(query, "to", start + 999)
                if end < start or end - start >= 1000:
                    return _json({"error": "ask for 1 to 1000 ticks: from <= to < from + 1000"}, http.HTTPStatus.BAD_REQUEST)
                return _json({"frames": await asyncio.to_thread(self._replay_frames, path, start, end)})
            if what == "events":
                return _json({"events": await asyncio.to_thread(self._replay_events, path)})
            if what == "summary":
                return _json(await asyncio.to_thread(self._replay_summary, path))
        except ValueError as exc:
            return _json({"error": str(exc)}, http.HTTPStatus.BAD_REQUEST)
        except ArenaError as exc:
            return _json({"error": str(exc)}, http.HTTPStatus.UNPROCESSABLE_ENTITY)
        return _json({"error": "unknown replay route"}, http.HTTPStatus.NOT_FOUND)

    def replay_damage(self, path: Path) -> str | None:
        """Why a replay file must not be served (it fails a CRC check, or is no replay), or None.

        Every CRC of the file is checked once per version of it (name, mtime, size)."""
        import replays

        try:
            stat = path.stat()
        except OSError as exc:
            return f"{path.name}: cannot read: {exc.strerror or exc}"
        key = (path.name, stat.st_mtime_ns, stat.st_size)
        if key not in self._damage:
            try:
                replays.check(path)
                self._damage[key] = None
            except ArenaError as exc:
                self._damage[key] = str(exc)
        return self._damage[key]

    def _replay_meta(self, path: Path) -> dict[str, Any]:
        import replays

        with replays.open(path) as replay:
            first = replay.header.get("initial", {}).get("state", {}).get("tick", 0)
            return {"header": replay.header, "kit": client_model(replay.header), "result": replay.result,
                    "ticks": replay.ticks, "first_tick": first}

    def _replay_frames(self, path: Path, start: int, end: int) -> list[dict[str, Any]]:
        import replays

        with replays.open(path) as replay:
            return list(replay.frames(start_tick=start, end_tick=end))

    def _replay_events(self, path: Path) -> list[dict[str, Any]]:
        import replays

        stat = path.stat()
        key = (path.name, stat.st_mtime, stat.st_size)
        events = self._events_cache.pop(key, None)
        if events is None:
            wanted = {"death", "goal", "shot", "interception", "tackle", "forfeit", "team_fault", "game_over"}
            with replays.open(path) as replay:
                events = [{"tick": f["tick"], **e} for f in replay.frames() for e in f["events"] if e["type"] in wanted]
        self._events_cache[key] = events  # the newest last: the oldest goes first
        while len(self._events_cache) > EVENTS_CACHED:
            self._events_cache.pop(next(iter(self._events_cache)), None)
        return events

    def _replay_summary(self, path: Path) -> dict[str, Any]:
        """A replay's summary (`Replay.summary`) and its timeline: per tick, team 0's win
        probability (null where the frames have none) and the score or units alive."""
        import replays

        stat = path.stat()
        key = (path.name, stat.st_mtime, stat.st_size)
        entry = self._summary_cache.pop(key, None)
        if entry is None:
            with replays.open(path) as replay:
                summary = replay.summary()
                unit_teams = list(replay.header.get("unit_teams") or [])
                initial = replay.header["initial"]
                try:
                    score_of = get_kit(replay.header["game"]).score
                    ticks = [replay.first_tick]
                    win_prob = [_probability(initial.get("win_prob"))]
                    score = [score_of(initial["state"], unit_teams)]
                    for frame in replay.frames():
                        ticks.append(int(frame["tick"]))
                        win_prob.append(_probability(frame.get("win_prob")))
                        score.append(score_of(frame["state"], unit_teams))
                except (KeyError, TypeError, ValueError) as exc:
                    raise replays.ReplayError(f"{path.name}: tick {ticks[-1]}: a frame the timeline cannot read: "
                                              f"{type(exc).__name__}: {exc}") from None
            entry = {"summary": summary, "timeline": {"ticks": ticks, "win_prob": win_prob, "score": score}}
        self._summary_cache[key] = entry
        while len(self._summary_cache) > EVENTS_CACHED:
            self._summary_cache.pop(next(iter(self._summary_cache)), None)
        return entry

    def list_replays(self) -> list[dict[str, Any]]:
        """Finished replays in the replay folder that `replay_path` serves (no symlinks), newest
        first (headers are cached by mtime)."""
        import replays

        folder = self.options.replay_dir
        entries = []
        for path in folder.glob("*.mcap") if folder.is_dir() else []:
            if self.replay_path(path.name) is None:
                continue
            try:
                stat = path.stat()
            except OSError:
                continue
            key = (path.name, stat.st_mtime, stat.st_size)
            entry = self._replay_entries.get(key)
            if entry is None:
                try:
                    with replays.open(path) as replay:
                        header, result, ticks = replay.header, replay.result or {}, replay.ticks
                    entry = {"file": path.name, "size": stat.st_size, "mtime": stat.st_mtime, "game": header.get("game"),
                             "scenario": header.get("scenario"), "teams": header.get("teams"),
                             "winner": result.get("winner"), "score": result.get("score"), "ticks": ticks}
                except ArenaError as exc:
                    entry = {"file": path.name, "size": stat.st_size, "mtime": stat.st_mtime, "error": str(exc)}
                self._replay_entries[key] = entry
            entries.append(entry)
        return sorted(entries, key=lambda e: e["mtime"], reverse=True)

    # -- websockets ------------------------------------------------------------------------------
    def _admit(self, connection: "_CountedConnection") -> None:
        """Count a new TCP connection; refuse it over the address's cap, drop it over twice that."""
        cap = self.options.max_connections_per_address
        already = self._connections.get(connection.address, 0)
        self._connections[connection.address] = already + 1
        connection.admitted = already < cap
        if already >= 2 * cap:
            connection.transport.abort()

    def _release(self, connection: "_CountedConnection") -> None:
        left = self._connections[connection.address] - 1
        if left:
            self._connections[connection.address] = left
        else:
            del self._connections[connection.address]

    async def handler(self, connection: ServerConnection) -> None:
        try:
            path = urllib.parse.urlsplit(connection.request.path).path
            if path == "/ws/lobby":
                await self._lobby(connection)
            elif path.startswith("/ws/watch/"):
                await self._watch(connection, path[len("/ws/watch/"):])
            elif path.startswith("/ws/play/"):
                query = urllib.parse.parse_qs(urllib.parse.urlsplit(connection.request.path).query)
                await self._play(connection, path[len("/ws/play/"):], (query.get("token") or [""])[0])
            else:
                await connection.close(CLOSE_NOT_FOUND, "unknown endpoint")
        except ConnectionClosed:
            pass

    async def _messages(self, connection: ServerConnection, max_bytes: int, limit: int = SPECTATOR_MESSAGES):
        """Incoming text messages, parsed; bad ones get an error reply or close the connection.
        More than `limit` messages in 20 s is a flood (lila: 50 for watchers)."""
        guard = FloodGuard(limit=limit)
        async for message in connection:
            if not guard.allow(time.monotonic()):
                log.info("closing a flooding client %s", _address(connection))
                await connection.close(CLOSE_POLICY, "too many messages")
                return
            if isinstance(message, bytes):
                await connection.close(CLOSE_UNSUPPORTED, "binary frames are not accepted")
                return
            if len(message.encode()) > max_bytes:
                await connection.close(CLOSE_TOO_BIG, f"messages are limited to {max_bytes} bytes")
                return
            try:
                data = json.loads(message)
            except (ValueError, RecursionError):
                data = None
            if not isinstance(data, dict) or not isinstance(data.get("type"), str):
                log.info("malformed message from %s", _address(connection))
                await connection.send(encode({"type": "error", "message": "messages are JSON objects with a \"type\""}))
                continue
            if _nested_deeper(data, MAX_MESSAGE_DEPTH):
                await connection.send(encode({"type": "error", "message": f"messages are nested at most {MAX_MESSAGE_DEPTH} deep"}))
                continue
            yield data

    async def _lobby(self, connection: ServerConnection) -> None:
        sender = asyncio.create_task(self._lobby_pushes(connection))
        try:
            async for message in self._messages(connection, SPECTATOR_MAX_BYTES):
                if message["type"] == "start_match":
                    await connection.send(encode(self._start_from_lobby(message)))
                elif message["type"] == "play":
                    await connection.send(encode(self._play_from_lobby(message)))
                elif message["type"] != "ping":
                    await connection.send(encode({"type": "error", "message": f"unknown message type {message['type'][:40]!r}"}))
        finally:
            sender.cancel()

    def _start_from_lobby(self, message: dict[str, Any]) -> dict[str, Any]:
        teams = message.get("teams")
        rate = message.get("ticks_per_second", 10)
        if not (isinstance(teams, list) and len(teams) == 2 and all(isinstance(t, str) and len(t) < 200 for t in teams)):
            return {"type": "error", "message": "teams must be a list of two team specs"}
        problem = next(filter(None, (client_team_problem(t) for t in teams)), None)
        if problem:
            return {"type": "error", "message": problem}
        if not isinstance(message.get("game"), str) or not isinstance(rate, (int, float)) or isinstance(rate, bool):
            return {"type": "error", "message": "game must be a name and ticks_per_second a number"}
        scenario = message.get("scenario")
        if not _is_scenario_name(scenario):
            return {"type": "error", "message": "scenario must be the name of a scenario"}
        max_ticks = message.get("max_ticks")
        if max_ticks is not None and not (isinstance(max_ticks, int) and not isinstance(max_ticks, bool)
                                          and 1 <= max_ticks <= 1_000_000):
            return {"type": "error", "message": "max_ticks must be an integer from 1 to 1000000"}
        overrides = {"max_ticks": max_ticks} if max_ticks else None
        try:
            live = self.start_match(message["game"], scenario, (teams[0], teams[1]), float(rate), overrides=overrides)
        except ArenaError as exc:
            return {"type": "error", "message": str(exc)}
        return {"type": "match_started", "id": live.id, "watch": f"/watch/{live.id}"}

    def start_human_match(self, game: str, scenario: str | None, opponent: str, *, side: int = 0,
                          ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
                          seed: int | None = None, overrides: dict[str, Any] | None = None) -> tuple[LiveMatch, int, str]:
        """A real-time match with a human seat; returns the match, the seat and its token."""
        from ai.registry import make_team
        from arena.games import get_game

        family = get_game(game).name
        if side not in (0, 1):
            raise ArenaError("side must be 0 or 1")
        if not re.fullmatch(r"[A-Za-z0-9_-]{1,32}", name):
            raise ArenaError("a player name is 1 to 32 letters, digits, '-' or '_'")
        make_team(assist, family).close()  # else a bad assist would only fail in the match process
        rate = ticks_per_second or get_kit(family).ticks_per_second
        human = f"human(name={name}, assist={_quote(assist)})"
        teams = (human, opponent) if side == 0 else (opponent, human)
        live = self.start_match(game, scenario, teams, rate, seed=seed, overrides=overrides)
        token = secrets.token_urlsafe(24)
        live.seats[side] = token
        return live, side, token

    def _play_from_lobby(self, message: dict[str, Any]) -> dict[str, Any]:
        fields = {k: message.get(k) for k in ("game", "scenario", "opponent", "assist", "name")}
        if not all(isinstance(v, str) and len(v) < 200 for k, v in fields.items() if k in ("game", "opponent")):
            return {"type": "error", "message": "play needs a game and an opponent team spec"}
        if any(v is not None and not (isinstance(v, str) and len(v) < 200) for v in fields.values()):
            return {"type": "error", "message": "scenario, assist and name must be strings"}
        problem = client_team_problem(fields["opponent"]) or client_team_problem(fields["assist"] or "scripted")
        if problem:
            return {"type": "error", "message": problem}
        if not _is_scenario_name(fields["scenario"]):
            return {"type": "error", "message": "scenario must be the name of a scenario"}
        side = message.get("side", 0)
        rate = message.get("ticks_per_second")
        if rate is not None and (not isinstance(rate, (int, float)) or isinstance(rate, bool)):
            return {"type": "error", "message": "ticks_per_second must be a number"}
        try:
            live, seat, token = self.start_human_match(
                fields["game"], fields["scenario"], fields["opponent"], side=side if isinstance(side, int) else -1,
                ticks_per_second=float(rate) if rate is not None else None, assist=fields["assist"] or "scripted",
                name=fields["name"] or "human")
        except ArenaError as exc:
            return {"type": "error", "message": str(exc)}
        return {"type": "seat", "id": live.id, "seat": seat, "token": token,
                "play": f"/play/{live.id}?token={token}", "watch": f"/watch/{live.id}"}

    async def _play(self, connection: ServerConnection, match_id: str, token: str) -> None:
        """A human player: the spectator stream plus commands for its seat."""
        from ai.human import validate_command

        live = self.matches.get(match_id) if MATCH_ID.fullmatch(match_id) else None
        seat = next((s for s, t in live.seats.items() if secrets.compare_digest(t.encode(), token.encode())), None) \
            if live else None
        if live is None or seat is None or live.result is not None:
            log.info("refused a player for %s: %s", match_id[:40], "no such match" if live is None else "bad token or over")
            await connection.send(encode({"type": "error", "message": "no such seat: the match is over, or the token is wrong"}))
            await connection.close(CLOSE_NO_SEAT, "no such seat")
            return
        await connection.send(encode({"type": "seat", "seat": seat, "game": live.game}))
        spectator, pump = self._subscribe(connection, live)
        live.players[seat] = live.players.get(seat, 0) + 1
        live.process.send({"type": "command", "seat": seat, "command": {"type": "presence", "connected": True}})
        try:
            async for message in self._messages(connection, PLAYER_MAX_BYTES, limit=PLAYER_MESSAGES):
                kind = message["type"]
                if kind == "ping":
                    continue
                if kind == "pause":
                    if len(live.seats) > 1:
                        await connection.send(encode({"type": "error", "message": "no pausing while another human plays"}))
                        continue
                    live.paused = bool(message.get("paused"))
                    live.process.send({"type": "pause", "paused": live.paused})
                    live.channel.publish_control({"type": "paused", "paused": live.paused})
                    continue
                problem = validate_command(live.game, message)
                if problem:
                    await connection.send(encode({"type": "error", "message": problem}))
                    continue
                live.process.send({"type": "command", "seat": seat, "command": message})
        finally:
            pump.cancel()
            live.channel.unsubscribe(spectator)
            self._sockets.pop(spectator, None)
            live.players[seat] -= 1
            if not live.players[seat] and live.process is not None:
                live.process.send({"type": "command", "seat": seat, "command": {"type": "presence", "connected": False}})

    def lobby_message(self) -> dict[str, Any]:
        from ai.registry import list_teams
        from arena.games import list_games

        games = {}
        for game in list_games():
            from ai.learners.teams import shipped_specs

            teams = sorted({e.name for e in list_teams(game.name) if e.name not in ("process", "human")})
            teams += shipped_specs(game.name)
            from ai.sandbox.team import installed_bots

            teams += installed_bots()  # the sandboxed bot folders of the bots directory, as bot:NAME
            kit = get_kit(game.name)
            games.setdefault(game.name, {"scenarios": list(game.scenarios()), "teams": teams, "controls": kit.controls,
                                         "ticks_per_second": kit.ticks_per_second, "score_label": kit.score_label})
        from arena.tournament import list_tournaments

        return {"type": "lobby", "matches": [m.summary() for m in self.live_matches()],
                "replays": self.list_replays()[:50], "games": games,
                "tournaments": list_tournaments(self.options.tournament_dir)[:20]}

    async def _lobby_text(self) -> str:
        """The lobby message, rebuilt at most every half second whoever asks."""
        now = time.monotonic()
        cached = self._lobby_cache
        if cached is None or now - cached[0] > 0.5 or cached[1] != self._lobby_version:
            cached = self._lobby_cache = (now, self._lobby_version, encode(await asyncio.to_thread(self.lobby_message)))
        return cached[2]

    async def _lobby_pushes(self, connection: ServerConnection) -> None:
        """Push the lobby on connect, then each second while it changes or matches run."""
        seen = -1
        while True:
            if seen != self._lobby_version or any(m.result is None for m in self.live_matches()):
                seen = self._lobby_version
                await connection.send(await self._lobby_text())
            await asyncio.sleep(1.0)

    async def _watch(self, connection: ServerConnection, match_id: str) -> None:
        if match_id == "demo" and self.demo_id:
            match_id = self.demo_id
        live = self.matches.get(match_id) if MATCH_ID.fullmatch(match_id) else None
        if live is None:
            await connection.send(encode({"type": "error", "message": f"no live match {match_id[:40]!r}"}))
            await connection.close(CLOSE_NOT_FOUND, "unknown match")
            return
        spectator, pump = self._subscribe(connection, live)
        try:
            async for message in self._messages(connection, SPECTATOR_MAX_BYTES):
                if message["type"] != "ping":
                    await connection.send(encode({"type": "error", "message": "spectators cannot send commands to a "
                                                  f"match (got {message['type'][:40]!r})"}))
        finally:
            pump.cancel()
            live.channel.unsubscribe(spectator)
            self._sockets.pop(spectator, None)

    def _subscribe(self, connection: ServerConnection, live: LiveMatch) -> tuple[Spectator, asyncio.Task]:
        """A new spectator of `live` on this connection, and the task that feeds it."""
        wake = asyncio.Event()
        spectator = live.channel.subscribe(wake.set)
        if live.paused:
            spectator.offer_control(encode({"type": "paused", "paused": True}))
        self._sockets[spectator] = connection
        return spectator, asyncio.create_task(self._pump(connection, spectator, wake))

    async def _pump(self, connection: ServerConnection, spectator: Spectator, wake: asyncio.Event) -> None:
        while True:
            text = spectator.take()
            if text is None:
                wake.clear()
                await wake.wait()
                continue
            spectator.sending_since = time.monotonic()
            await connection.send(text)
            spectator.sending_since = None

    async def _watchdog(self) -> None:
        """Drop spectators whose sends stay blocked: a client that stopped reading."""
        while True:
            await asyncio.sleep(0.5)
            now = time.monotonic()
            for live in self.live_matches():
                for spectator in live.channel.stalled(now, self.options.stall_limit_s):
                    connection = self._sockets.pop(spectator, None)
                    live.channel.unsubscribe(spectator)
                    self.dropped_spectators += 1
                    log.info("dropped a stalled spectator of %s", live.id)
                    if connection is not None and connection.transport is not None:
                        connection.transport.abort()

    # -- running ---------------------------------------------------------------------------------
    async def serve(self, ready: threading.Event | None = None) -> None:
        """Serve until `stop()`; sets `ready` (and `port`) once listening."""
        import replays

        self._loop = asyncio.get_running_loop()
        # Match threads wake on schedule; a short GIL switch interval lets them take the GIL
        # from the fan-out promptly (the default 5 ms would show up as tick lateness).
        sys.setswitchinterval(0.0005)
        self._stop_future = self._loop.create_future()
        self.options.replay_dir.mkdir(parents=True, exist_ok=True)
        for line in replays.salvage_dir(self.options.replay_dir):
            log.info("salvaged: %s", line)
        watchdog = asyncio.create_task(self._watchdog())
        # No permessage-deflate: it compresses every frame again for each connection, and its
        # zlib buffers, freed as spectators come and go, stay in the heap, so the server's RSS
        # grows with every connection it has ever had (bench/README.md, "Soak").
        async with serve(self.handler, self.options.host, self.options.port, process_request=self.process_request,
                         max_size=PLAYER_MAX_BYTES, write_limit=65536, ping_interval=20, ping_timeout=20,
                         close_timeout=CLOSING_TIMEOUT_S, server_header="arena", compression=None,
                         create_connection=functools.partial(_CountedConnection, self)) as server:
            self._server = server
            self.port = server.sockets[0].getsockname()[1]
            if self.options.demo:
                threading.Thread(target=self._demo_loop, name="demo", daemon=True).start()
            if ready is not None:
                ready.set()
            await self._stop_future
        watchdog.cancel()
        running = [m for m in self.live_matches() if m.result is None and m.process is not None]
        for live in running:
            live.process.stop("server shutdown")
        for live in running:
            await asyncio.to_thread(live.process.join, 10)

    def stop(self) -> None:
        """Stop serving (thread-safe): running matches end with reason 'server shutdown'."""
        self._stopping.set()
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(lambda: self._stop_future.done() or self._stop_future.set_result(None))


class _CountedConnection(ServerConnection):
    """A connection counted against its address's cap from the TCP accept to the close, so that
    connections still in their handshake (or never sending one) count too."""

    def __init__(self, arena: ArenaServer, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.arena = arena
        self.address = "?"
        self.admitted = False

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        super().connection_made(transport)
        peer = transport.get_extra_info("peername")
        self.address = str(peer[0]) if isinstance(peer, tuple) and peer else "?"
        self.arena._admit(self)

    def connection_lost(self, exc: Exception | None) -> None:
        super().connection_lost(exc)
        self.arena._release(self)


def start_in_thread(options: ServerOptions) -> ArenaServer:
    """Run a server on a background thread (for tests and benchmarks); returns once it listens."""
    server = ArenaServer(options)
    ready = threading.Event()
    thread = threading.Thread(target=lambda: asyncio.run(server.serve(ready)), name="arena-serve", daemon=True)
    thread.start()
    if not ready.wait(10):
        raise RuntimeError("the server did not start within 10 s")
    server.thread = thread  # type: ignore[attr-defined]
    return server


def client_team_problem(spec: str) -> str | None:
    """Why a team spec sent by a client may not run here, or None.  Clients pick among the teams
    the lobby lists: no `process` or `human`, no files (`path`, `cmd`); a `name` argument is a
    plain word (a learner looks it up among its shipped teams); any other argument is a number."""
    from ai.spec import parse_spec

    try:
        parsed = parse_spec(spec)
    except ArenaError as exc:
        return str(exc)
    if parsed.name in CLIENT_TEAM_EXCLUDED:
        return f"team {parsed.name!r} cannot be started by a client (the lobby lists the teams that can)"
    for key, value in parsed.args:
        if key == "name" and isinstance(value, str) and re.fullmatch(r"[A-Za-z0-9_]{1,60}", value):
            continue
        if isinstance(value, (int, float)):
            continue
        return f"team argument {key}={value!r} cannot be given by a client (numbers only, and a shipped team's name)"
    return None


def _is_scenario_name(scenario: Any) -> bool:
    """None (the default) or a name: clients do not name scenario files on the server's disk."""
    return scenario is None or (isinstance(scenario, str) and not scenario.endswith(".toml"))


def _nested_deeper(value: Any, limit: int) -> bool:
    """Whether objects and lists in `value` nest deeper than `limit` (without recursion)."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if depth > limit:
            return True
        children = item.values() if isinstance(item, dict) else item
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


def _quote(spec: str) -> str:
    """A team spec as one quoted argument of another spec."""
    return '"' + spec.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _address(connection: ServerConnection) -> str:
    try:
        return str(connection.remote_address[0])
    except (TypeError, IndexError):
        return "?"


def _int_arg(query: dict[str, list[str]], key: str, default: int) -> int:
    values = query.get(key)
    if not values:
        return default
    if not re.fullmatch(r"-?\d{1,9}", values[0]):
        raise ValueError(f"{key} must be an integer")
    return int(values[0])


def _response(status: http.HTTPStatus, body: bytes, content_type: str) -> Response:
    headers = Headers([
        ("Date", formatdate(usegmt=True)),
        ("Connection", "close"),
        ("Content-Length", str(len(body))),
        ("Content-Type", content_type),
        ("Cache-Control", "no-cache"),
        ("X-Content-Type-Options", "nosniff"),
    ])
    return Response(status.value, status.phrase, headers, body)


def _text(status: http.HTTPStatus, text: str) -> Response:
    return _response(status, text.encode(), "text/plain; charset=utf-8")


def _json(body: Any, status: http.HTTPStatus = http.HTTPStatus.OK) -> Response:
    return _response(status, json.dumps(body).encode(), "application/json")
