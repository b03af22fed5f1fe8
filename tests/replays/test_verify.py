"""verify: re-simulation from the header and actions, and the first divergent tick."""

from __future__ import annotations

import pytest

import replays
from arena.games import TickRng
from replays import ReplayError


def _altered_action(replay, tick):
    """(unit, action) changing the state reached at `tick` when played at tick - 1."""
    game = replay.game
    before = replay.state_at(tick - 1)
    frame = replay.frame_at(tick)
    rng = TickRng(replay.header["seed"])
    for unit in range(len(frame["actions"])):
        for action in range(game.num_actions(replay.config)):
            if action == frame["actions"][unit]:
                continue
            joint = list(frame["actions"])
            joint[unit] = action
            after, _ = game.step(before, joint, rng.for_tick(tick - 1))
            if game.state_hash(after) != frame["hash"]:
                return unit, action
    raise AssertionError("no action changes this tick")


def test_verify_passes_on_a_real_replay(recorded):
    report = replays.verify(recorded["path"])
    assert report.ok, str(report)
    assert report.ticks_checked == recorded["result"]["ticks"]
    assert str(report).startswith("OK")


@pytest.mark.parametrize("tick", [1, 23])
def test_verify_reports_the_first_divergent_tick(recorded, tmp_path, rewrite_replay, tick):
    with replays.open(recorded["path"]) as replay:
        unit, action = _altered_action(replay, tick)

    def alter(frame):
        if frame["tick"] == tick:
            frame["actions"][unit] = action
        return frame

    forged = rewrite_replay(recorded["path"], tmp_path / "forged.mcap", frame=alter)
    report = replays.verify(forged)
    assert not report.ok
    assert report.divergent_tick == tick
    assert report.ticks_checked == tick - 1
    assert f"first divergent tick {tick}" in str(report)


def test_verify_reports_a_missing_tick(recorded, tmp_path, rewrite_replay):
    def renumber(frame):
        if frame["tick"] >= 30:
            frame["tick"] += 1
        return frame

    forged = rewrite_replay(recorded["path"], tmp_path / "gap.mcap", frame=renumber)
    report = replays.verify(forged)
    assert not report.ok and report.divergent_tick == 30 and "missing" in report.reason


def test_verify_refuses_garbage(tmp_path):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"\x00" * 100)
    with pytest.raises(ReplayError):
        replays.verify(bad)
