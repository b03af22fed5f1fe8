"""The writer's fast paths against the slow, obvious ways: records packed by hand against the mcap
package's record classes, a record's frame JSON against plain `json`, the scene's fast path
against its general one, and the caches keyed by config against a second config."""

from __future__ import annotations

import io
import json
import math

import numpy as np
import pytest
from conftest import Recorder, record, setup
from mcap.data_stream import ReadDataStream, RecordBuilder
from mcap.opcode import Opcode
from mcap.records import Chunk, ChunkIndex, Footer, MessageIndex, Metadata, MetadataIndex, Statistics, SummaryOffset
from mcap.stream_reader import StreamReader

from arena.games import get_game
from arena.match import TickRecord
from arena.matches import new_match
from replays import ReplayWriter
from replays.foxglove import event_text, log_messages, scene_builder
from replays.reader import decode_chunk, message, records
from replays.schema import TOPIC_FRAMES, TOPIC_SCENE
from replays.mcap_wire import MAGIC
from web_viewer.hub import encode


def repacked(data: bytes) -> bytes:
    """The file rebuilt record by record with the mcap package's own record classes (CRCs checked)."""
    out = bytearray(MAGIC)
    for rec in StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records:
        builder = RecordBuilder()
        rec.write(builder)
        out += builder.end()
    return bytes(out + MAGIC)


def _read(record_type, body: bytes):
    return record_type.read(ReadDataStream(io.BytesIO(body)))


def summary_from_data_section(data: bytes) -> dict:
    """What the summary must say, worked out from the data section alone (every chunk decoded)."""
    chunk_indexes, metadata_indexes, counts, times = [], [], {}, []
    walk = list(records(data, 8, len(data) - 8))
    for n, (offset, opcode, body) in enumerate(walk):
        if opcode == Opcode.DATA_END:
            break
        if opcode == Opcode.METADATA:
            metadata_indexes.append(MetadataIndex(offset=offset, length=9 + len(body), name=_read(Metadata, body).name))
        if opcode != Opcode.CHUNK:
            continue
        chunk = _read(Chunk, body)
        decoded = decode_chunk(chunk.compression, chunk.data, chunk.uncompressed_size, chunk.uncompressed_crc)
        expected_index: dict[int, list[tuple[int, int]]] = {}
        for at, inner_opcode, inner in records(decoded, 0):
            assert inner_opcode == Opcode.MESSAGE
            m = message(inner)
            assert m.publish_time == m.log_time
            expected_index.setdefault(m.channel_id, []).append((m.log_time, at))
        index_offsets, index_bytes = {}, 0
        for index_offset, index_opcode, index_body in walk[n + 1:]:
            if index_opcode != Opcode.MESSAGE_INDEX:
                break
            index = _read(MessageIndex, index_body)
            assert index.records == expected_index[index.channel_id]
            index_offsets[index.channel_id] = index_offset
            index_bytes += 9 + len(index_body)
            counts[index.channel_id] = counts.get(index.channel_id, 0) + len(index.records)
        assert sorted(index_offsets) == list(index_offsets) == sorted(expected_index)
        log_times = [t for entries in expected_index.values() for t, _ in entries]
        assert (chunk.message_start_time, chunk.message_end_time) == (min(log_times), max(log_times))
        times += log_times
        chunk_indexes.append(ChunkIndex(
            message_start_time=min(log_times), message_end_time=max(log_times), chunk_start_offset=offset,
            chunk_length=9 + len(body), message_index_offsets=index_offsets, message_index_length=index_bytes,
            compression=chunk.compression, compressed_size=len(chunk.data), uncompressed_size=len(decoded)))
    return {"chunk_indexes": chunk_indexes, "metadata_indexes": metadata_indexes, "counts": counts, "times": times}


@pytest.mark.parametrize("options", [{}, {"scene_hz": 10, "timings": True}, {"scene_hz": 0, "events_as_log": False}])
def test_every_record_is_packed_as_the_mcap_package_packs_it(tmp_path, options):
    data = record(tmp_path, setup(35, unit_types={"marine": {"range": 400.0}}), **options)["path"].read_bytes()
    assert repacked(data) == data


def test_every_index_and_count_of_the_summary_is_what_the_data_section_holds(tmp_path):
    data = record(tmp_path, setup(45, unit_types={"marine": {"range": 400.0}}))["path"].read_bytes()
    expected = summary_from_data_section(data)
    found = list(StreamReader(io.BytesIO(data), emit_chunks=True, validate_crcs=True).records)
    footer = found[-1]
    assert isinstance(footer, Footer)
    summary = list(StreamReader(io.BytesIO(data[footer.summary_start:]), skip_magic=True).records)
    assert [r for r in summary if isinstance(r, ChunkIndex)] == expected["chunk_indexes"]
    assert [r for r in summary if isinstance(r, MetadataIndex)] == expected["metadata_indexes"]
    (stats,) = [r for r in summary if isinstance(r, Statistics)]
    assert stats.channel_message_counts == expected["counts"]
    assert stats.message_count == sum(expected["counts"].values())
    assert (stats.message_start_time, stats.message_end_time) == (min(expected["times"]), max(expected["times"]))
    assert (stats.chunk_count, stats.metadata_count, stats.schema_count, stats.channel_count) == (
        len(expected["chunk_indexes"]), len(expected["metadata_indexes"]), 6, 6)
    # Each summary offset names the span of its group's records, and the footer where they start.
    spans: dict[int, list[int]] = {}
    for offset, opcode, body in records(data, footer.summary_start, len(data) - 8 - 29):  # up to the footer
        spans.setdefault(opcode, [offset, 0])[1] += 9 + len(body)
    offsets = [r for r in summary if isinstance(r, SummaryOffset)]
    assert {o.group_opcode: [o.group_start, o.group_length] for o in offsets} == {
        k: v for k, v in spans.items() if k != Opcode.SUMMARY_OFFSET}
    assert footer.summary_offset_start == spans[Opcode.SUMMARY_OFFSET][0]


def test_a_soccer_replay_packs_the_same_way(tmp_path):
    from arena.match import MatchSetup, TimeBudget

    soccer = MatchSetup(game="soccer", teams=("scripted", "random"), scenario="4v4", seed=2, overrides={"max_ticks": 40},
                        budget=TimeBudget(enforce=False), start_time="2025-01-01T12:00:00+00:00")
    result = new_match(soccer, [ReplayWriter(tmp_path)]).run()
    data = open(result["replay"], "rb").read()
    assert repacked(data) == data


class Encoder:
    """Takes the loop's records and encodes every frame as the live pipe does, before the writer."""

    def start(self, header):
        self.records = []

    def take_tick(self, record):
        record.frame_json()
        self.records.append(record)

    def finish(self, result):
        pass


def test_a_record_builds_its_frame_and_json_once_as_plain_json(tmp_path):
    encoder, recorder = Encoder(), Recorder()
    new_match(setup(30), [encoder, recorder]).run()
    for tick_record, frame in zip(encoder.records, recorder.frames, strict=True):
        data = tick_record.built_json
        assert data == json.dumps(frame, separators=(",", ":")).encode()
        assert tick_record.frame_json() is data and tick_record.frame() is frame  # once, whoever asks
    held = Recorder()
    new_match(setup(5), [held]).run()  # frame sinks alone: frames built, nothing encoded
    assert held.frames and all(isinstance(f, dict) for f in held.frames)
    game = get_game("rts")
    config = game.make_config("10v10", {})
    odd = TickRecord(game, game.initial_state(config, 1), np.zeros(game.num_units(config), dtype=np.int64),
                     [{"type": "odd", "value": math.nan, "name": "Zoë"}])
    assert json.loads(odd.frame_json())["events"] == [{"type": "odd", "value": None, "name": "Zoë"}]  # no NaN in JSON


def test_the_live_pipe_message_embeds_the_records_frame_bytes(recorded, tmp_path):
    encoder = Encoder()
    new_match(setup(15), [encoder]).run()
    tick_record = encoder.records[12]
    live = b'{"type":"frame","frame":' + tick_record.frame_json() + b"}"
    assert live == encode({"type": "frame", "frame": tick_record.frame()}).encode()


@pytest.mark.parametrize("first", [Recorder, Encoder])
def test_the_writer_stores_each_frames_json_encoded_once(tmp_path, read_replay, first):
    other = first()
    writer = ReplayWriter(tmp_path)
    taken = []
    write_pending = writer._write_pending
    # What the writer holds as it flushes: whether a record's JSON was made before it came to that.
    writer._write_pending = lambda: (taken.extend(r.built_json for r in writer._pending), write_pending())
    result = new_match(setup(15), [other, writer]).run()
    stored = [m[3] for m in read_replay(result["replay"])["messages"] if m[0] == TOPIC_FRAMES]
    frames = other.frames if first is Recorder else [r.frame() for r in other.records]
    assert stored == [json.dumps(f, separators=(",", ":")).encode() for f in frames]
    if first is Encoder:  # the pipe's bytes themselves, not a second encoding
        assert all(a is r.built_json for a, r in zip(taken, other.records, strict=True))
    else:  # encoded at the chunk's flush, not when the frame came
        assert taken == [None] * len(stored)


def test_the_scene_fast_path_draws_what_the_general_path_draws(recorded):
    game = get_game(recorded["header"]["rules"])
    scene = scene_builder(game, recorded["header"])
    for frame in recorded["frames"][::7]:
        state = frame["state"]
        fast = scene(frame["tick"], frame["tick"] * 10**8, state)
        # Float cells take the general path (no table lookups); integral ones must draw the same.
        floats = {**state, "x": [float(v) for v in state["x"]], "y": [float(v) for v in state["y"]]}
        assert scene(frame["tick"], frame["tick"] * 10**8, floats) == fast


def test_log_messages_hold_a_ticks_events_one_message_per_level(recorded):
    events = [e for f in recorded["frames"] for e in f["events"]][:20]
    assert {e["type"] for e in events} <= {"shot", "death"}, "the test expects routine events first"
    events += [{"type": "team_fault", "team": 1, "reason": 'said "ünïcode" {}'}, {"no": "type"},
               {"type": "forfeit", "team": 1}]
    logs = [json.loads(m) for m in log_messages(4_200_000_000, 42, events, "arena.rts")]
    assert [log["level"] for log in logs] == [2, 3, 4]  # info, warning, error: in level order
    info = [e for e in events if e.get("type") not in ("team_fault", "forfeit")]
    assert logs[0]["message"] == "tick 42: " + "\n".join(event_text(e) for e in info)
    assert logs[1]["message"] == f"tick 42: {event_text(events[20])}"
    assert logs[2]["message"] == "tick 42: forfeit team=1"
    for log in logs:
        assert log["timestamp"] == {"sec": 4, "nsec": 200_000_000}
        assert log["name"] == "arena.rts" and log["file"] == "" and log["line"] == 0
    assert log_messages(0, 1, [], "arena.rts") == []
    assert event_text({"type": "shot", "unit": 3, "team": 0}) == "shot unit=3 team=0"
    assert event_text({"unit": 3, "type": "death"}) == "death unit=3"


@pytest.mark.parametrize("event, line", [
    ({"type": "game_over", "winner": None, "score": [1, 2], "reason": "elimination"},
     "game_over winner=None score=[1, 2] reason=elimination"),
    ({"no": "type"}, "event no=type"),
    ({"type": "odd", "100%": 0.5, "k)": "v", 7: True}, "odd 100%=0.5 k)=v 7=True"),
    ({"type": "shot", "unit": 3, "team": 0, "target": 15, "damage": 6}, "shot unit=3 team=0 target=15 damage=6"),
])
def test_event_text_names_every_field(event, line):
    assert event_text(event) == line
    assert event_text(dict(event)) == line


def test_configs_cached_by_one_writer_do_not_leak_into_a_match_of_another_config(tmp_path, read_replay):
    scenes = {}
    for width in (240, 300, 240):
        path = record(tmp_path / str(width), setup(6, width=width))["path"]
        scene = json.loads(next(m[3] for m in read_replay(path)["messages"] if m[0] == TOPIC_SCENE))
        ground = next(e for e in scene["entities"] if e["id"] == "map")["cubes"][0]
        scenes.setdefault(width, []).append(ground["size"]["x"])
    assert scenes == {240: [240, 240], 300: [300]}
