"""Crash safety: a killed writer, truncated and damaged files, salvage."""

from __future__ import annotations

import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import replays
from replays import ReplayError, ReplayWriter

ROOT = Path(__file__).resolve().parents[2]

CHILD = textwrap.dedent("""
    import sys
    import arena.games.rts  # noqa: F401
    from arena.match import MatchSetup, TimeBudget
    from arena.matches import new_match
    from replays import ReplayWriter

    class Announce:
        def start(self, header): pass
        def take_tick(self, record): print(record.tick, flush=True)
        def finish(self, result): return None

    setup = MatchSetup(game="rts", teams=("random", "random"), overrides={"max_ticks": 100000},
                       budget=TimeBudget(enforce=False), ticks_per_second=50.0,
                       start_time="2025-01-01T00:00:00+00:00")
    # The writer comes first: a tick is announced only once the writer has taken it.
    new_match(setup, [ReplayWriter(sys.argv[1]), Announce()]).run()
""")


def test_kill_9_then_salvage_keeps_every_complete_tick(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    child = subprocess.Popen([sys.executable, "-c", CHILD, str(tmp_path)], stdout=subprocess.PIPE, env=env, cwd=ROOT,
                             text=True)
    try:
        first = child.stdout.readline()
        assert first.strip() == "1", first
        started = time.monotonic()
        last = 1
        while time.monotonic() - started < 1.5:
            line = child.stdout.readline()
            if not line:
                break
            last = int(line)
        os.kill(child.pid, signal.SIGKILL)
        rest = child.stdout.read()
        for line in rest.split():
            last = int(line)  # ticks announced before the kill landed
    finally:
        child.kill()
        child.wait()
    assert child.returncode == -signal.SIGKILL
    parts = list(tmp_path.glob("*.mcap.part"))
    assert len(parts) == 1 and not list(tmp_path.glob("*.mcap"))
    with pytest.raises(ReplayError, match="incomplete"):
        replays.open(parts[0])
    report = replays.salvage(parts[0])
    kept = report["ticks_kept"]
    # At most one second of game time (50 ticks) is lost; nothing announced is invented.
    assert last - 50 <= kept <= last, (kept, last)
    assert not parts[0].exists()
    with replays.open(report["output"]) as replay:
        assert replay.ticks == kept and replay.result is None
        assert [f["tick"] for f in replay.frames()] == list(range(1, kept + 1))
        assert replay.salvaged["ticks_kept"] == kept
    assert replays.verify(report["output"]).ok


def test_a_writer_killed_before_its_first_chunk_leaves_a_replay_of_no_tick(tmp_path):
    """What is on disk right after the writer's start (before the first second's chunk) is
    enough for salvage: the header, as a replay of the initial state."""
    from arena.match import MatchSetup
    from arena.matches import new_match

    writer = ReplayWriter(tmp_path)
    writer.start(new_match(MatchSetup(game="rts", teams=("random", "random"), seed=1), []).header)
    part = tmp_path / "killed.mcap.part"
    part.write_bytes(writer.part_path.read_bytes())  # the bytes the OS has: what a SIGKILL leaves
    report = replays.salvage(part)
    assert (report["ticks_kept"], report["has_result"]) == (0, False)
    with replays.open(report["output"]) as replay:
        assert replay.ticks == 0 and replay.header["seed"] == 1
    assert replays.verify(report["output"]).ok


def _cuts(size: int) -> list[int]:
    return sorted({*range(0, size, max(1, size // 100)), 7, 8, 9, size - 1, size - 9})


def test_truncated_files_give_a_prefix_or_a_clear_error(recorded, tmp_path):
    source = recorded["path"].read_bytes()
    frames = [f for f in recorded["frames"]]
    kept_before = -1
    salvaged = errors = 0
    for cut in _cuts(len(source)):
        part = tmp_path / f"cut{cut}.mcap.part"
        part.write_bytes(source[:cut])
        with pytest.raises(ReplayError):
            replays.open(part)
        try:
            report = replays.salvage(part)
        except ReplayError as exc:
            assert "\n" not in str(exc)
            assert not salvaged, f"cut at {cut}: a shorter file could be salvaged, this one not: {exc}"
            errors += 1
            continue
        salvaged += 1
        with replays.open(report["output"]) as replay:
            got = list(replay.frames())
        assert got == frames[: len(got)], f"cut at {cut}: not a prefix"
        assert report["ticks_kept"] == len(got) >= kept_before, cut  # a longer file never keeps less
        kept_before = len(got)
        os.unlink(report["output"])
    assert salvaged > 50 and errors >= 1  # the first bytes (schemas, header) hold no match yet
    assert kept_before >= len(frames) - 15  # the last cut keeps all but the last second


def test_damaged_files_give_data_or_a_clear_error(recorded, tmp_path):
    source = recorded["path"].read_bytes()
    rng = random.Random(7)
    outcomes = {"ok": 0, "error": 0}
    for i in range(60):
        damaged = bytearray(source)
        at = rng.randrange(len(damaged))
        damaged[at] ^= 1 << rng.randrange(8)
        path = tmp_path / f"flip{i}.mcap"
        path.write_bytes(bytes(damaged))
        try:
            with replays.open(path) as replay:
                list(replay.frames())
                replay.state_at(replay.ticks)
                replays.verify(replay)
            outcomes["ok"] += 1
        except ReplayError as exc:
            assert "\n" not in str(exc)
            outcomes["error"] += 1
        try:
            report = replays.salvage(path, output=tmp_path / f"flip{i}.salvaged.mcap")
        except ReplayError as exc:
            assert "\n" not in str(exc)
        else:
            with replays.open(report["output"]) as replay:
                assert len(list(replay.frames())) == report["ticks_kept"]
    assert outcomes["error"] > 0


@pytest.mark.parametrize("content", [b"", b"\x89MCAP0\r\n", b"not an mcap file at all\n" * 20, bytes(range(256)) * 4])
def test_non_replays_are_refused(tmp_path, content):
    path = tmp_path / "bad.mcap"
    path.write_bytes(content)
    with pytest.raises(ReplayError) as info:
        replays.open(path)
    assert "\n" not in str(info.value)
    with pytest.raises(ReplayError):
        replays.salvage(path)
    assert path.read_bytes() == content  # nothing is overwritten
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.mcap"]


def test_missing_file(tmp_path):
    with pytest.raises(ReplayError, match="no such file"):
        replays.open(tmp_path / "nope.mcap")


def test_salvage_dir(recorded, tmp_path):
    source = recorded["path"].read_bytes()
    (tmp_path / "a.mcap.part").write_bytes(source[: len(source) * 2 // 3])
    (tmp_path / "b.mcap.part").write_bytes(b"garbage")
    (tmp_path / "c.mcap").write_bytes(source)
    (tmp_path / "d.mcap.part").write_bytes(source)  # finished, killed before the rename
    reports = {Path(r["source"]).name: r for r in replays.salvage_dir(tmp_path)}
    assert set(reports) == {"a.mcap.part", "b.mcap.part", "d.mcap.part"}
    assert reports["a.mcap.part"]["ticks_kept"] > 0 and Path(reports["a.mcap.part"]["output"]).name == "a.mcap"
    assert "error" in reports["b.mcap.part"]
    assert reports["d.mcap.part"]["source_complete"] and reports["d.mcap.part"]["has_result"]
    with replays.open(tmp_path / "d.mcap") as replay:
        assert replay.result is not None and replay.ticks == recorded["result"]["ticks"]
    assert (tmp_path / "c.mcap").read_bytes() == source
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.mcap", "b.mcap.part", "c.mcap", "d.mcap"]
    assert replays.salvage_dir(tmp_path / "missing") == []


def test_salvage_never_overwrites(recorded, tmp_path):
    source = recorded["path"].read_bytes()
    (tmp_path / "x.mcap").write_bytes(b"precious")
    (tmp_path / "x.mcap.part").write_bytes(source[: len(source) // 2])
    report = replays.salvage(tmp_path / "x.mcap.part")
    assert Path(report["output"]).name == "x-2.mcap"
    assert (tmp_path / "x.mcap").read_bytes() == b"precious"
