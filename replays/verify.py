"""Verify: re-simulate a replay from its header and recorded actions, comparing every state hash.

The match loop steps ``game.step(state, actions, TickRng(seed).for_tick(tick))`` and records the
joint action it passed in (before the engine's own validation turned illegal actions into
no-ops), so re-simulating in the lenient mode reproduces every tick.  The first tick whose hash
differs is reported; nothing after a divergence is meaningful.  The file's CRCs are checked
first (`Replay.check`): a damaged file is a `ReplayError`, not a divergence.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass
from typing import Any

from arena.games import TickRng
from arena.games.base import ArenaError
from replays.reader import Replay, ReplayError, _describe
from replays.reader import open as open_replay
from replays.schema import REPLAY_FORMAT, VERIFIABLE_FORMATS


@dataclass
class VerifyReport:
    """What `verify` found.  `ok` is True when every recorded hash was reproduced."""

    path: str
    ok: bool
    ticks_checked: int
    first_tick: int
    last_tick: int
    divergent_tick: int | None = None
    expected_hash: str | None = None
    actual_hash: str | None = None
    reason: str | None = None

    def to_data(self) -> dict[str, Any]:
        return asdict(self)

    def __str__(self) -> str:
        if self.ok:
            return (f"OK: {self.path}: re-simulated ticks {self.first_tick}..{self.last_tick}; "
                    f"all {self.ticks_checked} state hashes match")
        where = f"tick {self.divergent_tick}"
        detail = self.reason or f"recorded hash {self.expected_hash}, re-simulation gives {self.actual_hash}"
        return (f"DIVERGED: {self.path}: first divergent tick {self.divergent_tick} ({where}: {detail}); "
                f"{self.ticks_checked} ticks matched before it")


def verify(replay: str | os.PathLike[str] | Replay) -> VerifyReport:
    """Re-simulate `replay` (a path or an open `Replay`) and compare every tick's state hash."""
    if isinstance(replay, Replay):
        return _verify(replay)
    with open_replay(replay) as opened:
        return _verify(opened)


def _verify(replay: Replay) -> VerifyReport:
    replay.check()
    if replay.format not in VERIFIABLE_FORMATS:
        raise ReplayError(f"{replay.path}: a {replay.format} replay, whose state hashes this Arena does not "
                          f"compute ({REPLAY_FORMAT}); it can be read and forked from, not verified")
    game, header = replay.game, replay.header
    state = replay.initial_state()
    tick = replay.first_tick
    report = VerifyReport(path=str(replay.path), ok=True, ticks_checked=0, first_tick=tick, last_tick=tick)

    def diverged(at: int, expected: str | None, actual: str | None, reason: str | None = None) -> VerifyReport:
        report.ok = False
        report.divergent_tick = at
        report.expected_hash = expected
        report.actual_hash = actual
        report.reason = reason
        return report

    initial_hash = game.state_hash(state)
    if header["initial"].get("hash") != initial_hash:
        return diverged(tick, header["initial"].get("hash"), initial_hash, "the header's initial state does not "
                        "match its recorded hash")
    try:
        rng = TickRng(int(header["seed"]))
    except (TypeError, ValueError, OverflowError) as exc:
        raise ReplayError(f"{replay.path}: bad seed in header: {_describe(exc)}") from None
    for frame in replay.frames():
        expected_tick = tick + 1
        recorded = frame.get("tick")
        if recorded != expected_tick:
            return diverged(expected_tick, None, None, f"frame for tick {expected_tick} is missing "
                            f"(the next frame is tick {recorded})")
        try:
            state, _ = game.step(state, frame["actions"], rng.for_tick(game.tick(state)))
        except (ArenaError, KeyError, TypeError, ValueError) as exc:
            return diverged(expected_tick, frame.get("hash"), None, f"the recorded actions do not replay: "
                            f"{_describe(exc)}")
        actual = game.state_hash(state)
        tick = expected_tick
        if actual != frame.get("hash"):
            return diverged(tick, frame.get("hash"), actual)
        report.ticks_checked += 1
        report.last_tick = tick
    result = replay.result
    if result is not None and result.get("final_hash") not in (None, game.state_hash(state)):
        return diverged(tick, result.get("final_hash"), game.state_hash(state),
                        "the result's final hash does not match the last state")
    return report
