"""Hostile websocket clients against the live server, on loopback, with live matches running.

The corpus and the raw client live in bench/fuzz.py (which runs bigger corpora and prints
figures); here 10,000 of its frames must each get the answer the protocol documents, with nothing
logged as a failure by the server and no match's tick loop late by a period.  Then a storm of
1,000 connections and 500 dropped ones, and the per-address connection cap.
"""

from __future__ import annotations

import asyncio
import importlib.util
import json
import random
import re
import resource
import socket
import struct
import sys
import time
import urllib.request
from pathlib import Path

import pytest
from websockets.asyncio.client import connect

from web_viewer import server as arena_server
from web_viewer import session as arena_session
from web_viewer.lobby import quote_spec
from web_viewer.server import ServerOptions, start_in_thread

ROOT = Path(__file__).resolve().parents[2]
PROTOCOL_DOC = ROOT / "docs" / "live-protocol.md"


def _load_fuzz():
    """bench/fuzz.py as a module (shared with tests/fault/test_traversal.py)."""
    spec = importlib.util.spec_from_file_location("arena_bench_fuzz", ROOT / "bench" / "fuzz.py")
    module = sys.modules.get(spec.name)
    if module is None:
        module = importlib.util.module_from_spec(spec)
        sys.modules[spec.name] = module  # dataclasses look their module up by name
        spec.loader.exec_module(module)
    return module


fuzz = _load_fuzz()


@pytest.fixture
def ws_fuzz_server(tmp_path):
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays"))
    yield server
    server.stop()
    server.thread.join(15)


def documented_close_codes() -> set[int]:
    """The codes in the close-code table of docs/live-protocol.md."""
    text = PROTOCOL_DOC.read_text()
    table = text[text.index("### Close codes"):]
    return {int(code) for code in re.findall(r"^\| `(\d{4})` \|", table, re.MULTILINE)}


def health(server) -> tuple[int, dict]:
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{server.port}/healthz", timeout=5) as response:
            return response.status, json.loads(response.read())
    except urllib.error.HTTPError as error:
        return error.code, json.loads(error.read())


# -- the corpus ------------------------------------------------------------------------------------------
def test_the_corpus_is_reproducible_and_covers_every_kind_of_hostile_frame():
    first = list(fuzz.Corpus(7).batches(3000))
    again = list(fuzz.Corpus(7).batches(3000))
    assert [[p.wire for p in b.probes] for b in first] == [[p.wire for p in b.probes] for b in again]
    assert [[p.wire for p in b.probes] for b in first] != [[p.wire for p in b.probes] for b in fuzz.Corpus(8).batches(3000)]
    kinds = {p.kind for b in fuzz.Corpus(1).batches(10_000) for p in b.probes}
    assert {"junk_text", "invalid_utf8", "binary_random", "binary_json", "deep_100k", "deep_json", "over_cap",
            "over_max", "wrong_types", "unknown_command", "flood", "random_wire", "fragmented", "unmasked",
            "start_match_bad", "play_bad", "command_invalid", "command_valid", "spectator_command"} <= kinds


def test_ten_thousand_hostile_frames_get_documented_answers_and_no_tick_is_late(ws_fuzz_server, tmp_path):
    marker = tmp_path / "marker"
    report = fuzz.fuzz(ws_fuzz_server, frames=10_000, seed=20261212, marker=str(marker))
    assert report["frames"] >= 10_000
    assert set(report["by_endpoint"]) == {"lobby", "watch", "play-rts", "play-soccer", "handshake"}
    assert report["mismatches"] == []
    assert report["server_faults"] == []
    assert report["connections_left"] == 0, "connections of clients long gone are still open"
    assert not marker.exists(), "a team spec from a client ran a program"
    assert report["matches_ended"] == {}, "a fuzzed match ended (a crash or a forfeit)"
    assert len(report["team_faults"]) == 3 and all(f == [0, 0] for f in report["team_faults"].values()), \
        "a command made a team fail"
    closes = {int(code) for code in report["closes"] if code.isdigit() and int(code) >= 1000}
    assert {1000, 1002, 1003, 1007, 1008, 1009, 4403, 4404} <= closes <= documented_close_codes()
    # Tick lateness as the server records it from the matches' health messages; beyond a period
    # only as far as a bare process beside them was held up too (the machine's own stalls).
    assert report["lateness_samples"] >= 10
    assert report["lateness_ms_max"] < report["period_ms"] + report["canary_oversleep_ms_max"], report
    status, body = health(ws_fuzz_server)
    assert status == 200 and body["ok"]


def test_every_close_code_the_server_sends_is_documented():
    codes = {value for module in (arena_server, arena_session) for name, value in vars(module).items()
             if name.startswith("CLOSE_")}
    codes |= {1000, 1001, 1002, 1006, 1007, 1011}  # from the websocket layer, also documented
    assert codes <= documented_close_codes()


def test_client_team_specs_that_would_run_programs_or_read_files_are_refused(ws_fuzz_server, tmp_path):
    marker = tmp_path / "marker"
    touch = quote_spec(f"touch {marker}")
    refused = [
        {"type": "start_match", "game": "rts", "teams": [f"process(cmd={touch})", "random"]},
        {"type": "start_match", "game": "rts", "teams": ["random", f"human(assist={quote_spec(f'process(cmd={touch})')})"]},
        {"type": "start_match", "game": "soccer", "teams": ["cgrl(path=/etc/passwd)", "random"]},
        {"type": "start_match", "game": "soccer", "teams": ["cgrl:../../../etc/passwd", "random"]},
        {"type": "play", "game": "soccer", "opponent": "random", "assist": f"process(cmd={touch})"},
        {"type": "play", "game": "soccer", "opponent": f"process(cmd={touch})"},
        {"type": "play", "game": "soccer", "opponent": "random", "assist": "nonesuch"},
        {"type": "play", "game": "soccer", "opponent": "random", "scenario": "/etc/some.toml"},
    ]

    async def scenario():
        async with connect(f"ws://127.0.0.1:{ws_fuzz_server.port}/ws/lobby") as lobby:
            for message in refused:
                await lobby.send(json.dumps(message))
                while (reply := json.loads(await asyncio.wait_for(lobby.recv(), 10)))["type"] == "lobby":
                    pass
                assert reply["type"] == "error", (message, reply)
            await lobby.send(json.dumps({"type": "start_match", "game": "soccer", "teams": ["cgrl:soccer_4v4", "random(seed=3)"],
                                         "max_ticks": 5}))
            while (reply := json.loads(await asyncio.wait_for(lobby.recv(), 10)))["type"] == "lobby":
                pass
            assert reply["type"] == "match_started", "a shipped learner and numeric arguments stay allowed"

    asyncio.run(scenario())
    time.sleep(1.0)
    assert not marker.exists()
    assert len(ws_fuzz_server.matches) == 1


# -- a connection storm ----------------------------------------------------------------------------------
def _raise_file_limit(needed: int) -> None:
    soft, hard = resource.getrlimit(resource.RLIMIT_NOFILE)
    if soft >= needed:
        return
    if hard != resource.RLIM_INFINITY and hard < needed:
        pytest.skip(reason=f"the storm needs {needed} file descriptors; the hard limit is {hard}")
    resource.setrlimit(resource.RLIMIT_NOFILE, (needed, hard))


async def _handshake(port: int, path: str, rng: random.Random):
    """A raw websocket handshake; returns (status, reader, writer)."""
    reader, writer = await asyncio.open_connection("127.0.0.1", port)
    writer.write(fuzz.handshake_request(path, port, rng))
    try:
        head = await asyncio.wait_for(reader.readuntil(b"\r\n\r\n"), 30)
    except (asyncio.IncompleteReadError, ConnectionError):
        writer.transport.abort()
        return None, reader, writer
    return int(head.split(b" ", 2)[1]), reader, writer


def _drop(writer, reset: bool) -> None:
    """End a connection without a close frame: a TCP reset, or a bare FIN."""
    if reset and not writer.transport.is_closing():
        writer.get_extra_info("socket").setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
    writer.transport.abort()


async def _wait_for(predicate, timeout_s: float) -> float:
    """Seconds until `predicate()` held (polling), or raise."""
    started = time.monotonic()
    while not predicate():
        if time.monotonic() - started > timeout_s:
            raise AssertionError(f"not within {timeout_s} s")
        await asyncio.sleep(0.05)
    return time.monotonic() - started


@pytest.mark.slow
def test_a_storm_of_1000_connections_then_500_dropped_ones_leaves_the_match_on_time(ws_fuzz_server):
    _raise_file_limit(4096)
    server = ws_fuzz_server
    live = server.start_match("rts", "10v10", ("random", "random"), fuzz.RATE, seed=5, overrides={"max_ticks": 100_000})
    deadline = time.monotonic() + 30
    while live.tick < 3 and time.monotonic() < deadline:
        time.sleep(0.05)
    period_ms = 1000 / fuzz.RATE
    before = len(live.lateness_ms)
    rng = random.Random(1000)

    def spectators() -> int:
        return len(live.channel.spectators)

    async def scenario():
        async with connect(f"ws://127.0.0.1:{server.port}/ws/watch/{live.id}") as watcher:
            frames_at: list[float] = []

            async def watch() -> None:
                async for text in watcher:
                    if text.startswith('{"type":"frame"'):
                        frames_at.append(time.monotonic())

            watching = asyncio.create_task(watch())
            started = time.monotonic()
            storm = await asyncio.gather(*(_handshake(server.port, f"/ws/watch/{live.id}", rng) for _ in range(1000)))
            connect_s = time.monotonic() - started
            assert [status for status, _, _ in storm] == [101] * 1000
            await _wait_for(lambda: spectators() == 1001, 10)
            for k, (_, _, writer) in enumerate(storm[:500]):
                _drop(writer, reset=k % 2 == 0)
            noticed_s = await _wait_for(lambda: spectators() == 501, 10)
            status, body = health(server)
            assert status == 200 and body["ok"] and body["spectators"] == 501
            for _, _, writer in storm[500:]:
                _drop(writer, reset=False)
            await _wait_for(lambda: spectators() == 1, 10)
            await asyncio.sleep(1.5)  # the match reports its lateness once a second
            async with connect(f"ws://127.0.0.1:{server.port}/ws/watch/{live.id}") as late:
                assert json.loads(await asyncio.wait_for(late.recv(), 5))["type"] == "header"
            watching.cancel()
            # The well-behaved spectator kept receiving the match all along.
            gaps = [b - a for a, b in zip([started] + frames_at, frames_at)]
            assert len(frames_at) >= 0.5 * fuzz.RATE * (time.monotonic() - started) and max(gaps) < 2.0, gaps
            return connect_s, noticed_s

    with fuzz.ServerFaults(server) as faults, fuzz.SchedulingCanary() as canary:
        connect_s, noticed_s = asyncio.run(scenario())
    lateness = list(live.lateness_ms)[before:]
    assert faults.records == []
    assert connect_s < 10, f"1,000 handshakes took {connect_s:.1f} s"
    assert noticed_s < 5
    # Beyond one period only as far as a bare process beside the match was held up too.
    assert len(lateness) >= 5 and max(lateness) < period_ms + canary.worst_ms, \
        f"tick lateness up to {max(lateness):.0f} ms; a bare process overslept by up to {canary.worst_ms} ms"
    assert live.result is None
    assert health(server)[1]["ok"]


# -- the per-address cap ---------------------------------------------------------------------------------
def test_connections_over_the_per_address_cap_get_429_and_their_slots_come_back(tmp_path):
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays", max_connections_per_address=40))
    rng = random.Random(40)

    async def burst(count: int) -> list:
        return await asyncio.gather(*(_handshake(server.port, "/ws/lobby", rng) for _ in range(count)))

    async def scenario():
        held = await burst(120)
        statuses = sorted(str(status) for status, _, _ in held)
        # 40 admitted, 40 answered 429, and those past twice the cap dropped unanswered.
        assert statuses.count("101") == 40 and statuses.count("429") == 40 and statuses.count("None") == 40
        for _, _, writer in held:
            _drop(writer, reset=True)
        await _wait_for(lambda: not server._connections, 5)
        # Handshakes that fail, and connections that never send one, give their slot back too.
        bad = []
        for k in range(60):
            reader, writer = await asyncio.open_connection("127.0.0.1", server.port)
            writer.write(b"GET /ws/lobby HTTP/1.1\r\nHost: x\r\n\r\n" if k % 2 else b"")
            bad.append(writer)
        await asyncio.sleep(0.3)
        for writer in bad:
            writer.transport.abort()
        await _wait_for(lambda: not server._connections, 5)
        again = await burst(40)
        assert [status for status, _, _ in again] == [101] * 40
        for _, _, writer in again:
            _drop(writer, reset=False)

    try:
        with fuzz.ServerFaults(server) as faults:
            asyncio.run(scenario())
        assert faults.records == []
    finally:
        server.stop()
        server.thread.join(15)
