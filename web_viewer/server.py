"""`arena serve`: one process serving the pages, replay files, the API and the websockets.

This module is the asyncio shell around sans-I/O parts: `web_viewer.catalogue` (the replay
folder), `web_viewer.lobby` (the live matches and seats, lobby messages in, decisions out),
`web_viewer.session` (one client: text and time in, replies, closes and commands out) and
`web_viewer.hub` (the fan-out).  The shell accepts connections, reads them, calls the parts and
performs what they return.  Matches run in processes of their own (`web_viewer.live`: the tick
loop never waits for a socket); their frames go through the hub to the spectators' outboxes,
which one task per connection drains.  A spectator whose send stays blocked past
`stall_limit_s` is dropped.  Routes and messages are documented in docs/live-protocol.md.
"""

from __future__ import annotations

import asyncio
import functools
import http
import json
import logging
import mimetypes
import re
import sys
import threading
import time
import urllib.parse
from collections.abc import Iterable
from dataclasses import dataclass
from email.utils import formatdate
from pathlib import Path
from typing import Any

from websockets.asyncio.server import ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response

from arena.games import get_game, get_kit
from arena.games.base import ArenaError
from arena.match import MatchSetup
from web_viewer.catalogue import ReplayCatalogue
from web_viewer.hub import Spectator, encode
from web_viewer.live import MatchProcess, check_setup
from web_viewer.lobby import CLIENT_TEAM_EXCLUDED, LiveMatch, Lobby, MatchRequest
from web_viewer.lobby import client_team_problem as client_team_problem  # the server's API since before the split
from web_viewer.session import (CLOSE_NOT_FOUND, PLAYER_MAX_BYTES, Action, Close, LobbySession, PlaySession, Reply,
                                Session, Start, ToMatch, WatchSession, refuse_seat, refuse_watch)

log = logging.getLogger("arena.serve")

STATIC = Path(__file__).parent / "static"
CLOSING_TIMEOUT_S = 2.0
"""How long a closing connection waits for the client's side of the close before dropping it (the
websocket layer's default, 10 s, kept connections of vanished clients open that long: once it
stops reading a client's frames it does not see the client's TCP close)."""
LOBBY_REBUILD_S = 0.5
"""The lobby message is rebuilt at most this often, however many clients ask."""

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


class ArenaServer:
    """The live server: the parts (catalogue, lobby, sessions, hub) and the HTTP and websocket
    routes that drive them."""

    def __init__(self, options: ServerOptions):
        self.options = options
        self.lobby = Lobby(options.max_matches, options.finished_kept)
        self.matches: dict[str, LiveMatch] = self.lobby.matches
        """The lobby's matches by id (the same dict)."""
        self.catalogue = ReplayCatalogue(options.replay_dir)
        self.dropped_spectators = 0
        self.started_at = time.monotonic()
        self._connections: dict[str, int] = {}
        """Open TCP connections by address (see `_CountedConnection`)."""
        self._sockets: dict[Spectator, ServerConnection] = {}
        self._lobby_cache: tuple[float, int, str] | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Any = None
        self._stopping = threading.Event()
        self.static_files = {p.name: p for p in STATIC.glob("*") if p.is_file()} if STATIC.is_dir() else {}
        self.port: int | None = None

    # -- matches -------------------------------------------------------------------------------
    def live_matches(self) -> list[LiveMatch]:
        """The matches kept, as a list (safe beside threads that start matches)."""
        return self.lobby.live_matches()

    def start_match(self, game: str, scenario: str | None, teams: tuple[str, str], ticks_per_second: float,
                    seed: int | None = None, overrides: dict[str, Any] | None = None) -> LiveMatch:
        """Start a real-time match in its own process (from any thread); `ArenaError` for a bad
        game, scenario, team or rate, or when the server runs as many matches as it may."""
        return self.launch(self.lobby.match_request(game, scenario, teams, ticks_per_second, seed, overrides))

    def start_human_match(self, game: str, scenario: str | None, opponent: str, *, side: int = 0,
                          ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
                          seed: int | None = None, overrides: dict[str, Any] | None = None) -> tuple[LiveMatch, int, str]:
        """A real-time match with a human seat; returns the match, the seat and its token."""
        request = self.lobby.human_request(game, scenario, opponent, side=side, ticks_per_second=ticks_per_second,
                                           assist=assist, name=name, seed=seed, overrides=overrides)
        live = self.launch(request)
        assert request.human_side is not None
        return live, request.human_side, live.seats[request.human_side]

    def launch(self, request: MatchRequest) -> LiveMatch:
        """Perform a lobby's `MatchRequest`: make its teams once (a bad one is an `ArenaError`
        here, not a crashed process), take the match's place in the lobby, start its process."""
        from ai.registry import make_team

        if request.assist is not None:
            make_team(request.assist, get_game(request.game).name).close()
        self.lobby.check_room()
        setup = MatchSetup(game=request.game, teams=request.teams, scenario=request.scenario, seed=request.seed,
                           overrides=request.overrides, ticks_per_second=request.ticks_per_second)
        family, scenario_name, config = check_setup(setup)
        live = self.lobby.admit(request, family, scenario_name, config.max_ticks)
        loop = self._loop

        def deliver(message: dict[str, Any], text: str) -> None:
            if loop is not None and not loop.is_closed():
                loop.call_soon_threadsafe(self._deliver, live, message, text)

        replay_dir = str(self.options.replay_dir) if self.options.write_replays else None
        try:
            live.process = process = MatchProcess(setup, replay_dir, deliver, realtime=self.options.realtime)
            process.start()
        except BaseException:
            self.lobby.withdraw(live)  # else it would count as a running match that never sends a frame
            raise
        return live

    def _deliver(self, live: LiveMatch, message: dict[str, Any], text: str) -> None:
        live.receive(message, text, time.monotonic())
        if message["type"] == "result":
            self._match_finished(live)

    def _match_finished(self, live: LiveMatch) -> None:
        self.lobby.finished(live)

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
            self.lobby.demo_id = live.id
            while not live.done.wait(0.5) and not self._stopping.is_set():
                pass
            self._stopping.wait(3)

    # -- health --------------------------------------------------------------------------------
    def health(self) -> tuple[bool, dict[str, Any]]:
        """Whether every running match sends frames, and the `/healthz` body."""
        return self.lobby.health(time.monotonic(), self.started_at, self.dropped_spectators)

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
            if not self.lobby.has_page(path.split("/", 2)[2]):
                return _text(http.HTTPStatus.NOT_FOUND, "no such match\n")
            return self._static("view.html")
        if path.startswith("/replay/"):
            if self.catalogue.path(urllib.parse.unquote(path[len("/replay/"):])) is None:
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
            return _json({"replays": await asyncio.to_thread(self.catalogue.listing)})
        if path.startswith("/api/replays/"):
            return await self._replay_api(path[len("/api/replays/"):], query)
        if path.startswith("/replays/"):
            replay = self.catalogue.path(urllib.parse.unquote(path[len("/replays/"):]))
            if replay is None:
                return _text(http.HTTPStatus.NOT_FOUND, "no such replay\n")
            damage = await asyncio.to_thread(self.catalogue.damage, replay)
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

    async def _replay_api(self, rest: str, query: dict[str, list[str]]) -> Response:
        name, _, what = urllib.parse.unquote(rest).partition("/")
        path = self.catalogue.path(name)
        if path is None:
            return _json({"error": "no such replay"}, http.HTTPStatus.NOT_FOUND)
        damage = await asyncio.to_thread(self.catalogue.damage, path)
        if damage:
            return _json({"error": damage}, http.HTTPStatus.UNPROCESSABLE_ENTITY)
        try:
            if what == "":
                return _json(await asyncio.to_thread(self.catalogue.meta, path))
            if what == "frames":
                start = _int_arg(query, "from", 0)
                end = _int_arg(query, "to", start + 999)
                if end < start or end - start >= 1000:
                    return _json({"error": "ask for 1 to 1000 ticks: from <= to < from + 1000"}, http.HTTPStatus.BAD_REQUEST)
                return _json({"frames": await asyncio.to_thread(self.catalogue.frames, path, start, end)})
            if what == "events":
                return _json({"events": await asyncio.to_thread(self.catalogue.events, path)})
            if what == "summary":
                return _json(await asyncio.to_thread(self.catalogue.summary, path))
        except ValueError as exc:
            return _json({"error": str(exc)}, http.HTTPStatus.BAD_REQUEST)
        except ArenaError as exc:
            return _json({"error": str(exc)}, http.HTTPStatus.UNPROCESSABLE_ENTITY)
        return _json({"error": "unknown replay route"}, http.HTTPStatus.NOT_FOUND)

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

    async def _converse(self, connection: ServerConnection, session: Session, live: LiveMatch | None = None) -> None:
        """Feed the client's messages to `session` and perform its actions until it closes."""
        async for data in connection:
            await self._perform(connection, session.receive(data, time.monotonic()), live)
            if session.closed:
                return

    async def _perform(self, connection: ServerConnection, actions: Iterable[Action], live: LiveMatch | None) -> None:
        """Do what a session asked for, in order."""
        for action in actions:
            if isinstance(action, Reply):
                await connection.send(action.text)
            elif isinstance(action, Close):
                await connection.close(action.code, action.reason)
            elif isinstance(action, ToMatch):
                _to_match(live, action)
            elif isinstance(action, Start):
                await connection.send(encode(self._start_requested(action.request)))

    def _start_requested(self, request: MatchRequest) -> dict[str, Any]:
        """The answer to a lobby client's request, once the match started or failed to."""
        try:
            live = self.launch(request)
        except ArenaError as exc:
            return {"type": "error", "message": str(exc)}
        return self.lobby.started_message(live, request)

    async def _lobby(self, connection: ServerConnection) -> None:
        sender = asyncio.create_task(self._lobby_pushes(connection))
        try:
            await self._converse(connection, LobbySession(self.lobby, _address(connection)))
        finally:
            sender.cancel()

    def lobby_message(self) -> dict[str, Any]:
        """The lobby: matches, replays, tournaments, and per game its scenarios, the teams a client
        may start and its kit's controls (reads the registries and folders: call off the loop)."""
        from ai.learners.teams import shipped_specs
        from ai.registry import list_teams
        from ai.sandbox.team import installed_bots
        from arena.games import list_games
        from arena.tournament import list_tournaments

        games: dict[str, Any] = {}
        for game in list_games():
            teams = sorted({e.name for e in list_teams(game.name) if e.name not in CLIENT_TEAM_EXCLUDED})
            teams += shipped_specs(game.name)
            teams += installed_bots()  # the sandboxed bot folders of the bots directory, as bot:NAME
            kit = get_kit(game.name)
            games.setdefault(game.name, {"scenarios": list(game.scenarios()), "teams": teams, "controls": kit.controls,
                                         "ticks_per_second": kit.ticks_per_second, "score_label": kit.score_label})
        return self.lobby.listing(games, self.catalogue.listing(), list_tournaments(self.options.tournament_dir))

    async def _lobby_text(self) -> str:
        """The lobby message, rebuilt at most every `LOBBY_REBUILD_S` whoever asks."""
        now = time.monotonic()
        cached = self._lobby_cache
        if cached is None or now - cached[0] > LOBBY_REBUILD_S or cached[1] != self.lobby.version:
            version = self.lobby.version
            cached = self._lobby_cache = (now, version, encode(await asyncio.to_thread(self.lobby_message)))
        return cached[2]

    async def _lobby_pushes(self, connection: ServerConnection) -> None:
        """Push the lobby on connect, then each second while it changes or matches run."""
        seen = -1
        while True:
            if seen != self.lobby.version or self.lobby.running():
                seen = self.lobby.version
                await connection.send(await self._lobby_text())
            await asyncio.sleep(1.0)

    async def _watch(self, connection: ServerConnection, match_id: str) -> None:
        live = self.lobby.watched(match_id)
        if live is None:
            await self._perform(connection, refuse_watch(match_id), None)
            return
        spectator, pump = self._subscribe(connection, live)
        try:
            await self._converse(connection, WatchSession(peer=_address(connection)), live)
        finally:
            pump.cancel()
            live.channel.unsubscribe(spectator)
            self._sockets.pop(spectator, None)

    async def _play(self, connection: ServerConnection, match_id: str, token: str) -> None:
        """A human player: the spectator stream plus commands for its seat."""
        found = self.lobby.seat(match_id, token)
        if found is None:
            log.info("refused a player for %s: %s", match_id[:40],
                     "bad token or over" if match_id in self.matches else "no such match")
            await self._perform(connection, refuse_seat(), None)
            return
        live, seat = found
        session = PlaySession(live, seat, peer=_address(connection))
        await self._perform(connection, [session.greeting()], live)
        spectator, pump = self._subscribe(connection, live)
        for action in session.joined():
            _to_match(live, action)
        try:
            await self._converse(connection, session, live)
        finally:
            pump.cancel()
            live.channel.unsubscribe(spectator)
            self._sockets.pop(spectator, None)
            for action in session.left():
                _to_match(live, action)

    def _subscribe(self, connection: ServerConnection, live: LiveMatch) -> tuple[Spectator, asyncio.Task[None]]:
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
        # from the fan-out promptly (the default interval would show up as tick lateness).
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
        processes = [m.process for m in self.lobby.running() if m.process is not None]
        for process in processes:
            process.stop("server shutdown")
        for process in processes:
            await asyncio.to_thread(process.join, 10)

    def stop(self) -> None:
        """Stop serving (thread-safe): running matches end with reason 'server shutdown'."""
        self._stopping.set()
        if self._loop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(lambda: self._stop_future.done() or self._stop_future.set_result(None))


def _to_match(live: LiveMatch | None, action: Action) -> None:
    """Send a `ToMatch` action down its match's pipe (a match without a process drops it)."""
    if isinstance(action, ToMatch) and live is not None and live.process is not None:
        live.process.send(action.message)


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
