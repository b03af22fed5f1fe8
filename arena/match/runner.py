"""Calling a team under a deadline, so that a slow, hung or crashing team cannot stall a match.

Each team's calls run on a worker thread of its own.  The match waits for an answer at most
until the deadline (the per-tick budget plus what is left of the team's overage bank); a call
still running then is abandoned, never awaited forever, and the team plays its no-op.  An
answer that comes after the budget but before the deadline is used, and its overage is drawn
from the bank (the rule of Kaggle environments and Lux AI).  A call that misses the deadline
empties the bank.

A Python thread cannot be killed: a team that never returns keeps its (daemon) thread.  Teams
that are not trusted should run out of process (`process(cmd=...)`), where closing the team
kills its process group.
"""

from __future__ import annotations

import queue
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable

from arena.games.config import param


@dataclass(frozen=True)
class TimeBudget:
    """How much time a team may take, and what happens to a team that keeps failing."""

    tick_ms: float = param(100.0, "time a team may take to answer one tick, in ms", min=0.0)
    bank_s: float = param(10.0, "overage bank per match: extra seconds spread over all ticks", min=0.0)
    setup_s: float = param(10.0, "time a team may take to reset (load weights, start a process)", min=0.0)
    max_faults: int = param(3, "faults (exceptions, timeouts, garbage replies) before the policy applies", min=1)
    on_max_faults: str = param("forfeit", "'forfeit' ends the match as a loss; 'noop' plays no-ops to the end")
    enforce: bool = param(True, "false: call teams on the match thread with no deadline (trusted teams only)")

    def __post_init__(self) -> None:
        if self.on_max_faults not in ("forfeit", "noop"):
            from arena.games.base import ConfigError

            raise ConfigError("on_max_faults", f"must be 'forfeit' or 'noop', got {self.on_max_faults!r}")


class _Worker:
    """A daemon thread running one call at a time; `busy` while a call is unfinished."""

    def __init__(self, name: str):
        self._requests: queue.SimpleQueue = queue.SimpleQueue()
        self.busy = False
        threading.Thread(target=self._run, name=name, daemon=True).start()

    def submit(self, fn: Callable, args: tuple) -> queue.SimpleQueue:
        box: queue.SimpleQueue = queue.SimpleQueue()
        self.busy = True
        self._requests.put((fn, args, box))
        return box

    def stop(self) -> None:
        self._requests.put(None)

    def _run(self) -> None:
        while True:
            item = self._requests.get()
            if item is None:
                return
            fn, args, box = item
            start = time.perf_counter()
            try:
                outcome = (True, fn(*args))
            except BaseException as exc:  # a team's failure of any kind is reported, not raised here
                outcome = (False, exc)
            self.busy = False
            box.put((*outcome, time.perf_counter() - start))


@dataclass
class CallResult:
    """What one call to a team gave: its value, or the fault that replaced it."""

    value: Any = None
    fault: str | None = None
    seconds: float = 0.0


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
        self._worker = _Worker(f"team-{index}") if budget.enforce else None

    def call(self, fn: Callable, *args: Any, budget_s: float, use_bank: bool) -> CallResult:
        """Run `fn(*args)` for the team within `budget_s` (+ the bank when `use_bank`)."""
        if self._worker is None:
            start = time.perf_counter()
            try:
                return CallResult(fn(*args), None, time.perf_counter() - start)
            except Exception as exc:
                return CallResult(None, _describe(exc), time.perf_counter() - start)
        if self._worker.busy:
            return CallResult(None, "still running an earlier call that missed its deadline")
        deadline = budget_s + (self.bank_s if use_bank else 0.0)
        box = self._worker.submit(fn, args)
        try:
            ok, value, seconds = box.get(timeout=deadline)
        except queue.Empty:
            self.timeouts += 1
            if use_bank:
                self.bank_s = 0.0
            return CallResult(None, f"no answer within {deadline * 1000:.0f} ms", deadline)
        if use_bank and seconds > budget_s:
            self.overruns += 1
            self.bank_s = max(0.0, self.bank_s - (seconds - budget_s))
        if not ok:
            return CallResult(None, _describe(value), seconds)
        return CallResult(value, None, seconds)

    def act(self, observation: dict[str, Any]) -> CallResult:
        result = self.call(self.team.act, observation, budget_s=self.budget.tick_ms / 1000, use_bank=True)
        if result.fault is None:
            self.decisions += 1
            self.decision_seconds += result.seconds
            self.max_decision_seconds = max(self.max_decision_seconds, result.seconds)
        return result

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
        """Close the team from this thread (so a hung worker cannot block it), then the worker."""
        try:
            self.team.close()
        except Exception:
            pass  # a team failing to close must not break the match's own teardown
        if self._worker is not None:
            self._worker.stop()


def _describe(exc: BaseException) -> str:
    text = str(exc)
    if len(text) > 200:
        text = text[:197] + "..."
    return f"raised {type(exc).__name__}: {text}" if text else f"raised {type(exc).__name__}"
