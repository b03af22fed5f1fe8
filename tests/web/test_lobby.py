"""The lobby without a server: messages in, decisions out; matches, seats and health on given times."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from arena.games.base import ArenaError
from web_viewer.hub import Channel
from web_viewer.lobby import LiveMatch, Lobby, MatchRequest, Reply, client_team_problem, quote_spec


def lobby(max_matches: int = 8, finished_kept: int = 20) -> Lobby:
    tokens = iter(f"token{k}" for k in range(1000))
    return Lobby(max_matches, finished_kept, new_token=lambda: next(tokens), new_seed=lambda: 77)


def error_of(decision: Any) -> str:
    assert isinstance(decision, Reply), decision
    assert decision.message["type"] == "error"
    text = decision.message["message"]
    assert isinstance(text, str) and text and "\n" not in text
    return text


def admitted(the_lobby: Lobby, request: MatchRequest, max_ticks: int = 100) -> LiveMatch:
    return the_lobby.admit(request, request.game, request.scenario or "10v10", max_ticks)


def test_a_start_match_message_becomes_a_request():
    decision = lobby().decide({"type": "start_match", "game": "rts", "scenario": "10v13", "teams": ["scripted", "random"],
                               "ticks_per_second": 20, "max_ticks": 50})
    assert decision == MatchRequest("rts", "10v13", ("scripted", "random"), 20.0, 77, {"max_ticks": 50})
    default = lobby().decide({"type": "start_match", "game": "soccer", "teams": ["scripted", "random"]})
    assert isinstance(default, MatchRequest) and default.ticks_per_second == 10.0 and default.overrides == {}
    assert default.human_side is None


@pytest.mark.parametrize("message, expected", [
    ({"type": "start_match", "game": "rts"}, "teams must be a list of two team specs"),
    ({"type": "start_match", "game": "rts", "teams": ["random"]}, "teams must be a list of two team specs"),
    ({"type": "start_match", "game": "rts", "teams": ["random", 3]}, "teams must be a list of two team specs"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "r" * 300]}, "teams must be a list of two team specs"),
    ({"type": "start_match", "game": "rts", "teams": ["process(cmd=ls)", "random"]}, "cannot be started by a client"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "human"]}, "cannot be started by a client"),
    ({"type": "start_match", "game": "rts", "teams": ["cgrl(path=/etc/passwd)", "random"]}, "cannot be given by a client"),
    ({"type": "start_match", "game": "rts", "teams": ["random((", "random"]}, ""),
    ({"type": "start_match", "game": 5, "teams": ["random", "random"]}, "game must be a name"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "random"], "ticks_per_second": True}, "ticks_per_second a number"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "random"], "ticks_per_second": 500}, "must lie in 0.1..200"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "random"], "scenario": "/etc/x.toml"}, "name of a scenario"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "random"], "max_ticks": 0}, "max_ticks must be an integer"),
    ({"type": "start_match", "game": "rts", "teams": ["random", "random"], "max_ticks": 2.5}, "max_ticks must be an integer"),
    ({"type": "play", "game": "rts"}, "play needs a game and an opponent"),
    ({"type": "play", "game": "rts", "opponent": "random", "name": 3}, "must be strings"),
    ({"type": "play", "game": "rts", "opponent": "random", "assist": "process(cmd=ls)"}, "cannot be started by a client"),
    ({"type": "play", "game": "rts", "opponent": "random", "scenario": "a.toml"}, "name of a scenario"),
    ({"type": "play", "game": "rts", "opponent": "random", "ticks_per_second": "fast"}, "ticks_per_second must be a number"),
    ({"type": "play", "game": "rts", "opponent": "random", "side": 2}, "side must be 0 or 1"),
    ({"type": "play", "game": "rts", "opponent": "random", "side": "0"}, "side must be 0 or 1"),
    ({"type": "play", "game": "rts", "opponent": "random", "name": "a b"}, "a player name is"),
    ({"type": "play", "game": "chess", "opponent": "random"}, "unknown game 'chess'"),
    ({"type": "launch_missiles"}, "unknown message type 'launch_missiles'"),
])
def test_bad_lobby_messages_get_one_line_errors(message, expected):
    assert expected in error_of(lobby().decide(message))


def test_a_ping_needs_no_answer():
    assert lobby().decide({"type": "ping"}) is None


def test_a_play_message_asks_for_a_human_seat_on_its_side():
    decision = lobby().decide({"type": "play", "game": "soccer", "opponent": "random", "side": 1, "name": "ann",
                               "assist": "defensive"})
    assert isinstance(decision, MatchRequest)
    assert decision.teams == ("random", f"human(name=ann, assist={quote_spec('defensive')})")
    assert decision.human_side == 1 and decision.assist == "defensive"
    assert decision.ticks_per_second > 0  # the kit's rate when the message names none


def test_random_lobby_messages_never_raise_and_every_error_is_one_line():
    rng = np.random.default_rng(19)
    values: list[Any] = [None, True, 0, -1, 2.5, 1e308, "", "rts", "soccer", "random", "human", "x" * 250, [], {},
                         ["random"], ["random", "scripted"], ["process(cmd=x)", "random"], {"a": [1]}, "10v10", "../x.toml"]
    keys = ["game", "teams", "scenario", "opponent", "assist", "name", "side", "ticks_per_second", "max_ticks"]
    the_lobby = lobby()
    for _ in range(2000):
        message: dict[str, Any] = {"type": str(rng.choice(["start_match", "play", "ping", "other"]))}
        for key in rng.choice(keys, size=int(rng.integers(0, len(keys))), replace=False):
            message[str(key)] = values[int(rng.integers(len(values)))]
        decision = the_lobby.decide(message)
        if isinstance(decision, Reply):
            error_of(decision)
        else:
            assert decision is None or isinstance(decision, MatchRequest), (message, decision)
        json.dumps(decision.message if isinstance(decision, Reply) else None)


def test_admitted_matches_get_ids_seats_and_the_started_reply():
    the_lobby = lobby()
    plain = the_lobby.match_request("rts", None, ("scripted", "random"), 10.0, seed=3)
    first = admitted(the_lobby, plain)
    assert first.id == "m1" and first.seats == {} and the_lobby.matches == {"m1": first}
    assert the_lobby.started_message(first, plain) == {"type": "match_started", "id": "m1", "watch": "/watch/m1"}
    human = the_lobby.human_request("rts", None, "random", side=0)
    second = admitted(the_lobby, human)
    assert second.id == "m2" and second.seats == {0: "token0"}
    assert the_lobby.started_message(second, human) == {
        "type": "seat", "id": "m2", "seat": 0, "token": "token0", "play": "/play/m2?token=token0", "watch": "/watch/m2"}
    assert the_lobby.seat("m2", "token0") == (second, 0)
    assert the_lobby.seat("m2", "token1") is None and the_lobby.seat("m1", "token0") is None
    assert the_lobby.seat("m9", "token0") is None and the_lobby.seat("m2\n", "token0") is None
    second.result = {"winner": 1}
    assert the_lobby.seat("m2", "token0") is None  # over: no commands any more


def test_the_lobby_refuses_matches_beyond_its_room_and_counts_only_running_ones():
    the_lobby = lobby(max_matches=2)
    request = the_lobby.match_request("rts", None, ("scripted", "random"), 10.0)
    matches = [admitted(the_lobby, request) for _ in range(2)]
    with pytest.raises(ArenaError, match=r"already runs 2 matches \(at most 2\)"):
        the_lobby.check_room()
    matches[0].result = {"winner": 0}
    the_lobby.check_room()


def test_a_match_whose_process_did_not_start_is_withdrawn():
    the_lobby = lobby(max_matches=1)
    live = admitted(the_lobby, the_lobby.match_request("rts", None, ("scripted", "random"), 10.0))
    the_lobby.withdraw(live)
    assert the_lobby.matches == {}
    the_lobby.check_room()


def test_a_rate_out_of_range_is_refused():
    with pytest.raises(ArenaError, match="ticks_per_second must lie in 0.1..200"):
        lobby().match_request("rts", None, ("random", "random"), 0.01)


def test_finished_matches_beyond_the_kept_number_are_forgotten_unless_watched():
    the_lobby = lobby(finished_kept=2)
    request = the_lobby.match_request("rts", None, ("scripted", "random"), 10.0)
    matches = [admitted(the_lobby, request) for _ in range(5)]
    watched = matches[0].channel.subscribe()
    for k, live in enumerate(matches[:4]):
        live.receive({"type": "result", "result": {"winner": 0}}, "{}", now=100.0 + k)
        assert live.done.is_set() and live.finished_at == 100.0 + k
    version = the_lobby.version
    the_lobby.finished(matches[3])
    assert the_lobby.version == version + 1
    assert sorted(the_lobby.matches) == ["m1", "m3", "m4", "m5"]  # m1 is watched; m5 still runs
    matches[0].channel.unsubscribe(watched)
    the_lobby.finished(matches[3])
    assert sorted(the_lobby.matches) == ["m3", "m4", "m5"]


def test_the_demo_page_and_watch_ids():
    the_lobby = lobby()
    assert the_lobby.watched("demo") is None and the_lobby.has_page("demo") and not the_lobby.has_page("m1")
    live = admitted(the_lobby, the_lobby.match_request("soccer", "4v4", ("scripted", "random"), 10.0))
    the_lobby.demo_id = live.id
    assert the_lobby.watched("demo") is live and the_lobby.watched("m1") is live and the_lobby.has_page("m1")
    assert the_lobby.watched("m1/../m1") is None and the_lobby.watched("x" * 41) is None


def test_a_match_s_messages_update_it_and_its_channel():
    live = LiveMatch("m1", "soccer", "4v4", ["scripted", "random"], 100, 10.0, Channel("m1"), started_at=0.0,
                     last_frame_at=0.0)
    spectator = live.channel.subscribe()
    header = {"game": "soccer", "unit_teams": [0, 0, 1, 1], "initial": {"win_prob": 0.5}}
    live.receive({"type": "header", "header": header}, "", now=1.0)
    assert live.unit_teams == [0, 0, 1, 1] and live.win_prob == 0.5
    frame = {"tick": 7, "events": [], "state": {"score": [2, 1]}, "win_prob": 1.5}
    live.receive({"type": "frame", "frame": frame}, '{"frame":7}', now=2.5)
    assert (live.tick, live.last_frame_at, live.win_prob) == (7, 2.5, None)  # 1.5 is no probability
    live.receive({"type": "health", "lateness_ms": [1.0, 2.0], "realtime": True}, "", now=3.0)
    assert list(live.lateness_ms) == [1.0, 2.0] and live.realtime
    texts = [spectator.take(), spectator.take()]
    assert json.loads(texts[0])["type"] == "header" and texts[1] == '{"frame":7}'
    assert live.summary()["tick"] == 7 and live.summary()["status"] == "running"


def test_health_finds_stalled_matches_from_the_times_given():
    the_lobby = lobby()
    live = admitted(the_lobby, the_lobby.match_request("rts", None, ("scripted", "random"), 10.0))
    live.started_at, live.last_frame_at = 0.0, 0.0
    live.lateness_ms.extend([1.0] * 99 + [50.0])
    ok, body = the_lobby.health(now=10.0, started_at=0.0, dropped_spectators=3)
    assert ok and body["matches"] == 1 and body["dropped_spectators"] == 3 and body["uptime_s"] == 10.0
    assert body["tick_lateness_ms_p99"] == 50.0
    ok, body = the_lobby.health(now=16.0, started_at=0.0, dropped_spectators=0)
    assert not ok and body["stalled_matches"] == ["m1"]  # past its start-up, no frame for 16 s
    live.paused = True
    assert the_lobby.health(now=16.0, started_at=0.0, dropped_spectators=0)[0]
    live.paused = False
    live.last_frame_at = 15.0
    assert the_lobby.health(now=16.0, started_at=0.0, dropped_spectators=0)[0]


def test_client_team_problem_allows_plain_teams_only():
    assert client_team_problem("scripted") is None
    assert client_team_problem("cgrl(name=rts_10v10)") is None
    assert client_team_problem("cgrl(epsilon=0.1)") is None
    assert "cannot be given by a client" in client_team_problem("cgrl(name=../x)")
