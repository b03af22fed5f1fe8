"""The fan-out logic, without sockets."""

import json

from web_viewer.hub import FRAME_BACKLOG, MAX_SKIPPED_EVENTS, Channel, FloodGuard, encode


def frame(tick, events=()):
    return {"tick": tick, "actions": [], "events": list(events), "state": {"tick": tick}, "hash": str(tick)}


def test_a_spectator_that_keeps_up_gets_every_frame_encoded_once():
    channel = Channel("m1")
    wakes = []
    spectator = channel.subscribe(lambda: wakes.append(1))
    channel.publish_header({"game": "rts"})
    assert json.loads(spectator.take())["type"] == "header"
    texts = []
    for tick in range(1, 4):
        channel.publish_frame(frame(tick), encode({"type": "frame", "frame": frame(tick)}))
        texts.append(spectator.take())
    assert [json.loads(t)["frame"]["tick"] for t in texts] == [1, 2, 3]
    assert spectator.take() is None
    assert spectator.frames_conflated == 0 and len(wakes) == 4


def test_a_burst_of_frames_within_the_backlog_is_delivered_whole():
    channel = Channel("m1")
    spectator = channel.subscribe()
    for tick in range(1, FRAME_BACKLOG + 1):
        channel.publish_frame(frame(tick))
    taken = []
    while (text := spectator.take()) is not None:
        taken.append(json.loads(text)["frame"]["tick"])
    assert taken == list(range(1, FRAME_BACKLOG + 1)) and spectator.frames_conflated == 0


def test_a_slow_spectator_is_conflated_to_the_newest_frame_and_keeps_the_skipped_events():
    channel = Channel("m1")
    slow = channel.subscribe()
    channel.publish_frame(frame(1, [{"type": "death", "unit": 3}]))
    channel.publish_frame(frame(2, [{"type": "shot", "unit": 1}]))
    for tick in range(3, FRAME_BACKLOG + 1):
        channel.publish_frame(frame(tick))
    channel.publish_frame(frame(FRAME_BACKLOG + 1))  # one more than the backlog holds
    message = json.loads(slow.take())
    assert message["frame"]["tick"] == FRAME_BACKLOG + 1
    assert message["frame"]["skipped_events"] == [{"type": "death", "unit": 3, "tick": 1}, {"type": "shot", "unit": 1, "tick": 2}]
    assert slow.frames_conflated == FRAME_BACKLOG and slow.take() is None


def test_skipped_events_are_bounded():
    channel = Channel("m1")
    slow = channel.subscribe()
    for tick in range(100):
        channel.publish_frame(frame(tick, [{"type": "shot", "unit": k} for k in range(20)]))
    message = json.loads(slow.take())
    assert len(message["frame"]["skipped_events"]) == MAX_SKIPPED_EVENTS


def test_a_late_joiner_gets_the_header_and_the_current_state_at_once():
    channel = Channel("m1")
    channel.publish_header({"game": "soccer"})
    for tick in range(1, 50):
        channel.publish_frame(frame(tick))
    late = channel.subscribe()
    assert json.loads(late.take())["type"] == "header"
    assert json.loads(late.take())["frame"]["tick"] == 49
    channel.publish_control({"type": "result", "result": {"winner": 1}})
    assert json.loads(late.take())["type"] == "result"
    after_the_end = channel.subscribe()
    kinds = [json.loads(after_the_end.take())["type"] for _ in range(3)]
    assert sorted(kinds) == ["frame", "header", "result"]


def test_control_messages_are_not_conflated_and_come_first_but_the_result_comes_last():
    channel = Channel("m1")
    spectator = channel.subscribe()
    channel.publish_frame(frame(1))
    channel.publish_control({"type": "result", "result": {}})
    channel.publish_frame(frame(2))
    channel.publish_control({"type": "stats", "teams": []})
    assert [json.loads(spectator.take())["type"] for _ in range(4)] == ["stats", "frame", "frame", "result"]
    assert spectator.take() is None


def test_stalled_spectators_are_reported_after_the_limit():
    channel = Channel("m1")
    stuck, fine = channel.subscribe(), channel.subscribe()
    stuck.sending_since = 100.0
    fine.sending_since = None
    assert channel.stalled(104.0, 5.0) == []
    assert channel.stalled(105.5, 5.0) == [stuck]
    channel.unsubscribe(stuck)
    assert channel.spectators == {fine}


def test_flood_guard_allows_the_limit_per_window():
    guard = FloodGuard(limit=3, window_s=10)
    assert [guard.allow(t) for t in (0, 1, 2, 3)] == [True, True, True, False]
    assert guard.allow(20)
