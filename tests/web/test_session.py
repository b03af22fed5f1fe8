"""Client sessions without sockets: text and time in, replies, closes and commands out."""

from __future__ import annotations

import json

from web_viewer.hub import Channel
from web_viewer.lobby import LiveMatch, Lobby, MatchRequest
from web_viewer.session import (CLOSE_NOT_FOUND, CLOSE_NO_SEAT, CLOSE_POLICY, CLOSE_TOO_BIG, CLOSE_UNSUPPORTED,
                                FLOOD_WINDOW_S, MAX_MESSAGE_DEPTH, PLAYER_MAX_BYTES, PLAYER_MESSAGES, SPECTATOR_MAX_BYTES,
                                SPECTATOR_MESSAGES, Close, LobbySession, PlaySession, Reply, Start, ToMatch,
                                WatchSession, nested_deeper, refuse_seat, refuse_watch)


def error_text(action: object) -> str:
    assert isinstance(action, Reply), action
    message = json.loads(action.text)
    assert message["type"] == "error" and "\n" not in message["message"]
    return str(message["message"])


def soccer_match(seats: dict[int, str] | None = None) -> LiveMatch:
    return LiveMatch("m1", "soccer", "4v4", ["human", "random"], 100, 10.0, Channel("m1"), seats=seats or {0: "t"})


def test_a_flood_closes_the_session_and_the_window_is_the_time_given():
    session = WatchSession()
    ping = '{"type": "ping"}'
    assert all(session.receive(ping, now=0.0) == [] for _ in range(SPECTATOR_MESSAGES))
    assert session.receive(ping, now=1.0) == [Close(CLOSE_POLICY, "too many messages")]
    assert session.closed and session.receive(ping, now=100.0) == []  # read no more
    steady = WatchSession()
    for k in range(3 * SPECTATOR_MESSAGES):  # 50 messages every 20 s is allowed for ever
        assert steady.receive(ping, now=k * (FLOOD_WINDOW_S + 0.1) / SPECTATOR_MESSAGES) == []
    assert not steady.closed


def test_players_may_send_more_messages_than_spectators():
    session = PlaySession(soccer_match(), 0)
    for _ in range(PLAYER_MESSAGES):
        assert session.receive('{"type": "ping"}', now=5.0) == []
    assert session.receive('{"type": "ping"}', now=5.0) == [Close(CLOSE_POLICY, "too many messages")]


def test_binary_and_oversized_messages_close_the_session():
    assert WatchSession().receive(b"{}", now=0.0) == [Close(CLOSE_UNSUPPORTED, "binary frames are not accepted")]
    big = json.dumps({"type": "ping", "pad": "x" * SPECTATOR_MAX_BYTES})
    assert WatchSession().receive(big, now=0.0) == [Close(CLOSE_TOO_BIG, f"messages are limited to {SPECTATOR_MAX_BYTES} bytes")]
    assert PlaySession(soccer_match(), 0).receive(big, now=0.0) == []  # a player's limit is higher
    wide = "é" * (SPECTATOR_MAX_BYTES // 2 + 1)  # the limit counts bytes, not characters
    assert WatchSession().receive(json.dumps({"type": wide}, ensure_ascii=False), now=0.0)[0].code == CLOSE_TOO_BIG
    assert PLAYER_MAX_BYTES > SPECTATOR_MAX_BYTES


def test_malformed_messages_get_an_error_and_the_session_stays():
    session = WatchSession()
    for text in ("", "nonsense", "[1, 2]", '{"type": 3}', '"ping"', "[" * 100_000, '{"no": "type"}'):
        (action,) = session.receive(text[:SPECTATOR_MAX_BYTES], now=0.0)
        assert error_text(action) == 'messages are JSON objects with a "type"'
    assert not session.closed
    deep = {"type": "ping"}
    for _ in range(MAX_MESSAGE_DEPTH):
        deep = {"type": "x", "n": deep}
    (action,) = session.receive(json.dumps(deep), now=0.0)
    assert error_text(action) == f"messages are nested at most {MAX_MESSAGE_DEPTH} deep"
    assert session.receive('{"type": "ping", "a": [[1]]}', now=0.0) == []


def test_nesting_is_counted_without_recursion():
    value: list = []
    for _ in range(100_000):
        value = [value]
    assert nested_deeper(value, MAX_MESSAGE_DEPTH)
    assert not nested_deeper({"a": [{"b": 1}]}, 3) and nested_deeper({"a": [{"b": [1]}]}, 3)


def test_spectators_may_only_ping():
    (action,) = WatchSession().receive('{"type": "order"}', now=0.0)
    assert error_text(action) == "spectators cannot send commands to a match (got 'order')"
    reply, close = refuse_watch("m9")
    assert error_text(reply) == "no live match 'm9'" and close == Close(CLOSE_NOT_FOUND, "unknown match")
    reply, close = refuse_seat()
    assert "no such seat" in error_text(reply) and close.code == CLOSE_NO_SEAT


def test_a_lobby_session_turns_requests_into_start_actions():
    session = LobbySession(Lobby(8, 20, new_seed=lambda: 5))
    (start,) = session.receive('{"type": "start_match", "game": "rts", "teams": ["scripted", "random"]}', now=0.0)
    assert start == Start(MatchRequest("rts", None, ("scripted", "random"), 10.0, 5, {}))
    (refused,) = session.receive('{"type": "start_match", "game": "rts", "teams": ["process(cmd=ls)", "random"]}', now=0.0)
    assert "cannot be started by a client" in error_text(refused)
    assert session.receive('{"type": "ping"}', now=0.0) == []
    assert "unknown message type" in error_text(session.receive('{"type": "watch"}', now=0.0)[0])


def test_a_player_s_presence_follows_its_connections():
    live = soccer_match()
    first, second = PlaySession(live, 0), PlaySession(live, 0)
    assert json.loads(first.greeting().text) == {"type": "seat", "seat": 0, "game": "soccer"}
    present = ToMatch({"type": "command", "seat": 0, "command": {"type": "presence", "connected": True}})
    absent = ToMatch({"type": "command", "seat": 0, "command": {"type": "presence", "connected": False}})
    assert first.joined() == [present] and second.joined() == [present] and live.players == {0: 2}
    assert first.left() == []  # the other connection still holds the seat
    assert second.left() == [absent] and live.players == {0: 0}


def test_a_player_s_commands_are_checked_and_go_to_its_seat():
    session = PlaySession(soccer_match(), 0)
    kick = {"type": "kick", "action": "pass", "to": 2}
    assert session.receive(json.dumps(kick), now=0.0) == [ToMatch({"type": "command", "seat": 0, "command": kick})]
    (action,) = session.receive('{"type": "input", "direction": "NE"}', now=0.0)
    assert error_text(action) == "direction must be N, E, S, W or null"


def test_the_only_human_may_pause_and_spectators_are_told():
    live = soccer_match()
    watcher = live.channel.subscribe()
    assert PlaySession(live, 0).receive('{"type": "pause", "paused": true}', now=0.0) == [
        ToMatch({"type": "pause", "paused": True})]
    assert live.paused and json.loads(watcher.take() or "") == {"type": "paused", "paused": True}
    shared = soccer_match(seats={0: "a", 1: "b"})
    (action,) = PlaySession(shared, 1).receive('{"type": "pause", "paused": true}', now=0.0)
    assert error_text(action) == "no pausing while another human plays" and not shared.paused
