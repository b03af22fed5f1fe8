"""One websocket client as a plain object (sans-I/O): text and time in, actions out.

`Session.receive(data, now)` takes one incoming websocket message (text, or bytes for a binary
frame) and the time it arrived, and returns what the shell must do: `Reply` (send a text),
`Close` (close with a code and a reason, then read no more), `ToMatch` (a message for the match
process: a human seat's command, a pause) or `Start` (a lobby request to start a match).  Its
limits (message size, nesting, the flood guard's sliding window) run on the `now` it is given,
so tests drive them without sleeping.  The three kinds of client are the lobby's, a spectator's
and a human player's; docs/live-protocol.md documents their messages and close codes.
"""

from __future__ import annotations

import json
import logging
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Union

from ai.human import validate_command
from web_viewer.hub import FloodGuard, encode
from web_viewer.lobby import LiveMatch, Lobby, MatchRequest, Reply as Decision

log = logging.getLogger("arena.serve")

SPECTATOR_MAX_BYTES = 4096
PLAYER_MAX_BYTES = 16384
SPECTATOR_MESSAGES = 50
PLAYER_MESSAGES = 300
"""Messages a connection may send in `FLOOD_WINDOW_S` (lila: 50 for watchers, 100 for players)."""
FLOOD_WINDOW_S = 20.0
MAX_MESSAGE_DEPTH = 32
"""Objects and lists in a client message nest at most this deep (real ones: 3)."""
CLOSE_UNSUPPORTED = 1003
CLOSE_POLICY = 1008
CLOSE_TOO_BIG = 1009
CLOSE_NO_SEAT = 4403
CLOSE_NOT_FOUND = 4404
"""Close codes; docs/live-protocol.md lists these and those the websocket layer sends."""


@dataclass(frozen=True)
class Reply:
    """Send `text` to the client."""

    text: str


@dataclass(frozen=True)
class Close:
    """Close the connection with `code` and `reason`; the session reads nothing more."""

    code: int
    reason: str


@dataclass(frozen=True)
class ToMatch:
    """Send `message` down the session's match process's pipe."""

    message: dict[str, Any]


@dataclass(frozen=True)
class Start:
    """Start the match `request` asks for, and answer the client with the outcome."""

    request: MatchRequest


Action = Union[Reply, Close, ToMatch, Start]


def error_reply(text: str) -> Reply:
    return Reply(encode({"type": "error", "message": text}))


def nested_deeper(value: Any, limit: int) -> bool:
    """Whether objects and lists in `value` nest deeper than `limit` (without recursion)."""
    stack = [(value, 1)]
    while stack:
        item, depth = stack.pop()
        if depth > limit:
            return True
        children = item.values() if isinstance(item, dict) else item
        stack.extend((child, depth + 1) for child in children if isinstance(child, (dict, list)))
    return False


class Session(ABC):
    """The limits every client has: each message is checked, then handed to `handle` parsed."""

    def __init__(self, max_bytes: int = SPECTATOR_MAX_BYTES, message_limit: int = SPECTATOR_MESSAGES,
                 peer: str = "?"):
        self.max_bytes = max_bytes
        self.peer = peer
        """The client's address, for the log."""
        self.closed = False
        self._guard = FloodGuard(limit=message_limit, window_s=FLOOD_WINDOW_S)

    def receive(self, data: str | bytes, now: float) -> list[Action]:
        """The actions for one incoming message that arrived at `now` (seconds, any clock)."""
        if self.closed:
            return []
        if not self._guard.allow(now):
            log.info("closing a flooding client %s", self.peer)
            return self._close(CLOSE_POLICY, "too many messages")
        if isinstance(data, bytes):
            return self._close(CLOSE_UNSUPPORTED, "binary frames are not accepted")
        if len(data.encode()) > self.max_bytes:
            return self._close(CLOSE_TOO_BIG, f"messages are limited to {self.max_bytes} bytes")
        try:
            message = json.loads(data)
        except (ValueError, RecursionError):
            message = None
        if not isinstance(message, dict) or not isinstance(message.get("type"), str):
            log.info("malformed message from %s", self.peer)
            return [error_reply("messages are JSON objects with a \"type\"")]
        if nested_deeper(message, MAX_MESSAGE_DEPTH):
            return [error_reply(f"messages are nested at most {MAX_MESSAGE_DEPTH} deep")]
        return self.handle(message)

    @abstractmethod
    def handle(self, message: dict[str, Any]) -> list[Action]:
        """The actions for one well-formed message (a dict with a string `type`)."""

    def _close(self, code: int, reason: str) -> list[Action]:
        self.closed = True
        return [Close(code, reason)]


class LobbySession(Session):
    """A lobby client: it starts matches and takes seats; the shell pushes it the lobby."""

    def __init__(self, lobby: Lobby, peer: str = "?"):
        super().__init__(SPECTATOR_MAX_BYTES, SPECTATOR_MESSAGES, peer)
        self.lobby = lobby

    def handle(self, message: dict[str, Any]) -> list[Action]:
        decision = self.lobby.decide(message)
        if decision is None:
            return []
        if isinstance(decision, Decision):
            return [Reply(encode(decision.message))]
        return [Start(decision)]


class WatchSession(Session):
    """A spectator: it may only ping."""

    def handle(self, message: dict[str, Any]) -> list[Action]:
        if message["type"] == "ping":
            return []
        return [error_reply(f"spectators cannot send commands to a match (got {message['type'][:40]!r})")]


def refuse_watch(match_id: str) -> list[Action]:
    """The answer to a spectator of a match the lobby does not have."""
    return [error_reply(f"no live match {match_id[:40]!r}"), Close(CLOSE_NOT_FOUND, "unknown match")]


def refuse_seat() -> list[Action]:
    """The answer to a player whose match is over or whose token is wrong."""
    return [error_reply("no such seat: the match is over, or the token is wrong"), Close(CLOSE_NO_SEAT, "no such seat")]


class PlaySession(Session):
    """A human player holding `seat` of `live`: the spectator stream (the shell's) plus
    commands for the seat, and pausing while it is the only human."""

    def __init__(self, live: LiveMatch, seat: int, peer: str = "?"):
        super().__init__(PLAYER_MAX_BYTES, PLAYER_MESSAGES, peer)
        self.live = live
        self.seat = seat

    def greeting(self) -> Reply:
        """The first message: the seat and the game."""
        return Reply(encode({"type": "seat", "seat": self.seat, "game": self.live.game}))

    def joined(self) -> list[Action]:
        """Once the connection holds the seat: the seat marked present."""
        self.live.players[self.seat] = self.live.players.get(self.seat, 0) + 1
        return [ToMatch(self._presence(True))]

    def left(self) -> list[Action]:
        """When the connection ends: the seat marked absent once no connection holds it."""
        self.live.players[self.seat] -= 1
        return [] if self.live.players[self.seat] else [ToMatch(self._presence(False))]

    def handle(self, message: dict[str, Any]) -> list[Action]:
        kind = message["type"]
        if kind == "ping":
            return []
        if kind == "pause":
            if len(self.live.seats) > 1:
                return [error_reply("no pausing while another human plays")]
            self.live.paused = bool(message.get("paused"))
            self.live.channel.publish_control({"type": "paused", "paused": self.live.paused})
            return [ToMatch({"type": "pause", "paused": self.live.paused})]
        problem = validate_command(self.live.game, message)
        if problem:
            return [error_reply(problem)]
        return [ToMatch({"type": "command", "seat": self.seat, "command": message})]

    def _presence(self, connected: bool) -> dict[str, Any]:
        return {"type": "command", "seat": self.seat, "command": {"type": "presence", "connected": connected}}
