"""A live match's tick loop runs under SCHED_FIFO where the OS grants it, and nothing it starts
(the teams' worker threads, subprocess bots) inherits it (arena/match/realtime.py)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from ai.process import child_pids
from arena.match import MatchSetup
from arena.match.realtime import request_realtime
from web_viewer.live import MatchProcess

BOT = Path(__file__).parents[1] / "fault" / "bots" / "matrix_bot.py"
POLICY = ~getattr(os, "SCHED_RESET_ON_FORK", 0)
"""Masks the reset-on-fork flag out of what `os.sched_getscheduler` returns."""


def on_a_thread(work):
    """`work()` on a throwaway thread (so that this test's own thread never changes policy)."""
    out = []
    thread = threading.Thread(target=lambda: out.append(work()))
    thread.start()
    thread.join()
    return out[0]


GRANTED = on_a_thread(request_realtime)
needs_realtime = pytest.mark.skipif(not GRANTED, reason="this machine refuses SCHED_FIFO (no CAP_SYS_NICE, "
                                                        "RLIMIT_RTPRIO 0): live matches keep normal priority")


def policy(tid: int) -> int:
    return os.sched_getscheduler(tid) & POLICY


def test_a_refused_request_says_so(monkeypatch):
    def refuse(pid, policy, param):
        raise PermissionError(1, "Operation not permitted")

    monkeypatch.setattr(os, "sched_setscheduler", refuse)
    assert on_a_thread(request_realtime) is False


@needs_realtime
def test_a_granted_thread_runs_fifo_and_what_it_starts_does_not():
    def work():
        assert request_realtime()
        mine = policy(0)
        seen = []
        child_thread = threading.Thread(target=lambda: seen.append(policy(0)))
        child_thread.start()
        child_thread.join()
        child = subprocess.run([sys.executable, "-c", "import os; print(os.sched_getscheduler(0))"],
                               capture_output=True, text=True, check=True)
        return mine, seen[0], int(child.stdout)

    assert on_a_thread(work) == (os.SCHED_FIFO, os.SCHED_OTHER, os.SCHED_OTHER)


def live_match(realtime: bool, bot: bool):
    """A live RTS match at 20 ticks/s, started and played until a health message has come."""
    messages = []
    teams = (f"process(cmd='{sys.executable} {BOT} play 0')" if bot else "random", "scripted")
    setup = MatchSetup(game="rts", teams=teams, scenario="10v10", seed=5, overrides={"max_ticks": 400},
                       ticks_per_second=20)
    match = MatchProcess(setup, None, lambda message, text: messages.append(message), realtime=realtime)
    match.start()
    deadline = time.monotonic() + 30
    while not any(m["type"] == "health" for m in messages):
        assert time.monotonic() < deadline and match.result is None, messages[-1:]
        time.sleep(0.05)
    return match, messages


def tasks(pid: int) -> list[int]:
    return [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]


@needs_realtime
def test_a_live_match_loop_runs_fifo_and_its_bot_and_team_threads_do_not():
    match, messages = live_match(realtime=True, bot=True)
    try:
        assert [m["realtime"] for m in messages if m["type"] == "health"][-1] is True
        assert policy(match.pid) == os.SCHED_FIFO  # the process's main thread plays the match
        others = [tid for tid in tasks(match.pid) if tid != match.pid]
        assert others and all(policy(tid) == os.SCHED_OTHER for tid in others)  # control, team workers
        (bot,) = child_pids(match.pid)
        assert policy(bot) == os.SCHED_OTHER
    finally:
        match.stop()
        match.join(10)


def test_a_live_match_without_realtime_keeps_normal_priority():
    match, messages = live_match(realtime=False, bot=False)
    try:
        assert [m["realtime"] for m in messages if m["type"] == "health"][-1] is False
        assert all(policy(tid) == os.SCHED_OTHER for tid in tasks(match.pid))
    finally:
        match.stop()
        match.join(10)
