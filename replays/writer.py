"""Writing replays: `ReplayWriter`, the match sink, over `McapFile`, a lean MCAP encoder.

`McapFile` writes standard MCAP.  It packs every record itself with `struct`, because the stock
`mcap.writer.Writer` and its record classes cost many times as much per message and per record
(bench/README.md, "Replays"); the records every file starts with are packed once per process.  Layout:
magic, header, then the schemas, channels and the header metadata *outside* chunks (so that a file
cut anywhere after its first kilobytes still names its channels and holds its match header), then
zstd chunks each followed by its message indexes, then the summary (schemas, channels, statistics,
chunk and metadata indexes, summary offsets) and the footer.  Every CRC of the format is written:
each chunk's, the summary's and the data section's (so that damage anywhere before the summary,
the header and schemas included, is found).  The tests read every file back with the real `mcap`
reader, and a test checks every record and index against the `mcap` package's record classes.
Compression and writing (which release the GIL) can run on a helper thread.

`ReplayWriter` closes a chunk (and flushes it to the OS) once per second of game time, so a killed
process loses at most that much; it writes ``<name>.mcap.part`` and renames it to ``<name>.mcap``
when the match is finished.  Inside a tick it only keeps the loop's `TickRecord`: the frame
(state data and hash) is built, encoded and written with its chunk's other frames at the
chunk's flush, unless another sink built it already: the record keeps its frame and the
frame's JSON, so a live match's stream and the file share one encoding.  A frame costs no
validation and no copy (unless its `decision_ms` must go), and what a file's start costs once
per config (the config object, the Foxglove scene templates) is cached per process, so a
tournament's matches pay it once.
"""

from __future__ import annotations

import datetime as _dt
import errno
import functools
import os
import queue
import re
import struct
import threading
import weakref
import zlib
from pathlib import Path
from typing import IO, Any, Callable

from mcap.opcode import Opcode

from arena.json_bytes import json_bytes
from arena.match.loop import TickRecord

from replays.foxglove import log_messages, scene_builder
from replays.mcap_wire import CHUNK_HEAD, MAGIC
from replays.schema import (
    CHANNELS,
    METADATA_HEADER,
    METADATA_RESULT,
    REPLAY_FORMAT,
    TOPIC_FRAMES,
    TOPIC_HEADER,
    TOPIC_LOG,
    TOPIC_RESULT,
    TOPIC_SCENE,
    ns_per_tick,
    schema_bytes,
    ticks_per_game_second,
    to_metadata,
)

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard comes with mcap's usual install
    zstandard = None  # type: ignore[assignment]

_MESSAGE = struct.Struct("<BQHIQQ")
"""A Message record's opcode, length, channel id, sequence, log time and publish time."""
_MESSAGE_OVERHEAD = 2 + 4 + 8 + 8
_MESSAGE_OPCODE = int(Opcode.MESSAGE)
_RECORD_HEAD = struct.Struct("<BQ")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")
_INDEX_ENTRY = struct.Struct("<HQ")
"""A (channel id, u64) pair of a chunk index's offsets or the statistics' message counts."""
_STATISTICS_HEAD = struct.Struct("<QHIIIIQQ")
LIBRARY = "arena-replays/1"
MAX_CHUNK_BYTES = 4 * 1024 * 1024
"""A chunk is closed early (at a tick boundary) when it grows past this."""

# -- packing records (the layouts are the MCAP spec's; the tests read every file with the real
# `mcap` reader, CRCs checked) ---------------------------------------------------------------------


def _record(opcode: int, body: bytes) -> bytes:
    return _RECORD_HEAD.pack(opcode, len(body)) + body


def _string(text: str) -> bytes:
    data = text.encode()
    return _U32.pack(len(data)) + data


def _string_map(items: dict[str, str]) -> bytes:
    body = b"".join([_string(k) + _string(v) for k, v in items.items()])
    return _U32.pack(len(body)) + body


def _index_map(items: dict[int, int]) -> bytes:
    """A map<uint16, uint64> (its byte length first)."""
    return _U32.pack(10 * len(items)) + b"".join([_INDEX_ENTRY.pack(k, v) for k, v in items.items()])


@functools.lru_cache(maxsize=64)
def _header_record(profile: str, library: str) -> bytes:
    return _record(Opcode.HEADER, _string(profile) + _string(library))


@functools.lru_cache(maxsize=64)
def _schema_record(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(Opcode.SCHEMA, struct.pack("<H", schema_id) + _string(name) + _string(encoding)
                   + _U32.pack(len(data)) + data)


@functools.lru_cache(maxsize=64)
def _channel_record(channel_id: int, schema_id: int, topic: str, message_encoding: str,
                    metadata: tuple[tuple[str, str], ...]) -> bytes:
    return _record(Opcode.CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                   + _string(message_encoding) + _string_map(dict(metadata)))


REALTIME_SCENE_HZ = 10.0
HEADLESS_SCENE_HZ = 2.0
"""Default Foxglove scene rates, per second of game time (headless: 10 ticks per second)."""

def _worker(jobs: queue.Queue[Any], errors: list[BaseException]) -> None:
    """The background writer: runs (fn, args) jobs in order until it gets None."""
    while True:
        job = jobs.get()
        try:
            if job is None:
                return
            if not errors:
                fn, args = job
                fn(*args)
        except BaseException as exc:  # surfaced to the match thread at its next call
            errors.append(exc)
        finally:
            jobs.task_done()


class McapFile:
    """A minimal, fast MCAP writer: schemas/channels/metadata outside chunks, zstd chunks, a full summary.

    With `background=True`, compressing a chunk and writing it (the work that releases the GIL)
    run on a helper thread, in order; `flush` first waits for the previous flush to be on disk, so
    at most one chunk is ever in flight.  A failure there is raised by the next call here.
    """

    def __init__(self, stream: IO[bytes], *, profile: str = REPLAY_FORMAT, compression_level: int = 1,
                 background: bool = False):
        self._stream = stream
        self._offset = 0
        self._data_crc = 0
        """The CRC-32 of every byte written so far (all of them belong to the data section until `finish`)."""
        # The summary's records, packed as they come.
        self._schema_records: list[bytes] = []
        self._channel_records: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._chunk_indexes: list[bytes] = []
        self._message_counts: dict[int, int] = {}
        self._message_count = 0
        self._start_time: int | None = None
        self._end_time = 0
        self._compression_level = compression_level
        self._jobs: queue.Queue[Any] | None = None
        self._errors: list[BaseException] = []
        if background:
            self._jobs = queue.Queue()
            threading.Thread(target=_worker, args=(self._jobs, self._errors), name="replay-writer",
                             daemon=True).start()
            weakref.finalize(self, self._jobs.put, None)
        self._reset_chunk()
        self._write(MAGIC + _header_record(profile, LIBRARY))

    # -- running work inline or on the helper thread --------------------------------------------
    def _do(self, fn: Any, *args: Any) -> None:
        if self._errors:
            raise self._errors[0]
        if self._jobs is None:
            fn(*args)
        else:
            self._jobs.put((fn, args))

    def wait(self) -> None:
        """Block until everything handed to the helper thread is written (and raise its error)."""
        if self._jobs is not None:
            self._jobs.join()
        if self._errors:
            raise self._errors[0]

    def close(self) -> None:
        """Stop the helper thread (after the work it has); the stream stays open."""
        if self._jobs is not None:
            jobs, self._jobs = self._jobs, None
            jobs.put(None)
            jobs.join()

    def _write(self, data: bytes) -> None:
        self._do(self._write_now, data)

    def _write_now(self, data: bytes) -> None:
        self._stream.write(data)
        self._offset += len(data)
        self._data_crc = zlib.crc32(data, self._data_crc)

    def _reset_chunk(self) -> None:
        self._parts: list[bytes] = []
        self._chunk_bytes = 0
        self._chunk_start = 0
        self._chunk_end = 0
        self._chunk_messages: dict[int, list[int]] = {}

    # -- the data section ----------------------------------------------------------------------
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        schema_id = len(self._schema_records) + 1
        record = _schema_record(schema_id, name, encoding, bytes(data))
        self._schema_records.append(record)
        self._write(record)
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        channel_id = len(self._channel_records) + 1
        record = _channel_record(channel_id, schema_id, topic, message_encoding, tuple((metadata or {}).items()))
        self._channel_records.append(record)
        self._write(record)
        return channel_id

    @property
    def schema_count(self) -> int:
        return len(self._schema_records)

    @property
    def channel_count(self) -> int:
        return len(self._channel_records)

    def add_packed(self, schemas: tuple[bytes, ...], channels: tuple[bytes, ...]) -> None:
        """Add schema and channel records packed beforehand (their ids must follow on from this file's)."""
        self._schema_records += schemas
        self._channel_records += channels
        self._write(b"".join(schemas + channels))

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record, written outside chunks (the open chunk is closed first)."""
        if self._parts:
            self.flush_chunk()
        record = _record(Opcode.METADATA, _string(name) + _string_map({k: data[k] for k in sorted(data)}))
        self._do(self._write_metadata, name, record)

    def _write_metadata(self, name: str, record: bytes) -> None:
        self._metadata_indexes.append(_record(Opcode.METADATA_INDEX, _U64.pack(self._offset) + _U64.pack(len(record))
                                              + _string(name)))
        self._write_now(record)

    def add_message(self, channel_id: int, log_time: int, data: bytes, sequence: int = 0) -> None:
        """Add a message to the open chunk (publish time = log time)."""
        if not self._parts or log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        index = self._chunk_messages.get(channel_id)
        if index is None:
            index = self._chunk_messages[channel_id] = []
        index += (log_time, self._chunk_bytes)
        head = _MESSAGE.pack(_MESSAGE_OPCODE, _MESSAGE_OVERHEAD + len(data), channel_id, sequence & 0xFFFFFFFF,
                             log_time, log_time)
        self._parts += (head, data)
        self._chunk_bytes += 31 + len(data)

    @property
    def chunk_bytes(self) -> int:
        """Uncompressed bytes in the open chunk."""
        return self._chunk_bytes

    def flush_chunk(self) -> None:
        """Close the open chunk (if it holds any message): it is written with its message indexes."""
        if not self._parts:
            return
        self._do(self._write_chunk, self._parts, self._chunk_start, self._chunk_end, self._chunk_messages)
        self._reset_chunk()

    def _write_chunk(self, parts: list[bytes], start: int, end: int, messages: dict[int, list[int]]) -> None:
        data = b"".join(parts)
        compressor = _compressor(self._compression_level)  # this thread's: the helper thread has its own
        if compressor is not None:
            compression, payload = b"zstd", compressor.compress(data)
        else:  # pragma: no cover
            compression, payload = b"", data
        body = CHUNK_HEAD.pack(start, end, len(data), zlib.crc32(data), len(compression))
        tail = compression + _U64.pack(len(payload))
        chunk_length = 9 + len(body) + len(tail) + len(payload)
        chunk_offset = self._offset
        blobs = [_RECORD_HEAD.pack(Opcode.CHUNK, chunk_length - 9), body, tail, payload]
        position = chunk_offset + chunk_length
        index_start = position
        offsets: dict[int, int] = {}
        counts = self._message_counts
        for channel_id in sorted(messages):
            flat = messages[channel_id]
            n = len(flat) // 2
            record = struct.pack(f"<BQHI{2 * n}Q", Opcode.MESSAGE_INDEX, 6 + 16 * n, channel_id, 16 * n, *flat)
            blobs.append(record)
            offsets[channel_id] = position
            position += len(record)
            counts[channel_id] = counts.get(channel_id, 0) + n
            self._message_count += n
        self._write_now(b"".join(blobs))
        self._chunk_indexes.append(_record(Opcode.CHUNK_INDEX, b"".join([
            struct.pack("<QQQQ", start, end, chunk_offset, chunk_length), _index_map(offsets),
            _U64.pack(position - index_start), _U32.pack(len(compression)), compression,
            struct.pack("<QQ", len(payload), len(data))])))
        if self._start_time is None or start < self._start_time:
            self._start_time = start
        if end > self._end_time:
            self._end_time = end

    def flush(self, after: Any = None) -> None:
        """Close the open chunk and hand everything to the OS (then call `after`, e.g. an fsync).

        In the background mode this first waits for the previous flush to complete, so that a
        crash never loses more than the chunk being written and the one being filled.
        """
        self.wait()
        self.flush_chunk()
        self._do(self._flush_now, after)

    def flush_written(self) -> None:
        """Hand what is written so far to the OS, leaving the open chunk open."""
        self._do(self._flush_now, None)

    def _flush_now(self, after: Any) -> None:
        self._stream.flush()
        if after is not None:
            after()

    # -- the end -------------------------------------------------------------------------------
    def finish(self) -> None:
        """Write the summary and the footer; the file is then complete (the stream stays open)."""
        self.flush_chunk()
        self.wait()
        self.close()
        self._write(_record(Opcode.DATA_END, _U32.pack(self._data_crc)))
        summary_start = self._offset
        statistics = _record(Opcode.STATISTICS, _STATISTICS_HEAD.pack(
            self._message_count, len(self._schema_records), len(self._channel_records), 0,
            len(self._metadata_indexes), len(self._chunk_indexes), self._start_time or 0, self._end_time)
            + _index_map({k: self._message_counts[k] for k in sorted(self._message_counts)}))
        groups = ((Opcode.SCHEMA, self._schema_records), (Opcode.CHANNEL, self._channel_records),
                  (Opcode.STATISTICS, [statistics]), (Opcode.CHUNK_INDEX, self._chunk_indexes),
                  (Opcode.METADATA_INDEX, self._metadata_indexes))
        parts: list[bytes] = []
        offsets: list[bytes] = []
        position = summary_start
        for opcode, records in groups:
            if not records:
                continue
            group = b"".join(records)
            parts.append(group)
            offsets.append(_record(Opcode.SUMMARY_OFFSET, struct.pack("<BQQ", opcode, position, len(group))))
            position += len(group)
        summary_offset_start = position
        summary = b"".join(parts + offsets)
        footer_head = struct.pack("<BQQQ", Opcode.FOOTER, 8 + 8 + 4, summary_start if summary else 0,
                                  summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        # Past the data section: no data CRC to keep, so the summary goes straight to the stream.
        self._stream.write(summary)
        self._stream.write(footer_head + _U32.pack(crc) + MAGIC)
        self._stream.flush()


_compressors = threading.local()
_FAST_HASH_LOG = 12
"""The hash table of the fast zstd levels, in bits: a replay's chunks hold a second of game time
(kilobytes), and zstd's default for them (2^14 entries, 64 KiB, which a match's other work has
pushed out of the caches by the next chunk) costs more than it gains; the files are as small."""


def _compressor(level: int) -> Any:
    """This thread's zstd compressor for `level` (a new one costs about as much as compressing a chunk)."""
    if zstandard is None:  # pragma: no cover - zstandard comes with mcap's usual install
        return None
    cache = _compressors.__dict__.setdefault("by_level", {})
    compressor = cache.get(level)
    if compressor is None:
        params = zstandard.ZstdCompressionParameters.from_level(level)
        if params.strategy <= 2:  # fast and dfast: levels up to 3 and the negative ones
            params = zstandard.ZstdCompressionParameters.from_level(
                level, hash_log=min(params.hash_log, _FAST_HASH_LOG), chain_log=min(params.chain_log, _FAST_HASH_LOG))
        compressor = cache[level] = zstandard.ZstdCompressor(compression_params=params)
    return compressor


@functools.cache
def _encoded_schemas() -> tuple[tuple[str, str, bytes], ...]:
    """(topic, schema title, schema bytes) of every channel, encoded once per process."""
    return tuple((topic, schema["title"], schema_bytes(schema)) for topic, schema in CHANNELS)


@functools.cache
def _replay_channels() -> tuple[tuple[bytes, ...], tuple[bytes, ...], dict[str, int]]:
    """The schema and channel records of a replay (for a file with none yet), packed once per process."""
    schemas: list[bytes] = []
    channels: list[bytes] = []
    ids: dict[str, int] = {}
    for topic, title, encoded in _encoded_schemas():
        schemas.append(_schema_record(len(schemas) + 1, title, "jsonschema", encoded))
        ids[topic] = len(channels) + 1
        channels.append(_channel_record(ids[topic], len(schemas), topic, "json", ()))
    return tuple(schemas), tuple(channels), ids


def start_channels(mcap: McapFile) -> dict[str, int]:
    """Register every replay schema and channel (always in the same order); topic -> channel id."""
    if mcap.schema_count or mcap.channel_count:
        ids = {}
        for topic, title, encoded in _encoded_schemas():
            schema_id = mcap.add_schema(title, "jsonschema", encoded)
            ids[topic] = mcap.add_channel(topic, "json", schema_id)
        return ids
    schemas, channels, ids = _replay_channels()
    mcap.add_packed(schemas, channels)
    return dict(ids)


# -- naming ------------------------------------------------------------------------------------

def slug(text: str, limit: int = 24) -> str:
    """A short, filename-safe form of a team spec, scenario or game name."""
    return _slug(str(text), limit)


@functools.lru_cache(maxsize=256)
def _slug(text: str, limit: int) -> str:
    text = re.sub(r"[^A-Za-z0-9_.]+", "-", text).strip("-.")
    text = re.sub(r"-{2,}", "-", text)
    return text[:limit].rstrip("-.") or "x"


def _compact_time(start_time: Any) -> str:
    return _compact_time_of(str(start_time) if start_time else "")


@functools.lru_cache(maxsize=256)
def _compact_time_of(start_time: str) -> str:
    try:
        moment = _dt.datetime.fromisoformat(str(start_time))
        if moment.tzinfo is not None:
            moment = moment.astimezone(_dt.UTC)
            return moment.strftime("%Y%m%dT%H%M%SZ")
        return moment.strftime("%Y%m%dT%H%M%S")
    except (TypeError, ValueError):
        return slug(str(start_time), 20) if start_time else "notime"


def _scenario_name(scenario: Any) -> str:
    text = str(scenario or "default")
    if text.endswith(".toml") or "/" in text or "\\" in text:
        text = re.split(r"[/\\]", text)[-1]
        text = text.removesuffix(".toml")
    return text


def replay_name(header: dict[str, Any]) -> str:
    """``<time>_<game>_<scenario>_<team0>-vs-<team1>_seed<seed>`` (time first, so names sort by date)."""
    teams = list(header.get("teams") or ["team0", "team1"])
    name = "_".join([
        _compact_time(header.get("start_time")),
        slug(header.get("game") or "game", 12),
        slug(_scenario_name(header.get("scenario")), 20),
        f"{slug(teams[0])}-vs-{slug(teams[1])}",
        f"seed{header.get('seed', 0)}",
    ])
    if header.get("forked_from"):
        name += f"_fork{header['forked_from'].get('tick', '')}"
    return name


def _taken(directory: str | os.PathLike[str], stem: str) -> bool:
    base = os.path.join(directory, stem)
    return os.path.exists(base + ".mcap") or os.path.exists(base + ".mcap.part")


def unique_stem(directory: str | os.PathLike[str], stem: str) -> str:
    """`stem`, or `stem-2`, `stem-3`, ... : the first that names neither a replay nor a partial one."""
    if not _taken(directory, stem):
        return stem
    n = 2
    while _taken(directory, f"{stem}-{n}"):
        n += 1
    return f"{stem}-{n}"


def publish(part: str | os.PathLike[str], final: str | os.PathLike[str]) -> Path:
    """Move a finished ``.part`` file to its final name without ever replacing an existing file."""
    final = os.fspath(final)
    stem = final.removesuffix(".mcap")
    target = final
    n = 1
    while True:
        try:
            os.link(part, target)
        except FileExistsError:
            n += 1
            target = f"{stem}-{n}.mcap"
            continue
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.EXDEV, errno.ENOTSUP, errno.EOPNOTSUPP, errno.EMLINK):
                raise
            # A filesystem without hard links: rename after checking (racy, but never silent).
            while os.path.exists(target):
                n += 1
                target = f"{stem}-{n}.mcap"
            os.replace(part, target)
            return Path(target)
        os.unlink(part)
        return Path(target)


# -- the sink ----------------------------------------------------------------------------------

_CONFIGS: dict[tuple[str, str], Any] = {}
"""(rules, canonical config JSON) -> config object (immutable): a process's matches share a few configs."""
_SCENES: dict[tuple[Any, ...], Any] = {}
"""(rules, canonical config JSON, initial state keys, unit teams) -> scene function, or None."""
_MAX_CACHED = 64


def _cached(cache: dict[Any, Any], key: Any, make: Any) -> Any:
    try:
        return cache[key]
    except KeyError:
        value = make()
        if len(cache) >= _MAX_CACHED:
            cache.clear()
        cache[key] = value
        return value


_TIMING_STATS = ("seconds", "engine_seconds", "team_seconds")
_TIMING_TEAM_STATS = ("decision_ms_mean", "decision_ms_max", "bank_left_s")


def strip_timings(result: dict[str, Any]) -> dict[str, Any]:
    """The result without wall-clock measurements (so the same match gives the same bytes)."""
    out = {k: v for k, v in result.items() if k not in ("replay", "sink_errors", "timing")}
    stats = out.get("stats")
    if isinstance(stats, dict):
        stats = {k: v for k, v in stats.items() if k not in _TIMING_STATS}
        teams = stats.get("teams")
        if isinstance(teams, list):
            stats["teams"] = [{k: v for k, v in t.items() if k not in _TIMING_TEAM_STATS} if isinstance(t, dict) else t
                              for t in teams]
        out["stats"] = stats
    return out


class ReplayWriter:
    """A match sink writing one MCAP replay into `directory`.

    The file is named from the header (see `replay_name`; `name=` overrides the stem) and never
    replaces an existing file.  By default wall-clock figures (the result's ``"timing"``, and
    `decision_ms` in frames from loops that send it) are left out so that the same match gives
    byte-identical files; `timings=True` keeps them.  Foxglove scenes are written `scene_hz` times per second of game
    time, and always at the first and the last tick.  The default, None, is 10 Hz for a real-time
    match and 2 Hz (every 5th tick) for a headless one, where a scene every tick would cost about
    as much as the rest of the recording (see bench/replays.py); `scene_hz=0` writes none.
    `events_as_log=False` skips the foxglove.Log messages.  `background=True` compresses and writes
    chunks on a helper thread: it only pays on a machine with an idle core (with every core busy,
    as in a tournament, the thread's GIL hand-offs cost more than they save), so it is off by
    default.  `finish` returns ``{"replay": path}``.
    """

    def __init__(self, directory: str | os.PathLike[str], *, name: str | None = None, timings: bool = False,
                 scene_hz: float | None = None, events_as_log: bool = True, compression_level: int = 1,
                 fsync: bool = False, background: bool = False):
        self.directory = Path(directory)
        self.background = background
        self.name = name
        self.timings = timings
        self.scene_hz = scene_hz
        self.events_as_log = events_as_log
        self.compression_level = compression_level
        self.fsync = fsync
        self.path: Path | None = None
        """The final path (``.mcap``) once finished; `part_path` while writing."""
        self.part_path: Path | None = None
        self.ticks_written = 0
        self._file: IO[bytes] | None = None
        self._mcap: McapFile | None = None
        self._last_frame: dict[str, Any] | None = None
        """The newest frame written (its state is the last scene's)."""
        self._pending: list[TickRecord | dict[str, Any]] = []
        """Ticks not written yet (records, or frames as they are stored): they go into the chunk
        that is flushed next."""
        self._last_scene_tick = -1

    # -- Sink ----------------------------------------------------------------------------------
    def start(self, header: dict[str, Any]) -> None:
        from arena.games import get_game

        self.header = header
        self.game = get_game(header["rules"])
        self._ns = ns_per_tick(header.get("ticks_per_second"))
        per_second = ticks_per_game_second(header.get("ticks_per_second"))
        self._flush_every = per_second
        hz = self.scene_hz
        if hz is None:
            hz = REALTIME_SCENE_HZ if header.get("ticks_per_second") else HEADLESS_SCENE_HZ
        self._scene_every = max(1, int(round(per_second / hz))) if hz > 0 else 0
        metadata = to_metadata(header, METADATA_HEADER)
        game, rules, initial = self.game, self.game.rules_id, header["initial"]["state"]
        config = _cached(_CONFIGS, (rules, metadata["config"]), lambda: game.config_from_data(header["config"]))
        self.first_tick = int(header["initial"]["tick"])
        self._scene: Callable[[int, int, dict[str, Any]], bytes | None] | None = None
        if self._scene_every:
            # The scene's templates depend on the config (and the shape of the state data) alone.
            key = (rules, metadata["config"], tuple(initial), metadata.get("unit_teams"))
            self._scene = _cached(_SCENES, key, lambda: scene_builder(game, header, config))
        self._log_name = f"arena.{self.game.name}"

        directory = os.fspath(self.directory)
        if not os.path.isdir(directory):
            os.makedirs(directory, exist_ok=True)
        stem = self.name or replay_name(header)
        while True:
            stem = unique_stem(directory, stem)
            part = os.path.join(directory, f"{stem}.mcap.part")
            try:
                self._file = open(part, "xb")
            except FileExistsError:
                continue  # another writer took the name between the check and the open
            break
        self.part_path = Path(part)
        self._final = os.path.join(directory, f"{stem}.mcap")
        mcap = self._mcap = McapFile(self._file, compression_level=self.compression_level,
                                     background=self.background)
        channels = self._channels = start_channels(mcap)
        self._frames_channel = channels[TOPIC_FRAMES]
        self._log_channel = channels[TOPIC_LOG] if self.events_as_log else 0
        mcap.add_metadata(METADATA_HEADER, metadata)
        t = self.first_tick * self._ns
        mcap.add_message(channels[TOPIC_HEADER], t, json_bytes(header), self.first_tick)
        if self._scene is not None:
            self._write_scene(self.first_tick, header["initial"]["state"])
        # The header message and the first scene go into the first second's chunk (a chunk of
        # their own would cost a second compression and write per file); what is written is
        # handed to the OS now, so that a process killed before that chunk leaves the header's
        # metadata record: salvage makes it a replay of no tick.
        self._last_flush_tick = self.first_tick
        mcap.flush_written()

    def take_tick(self, record: TickRecord) -> None:
        # Ticks wait until their chunk is due, then their frames are built (unless another sink
        # built them already), encoded and written in one go: the code and data of all that
        # stay in the caches for the whole batch instead of being evicted by the engine and the
        # teams between ticks.  A killed process loses no more for it: the chunk they go into is
        # only flushed then anyway.
        if self._mcap is None:
            return
        self._hold(record, record.tick)

    def frame(self, frame: dict[str, Any]) -> None:
        """Take a frame made elsewhere (a loop of another kind, a test): as `take_tick`, frame built."""
        if self._mcap is None:
            return
        stored = frame if self.timings or "decision_ms" not in frame else {
            k: v for k, v in frame.items() if k != "decision_ms"}
        self._hold(stored, frame["tick"])

    def _hold(self, item: TickRecord | dict[str, Any], tick: int) -> None:
        self._pending.append(item)
        self.ticks_written += 1
        if tick - self._last_flush_tick >= self._flush_every:
            self._write_pending()
            self._last_flush_tick = tick
            self._flush()

    def _write_pending(self) -> None:
        """Write the ticks waiting for their chunk: frames, scenes and log lines."""
        mcap, frames_channel, log, ns = self._mcap, self._frames_channel, self._log_channel, self._ns
        assert mcap is not None, "ticks are held only while the file is open"
        frame = None
        for item in self._pending:
            if isinstance(item, TickRecord):
                frame, data = item.frame(), item.frame_json()
            else:
                frame, data = item, json_bytes(item)
            tick = frame["tick"]
            t = tick * ns
            mcap.add_message(frames_channel, t, data, tick)
            if self._scene is not None and tick % self._scene_every == 0:
                self._write_scene(tick, frame["state"])
            events = frame["events"]
            if events and log:
                for message in log_messages(t, tick, events, self._log_name):
                    mcap.add_message(log, t, message, tick)
            if mcap.chunk_bytes > MAX_CHUNK_BYTES:
                self._flush()
        if frame is not None:
            self._last_frame = frame
        self._pending.clear()

    def finish(self, result: dict[str, Any]) -> dict[str, Any] | None:
        mcap = self._mcap
        if mcap is None:
            return None
        self._write_pending()
        last = self._last_frame
        tick = last["tick"] if last is not None else self.first_tick
        if self._scene is not None and last is not None and self._last_scene_tick != tick:
            self._write_scene(tick, last["state"])
        stored = dict(result) if self.timings else strip_timings(result)
        stored.pop("replay", None)
        mcap.add_message(self._channels[TOPIC_RESULT], tick * self._ns, json_bytes(stored), tick)
        mcap.flush_chunk()
        mcap.add_metadata(METADATA_RESULT, to_metadata(stored, METADATA_RESULT))
        mcap.finish()
        self._close_file()
        assert self.part_path is not None
        self.path = publish(self.part_path, self._final)
        self._mcap = None
        return {"replay": str(self.path)}

    # -- helpers -------------------------------------------------------------------------------
    def _write_scene(self, tick: int, state: dict[str, Any]) -> None:
        assert self._scene is not None and self._mcap is not None
        data = self._scene(tick, tick * self._ns, state)
        if data is not None:
            self._mcap.add_message(self._channels[TOPIC_SCENE], tick * self._ns, data, tick)
            self._last_scene_tick = tick

    def _flush(self) -> None:
        file, mcap = self._file, self._mcap
        assert file is not None and mcap is not None
        mcap.flush(after=(lambda: os.fsync(file.fileno())) if self.fsync else None)

    def _close_file(self) -> None:
        if self._file is not None:
            if self.fsync:
                os.fsync(self._file.fileno())
            self._file.close()
            self._file = None

    def abort(self) -> None:
        """Stop writing, leaving the ``.part`` file as it is (for `replays.salvage`)."""
        if self._mcap is not None:
            try:
                self._write_pending()
                self._mcap.flush()
                self._mcap.wait()
            finally:
                self._mcap.close()
                self._close_file()
                self._mcap = None
