"""The fan-out of live matches to spectators, as plain objects with no I/O (sans-I/O).

A `Channel` holds one match's header, its newest frame and its spectators.  Each `Spectator` has
an outbox of at most `FRAME_BACKLOG` frames: a spectator that keeps up gets every frame, even
when the server itself was held up for a moment and frames arrive in a burst; one that falls
that far behind is conflated to the newest frame (its outbox replaced by that one), keeping the
events of the skipped frames so the spectator's event feed loses nothing.  Control messages (header, stats, result) queue apart, bounded.  The socket
shell (`web_viewer.server`) only moves messages from outboxes to sockets and reports stalls; so
a slow or stalled spectator costs the match nothing, and the logic is tested without sockets.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, Callable

from arena.games import ArenaError, GameKit, get_kit
from arena.json_bytes import json_bytes

MAX_SKIPPED_EVENTS = 500
FRAME_BACKLOG = 8
"""Frames a spectator may be behind before it is conflated: 0.4 s at 20 ticks/s.  With one, a
server process held up for a moment by a busy machine lost frames to every spectator, even those
that kept up (bench/README.md, "Spectators")."""
MAX_CONTROL_MESSAGES = 16
HISTORY_MAX_POINTS = 4000
"""Points a live match's timeline history keeps: more than a timeline is wide in pixels.  A
longer match (a client may ask for a million ticks) keeps every other point and then records at
twice the stride, so the history, and the message a late joiner gets, stay bounded."""
HISTORY_MAX_MARKS = 1000


def encode(message: dict[str, Any]) -> str:
    """The one JSON encoding of a message, done once per tick for every spectator."""
    return json_bytes(message).decode()


def client_model(header: dict[str, Any]) -> dict[str, Any]:
    """The game kit's model of a match for clients (units, event rules, controls), sent beside its
    header; the game-neutral kit's for a header whose game this server does not know."""
    try:
        kit = get_kit(str(header.get("game")))
    except ArenaError:
        kit = GameKit()
    return kit.client_model(header)


class Spectator:
    """One spectator's outbox.  `wake` is called whenever something arrives."""

    def __init__(self, wake: Callable[[], None] = lambda: None):
        self.wake = wake
        self._control: deque[str] = deque(maxlen=MAX_CONTROL_MESSAGES)
        self._frames: deque[tuple[dict[str, Any], str]] = deque()
        self._after_frames: deque[str] = deque(maxlen=MAX_CONTROL_MESSAGES)
        self._skipped: list[dict[str, Any]] = []
        self.frames_offered = 0
        self.frames_sent = 0
        self.frames_conflated = 0
        self.sending_since: float | None = None
        """When the shell started the send that has not finished yet (None when idle)."""

    def offer_control(self, text: str, after_frames: bool = False) -> None:
        """Queue a control message; `after_frames` (the result) waits for the frames queued before it."""
        if after_frames:
            self._after_frames.append(text)
        else:
            self._control.append(text)
        self.wake()

    def offer_frame(self, frame: dict[str, Any], text: str) -> None:
        self.frames_offered += 1
        if len(self._frames) >= FRAME_BACKLOG:
            for behind, _ in self._frames:
                self.frames_conflated += 1
                room = MAX_SKIPPED_EVENTS - len(self._skipped)
                if room > 0:
                    tick = behind["tick"]
                    self._skipped.extend({**event, "tick": tick} for event in behind["events"][:room])
            self._frames.clear()
        self._frames.append((frame, text))
        self.wake()

    def take(self) -> str | None:
        """The next message to send (control messages first), or None when the outbox is empty."""
        if self._control:
            return self._control.popleft()
        if not self._frames:
            return self._after_frames.popleft() if self._after_frames else None
        frame, text = self._frames.popleft()
        self.frames_sent += 1
        if self._skipped:
            skipped, self._skipped = self._skipped, []
            return encode({"type": "frame", "frame": {**frame, "skipped_events": skipped}})
        return text

    def stalled_for(self, now: float) -> float:
        """Seconds the current send has been blocked (0 when idle)."""
        return 0.0 if self.sending_since is None else now - self.sending_since


class TimelineHistory:
    """What a live match's timeline plots, from its first tick: per point the tick, team 0's win
    probability (None where there is none) and the two teams' score, and the ticks of the events
    the timeline marks (the game kit's `jump_events`).  A spectator who joins late gets it as one
    `history` message right after the header (`message`), in the shape of a replay's timeline
    (`web_viewer.catalogue.Catalogue.summary`) plus its marks; an older client ignores it."""

    def __init__(self, mark_kinds: Iterable[str] = (), max_points: int = HISTORY_MAX_POINTS,
                 max_marks: int = HISTORY_MAX_MARKS):
        self.mark_kinds = frozenset(mark_kinds)
        self.max_points = max(2, max_points)
        self.max_marks = max_marks
        self.ticks: list[int] = []
        self.win_prob: list[float | None] = []
        self.score: list[Sequence[int]] = []
        self.marks: list[dict[str, Any]] = []
        self.newest: int | None = None
        """The newest tick added: the history covers every tick up to it (its point may be left
        out by the stride, never its marks)."""
        self.stride = 1
        """Ticks between the points kept: 1 until the history first fills up."""
        self._text: tuple[tuple[int | None, int], str] | None = None

    def add(self, tick: int, win_prob: float | None, score: Sequence[int], events: Iterable[Mapping[str, Any]] = ()) -> None:
        """One tick's point and its events; a tick at or before the newest is ignored."""
        if self.newest is not None and tick <= self.newest:
            return
        self.newest = tick
        for event in events:
            if event.get("type") in self.mark_kinds and len(self.marks) < self.max_marks:
                self.marks.append({"tick": tick, "type": event["type"], "team": event.get("team")})
        if self.ticks and tick - self.ticks[-1] < self.stride:
            return
        if len(self.ticks) >= self.max_points:
            del self.ticks[1::2], self.win_prob[1::2], self.score[1::2]
            self.stride *= 2
        self.ticks.append(tick)
        self.win_prob.append(win_prob)
        self.score.append(score)

    def message(self) -> dict[str, Any]:
        return {"type": "history", "history": {"ticks": self.ticks, "win_prob": self.win_prob, "score": self.score,
                                               "marks": self.marks, "newest": self.newest}}

    def text(self) -> str:
        """The `history` message, encoded once for the spectators who join between two points."""
        version = (self.newest, len(self.marks))
        if self._text is None or self._text[0] != version:
            self._text = (version, encode(self.message()))
        return self._text[1]


class Channel:
    """One live match's stream: header, timeline history, newest frame, spectators."""

    def __init__(self, match_id: str):
        self.match_id = match_id
        self.header_text: str | None = None
        self.history = TimelineHistory()
        """Filled by the match's owner (`web_viewer.lobby.LiveMatch`), which reads the score."""
        self.latest: tuple[dict[str, Any], str] | None = None
        self.result_text: str | None = None
        self.spectators: set[Spectator] = set()

    def publish_header(self, header: dict[str, Any]) -> None:
        self.header_text = encode({"type": "header", "header": header, "kit": client_model(header)})
        for spectator in self.spectators:
            spectator.offer_control(self.header_text)

    def publish_frame(self, frame: dict[str, Any], text: str | None = None) -> None:
        """Offer a frame to every spectator; `text` is its encoding, made once by the caller."""
        text = text or encode({"type": "frame", "frame": frame})
        self.latest = (frame, text)
        for spectator in self.spectators:
            spectator.offer_frame(frame, text)

    def publish_control(self, message: dict[str, Any]) -> None:
        text = encode(message)
        final = message.get("type") == "result"
        if final:
            self.result_text = text
        for spectator in self.spectators:
            spectator.offer_control(text, after_frames=final)

    def subscribe(self, wake: Callable[[], None] = lambda: None) -> Spectator:
        """A new spectator, primed with the header, the timeline's history and the newest frame
        (late joiners see the full current state and the match so far at once), and the result if
        the match is over."""
        spectator = Spectator(wake)
        if self.header_text:
            spectator.offer_control(self.header_text)
            if self.history.ticks:
                spectator.offer_control(self.history.text())
        if self.latest:
            spectator.offer_frame(*self.latest)
        if self.result_text:
            spectator.offer_control(self.result_text)
        self.spectators.add(spectator)
        return spectator

    def unsubscribe(self, spectator: Spectator) -> None:
        self.spectators.discard(spectator)

    def stalled(self, now: float, limit_s: float) -> list[Spectator]:
        """Spectators whose send has been blocked longer than `limit_s`: to be dropped."""
        return [s for s in self.spectators if s.stalled_for(now) > limit_s]


class FloodGuard:
    """Counts a client's messages in a sliding window (lila: 50 per 20 s for watchers)."""

    def __init__(self, limit: int = 50, window_s: float = 20.0):
        self.limit = limit
        self.window_s = window_s
        self._times: deque[float] = deque()

    def allow(self, now: float) -> bool:
        while self._times and now - self._times[0] > self.window_s:
            self._times.popleft()
        self._times.append(now)
        return len(self._times) <= self.limit
