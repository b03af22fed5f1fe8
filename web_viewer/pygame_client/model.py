"""The client's model of a match: the facts fixed by its header and its game kit's client model
(`Model`), and the store both sources feed (`FrameSink`), read by the window as `Scene` snapshots.

No pygame and no drawing: the layers above read these.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from arena.games.kit import FeedLine, unit_name
from arena.games.kit import describe_events as kit_describe_events
from web_viewer.hub import client_model
from web_viewer.pygame_client.look import clamp

RECENT_TICKS = 30
"""The ticks of events kept for drawing (shot trails, fresh deaths, goal flashes)."""
FEED_LINES = 80
DEFAULT_TICKS_PER_SECOND = 10.0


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
    replay: bool = False
    """Frames from a replay file, not a live match."""

    @property
    def tick(self) -> int:
        return int(self.cur["tick"]) if self.cur else 0

    @property
    def state(self) -> dict[str, Any] | None:
        return self.cur["state"] if self.cur else None

    def drawn(self) -> tuple[Model, dict[str, Any]]:
        """The model and the current state, for a view drawing the frame (it draws only once
        both have arrived)."""
        if self.model is None or self.cur is None:
            raise ValueError("no frame to draw yet")
        return self.model, self.cur["state"]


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
        self.replay = False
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
        """Set `paused`, `seat`, `status`, `error`, `note`, `stats` or `replay` (thread-safe)."""
        with self._changed:
            for key, value in fields.items():
                if key not in ("paused", "seat", "status", "error", "note", "stats", "replay"):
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
                         self.result, self.paused, self.status, self.error, self.note, self.note_seq, self.stats, self.seat,
                         self.replay)

