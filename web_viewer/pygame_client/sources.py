"""Where a window's frames come from and where its commands go.  Each source feeds a `FrameSink`:

- `LocalSource` plays a `Match` on a background thread with a `HumanTeam` seat (and a replay writer);
- `RemoteSource` is a websockets client of ``/ws/play/<id>?token=...`` (or ``/ws/watch/<id>``) on a
  background thread with its own asyncio loop;
- `ReplaySource` plays a replay file's frames at the match's rate.
"""

from __future__ import annotations

import asyncio
import json
import os
import re
import secrets
import threading
import time
import urllib.parse
from collections import deque
from typing import Any

from arena.games import get_kit
from arena.games.base import ArenaError
from web_viewer.pygame_client.model import FrameSink


class LocalSource:
    """A local real-time match with a human seat, played on a background thread."""

    mode = "play"

    def __init__(self, match: Any, human: Any, side: int, sink: FrameSink):
        self.match = match
        self.human = human
        self.side = side
        self.sink = sink
        sink.set(seat=side)
        self.result: dict[str, Any] | None = None
        self.exception: BaseException | None = None
        self.thread: threading.Thread | None = None
        self._stats_at = 0.0

    @classmethod
    def create(cls, game: str, scenario: str | None = None, vs: str = "scripted", *, side: int = 0,
               ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
               seed: int | None = None, replay_dir: str | os.PathLike[str] | None = "runs/replays",
               overrides: dict[str, Any] | None = None, reconnect_s: float = 30.0) -> LocalSource:
        """Build the match (the opponent through `ai.registry.make_team`: a bad or missing spec is
        a `SpecError` here, before any window opens); `replay_dir=None` writes no replay."""
        from ai.human import HumanTeam
        from ai.registry import make_team
        from arena.games import get_game
        from arena.match import Match, MatchSetup

        family = get_game(game).name
        kit = get_kit(family)
        if kit.controls is None:
            raise ArenaError(f"no human controls for {family}")
        if side not in (0, 1):
            raise ArenaError("--side must be 0 or 1")
        if not re.fullmatch(r"[A-Za-z0-9_-]{1,32}", name):
            raise ArenaError("a player name is 1 to 32 letters, digits, '-' or '_'")
        rate = float(ticks_per_second) if ticks_per_second else kit.ticks_per_second
        if not 0.1 <= rate <= 200:
            raise ArenaError(f"--ticks-per-second must lie in 0.1..200, got {rate:g}")
        opponent = make_team(vs, family)
        make_team(assist, family).close()  # a bad assist spec fails now, not mid-match
        human = HumanTeam(name=name, assist=assist, reconnect_s=reconnect_s)
        quoted = '"' + assist.replace("\\", "\\\\").replace('"', '\\"') + '"'
        human.spec = f"human(name={name}, assist={quoted})"
        specs = (human.spec, opponent.spec) if side == 0 else (opponent.spec, human.spec)
        teams = [human, opponent] if side == 0 else [opponent, human]
        setup = MatchSetup(game=game, teams=specs, scenario=scenario,
                           seed=seed if seed is not None else secrets.randbelow(2**31),
                           overrides=dict(overrides or {}), ticks_per_second=rate)
        sink = FrameSink()
        sinks: list[Any] = [sink]
        if replay_dir is not None:
            from replays import ReplayWriter

            sinks.append(ReplayWriter(replay_dir))
        return cls(Match(setup, sinks=sinks, teams=teams), human, side, sink)

    def start(self) -> None:
        self.thread = threading.Thread(target=self._run, name="arena-play-match", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            self.result = self.match.run()
        except BaseException as exc:  # shown in the window; re-raised by `close`
            self.exception = exc
            self.sink.set(error=f"the match failed: {type(exc).__name__}: {exc}")
            return
        self.sink.finish(self.result)
        self.sink.set(status="match over")

    @property
    def done(self) -> bool:
        return self.thread is not None and not self.thread.is_alive()

    def send(self, command: dict[str, Any]) -> None:
        if command.get("type") == "pause":
            paused = bool(command.get("paused"))
            self.match.pause(paused)
            self.sink.set(paused=paused)
        else:
            self.human.push(command)

    def poll(self) -> None:
        now = time.monotonic()
        if now - self._stats_at >= 1.0:
            teams = self.match.health().teams
            if teams:
                self._stats_at = now
                self.sink.set(stats=list(teams))

    def close(self, reason: str = "human quit") -> None:
        if self.thread is not None and self.thread.is_alive():
            self.match.stop(reason)
            self.thread.join(60)


def websocket_url(url: str) -> tuple[str, str]:
    """The websocket URL and the mode ('play' or 'watch') of a play/watch URL: a ws:// route, or
    the page's http:// address (``/play/<id>?token=T`` -> ``/ws/play/<id>?token=T``)."""
    parts = urllib.parse.urlsplit(url.strip())
    scheme = {"http": "ws", "https": "wss", "ws": "ws", "wss": "wss"}.get(parts.scheme.lower())
    if scheme is None or not parts.netloc:
        raise ArenaError(f"not a play or watch URL: {url!r} (expected ws://host:port/ws/play/<id>?token=... "
                         "or http://host:port/play/<id>?token=...)")
    path = parts.path
    match = re.fullmatch(r"(?:/ws)?/(play|watch)/([^/]+)/?", path)
    if not match:
        raise ArenaError(f"not a play or watch URL: {url!r} (the path must be /play/<id> or /watch/<id>)")
    mode, match_id = match.groups()
    query = urllib.parse.parse_qs(parts.query)
    if mode == "play" and not (query.get("token") or [""])[0]:
        raise ArenaError(f"a play URL needs its seat's token: {url!r} has no ?token=...")
    return urllib.parse.urlunsplit((scheme, parts.netloc, f"/ws/{mode}/{match_id}", parts.query, "")), mode


FATAL_CLOSE_CODES = {1003, 1008, 1009, 4403, 4404}


class RemoteSource:
    """A seat (or a spectator's view) of a match on an `arena serve` server, over a websocket on a
    background thread.  A dropped connection is retried for `reconnect_s` (the server keeps the seat
    for 30 s); a refused seat or an unknown match is an error shown in the window."""

    def __init__(self, url: str, sink: FrameSink | None = None, *, reconnect_s: float = 30.0):
        self.url, self.mode = websocket_url(url)
        self.sink = sink or FrameSink()
        self.reconnect_s = reconnect_s
        self.thread: threading.Thread | None = None
        self.sent = 0
        self.last_error: str | None = None
        self._outbox: deque[str] = deque()
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake: asyncio.Event | None = None
        self._closing = threading.Event()
        self._ws: Any = None

    @property
    def side(self) -> int | None:
        return self.sink.seat if self.mode == "play" else None

    @property
    def result(self) -> dict[str, Any] | None:
        return self.sink.result

    @property
    def done(self) -> bool:
        return self.thread is not None and not self.thread.is_alive()

    def start(self) -> None:
        self.sink.set(status="connecting")
        self.thread = threading.Thread(target=lambda: asyncio.run(self._main()), name="arena-play-ws", daemon=True)
        self.thread.start()

    def send(self, command: dict[str, Any]) -> None:
        """Queue a command for the server (any thread)."""
        if self.mode != "play":
            return
        self._outbox.append(json.dumps(command, separators=(",", ":")))
        self._poke()

    def _poke(self) -> None:
        loop, wake = self._loop, self._wake
        if loop is not None and wake is not None and not loop.is_closed():
            try:
                loop.call_soon_threadsafe(wake.set)
            except RuntimeError:
                pass  # the loop just closed

    def poll(self) -> None:
        pass

    def close(self, reason: str = "human quit") -> None:
        self._closing.set()
        self._poke()
        if self.thread is not None:
            self.thread.join(10)

    async def _main(self) -> None:
        from websockets.asyncio.client import connect

        self._loop = asyncio.get_running_loop()
        self._wake = asyncio.Event()
        if self._outbox:
            self._wake.set()
        gone_since: float | None = None
        first = True
        while not self._closing.is_set():
            self.sink.set(status="connecting" if first else "reconnecting")
            fatal = None
            try:
                async with connect(self.url, max_size=2**24, open_timeout=10, ping_interval=20, ping_timeout=20) as ws:
                    self._ws = ws
                    first = False
                    gone_since = None
                    self.sink.set(status="live", error=None)
                    fatal = await self._session(ws)
            except (OSError, TimeoutError) as exc:
                self.last_error = f"cannot connect to {self.url}: {exc}"
            except Exception as exc:  # a refused handshake (InvalidStatus, InvalidURI, ...)
                self.last_error = f"cannot connect to {self.url}: {exc}"
                if first:
                    fatal = self.last_error
            finally:
                self._ws = None
            if self.sink.result is not None:
                self.sink.set(status="match over")
                return
            if fatal:
                self.sink.set(error=fatal, status="closed")
                return
            if self._closing.is_set():
                break
            self.sink.set(status="reconnecting" if not first else "connecting")
            now = time.monotonic()
            gone_since = gone_since or now
            if now - gone_since > self.reconnect_s:
                self.sink.set(error=self.last_error or f"lost the connection to {self.url}", status="closed")
                return
            await self._sleep(1.0)
        self.sink.set(status="left")

    async def _sleep(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while not self._closing.is_set() and time.monotonic() < deadline:
            await asyncio.sleep(0.05)

    async def _session(self, ws: Any) -> str | None:
        """Read messages until the connection ends; returns an error that ends the source, if any."""
        from websockets.exceptions import ConnectionClosed

        sender = asyncio.create_task(self._sender(ws))
        closer = asyncio.create_task(self._closer(ws))
        try:
            async for text in ws:
                try:
                    message = json.loads(text)
                except ValueError:
                    continue
                if isinstance(message, dict):
                    self._receive(message)
                if self.sink.result is not None:
                    break
        except ConnectionClosed:
            pass
        finally:
            sender.cancel()
            closer.cancel()
        if self.sink.result is not None or self._closing.is_set():
            await ws.close()
            return None
        code = ws.close_code
        if code in FATAL_CLOSE_CODES:
            return self.last_error or f"the server closed the connection: {code} {ws.close_reason}"
        self.last_error = f"connection lost ({code})"
        return None

    async def _sender(self, ws: Any) -> None:
        assert self._wake is not None
        while True:
            while self._outbox:
                await ws.send(self._outbox[0])
                self._outbox.popleft()
                self.sent += 1
            self._wake.clear()
            if not self._outbox:
                await self._wake.wait()

    async def _closer(self, ws: Any) -> None:
        while not self._closing.is_set():
            await asyncio.sleep(0.05)
        await ws.close()

    def _receive(self, message: dict[str, Any]) -> None:
        kind = message.get("type")
        sink = self.sink
        if kind == "frame" and isinstance(message.get("frame"), dict):
            sink.frame(message["frame"])
        elif kind == "header" and isinstance(message.get("header"), dict):
            sink.start(message["header"], message.get("kit"))
        elif kind == "result":
            sink.finish(message.get("result") or {})
        elif kind == "seat":
            sink.set(seat=message.get("seat"))
        elif kind == "paused":
            sink.set(paused=bool(message.get("paused")))
        elif kind == "stats":
            sink.set(stats=message.get("teams"))
        elif kind == "error":
            self.last_error = str(message.get("message", "error"))
            sink.set(note=self.last_error)


class ReplaySource:
    """A replay file played into the window at the match's rate times `speed`, as a spectator
    sees it.  The end shows the match's summary: the recorded result's, else one folded from the
    frames (`Replay.summary`: an older file's result has none).  A damaged file is an error shown
    in the window, not a crash."""

    mode = "watch"
    side = None

    def __init__(self, path: str | os.PathLike[str], sink: FrameSink | None = None, *, speed: float = 1.0):
        if not speed > 0:
            raise ArenaError(f"--speed must be above 0, got {speed:g}")
        from replays import open as open_replay

        self.path = path
        self.replay = open_replay(path)  # a missing or damaged file: a ReplayError, before any window opens
        self.sink = sink or FrameSink()
        self.speed = float(speed)
        self.thread: threading.Thread | None = None
        self._closing = threading.Event()

    @property
    def result(self) -> dict[str, Any] | None:
        return self.sink.result

    @property
    def done(self) -> bool:
        return self.thread is not None and not self.thread.is_alive()

    def start(self) -> None:
        self.sink.set(status="replay", replay=True)
        self.thread = threading.Thread(target=self._run, name="arena-play-replay", daemon=True)
        self.thread.start()

    def _run(self) -> None:
        from replays import ReplayError

        replay = self.replay
        try:
            self.sink.start(replay.header)
            rate = replay.header.get("ticks_per_second")
            period = 1.0 / ((rate if isinstance(rate, (int, float)) and rate > 0 else 10.0) * self.speed)
            due = time.monotonic()
            for frame in replay.frames():
                if self._closing.wait(max(0.0, due - time.monotonic())):
                    return
                self.sink.frame(frame)
                due += period
            result = dict(replay.result or {"winner": None, "end_reason": "the replay ends here"})
            if not isinstance(result.get("summary"), dict):
                result["summary"] = replay.summary()
        except ReplayError as exc:
            self.sink.set(error=str(exc), status="closed")
            return
        except Exception as exc:  # frames the window cannot read: shown, not a dead thread
            self.sink.set(error=f"the replay failed: {type(exc).__name__}: {exc}", status="closed")
            return
        self.sink.finish(result)
        self.sink.set(status="replay over")

    def send(self, command: dict[str, Any]) -> None:
        """A spectator sends nothing."""

    def poll(self) -> None:
        pass

    def close(self, reason: str = "human quit") -> None:
        self._closing.set()
        if self.thread is not None:
            self.thread.join(10)
        self.replay.close()
