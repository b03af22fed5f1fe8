"""The one match loop: teams -> actions (under time budgets) -> step -> frame -> sinks.

Every use of Arena (the CLI, the server, tournaments, training evaluations, human games) plays
matches through `Match`.  A sink receives the header once, every tick, and the result; replay
writers and the live stream are sinks.  A frame is the one schema shared by live streams and
replay files:

    {"tick": k, "actions": [one int per unit], "events": [...], "state": <state data at tick k>,
     "hash": <canonical state hash>, "win_prob": <team 0's win probability at tick k>}

``win_prob`` (rounded to 4 decimals) comes from the shipped model of the match's scenario
(`arena.winprob.shipped_predictor`) and is left out of every frame, and of the header's
``initial``, when Arena ships no model for the scenario and config (or `MatchSetup.win_prob` is
off).  It is the spectator's information: teams see it only with `MatchSetup.bots_see_win_prob`.

Frame k carries the joint action applied at tick k - 1 and the state it produced; the header
carries the state at the first tick.  Re-simulating a match needs only the header and the
actions.  Frames hold nothing measured by a clock, so a match's frames are a function of its
setup; the result keeps wall-clock figures apart, under ``"timing"``.

A sink gets each tick as a `TickRecord` (the state reached, the joint action, the events) and
asks the record for its frame, or for the frame's JSON, when it needs them.  The record builds
each once, whichever sink asks first, so every sink sees the same frame object (which none may
change) and a live stream and a replay writer share one encoding.  A sink that batches its
writes (the replay writer) asks late: building frames in a batch keeps the code and data of that
work in the caches, instead of among the teams' and the engine's work each tick.
"""

from __future__ import annotations

import datetime as _dt
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np

import arena
from ai.team import MatchInfo, Team
from arena.games import Game, TickRng, get_game
from arena.games.base import NOOP, Event, Outcome
from arena.json_bytes import json_bytes
from arena.match.actions import read_only_observation
from arena.match.runner import END_S, TeamRunner, TimeBudget
from arena.match.summary import MatchSummary
from arena.seeding import derive_seed
from arena.winprob.model import Predictor, shipped_predictor

FRAME_FORMAT = "arena-frames/1"


class TickRecord:
    """One tick as the loop played it; `frame()` and `frame_json()` build the tick's frame and its
    JSON on the first ask, once, for every sink.

    A state is immutable and the loop never touches a tick's joint action or events after the
    tick, so a record can wait (a replay writer holds a second of game time of them)."""

    __slots__ = ("game", "state", "joint", "events", "win_prob", "_frame", "_json")

    def __init__(self, game: Game[Any, Any], state: Any, joint: np.ndarray, events: list[Event],
                 win_prob: float | None = None):
        self.game = game
        self.state = state
        self.joint = joint
        self.events = events
        self.win_prob = win_prob
        """Team 0's win probability at this tick (rounded), or None where the match has no model."""
        self._frame: dict[str, Any] | None = None
        self._json: bytes | None = None

    @property
    def tick(self) -> int:
        return self.game.tick(self.state)

    def frame(self) -> dict[str, Any]:
        """The frame of this tick (the same object on every call)."""
        frame = self._frame
        if frame is None:
            game, state = self.game, self.state
            frame = self._frame = {
                "tick": game.tick(state),
                "actions": self.joint.tolist(),
                "events": self.events,
                "state": game.state_to_data(state),
                "hash": game.state_hash(state),
            }
            if self.win_prob is not None:
                frame["win_prob"] = self.win_prob
        return frame

    def frame_json(self) -> bytes:
        """The frame as compact JSON bytes (`arena.json_bytes`; the same bytes on every call)."""
        data = self._json
        if data is None:
            data = self._json = json_bytes(self.frame())
        return data

    @property
    def built_frame(self) -> dict[str, Any] | None:
        """The frame if a sink has asked for it already, else None."""
        return self._frame

    @property
    def built_json(self) -> bytes | None:
        """The frame's JSON if a sink has asked for it already, else None."""
        return self._json


class Sink(Protocol):
    """Receives a match as it is played: the header, each tick's record (see the module's doc),
    the result.  `finish` may return fields to add to the result."""

    def start(self, header: dict[str, Any]) -> None: ...

    def take_tick(self, record: TickRecord) -> None: ...

    def finish(self, result: dict[str, Any]) -> dict[str, Any] | None: ...


def _check_sink(sink: object) -> None:
    missing = [name for name in ("start", "take_tick", "finish") if not callable(getattr(sink, name, None))]
    if missing:
        hint = " (a sink takes each tick's TickRecord: `record.frame()` is the frame)" if hasattr(sink, "frame") else ""
        raise TypeError(f"{type(sink).__name__} is not a match sink: it has no {', '.join(missing)}{hint}")


@runtime_checkable
class TakesCommands(Protocol):
    """A team that takes commands while it plays (a human seat): `Match.command` hands them on."""

    def push(self, command: dict[str, Any]) -> None: ...


@dataclass(frozen=True)
class LoopHealth:
    """How a match's loop is keeping up, as data: `Match.health()` takes one from any thread."""

    ticks_timed: int
    """Real-time ticks whose start has been timed so far (`lateness_ms` holds the newest)."""
    lateness_ms: tuple[float, ...]
    """How late each of the newest timed ticks started against its schedule."""
    late_ticks: int
    """Ticks so far in which a team took longer than its tick budget."""
    late_tick_overrun_ms: tuple[float, ...]
    """For the newest such ticks: how long after that team's deadline (budget + bank) the tick
    finished; negative when before."""
    teams: tuple[dict[str, Any], ...]
    """Each team's decision timing (as in the result's ``timing``) and its faults so far; empty
    before the match runs."""
    last_tick_at: float
    """When the newest tick finished (monotonic clock): a tick loop that stalls stops moving it."""


HEALTH_SAMPLES = 4096
"""How many of the newest ticks `LoopHealth` keeps figures for."""


@dataclass
class MatchSetup:
    """Everything a match is a function of (plus the teams' own code)."""

    game: str
    """A game family (``"rts"``) or an exact rules id (``"rts_v1"``)."""
    teams: tuple[str, str]
    """The two teams' spec strings: team 0 then team 1."""
    scenario: str | None = None
    seed: int = 0
    overrides: dict[str, Any] = field(default_factory=dict)
    """Config overrides on top of the scenario."""
    budget: TimeBudget = field(default_factory=TimeBudget)
    ticks_per_second: float | None = None
    """None plays headless, as fast as possible; else the real-time tick rate."""
    strict: bool = False
    """Raise on an illegal action instead of playing the unit's no-op."""
    start_time: str | None = None
    """The wall-clock start recorded in the header (ISO 8601); default now."""
    initial_state: dict[str, Any] | None = None
    """Start from this state data instead of the scenario's start (forking a replay)."""
    forked_from: dict[str, Any] | None = None
    """Where `initial_state` came from, recorded in the header."""
    win_prob: bool = True
    """Put team 0's win probability (the shipped model's, where one fits) in every frame."""
    bots_see_win_prob: bool = False
    """Add ``win_prob`` (the observing team's own win probability) to the teams' observations;
    off by default: it is the spectator's information, and a team could lean on it."""


class Match:
    """One match of two `Team` objects (team 0, then team 1).  Build it, then `run()` it (on any
    thread); `stop()` ends it early.  Teams named by spec strings are resolved one layer up
    (`arena.matches.new_match`); `setup.teams` are the names the header records."""

    def __init__(self, setup: MatchSetup, sinks: Sequence[Sink] = (), teams: Sequence[Team] = ()):
        if len(teams) != 2:
            raise TypeError(f"a match needs its two Team objects, got {len(teams)}: teams named by spec strings "
                            "are resolved one layer up (arena.matches.new_match, ai.lineup.make_teams)")
        self.setup = setup
        self.game: Game[Any, Any] = get_game(setup.game)
        self.scenario = setup.scenario or next(iter(self.game.scenarios()))
        self.config = self.game.make_config(self.scenario, setup.overrides)
        if setup.initial_state is not None:
            self.state = self.game.state_from_data(self.config, setup.initial_state)
        else:
            self.state = self.game.initial_state(self.config, setup.seed)
        self.teams = list(teams)
        self.specs = [getattr(t, "spec", "") or spec for t, spec in zip(self.teams, setup.teams)]
        for sink in sinks:
            _check_sink(sink)
        self.sinks = list(sinks)
        self.sink_errors: list[str] = []
        self._runners: list[TeamRunner] = []
        # The health figures, written by the loop's thread and copied out by `health()` on any.
        self._health_lock = threading.Lock()
        self._lateness_ms: deque[float] = deque(maxlen=HEALTH_SAMPLES)
        self._ticks_timed = 0
        self._late_tick_overrun_ms: deque[float] = deque(maxlen=HEALTH_SAMPLES)
        self._late_ticks = 0
        self._last_tick_at = time.monotonic()
        self._stop = threading.Event()
        self._stop_reason = "stopped"
        self._paused = threading.Event()
        self.win_prob_model: Predictor | None = (
            shipped_predictor(self.game, self.scenario, self.config, self.specs) if setup.win_prob else None)
        """The model behind the frames' ``win_prob``, or None (no model fits this match)."""
        self.win_prob: float | None = self._win_prob_of(self.state)
        """Team 0's win probability at the newest tick (any thread may read it), or None."""
        self.header = self._header()

    def _win_prob_of(self, state: Any) -> float | None:
        """The model's figure for a state of this match, rounded as frames carry it, or None."""
        model = self.win_prob_model
        return None if model is None else round(model(state), 4)

    def _header(self) -> dict[str, Any]:
        start = self.setup.start_time or _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
        initial: dict[str, Any] = {"state": self.game.state_to_data(self.state), "hash": self.game.state_hash(self.state),
                                   "tick": self.game.tick(self.state)}
        if self.win_prob is not None:
            initial["win_prob"] = self.win_prob
        return {
            "format": FRAME_FORMAT,
            "game": self.game.name,
            "rules": self.game.rules_id,
            "scenario": self.scenario,
            "config": self.game.config_to_data(self.config),
            "teams": list(self.specs),
            "seed": self.setup.seed,
            "software": f"arena {arena.__version__}",
            "start_time": start,
            "ticks_per_second": self.setup.ticks_per_second,
            "unit_teams": self.game.unit_teams(self.config).tolist(),
            "num_actions": self.game.num_actions(self.config),
            "action_names": list(self.game.action_names(self.config)),
            "initial": initial,
            "forked_from": self.setup.forked_from,
        }

    def stop(self, reason: str = "stopped") -> None:
        """Ask the match to end after the current tick (thread-safe)."""
        self._stop_reason = reason
        self._stop.set()

    def pause(self, paused: bool) -> None:
        """Hold (or release) a real-time match between ticks (thread-safe); no effect headless."""
        if paused:
            self._paused.set()
        else:
            self._paused.clear()

    @property
    def paused(self) -> bool:
        return self._paused.is_set()

    def command(self, seat: int, command: dict[str, Any]) -> bool:
        """Hand `command` to the team in `seat` (0 or 1) if it takes commands (thread-safe as the
        team's `push` is); False when there is no such seat or its team takes none."""
        team = self.teams[seat] if 0 <= seat < len(self.teams) else None
        if not isinstance(team, TakesCommands):
            return False
        team.push(command)
        return True

    def health(self) -> LoopHealth:
        """A snapshot of how the loop is keeping up (thread-safe)."""
        runners = list(self._runners)
        with self._health_lock:
            return LoopHealth(
                ticks_timed=self._ticks_timed,
                lateness_ms=tuple(self._lateness_ms),
                late_ticks=self._late_ticks,
                late_tick_overrun_ms=tuple(self._late_tick_overrun_ms),
                teams=tuple({**r.timing(), "faults": r.faults} for r in runners),
                last_tick_at=self._last_tick_at,
            )

    # -- playing -------------------------------------------------------------------------------
    def run(self) -> dict[str, Any]:
        """Play the match to its end and return the result as plain data."""
        game, setup = self.game, self.setup
        started = time.perf_counter()
        self._last_tick_at = time.monotonic()
        runners = self._runners = [TeamRunner(team, i, setup.budget) for i, team in enumerate(self.teams)]
        units = [tuple(game.team_units(self.config, t).tolist()) for t in (0, 1)]
        tick_rng = TickRng(setup.seed)
        game_stats: dict[str, Any] | None = None
        forfeit: dict[str, Any] | None = None
        learners = [r for r in runners if getattr(r.team, "learns", False)]
        engine_seconds = 0.0
        summary = MatchSummary(game, self.config, self.state, self.win_prob)
        self._emit("start", self.header)
        try:
            for runner, fault in zip(runners, self._reset_teams(runners, units)):
                if fault:
                    forfeit = forfeit or self._fault(runner, fault, [])
            period = 1.0 / setup.ticks_per_second if setup.ticks_per_second else 0.0
            next_tick_at = time.perf_counter()
            while forfeit is None and not game.is_terminal(self.state) and not self._stop.is_set():
                if period:
                    if self._paused.is_set():
                        while self._paused.is_set() and not self._stop.is_set():
                            self._stop.wait(0.02)
                        next_tick_at = time.perf_counter()
                        self._last_tick_at = time.monotonic()
                        continue
                    next_tick_at = self._wait_for(next_tick_at, period)
                tick_start = time.perf_counter()
                events: list[Event] = []
                joint = np.full(game.num_units(self.config), NOOP, dtype=np.int64)
                forfeit, late_deadline = self._ask_teams(runners, units, joint, events)
                engine_start = time.perf_counter()
                prev = self.state
                self.state, step_events = game.step(prev, joint, tick_rng.for_tick(game.tick(prev)), strict=setup.strict)
                engine_seconds += time.perf_counter() - engine_start
                events += step_events
                if learners:
                    self._give_rewards(learners, prev, step_events)
                game_stats = game.statistics(events, game_stats)
                win_prob = self.win_prob = self._win_prob_of(self.state)
                summary.add(game.tick(self.state), events, win_prob)
                self._last_tick_at = time.monotonic()
                if self.sinks:
                    self._deliver(TickRecord(game, self.state, joint, events, win_prob))
                if late_deadline is not None:
                    overrun_ms = (time.perf_counter() - tick_start - late_deadline) * 1000
                    with self._health_lock:
                        self._late_tick_overrun_ms.append(overrun_ms)
                        self._late_ticks += 1
            teardown_start = time.perf_counter()
            result = self._result(runners, game_stats, forfeit, teardown_start - started, engine_seconds)
            result["summary"] = summary.finish()
            ending = [(r, r.submit(r.team.end, result, budget_s=END_S, use_bank=False)) for r in runners if not r.disabled]
            for runner, call in ending:
                runner.collect(call)
        finally:
            for runner in runners:
                runner.close()
        result["timing"]["teardown_seconds"] = round(time.perf_counter() - teardown_start, 4)
        for sink in list(self.sinks):
            try:
                extra = sink.finish(result)
            except Exception as exc:
                self._sink_failed(sink, exc)
                continue
            if extra:
                result.update(extra)
        if self.sink_errors:
            result["sink_errors"] = list(self.sink_errors)
        return result

    def _wait_for(self, due: float, period: float) -> float:
        now = time.perf_counter()
        if now < due:
            self._stop.wait(due - now)
            now = time.perf_counter()
        with self._health_lock:
            self._lateness_ms.append((now - due) * 1000)
            self._ticks_timed += 1
        # A loop that fell behind does not sprint to catch up: it re-anchors on now.
        return max(due + period, now)

    def _reset_teams(self, runners: list[TeamRunner], units: list[tuple[int, ...]]) -> list[str | None]:
        """Reset both teams at once; the fault of each, or None."""
        calls = []
        for runner in runners:
            team = runner.index
            info = MatchInfo(
                game=self.game.name,
                rules=self.game.rules_id,
                scenario=self.scenario,
                config=self.config,
                team=team,
                units=units[team],
                num_actions=self.game.num_actions(self.config),
                action_names=self.game.action_names(self.config),
                opponent=self.specs[1 - team],
            )
            seed = derive_seed(self.setup.seed, 1 + team)
            calls.append(runner.submit(runner.team.reset, info, seed, budget_s=self.setup.budget.setup_s, use_bank=False))
        return [runner.collect(call).fault for runner, call in zip(runners, calls)]

    def _ask_teams(self, runners: list[TeamRunner], units: list[tuple[int, ...]], joint: np.ndarray,
                   events: list[Event]) -> tuple[dict[str, Any] | None, float | None]:
        """Ask every active team at once and put their actions into `joint`.

        Returns a forfeit record if a team forfeits, and the latest deadline (seconds after the
        asking began) of the teams that took longer than their tick budget, or None."""
        asked = []
        for runner in runners:
            if not runner.disabled:
                observation = read_only_observation(self.game.observe(self.state, runner.index))
                if self.setup.bots_see_win_prob and self.win_prob is not None:
                    observation["win_prob"] = self.win_prob if runner.index == 0 else round(1.0 - self.win_prob, 4)
                asked.append((runner, runner.submit_act(observation, units[runner.index])))
        forfeit = None
        late_deadline = None
        for runner, call in asked:
            answer = runner.collect_act(call)
            if answer.seconds > call.budget_s:
                late_deadline = max(late_deadline or 0.0, call.deadline_s)
            if answer.fault is None:
                actions, team_events = answer.value
                joint[list(units[runner.index])] = actions
                events += team_events
            else:
                forfeit = self._fault(runner, answer.fault, events) or forfeit
        return forfeit, late_deadline

    def _fault(self, runner: TeamRunner, reason: str, events: list[Event]) -> dict[str, Any] | None:
        runner.faults += 1
        events.append({"type": "team_fault", "team": runner.index, "reason": reason, "faults": runner.faults})
        if runner.faults < self.setup.budget.max_faults:
            return None
        if self.setup.budget.on_max_faults == "noop":
            runner.disabled = True
            runner.close()  # a bot process is killed now, not left running (or spinning) to the end
            events.append({"type": "team_disabled", "team": runner.index, "reason": reason})
            return None
        events.append({"type": "forfeit", "team": runner.index, "reason": reason})
        return {"team": runner.index, "reason": reason}

    def _give_rewards(self, learners: list[TeamRunner], prev: Any, events: list[Event]) -> None:
        team_rewards = self.game.rewards(prev, self.state, events)
        unit_rewards = self.game.local_rewards(prev, self.state, events)
        done = self.game.is_terminal(self.state)
        for runner in learners:
            if runner.disabled:
                continue
            mine = self.game.team_units(self.config, runner.index)
            runner.call(runner.team.reward, float(team_rewards[runner.index]), unit_rewards[mine], done,
                        budget_s=self.setup.budget.tick_ms / 1000, use_bank=True)

    def _result(self, runners: list[TeamRunner], game_stats: dict[str, Any] | None, forfeit: dict[str, Any] | None,
                seconds: float, engine_seconds: float) -> dict[str, Any]:
        game = self.game
        outcome: Outcome | None = game.outcome(self.state)
        ticks = game.tick(self.state)
        if forfeit is not None:
            winner, reason = 1 - forfeit["team"], "forfeit"
            score = list(outcome.score) if outcome else _live_score(game, self.state)
        elif outcome is not None:
            winner, reason, score = outcome.winner, outcome.reason, list(outcome.score)
        else:
            winner, reason, score = None, self._stop_reason, _live_score(game, self.state)
        team_seconds = sum(r.decision_seconds for r in runners)
        return {
            "game": game.name,
            "rules": game.rules_id,
            "scenario": self.scenario,
            "teams": list(self.specs),
            "seed": self.setup.seed,
            "winner": winner,
            "score": score,
            "ticks": ticks,
            "end_reason": reason,
            "forfeit": forfeit,
            "stats": {
                "teams": [r.counts() for r in runners],
                "game": game_stats or game.statistics([], None),
            },
            "timing": {
                "teams": [r.timing() for r in runners],
                "seconds": round(seconds, 4),
                "engine_seconds": round(engine_seconds, 4),
                "team_seconds": round(team_seconds, 4),
            },
            "replay": None,
            "final_hash": game.state_hash(self.state),
        }

    # -- sinks ---------------------------------------------------------------------------------
    def _deliver(self, record: TickRecord) -> None:
        """Hand a tick to every sink."""
        for sink in list(self.sinks):
            try:
                sink.take_tick(record)
            except Exception as exc:
                self._sink_failed(sink, exc)

    def _emit(self, method: str, payload: dict[str, Any]) -> None:
        for sink in list(self.sinks):
            try:
                getattr(sink, method)(payload)
            except Exception as exc:
                self._sink_failed(sink, exc)

    def _sink_failed(self, sink: Sink, exc: Exception) -> None:
        """A failing sink is detached and reported in the result; the match goes on."""
        self.sink_errors.append(f"{type(sink).__name__}: {type(exc).__name__}: {exc}")
        if sink in self.sinks:
            self.sinks.remove(sink)


def _live_score(game: Game[Any, Any], state: Any) -> list[int]:
    view = game.observe(state, None)
    if "score" in view:
        return [int(v) for v in view["score"]]
    alive = view["alive"]
    teams = view["unit_team"]
    return [int(np.count_nonzero(alive & (teams == t))) for t in (0, 1)]

