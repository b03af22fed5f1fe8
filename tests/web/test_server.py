"""The live server over real websockets and HTTP on loopback."""

import asyncio
import json
import socket
import time
import urllib.error
import urllib.request

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from web_viewer.server import ServerOptions, start_in_thread


@pytest.fixture
def server(tmp_path):
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays", stall_limit_s=1.0))
    yield server
    server.stop()
    server.thread.join(10)


def url(server, path):
    return f"http://127.0.0.1:{server.port}{path}"


def ws_url(server, path):
    return f"ws://127.0.0.1:{server.port}{path}"


def get(server, path):
    try:
        with urllib.request.urlopen(url(server, path), timeout=5) as response:
            return response.status, response.read()
    except urllib.error.HTTPError as error:
        return error.code, error.read()


def start(server, game="rts", tps=50.0, max_ticks=400, teams=("random", "random"), **overrides):
    return server.start_match(game, None, teams, tps, seed=1, overrides={"max_ticks": max_ticks, **overrides})


# 400 marines: 12 KB frames, which fill a stalled client's socket buffers in seconds.
CROWD = {"squads": [{"count": 200, "spawn": [10, 10, 40, 40]}, {"count": 200, "spawn": [180, 10, 40, 40]}]}


async def receive(ws, kind, timeout=5.0):
    deadline = time.monotonic() + timeout
    while True:
        message = json.loads(await asyncio.wait_for(ws.recv(), deadline - time.monotonic()))
        if message["type"] == kind:
            return message


def test_health_reports_matches_spectators_and_lateness(server):
    live = start(server)
    deadline = time.monotonic() + 10
    while live.tick < 60 and time.monotonic() < deadline:
        time.sleep(0.1)
    status, body = get(server, "/healthz")
    health = json.loads(body)
    assert status == 200 and health["ok"] is True
    assert health["matches"] == 1
    assert {"spectators", "tick_lateness_ms_p99", "dropped_spectators", "realtime_matches"} <= set(health)
    assert health["tick_lateness_ms_p99"] < 200


def test_pages_and_static_files_are_served_and_unknown_ones_are_404(server):
    assert get(server, "/")[0] == 200
    assert get(server, "/static/nonesuch.js")[0] == 404
    assert get(server, "/nowhere")[0] == 404
    assert get(server, "/watch/m999")[0] == 404
    live = start(server)
    assert get(server, f"/watch/{live.id}")[0] == 200


@pytest.mark.parametrize("path", [
    "/replays/../../etc/passwd", "/replays/..%2f..%2fetc%2fpasswd", "/replays/%2e%2e%2f%2e%2e%2fetc%2fpasswd",
    "/replays/%252e%252e%252fetc", "/replays//etc/passwd", "/replays/x.mcap%00.txt", "/api/replays/../x.mcap",
    "/static/../server.py", "/static/%2e%2e/server.py", "/replay/..%2f..%2fsecret.mcap",
])
def test_paths_that_try_to_leave_their_folders_are_4xx(server, path, tmp_path):
    (tmp_path / "secret.mcap").write_bytes(b"secret")
    status, body = get(server, path)
    assert 400 <= status < 500 and b"secret" not in body and b"root:" not in body


def test_a_symlink_out_of_the_replay_folder_is_refused(server, tmp_path):
    outside = tmp_path / "outside.mcap"
    outside.write_bytes(b"outside")
    (tmp_path / "replays" / "link.mcap").symlink_to(outside)
    assert get(server, "/replays/link.mcap")[0] == 404


def test_a_spectator_gets_the_header_then_frames_and_a_late_joiner_the_current_tick(server):
    live = start(server, tps=50)

    async def scenario():
        async with connect(ws_url(server, f"/ws/watch/{live.id}")) as ws:
            header = await receive(ws, "header")
            assert header["header"]["game"] == "rts"
            ticks = [(await receive(ws, "frame"))["frame"]["tick"] for _ in range(5)]
            assert ticks == sorted(ticks) and ticks[-1] > ticks[0]
        await asyncio.sleep(0.3)
        async with connect(ws_url(server, f"/ws/watch/{live.id}")) as late:
            await receive(late, "header")
            first = (await receive(late, "frame"))["frame"]["tick"]
            assert abs(first - live.tick) <= 2 and first > 10

    asyncio.run(scenario())


def test_the_lobby_lists_live_matches_and_starts_new_ones(server):
    async def scenario():
        async with connect(ws_url(server, "/ws/lobby")) as ws:
            lobby = await receive(ws, "lobby")
            assert lobby["matches"] == [] and "rts" in lobby["games"] and "10v10" in lobby["games"]["rts"]["scenarios"]
            await ws.send(json.dumps({"type": "start_match", "game": "rts", "scenario": "10v10",
                                      "teams": ["random", "random"], "ticks_per_second": 20}))
            started = await receive(ws, "match_started")
            assert started["watch"] == f"/watch/{started['id']}"
            lobby = await receive(ws, "lobby")
            assert [m["id"] for m in lobby["matches"]] == [started["id"]]
            await ws.send(json.dumps({"type": "start_match", "game": "rts", "teams": ["nonesuch", "random"]}))
            error = await receive(ws, "error")
            assert "unknown team 'nonesuch'" in error["message"]
            await ws.send(json.dumps({"type": "start_match", "game": "chess", "teams": ["a", "b"]}))
            assert "unknown game" in (await receive(ws, "error"))["message"]

    asyncio.run(scenario())


def test_the_match_list_carries_each_live_matchs_win_probability_and_closeness(server):
    modelled = server.start_match("rts", "10v13", ("scripted", "aggressive"), 50.0, seed=1)  # as shipped: a model
    unmodelled = start(server, max_ticks=400)  # an override: no model fits, and nothing breaks
    seen = []
    deadline = time.monotonic() + 15
    while time.monotonic() < deadline and not modelled.done.is_set():
        listed = {m["id"]: m for m in json.loads(get(server, "/api/matches")[1])["matches"]}
        seen.append(listed[modelled.id]["win_prob"])
        assert listed[unmodelled.id]["win_prob"] is None and listed[unmodelled.id]["close"] is False
        entry = listed[modelled.id]
        assert entry["close"] == (entry["win_prob"] is not None and entry["status"] == "running"
                                  and abs(entry["win_prob"] - 0.5) <= 0.15)
        time.sleep(0.1)
    probabilities = [p for p in seen if p is not None]
    assert probabilities and all(0 <= p <= 1 for p in probabilities)
    assert len(set(probabilities)) > 1, "the listed probability follows the match"


def test_a_replays_summary_and_timeline_are_served(server, tmp_path):
    from arena.match import MatchSetup, TimeBudget
    from arena.matches import new_match
    from replays import ReplayWriter

    setup = MatchSetup(game="rts", teams=("scripted", "aggressive"), scenario="10v13", seed=3,
                       budget=TimeBudget(enforce=False))
    result = new_match(setup, [ReplayWriter(tmp_path / "replays")]).run()
    name = result["replay"].rsplit("/", 1)[-1]
    status, body = get(server, f"/api/replays/{name}/summary")
    served = json.loads(body)
    assert status == 200 and served["summary"] == json.loads(json.dumps(result["summary"]))
    timeline = served["timeline"]
    assert timeline["ticks"] == list(range(result["ticks"] + 1))
    assert len(timeline["win_prob"]) == len(timeline["score"]) == len(timeline["ticks"])
    assert timeline["score"][0] == [10, 13] and timeline["score"][-1] == result["score"]
    assert all(0 <= p <= 1 for p in timeline["win_prob"]) and timeline["win_prob"][-1] == float(result["winner"] == 0)
    assert get(server, "/api/replays/nonesuch.mcap/summary")[0] == 404
    setup.overrides = {"max_ticks": 30}  # no model fits: a timeline without the probability
    bare = new_match(setup, [ReplayWriter(tmp_path / "replays")]).run()
    status, body = get(server, f"/api/replays/{bare['replay'].rsplit('/', 1)[-1]}/summary")
    served = json.loads(body)
    assert status == 200 and set(served["timeline"]["win_prob"]) == {None}
    assert served["summary"]["turning_points"] is None and served["summary"]["stats"]["teams"][1]["units"] == 13


def test_bad_client_messages_get_errors_or_close_codes_and_spectators_cannot_command(server):
    live = start(server)

    async def close_code(messages):
        async with connect(ws_url(server, f"/ws/watch/{live.id}")) as ws:
            for message in messages:
                await ws.send(message)
            try:
                while True:
                    await asyncio.wait_for(ws.recv(), 5)
            except ConnectionClosed as closed:
                return closed.rcvd.code if closed.rcvd else None

    async def scenario():
        async with connect(ws_url(server, f"/ws/watch/{live.id}")) as ws:
            await ws.send("not json {")
            assert "JSON objects" in (await receive(ws, "error"))["message"]
            await ws.send(json.dumps({"type": "command", "actions": [1, 2]}))
            assert "cannot send commands" in (await receive(ws, "error"))["message"]
            await receive(ws, "frame")  # still connected and served
        assert await close_code(["x" * 5000]) == 1009
        assert await close_code([b"\x00\x01"]) == 1003
        assert await close_code([json.dumps({"type": "ping"})] * 60) == 1008

    asyncio.run(scenario())
    assert json.loads(get(server, "/healthz")[1])["ok"]


def test_an_unknown_match_gets_an_error_and_close_code_4404(server):
    async def scenario():
        async with connect(ws_url(server, "/ws/watch/m404")) as ws:
            assert (await receive(ws, "error"))["message"].startswith("no live match")
            with pytest.raises(ConnectionClosed) as closed:
                await ws.recv()
            assert closed.value.rcvd.code == 4404

    asyncio.run(scenario())


def stalled_spectator(server, match_id):
    """A websocket client that completes the handshake and then never reads."""
    sock = socket.socket()
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", server.port))
    sock.sendall(f"GET /ws/watch/{match_id} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
                 "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
                 "Sec-WebSocket-Version: 13\r\n\r\n".encode())
    return sock


def test_a_spectator_that_never_reads_is_dropped_and_others_keep_receiving(server):
    live = start(server, tps=50, max_ticks=5000, **CROWD)
    stalled = stalled_spectator(server, live.id)

    async def scenario():
        async with connect(ws_url(server, f"/ws/watch/{live.id}")) as reader:
            deadline = time.monotonic() + 30
            while server.dropped_spectators == 0 and time.monotonic() < deadline:
                await receive(reader, "frame")
            assert server.dropped_spectators == 1
            before = (await receive(reader, "frame"))["frame"]["tick"]
            await asyncio.sleep(0.2)
            assert (await receive(reader, "frame"))["frame"]["tick"] > before

    try:
        asyncio.run(scenario())
    finally:
        stalled.close()
    health = json.loads(get(server, "/healthz")[1])
    # The stalled client never held the tick loop up (a blocked loop would be seconds late); the
    # lateness target itself is measured by bench/spectators.py, out of this process.
    assert health["dropped_spectators"] == 1 and health["tick_lateness_ms_p99"] < 200


def test_stopping_the_server_ends_its_matches(server):
    live = start(server, tps=20, max_ticks=5000)
    time.sleep(1.0)
    server.stop()
    server.thread.join(15)
    assert live.done.wait(5)
    assert live.result["end_reason"] == "server shutdown"


def test_the_lobby_and_the_api_list_tournaments_with_standings(tmp_path):
    from arena.cli import main

    folder = tmp_path / "tournaments"
    assert main(["tournament", "--game", "soccer", "--teams", "random", "aggressive", "--games", "2", "--max-ticks", "30",
                 "--workers", "1", "--name", "ladder", "--out", str(folder / "ladder"), "--json"]) == 0
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays", tournament_dir=folder))
    try:
        listed = json.loads(get(server, "/api/tournaments")[1])["tournaments"]
        assert [t["status"] for t in listed] == ["finished"]
        assert {s["team"] for s in listed[0]["standings"]} == {"random", "aggressive"}

        async def scenario():
            async with connect(ws_url(server, "/ws/lobby")) as ws:
                lobby = await receive(ws, "lobby")
                assert lobby["tournaments"][0]["matches_played"] == 2

        asyncio.run(scenario())
    finally:
        server.stop()
        server.thread.join(10)
