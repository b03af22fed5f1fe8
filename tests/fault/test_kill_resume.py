"""kill -9 at random moments: a match process loses at most one second of ticks, and a tournament
resumed after every kill ends with exactly its planned matches and the uninterrupted standings.

Matches: real `python -m arena.cli match` processes (and the server's live `MatchProcess`)
playing in real time at `RATE` ticks a second, killed at 20 seeded moments.  The progress signal
is a JSON-lines bot (one of the two teams) that writes every tick it is asked about to a file: a
tick it sees has had its frame handed to the replay writer.  The salvaged replay must end no more
than `RATE` ticks (one second of game time) before the tick reached, never after it, and
re-simulate.

Tournaments: one `arena tournament` of 200 short matches, killed 20 times (at seeded counts of
recorded results, each after a random fraction of a match, the first during start-up) and resumed
each time, alternating the serial and pool runners.
"""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import threading
import time
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
RATE = 50
"""Ticks a second of the killed matches; the writer flushes once a second of game time (RATE ticks)."""
KILLS = 20
SEED = 907

PROGRESS_BOT = textwrap.dedent("""
    # A JSON-lines bot that plays no-ops and writes each tick it is asked about (and its pid) to a file.
    import json, os, sys
    out = os.open(sys.argv[1], os.O_WRONLY | os.O_CREAT)
    for line in sys.stdin:
        message = json.loads(line)
        if message["type"] == "start":
            os.pwrite(out, f"{os.getpid()} -1".ljust(32).encode(), 0)
            print(json.dumps({"type": "ready"}), flush=True)
        elif message["type"] == "observation":
            os.pwrite(out, f"{os.getpid()} {message['tick']}".ljust(32).encode(), 0)
            print(json.dumps({"actions": {}}), flush=True)
        else:
            break
""")


def _read_progress(path: Path) -> tuple[int, int]:
    """(bot pid, last tick seen); (0, -1) before the bot wrote anything."""
    try:
        pid, tick = path.read_text().split()
    except (FileNotFoundError, ValueError):
        return 0, -1
    return int(pid), int(tick)


def _alive(pid: int) -> bool:
    from arena.tournament.runners import _alive as alive

    return alive(pid)


def _wait_gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not _alive(pid):
            return True
        time.sleep(0.01)
    return False


def _kill_cli_match(lane: Path, bot: Path, delay: float) -> tuple[int, Path]:
    """Start `arena match` in real time, kill -9 it `delay` s after its first tick; (tick reached, .part file)."""
    progress = lane / "progress"
    team = f"process(cmd='{sys.executable} {bot} {progress}')"
    proc = subprocess.Popen([sys.executable, "-m", "arena.cli", "match", "--game", "rts", "--scenario", "10v10",
                             "--teams", team, "random", "--seed", str(int(delay * 1000)), "--max-ticks", "100000",
                             "--ticks-per-second", str(RATE), "--tick-ms", "1000", "--bank-s", "60",
                             "--replay-dir", str(lane / "replays")],
                            cwd=ROOT, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 30
        while _read_progress(progress)[1] < 1:
            assert proc.poll() is None, proc.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "the match did not start"
            time.sleep(0.005)
        time.sleep(delay)
        proc.send_signal(signal.SIGKILL)
        proc.wait(5)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    bot_pid, _ = _read_progress(progress)
    # The bot sees its input close and exits; only then is the last tick it saw final.
    assert _wait_gone(bot_pid), "the bot outlived its match"
    (part,) = (lane / "replays").glob("*.mcap.part")
    return _read_progress(progress)[1], part


def _kill_live_match(lane: Path, delay: float) -> tuple[int, Path]:
    """The server's match process (web_viewer.live.MatchProcess): kill -9 it `delay` s after its first frame."""
    from arena.match import MatchSetup, TimeBudget
    from web_viewer.live import MatchProcess

    ticks: list[int] = []
    first = threading.Event()

    def on_message(message: dict[str, Any], text: str) -> None:
        if message.get("type") == "frame":
            ticks.append(message["frame"]["tick"])
            first.set()

    setup = MatchSetup(game="soccer", teams=("random", "scripted"), scenario="4v4", seed=int(delay * 1000),
                       overrides={"max_ticks": 100000}, budget=TimeBudget(tick_ms=1000.0, bank_s=60.0),
                       ticks_per_second=float(RATE))
    live = MatchProcess(setup, str(lane / "replays"), on_message)
    live.start()
    try:
        assert first.wait(30), "the live match did not start"
        time.sleep(delay)
        os.kill(live.pid, signal.SIGKILL)
        deadline = time.monotonic() + 10
        while live.exitcode is None and time.monotonic() < deadline:  # the reader drains the pipe, reports, releases
            time.sleep(0.01)
    finally:
        live.join(1)
    assert live.exitcode == -signal.SIGKILL and "crashed" in live.result["end_reason"]
    (part,) = (lane / "replays").glob("*.mcap.part")
    # The pipe is the first sink: a frame sent up it may not have reached the writer.
    return ticks[-1], part


@pytest.mark.slow
def test_kill_9_of_a_match_loses_at_most_one_second_of_ticks(tmp_path):
    import replays

    rng = random.Random(SEED)
    moments = [(i, rng.uniform(0.0, 2.0)) for i in range(KILLS)]
    bot = tmp_path / "progress_bot.py"
    bot.write_text(PROGRESS_BOT)
    results: dict[int, tuple[int, Path]] = {}
    errors: list[BaseException] = []

    def lane(kills: list[tuple[int, float]]) -> None:
        try:
            for i, delay in kills:
                directory = tmp_path / f"kill{i}"
                directory.mkdir()
                # Every fifth kill is of the live server's match process, the rest of `arena match`.
                results[i] = _kill_live_match(directory, delay) if i % 5 == 4 else _kill_cli_match(directory, bot, delay)
        except BaseException as exc:  # re-raised on the test's thread
            errors.append(exc)

    # Real-time matches mostly wait: four at a time still leave the machine's two cores room.
    threads = [threading.Thread(target=lane, args=(moments[k::4],)) for k in range(4)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join(300)
    if errors:
        raise errors[0]
    losses = []
    for i, delay in moments:
        reached, part = results[i]
        report = replays.salvage(part)
        kept = report["last_tick"]
        losses.append(reached - kept)
        assert reached - RATE <= kept <= reached + 1, (
            f"kill {i} ({delay:.2f} s in): reached tick {reached}, the salvaged replay ends at {kept}")
        with replays.open(report["output"]) as replay:
            assert [f["tick"] for f in replay.frames()] == list(range(1, kept + 1))
        assert replays.verify(report["output"]).ok
    print(f"ticks lost per kill (of {RATE} a second): {sorted(losses)}")
    assert max(losses) <= RATE and len({i for i, _ in moments}) == KILLS


# -- tournaments -------------------------------------------------------------------------------------

TOURNAMENT = ["--game", "soccer", "--scenario", "4v4", "--teams", "random", "random(seed=1)", "scripted", "aggressive",
              "defensive", "--games", "20", "--max-ticks", "6", "--seed", "5", "--json",
              # A generous budget: however loaded the machine, no team is late, so every run plays
              # exactly the same matches (this is about resuming, not budgets).
              "--tick-ms", "1000", "--bank-s", "60"]
PLANNED = 200  # 5 teams: 10 pairings x 20 games


def _tournament(out: Path, resume: bool, runner: str) -> subprocess.Popen:
    args = [*TOURNAMENT, "--out", str(out), "--runner", runner, "--workers", "2"]
    if resume:
        args.append("--resume")
    return subprocess.Popen([sys.executable, "-m", "arena.cli", "tournament", *args], cwd=ROOT, env=ENV,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _outcome(record: dict[str, Any]) -> tuple:
    return record["teams"], record["seed"], record["winner"], record["score"], record["ticks"], record["final_hash"]


def _lines(path: Path) -> int:
    try:
        return path.read_bytes().count(b"\n")
    except FileNotFoundError:
        return 0


@pytest.mark.slow
def test_a_tournament_killed_20_times_and_resumed_ends_with_the_uninterrupted_standings(tmp_path):
    import replays
    from arena.tournament import SerialRunner, read_plan, run_tournament
    from arena.tournament.results import read_results

    rng = random.Random(SEED)
    out = tmp_path / "killed"
    results = out / "results.jsonl"
    seen_counts = [0]
    for k in range(KILLS):
        proc = _tournament(out, resume=k > 0, runner="pool" if k % 4 == 1 else "serial")
        try:
            if k % 5 == 0:  # during start-up: the plan, the lock, the results file, the pool
                time.sleep(rng.uniform(0.05, 0.5))
            else:  # after a few more results, at a random point of the next match
                target = seen_counts[-1] + rng.randrange(1, 13)
                deadline = time.monotonic() + 60
                while _lines(results) < target and proc.poll() is None and time.monotonic() < deadline:
                    time.sleep(0.002)
                time.sleep(rng.uniform(0.0, 0.02))
            assert proc.poll() is None, f"run {k} ended before its kill: {proc.communicate()[1][-2000:]}"
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        seen_counts.append(len(read_results(results)))
    final = _tournament(out, resume=True, runner="pool")
    stdout, stderr = final.communicate(timeout=300)
    assert final.returncode == 0, stderr[-3000:]
    resumed = json.loads(stdout)

    records = read_results(results)
    ids = [r["id"] for r in records]
    plan = read_plan(out)
    assert plan.matches_planned == PLANNED
    assert len(ids) == len(set(ids)) == PLANNED, "every planned match exactly once"
    assert all(r["failed"] is None for r in records)
    replay_files = {p.name for p in (out / "replays").iterdir()}
    assert replay_files == {Path(r["replay"]).name for r in records}, "no replay left over, none missing"
    for record in records[::10]:
        replays.check(out / record["replay"])

    whole = run_tournament(plan, tmp_path / "whole", SerialRunner(), progress=False)
    assert resumed["standings"] == whole["standings"]
    assert resumed["matrix"] == whole["matrix"] and resumed["sides"] == whole["sides"]
    expected = {r["id"]: _outcome(r) for r in read_results(tmp_path / "whole" / "results.jsonl")}
    assert {r["id"]: _outcome(r) for r in records} == expected
    print(f"results recorded at each kill: {seen_counts[1:]}")
    assert seen_counts[-1] < PLANNED and len(set(seen_counts)) > KILLS // 2
