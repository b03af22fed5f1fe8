"""Fixtures for the replay tests: a recorded RTS match, and a way to rewrite a replay with the real mcap writer."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader
from mcap.writer import Writer

import arena.games.rts  # noqa: F401  (registers rts_v1 even if another game cannot be imported)
from arena.match import MatchSetup, TickRecord, TimeBudget
from arena.matches import new_match
from replays import ReplayWriter
from replays.schema import from_metadata, to_metadata

START = "2025-01-01T12:00:00+00:00"


class Recorder:
    """A sink keeping what the match loop sent."""

    def __init__(self) -> None:
        self.header: dict[str, Any] | None = None
        self.frames: list[dict[str, Any]] = []
        self.result: dict[str, Any] | None = None

    def start(self, header: dict[str, Any]) -> None:
        self.header = header

    def take_tick(self, record: TickRecord) -> None:
        self.frames.append(record.frame())

    def finish(self, result: dict[str, Any]) -> None:
        self.result = result


def setup(ticks: int = 120, seed: int = 3, **overrides: Any) -> MatchSetup:
    return MatchSetup(game="rts", teams=("random", "random(seed=5)"), scenario="10v10", seed=seed,
                      overrides={"max_ticks": ticks, **overrides}, budget=TimeBudget(enforce=False), start_time=START)


def record(directory: Path, match_setup: MatchSetup, **writer_options: Any) -> dict[str, Any]:
    recorder = Recorder()
    result = new_match(match_setup, [recorder, ReplayWriter(directory, **writer_options)]).run()
    assert "sink_errors" not in result, result.get("sink_errors")
    return {"path": Path(result["replay"]), "header": recorder.header, "frames": recorder.frames,
            "result": result, "setup": match_setup}


@pytest.fixture(scope="session")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 120-tick RTS match with a fight in it (long-range marines), recorded once for the session."""
    directory = tmp_path_factory.mktemp("recorded")
    return record(directory, setup(120, unit_types={"marine": {"range": 400.0}}))


@pytest.fixture(scope="session")
def long_replay(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A 1000-tick match between random teams that never finish a fight."""
    directory = tmp_path_factory.mktemp("long")
    return record(directory, setup(1000))


def read_all(path: Path) -> dict[str, Any]:
    """Everything in a replay, read with the real mcap reader."""
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        summary = reader.get_summary()
        messages = [(channel.topic, message.log_time, message.sequence, message.data, schema)
                    for schema, channel, message in reader.iter_messages(log_time_order=False)]
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    return {"summary": summary, "messages": messages, "metadata": metadata}


def rewrite(source: Path, target: Path, *, frame: Callable[[dict[str, Any]], dict[str, Any]] | None = None,
            metadata: Callable[[str, dict[str, str]], dict[str, str]] | None = None, profile: str | None = None) -> Path:
    """Copy a replay with the real mcap writer, passing each frame and metadata record through a function
    (the header's metadata function changes its message too); `profile` replaces the file's."""
    with open(source, "rb") as f:
        reader = make_reader(f)
        profile = profile or reader.get_header().profile
        summary = reader.get_summary()
        records = list(reader.iter_messages(log_time_order=False))
        meta = [(m.name, dict(m.metadata)) for m in reader.iter_metadata()]
    with open(target, "wb") as out:
        writer = Writer(out)
        writer.start(profile=profile, library="test-rewrite")
        schema_ids = {sid: writer.register_schema(s.name, s.encoding, s.data) for sid, s in sorted(summary.schemas.items())}
        channel_ids = {cid: writer.register_channel(c.topic, c.message_encoding, schema_ids[c.schema_id], c.metadata)
                       for cid, c in sorted(summary.channels.items())}
        for name, data in meta:
            writer.add_metadata(name, metadata(name, data) if metadata else data)
        for _, channel, message in records:
            data = message.data
            if frame is not None and channel.topic == "/arena/frames":
                data = json.dumps(frame(json.loads(data))).encode()
            if metadata is not None and channel.topic == "/arena/header":  # the header's other copy
                header = from_metadata(metadata("arena", to_metadata(json.loads(data), "arena")), "arena")
                data = json.dumps(header).encode()
            writer.add_message(channel_ids[channel.id], message.log_time, data, message.publish_time, message.sequence)
        writer.finish()
    return target


@pytest.fixture
def rewrite_replay() -> Callable[..., Path]:
    return rewrite


@pytest.fixture
def read_replay() -> Callable[[Path], dict[str, Any]]:
    return read_all
