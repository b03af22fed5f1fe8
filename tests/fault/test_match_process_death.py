"""A live match process that dies mid-match (SIGKILL, the OOM killer, a segfault) takes its
subprocess bots along, and what they started: found by bench/soak.py, where the bots of killed
match processes slept on for an hour."""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path

import pytest

from ai.process_cap import _find_pids_root, enforcement
from arena.match import MatchSetup
from web_viewer.live import MatchProcess

BOTS = Path(__file__).parent / "bots"
GONE_S = 2.0
"""The bot dies at once (a death signal); its children go when the server sweeps their cgroup."""


def children(pid):
    found = []
    for entry in os.scandir("/proc"):
        if entry.name.isdigit():
            try:
                with open(f"{entry.path}/stat", "rb") as stat:
                    if int(stat.read().rsplit(b")", 1)[1].split()[1]) == pid:
                        found.append(int(entry.name))
            except (OSError, IndexError):
                continue
    return found


def running(pid):
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            return stat.read().rsplit(b")", 1)[1].split()[0] != b"Z"
    except OSError:
        return False


def bot_groups(match_pid):
    root = _find_pids_root()
    return list(root.glob(f"arena-bot-{match_pid}-*")) if root is not None else []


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
        assert time.monotonic() < deadline and match.process.is_alive(), messages[-1:]
        time.sleep(0.02)
    time.sleep(0.3)  # the bot now sleeps; the match waits for it (its bank: 10 s)
    pid = match.process.pid
    (bot,) = children(pid)
    grandchildren = children(bot)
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
