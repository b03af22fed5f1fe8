"""bench/soak.py for a few seconds: every figure is there, nothing raised, nothing is left.

The soak runs a real server process with live matches of both games, a client process of churning
spectators, and the misbehaving-bot matrix as live matches (with a bot and a match process killed
from outside); the longer runs and their figures are in bench/README.md.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from websockets.sync.client import connect

from arena.matches import play_match
from replays import ReplayWriter
from web_viewer.hub import Channel
from web_viewer.catalogue import EVENTS_CACHED
from web_viewer.lobby import LiveMatch
from web_viewer.server import ArenaServer, ServerOptions, start_in_thread

ROOT = Path(__file__).resolve().parents[2]
SOAK = ROOT / "bench" / "soak.py"
FIGURES = {
    "rss_drift_mib_per_hour", "rss_mib", "fds", "threads", "unhandled_exceptions", "unhandled_by_source",
    "tick_lateness_ms_p99", "bot_match_tick_lateness_ms_p99", "matches_completed", "live_matches_completed",
    "bot_matches_completed", "spectator_connections", "leftover_processes", "leftover_bot_cgroups", "targets",
    "load_average_start", "load_average_end",
}


def ours():
    """Processes of this worktree's soak or bots still running (the suite runs one test at a time)."""
    marks = (str(SOAK).encode(), str(ROOT / "tests" / "fault" / "bots").encode())
    found = []
    for entry in os.scandir("/proc"):
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                with open(f"{entry.path}/cmdline", "rb") as cmdline:
                    text = cmdline.read()
            except OSError:
                continue
            if any(mark in text for mark in marks):
                found.append(text.replace(b"\0", b" ").decode(errors="replace"))
    return found


@pytest.mark.slow
def test_a_short_soak_has_every_figure_no_exception_and_leaves_nothing():
    before = ours()
    done = subprocess.run([sys.executable, str(SOAK), "--minutes", "0.3", "--spectators", "30", "--json"],
                          cwd=ROOT, capture_output=True, text=True, timeout=240)
    assert done.returncode == 0, done.stderr[-3000:]
    figures = json.loads(done.stdout)
    assert FIGURES <= set(figures), FIGURES - set(figures)
    for span in ("rss_mib", "fds", "threads"):
        assert set(figures[span]) == {"start", "end", "max"} and figures[span]["end"] is not None
    assert set(figures["targets"]) == {"rss_drift_mib_per_hour", "unhandled_exceptions", "tick_lateness_ms_p99",
                                       "leftover_processes"}
    assert figures["unhandled_exceptions"] == 0, figures["unhandled_samples"]
    assert figures["tick_lateness_samples"] > 0 and figures["tick_lateness_ms_p99"] is not None
    assert figures["live_matches_completed"] > 0 and figures["bot_matches_completed"] >= 3
    assert figures["bot_matches_unexpected_end"] == []
    assert figures["match_processes_killed"] >= 1 and figures["bots_orphaned_by_killed_matches"] == 0
    clients = figures["clients"]
    assert figures["spectator_connections"] > 20 and clients["frames"] > 0
    assert clients["protocol_violations"] == [] and clients["unexpected"] == []
    assert figures["server_after_drain"] == {**figures["server_after_drain"], "running_matches": 0, "spectators": 0,
                                             "spectator_sockets": 0, "connections": 0, "match_processes": 0}
    assert figures["server_exit_code"] == 0
    assert figures["leftover_processes"] == 0, figures["leftover_process_cmdlines"]
    assert figures["leftover_bot_cgroups"] == [] and figures["zombies_of_this_process"] == 0
    assert ours() == before


def test_the_server_reads_its_matches_while_another_thread_starts_them(tmp_path):
    """start_match runs on any thread (the demo's, an operator's) beside the event loop, which
    iterates the matches: found by the soak as 'dictionary changed size during iteration' when
    a result came in (`_match_finished`)."""
    server = ArenaServer(ServerOptions(port=0, replay_dir=tmp_path, finished_kept=5000))

    def live(match_id, finished):
        match = LiveMatch(match_id, "rts", "10v10", ["random", "random"], 10, 10.0, Channel(match_id))
        match.finished_at = time.monotonic() if finished else None
        return match

    for k in range(2000):  # a long iteration: a wide window for the other thread
        server.matches[f"f{k}"] = live(f"f{k}", finished=True)
    stop = threading.Event()

    def start_matches():  # what start_match does to the dict (without a process each time)
        number = 0
        while not stop.is_set():
            number += 1
            server.matches[f"s{number}"] = live(f"s{number}", finished=False)
            if number % 50 == 0:
                for old in range(number - 49, number + 1):
                    server.matches.pop(f"s{old}")

    starter = threading.Thread(target=start_matches, daemon=True)
    switch = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)  # as the server sets it
    starter.start()
    errors = []
    try:
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline and not errors:
            try:
                server.health()
                server._match_finished(server.matches["f0"])
            except RuntimeError as exc:
                errors.append(exc)
    finally:
        stop.set()
        starter.join(5)
        sys.setswitchinterval(switch)
    assert errors == []


def test_the_server_does_not_compress_frames(tmp_path):
    """The soak's RSS grew 9 KiB a spectator connection with permessage-deflate (its zlib buffers,
    freed, stayed in the heap), and it compresses each frame again for every connection."""
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path))
    try:
        with connect(f"ws://127.0.0.1:{server.port}/ws/lobby", compression="deflate") as ws:
            assert ws.response.headers.get("Sec-WebSocket-Extensions") is None
            assert ws.recv(10).startswith('{"type":"lobby"')
    finally:
        server.stop()
        server.thread.join(10)


def test_the_server_keeps_the_events_of_a_bounded_number_of_replays(tmp_path):
    """It kept the event list of every replay ever asked for (1.2 MB for 200 in the soak)."""
    for seed in range(EVENTS_CACHED + 2):
        play_match("rts", ("scripted", "aggressive"), seed=seed, overrides={"max_ticks": 120},
                   sinks=[ReplayWriter(tmp_path)])
    server = ArenaServer(ServerOptions(port=0, replay_dir=tmp_path))
    paths = sorted(tmp_path.glob("*.mcap"))
    first = [server.catalogue.events(path) for path in paths]
    assert server.catalogue.cached_event_lists() == EVENTS_CACHED
    assert any(e["type"] == "death" for events in first for e in events)
    assert [server.catalogue.events(path) for path in reversed(paths)] == list(reversed(first))
    assert server.catalogue.cached_event_lists() == EVENTS_CACHED
