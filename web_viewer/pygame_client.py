"""`arena play`: a pygame-ce window to play against agents (or to watch), locally or on a server.

The window draws what the browser view draws (web_viewer/static/draw_rts.js, draw_soccer.js,
hud.js: the same colours, glyphs and HUD layout) and takes the same commands as a human seat
(docs/live-protocol.md, "Playing"; ai/human.py).  It is built in three layers, so that each can
be tested on its own:

1. `Controller`: pygame events -> protocol commands, given an `InputContext` (the current frame,
   the camera transform and the glyphs on screen).  It keeps the UI state (selection, control
   groups, the soccer player being controlled, held direction keys) and does no drawing or I/O.
2. `Renderer`: one frame (blended with the previous one) and the UI state -> a Surface, with the
   HUD (top bar, scoreboard, selection, event feed, controls help).
3. Sources: where frames come from and commands go.  `LocalSource` plays a `Match` on a background
   thread with a `HumanTeam` seat (and a replay writer); `RemoteSource` is a websockets client of
   ``/ws/play/<id>?token=...`` (or ``/ws/watch/<id>``) on a background thread with its own asyncio
   loop.  Both feed a `FrameSink`, the thread-safe store of the newest header, frames and result.

`Client` ties them together: `step()` handles the pending events and draws one frame; `run()`
loops at 60 fps until Esc, the window closing, `max_frames` or an `until(client)` hook.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import re
import secrets
import threading
import time
import urllib.parse
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")
import pygame

from arena.games import get_kit
from arena.games.base import ArenaError
from arena.games.kit import FeedLine, score_text, unit_name, winner_text
from arena.games.kit import describe_events as kit_describe_events
from web_viewer.hub import client_model

# -- look (style.css, common.js) ----------------------------------------------------------------
BG = (11, 14, 19)
MAP_BG = (20, 26, 34)
BAR_BG = (15, 19, 26)
PANEL_2 = (24, 30, 40)
BORDER = (35, 43, 55)
FEED_RULE = (23, 29, 38)
TEXT = (217, 222, 230)
MUTED = (131, 144, 162)
ACCENT = (77, 163, 255)
GOOD = (95, 208, 104)
WARN = (242, 193, 78)
BAD = (242, 95, 76)
GOLD = (255, 224, 138)
SELECT_YELLOW = (255, 224, 102)
SELECTED = (109, 255, 138)
CONTROLLED = (157, 255, 106)
TEAM_COLORS = ((77, 163, 255), (255, 94, 91))
TEAM_NAMES = ("blue", "red")
PITCH = ((26, 64, 41), (23, 58, 38))

RECENT_TICKS = 30
FEED_LINES = 80
DEFAULT_TICKS_PER_SECOND = 10.0
TOP_BAR = 46
BOTTOM_BAR = 28
MAX_UNITS_PER_ORDER = 64

# draw_rts.js
DEATH_FADE_TICKS = 30
SHOT_TRAIL_TICKS = 2
FIT_MARGIN_CELLS = 10
FIT_MIN_SPAN = 40
CAMERA_TIME_CONSTANT_S = 0.35
# draw_soccer.js
TRAIL_TICKS = 3
GOAL_FLASH_TICKS = 15

MIN_SCALE = 0.5  # RTS camera: px per cell
MAX_SCALE = 40.0

Color = tuple[int, int, int]


def clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else hi if v > hi else v


def blend(color: Sequence[int], alpha: float, under: Sequence[int]) -> Color:
    """`color` at opacity `alpha` over the opaque colour `under` (the canvas's rgba(...) colours)."""
    a = clamp(alpha, 0.0, 1.0)
    return (round(under[0] + (color[0] - under[0]) * a), round(under[1] + (color[1] - under[1]) * a),
            round(under[2] + (color[2] - under[2]) * a))


# -- the match model: the game kit's, sent by the server beside the header ---------------------
@dataclass
class Unit:
    id: int
    team: int
    kind: str = "player"
    index: int = 0
    max_hp: int = 40
    range: float = 16.0
    is_super: bool = False


class Model:
    """The facts of a match fixed by its header and its game kit's client model (`kit`, as the
    server sends it; built here from the header when absent): the units, the field, the rate, the
    style of controls and drawing."""

    def __init__(self, header: dict[str, Any], kit: dict[str, Any] | None = None):
        self.header = header
        self.game = header.get("game")
        self.kit = kit if isinstance(kit, dict) else client_model(header)
        config = header.get("config") or {}
        self.config = config
        self.controls: str | None = self.kit.get("controls")
        """"orders" (select units, give orders), "avatar" (steer one player) or None."""
        self.view: str | None = self.kit.get("view")
        """"squads" (units under a camera), "pitch" (a fixed field with a ball) or None."""
        notes = self.kit.get("team_notes") or ["", ""]
        self.team_notes = (str(notes[0]), str(notes[1]))
        self.units = [Unit(int(u["id"]), int(u["team"]), str(u.get("kind", "player")), int(u.get("index", 0)),
                           int(u.get("max_hp", 40)), float(u.get("range", 16.0)), bool(u.get("is_super", False)))
                      for u in self.kit.get("units") or []]
        self.has_hp = bool(self.kit.get("units")) and all("max_hp" in u for u in self.kit["units"])
        """Whether units have hit points (a unit at 0 is dead); soccer's players have none."""
        self.width = int(config.get("width") or 1)
        self.height = int(config.get("height") or 1)
        self.max_ticks = config.get("max_ticks")
        tps = header.get("ticks_per_second")
        self.tps = float(tps) if isinstance(tps, (int, float)) and tps > 0 else DEFAULT_TICKS_PER_SECOND
        self.teams = list(header.get("teams") or ["", ""])
        goal_width = min(int(config.get("goal_width") or 1), self.height)
        first = (self.height - goal_width) // 2
        self.goal_rows = (first, first + goal_width - 1)

    def team_units(self, team: int | None) -> list[int]:
        return [u.id for u in self.units if u.team == team]

    def unit_name(self, uid: int) -> str:
        """'marine 4 (blue)', 'super marine 12 (red)'; 'blue 2' for soccer (the kit's template)."""
        return unit_name(self.kit, uid)


def describe_events(model: Model, tick: int, events: Sequence[dict[str, Any]]) -> list[FeedLine]:
    """One tick's events as feed lines, in event order, by the kit's event rules."""
    return kit_describe_events(model.kit, tick, events)


# -- the store both sources feed ----------------------------------------------------------------
@dataclass
class Scene:
    """What one drawn frame shows: a consistent snapshot of a `FrameSink`."""

    model: Model | None
    prev: dict[str, Any] | None
    cur: dict[str, Any] | None
    alpha: float
    recent: list[tuple[int, list[dict[str, Any]]]]
    feed: list[FeedLine]
    feed_version: int
    result: dict[str, Any] | None
    paused: bool
    status: str
    error: str | None
    note: str | None
    note_seq: int
    stats: list[dict[str, Any]] | None
    side: int | None = None

    @property
    def tick(self) -> int:
        return int(self.cur["tick"]) if self.cur else 0

    @property
    def state(self) -> dict[str, Any] | None:
        return self.cur["state"] if self.cur else None


class FrameSink:
    """A match sink (and the websocket client's store): the newest header, the last two frames
    (for blending), the events of the last ticks, the feed and the result.  Thread-safe: the match
    or network thread writes, the window thread takes `scene()` snapshots."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self.header: dict[str, Any] | None = None
        self.model: Model | None = None
        self.prev: dict[str, Any] | None = None
        self.cur: dict[str, Any] | None = None
        self.arrived_at = 0.0
        self.period_s = 1.0 / DEFAULT_TICKS_PER_SECOND
        self.recent: deque[tuple[int, list[dict[str, Any]]]] = deque()
        self.feed: deque[FeedLine] = deque(maxlen=FEED_LINES)
        self.feed_version = 0
        self.result: dict[str, Any] | None = None
        self.paused = False
        self.seat: int | None = None
        self.status = ""
        self.error: str | None = None
        self.note: str | None = None
        self.note_seq = 0
        self.stats: list[dict[str, Any]] | None = None
        self.frames = 0

    # Sink
    def start(self, header: dict[str, Any], kit: dict[str, Any] | None = None) -> None:
        """A match begins (`kit`: its game kit's client model, when the server sent one)."""
        with self._changed:
            old = self.header
            if old is not None and all(old.get(k) == header.get(k) for k in ("start_time", "seed", "teams", "rules")):
                return  # the same match again (a reconnect)
            self.header, self.model = header, Model(header, kit)
            self.prev = self.cur = None
            self.recent.clear()
            self.feed.clear()
            self.feed_version += 1
            self.result = None
            self._changed.notify_all()

    def frame(self, frame: dict[str, Any]) -> None:
        now = time.monotonic()
        with self._changed:
            model = self.model
            if model is None:
                return
            cur = self.cur
            tick = int(frame["tick"])
            if cur is not None and tick <= cur["tick"]:
                if tick == cur["tick"]:
                    self.cur = frame
                return
            nominal = 1.0 / model.tps
            if cur is not None:
                self.period_s = clamp(0.7 * self.period_s + 0.3 * (now - self.arrived_at), nominal * 0.5, nominal * 2)
            else:
                self.period_s = nominal
            self.prev, self.cur, self.arrived_at = cur, frame, now
            self.frames += 1
            skipped = frame.get("skipped_events") or []
            by_tick: dict[int, list[dict[str, Any]]] = {}
            for event in skipped:
                by_tick.setdefault(int(event.get("tick", tick)), []).append(event)
            by_tick.setdefault(tick, []).extend(frame.get("events") or [])
            for t in sorted(by_tick):
                if by_tick[t]:
                    self.recent.append((t, by_tick[t]))
            while self.recent and self.recent[0][0] <= tick - RECENT_TICKS:
                self.recent.popleft()
            lines = describe_events(model, tick, list(skipped) + list(frame.get("events") or []))
            if lines:
                self.feed.extendleft(lines)  # newest first
                self.feed_version += 1
            self._changed.notify_all()

    def take_tick(self, record: Any) -> None:
        """The match sink's tick: its frame, as a frame from the network."""
        self.frame(record.frame())

    def finish(self, result: dict[str, Any]) -> None:
        with self._changed:
            self.result = result
            self._changed.notify_all()

    # other news
    def set(self, **fields: Any) -> None:
        """Set `paused`, `seat`, `status`, `error`, `note` or `stats` (thread-safe)."""
        with self._changed:
            for key, value in fields.items():
                if key not in ("paused", "seat", "status", "error", "note", "stats"):
                    raise KeyError(key)
                setattr(self, key, value)
            if "note" in fields:
                self.note_seq += 1
            self._changed.notify_all()

    def wait(self, predicate: Callable[[FrameSink], bool], timeout: float) -> bool:
        """Wait until `predicate(self)` holds (checked whenever something arrives)."""
        with self._changed:
            return self._changed.wait_for(lambda: predicate(self), timeout)

    def scene(self, now: float | None = None) -> Scene:
        now = time.monotonic() if now is None else now
        with self._lock:
            alpha = clamp((now - self.arrived_at) / self.period_s, 0.0, 1.0) if self.prev is not None else 1.0
            return Scene(self.model, self.prev, self.cur, alpha, list(self.recent), list(self.feed), self.feed_version,
                         self.result, self.paused, self.status, self.error, self.note, self.note_seq, self.stats, self.seat)


# -- sources ------------------------------------------------------------------------------------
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


# -- geometry -----------------------------------------------------------------------------------
class Transform(NamedTuple):
    """World cells <-> window pixels: screen = offset + world * scale."""

    s: float
    ox: float
    oy: float

    def to_screen(self, x: float, y: float) -> tuple[float, float]:
        return self.ox + x * self.s, self.oy + y * self.s

    def to_world(self, px: float, py: float) -> tuple[float, float]:
        return (px - self.ox) / self.s, (py - self.oy) / self.s


class Hit(NamedTuple):
    """A glyph on screen: unit id, centre, radius (px)."""

    id: int
    x: float
    y: float
    r: float


@dataclass
class Layout:
    top: pygame.Rect
    canvas: pygame.Rect
    panel: pygame.Rect
    bottom: pygame.Rect


def layout(w: int, h: int) -> Layout:
    panel_w = 320 if w >= 1000 else 260 if w >= 720 else 0
    body = max(1, h - TOP_BAR - BOTTOM_BAR)
    return Layout(pygame.Rect(0, 0, w, TOP_BAR), pygame.Rect(0, TOP_BAR, max(1, w - panel_w), body),
                  pygame.Rect(w - panel_w, TOP_BAR, panel_w, body), pygame.Rect(0, h - BOTTOM_BAR, w, BOTTOM_BAR))


def soccer_transform(model: Model, canvas: pygame.Rect) -> Transform:
    box = (-1.6, -0.7, model.width + 1.6, model.height + 0.7)
    s = min(canvas.w / (box[2] - box[0]), canvas.h / (box[3] - box[1]))
    return Transform(s, canvas.x + canvas.w / 2 - (box[0] + box[2]) / 2 * s, canvas.y + canvas.h / 2 - (box[1] + box[3]) / 2 * s)


def blended_positions(scene: Scene, max_step: int) -> tuple[list[float], list[float]]:
    """Where every unit is drawn now: cell centres, blended between the last two frames (steps of
    at most `max_step` cells; a larger jump is a seek, a kick-off or skipped frames)."""
    cur = scene.cur["state"]
    xs, ys = cur["x"], cur["y"]
    prev = scene.prev["state"] if scene.prev else None
    a = scene.alpha
    pitch = scene.model is not None and scene.model.view == "pitch"
    if pitch and any(
            e.get("type") == "kickoff" for e in scene.cur.get("events") or []):
        a = 1.0
    if prev is None or a >= 1 or len(prev["x"]) != len(xs):
        return [x + 0.5 for x in xs], [y + 0.5 for y in ys]
    out_x, out_y = [], []
    soccer = max_step == 2 and pitch
    for x, y, px, py in zip(xs, ys, prev["x"], prev["y"]):
        near = (abs(x - px) + abs(y - py) <= 2) if soccer else (abs(x - px) <= max_step and abs(y - py) <= max_step)
        if near:
            x, y = px + (x - px) * a, py + (y - py) * a
        out_x.append(x + 0.5)
        out_y.append(y + 0.5)
    return out_x, out_y


SCENE_MARGIN_CELLS = 0.6


def _blend_fields(scene: Scene, x_field: str, y_field: str) -> tuple[list[float], list[float]]:
    """Cell centres of the units of a generic scene, blended from the previous frame (a jump of
    more than one cell snaps), as draw_scene.js does."""
    assert scene.cur is not None, "a scene is drawn from a frame"
    cur = scene.cur["state"]
    xs, ys = cur.get(x_field) or [], cur.get(y_field) or []
    prev = scene.prev["state"] if scene.prev else None
    a = scene.alpha
    px, py = (prev.get(x_field), prev.get(y_field)) if prev else (None, None)
    if not px or not py or a >= 1 or len(px) != len(xs):
        return [x + 0.5 for x in xs], [y + 0.5 for y in ys]
    out_x, out_y = [], []
    for x, y, x0, y0 in zip(xs, ys, px, py):
        if abs(x - x0) + abs(y - y0) <= 1:
            x, y = x0 + (x - x0) * a, y0 + (y - y0) * a
        out_x.append(x + 0.5)
        out_y.append(y + 0.5)
    return out_x, out_y


def css_rgba(text: Any) -> tuple[Color, float]:
    """A kit's CSS colour (``rgba(r,g,b,a)``, ``rgb(r,g,b)`` or ``#rrggbb``) as rgb and alpha;
    grey for anything else."""
    if isinstance(text, str):
        value = text.strip()
        if value.startswith("#") and len(value) == 7:
            try:
                return (int(value[1:3], 16), int(value[3:5], 16), int(value[5:7], 16)), 1.0
            except ValueError:
                pass
        elif value.startswith(("rgba(", "rgb(")) and value.endswith(")"):
            try:
                parts = [float(p) for p in value[value.index("(") + 1:-1].split(",")]
            except ValueError:
                parts = []
            if len(parts) in (3, 4):
                rgb = tuple(int(clamp(round(c), 0, 255)) for c in parts[:3])
                return (rgb[0], rgb[1], rgb[2]), clamp(parts[3], 0.0, 1.0) if len(parts) == 4 else 1.0
    return (128, 128, 128), 1.0


def css_rgb(text: Any, under: Sequence[int]) -> Color:
    """A kit's CSS colour blended over `under` by its alpha."""
    rgb, alpha = css_rgba(text)
    return blend(rgb, alpha, under)


def controlled_player(model: Model, state: dict[str, Any], side: int | None, chosen: int | None) -> int | None:
    """The soccer player a human seat moves: the chosen one, else the own player nearest the ball
    (the same rule as `HumanTeam`)."""
    own = model.team_units(side)
    if not own:
        return None
    if chosen in own:
        return chosen
    holder = state.get("ball_holder")
    if not isinstance(holder, int) or not 0 <= holder < len(state["x"]):
        return own[0]
    hx, hy = state["x"][holder], state["y"][holder]
    return min(own, key=lambda u: (abs(state["x"][u] - hx) + abs(state["y"][u] - hy), u))


def rts_radius(s: float, unit: Unit | None) -> float:
    return clamp(0.55 * s, 4.5, 13) * (1.3 if unit is not None and unit.is_super else 1.0)


def soccer_radius(s: float) -> float:
    return clamp(s * 0.36, 5, 40)


def hits_from_state(model: Model, state: dict[str, Any], transform: Transform) -> list[Hit]:
    """The glyphs of a frame without drawing it (living units; every player in soccer)."""
    hits = []
    for i, (x, y) in enumerate(zip(state["x"], state["y"])):
        if model.has_hp and not state["hp"][i] > 0:
            continue
        px, py = transform.to_screen(x + 0.5, y + 0.5)
        r = rts_radius(transform.s, model.units[i]) if model.has_hp else soccer_radius(transform.s)
        hits.append(Hit(i, px, py, r))
    return hits


# -- input --------------------------------------------------------------------------------------
@dataclass
class InputContext:
    """What the controller reads to turn an event into commands."""

    model: Model | None
    state: dict[str, Any] | None
    transform: Transform | None
    hits: list[Hit]
    canvas: pygame.Rect
    side: int | None
    """The seat this window commands; None when watching."""
    paused: bool = False
    minimap: tuple[float, float, float, float, float] | None = None
    """Where the RTS minimap was drawn: x, y, w, h, px per cell."""


@dataclass
class Mark:
    """Feedback for an order: a move target (cell) or an attacked unit, fading out."""

    kind: str
    x: int
    y: int
    target: int | None
    at: float


@dataclass
class Toast:
    """A short note over the stage (server errors, hints), like the page's toasts."""

    text: str
    kind: str
    at: float


@dataclass
class CameraOp:
    """A request to the RTS camera: zoom at a window point, pan by pixels, centre on a cell."""

    kind: str
    x: float
    y: float
    factor: float = 1.0


DIRECTION_KEYS = {
    pygame.K_UP: "N", pygame.K_w: "N", pygame.K_RIGHT: "E", pygame.K_d: "E",
    pygame.K_DOWN: "S", pygame.K_s: "S", pygame.K_LEFT: "W", pygame.K_a: "W",
}
DIGIT_KEYS = {**{getattr(pygame, f"K_{d}"): d for d in range(1, 10)}, **{getattr(pygame, f"K_KP{d}"): d for d in range(1, 10)}}
PAN_KEYS = {pygame.K_LEFT: (-1, 0), pygame.K_RIGHT: (1, 0), pygame.K_UP: (0, -1), pygame.K_DOWN: (0, 1)}
SHIFT_KEYS = (pygame.K_LSHIFT, pygame.K_RSHIFT)
CTRL_KEYS = (pygame.K_LCTRL, pygame.K_RCTRL, pygame.K_LMETA, pygame.K_RMETA)
DOUBLE_S = 0.4
DRAG_PX = 4
PAN_PX = 60
MARKER_S = 0.9
MARKERS_KEPT = 8
TOAST_S = 3.5
NO_SELECTION = "select marines first: drag a box around them, or press A"

HELP = {  # play.js controlsHelp, with this window's extras; by the kit's style of controls
    "orders": [
        ("drag", "box-select marines (Shift adds)"),
        ("click", "select (Shift toggles) · double: all"),
        ("right-click", "move · on an enemy: attack it"),
        ("A", "select all your marines"),
        ("H / S", "hold (fire at will) / stop"),
        ("Ctrl+1…9", "make a group · Shift: add to it"),
        ("1…9", "select a group · twice: centre"),
        ("wheel, arrows", "zoom, pan · F: fit / whole map"),
        ("P", "pause / resume"),
        ("Esc", "quit · F1: show / hide this help"),
    ],
    "avatar": [
        ("arrows / WASD", "run (the green marker is you)"),
        ("Space", "shoot"),
        ("1…N", "pass to the teammate with that key"),
        ("Q / Tab", "control the next teammate"),
        ("E", "auto: the player nearest the ball"),
        ("P", "pause / resume"),
        ("Esc", "quit · F1: show / hide this help"),
    ],
}
HELP_LINE = {
    "orders": "drag / click select · right-click move or attack · A all · H hold · S stop · Ctrl+1-9 group · 1-9 recall · "
           "F fit · R ranges · P pause · Esc quit",
    "avatar": "arrows / WASD run · Space shoot · 1-N pass to that teammate · Q / Tab next player · E auto · "
              "P pause · Esc quit",
    "watch": "click: inspect a unit · wheel, arrows: zoom, pan · F fit · R ranges · Esc quit",
}

_UNSENT = object()


class Controller:
    """pygame events -> protocol commands (docs/live-protocol.md), plus the UI state they change:
    the browser's controls (web_viewer/static/play.js) for a pygame window.

    Pure: no drawing and no I/O; `handle(event, ctx)` returns the commands to send.  Camera moves
    are queued in `camera_ops` for the renderer, hints in `toasts`."""

    def __init__(self) -> None:
        self.selected: list[int] = []
        """RTS: the selected own units."""
        self.inspect: int | None = None
        """The unit shown in the side panel (and ringed): a lone selected one, or a clicked enemy."""
        self.groups: dict[int, list[int]] = {}
        self.drag: dict[str, Any] | None = None
        self.fit = True
        self.ranges = False
        self.help: bool | None = None
        """The controls help in the side panel: None shows it until the first command, then F1 toggles it."""
        self.commands = 0
        self.quit = False
        self.chosen: int | None = None
        """Soccer: the player chosen with Q/Tab or a click (None: auto, the one nearest the ball)."""
        self.held: list[int] = []
        """Soccer: the direction keys held (pygame key codes), newest last."""
        self.direction: Any = _UNSENT
        """Soccer: the direction last sent (unknown at first and after a reconnect)."""
        self.marks: list[Mark] = []
        self.toasts: list[Toast] = []
        self.camera_ops: list[CameraOp] = []
        self._shift = False
        self._ctrl = False
        self._last_click: tuple[int | None, float] = (None, 0.0)
        self._last_recall: tuple[int | None, float] = (None, 0.0)

    # -- helpers -------------------------------------------------------------------------------
    def _mods(self, event: Any) -> tuple[bool, bool]:
        mod = getattr(event, "mod", 0) or 0
        try:
            mod |= pygame.key.get_mods()
        except pygame.error:
            pass
        return self._shift or bool(mod & pygame.KMOD_SHIFT), self._ctrl or bool(mod & (pygame.KMOD_CTRL | pygame.KMOD_META))

    def toast(self, text: str, kind: str = "error") -> None:
        now = time.monotonic()
        self.toasts = [t for t in self.toasts if now - t.at < TOAST_S and t.text != text][-2:]
        self.toasts.append(Toast(text, kind, now))

    @property
    def show_help(self) -> bool:
        return self.commands == 0 if self.help is None else self.help

    @property
    def drag_box(self) -> pygame.Rect | None:
        """The selection box being dragged (window px), once it has moved."""
        d = self.drag
        if not d or not d["moved"]:
            return None
        return pygame.Rect(min(d["x0"], d["x1"]), min(d["y0"], d["y1"]), abs(d["x1"] - d["x0"]), abs(d["y1"] - d["y0"]))

    @staticmethod
    def _alive(ctx: InputContext, uid: int) -> bool:
        state = ctx.state
        if state is None or not isinstance(uid, int) or not 0 <= uid < len(state["x"]):
            return False
        return ctx.model is None or not ctx.model.has_hp or state["hp"][uid] > 0

    @staticmethod
    def _own(ctx: InputContext, uid: int) -> bool:
        return ctx.side is not None and 0 <= uid < len(ctx.model.units) and ctx.model.units[uid].team == ctx.side

    def own_living(self, ctx: InputContext) -> list[int]:
        if ctx.model is None or ctx.side is None:
            return []
        return [u for u in ctx.model.team_units(ctx.side) if self._alive(ctx, u)]

    def living_selection(self, ctx: InputContext) -> list[int]:
        return [u for u in self.selected if self._alive(ctx, u)]

    def _select(self, ids: Iterable[int], add: bool = False) -> None:
        chosen = list(self.selected) if add else []
        chosen += [u for u in ids if u not in chosen]
        self.selected = chosen
        self.inspect = chosen[0] if len(chosen) == 1 else None

    @staticmethod
    def hit_at(ctx: InputContext, pos: Sequence[float], allowed: Callable[[int], bool] = lambda u: True) -> int | None:
        """The glyph under a window point: the nearest centre within its radius + 6 px."""
        best, best_d = None, math.inf
        for hit in ctx.hits:
            if not allowed(hit.id):
                continue
            d = math.hypot(hit.x - pos[0], hit.y - pos[1])
            if d <= hit.r + 6 and d < best_d:
                best, best_d = hit.id, d
        return best

    @staticmethod
    def minimap_to_world(ctx: InputContext, pos: Sequence[float]) -> tuple[float, float] | None:
        m = ctx.minimap
        if m is None or not (m[0] <= pos[0] <= m[0] + m[2] and m[1] <= pos[1] <= m[1] + m[3]):
            return None
        return (pos[0] - m[0]) / m[4], (pos[1] - m[1]) / m[4]

    @staticmethod
    def _orders(units: list[int], **order: Any) -> list[dict[str, Any]]:
        return [{"type": "order", "units": units[k:k + MAX_UNITS_PER_ORDER], **order}
                for k in range(0, len(units), MAX_UNITS_PER_ORDER)]

    def _mark(self, mark: Mark) -> None:
        self.marks = [*self.marks[-(MARKERS_KEPT - 1):], mark]

    # -- events --------------------------------------------------------------------------------
    def handle_all(self, events: Iterable[Any], ctx: InputContext) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for event in events:
            out += self.handle(event, ctx)
        return out

    def handle(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        """The commands one pygame event makes (often none)."""
        commands = self._handle(event, ctx)
        self.commands += len(commands)
        return commands

    def _handle(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        kind = event.type
        key = getattr(event, "key", None)
        if kind == pygame.QUIT:
            self.quit = True
            return []
        if kind in (pygame.KEYDOWN, pygame.KEYUP):
            if key in SHIFT_KEYS:
                self._shift = kind == pygame.KEYDOWN
            elif key in CTRL_KEYS:
                self._ctrl = kind == pygame.KEYDOWN
        if kind == pygame.WINDOWFOCUSLOST:  # every key counts as released
            self._shift = self._ctrl = False
            self.drag = None
            if ctx.model is not None and ctx.model.controls == "avatar" and ctx.side is not None:
                self.held = []
                return self._sync_direction()
            return []
        if kind == pygame.KEYDOWN:
            if key == pygame.K_ESCAPE:
                self.quit = True
                return []
            if key == pygame.K_F1 or getattr(event, "unicode", "") == "?":
                self.help = not self.show_help
                return []
            if key == pygame.K_p and not self._mods(event)[1] and ctx.model is not None:
                if ctx.side is None:
                    self.toast("only the player can pause", "info")
                    return []
                return [{"type": "pause", "paused": not ctx.paused}]
        if ctx.model is None or ctx.state is None:
            return []
        if ctx.model.controls == "orders":
            return self._rts(event, ctx)
        if ctx.model.controls == "avatar":
            return self._soccer(event, ctx)
        return []

    def resync(self, ctx: InputContext) -> list[dict[str, Any]]:
        """After a reconnect the server may hold another direction or player: send ours again."""
        if ctx.model is None or ctx.model.controls != "avatar" or ctx.side is None:
            return []
        self.direction = _UNSENT
        out = self._sync_direction()
        if self.chosen is not None:
            out.append({"type": "switch", "unit": self.chosen})
        return out

    # -- RTS (play.js RtsControls) -------------------------------------------------------------
    def _rts(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        kind = event.type
        pos = getattr(event, "pos", None)
        if kind == pygame.MOUSEBUTTONDOWN and pos is not None and ctx.canvas.collidepoint(pos):
            button = getattr(event, "button", 0)
            on_map = self.minimap_to_world(ctx, pos)
            if button == 1:
                if on_map is not None:
                    self.fit = False
                    self.camera_ops.append(CameraOp("centre", *on_map))
                    return []
                self.drag = {"x0": pos[0], "y0": pos[1], "x1": pos[0], "y1": pos[1],
                             "shift": self._mods(event)[0], "moved": False}
                return []
            if button == 3 and ctx.side is not None:
                return self._order(ctx, pos, on_map)
            return []
        if kind == pygame.MOUSEMOTION and self.drag is not None and pos is not None:
            d = self.drag
            d["x1"], d["y1"] = pos
            if math.hypot(pos[0] - d["x0"], pos[1] - d["y0"]) > DRAG_PX:
                d["moved"] = True
            return []
        if kind == pygame.MOUSEBUTTONUP and getattr(event, "button", 0) == 1 and self.drag is not None:
            d, self.drag = self.drag, None
            if pos is not None:
                d["x1"], d["y1"] = pos
                if math.hypot(pos[0] - d["x0"], pos[1] - d["y0"]) > DRAG_PX:
                    d["moved"] = True
            if d["moved"]:
                self._box_select(ctx, d)
            else:
                self._click_select(ctx, (d["x1"], d["y1"]), d["shift"] or self._mods(event)[0])
            return []
        if kind == pygame.MOUSEWHEEL:
            where = pygame.mouse.get_pos() if pos is None else pos
            self.fit = False
            self.camera_ops.append(CameraOp("zoom", where[0], where[1], math.exp(clamp(getattr(event, "y", 0) * 100, -300, 300) * 0.0015)))
            return []
        if kind != pygame.KEYDOWN:
            return []
        key = getattr(event, "key", None)
        shift, ctrl = self._mods(event)
        if key in PAN_KEYS:
            self.fit = False
            dx, dy = PAN_KEYS[key]
            self.camera_ops.append(CameraOp("pan", dx * PAN_PX, dy * PAN_PX))
            return []
        if key == pygame.K_f:
            self.fit = not self.fit
            return []
        if key == pygame.K_r:
            self.ranges = not self.ranges
            return []
        if ctx.side is None:
            return []
        if key in DIGIT_KEYS:
            digit = DIGIT_KEYS[key]
            if ctrl:
                ids = self.living_selection(ctx)
                if ids:
                    self.groups[digit] = ids
                    self.toast(f"group {digit}: {len(ids)} marine{'s' if len(ids) > 1 else ''}", "info")
                else:
                    self.groups.pop(digit, None)
            elif shift:
                group = self.groups.setdefault(digit, [])
                group += [u for u in self.living_selection(ctx) if u not in group]
            else:
                self._recall(ctx, digit)
            return []
        if ctrl:
            return []
        if key == pygame.K_a:
            self._select(self.own_living(ctx))
        elif key in (pygame.K_h, pygame.K_s):
            units = self.living_selection(ctx)
            if not units:
                self.toast(NO_SELECTION)
                return []
            return self._orders(units, order="hold" if key == pygame.K_h else "stop")
        return []

    def _order(self, ctx: InputContext, pos: Sequence[float], on_map: tuple[float, float] | None) -> list[dict[str, Any]]:
        """Right-click: attack the enemy under the cursor, else move to the cell there."""
        units = self.living_selection(ctx)
        if not units:
            self.toast(NO_SELECTION)
            return []
        now = time.monotonic()
        enemy = None if on_map else self.hit_at(ctx, pos, lambda u: not self._own(ctx, u) and self._alive(ctx, u))
        if enemy is not None:
            self._mark(Mark("attack", 0, 0, enemy, now))
            return self._orders(units, order="attack", target=enemy)
        world = on_map or (ctx.transform.to_world(*pos) if ctx.transform is not None else None)
        if world is None:
            return []
        cx = int(clamp(math.floor(world[0]), 0, ctx.model.width - 1))
        cy = int(clamp(math.floor(world[1]), 0, ctx.model.height - 1))
        self._mark(Mark("move", cx, cy, None, now))
        return self._orders(units, order="move", x=cx, y=cy)

    def _box_select(self, ctx: InputContext, d: dict[str, Any]) -> None:
        x0, x1 = sorted((d["x0"], d["x1"]))
        y0, y1 = sorted((d["y0"], d["y1"]))
        if ctx.side is None:
            return
        ids = [h.id for h in ctx.hits if self._own(ctx, h.id) and self._alive(ctx, h.id)
               and x0 - h.r * 0.5 <= h.x <= x1 + h.r * 0.5 and y0 - h.r * 0.5 <= h.y <= y1 + h.r * 0.5]
        self._select(ids, d["shift"])

    def _click_select(self, ctx: InputContext, pos: Sequence[float], shift: bool) -> None:
        uid = self.hit_at(ctx, pos, lambda u: self._alive(ctx, u))
        now = time.monotonic()
        if uid is None:
            if not shift:
                self._select([])
            self._last_click = (None, now)
            return
        if not self._own(ctx, uid):
            self.inspect = uid  # look at an enemy (or anyone, watching) without losing the selection
            return
        double = self._last_click[0] == uid and now - self._last_click[1] < DOUBLE_S
        self._last_click = (uid, now)
        if double:  # all own living units of that kind on screen
            kind = ctx.model.units[uid].kind
            self._select([h.id for h in ctx.hits if self._own(ctx, h.id) and self._alive(ctx, h.id)
                          and ctx.model.units[h.id].kind == kind and ctx.canvas.collidepoint(h.x, h.y)], shift)
        elif shift:
            if uid in self.selected:
                self.selected = [u for u in self.selected if u != uid]
            else:
                self.selected = [*self.selected, uid]
            self.inspect = self.selected[0] if len(self.selected) == 1 else None
        else:
            self._select([uid])

    def _recall(self, ctx: InputContext, digit: int) -> None:
        ids = [u for u in self.groups.get(digit, []) if self._alive(ctx, u)]
        if not ids:
            self.toast(f"no group {digit} (make one with Ctrl+{digit})", "info")
            return
        self._select(ids)
        now = time.monotonic()
        if self._last_recall[0] == digit and now - self._last_recall[1] < DOUBLE_S:
            state = ctx.state
            self.fit = False
            self.camera_ops.append(CameraOp("centre", sum(state["x"][u] for u in ids) / len(ids) + 0.5,
                                            sum(state["y"][u] for u in ids) / len(ids) + 0.5))
            self._last_recall = (None, 0.0)
        else:
            self._last_recall = (digit, now)

    # -- soccer (play.js SoccerControls) -------------------------------------------------------
    def team(self, ctx: InputContext) -> list[int]:
        return sorted(ctx.model.team_units(ctx.side)) if ctx.side is not None else []

    def controlled(self, ctx: InputContext) -> int | None:
        return controlled_player(ctx.model, ctx.state, ctx.side, self.chosen) if ctx.side is not None else None

    def _switch(self, ctx: InputContext, unit: int | None) -> list[dict[str, Any]]:
        self.chosen = unit
        team = self.team(ctx)
        self.toast("auto: you play whoever is nearest the ball" if unit is None
                   else f"you control {TEAM_NAMES[ctx.side]} {unit} (key {team.index(unit) + 1})", "info")
        return [{"type": "switch", "unit": unit}]

    def _soccer(self, event: Any, ctx: InputContext) -> list[dict[str, Any]]:
        kind = event.type
        pos = getattr(event, "pos", None)
        if kind == pygame.MOUSEBUTTONDOWN and getattr(event, "button", 0) == 1 and pos is not None and ctx.canvas.collidepoint(pos):
            if ctx.side is None:
                self.inspect = self.hit_at(ctx, pos)
                return []
            uid = self.hit_at(ctx, pos, lambda u: self._own(ctx, u))
            if uid is None:
                return []
            return self._switch(ctx, uid)  # this window's extra: click a teammate to control it
        if ctx.side is None:
            return []
        key = getattr(event, "key", None)
        if kind == pygame.KEYUP:
            if key in DIRECTION_KEYS:
                self.held = [d for d in self.held if d != key]
                return self._sync_direction()
            return []
        if kind != pygame.KEYDOWN:
            return []
        ctrl = self._mods(event)[1]
        if key in DIRECTION_KEYS and not ctrl:
            self.held = [d for d in self.held if d != key] + [key]
            return self._sync_direction()
        if ctrl:
            return []
        state = ctx.state
        me = self.controlled(ctx)
        if key == pygame.K_SPACE:
            if me != state.get("ball_holder"):
                self.toast("you do not have the ball", "info")
            return [{"type": "kick", "action": "shoot"}]
        if key in (pygame.K_TAB, pygame.K_q):
            team = self.team(ctx)
            if me is None or not team:
                return []
            return self._switch(ctx, team[(team.index(me) + 1) % len(team)])
        if key in DIGIT_KEYS:
            digit = DIGIT_KEYS[key]
            team = self.team(ctx)
            if digit > len(team):
                return []
            to = team[digit - 1]
            if to == me:
                self.toast(f"{digit} is you: pass with another teammate's number", "info")
                return []
            if me != state.get("ball_holder"):
                self.toast("you do not have the ball", "info")
            return [{"type": "kick", "action": "pass", "to": to}]
        if key == pygame.K_e:
            return self._switch(ctx, None)
        return []

    def _sync_direction(self) -> list[dict[str, Any]]:
        want = DIRECTION_KEYS[self.held[-1]] if self.held else None
        if want == self.direction:
            return []
        self.direction = want
        return [{"type": "input", "direction": want}]


# -- drawing ------------------------------------------------------------------------------------
ARROWS = str.maketrans({"→": "->", "←": "<-"})
"""The default font has no arrows, which the kits' words use (the browser draws them)."""


class Text:
    """Fonts and rendered strings, cached (pygame-ce's default font; no external assets)."""

    def __init__(self) -> None:
        self._fonts: dict[int, pygame.font.Font] = {}
        self._cache: dict[tuple[str, int, Color], pygame.Surface] = {}
        self._fits: dict[tuple[str, int, int], str] = {}

    def font(self, px: int) -> pygame.font.Font:
        px = max(6, int(px))
        font = self._fonts.get(px)
        if font is None:
            font = self._fonts[px] = pygame.font.Font(None, round(px * 1.32))
        return font

    def render(self, text: str, px: int, color: Sequence[int]) -> pygame.Surface:
        key = (text, int(px), tuple(color))
        surf = self._cache.get(key)
        if surf is None:
            if len(self._cache) > 4000:
                self._cache.clear()
            surf = self._cache[key] = self.font(px).render(text.translate(ARROWS), True, key[2])
        return surf

    def draw(self, target: pygame.Surface, text: str, px: int, color: Sequence[int], pos: tuple[float, float],
             anchor: str = "topleft") -> pygame.Rect:
        surf = self.render(text, px, color)
        rect = surf.get_rect(**{anchor: (round(pos[0]), round(pos[1]))})
        target.blit(surf, rect)
        return rect

    def width(self, text: str, px: int) -> int:
        return self.font(px).size(text.translate(ARROWS))[0]

    def fit(self, text: str, px: int, room: int) -> str:
        """`text`, cut with an ellipsis to fit `room` px."""
        key = (text, px, room)
        fitted = self._fits.get(key)
        if fitted is None:
            fitted = text
            while fitted and self.width(fitted, px) > room:
                fitted = fitted[:-2] + "…" if len(fitted) > 2 else ""
            if len(self._fits) > 500:
                self._fits.clear()
            self._fits[key] = fitted
        return fitted


def _circle(surf: pygame.Surface, color: Sequence[int], center: tuple[float, float], r: float, width: int = 0) -> None:
    if width == 0:
        pygame.draw.aacircle(surf, color, center, r)
    else:
        pygame.draw.circle(surf, color, (round(center[0]), round(center[1])), round(r), width)


def _dashed_circle(surf: pygame.Surface, color: Sequence[int], center: tuple[float, float], r: float,
                   dash: float, width: int = 1) -> None:
    if r < 2:
        return
    steps = max(8, int(2 * math.pi * r / dash))
    if steps % 2:
        steps += 1
    cx, cy = center
    for k in range(0, steps, 2):
        a0, a1 = 2 * math.pi * k / steps, 2 * math.pi * (k + 1) / steps
        pygame.draw.line(surf, color, (cx + r * math.cos(a0), cy + r * math.sin(a0)),
                         (cx + r * math.cos(a1), cy + r * math.sin(a1)), width)


def _dashed_line(surf: pygame.Surface, color: Sequence[int], p0: tuple[float, float], p1: tuple[float, float],
                 width: int, dash: Sequence[float]) -> None:
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dy)
    if length < 1:
        return
    if not dash:
        pygame.draw.line(surf, color, p0, p1, width)
        return
    ux, uy = dx / length, dy / length
    pos, on, k = 0.0, True, 0
    while pos < length:
        step = dash[k % len(dash)]
        end = min(length, pos + step)
        if on:
            pygame.draw.line(surf, color, (p0[0] + ux * pos, p0[1] + uy * pos), (p0[0] + ux * end, p0[1] + uy * end), width)
        pos, on, k = end, not on, k + 1


def _arrow(surf: pygame.Surface, p0: tuple[float, float], p1: tuple[float, float], color: Sequence[int], width: int,
           head: float, dash: Sequence[float] = ()) -> None:
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dy)
    if length < 1:
        return
    ux, uy = dx / length, dy / length
    head = max(6.0, min(head, length * 0.5))
    _dashed_line(surf, color, p0, (p1[0] - ux * head * 0.8, p1[1] - uy * head * 0.8), width, dash)
    pygame.draw.polygon(surf, color, [
        p1,
        (p1[0] - ux * head - uy * head * 0.55, p1[1] - uy * head + ux * head * 0.55),
        (p1[0] - ux * head + uy * head * 0.55, p1[1] - uy * head - ux * head * 0.55),
    ])


def _cross(surf: pygame.Surface, x: float, y: float, r: float, color: Sequence[int], width: float) -> None:
    w = max(1, round(width))
    pygame.draw.line(surf, color, (x - r, y - r), (x + r, y + r), w)
    pygame.draw.line(surf, color, (x + r, y - r), (x - r, y + r), w)


def _burst(surf: pygame.Surface, x: float, y: float, r: float, color: Sequence[int]) -> None:
    for k in range(8):
        a = k * math.pi / 4
        pygame.draw.line(surf, color, (x + math.cos(a) * r * 0.9, y + math.sin(a) * r * 0.9),
                         (x + math.cos(a) * r * 1.4, y + math.sin(a) * r * 1.4), 2)


@dataclass
class DrawInfo:
    """What the renderer leaves for the controller: the camera transform and the glyphs drawn."""

    transform: Transform | None
    hits: list[Hit]
    canvas: pygame.Rect
    units_drawn: int = 0
    render_ms: float = 0.0
    minimap: tuple[float, float, float, float, float] | None = None


class Renderer:
    """Draws a `Scene` and the controller's UI state onto a Surface, like the browser view."""

    def __init__(self) -> None:
        self.text = Text()
        self.camera: list[float] | None = None  # [x, y, log scale]: the cell at the canvas centre, log(px per cell)
        self.manual = False
        """The RTS camera stays where the player put it (zoom, pan, centring)."""
        self.transform: Transform | None = None
        self._camera_for: Any = None
        self._pitch_key: Any = None
        self._pitch_surface: pygame.Surface | None = None
        self._goal_key: Any = None
        self._goal_surface: pygame.Surface | None = None
        self._feed_rows: dict[tuple[int, int, str], pygame.Surface] = {}
        self._help_key: Any = None
        self._help_surface: pygame.Surface | None = None

    def draw(self, surf: pygame.Surface, scene: Scene, ui: Controller, dt: float = 1 / 60) -> DrawInfo:
        start = time.perf_counter()
        w, h = surf.get_size()
        lay = layout(w, h)
        info = DrawInfo(None, [], lay.canvas)
        model = scene.model
        if model is not None and scene.cur is not None:
            surf.set_clip(lay.canvas)
            if model.view == "squads":
                info = self.draw_rts(surf, lay.canvas, scene, ui, dt)
            elif model.view == "pitch":
                info = self.draw_soccer(surf, lay.canvas, scene, ui)
            elif model.kit.get("scene"):
                info = self.draw_scene(surf, lay.canvas, scene, ui)
            self.draw_overlays(surf, lay.canvas, scene, ui)
            surf.set_clip(None)
        else:
            surf.fill(BG, lay.canvas)
            message = scene.error or ("waiting for the match…" if model is None else "waiting for the first frame…")
            self.text.draw(surf, message, 15, BAD if scene.error else MUTED, lay.canvas.center, "center")
        self.draw_top(surf, lay.top, scene)
        if lay.panel.w:
            self.draw_panel(surf, lay.panel, scene, ui)
        self.draw_bottom(surf, lay.bottom, scene)
        info.render_ms = (time.perf_counter() - start) * 1000
        return info

    # -- RTS (draw_rts.js) ---------------------------------------------------------------------
    def _target_box(self, scene: Scene, xs: list[float], ys: list[float], w: int, h: int, fit: bool) -> tuple[float, ...]:
        model = scene.model
        if not fit:
            return (0.0, 0.0, float(model.width), float(model.height))
        hp = scene.state["hp"]
        living = [i for i in range(len(xs)) if hp[i] > 0] or list(range(len(xs)))
        if not living:
            return (0.0, 0.0, float(model.width), float(model.height))
        x0 = min(xs[i] for i in living) - FIT_MARGIN_CELLS
        x1 = max(xs[i] for i in living) + FIT_MARGIN_CELLS
        y0 = min(ys[i] for i in living) - FIT_MARGIN_CELLS
        y1 = max(ys[i] for i in living) + FIT_MARGIN_CELLS
        aspect = w / max(1, h)
        bw = max(x1 - x0, FIT_MIN_SPAN * max(1.0, aspect))
        bh = max(y1 - y0, FIT_MIN_SPAN / min(1.0, aspect))
        cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
        cap = max(model.width, model.height) * 1.1
        bw, bh = min(bw, cap), min(bh, cap)
        return (cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2)

    def _update_camera(self, box: tuple[float, ...], w: int, h: int, dt: float, snap: bool) -> None:
        scale = min(w / (box[2] - box[0]), h / (box[3] - box[1]))
        target = [(box[0] + box[2]) / 2, (box[1] + box[3]) / 2, math.log(max(scale, 1e-6))]
        if self.camera is None or snap:
            self.camera = target
            return
        k = 1 - math.exp(-max(0.0, dt) / CAMERA_TIME_CONSTANT_S)
        for i in range(3):
            self.camera[i] += (target[i] - self.camera[i]) * k

    def draw_rts(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller, dt: float) -> DrawInfo:
        model = scene.model
        state = scene.state
        n = len(state["x"])
        xs, ys = blended_positions(scene, 2)
        key = (id(model), canvas.size)
        snap = self._camera_for != key
        self._camera_for = key
        if ui.fit:
            self.manual = False
        self._apply_camera_ops(ui, canvas)
        # The camera holds still under a selection box being dragged, and where the player put it.
        if self.camera is None or snap or not (self.manual or ui.drag_box is not None):
            self._update_camera(self._target_box(scene, xs, ys, canvas.w, canvas.h, ui.fit), canvas.w, canvas.h, dt, snap)
        s = math.exp(self.camera[2])
        T = self.transform = self._camera_transform(canvas)
        self._draw_map(surf, canvas, model, T)
        hp = state["hp"]
        selected = set(ui.selected)
        tick = scene.tick
        px = [T.ox + x * s for x in xs]
        py = [T.oy + y * s for y in ys]

        # Range circles: all (R) or the inspected unit's.
        lone = ui.inspect
        for i in range(n):
            if not hp[i] > 0 or not (ui.ranges or i == lone):
                continue
            u = model.units[i]
            rr = u.range * s
            if i == lone:
                _dashed_circle(surf, blend((255, 255, 255), 0.55, MAP_BG), (px[i], py[i]), rr, 4)
            else:
                _circle(surf, blend(TEAM_COLORS[u.team], 0.28, MAP_BG), (px[i], py[i]), rr, 1)

        # The dead: a faint cross, a bright fading one and a ring for a fresh death.
        fresh: dict[int, int] = {}
        for t, events in scene.recent:
            for e in events:
                if e.get("type") == "death":
                    fresh[e.get("unit")] = int(e.get("tick", t))
        for i in range(n):
            if hp[i] > 0:
                continue
            u = model.units[i]
            r = rts_radius(s, u)
            age = tick - fresh[i] if i in fresh else math.inf
            if age < DEATH_FADE_TICKS:
                f = 1 - age / DEATH_FADE_TICKS
                rgb = (120, 185, 255) if u.team == 0 else (255, 130, 120)
                _cross(surf, px[i], py[i], r * (0.9 + 0.6 * f), blend(rgb, 0.35 + 0.65 * f, MAP_BG), 1.5 + 1.5 * f)
                _circle(surf, blend((255, 225, 150), 0.7 * f, MAP_BG), (px[i], py[i]), r * (1 + 1.2 * (1 - f)), 2)
            else:
                _cross(surf, px[i], py[i], r * 0.8, blend(TEAM_COLORS[u.team], 0.35, MAP_BG), 1.5)

        # Shots: shooter -> target on the tick they are fired, fainter a tick later.
        for t, events in scene.recent:
            age = tick - t
            if age >= SHOT_TRAIL_TICKS:
                continue
            alpha = 0.95 if age == 0 else 0.3
            for e in events:
                if e.get("type") != "shot" or e.get("target") is None:
                    continue
                a, b = e.get("unit"), e.get("target")
                if not (isinstance(a, int) and isinstance(b, int) and 0 <= a < n and 0 <= b < n):
                    continue
                rgb = (140, 200, 255) if e.get("team") == 0 else (255, 150, 140)
                pygame.draw.line(surf, blend(rgb, alpha, MAP_BG), (px[a], py[a]), (px[b], py[b]), 2 if age == 0 else 1)
                if age == 0:
                    _circle(surf, (255, 240, 180), (px[b], py[b]), max(1.5, rts_radius(s, model.units[b]) * 0.45))

        # The living.
        group_of: dict[int, int] = {}
        for digit in sorted(ui.groups, reverse=True):
            for u in ui.groups[digit]:
                group_of[u] = digit
        hits: list[Hit] = []
        drawn = 0
        show_ids = s >= 11
        for i in range(n):
            life = hp[i]
            if not life > 0:
                continue
            u = model.units[i]
            r = rts_radius(s, u)
            x, y = px[i], py[i]
            hits.append(Hit(i, x, y, r))
            if x < canvas.left - r or y < canvas.top - r or x > canvas.right + r or y > canvas.bottom + r:
                continue
            drawn += 1
            if i in selected:  # the selection circle, under the unit (RTS convention)
                _circle(surf, blend(SELECTED, 0.18, MAP_BG), (x, y), r + (5 if u.is_super else 3.5))
                _circle(surf, SELECTED, (x, y), r + (5 if u.is_super else 3.5), 2)
            _circle(surf, TEAM_COLORS[u.team], (x, y), r)
            _circle(surf, blend((0, 0, 0), 0.6, TEAM_COLORS[u.team]), (x, y), r, 1)
            if u.is_super:
                _circle(surf, (244, 241, 222), (x, y), r + 2.2, 2)
            if i == ui.inspect:
                _circle(surf, (255, 255, 255), (x, y), r + (5 if u.is_super else 3.5) + (3 if i in selected else 0), 2)
            frac = clamp(life / (u.max_hp or life), 0.0, 1.0)
            bw = max(10.0, 2 * r + 2)
            bh = 3 if s >= 6 else 2
            bx = x - bw / 2
            by = y - r - bh - (4 if u.is_super else 2.5)
            pygame.draw.rect(surf, (6, 8, 11), (round(bx - 0.5), round(by - 0.5), round(bw + 1), bh + 1))
            pygame.draw.rect(surf, GOOD if frac > 0.6 else WARN if frac > 0.3 else BAD,
                             (round(bx), round(by), max(1, round(bw * frac)), bh))
            if show_ids:
                self.text.draw(surf, str(i), round(r * 0.95), BG, (x, y + 0.5), "center")
            if i in group_of and s >= 4:
                label = str(group_of[i])
                self.text.draw(surf, label, 10, (3, 4, 5), (x + r + 2.5, y + r * 0.6 + 0.5), "midleft")
                self.text.draw(surf, label, 10, SELECTED if i in selected else TEXT, (x + r + 2, y + r * 0.6), "midleft")

        # Order markers: a ring closing on the move target, a red one on the attacked unit.
        now = time.monotonic()
        ui.marks = [m for m in ui.marks if now - m.at < MARKER_S]
        for m in ui.marks:
            fade = 1 - (now - m.at) / MARKER_S
            rr = clamp(0.9 * s, 6, 18) * (0.5 + 1.1 * fade)
            if m.kind == "attack":
                if m.target is None or not 0 <= m.target < n or not hp[m.target] > 0:
                    continue
                _circle(surf, blend((255, 90, 80), fade, MAP_BG), (px[m.target], py[m.target]), rr, 2)
            else:
                mx, my = T.to_screen(m.x + 0.5, m.y + 0.5)
                color = blend(SELECTED, fade, MAP_BG)
                _circle(surf, color, (mx, my), rr, 2)
                c = clamp(0.4 * s, 3, 7)
                pygame.draw.line(surf, color, (mx - c, my), (mx + c, my), 2)
                pygame.draw.line(surf, color, (mx, my - c), (mx, my + c), 2)

        box = ui.drag_box
        if box is not None:
            if box.w > 1 and box.h > 1:
                fill = pygame.Surface(box.size)
                fill.fill(SELECTED)
                fill.set_alpha(20)
                surf.blit(fill, box)
            pygame.draw.rect(surf, blend(SELECTED, 0.9, MAP_BG), box, 1)

        minimap = self._draw_minimap(surf, canvas, model, s, xs, ys, hp) if ui.fit or self.manual else None
        return DrawInfo(T, hits, canvas, drawn, minimap=minimap)

    def _camera_transform(self, canvas: pygame.Rect) -> Transform:
        s = math.exp(self.camera[2])
        return Transform(s, canvas.x + canvas.w / 2 - self.camera[0] * s, canvas.y + canvas.h / 2 - self.camera[1] * s)

    def _apply_camera_ops(self, ui: Controller, canvas: pygame.Rect) -> None:
        """Zoom at a point (keeping the cell under it in place), pan, centre: the camera turns manual."""
        ops, ui.camera_ops = ui.camera_ops, []
        if self.camera is None:
            return
        for op in ops:
            cam = self.camera
            if op.kind == "zoom":
                wx, wy = self._camera_transform(canvas).to_world(op.x, op.y)
                cam[2] = math.log(clamp(math.exp(cam[2]) * op.factor, MIN_SCALE, MAX_SCALE))
                s = math.exp(cam[2])
                cam[0] = wx - (op.x - canvas.x - canvas.w / 2) / s
                cam[1] = wy - (op.y - canvas.y - canvas.h / 2) / s
            elif op.kind == "pan":
                s = math.exp(cam[2])
                cam[0] += op.x / s
                cam[1] += op.y / s
            elif op.kind == "centre":
                cam[0], cam[1] = op.x, op.y
            self.manual = True

    def _draw_map(self, surf: pygame.Surface, canvas: pygame.Rect, model: Model, T: Transform) -> None:
        s = T.s
        x0, y0 = T.to_screen(0, 0)
        x1, y1 = T.to_screen(model.width, model.height)
        area = pygame.Rect(round(x0), round(y0), round(x1 - x0), round(y1 - y0))
        if not area.contains(canvas):
            surf.fill(BG, canvas)
        surf.fill(MAP_BG, area.clip(canvas))
        step = 10 if s * 10 >= 14 else 40
        top, bottom = max(canvas.top, y0), min(canvas.bottom, y1)
        left, right = max(canvas.left, x0), min(canvas.right, x1)
        for g in range(step, max(model.width, model.height), step):
            color = blend((255, 255, 255), 0.07 if g % 40 == 0 else 0.035, MAP_BG)
            if g < model.width:
                x = round(T.ox + g * s)
                if canvas.left <= x <= canvas.right:
                    pygame.draw.line(surf, color, (x, top), (x, bottom))
            if g < model.height:
                y = round(T.oy + g * s)
                if canvas.top <= y <= canvas.bottom:
                    pygame.draw.line(surf, color, (left, y), (right, y))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.25, MAP_BG), area, 2)

    def _draw_minimap(self, surf: pygame.Surface, canvas: pygame.Rect, model: Model, s: float,
                      xs: list[float], ys: list[float], hp: list[int]) -> tuple[float, float, float, float, float] | None:
        w, h = canvas.w, canvas.h
        cx, cy = self.camera[0], self.camera[1]
        view = (cx - w / 2 / s, cy - h / 2 / s, cx + w / 2 / s, cy + h / 2 / s)
        if view[0] <= 0 and view[1] <= 0 and view[2] >= model.width and view[3] >= model.height:
            return None
        size = clamp(min(w, h) * 0.16, 70, 130)
        mw = size * min(1.0, model.width / model.height)
        mh = size * min(1.0, model.height / model.width)
        mx = canvas.right - mw - 12
        my = canvas.bottom - mh - 12
        k = mw / model.width
        box = pygame.Rect(round(mx - 1), round(my - 1), round(mw + 2), round(mh + 2))
        surf.fill((10, 13, 18), box)
        pygame.draw.rect(surf, blend((255, 255, 255), 0.3, BG), box, 1)
        for i in range(len(xs)):
            if hp[i] > 0:
                surf.fill(TEAM_COLORS[model.units[i].team], (round(mx + xs[i] * k - 1), round(my + ys[i] * k - 1), 2, 2))
        clip = surf.get_clip()
        surf.set_clip(box.clip(canvas))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.8, BG),
                         (round(mx + view[0] * k), round(my + view[1] * k), round((view[2] - view[0]) * k), round((view[3] - view[1]) * k)), 1)
        surf.set_clip(clip)
        return (mx, my, mw, mh, k)

    # -- soccer (draw_soccer.js) ---------------------------------------------------------------
    def draw_soccer(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller) -> DrawInfo:
        model = scene.model
        state = scene.state
        width = model.width
        T = soccer_transform(model, canvas)
        s = T.s
        sx = lambda x: T.ox + x * s
        sy = lambda y: T.oy + y * s
        n = len(state["x"])
        xs, ys = blended_positions(scene, 2)
        tick = scene.tick
        surf.blit(self._pitch(model, canvas, T), canvas.topleft)

        flash = None
        for t, events in scene.recent:
            for e in events:
                if e.get("type") == "goal":
                    flash = (e.get("team"), tick - int(e.get("tick", t)))
        flashing = flash is not None and flash[1] < GOAL_FLASH_TICKS
        fade = 1 - flash[1] / GOAL_FLASH_TICKS if flashing else 0.0
        if flashing:  # the goal mouth scored into lights up
            self._goal_mouth(surf, model, T, 1 if flash[0] == 0 else -1, blend((255, 220, 90), 0.25 + 0.6 * fade, BG))

        # Ball actions of the last ticks (across a kick-off, from where the players stood).
        kickoff = any(e.get("type") == "kickoff" for e in scene.cur.get("events") or [])
        prev_state = scene.prev["state"] if scene.prev else state

        def start(uid: int) -> tuple[float, float]:
            if kickoff:
                return sx(prev_state["x"][uid] + 0.5), sy(prev_state["y"][uid] + 0.5)
            return sx(xs[uid]), sy(ys[uid])

        for t, events in scene.recent:
            age = tick - t
            if age >= TRAIL_TICKS:
                continue
            alpha = 0.95 if age == 0 else 0.35 / age
            for e in events:
                uid = e.get("unit")
                if not isinstance(uid, int) or not 0 <= uid < n:
                    continue
                rgb = (150, 205, 255) if e.get("team") == 0 else (255, 175, 165)
                color = blend(rgb, alpha, PITCH[0])
                kind = e.get("type")
                if kind in ("pass", "interception"):
                    to = e.get("to") if kind == "pass" else e.get("by")
                    if not isinstance(to, int) or not 0 <= to < n:
                        continue
                    p1 = start(to)
                    _arrow(surf, start(uid), p1, color, 2, s * 0.25, (6, 4))
                    if kind == "interception":
                        _cross(surf, p1[0], p1[1], s * 0.22, blend((255, 230, 120), alpha, PITCH[0]), 3)
                elif kind == "shot":
                    p0 = start(uid)
                    result = e.get("result")
                    by = e.get("by")
                    if result == "blocked" and isinstance(by, int) and 0 <= by < n:
                        p1 = start(by)
                    else:
                        goal = result == "goal"
                        p1 = (sx(width + (0.6 if goal else 0)) if e.get("team") == 0 else sx(-0.6 if goal else 0), p0[1])
                    shot_color = blend((255, 220, 90), alpha, PITCH[0]) if result == "goal" else color
                    _arrow(surf, p0, p1, shot_color, 3, s * 0.35, (4, 4) if result == "out_of_range" else ())
                    if result != "goal" and result:
                        self.text.draw(surf, str(result).replace("_", " "), 12, blend((255, 255, 255), alpha, PITCH[0]),
                                       (p1[0], p1[1] - s * 0.45), "center")
                elif kind in ("tackle", "steal") and age == 0:
                    target = e.get("target") if kind == "tackle" else e.get("from")
                    if isinstance(target, int) and 0 <= target < n:
                        p1 = start(target)
                        _burst(surf, p1[0], p1[1], s * 0.5, blend((255, 230, 120), alpha, PITCH[0]))

        # Players, with their ids; a player's own team also shows its pass keys (1..N) and the
        # controlled player's marker.
        seat = scene.side
        me = controlled_player(model, state, seat, ui.chosen) if seat is not None else None
        team = sorted(model.team_units(seat)) if seat is not None else []
        r = soccer_radius(s)
        hits: list[Hit] = []
        holder = state.get("ball_holder")
        for i in range(n):
            u = model.units[i]
            x, y = sx(xs[i]), sy(ys[i])
            hits.append(Hit(i, x, y, r))
            _circle(surf, TEAM_COLORS[u.team], (x, y), r)
            _circle(surf, blend((0, 0, 0), 0.55, TEAM_COLORS[u.team]), (x, y), r, 2)
            if i == holder:
                _circle(surf, blend((255, 255, 255), 0.85, PITCH[0]), (x, y), r + 3, 2)
            if i == ui.inspect and seat is None:
                _dashed_circle(surf, SELECT_YELLOW, (x, y), r + 7, 5, 3)
            self.text.draw(surf, str(i), round(r * 0.95), BG, (x, y + 1), "center")
            if seat is not None and u.team == seat:
                if i == me:
                    _circle(surf, CONTROLLED, (x, y), r + 5.5, 3)
                    t = clamp(r * 0.45, 5, 14)
                    top = y - r - 9
                    pygame.draw.polygon(surf, CONTROLLED, [(x, top), (x - t, top - t * 1.3), (x + t, top - t * 1.3)])
                side = -1 if u.team == 0 else 1
                self._keycap(surf, str(team.index(i) + 1), x + side * r * 0.8, y + r * 0.8, clamp(r * 0.55, 11, 18), i == me)

        # The ball: at its holder, gliding from the previous holder on a pass.
        if isinstance(holder, int) and 0 <= holder < n:
            side = 1 if model.units[holder].team == 0 else -1
            bx, by = xs[holder] + side * 0.3, ys[holder] + 0.25
            prev_holder = scene.prev["state"].get("ball_holder") if scene.prev else None
            a = 1.0 if kickoff else scene.alpha
            if scene.prev and a < 1 and isinstance(prev_holder, int) and prev_holder != holder and 0 <= prev_holder < n:
                pside = 1 if model.units[prev_holder].team == 0 else -1
                bpx = scene.prev["state"]["x"][prev_holder] + 0.5 + pside * 0.3
                bpy = scene.prev["state"]["y"][prev_holder] + 0.75
                bx, by = bpx + (bx - bpx) * a, bpy + (by - bpy) * a
            br = clamp(s * 0.15, 3, 14)
            _circle(surf, (255, 255, 255), (sx(bx), sy(by)), br)
            _circle(surf, (17, 17, 17), (sx(bx), sy(by)), br, 2)

        if flashing:
            # A tint of the scoring side's colour: dst * (1 - a) + colour * a, in two blend fills.
            a = 0.18 * fade
            color = TEAM_COLORS[flash[0]] if flash[0] in (0, 1) else (255, 255, 255)
            keep = round(255 * (1 - a))
            surf.fill((keep, keep, keep), canvas, special_flags=pygame.BLEND_RGB_MULT)
            surf.fill(tuple(round(c * a) for c in color), canvas, special_flags=pygame.BLEND_RGB_ADD)
            text = self._goal_text(round(clamp(canvas.h * 0.16, 28, 120)), flash[0])
            text.set_alpha(round(255 * fade))
            surf.blit(text, text.get_rect(center=(canvas.centerx, canvas.y + canvas.h * 0.2)))
        return DrawInfo(T, hits, canvas, n)

    # -- the generic scene (draw_scene.js) ------------------------------------------------------
    def draw_scene(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller) -> DrawInfo:
        """The kit's scene description (arena/games/kit.py, "Scenes"): grid, rects, units as discs."""
        model, state = scene.model, scene.state
        assert model is not None and state is not None, "draw is called with a model and a frame"
        spec = model.kit["scene"]
        fields = spec["units"]
        width, height = max(1, int(spec.get("width") or 1)), max(1, int(spec.get("height") or 1))
        margin = SCENE_MARGIN_CELLS
        s = min(canvas.w / (width + 2 * margin), canvas.h / (height + 2 * margin))
        T = Transform(s, canvas.x + canvas.w / 2 - width / 2 * s, canvas.y + canvas.h / 2 - height / 2 * s)
        surf.fill(BG, canvas)
        field = pygame.Rect(round(T.ox), round(T.oy), round(width * s), round(height * s))
        surf.fill(css_rgb(spec.get("ground"), BG), field)
        for rect in spec.get("rects") or []:
            area = pygame.Rect(round(T.ox + rect["x"] * s), round(T.oy + rect["y"] * s), round(rect["w"] * s), round(rect["h"] * s))
            rgb, alpha = css_rgba(rect.get("color"))
            surf.fill(blend(rgb, alpha, css_rgb(spec.get("ground"), BG)), area)
        grid = blend((255, 255, 255), 0.08, css_rgb(spec.get("ground"), BG))
        for x in range(1, width):
            pygame.draw.line(surf, grid, (round(T.ox + x * s), field.top), (round(T.ox + x * s), field.bottom))
        for y in range(1, height):
            pygame.draw.line(surf, grid, (field.left, round(T.oy + y * s)), (field.right, round(T.oy + y * s)))
        pygame.draw.rect(surf, blend((255, 255, 255), 0.45, BG), field, 2)
        for rect in spec.get("rects") or []:
            if rect.get("label"):
                center = (T.ox + (rect["x"] + rect["w"] / 2) * s, T.oy + (rect["y"] + rect["h"] / 2) * s)
                self.text.draw(surf, str(rect["label"]), round(clamp(s * 0.4, 10, 22)), MUTED, center, "center")

        xs, ys = (list(v) for v in _blend_fields(scene, fields["x"], fields["y"]))
        alive = state.get(fields["alive"]) if fields.get("alive") else None
        marker = state.get(fields["marker"]) if fields.get("marker") else None
        marked = set(marker) if isinstance(marker, list) else ({marker} if isinstance(marker, int) else set())
        r = clamp(s * 0.36, 5, 40)
        hits: list[Hit] = []
        for i, (cx, cy) in enumerate(zip(xs, ys)):
            team = model.units[i].team if i < len(model.units) else 0
            color = TEAM_COLORS[team] if team in (0, 1) else TEXT
            px, py = T.to_screen(cx, cy)
            hits.append(Hit(i, px, py, r))
            if alive is not None and not alive[i]:
                faint = blend(color, 0.45, css_rgb(spec.get("ground"), BG))
                _circle(surf, faint, (px, py), r * 0.8, 2)
                _cross(surf, px, py, r * 0.5, faint, 2)
            else:
                _circle(surf, color, (px, py), r)
                _circle(surf, blend((0, 0, 0), 0.55, color), (px, py), r, 2)
                index = model.units[i].index if i < len(model.units) else i
                self.text.draw(surf, str(index + 1), round(r * 0.95), BG, (px, py + 1), "center")
            if i in marked:
                _circle(surf, (230, 230, 230), (px, py), r + 3, 2)
            if i == ui.inspect:
                _dashed_circle(surf, SELECT_YELLOW, (px, py), r + 7, 5, 3)
        return DrawInfo(T, hits, canvas, len(hits))

    def _keycap(self, surf: pygame.Surface, text: str, x: float, y: float, size: float, bright: bool) -> None:
        """A player's pass key: a small key cap at its lower side (draw_soccer.js keycap)."""
        w = h = size * 1.15
        rect = pygame.Rect(round(x - w / 2), round(y - h / 2 + size * 0.2), round(w), round(h))
        pygame.draw.rect(surf, CONTROLLED if bright else (244, 241, 222), rect, border_radius=max(1, round(size * 0.22)))
        pygame.draw.rect(surf, (40, 40, 36), rect, 1, border_radius=max(1, round(size * 0.22)))
        self.text.draw(surf, text, round(size * 0.85), BG, (rect.centerx, rect.centery + 1), "center")

    def _pitch(self, model: Model, canvas: pygame.Rect, T: Transform) -> pygame.Surface:
        """The field without players, drawn once per window size (narrow fills are slow in SDL)."""
        key = (id(model), canvas.size)
        if self._pitch_key == key and self._pitch_surface is not None:
            return self._pitch_surface
        layer = pygame.Surface(canvas.size)
        layer.fill(BG)
        L = Transform(T.s, T.ox - canvas.x, T.oy - canvas.y)
        s, width, height = L.s, model.width, model.height
        sx = lambda x: L.ox + x * s
        sy = lambda y: L.oy + y * s
        for x in range(width):
            x0, x1 = round(sx(x)), round(sx(x + 1))
            layer.fill(PITCH[(x // 2) % 2], (x0, round(sy(0)), x1 - x0, round(height * s)))
        grid = blend((255, 255, 255), 0.07, PITCH[0])
        for x in range(1, width):
            pygame.draw.line(layer, grid, (round(sx(x)), sy(0)), (round(sx(x)), sy(height)))
        for y in range(1, height):
            pygame.draw.line(layer, grid, (sx(0), round(sy(y))), (sx(width), round(sy(y))))
        line = blend((255, 255, 255), 0.55, PITCH[0])
        pygame.draw.rect(layer, line, (round(sx(0)), round(sy(0)), round(width * s), round(height * s)), 2)
        pygame.draw.line(layer, line, (sx(width / 2), sy(0)), (sx(width / 2), sy(height)), 2)
        pygame.draw.aacircle(layer, line, (sx(width / 2), sy(height / 2)), min(height / 4, width / 6) * s, 2)
        # Goal mouths: west is team 0's (it attacks east), east is team 1's.
        for side in (-1, 1):
            self._goal_mouth(layer, model, L, side, blend((255, 255, 255), 0.08, BG))
        self._pitch_key, self._pitch_surface = key, layer.convert() if pygame.display.get_surface() else layer
        return self._pitch_surface

    @staticmethod
    def _goal_mouth(surf: pygame.Surface, model: Model, T: Transform, side: int, fill: Color) -> None:
        s = T.s
        g0, g1 = model.goal_rows
        defender = 0 if side < 0 else 1
        gx = T.ox + (-0.9 if side < 0 else model.width) * s
        gy = T.oy + g0 * s
        gw, gh = 0.9 * s, (g1 - g0 + 1) * s
        surf.fill(fill, (round(gx), round(gy), round(gw), round(gh)))
        net = blend((255, 255, 255), 0.15, fill)
        for k in range(1, (g1 - g0 + 1) * 3):
            yy = round(gy + k * s / 3)
            pygame.draw.line(surf, net, (gx, yy), (gx + gw, yy))
        line_x = gx + gw if side < 0 else gx
        back_x = gx if side < 0 else gx + gw
        pygame.draw.lines(surf, TEAM_COLORS[defender], False, [(line_x, gy), (back_x, gy), (back_x, gy + gh), (line_x, gy + gh)], 3)

    def _goal_text(self, px: int, team: Any) -> pygame.Surface:
        key = (px, team)
        if self._goal_key != key or self._goal_surface is None:
            color = TEAM_COLORS[team] if team in (0, 1) else (255, 255, 255)
            shadow = self.text.font(px).render("GOAL!", True, (0, 0, 0))
            front = self.text.font(px).render("GOAL!", True, color)
            layer = pygame.Surface((front.get_width() + 8, front.get_height() + 8), pygame.SRCALPHA)
            shadow.set_alpha(150)
            for dx, dy in ((-3, 0), (3, 0), (0, -3), (0, 3), (-2, -2), (2, 2), (-2, 2), (2, -2)):
                layer.blit(shadow, (4 + dx, 4 + dy))
            layer.blit(front, (4, 4))
            self._goal_key, self._goal_surface = key, layer
        return self._goal_surface

    # -- overlays and HUD (hud.js, view.html, style.css) ---------------------------------------
    def _pill(self, surf: pygame.Surface, text: str, center: tuple[float, float], color: Sequence[int],
              border: Sequence[int], px: int = 15, radius: int | None = None, pad: tuple[int, int] = (36, 14)) -> pygame.Rect:
        label = self.text.render(text, px, color)
        rect = label.get_rect(center=(round(center[0]), round(center[1]))).inflate(*pad)
        r = rect.h // 2 if radius is None else radius
        pygame.draw.rect(surf, (15, 19, 26), rect, border_radius=r)
        pygame.draw.rect(surf, border, rect, 1, border_radius=r)
        surf.blit(label, label.get_rect(center=rect.center))
        return rect

    def draw_overlays(self, surf: pygame.Surface, canvas: pygame.Rect, scene: Scene, ui: Controller) -> None:
        outcome = scene.state.get("outcome") if scene.state else None
        if outcome is None and scene.result is not None:
            r = scene.result
            outcome = {"winner": r.get("winner"), "score": r.get("score"), "reason": r.get("end_reason")}
        if outcome:  # the banner
            words = [winner_text(outcome.get("winner")), score_text(outcome.get("score"))]
            if outcome.get("reason"):
                words.append("· " + str(outcome["reason"]).replace("_", " "))
            winner = outcome.get("winner")
            color = TEAM_COLORS[winner] if winner in (0, 1) else TEXT
            rect = self._pill(surf, " ".join(w for w in words if w), (canvas.centerx, canvas.y + 30), color,
                              color if winner in (0, 1) else BORDER)
            if scene.result is not None:
                replay = scene.result.get("replay")
                note = "match over · Esc to close" + (f" · replay {os.path.basename(str(replay))}" if replay else "")
                self.text.draw(surf, note, 12, MUTED, (canvas.centerx, rect.bottom + 12), "center")
        if scene.paused and not outcome:
            text = "PAUSED · P to resume" if scene.side is not None else "PAUSED by the player"
            self._pill(surf, text, canvas.center, WARN, WARN, 20, radius=8, pad=(52, 20))
        if scene.error:
            self._pill(surf, scene.error[:140], (canvas.centerx, canvas.centery + 60), (255, 208, 203), BAD, 13, radius=6)
        # Toasts, bottom left, newest last.
        now = time.monotonic()
        ui.toasts = [t for t in ui.toasts if now - t.at < TOAST_S]
        y = canvas.bottom - 12
        for toast in reversed(ui.toasts):
            color, border = ((255, 208, 203), BAD) if toast.kind == "error" else ((216, 255, 224), (47, 107, 69))
            label = self.text.render(toast.text[:120], 13, color)
            rect = pygame.Rect(canvas.x + 12, y - label.get_height() - 12, label.get_width() + 24, label.get_height() + 12)
            pygame.draw.rect(surf, (19, 24, 32), rect, border_radius=6)
            pygame.draw.rect(surf, border, rect, 1, border_radius=6)
            surf.blit(label, (rect.x + 12, rect.y + 6))
            y = rect.y - 6

    def draw_top(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, (rect.left, rect.bottom - 1), (rect.right, rect.bottom - 1))
        cy = rect.centery
        x = 16
        pygame.draw.polygon(surf, ACCENT, [(x + 5, cy - 6), (x + 11, cy), (x + 5, cy + 6), (x - 1, cy)])
        x = self.text.draw(surf, "Arena", 16, TEXT, (x + 18, cy), "midleft").right + 12
        playing = scene.side is not None
        label = self.text.render("PLAYING" if playing else "LIVE", 11, (216, 255, 224) if playing else (255, 217, 216))
        box = pygame.Rect(x, cy - 10, label.get_width() + 30, 20)
        pygame.draw.rect(surf, (31, 92, 51) if playing else (122, 31, 36), box, border_radius=4)
        gx = box.x + 11
        if playing:
            pygame.draw.polygon(surf, CONTROLLED, [(gx - 3, cy - 4), (gx + 4, cy), (gx - 3, cy + 4)])
        else:
            _circle(surf, (255, 107, 107), (gx, cy), 3.5)
        surf.blit(label, label.get_rect(midleft=(box.x + 20, cy)))
        x = box.right + 12
        model = scene.model
        if model is not None:
            x = self.text.draw(surf, f"{model.game} · {model.header.get('scenario') or ''}", 15, TEXT, (x, cy), "midleft").right + 14
            if scene.side in (0, 1):
                x = self.text.draw(surf, "you play ", 13, MUTED, (x, cy), "midleft").right
                self.text.draw(surf, TEAM_NAMES[scene.side].upper(), 13, TEAM_COLORS[scene.side], (x, cy), "midleft")
        right = rect.right - 16
        if model is not None and scene.cur is not None:
            tick = f"tick {scene.tick}" + (f" / {model.max_ticks}" if model.max_ticks else "")
            right = self.text.draw(surf, tick, 15, TEXT, (right, cy), "midright").left - 16
        if scene.paused:
            right = self.text.draw(surf, "paused", 13, WARN, (right, cy), "midright").left - 16
        status = scene.status
        if status:
            r = self.text.draw(surf, status, 12, BAD if status == "closed" else MUTED, (right, cy), "midright")
            if status in ("live", "connecting", "reconnecting"):
                _circle(surf, GOOD if status == "live" else WARN, (r.left - 8, cy), 3.5)

    def draw_bottom(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, rect.topleft, rect.topright)
        model = scene.model
        text = HELP_LINE["watch"] if scene.side is None or model is None else HELP_LINE.get(str(model.controls), "")
        if scene.side is None and model is not None and model.view == "pitch":
            text = "click: inspect a player · Esc quit"
        self.text.draw(surf, text, 12, MUTED, (14, rect.centery), "midleft")

    def draw_panel(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene, ui: Controller) -> None:
        surf.fill(BAR_BG, rect)
        pygame.draw.line(surf, BORDER, rect.topleft, rect.bottomleft)
        model = scene.model
        if model is None:
            return
        x0, x1 = rect.x + 14, rect.right - 14
        y = rect.y + 12
        state = scene.state
        # Scoreboard.
        alive, total, hp, max_hp = [0, 0], [0, 0], [0, 0], [0, 0]
        if state is not None and model.has_hp:
            for u in model.units:
                total[u.team] += 1
                max_hp[u.team] += u.max_hp
                if state["hp"][u.id] > 0:
                    alive[u.team] += 1
                    hp[u.team] += state["hp"][u.id]
        score = (state or {}).get("score") or [0, 0]
        for t in (0, 1):
            _circle(surf, TEAM_COLORS[t], (x0 + 6, y + 10), 6)
            nx = self.text.draw(surf, TEAM_NAMES[t], 15, TEAM_COLORS[t], (x0 + 20, y + 10), "midleft").right + 6
            value = f"{alive[t]} / {total[t]}" if model.has_hp else str(score[t])
            vr = self.text.draw(surf, value, 18, TEXT, (x1, y + 10), "midright")
            spec = self.text.fit(model.teams[t] if t < len(model.teams) else "", 12, vr.left - 8 - nx)
            self.text.draw(surf, spec, 12, MUTED, (nx, y + 11), "midleft")
            if model.has_hp:
                bar = pygame.Rect(x0 + 20, y + 25, x1 - x0 - 20 - 70, 4)
                pygame.draw.rect(surf, (34, 42, 53), bar, border_radius=2)
                if max_hp[t]:
                    pygame.draw.rect(surf, TEAM_COLORS[t], (bar.x, bar.y, round(bar.w * hp[t] / max_hp[t]), bar.h), border_radius=2)
                self.text.draw(surf, f"{hp[t]} hp", 12, MUTED, (x1, y + 27), "midright")
            else:
                self.text.draw(surf, model.team_notes[t], 12, MUTED, (x1, y + 27), "midright")
            y += 46
        y = self._rule(surf, rect, y)
        if scene.side is not None:
            y = self._play_panel(surf, x0, x1, y, scene, ui)
            y = self._rule(surf, rect, y)
        if model.view == "squads":  # the camera's options
            for label, on, hx in (("fit to units (F)", ui.fit, 0), ("range circles (R)", ui.ranges, 150)):
                box = pygame.Rect(x0 + hx, y, 14, 14)
                if on:
                    pygame.draw.rect(surf, ACCENT, box, border_radius=3)
                    pygame.draw.lines(surf, (255, 255, 255), False, [(box.x + 3, box.y + 7), (box.x + 6, box.y + 10), (box.x + 11, box.y + 4)], 2)
                else:
                    pygame.draw.rect(surf, PANEL_2, box, border_radius=3)
                    pygame.draw.rect(surf, (74, 86, 104), box, 1, border_radius=3)
                self.text.draw(surf, label, 13, TEXT, (box.right + 7, box.centery), "midleft")
            y = self._rule(surf, rect, y + 24)
        y = self._selection(surf, x0, x1, y, scene, ui)
        y = self._rule(surf, rect, y)
        if scene.stats and rect.bottom - y > 200:
            y = self._heading(surf, "DECISION TIME", x0, y)
            cols = (x1 - 130, x1 - 65, x1)
            for label, cx in zip(("mean", "max", "faults"), cols):
                self.text.draw(surf, label, 12, MUTED, (cx, y), "topright")
            y += 18
            for t, row in enumerate(scene.stats[:2]):
                _circle(surf, TEAM_COLORS[t], (x0 + 4, y + 7), 4)
                self.text.draw(surf, TEAM_NAMES[t], 12, TEXT, (x0 + 14, y), "topleft")
                for key, cx in zip(("decision_ms_mean", "decision_ms_max"), cols):
                    v = row.get(key) if isinstance(row, dict) else None
                    text = f"{v:.{2 if v < 10 else 1}f} ms" if isinstance(v, (int, float)) else "–"
                    self.text.draw(surf, text, 12, TEXT, (cx, y), "topright")
                faults = row.get("faults") if isinstance(row, dict) else None
                self.text.draw(surf, "–" if faults is None else str(faults), 12, TEXT, (cols[2], y), "topright")
                y += 18
            y = self._rule(surf, rect, y + 4)
        y = self._heading(surf, "EVENTS", x0, y)
        self._feed(surf, pygame.Rect(x0, y, x1 - x0, rect.bottom - y - 6), scene)

    def _play_panel(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene, ui: Controller) -> int:
        """'You play BLUE', the controls (F1 hides them) and the groups / control line (view.html play-panel)."""
        model, seat = scene.model, scene.side
        key = (model.controls, seat, ui.show_help, x1 - x0)
        if self._help_key != key or self._help_surface is None:
            self._help_key, self._help_surface = key, self._help_block(model.controls, seat, ui.show_help, x1 - x0)
        surf.blit(self._help_surface, (x0, y))
        y += self._help_surface.get_height()
        if model.controls == "orders" and scene.state is not None:
            groups = [(d, [u for u in ids if scene.state["hp"][u] > 0]) for d, ids in sorted(ui.groups.items())]
            groups = [(d, ids) for d, ids in groups if ids]
            status = "groups: " + ", ".join(f"{d} ({len(ids)})" for d, ids in groups) if groups else ""
        elif model.controls == "avatar" and scene.state is not None:
            team = sorted(model.team_units(seat))
            status = ("control: auto (nearest the ball)" if ui.chosen not in team
                      else f"control: player {team.index(ui.chosen) + 1} (E: auto)")
        else:
            status = ""
        if status:
            self.text.draw(surf, status, 12, MUTED, (x0, y))
            y += 18
        return y + 2

    def _help_block(self, controls: str | None, seat: int, show: bool, width: int) -> pygame.Surface:
        """'You play BLUE' and the controls with key caps, drawn once."""
        lines = HELP.get(str(controls), []) if show else []
        wraps = [self._wrap_words(what, 12, width - 96) for _, what in lines]
        height = 26 + 18 + sum(19 + 15 * (len(w) - 1) for w in wraps) + (2 if show else 0)
        block = pygame.Surface((width, height))
        block.fill(BAR_BG)
        x = self.text.draw(block, "You play ", 15, TEXT, (0, 0)).right
        self.text.draw(block, TEAM_NAMES[seat].upper(), 15, TEAM_COLORS[seat], (x, 0))
        self.text.draw(block, "CONTROLS" + ("" if show else "  (F1 shows them)"), 11, MUTED, (0, 26))
        y = 44
        for (keys, _), wrapped in zip(lines, wraps):
            kx = 0
            for part in re.split(r"(\s*/\s*|,\s*)", keys):
                if not part:
                    continue
                if re.fullmatch(r"[\s/,]+", part):
                    kx = self.text.draw(block, part, 11, MUTED, (kx, y + 1)).right
                    continue
                label = self.text.render(part, 10, TEXT)
                cap = pygame.Rect(kx, y, max(18, label.get_width() + 10), 16)
                pygame.draw.rect(block, PANEL_2, cap, border_radius=4)
                pygame.draw.rect(block, (58, 70, 87), cap, 1, border_radius=4)
                pygame.draw.line(block, (58, 70, 87), (cap.x + 2, cap.bottom), (cap.right - 3, cap.bottom))
                block.blit(label, label.get_rect(center=cap.center))
                kx = cap.right + 2
            for k, line in enumerate(wrapped):
                self.text.draw(block, line, 12, TEXT, (96, y + 1 + 15 * k))
            y += 19 + 15 * (len(wrapped) - 1)
        return block.convert() if pygame.display.get_surface() is not None else block

    def _rule(self, surf: pygame.Surface, rect: pygame.Rect, y: int) -> int:
        pygame.draw.line(surf, BORDER, (rect.x + 1, y), (rect.right, y))
        return y + 12

    def _heading(self, surf: pygame.Surface, text: str, x: int, y: int) -> int:
        self.text.draw(surf, text, 11, MUTED, (x, y))
        return y + 22

    def _rows(self, surf: pygame.Surface, rows: list[tuple[str, str]], x0: int, x1: int, y: int) -> int:
        room = x1 - (x0 + 74)
        for k, v in rows:
            self.text.draw(surf, k, 13, MUTED, (x0, y))
            self.text.draw(surf, self.text.fit(v, 13, room), 13, TEXT, (x0 + 74, y))
            y += 19
        return y

    def _selection(self, surf: pygame.Surface, x0: int, x1: int, y: int, scene: Scene, ui: Controller) -> int:
        """SELECTED: the inspected unit (hud.js updateSelection), a squad (updateSquad), or for a
        soccer seat the controlled player."""
        model, state = scene.model, scene.state
        y = self._heading(surf, "SELECTED", x0, y)
        if state is None:
            return y
        n = len(state["x"])
        living = [u for u in ui.selected if 0 <= u < n and state["hp"][u] > 0] if model.has_hp else []
        uid = ui.inspect if ui.inspect is not None and 0 <= ui.inspect < n else None
        if uid is None and model.controls == "avatar" and scene.side is not None:
            uid = controlled_player(model, state, scene.side, ui.chosen)
        if uid is not None and not (len(living) > 1 and model.units[uid].team == scene.side):
            u = model.units[uid]
            _circle(surf, TEAM_COLORS[u.team], (x0 + 5, y + 8), 5)
            title = model.unit_name(uid)
            if model.controls == "avatar" and scene.side == u.team:
                title += "  · you" if uid == controlled_player(model, state, scene.side, ui.chosen) else ""
            self.text.draw(surf, title, 14, TEXT, (x0 + 16, y))
            y += 24
            rows = [("id", str(uid)), ("team", f"{TEAM_NAMES[u.team]} ({model.teams[u.team] or '?'})")]
            if model.has_hp:
                life = state["hp"][uid]
                rows += [("type", u.kind.replace("_", " ")),
                         ("hp", f"{life} / {u.max_hp}" if life > 0 else f"dead (0 / {u.max_hp})"),
                         ("cooldown", str(state["cooldown"][uid])), ("range", f"{u.range:g}")]
            else:
                rows.append(("ball", "has the ball" if state.get("ball_holder") == uid else "–"))
            rows.append(("position", f"({state['x'][uid]}, {state['y'][uid]})"))
            return self._rows(surf, rows, x0, x1, y) + 4
        if len(living) > 1:
            units = [model.units[u] for u in living]
            kinds = sorted({u.kind.replace("_", " ") for u in units})
            _circle(surf, TEAM_COLORS[units[0].team], (x0 + 5, y + 8), 5)
            self.text.draw(surf, f"{len(living)} {kinds[0] if len(kinds) == 1 else 'unit'}s selected", 14, TEXT, (x0 + 16, y))
            y += 24
            self.text.draw(surf, "hp", 13, MUTED, (x0, y))
            self.text.draw(surf, f"{sum(state['hp'][u] for u in living)} / {sum(u.max_hp for u in units)}", 13, TEXT, (x0 + 74, y))
            y += 19
            self.text.draw(surf, "ids", 13, MUTED, (x0, y))
            for line in self._wrap_words(", ".join(str(u) for u in living), 13, x1 - x0 - 74):
                self.text.draw(surf, line, 13, TEXT, (x0 + 74, y))
                y += 19
            return y + 4
        hint = "drag a box or click your marines" if scene.side is not None and model.controls == "orders" else "click a unit"
        self.text.draw(surf, hint, 13, MUTED, (x0, y))
        return y + 26

    def _wrap_words(self, text: str, px: int, width: int) -> list[str]:
        out, line = [], ""
        for word in text.split(" "):
            trial = f"{line} {word}" if line else word
            if line and self.text.width(trial, px) > width:
                out.append(line)
                line = word
            else:
                line = trial
        if line:
            out.append(line)
        return out

    def _feed_line(self, line: FeedLine, width: int) -> pygame.Surface:
        """One feed line, wrapped to `width`, as one opaque surface (a blit per line, not per word)."""
        key = (line.tick, width, line.kind + "|" + line.text)
        cached = self._feed_rows.get(key)
        if cached is not None:
            return cached
        if len(self._feed_rows) > 2000:
            self._feed_rows.clear()
        px = 12
        base = GOLD if line.kind == "goal" else WARN if line.kind in ("team_fault", "forfeit", "invalid_action", "team_disabled") else TEXT
        tokens: list[tuple[str, Color]] = [(f"tick {line.tick}", MUTED), (": ", base)]
        for text, team in line.parts:
            color = TEAM_COLORS[team] if team in (0, 1) else base
            tokens += [(w, color) for w in re.split(r"(?<= )", text) if w]
        rows: list[list[tuple[pygame.Surface, int]]] = []
        row: list[tuple[pygame.Surface, int]] = []
        x = 0
        for word, color in tokens:
            word_surf = self.text.render(word, px, color)
            if row and x + word_surf.get_width() > width:
                rows.append(row)
                row, x = [], 0
                if word == " ":
                    continue
            row.append((word_surf, x))
            x += word_surf.get_width()
        if row:
            rows.append(row)
        out = pygame.Surface((max(1, width), 16 * len(rows)))
        out.fill(BAR_BG)
        for k, row in enumerate(rows):
            for word_surf, wx in row:
                out.blit(word_surf, (wx, 16 * k))
        if pygame.display.get_surface() is not None:
            out = out.convert()
        self._feed_rows[key] = out
        return out

    def _feed(self, surf: pygame.Surface, rect: pygame.Rect, scene: Scene) -> None:
        y = rect.y
        clip = surf.get_clip()
        surf.set_clip(rect)
        for line in scene.feed:
            if y > rect.bottom:
                break
            indent, bar = 0, None
            if line.kind == "death" and line.team in (0, 1):
                bar, indent = TEAM_COLORS[1 - line.team], 8
            body = self._feed_line(line, rect.w - indent)
            surf.blit(body, (rect.x + indent, y + 3))
            top = y
            y += body.get_height() + 6
            if bar is not None:
                pygame.draw.line(surf, bar, (rect.x, top + 1), (rect.x, y - 3), 2)
            pygame.draw.line(surf, FEED_RULE, (rect.x, y - 1), (rect.right, y - 1))
        surf.set_clip(clip)


# -- the window ---------------------------------------------------------------------------------
class Client:
    """The window: `step()` handles pending events and draws one frame; `run()` loops."""

    def __init__(self, source: Any, *, size: tuple[int, int] = (1280, 800), fps: float = 60,
                 title: str = "Arena", surface: pygame.Surface | None = None):
        pygame.display.init()
        pygame.font.init()
        if surface is None:
            surface = pygame.display.set_mode(size, pygame.RESIZABLE)
            pygame.display.set_caption(title)
            self._own_display = True
        else:
            self._own_display = False
        self.screen = surface
        self.source = source
        self.sink: FrameSink = source.sink
        self.controller = Controller()
        self.renderer = Renderer()
        self.clock = pygame.time.Clock()
        self.fps = fps
        self.frames = 0
        self.sent: deque[dict[str, Any]] = deque(maxlen=1000)
        """The commands sent, newest last (for tests and debugging)."""
        self.render_ms: deque[float] = deque(maxlen=600)
        w, h = surface.get_size()
        self.info = DrawInfo(None, [], layout(w, h).canvas)
        self.scene: Scene | None = None
        self._last = time.perf_counter()
        self._note_seq = 0
        self._status = ""

    @property
    def side(self) -> int | None:
        return self.source.side if getattr(self.source, "mode", "play") == "play" else None

    def context(self, scene: Scene) -> InputContext:
        hits = self.info.hits
        if not hits and scene.model is not None and scene.state is not None and self.info.transform is not None:
            hits = hits_from_state(scene.model, scene.state, self.info.transform)
        return InputContext(scene.model, scene.state, self.info.transform, hits, self.info.canvas, self.side, scene.paused,
                            self.info.minimap)

    def _send(self, commands: list[dict[str, Any]]) -> None:
        for command in commands:
            self.sent.append(command)
            self.source.send(command)

    def step(self) -> bool:
        """One frame; False once the window should close."""
        if self._own_display:
            self.screen = pygame.display.get_surface() or self.screen
        self.source.poll()
        scene = self.sink.scene()
        scene.side = self.side
        ctx = self.context(scene)
        if scene.note_seq != self._note_seq:  # a server error message: a toast
            self._note_seq = scene.note_seq
            if scene.note:
                self.controller.toast(f"server: {scene.note}")
        if scene.status == "live" and self._status == "reconnecting":
            self._send(self.controller.resync(ctx))
        self._status = scene.status
        for event in pygame.event.get():
            self._send(self.controller.handle(event, ctx))
        if self.controller.quit:
            return False
        now = time.perf_counter()
        dt, self._last = now - self._last, now
        self.scene = scene
        self.info = self.renderer.draw(self.screen, scene, self.controller, dt)
        self.render_ms.append(self.info.render_ms)
        if self._own_display:
            pygame.display.flip()
        self.frames += 1
        if self.fps:
            self.clock.tick(self.fps)
        return True

    def run(self, max_frames: int | None = None, until: Callable[[Client], bool] | None = None) -> None:
        while self.step():
            if max_frames is not None and self.frames >= max_frames:
                return
            if until is not None and until(self):
                return

    def screenshot(self, path: str | os.PathLike[str]) -> None:
        pygame.image.save(self.screen, str(path))

    def close(self) -> None:
        if self._own_display:
            pygame.display.quit()


def _parse_size(size: str | tuple[int, int]) -> tuple[int, int]:
    if isinstance(size, tuple):
        return size
    m = re.fullmatch(r"\s*(\d{2,5})\s*[xX]\s*(\d{2,5})\s*", size)
    if not m:
        raise ArenaError(f"--size is WIDTHxHEIGHT, got {size!r}")
    return int(m.group(1)), int(m.group(2))


def play_local(game: str, scenario: str | None = None, vs: str = "scripted", *, side: int = 0,
               ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
               seed: int | None = None, replay_dir: str | os.PathLike[str] | None = "runs/replays",
               size: str | tuple[int, int] = (1280, 800), fps: float = 60, max_frames: int | None = None,
               until: Callable[[Client], bool] | None = None) -> dict[str, Any] | None:
    """Play a local match in a window; returns the result (with ``"replay"``), None if it never ran."""
    source = LocalSource.create(game, scenario, vs, side=side, ticks_per_second=ticks_per_second, assist=assist,
                                name=name, seed=seed, replay_dir=replay_dir)
    client = Client(source, size=_parse_size(size), fps=fps, title=f"Arena · {game} {scenario or ''} · you vs {vs}")
    source.start()
    try:
        client.run(max_frames=max_frames, until=until)
    finally:
        source.close("human quit")
        client.close()
    if source.exception is not None:
        raise source.exception
    return source.result


def play_remote(url: str, *, size: str | tuple[int, int] = (1280, 800), fps: float = 60,
                max_frames: int | None = None, until: Callable[[Client], bool] | None = None) -> tuple[dict[str, Any] | None, str | None]:
    """Join a server seat (or watch) in a window; returns (the result if the match ended, the last error)."""
    source = RemoteSource(url)
    client = Client(source, size=_parse_size(size), fps=fps, title=f"Arena · {source.mode} · {url}")
    source.start()
    try:
        client.run(max_frames=max_frames, until=until)
    finally:
        source.close()
        client.close()
    return source.result, source.sink.error
