"""The lobby as plain objects (sans-I/O): the live matches, their human seats, and the lobby's
messages turned into decisions.

`Lobby.decide` takes one parsed lobby message and returns a `MatchRequest` to start, a reply to
send, or None; every bad message gets a one-line error.  Starting a match's process is the
shell's part (`web_viewer.server`): it asks `Lobby.admit` for the match's place first, and
reports what came of it with `Lobby.started_message`.  `LiveMatch` holds what the server knows of
one match, fed the match process's messages by `LiveMatch.receive`.  Nothing here opens a socket,
starts a process or reads the clock: times come in as arguments.
"""

from __future__ import annotations

import re
import secrets
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

from ai.spec import parse_spec
from arena.games import get_game, get_kit
from arena.games.base import ArenaError
from web_viewer.catalogue import probability
from web_viewer.hub import Channel, TimelineHistory

MATCH_ID = re.compile(r"[A-Za-z0-9_-]{1,40}")
"""Used with fullmatch: `$` would let a name end in a newline."""
PLAYER_NAME = re.compile(r"[A-Za-z0-9_-]{1,32}")
CLIENT_TEAM_EXCLUDED = ("process", "human")
"""Teams a client cannot start: `process` runs a program of the client's choosing, `human` seats
are handed out by the lobby's `play`."""
SPEC_MAX_CHARS = 200
"""Team specs and the other strings of a lobby message are shorter than this."""
EVEN_MATCH_MARGIN = 0.15
"""A running match is "close" in the lobby while team 0's win probability is within this of 1/2."""
DEFAULT_LOBBY_RATE = 10.0
"""Ticks per second of a `start_match` that names none."""


class MatchControl(Protocol):
    """What the lobby's owner keeps of a match's process (`web_viewer.live.MatchProcess`)."""

    def send(self, message: dict[str, Any]) -> bool: ...

    def stop(self, reason: str = "stopped") -> None: ...

    def join(self, timeout: float) -> None: ...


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
    process: MatchControl | None = None
    tick: int = 0
    score: list[int] = field(default_factory=lambda: [0, 0])
    unit_teams: list[int] = field(default_factory=list)
    result: dict[str, Any] | None = None
    started_at: float = field(default_factory=time.monotonic)
    last_frame_at: float = field(default_factory=time.monotonic)
    finished_at: float | None = None
    lateness_ms: deque[float] = field(default_factory=lambda: deque(maxlen=1000))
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

    def receive(self, message: dict[str, Any], text: str, now: float) -> None:
        """One message from the match process, `text` its encoding, arrived at `now`."""
        kind = message["type"]
        if kind == "frame":
            frame = message["frame"]
            self.tick = frame["tick"]
            self.last_frame_at = now
            self.score = get_kit(self.game).score(frame["state"], self.unit_teams)
            self.win_prob = probability(frame.get("win_prob"))
            self.channel.history.add(self.tick, self.win_prob, self.score, frame["events"])
            self.channel.publish_frame(frame, text)
        elif kind == "header":
            header = message["header"]
            self.unit_teams = header["unit_teams"]
            initial = header["initial"]
            self.win_prob = probability(initial.get("win_prob"))
            kit = get_kit(self.game)
            self.channel.history = history = TimelineHistory(kit.jump_events)
            state = initial.get("state")
            if isinstance(state, dict) and isinstance(state.get("tick"), int):
                history.add(state["tick"], self.win_prob, kit.score(state, self.unit_teams))
            self.channel.publish_header(header)
        elif kind == "health":
            self.lateness_ms.extend(message["lateness_ms"])
            self.realtime = bool(message.get("realtime"))
        else:
            if kind == "result":
                self.result = message["result"]
                self.finished_at = now
                self.done.set()
            self.channel.publish_control(message)

    def seat_for(self, token: str) -> int | None:
        """The human seat `token` commands, or None (compared in constant time)."""
        return next((s for s, t in self.seats.items() if secrets.compare_digest(t.encode(), token.encode())), None)


@dataclass(frozen=True)
class MatchRequest:
    """A match to start, checked as far as it can be without making its teams."""

    game: str
    scenario: str | None
    teams: tuple[str, str]
    ticks_per_second: float
    seed: int
    overrides: dict[str, Any] = field(default_factory=dict)
    human_side: int | None = None
    """The seat a human gets a token for (a `play` request), or None."""
    assist: str | None = None
    """The human seat's assist team spec: the shell makes it once to check it, since the match
    process would only fail on it later."""


@dataclass(frozen=True)
class Reply:
    """A lobby decision: send this message back."""

    message: dict[str, Any]


def error(text: str) -> Reply:
    return Reply({"type": "error", "message": text})


class Lobby:
    """The live matches and their seats.  `start_match` and the demo run on threads of their own
    beside the event loop, so the matches are read through `live_matches` (a copy) and ids are
    handed out under a lock."""

    def __init__(self, max_matches: int, finished_kept: int, new_token: Callable[[], str] = lambda: secrets.token_urlsafe(24),
                 new_seed: Callable[[], int] = lambda: secrets.randbelow(2**31)):
        self.max_matches = max_matches
        self.finished_kept = finished_kept
        self.matches: dict[str, LiveMatch] = {}
        self.version = 0
        """Changes whenever a match starts or ends: the lobby's pushes follow it."""
        self.demo_id: str | None = None
        """The match `/watch/demo` shows."""
        self._new_token = new_token
        self._new_seed = new_seed
        self._next_id = 0
        self._lock = threading.Lock()

    def live_matches(self) -> list[LiveMatch]:
        """The matches kept, as a list: iterating the dict itself while another thread starts a
        match raised "dictionary changed size during iteration"."""
        return list(self.matches.values())

    def running(self) -> list[LiveMatch]:
        return [m for m in self.live_matches() if m.result is None]

    def touch(self) -> None:
        self.version += 1

    # -- decisions -------------------------------------------------------------------------------
    def decide(self, message: dict[str, Any]) -> MatchRequest | Reply | None:
        """What to do with one lobby message (a dict with a string `type`): a match to start, a
        reply (an error), or nothing (a ping)."""
        kind = message["type"]
        if kind == "start_match":
            return self._start_request(message)
        if kind == "play":
            return self._play_request(message)
        if kind == "ping":
            return None
        return error(f"unknown message type {kind[:40]!r}")

    def _start_request(self, message: dict[str, Any]) -> MatchRequest | Reply:
        teams = message.get("teams")
        rate = message.get("ticks_per_second", DEFAULT_LOBBY_RATE)
        if not (isinstance(teams, list) and len(teams) == 2
                and all(isinstance(t, str) and len(t) < SPEC_MAX_CHARS for t in teams)):
            return error("teams must be a list of two team specs")
        problem = next(filter(None, (client_team_problem(t) for t in teams)), None)
        if problem:
            return error(problem)
        if not isinstance(message.get("game"), str) or not _is_number(rate):
            return error("game must be a name and ticks_per_second a number")
        scenario = message.get("scenario")
        if not _is_scenario_name(scenario):
            return error("scenario must be the name of a scenario")
        max_ticks = message.get("max_ticks")
        if max_ticks is not None and not (isinstance(max_ticks, int) and not isinstance(max_ticks, bool)
                                          and 1 <= max_ticks <= 1_000_000):
            return error("max_ticks must be an integer from 1 to 1000000")
        try:
            return self.match_request(message["game"], scenario, (teams[0], teams[1]), float(rate),
                                      overrides={"max_ticks": max_ticks} if max_ticks else None)
        except ArenaError as exc:
            return error(str(exc))

    def _play_request(self, message: dict[str, Any]) -> MatchRequest | Reply:
        game, opponent = message.get("game"), message.get("opponent")
        if not (isinstance(game, str) and len(game) < SPEC_MAX_CHARS and isinstance(opponent, str)
                and len(opponent) < SPEC_MAX_CHARS):
            return error("play needs a game and an opponent team spec")
        optional = {k: message.get(k) for k in ("scenario", "assist", "name")}
        if any(v is not None and not (isinstance(v, str) and len(v) < SPEC_MAX_CHARS) for v in optional.values()):
            return error("scenario, assist and name must be strings")
        scenario, assist, name = (optional[k] for k in ("scenario", "assist", "name"))
        problem = client_team_problem(opponent) or client_team_problem(assist or "scripted")
        if problem:
            return error(problem)
        if not _is_scenario_name(scenario):
            return error("scenario must be the name of a scenario")
        side = message.get("side", 0)
        rate = message.get("ticks_per_second")
        if rate is not None and not _is_number(rate):
            return error("ticks_per_second must be a number")
        try:
            return self.human_request(game, scenario, opponent,
                                      side=side if isinstance(side, int) else -1,
                                      ticks_per_second=float(rate) if rate is not None else None,
                                      assist=assist or "scripted", name=name or "human")
        except ArenaError as exc:
            return error(str(exc))

    def match_request(self, game: str, scenario: str | None, teams: tuple[str, str], ticks_per_second: float,
                      seed: int | None = None, overrides: dict[str, Any] | None = None) -> MatchRequest:
        """A request for a real-time match; `ArenaError` for a rate out of range."""
        if not 0.1 <= ticks_per_second <= 200:
            raise ArenaError(f"ticks_per_second must lie in 0.1..200, got {ticks_per_second}")
        return MatchRequest(game, scenario, (teams[0], teams[1]), ticks_per_second,
                            seed if seed is not None else self._new_seed(), dict(overrides or {}))

    def human_request(self, game: str, scenario: str | None, opponent: str, *, side: int = 0,
                      ticks_per_second: float | None = None, assist: str = "scripted", name: str = "human",
                      seed: int | None = None, overrides: dict[str, Any] | None = None) -> MatchRequest:
        """A request for a match with a human seat on `side`; `ArenaError` for a bad game, side,
        name or rate."""
        family = get_game(game).name
        if side not in (0, 1):
            raise ArenaError("side must be 0 or 1")
        if not PLAYER_NAME.fullmatch(name):
            raise ArenaError("a player name is 1 to 32 letters, digits, '-' or '_'")
        rate = ticks_per_second or get_kit(family).ticks_per_second
        human = f"human(name={name}, assist={quote_spec(assist)})"
        teams = (human, opponent) if side == 0 else (opponent, human)
        request = self.match_request(game, scenario, teams, rate, seed=seed, overrides=overrides)
        return MatchRequest(request.game, request.scenario, request.teams, request.ticks_per_second, request.seed,
                            request.overrides, human_side=side, assist=assist)

    # -- the matches -----------------------------------------------------------------------------
    def check_room(self) -> None:
        """`ArenaError` when the server already runs as many matches as it may."""
        running = len(self.running())
        if running >= self.max_matches:
            raise ArenaError(f"the server already runs {running} matches (at most {self.max_matches})")

    def admit(self, request: MatchRequest, game: str, scenario: str, max_ticks: int) -> LiveMatch:
        """The new match's place, for a request whose setup resolved to (`game`, `scenario`) and
        `max_ticks`; its human seat, if any, gets its token.  The caller attaches the process."""
        with self._lock:
            self._next_id += 1
            match_id = f"m{self._next_id}"
        live = LiveMatch(match_id, game, scenario, list(request.teams), max_ticks, request.ticks_per_second,
                         Channel(match_id))
        if request.human_side is not None:
            live.seats[request.human_side] = self._new_token()
        self.matches[match_id] = live
        self.touch()
        return live

    def withdraw(self, live: LiveMatch) -> None:
        """Forget an admitted match whose process could not be started."""
        self.matches.pop(live.id, None)
        self.touch()

    def finished(self, live: LiveMatch) -> None:
        """A match's result came in: forget the oldest finished matches beyond `finished_kept`
        that nobody watches."""
        done = sorted((m for m in self.live_matches() if m.finished_at), key=lambda m: m.finished_at or 0.0)
        for old in done[: max(0, len(done) - self.finished_kept)]:
            if not old.channel.spectators:
                self.matches.pop(old.id, None)
        self.touch()

    def watched(self, match_id: str) -> LiveMatch | None:
        """The match `/ws/watch/<match_id>` shows (`demo`: the demo's newest), or None."""
        if match_id == "demo" and self.demo_id:
            match_id = self.demo_id
        return self.matches.get(match_id) if MATCH_ID.fullmatch(match_id) else None

    def seat(self, match_id: str, token: str) -> tuple[LiveMatch, int] | None:
        """The running match and seat `token` commands, or None."""
        live = self.matches.get(match_id) if MATCH_ID.fullmatch(match_id) else None
        seat = live.seat_for(token) if live is not None else None
        if live is None or seat is None or live.result is not None:
            return None
        return live, seat

    def has_page(self, match_id: str) -> bool:
        """Whether `/watch/<match_id>` and `/play/<match_id>` serve the view."""
        return match_id == "demo" or match_id in self.matches

    @staticmethod
    def started_message(live: LiveMatch, request: MatchRequest) -> dict[str, Any]:
        """The reply to the lobby message that started `live`."""
        if request.human_side is None:
            return {"type": "match_started", "id": live.id, "watch": f"/watch/{live.id}"}
        token = live.seats[request.human_side]
        return {"type": "seat", "id": live.id, "seat": request.human_side, "token": token,
                "play": f"/play/{live.id}?token={token}", "watch": f"/watch/{live.id}"}

    def listing(self, games: dict[str, Any], replays: list[dict[str, Any]], tournaments: list[dict[str, Any]]) -> dict[str, Any]:
        """The lobby message: the matches, and the newest replays and tournaments."""
        return {"type": "lobby", "matches": [m.summary() for m in self.live_matches()], "replays": replays[:50],
                "games": games, "tournaments": tournaments[:20]}

    def health(self, now: float, started_at: float, dropped_spectators: int) -> tuple[bool, dict[str, Any]]:
        """Whether every running match sends frames, and the `/healthz` body."""
        running = self.running()
        samples = sorted(x for m in running for x in m.lateness_ms)
        p99 = samples[min(len(samples) - 1, int(len(samples) * 0.99))] if samples else 0.0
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
            "dropped_spectators": dropped_spectators,
            "stalled_matches": stalled,
            "uptime_s": round(now - started_at, 1),
        }
        return not stalled, body


def client_team_problem(spec: str) -> str | None:
    """Why a team spec sent by a client may not run here, or None.  Clients pick among the teams
    the lobby lists: no `process` or `human`, no files (`path`, `cmd`); a `name` argument is a
    plain word (a learner looks it up among its shipped teams); any other argument is a number."""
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


def quote_spec(spec: str) -> str:
    """A team spec as one quoted argument of another spec."""
    return '"' + spec.replace("\\", "\\\\").replace('"', '\\"') + '"'


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _is_scenario_name(scenario: Any) -> bool:
    """None (the default) or a name: clients do not name scenario files on the server's disk."""
    return scenario is None or (isinstance(scenario, str) and not scenario.endswith(".toml"))
