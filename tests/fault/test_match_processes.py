"""Live match processes (web_viewer/live.py) leave nothing behind, found by bench/soak.py:

- one that dies mid-match (SIGKILL, the OOM killer, a segfault) takes its subprocess bots along,
  and what they started (the bots of killed match processes slept on for an hour);
- one that ends leaves no fd in the server (three a match waited for a full garbage collection:
  hundreds in a 10-minute soak).
"""

from __future__ import annotations

import gc
import os
import signal
import sys
import time
from pathlib import Path

import pytest

from ai.process import child_pids
from ai.process_cap import _find_root, enforcement
from arena.match import MatchSetup
from web_viewer.live import MatchProcess

BOTS = Path(__file__).parent / "bots"
GONE_S = 2.0
"""The bot dies at once (a death signal); its children go when the server sweeps their cgroup."""


def running(pid):
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            return stat.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def bot_groups(match_pid):
    """The bot cgroups (pids and memory) of a match process."""
    roots = [r for r in (_find_root("pids"), _find_root("memory")) if r is not None]
    return [group for root in roots for group in root.glob(f"arena-bot-{match_pid}-*")]


def kill_while_the_bot_sleeps(mode):
    """A live match whose bot stops answering at tick 3; its match process SIGKILLed while it waits.
    Returns (messages, the bot's pid, the pids of the bot's children, the match process's pid)."""
    messages = []
    spec = f"process(cmd='{sys.executable} {BOTS / 'matrix_bot.py'} {mode} 3')"
    setup = MatchSetup(game="rts", teams=(spec, "scripted"), scenario="10v10", seed=5, overrides={"max_ticks": 100},
                       ticks_per_second=20)
    match = MatchProcess(setup, None, lambda message, text: messages.append(message))
    match.start()
    deadline = time.monotonic() + 30
    while not any(m["type"] == "frame" and m["frame"]["tick"] >= 3 for m in messages):
        assert time.monotonic() < deadline and match.result is None, messages[-1:]
        time.sleep(0.02)
    time.sleep(0.3)  # the bot now sleeps; the match waits for it (its bank: 10 s)
    pid = match.pid
    (bot,) = child_pids(pid)
    grandchildren = child_pids(bot)
    os.kill(pid, signal.SIGKILL)
    deadline = time.monotonic() + 10
    while match.result is None:
        assert time.monotonic() < deadline
        time.sleep(0.02)
    return messages, bot, grandchildren, pid


def wait_until_gone(pids, match_pid):
    deadline = time.monotonic() + GONE_S
    while any(running(p) for p in pids) or bot_groups(match_pid):
        if time.monotonic() > deadline:
            return [p for p in pids if running(p)], bot_groups(match_pid)
        time.sleep(0.02)
    return [], []


def test_a_bot_dies_with_its_match_process():
    messages, bot, _, match_pid = kill_while_the_bot_sleeps("sleep")
    assert messages[-1]["result"]["end_reason"] == "crashed: the match process exited with code -9"
    assert wait_until_gone([bot], match_pid) == ([], [])


@pytest.mark.skipif(enforcement() != "cgroup", reason="only a cgroup finds a dead bot's children")
def test_what_the_bot_started_is_killed_and_its_cgroup_removed():
    _, bot, grandchildren, match_pid = kill_while_the_bot_sleeps("fork_sleep")
    assert len(grandchildren) == 1
    assert wait_until_gone([bot, *grandchildren], match_pid) == ([], [])


def test_finished_match_processes_leave_no_fd_behind():
    def play():
        finished, owner = [], {}
        setup = MatchSetup(game="rts", teams=("scripted", "aggressive"), scenario="10v10", seed=1,
                           overrides={"max_ticks": 5}, ticks_per_second=100)

        def on_message(message, text):  # refers to the handle's owner, as the server's callback does
            finished.append(message["type"] == "result" and owner["match"] is not None)

        owner["match"] = MatchProcess(setup, None, on_message)
        owner["match"].start()
        deadline = time.monotonic() + 30
        while not any(finished):
            assert time.monotonic() < deadline
            time.sleep(0.02)
        time.sleep(0.2)  # the reader thread releases the handle after the result

    play()  # the first one starts multiprocessing's resource tracker (a pipe of its own)
    gc.collect()
    gc.disable()
    try:
        fds = len(os.listdir("/proc/self/fd"))
        for _ in range(3):
            play()
        assert len(os.listdir("/proc/self/fd")) == fds
    finally:
        gc.enable()
