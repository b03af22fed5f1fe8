"""Human seats over websockets: orders move the seat's units; tokens guard the seat."""

import asyncio
import json
import time

import pytest
from websockets.asyncio.client import connect
from websockets.exceptions import ConnectionClosed

from ai.human import HumanTeam, validate_command
from web_viewer.server import ServerOptions, start_in_thread


@pytest.fixture
def server(tmp_path):
    server = start_in_thread(ServerOptions(port=0, replay_dir=tmp_path / "replays"))
    yield server
    server.stop()
    server.thread.join(15)


async def receive(ws, kind, timeout=10.0):
    deadline = time.monotonic() + timeout
    while True:
        message = json.loads(await asyncio.wait_for(ws.recv(), deadline - time.monotonic()))
        if message["type"] == kind:
            return message


def test_a_player_moves_its_marines_and_a_spectator_sees_it(server):
    live, seat, token = server.start_human_match("rts", "10v10", "random", ticks_per_second=50, seed=3)

    async def scenario():
        base = f"ws://127.0.0.1:{server.port}"
        async with connect(f"{base}/ws/play/{live.id}?token={token}") as player, \
                connect(f"{base}/ws/watch/{live.id}") as spectator:
            assert (await receive(player, "seat"))["seat"] == 0
            frame = (await receive(player, "frame"))["frame"]
            x0, y0 = frame["state"]["x"][0], frame["state"]["y"][0]
            await player.send(json.dumps({"type": "order", "units": [0], "order": "move", "x": x0 + 30, "y": y0}))
            deadline = time.monotonic() + 10
            while time.monotonic() < deadline:
                state = (await receive(spectator, "frame"))["frame"]["state"]
                if state["x"][0] >= x0 + 10:
                    break
            assert state["x"][0] >= x0 + 10, "the ordered marine walked east, as the spectator sees"
            await player.send(json.dumps({"type": "order", "units": [0], "order": "warp"}))
            assert "order must be one of" in (await receive(player, "error"))["message"]
            await spectator.send(json.dumps({"type": "order", "units": [0], "order": "stop"}))
            assert "cannot send commands" in (await receive(spectator, "error"))["message"]

    asyncio.run(scenario())


def test_a_forged_token_is_refused_with_4403(server):
    live, seat, token = server.start_human_match("soccer", "4v4", "random", seed=1)

    async def scenario():
        async with connect(f"ws://127.0.0.1:{server.port}/ws/play/{live.id}?token=forged") as ws:
            assert "no such seat" in (await receive(ws, "error"))["message"]
            with pytest.raises(ConnectionClosed) as closed:
                await ws.recv()
            assert closed.value.rcvd.code == 4403

    asyncio.run(scenario())


def test_a_lone_human_can_pause(server):
    live, seat, token = server.start_human_match("rts", "10v10", "random", ticks_per_second=50, seed=2)

    async def scenario():
        async with connect(f"ws://127.0.0.1:{server.port}/ws/play/{live.id}?token={token}") as player:
            await receive(player, "frame")
            await player.send(json.dumps({"type": "pause", "paused": True}))
            await receive(player, "paused")
            await asyncio.sleep(0.3)
            held = live.tick
            await asyncio.sleep(0.5)
            assert live.tick == held
            await player.send(json.dumps({"type": "pause", "paused": False}))
            await asyncio.sleep(0.5)
            assert live.tick > held

    asyncio.run(scenario())


def test_the_lobby_offers_a_seat(server):
    async def scenario():
        async with connect(f"ws://127.0.0.1:{server.port}/ws/lobby") as lobby:
            offered = (await receive(lobby, "lobby"))["games"]
            assert "cgrl:rts_10v10" in offered["rts"]["teams"] and "cgrl:soccer_4v4" in offered["soccer"]["teams"]
            await lobby.send(json.dumps({"type": "play", "game": "rts", "scenario": "10v10", "opponent": "cgrl:rts_10v10"}))
            seat = await receive(lobby, "seat")
            assert server.matches[seat["id"]].ticks_per_second == 10.0
            await lobby.send(json.dumps({"type": "play", "game": "soccer", "scenario": "4v4", "opponent": "aggressive"}))
            seat = await receive(lobby, "seat")
            assert seat["play"] == f"/play/{seat['id']}?token={seat['token']}"
            assert server.matches[seat["id"]].ticks_per_second == 5.0
            await lobby.send(json.dumps({"type": "play", "game": "soccer", "opponent": "nonesuch"}))
            assert "unknown team" in (await receive(lobby, "error"))["message"]

    asyncio.run(scenario())


def test_commands_are_validated():
    assert validate_command("rts", {"type": "order", "units": [1], "order": "move", "x": 3, "y": 4}) is None
    assert validate_command("rts", {"type": "order", "units": [], "order": "hold"})
    assert validate_command("rts", {"type": "order", "units": [True], "order": "hold"})
    assert validate_command("soccer", {"type": "input", "direction": "NE"})
    assert validate_command("soccer", {"type": "kick", "action": "pass", "to": 2}) is None
    assert validate_command("soccer", [1, 2])


def test_the_assist_team_takes_over_after_the_reconnect_window():
    from ai.team import MatchInfo
    from arena.games import get_game

    soccer = get_game("soccer")
    config = soccer.make_config("4v4")
    team = HumanTeam(assist="aggressive", reconnect_s=0.05)
    info = MatchInfo("soccer", "soccer_v1", "4v4", config, 0, (0, 1, 2, 3), 9, soccer.action_names(config))
    team.reset(info, 1)
    obs = soccer.observe(soccer.initial_state(config, 1), 0)
    team.push({"type": "presence", "connected": False})
    team.act(obs)
    assert team.in_control
    time.sleep(0.1)
    team.act(obs)
    assert not team.in_control
    team.push({"type": "presence", "connected": True})
    team.act(obs)
    assert team.in_control
