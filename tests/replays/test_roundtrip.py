"""Round trips through the real mcap reader, the file layout, naming, determinism and seeking."""

from __future__ import annotations

import json
from pathlib import Path

import jsonschema
import pytest
from conftest import START, record, setup

import replays
from arena.match import MatchSetup, TimeBudget
from arena.matches import new_match
from replays import ReplayError, ReplayWriter
from replays.schema import (
    METADATA_HEADER,
    TOPIC_FRAMES,
    TOPIC_HEADER,
    TOPIC_LOG,
    TOPIC_RESULT,
    TOPIC_SCENE,
    TOPIC_WIN_PROB,
    from_metadata,
)


def _without_timings(frame: dict) -> dict:
    return {k: v for k, v in frame.items() if k != "decision_ms"}


def test_frames_read_back_with_the_mcap_reader_equal_the_frames_sent(recorded, read_replay):
    data = read_replay(recorded["path"])
    frames = [json.loads(m[3]) for m in data["messages"] if m[0] == TOPIC_FRAMES]
    assert frames == [_without_timings(f) for f in recorded["frames"]]
    # Message times and sequences derive from the tick alone (10 ticks/s of game time when headless).
    for topic, log_time, sequence, body, _ in data["messages"]:
        if topic == TOPIC_FRAMES:
            tick = json.loads(body)["tick"]
            assert log_time == tick * 100_000_000 and sequence == tick


def test_header_metadata_result_and_channels(recorded, read_replay):
    data = read_replay(recorded["path"])
    assert from_metadata(data["metadata"][METADATA_HEADER], METADATA_HEADER) == recorded["header"]
    raw = data["metadata"][METADATA_HEADER]
    assert raw["game"] == "rts" and raw["rules"] == "rts_v1" and json.loads(raw["seed"]) == 3
    assert all(isinstance(v, str) for v in raw.values())
    result_msgs = [json.loads(m[3]) for m in data["messages"] if m[0] == TOPIC_RESULT]
    assert len(result_msgs) == 1
    assert result_msgs[0]["winner"] == recorded["result"]["winner"]
    assert result_msgs[0]["final_hash"] == recorded["result"]["final_hash"]
    assert "timing" not in result_msgs[0]  # wall-clock figures stay out of the file
    header_msgs = [json.loads(m[3]) for m in data["messages"] if m[0] == TOPIC_HEADER]
    assert header_msgs == [recorded["header"]]
    channels = {c.topic: c for c in data["summary"].channels.values()}
    schemas = data["summary"].schemas
    assert {t: schemas[c.schema_id].name for t, c in channels.items()} == {
        TOPIC_HEADER: "arena.Header", TOPIC_FRAMES: "arena.Frame", TOPIC_RESULT: "arena.Result",
        TOPIC_SCENE: "foxglove.SceneUpdate", TOPIC_LOG: "foxglove.Log", TOPIC_WIN_PROB: "arena.WinProb"}
    assert all(c.message_encoding == "json" and schemas[c.schema_id].encoding == "jsonschema" for c in channels.values())


def test_messages_validate_against_the_schemas_stored_in_the_file(recorded, read_replay):
    data = read_replay(recorded["path"])
    seen: dict[str, int] = {}
    for topic, _, _, body, schema in data["messages"]:
        if seen.get(topic, 0) >= 3:
            continue
        seen[topic] = seen.get(topic, 0) + 1
        jsonschema.validate(json.loads(body), json.loads(schema.data))
    assert set(seen) == {TOPIC_HEADER, TOPIC_FRAMES, TOPIC_RESULT, TOPIC_SCENE, TOPIC_LOG}


def test_scene_draws_every_living_unit(recorded, read_replay):
    data = read_replay(recorded["path"])
    scene = json.loads(next(m[3] for m in data["messages"] if m[0] == TOPIC_SCENE))
    entities = {e["id"]: e for e in scene["entities"]}
    assert {"map", "team0", "team1", "label"} <= set(entities)
    assert len(entities["team0"]["cubes"]) + len(entities["team1"]["cubes"]) == 20
    logs = [json.loads(m[3]) for m in data["messages"] if m[0] == TOPIC_LOG]
    assert any("shot" in log["message"] for log in logs)


def test_reader(recorded):
    with replays.open(recorded["path"]) as replay:
        assert replay.header == recorded["header"]
        assert replay.result["winner"] == recorded["result"]["winner"]
        assert replay.first_tick == 0
        assert replay.ticks == recorded["result"]["ticks"] == len(recorded["frames"])
        expected = [_without_timings(f) for f in recorded["frames"]]
        assert list(replay.frames()) == expected
        assert list(replay.frames(start_tick=10, end_tick=20)) == expected[9:20]  # both bounds inclusive
        assert list(replay.frames(start_tick=replay.ticks)) == expected[-1:]
        assert list(replay.frames(start_tick=30, end_tick=29)) == []
        assert replay.frame_at(42) == expected[41]
        game = replay.game
        for tick in (0, 1, 17, replay.ticks):
            live_hash = recorded["header"]["initial"]["hash"] if tick == 0 else recorded["frames"][tick - 1]["hash"]
            assert game.state_hash(replay.state_at(tick)) == live_hash
        with pytest.raises(ReplayError, match="tick 9999 is not in this replay"):
            replay.state_at(9999)


def test_seek_uses_the_chunk_index(long_replay, monkeypatch):
    decoded = []
    real = replays.reader.parse_chunk

    def counting(body):
        decoded.append(body[:8])
        return real(body)

    monkeypatch.setattr(replays.reader, "parse_chunk", counting)
    with replays.open(long_replay["path"]) as replay:
        assert replay.ticks == 1000
        state = replay.state_at(900)
    assert replay.game.state_hash(state) == long_replay["frames"][899]["hash"]
    assert 1 <= len(decoded) <= 2, f"decoded {len(decoded)} chunks to reach tick 900"


def test_same_match_twice_gives_byte_identical_files(tmp_path):
    a = record(tmp_path / "a", setup(60, unit_types={"marine": {"range": 400.0}}))
    b = record(tmp_path / "b", setup(60, unit_types={"marine": {"range": 400.0}}))
    assert a["path"].name == b["path"].name
    assert a["path"].read_bytes() == b["path"].read_bytes()


def test_the_same_bytes_whoever_builds_and_encodes_the_frames(tmp_path):
    """The writer alone builds each frame from the loop's record at its chunk's flush; with a
    frame sink before it the frames come built, and with one that encodes them (as a live
    match's pipe does) they come encoded too.  All three files are the same bytes."""
    class Encoder:
        def start(self, header):
            pass

        def take_tick(self, record):
            record.frame_json()

        def finish(self, result):
            pass

    files = []
    for name, others in (("alone", []), ("encoded", [Encoder()])):
        writer = ReplayWriter(tmp_path / name)
        new_match(setup(45, unit_types={"marine": {"range": 400.0}}), [*others, writer]).run()
        files.append(writer.path.read_bytes())
    files.append(record(tmp_path / "recorded", setup(45, unit_types={"marine": {"range": 400.0}}))["path"].read_bytes())
    assert files[0] == files[1] == files[2]


def test_the_background_writer_writes_the_same_bytes(tmp_path):
    a = record(tmp_path / "a", setup(45, unit_types={"marine": {"range": 400.0}}), background=False)
    b = record(tmp_path / "b", setup(45, unit_types={"marine": {"range": 400.0}}), background=True)
    assert a["path"].read_bytes() == b["path"].read_bytes()


def test_names_are_findable_and_never_overwrite(tmp_path):
    first = record(tmp_path, setup(5))["path"]
    second = record(tmp_path, setup(5))["path"]
    assert first.name == "20250101T120000Z_rts_10v10_random-vs-random-seed-5_seed3.mcap"
    assert second.name == "20250101T120000Z_rts_10v10_random-vs-random-seed-5_seed3-2.mcap"
    assert first.read_bytes() == second.read_bytes()
    assert not list(tmp_path.glob("*.part"))
    odd = MatchSetup(game="rts", teams=("random(seed=1)", "random"), seed=1, overrides={"max_ticks": 3},
                     budget=TimeBudget(enforce=False), start_time=START)
    result = new_match(odd, [ReplayWriter(tmp_path / "odd")]).run()
    name = Path(result["replay"]).name
    assert name.endswith(".mcap") and all(c.isalnum() or c in "_-." for c in name)


def test_the_part_file_is_renamed_only_when_finished(tmp_path):
    writer = ReplayWriter(tmp_path)
    match = new_match(setup(30), [writer])
    writer.start(match.header)  # the header is built with the match
    assert writer.part_path.exists() and writer.part_path.name.endswith(".mcap.part")
    with pytest.raises(ReplayError, match="incomplete replay"):
        replays.open(writer.part_path)
    writer.abort()
    assert list(tmp_path.iterdir()) == [writer.part_path]


def test_timings_can_be_kept(tmp_path):
    out = record(tmp_path, setup(10), timings=True)
    with replays.open(out["path"]) as replay:
        assert "seconds" in replay.result["timing"]


def test_unknown_rules_version_is_refused(recorded, tmp_path, rewrite_replay):
    def bump(name, data):
        return {**data, "rules": "rts_v9"} if name == METADATA_HEADER else data

    forged = rewrite_replay(recorded["path"], tmp_path / "forged.mcap", metadata=bump)
    with pytest.raises(ReplayError, match="replay was recorded with rules rts_v9, which this Arena does not have"):
        replays.open(forged)


def test_a_file_rewritten_by_the_stock_writer_still_reads(recorded, tmp_path, rewrite_replay):
    copy = rewrite_replay(recorded["path"], tmp_path / "copy.mcap")
    with replays.open(copy) as replay:
        assert list(replay.frames()) == [_without_timings(f) for f in recorded["frames"]]
        assert replay.ticks == recorded["result"]["ticks"]
