"""A match's summary: the game's statistics (per unit and per team) and the win probability's
turning points, folded tick by tick from what the frames carry (events and ``win_prob``).

The match loop puts one in every result (``result["summary"]``); `replays` folds one from a
replay's frames, so old replays get their statistics too (and no turning points where their
frames have no win probability).  The game-specific part is the game's ``stats`` module
(``arena/games/<game>/stats.py``: a ``MatchStats(game, config, state)`` with ``add(events)``
and ``summary()``, and ``NOTABLE_EVENTS``, the kinds of event a timeline marks); a game without
one gets turning points only.

A turning point is one of the largest swings of team 0's win probability over `SWING_TICKS`
ticks: the biggest swing first, then the biggest that does not overlap it, and so on, at most
`MAX_TURNING_POINTS` of at least `MIN_SWING` each.  The final tick is left out: there the
probability becomes the result itself, which is the match's end, not a turn in it.
"""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import Any

from arena.games import Game
from arena.games.base import Event

SWING_TICKS = 10
"""The window a swing is measured over (one second of a headless match's game time)."""
MIN_SWING = 0.1
"""The smallest change of the probability that counts as a turning point."""
MAX_TURNING_POINTS = 5
MAX_EVENTS_PER_POINT = 6
"""Notable events (kills, goals) kept with a turning point: what happened in its window."""


def stats_kit(game: Game[Any, Any]) -> ModuleType | None:
    """A game's statistics module (``arena.games.<game>.stats``), or None if it has none."""
    try:
        return importlib.import_module(f"arena.games.{game.name}.stats")
    except ModuleNotFoundError:
        return None


class MatchSummary:
    """Folds a match's ticks into its summary: `add` every tick after the first, then `finish()`."""

    def __init__(self, game: Game[Any, Any], config: Any, state: Any, win_prob: float | None):
        kit = stats_kit(game)
        self.stats = kit.MatchStats(game, config, state) if kit is not None else None
        self.notable: frozenset[str] = kit.NOTABLE_EVENTS if kit is not None else frozenset()
        self.ticks: list[int] = [game.tick(state)]
        self.win_probs: list[float | None] = [win_prob]
        self.events: list[tuple[int, Event]] = []
        """The notable events, with their ticks."""

    def add(self, tick: int, events: list[Event], win_prob: float | None) -> None:
        """One tick: its events and team 0's win probability at its end (None without a model)."""
        if self.stats is not None:
            self.stats.add(events)
        self.ticks.append(tick)
        self.win_probs.append(win_prob)
        notable = self.notable
        for event in events:
            if event.get("type") in notable:
                self.events.append((tick, event))

    def finish(self) -> dict[str, Any]:
        """``{"stats": {"units": [...], "teams": [...]} or None, "turning_points": [...] or None}``;
        turning points are None when the match had no win probability."""
        return {"stats": self.stats.summary() if self.stats is not None else None,
                "turning_points": self.turning_points()}

    def turning_points(self) -> list[dict[str, Any]] | None:
        """The largest swings, biggest first: each ``{"tick", "from_tick", "before", "after",
        "swing", "events"}`` (``swing`` is ``after - before``, for team 0; ``tick`` is where the
        swing ends, the place to jump to)."""
        if any(p is None for p in self.win_probs):
            return None
        probs: list[float] = [p for p in self.win_probs if p is not None]
        ticks = self.ticks
        # The last entry is the final state when the match ended by its rules; a stopped match's
        # last state is an ordinary one, but leaving it out costs one tick of one swing.
        last = len(probs) - 1
        swings = []
        for i in range(1, last):
            start = max(0, i - SWING_TICKS)
            change = probs[i] - probs[start]
            if abs(change) >= MIN_SWING:
                swings.append((abs(change), -i, start, i))
        swings.sort(reverse=True)
        chosen: list[tuple[int, int]] = []
        for _, _, start, end in swings:
            if len(chosen) == MAX_TURNING_POINTS:
                break
            if all(end <= s or start >= e for s, e in chosen):
                chosen.append((start, end))
        points = []
        for start, end in chosen:
            first, final = ticks[start], ticks[end]
            inside = [{"tick": tick, **event} for tick, event in self.events if first < tick <= final]
            points.append({"tick": final, "from_tick": first, "before": probs[start], "after": probs[end],
                           "swing": round(probs[end] - probs[start], 4), "events": inside[:MAX_EVENTS_PER_POINT]})
        return points
