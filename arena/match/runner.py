"""Calling a team under a deadline, so that a slow, hung or crashing team cannot stall a match.

Each team's calls run on a worker thread of its own, and the match asks both teams at once.
The match waits for an answer at most until the deadline (the per-tick budget plus what is left
of the team's overage bank); a call still running then is abandoned, never awaited forever, and
the team plays its no-op.  An answer that comes after the budget but before the deadline is
used, and its overage is drawn from the bank (the rule of Kaggle environments and Lux AI).  A
call that misses the deadline empties the bank.  The reply is read into plain actions on the
worker too, so a reply that is slow to read (or hostile) spends the team's time, not the match's.

A Python thread cannot be killed: a team that never returns keeps its (daemon) thread, and a
team that spins in pure Python shares the interpreter with the match.  Teams that are not
trusted should run out of process (`process(cmd=...)`), where closing the team kills its
process group.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence, TypeAlias

from arena.games.base import Event
from arena.games.config import param
from arena.match.actions import MalformedReply, sanitize_actions

END_S = 0.5
"""How long a team may take to take the result at the end of a match."""


@dataclass(frozen=True)
class TimeBudget:
    """How much time a team may take, and what happens to a team that keeps failing."""

    tick_ms: float = param(100.0, "time a team may take to answer one tick, in ms", min=0.0)
    bank_s: float = param(10.0, "overage bank per match: extra seconds spread over all ticks", min=0.0)
    setup_s: float = param(10.0, "time a team may take to reset (load weights, start a process)", min=0.0)
    max_faults: int = param(3, "faults (exceptions, timeouts, garbage replies) before the policy applies", min=1)
    on_max_faults: str = param("forfeit", "'forfeit' ends the match as a loss; 'noop' closes the team and plays no-ops to the end")
    enforce: bool = param(True, "false: call teams on the match thread with no deadline (trusted teams only)")

    def __post_init__(self) -> None:
        if self.on_max_faults not in ("forfeit", "noop"):
            from arena.games.base import ConfigError

            raise ConfigError("on_max_faults", f"must be 'forfeit' or 'noop', got {self.on_max_faults!r}")


_Answer: TypeAlias = "tuple[bool, Any, float]"
"""What a worker puts in a call's box: (returned normally, value or exception, seconds)."""

_Box: TypeAlias = "queue.SimpleQueue[_Answer]"


class _Worker:
    """A daemon thread running one call at a time; `busy` while a call is unfinished."""

    def __init__(self, name: str):
        self._requests: queue.SimpleQueue[tuple[Callable[..., Any], tuple[Any, ...], _Box] | None] = queue.SimpleQueue()
        self.busy = False
        self.stopped_by: BaseException | None = None
        """What ended the thread when something other than `stop` did (an exception raised into it)."""
        self._in_flight: _Box = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name=name, daemon=True)
        self._thread.start()

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def submit(self, fn: Callable[..., Any], args: tuple[Any, ...]) -> _Box:
        box: _Box = queue.SimpleQueue()
        self.busy = True
        self._in_flight = box
        self._requests.put((fn, args, box))
        return box

    def stop(self) -> None:
        self._requests.put(None)

    def _run(self) -> None:
        try:
            while True:
                item = self._requests.get()
                if item is None:
                    return
                fn, args, box = item
                start = time.perf_counter()
                try:
                    outcome: tuple[bool, Any] = (True, fn(*args))
                except BaseException as exc:  # a team's failure of any kind is reported, not raised here
                    outcome = (False, exc)
                self.busy = False
                box.put((*outcome, time.perf_counter() - start))
        except BaseException as exc:  # raised into this thread from outside (a "kill") between calls
            self.stopped_by = exc
            # It may have struck as a request was being taken: answer the newest call, which
            # nobody reads any more if it was answered already.
            self._in_flight.put((False, _WorkerStopped(exc), 0.0))


class _WorkerStopped(RuntimeError):
    def __init__(self, cause: BaseException):
        super().__init__(f"the team's worker thread was stopped by {_describe(cause).removeprefix('raised ')}")


class _BadReply(Exception):
    """The team answered, but its answer cannot be read as actions."""


@dataclass
class CallResult:
    """What one call to a team gave: its value, or the fault that replaced it."""

    value: Any = None
    fault: str | None = None
    seconds: float = 0.0


@dataclass
class PendingCall:
    """A call handed to a team's worker; `TeamRunner.collect` waits for it until its deadline."""

    box: _Box | None
    deadline_s: float
    submitted: float
    budget_s: float
    use_bank: bool
    done: CallResult | None = None
    """The result when it was known at once (an inline call, or a worker that cannot take it)."""


class TeamRunner:
    """One team in one match: its deadlines, its overage bank and its counters."""

    def __init__(self, team: Any, index: int, budget: TimeBudget):
        self.team = team
        self.index = index
        self.budget = budget
        self.bank_s = budget.bank_s
        self.decision_seconds = 0.0
        self.decisions = 0
        self.max_decision_seconds = 0.0
        self.overruns = 0
        self.timeouts = 0
        self.faults = 0
        self.disabled = False
        self.closed = False
        self._worker = _Worker(f"team-{index}") if budget.enforce else None

    def submit(self, fn: Callable[..., Any], *args: Any, budget_s: float, use_bank: bool) -> PendingCall:
        """Start `fn(*args)` for the team, to finish within `budget_s` (+ the bank when `use_bank`)."""
        deadline = budget_s + (self.bank_s if use_bank else 0.0)
        now = time.perf_counter()
        if self._worker is None:
            try:
                done = CallResult(fn(*args), None, time.perf_counter() - now)
            except Exception as exc:
                done = CallResult(None, _reason(exc), time.perf_counter() - now)
            return PendingCall(None, deadline, now, budget_s, use_bank, done)
        if not self._worker.alive:
            cause = self._worker.stopped_by
            reason = str(_WorkerStopped(cause)) if cause is not None else "the team's worker thread has stopped"
            return PendingCall(None, deadline, now, budget_s, use_bank, CallResult(None, reason))
        if self._worker.busy:
            return PendingCall(None, deadline, now, budget_s, use_bank,
                               CallResult(None, "still running an earlier call that missed its deadline"))
        return PendingCall(self._worker.submit(fn, args), deadline, now, budget_s, use_bank)

    def collect(self, call: PendingCall) -> CallResult:
        """The call's result, waiting at most until its deadline."""
        if call.done is not None:
            return call.done
        assert call.box is not None, "a call without a box is done at once"
        try:
            ok, value, seconds = call.box.get(timeout=max(0.0, call.submitted + call.deadline_s - time.perf_counter()))
        except queue.Empty:
            self.timeouts += 1
            if call.use_bank:
                self.bank_s = 0.0
            return CallResult(None, f"no answer within {call.deadline_s * 1000:.0f} ms", call.deadline_s)
        if call.use_bank and seconds > call.budget_s:
            self.overruns += 1
            self.bank_s = max(0.0, self.bank_s - (seconds - call.budget_s))
        if not ok:
            return CallResult(None, _reason(value), seconds)
        return CallResult(value, None, seconds)

    def call(self, fn: Callable[..., Any], *args: Any, budget_s: float, use_bank: bool) -> CallResult:
        """Run `fn(*args)` for the team within `budget_s` (+ the bank when `use_bank`)."""
        return self.collect(self.submit(fn, *args, budget_s=budget_s, use_bank=use_bank))

    def submit_act(self, observation: dict[str, Any], units: Sequence[int]) -> PendingCall:
        """Ask the team for this tick's actions; `collect_act` gets ``(actions, events)``."""
        return self.submit(self._decide, observation, units, budget_s=self.budget.tick_ms / 1000, use_bank=True)

    def collect_act(self, call: PendingCall) -> CallResult:
        result = self.collect(call)
        if result.fault is None:
            self.decisions += 1
            self.decision_seconds += result.seconds
            self.max_decision_seconds = max(self.max_decision_seconds, result.seconds)
        return result

    def act(self, observation: dict[str, Any], units: Sequence[int]) -> CallResult:
        return self.collect_act(self.submit_act(observation, units))

    def _decide(self, observation: dict[str, Any], units: Sequence[int]) -> tuple[list[int], list[Event]]:
        reply = self.team.act(observation)
        events: list[Event] = []
        try:
            return sanitize_actions(reply, units, self.index, events), events
        except MalformedReply as exc:
            raise _BadReply(str(exc)) from None
        except Exception as exc:  # a hostile object: its __len__, __iter__, __int__... raised
            raise _BadReply(f"reading it {_describe(exc)}") from None

    def counts(self) -> dict[str, Any]:
        """How often the team missed its budget or failed."""
        return {"overruns": self.overruns, "timeouts": self.timeouts, "faults": self.faults}

    def timing(self) -> dict[str, Any]:
        """Wall-clock figures: how long the team took to decide."""
        mean = self.decision_seconds / self.decisions if self.decisions else 0.0
        return {
            "decision_ms_mean": round(mean * 1000, 4),
            "decision_ms_max": round(self.max_decision_seconds * 1000, 4),
            "bank_left_s": round(self.bank_s, 3),
        }

    def close(self) -> None:
        """Close the team from this thread (so a hung worker cannot block it), then the worker; once."""
        if self.closed:
            return
        self.closed = True
        try:
            self.team.close()
        except Exception:
            pass  # a team failing to close must not break the match's own teardown
        if self._worker is not None:
            self._worker.stop()


def _reason(exc: BaseException) -> str:
    """A failed call's exception as the fault's reason."""
    if isinstance(exc, _BadReply):
        return f"malformed reply: {exc}"
    if isinstance(exc, _WorkerStopped):
        return str(exc)
    return _describe(exc)


def _describe(exc: BaseException) -> str:
    try:
        text = str(exc)
    except Exception:  # an exception whose __str__ raises
        text = "<unprintable>"
    if len(text) > 200:
        text = text[:197] + "..."
    return f"raised {type(exc).__name__}: {text}" if text else f"raised {type(exc).__name__}"
