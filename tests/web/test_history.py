"""A live match's timeline history for spectators who join late (web_viewer.hub.TimelineHistory,
kept by web_viewer.lobby.LiveMatch and sent by the channel right after the header), without sockets."""

from __future__ import annotations

import json
from typing import Any

from web_viewer.hub import Channel, TimelineHistory, encode
from web_viewer.lobby import LiveMatch

UNIT_TEAMS = [0, 0, 1, 1]


def rts_match() -> LiveMatch:
    return LiveMatch("m1", "rts", "10v10", ["scripted", "random"], 500, 20.0, Channel("m1"), started_at=0.0,
                     last_frame_at=0.0)


def header() -> dict[str, Any]:
    return {"game": "rts", "unit_teams": UNIT_TEAMS,
            "initial": {"state": {"tick": 0, "hp": [10, 10, 10, 10]}, "win_prob": 0.5}}


def frame(tick: int, hp: list[int], win_prob: float, events: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    return {"tick": tick, "actions": [], "events": events or [], "state": {"tick": tick, "hp": hp}, "hash": str(tick),
            "win_prob": win_prob}


def feed(live: LiveMatch, message: dict[str, Any], now: float = 1.0) -> None:
    live.receive(message, encode(message), now)


def taken(spectator: Any) -> list[dict[str, Any]]:
    messages = []
    while (text := spectator.take()) is not None:
        messages.append(json.loads(text))
    return messages


def play(live: LiveMatch, ticks: range) -> None:
    """Frames in which unit 2 (team 1) dies at tick 3 and unit 0 (team 0) at tick 6."""
    for tick in ticks:
        hp = [0 if tick >= 6 else 10, 10, 0 if tick >= 3 else 10, 10]
        deaths = [{"type": "death", "unit": 2, "team": 1}] if tick == 3 else []
        deaths += [{"type": "death", "unit": 0, "team": 0}] if tick == 6 else []
        feed(live, {"type": "frame", "frame": frame(tick, hp, 0.5 + tick / 100, deaths + [{"type": "shot", "unit": 1}])})


def test_a_late_spectator_gets_the_match_so_far_between_the_header_and_the_newest_frame() -> None:
    live = rts_match()
    early = live.channel.subscribe()
    feed(live, {"type": "header", "header": header()})
    play(live, range(1, 8))
    late = live.channel.subscribe()
    messages = taken(late)
    assert [m["type"] for m in messages] == ["header", "history", "frame"]
    history = messages[1]["history"]
    assert history["ticks"] == list(range(8)) and history["newest"] == 7
    assert history["win_prob"] == [0.5] + [0.5 + t / 100 for t in range(1, 8)]
    assert history["score"][0] == [2, 2] and history["score"][3] == [2, 1] and history["score"][7] == [1, 1]
    assert history["marks"] == [{"tick": 3, "type": "death", "team": 1}, {"tick": 6, "type": "death", "team": 0}]
    assert messages[2]["frame"]["tick"] == 7  # the newest frame, already covered by the history
    # A spectator who was there from the start got no history: it saw every frame.
    assert [m["type"] for m in taken(early)] == ["header"] + ["frame"] * 7


def test_no_history_before_the_header_and_a_new_header_starts_it_over() -> None:
    live = rts_match()
    assert [m["type"] for m in taken(live.channel.subscribe())] == []
    feed(live, {"type": "header", "header": header()})
    play(live, range(1, 4))
    feed(live, {"type": "header", "header": header()})
    assert live.channel.history.ticks == [0] and live.channel.history.marks == []


def test_a_header_without_an_initial_state_starts_the_history_at_the_first_frame() -> None:
    live = rts_match()
    feed(live, {"type": "header", "header": {**header(), "initial": {"win_prob": 0.5}}})
    assert live.channel.history.ticks == []
    assert [m["type"] for m in taken(live.channel.subscribe())] == ["header"]
    play(live, range(1, 3))
    assert live.channel.history.ticks == [1, 2]


def test_ticks_at_or_before_the_newest_are_ignored() -> None:
    history = TimelineHistory(["death"])
    history.add(0, 0.5, [2, 2])
    history.add(1, 0.6, [2, 1], [{"type": "death", "team": 1}])
    history.add(1, 0.9, [0, 0], [{"type": "death", "team": 1}])
    history.add(0, 0.9, [0, 0])
    assert history.ticks == [0, 1] and history.win_prob == [0.5, 0.6] and len(history.marks) == 1


def test_a_long_match_keeps_a_bounded_history_at_an_even_stride_and_every_mark() -> None:
    history = TimelineHistory(["goal"], max_points=100, max_marks=50)
    for tick in range(1000):
        history.add(tick, tick / 1000, [tick // 10, 0], [{"type": "goal", "team": 0}] if tick % 10 == 0 else [])
    assert len(history.ticks) <= 100 and history.ticks[0] == 0 and history.newest == 999
    steps = {b - a for a, b in zip(history.ticks, history.ticks[1:])}
    assert steps == {history.stride} and history.stride == 16
    assert history.ticks[-1] > 999 - history.stride
    assert all(history.win_prob[i] == t / 1000 and history.score[i] == [t // 10, 0] for i, t in enumerate(history.ticks))
    assert len(history.marks) == 50 and history.marks[-1]["tick"] == 490  # the first 50 goals: the cap


def test_the_history_is_encoded_once_until_it_grows() -> None:
    live = rts_match()
    feed(live, {"type": "header", "header": header()})
    play(live, range(1, 3))
    first = live.channel.history.text()
    assert live.channel.history.text() is first
    play(live, range(3, 4))
    assert json.loads(live.channel.history.text())["history"]["newest"] == 3
