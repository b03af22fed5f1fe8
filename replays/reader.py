"""Reading replays: `open(path) -> Replay`, with seeking through the MCAP chunk index.

Every frame holds the full state data of its tick, so every frame is a keyframe: reaching tick
9,000 of a 10,000-tick replay decodes the summary and the one chunk (one second of game time)
that holds it, and nothing before it.

Anything wrong with a file (missing, not MCAP, cut off, corrupt, not an Arena replay, recorded with
rules this Arena does not have) raises `ReplayError` with one clear line; nothing here writes.
That holds for hostile files too: every length and offset in a file is checked against the file
before anything is read or allocated, a chunk claiming more than `MAX_CHUNK_BYTES` decompressed
is refused, and every chunk's CRC is checked as it is decoded (the summary's when the file is
opened).  `Replay.check()` (and `replays.check(path)`) also checks the CRC of the whole data
section, which covers the header and the schemas as well; the server checks it before serving a
file.  A truncated or damaged file therefore gives the frames before the damage or a
`ReplayError`, never a hang or a `MemoryError`.  The header and the result are read from their
messages (`/arena/header`, `/arena/result`), which chunk CRCs protect, not from their metadata
copies, which only `check` covers.
"""

from __future__ import annotations

import builtins
import io
import json
import os
import threading
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Callable, cast

from mcap.data_stream import ReadDataStream
from mcap.records import (
    Channel,
    ChunkIndex,
    Header,
    Message,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.summary import Summary

from arena.games.base import ArenaError
from arena.match.summary import MatchSummary
from replays.mcap_wire import CHUNK_HEAD, DATA_END, FOOTER, FOOTER_HEAD, MAGIC, MESSAGE_HEAD, RECORD_HEAD, U32, U64
from replays.schema import (
    METADATA_HEADER,
    METADATA_RESULT,
    METADATA_SALVAGED,
    READABLE_FORMATS,
    TOPIC_FRAMES,
    TOPIC_HEADER,
    TOPIC_RESULT,
    from_metadata,
    ns_per_tick,
)

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard comes with mcap's usual install
    zstandard = None  # type: ignore[assignment]

_OP_SCHEMA, _OP_CHANNEL, _OP_MESSAGE, _OP_CHUNK, _OP_METADATA, _OP_DATA_END = 0x03, 0x04, 0x05, 0x06, 0x0C, 0x0F
_OP_CHUNK_INDEX, _OP_STATISTICS, _OP_METADATA_INDEX, _OP_HEADER = 0x08, 0x0B, 0x0D, 0x01
_HEADER_KEYS = ("game", "rules", "config", "teams", "seed", "initial")
_UNREAD = object()

MAX_CHUNK_BYTES = 64 * 1024 * 1024
"""The most a chunk may hold decompressed; the writer closes its chunks at 4 MiB (plus one tick)."""


class ReplayError(ArenaError):
    """A replay file that cannot be read (or a request it cannot answer): one clear line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


def _describe(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text if len(text) <= 160 else text[:157] + "..."


def records(data: bytes, start: int = 8, end: int | None = None) -> Iterator[tuple[int, int, bytes]]:
    """(offset, opcode, body) of each record of ``data[start:end]`` in order; `ValueError` at one cut off.

    Lengths are checked against the data before anything is sliced, so a damaged length field
    can end the walk but never make it read (or set aside) more than the data holds.
    """
    end = len(data) if end is None else end
    position = start
    while position < end:
        if end - position < RECORD_HEAD.size:
            raise ValueError(f"the data ends inside the record at byte {position}")
        opcode, length = RECORD_HEAD.unpack_from(data, position)
        body = position + RECORD_HEAD.size
        if length > end - body:
            raise ValueError(f"the record at byte {position} claims {length} bytes; {end - body} are left")
        yield position, opcode, data[body:body + length]
        position = body + length


# mcap's `read` methods are untyped static methods, so the table holds them as plain callables.
_RECORD_READERS: dict[int, Callable[[ReadDataStream], Any]] = {
    _OP_HEADER: Header.read, _OP_SCHEMA: Schema.read, _OP_CHANNEL: Channel.read, _OP_METADATA: Metadata.read,
    _OP_CHUNK_INDEX: ChunkIndex.read, _OP_STATISTICS: Statistics.read, _OP_METADATA_INDEX: MetadataIndex.read}


def read_record(opcode: int, body: bytes) -> Any:
    """The body of a Header, Schema, Channel, Metadata, ChunkIndex, Statistics or MetadataIndex record
    as its `mcap.records` object (read from memory: a damaged inner length cannot over-read)."""
    return _RECORD_READERS[opcode](ReadDataStream(io.BytesIO(body)))


def read_profile(data: bytes) -> str | None:
    """The profile of the Header record after the magic at the start of a file's bytes (the first
    few hundred suffice), or None when it is not there intact."""
    try:
        _, opcode, body = next(records(data))
        return read_record(opcode, body).profile if opcode == _OP_HEADER else None
    except Exception:  # cut off or damaged: no profile to name
        return None


def message(body: bytes) -> Message:
    """A Message record's body as an `mcap.records.Message`."""
    if len(body) < MESSAGE_HEAD.size:
        raise ValueError("a message record is too short")
    channel_id, sequence, log_time, publish_time = MESSAGE_HEAD.unpack_from(body, 0)
    return Message(channel_id=channel_id, sequence=sequence, log_time=log_time, publish_time=publish_time,
                   data=body[MESSAGE_HEAD.size:])


def _parse_summary(data: bytes) -> Summary:
    """The records of a summary section (read in one piece) that a `Replay` uses, as a `Summary`."""
    summary = Summary()
    for _, opcode, body in records(data, 0):
        if opcode == _OP_CHANNEL:
            channel = read_record(opcode, body)
            summary.channels[channel.id] = channel
        elif opcode == _OP_CHUNK_INDEX:
            summary.chunk_indexes.append(read_record(opcode, body))
        elif opcode == _OP_METADATA_INDEX:
            summary.metadata_indexes.append(read_record(opcode, body))
        elif opcode == _OP_STATISTICS:
            summary.statistics = read_record(opcode, body)
    return summary


_DECOMPRESSORS = threading.local()


def decode_chunk(compression: str, payload: bytes, uncompressed_size: int, uncompressed_crc: int) -> bytes:
    """A chunk's records, decompressed and CRC-checked; raises `ValueError` on any damage.

    The size a zstd frame declares must be the chunk's own, and at most `MAX_CHUNK_BYTES`, before
    any memory is set aside for it (a flipped bit there would otherwise ask for terabytes).
    """
    if not 0 <= uncompressed_size <= MAX_CHUNK_BYTES:
        raise ValueError(f"a chunk claims {uncompressed_size} bytes decompressed (at most {MAX_CHUNK_BYTES})")
    if compression == "zstd":
        if zstandard is None:  # pragma: no cover
            raise ValueError("the zstandard package is needed to read zstd chunks")
        try:
            declared = zstandard.frame_content_size(payload)
            if declared not in (-1, uncompressed_size):
                raise ValueError(f"a chunk's zstd frame declares {declared} bytes, the chunk {uncompressed_size}")
            decompressor = getattr(_DECOMPRESSORS, "zstd", None)
            if decompressor is None:  # one per thread: a decompressor is not safe to share
                decompressor = _DECOMPRESSORS.zstd = zstandard.ZstdDecompressor()
            data = decompressor.decompress(payload, max_output_size=uncompressed_size)
        except zstandard.ZstdError as exc:
            raise ValueError(f"a chunk does not decompress: {exc}") from None
    elif compression == "":
        data = payload
    else:
        raise ValueError(f"unsupported chunk compression {compression[:20]!r}")
    if len(data) != uncompressed_size:
        raise ValueError(f"a chunk decompresses to {len(data)} bytes, not {uncompressed_size}")
    if uncompressed_crc and zlib.crc32(data) != uncompressed_crc:
        raise ValueError("a chunk fails its CRC check")
    return data


def chunk_records(data: bytes) -> Iterator[Message | Schema | Channel]:
    """The messages (and any schemas and channels) of a decoded chunk, in file order."""
    for _, opcode, body in records(data, 0):
        if opcode == _OP_MESSAGE:
            yield message(body)
        elif opcode in (_OP_SCHEMA, _OP_CHANNEL):
            yield read_record(opcode, body)


def parse_chunk(body: bytes) -> tuple[int, int, bytes]:
    """A Chunk record's body -> (message start time, message end time, its decoded records)."""
    if len(body) < CHUNK_HEAD.size + 8:
        raise ValueError("a chunk record is too short")
    start_time, end_time, size, crc, name_length = CHUNK_HEAD.unpack_from(body, 0)
    at = CHUNK_HEAD.size
    if name_length > len(body) - at - 8:
        raise ValueError("a chunk's compression name runs past the chunk")
    compression = body[at:at + name_length].decode("utf-8", "replace")
    at += name_length
    (payload_length,) = U64.unpack_from(body, at)
    at += 8
    if payload_length != len(body) - at:
        raise ValueError("a chunk's payload length does not match its record")
    return start_time, end_time, decode_chunk(compression, body[at:], size, crc)


def open(path: str | os.PathLike[str]) -> Replay:
    """Open a replay file for reading (raises `ReplayError` on anything wrong with it)."""
    return Replay(path)


class Replay:
    """A finished replay: `header`, `result`, `ticks`, and frames and states by tick."""

    def __init__(self, path: str | os.PathLike[str]):
        self.path = Path(path)
        try:
            self._file = builtins.open(self.path, "rb")
        except FileNotFoundError:
            raise ReplayError(f"{self.path}: no such file") from None
        except IsADirectoryError:
            raise ReplayError(f"{self.path}: is a directory, not a replay file") from None
        except OSError as exc:
            raise ReplayError(f"{self.path}: cannot open: {_describe(exc)}") from None
        try:
            self._load()
        except (ReplayError, MemoryError):
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise ReplayError(f"{self.path}: not a valid replay: {_describe(exc)}") from None

    # -- opening -------------------------------------------------------------------------------
    def _load(self) -> None:
        f = self._file
        self.size = os.fstat(f.fileno()).st_size
        start = f.read(256)
        if start[:8] != MAGIC:
            raise ReplayError(f"{self.path}: not an MCAP file (an Arena replay is an .mcap file)")
        self.format = read_profile(start)
        """The file's replay format (its MCAP profile), one of `READABLE_FORMATS`."""
        f.seek(max(0, self.size - 8))
        footer_size = FOOTER.size
        if self.size < 8 + footer_size + 8 or f.read(8) != MAGIC:
            raise ReplayError(f"{self.path}: incomplete replay (it ends before the MCAP footer: the writer was "
                              f"interrupted); `arena replay salvage {self.path}` keeps its complete ticks")
        f.seek(self.size - 8 - footer_size)
        opcode, length, summary_start, summary_offset_start, crc = FOOTER.unpack(f.read(footer_size))
        footer_at = self.size - 8 - footer_size
        if opcode != 0x02 or length != 20 or not (0 < summary_start <= footer_at):
            raise ReplayError(f"{self.path}: corrupt replay (bad MCAP footer, or no summary section)")
        f.seek(summary_start)
        summary = f.read(footer_at - summary_start)
        if crc != 0:
            actual = zlib.crc32(summary)
            actual = zlib.crc32(FOOTER_HEAD.pack(0x02, 20, summary_start, summary_offset_start), actual)
            if actual != crc:
                raise ReplayError(f"{self.path}: corrupt replay (the summary section fails its CRC check)")
        end = summary_offset_start if summary_start < summary_offset_start <= footer_at else footer_at
        summary_obj = _parse_summary(summary[: end - summary_start])
        self._summary = summary_obj
        self._data_end = summary_start
        """Where the data section (and the DataEnd record closing it) ends: every chunk and metadata
        record lies before it."""
        topics = {channel.topic: channel.id for channel in summary_obj.channels.values()}
        metadata: dict[str, dict[str, str]] = {}
        for index in summary_obj.metadata_indexes:
            record = read_record(_OP_METADATA, self._record_at(index.offset, index.length, _OP_METADATA))
            metadata.setdefault(record.name, record.metadata)
        self._metadata = metadata
        self._topics = topics
        # The header and the result are read from their messages, which chunk CRCs protect; their
        # metadata copies (for other MCAP tools) are the fallback.
        raw_header = self._message_data(TOPIC_HEADER, last=False)
        if (raw_header is None and METADATA_HEADER not in metadata) or TOPIC_FRAMES not in topics:
            raise ReplayError(f"{self.path}: an MCAP file, but not an Arena replay (no arena header or frames)")
        if self.format not in READABLE_FORMATS:
            raise ReplayError(f"{self.path}: replay format {self.format!r} is not one this Arena reads "
                              f"({', '.join(READABLE_FORMATS)}); a newer Arena may have written it")
        try:
            header = json.loads(raw_header) if raw_header is not None else from_metadata(metadata[METADATA_HEADER],
                                                                                         METADATA_HEADER)
        except ValueError as exc:
            raise ReplayError(f"{self.path}: corrupt replay header: {_describe(exc)}") from None
        if not isinstance(header, dict):
            raise ReplayError(f"{self.path}: corrupt replay header (not a JSON object)")
        missing = [k for k in _HEADER_KEYS if k not in header]
        if missing or not isinstance(header.get("rules"), str) or not isinstance(header.get("initial"), dict):
            raise ReplayError(f"{self.path}: corrupt replay header (missing {', '.join(missing) or 'rules'})")
        self.header: dict[str, Any] = header
        self.game = _game_for(header["rules"], self.path)
        try:
            self.config = self.game.config_from_data(header["config"])
            self._initial = self.game.state_from_data(self.config, header["initial"]["state"])
        except ArenaError as exc:
            raise ReplayError(f"{self.path}: the replay's config or initial state does not fit "
                              f"{header['rules']}: {_describe(exc)}") from None
        self.first_tick: int = self.game.tick(self._initial)
        self.ns_per_tick = ns_per_tick(header.get("ticks_per_second"))
        self._frames_channel = topics[TOPIC_FRAMES]
        last = None
        for chunk in summary_obj.chunk_indexes:
            if self._frames_channel in chunk.message_index_offsets or not chunk.message_index_offsets:
                last = chunk.message_end_time if last is None else max(last, chunk.message_end_time)
        self.ticks: int = max(self.first_tick, last // self.ns_per_tick) if last is not None else self.first_tick
        """The last tick in the file."""
        stats = summary_obj.statistics
        self.frame_count: int = stats.channel_message_counts.get(self._frames_channel, 0) if stats else 0
        self._result: Any = _UNREAD
        self.salvaged: dict[str, Any] | None = None
        if METADATA_SALVAGED in metadata:
            try:
                self.salvaged = {k: json.loads(v) for k, v in metadata[METADATA_SALVAGED].items()}
            except ValueError:
                self.salvaged = dict(metadata[METADATA_SALVAGED])

    @property
    def result(self) -> dict[str, Any] | None:
        """The match's result; None in a file whose match did not finish (read on first use)."""
        if self._result is _UNREAD:
            try:
                raw = self._message_data(TOPIC_RESULT, last=True)
                if raw is not None:
                    result = json.loads(raw)
                elif METADATA_RESULT in self._metadata:
                    result = from_metadata(self._metadata[METADATA_RESULT], METADATA_RESULT)
                else:
                    result = None
            except (ReplayError, MemoryError):
                raise
            except Exception as exc:
                raise ReplayError(f"{self.path}: corrupt replay result: {_describe(exc)}") from None
            if result is not None and not isinstance(result, dict):
                raise ReplayError(f"{self.path}: corrupt replay result (not a JSON object)")
            self._result = result
        return cast("dict[str, Any] | None", self._result)

    def _message_data(self, topic: str, last: bool) -> bytes | None:
        """The first (or last) message of a topic, from the one chunk that holds it; None if none does."""
        channel = self._topics.get(topic)
        chunks = [c for c in self._summary.chunk_indexes if channel is not None and channel in c.message_index_offsets]
        if not chunks:
            return None
        if last:
            chunk = max(chunks, key=lambda c: (c.message_end_time, c.chunk_start_offset))
        else:
            chunk = min(chunks, key=lambda c: (c.message_start_time, c.chunk_start_offset))
        messages = [m for m in self._chunk_records(chunk) if isinstance(m, Message) and m.channel_id == channel]
        if not messages:
            raise ValueError(f"the chunk index promises a {topic} message that its chunk does not hold")
        return (max if last else min)(messages, key=lambda m: m.log_time).data

    # -- reading -------------------------------------------------------------------------------
    def frames(self, start_tick: int | None = None, end_tick: int | None = None) -> Iterator[dict[str, Any]]:
        """The frames from `start_tick` to `end_tick`, both inclusive (default: all), in tick order."""
        if end_tick is not None and (end_tick < 0 or (start_tick is not None and end_tick < start_tick)):
            return
        start = None if start_tick is None else max(0, int(start_tick)) * self.ns_per_tick
        end = None if end_tick is None else int(end_tick) * self.ns_per_tick
        channel = self._frames_channel
        chunks = sorted((c for c in self._summary.chunk_indexes
                         if (channel in c.message_index_offsets or not c.message_index_offsets)
                         and (start is None or c.message_end_time >= start)
                         and (end is None or c.message_start_time <= end)),
                        key=lambda c: (c.message_start_time, c.chunk_start_offset))
        try:
            for group in _overlapping(chunks):
                messages = [m for c in group for m in self._chunk_records(c)
                            if isinstance(m, Message) and m.channel_id == channel
                            and (start is None or m.log_time >= start) and (end is None or m.log_time <= end)]
                messages.sort(key=lambda m: m.log_time)
                for message in messages:
                    frame = json.loads(message.data)
                    if not isinstance(frame, dict) or "state" not in frame:
                        raise ReplayError(f"{self.path}: corrupt replay data: a frame at "
                                          f"{message.log_time} ns is not a frame object")
                    yield frame
        except (ReplayError, MemoryError):
            raise
        except Exception as exc:
            raise ReplayError(f"{self.path}: corrupt replay data: {_describe(exc)}") from None

    def check(self) -> None:
        """Check the CRC of the whole data section (header, schemas, every chunk); `ReplayError` if damaged.

        This reads the whole file (`open` checks the summary's CRC, and `frames` each chunk's as it
        decodes it).  A file whose writer left the data section's CRC out (zero) has every chunk
        decoded instead.
        """
        try:
            (crc,) = U32.unpack(self._record_at(self._data_end - DATA_END.size, DATA_END.size, _OP_DATA_END))
            if crc:
                f, remaining, actual = self._file, self._data_end - DATA_END.size, 0
                f.seek(0)
                while remaining > 0:
                    block = f.read(min(remaining, 1 << 20))
                    if not block:
                        raise ValueError("the file ended while reading it")
                    actual = zlib.crc32(block, actual)
                    remaining -= len(block)
                if actual != crc:
                    raise ReplayError(f"{self.path}: corrupt replay (the data section fails its CRC check)")
            else:
                for chunk in self._summary.chunk_indexes:
                    for _ in self._chunk_records(chunk):
                        pass
        except (ReplayError, MemoryError):
            raise
        except Exception as exc:
            raise ReplayError(f"{self.path}: corrupt replay data: {_describe(exc)}") from None

    def _record_at(self, offset: int, length: int, opcode: int) -> bytes:
        """The body of the record of `opcode` that an index places at `offset` (`length` bytes in all)."""
        if not (8 <= offset and RECORD_HEAD.size <= length and offset + length <= self._data_end):
            raise ValueError(f"an index points outside the data section (offset {offset}, length {length})")
        self._file.seek(offset)
        record = self._file.read(length)
        if len(record) != length:
            raise ValueError("the file ended inside a record")
        found, body_length = RECORD_HEAD.unpack_from(record, 0)
        if found != opcode or body_length != length - RECORD_HEAD.size:
            raise ValueError(f"an index points at no record of its kind (offset {offset})")
        return record[RECORD_HEAD.size:]

    def _chunk_records(self, index: ChunkIndex) -> Iterator[Message | Schema | Channel]:
        _, _, data = parse_chunk(self._record_at(index.chunk_start_offset, index.chunk_length, _OP_CHUNK))
        return chunk_records(data)

    def frame_at(self, tick: int) -> dict[str, Any]:
        """The frame of one tick (after the first: the first tick's state is in the header)."""
        for frame in self.frames(tick, tick):
            if frame.get("tick") == tick:
                return frame
        raise ReplayError(f"{self.path}: tick {tick} is not in this replay (it has ticks "
                          f"{self.first_tick}..{self.ticks})")

    def state_data_at(self, tick: int) -> dict[str, Any]:
        """The state data (as `state_to_data` gives it) at `tick`."""
        if tick == self.first_tick:
            state: dict[str, Any] = self.header["initial"]["state"]
        else:
            state = self.frame_at(tick)["state"]
        return state

    def state_at(self, tick: int) -> Any:
        """The game state object at `tick` (the first tick's comes from the header)."""
        if tick == self.first_tick:
            return self._initial
        data = self.frame_at(tick).get("state")
        try:
            return self.game.state_from_data(self.config, data)
        except (ArenaError, AttributeError, IndexError, KeyError, TypeError, ValueError) as exc:
            raise ReplayError(f"{self.path}: tick {tick}: corrupt state: {_describe(exc)}") from None

    def initial_state(self) -> Any:
        return self._initial

    def info(self) -> dict[str, Any]:
        """A summary of the file as plain data (what `arena replay info` prints)."""
        h = self.header
        return {
            "path": str(self.path),
            "size": self.size,
            "game": h.get("game"),
            "rules": h.get("rules"),
            "scenario": h.get("scenario"),
            "teams": h.get("teams"),
            "seed": h.get("seed"),
            "software": h.get("software"),
            "start_time": h.get("start_time"),
            "ticks_per_second": h.get("ticks_per_second"),
            "first_tick": self.first_tick,
            "last_tick": self.ticks,
            "frames": self.frame_count,
            "bytes_per_tick": round(self.size / self.frame_count, 1) if self.frame_count else None,
            "forked_from": h.get("forked_from"),
            "complete": self.result is not None,
            "salvaged": self.salvaged,
            "result": self.result,
            "win_prob": _probability(h["initial"].get("win_prob")),
        }

    def summary(self) -> dict[str, Any]:
        """The match's statistics and turning points (`arena.match.summary`), folded from the
        frames (not taken from the result: a salvaged or old file has none there, and the frames
        are what the hashes vouch for).  Turning points are None without a win probability in
        every frame (a file older than arena-replay/3, a scenario without a model); a `ReplayError`
        if the frames are damaged or their events do not fit the game."""
        folded = MatchSummary(self.game, self.config, self._initial, _probability(self.header["initial"].get("win_prob")))
        tick: Any = self.first_tick
        try:
            for frame in self.frames():
                tick, events = frame.get("tick"), frame.get("events")
                if not isinstance(tick, int) or not isinstance(events, list):
                    raise ReplayError(f"{self.path}: corrupt replay data: a frame without a tick or events")
                folded.add(tick, events, _probability(frame.get("win_prob")))
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as exc:
            raise ReplayError(f"{self.path}: tick {tick}: events the statistics cannot read: {_describe(exc)}") from None
        return folded.finish()

    # -- lifetime ------------------------------------------------------------------------------
    def close(self) -> None:
        f = getattr(self, "_file", None)
        if f is not None:
            f.close()

    def __enter__(self) -> Replay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<Replay {self.path.name} {self.header.get('rules')} ticks {self.first_tick}..{self.ticks}>"


def _probability(value: Any) -> float | None:
    """A recorded win probability, or None for an absent or damaged one."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and 0.0 <= value <= 1.0:
        return float(value)
    return None


def check(path: str | os.PathLike[str]) -> None:
    """Open a replay and check every CRC in it (see `Replay.check`); raises `ReplayError` if damaged."""
    with open(path) as replay:
        replay.check()


def _overlapping(chunks: list[ChunkIndex]) -> Iterator[list[ChunkIndex]]:
    """Chunks sorted by start time, in groups whose time ranges overlap (each chunk alone, in a
    file written in tick order), so that merging a group's messages gives log-time order."""
    group: list[ChunkIndex] = []
    group_end = 0
    for chunk in chunks:
        if group and chunk.message_start_time > group_end:
            yield group
            group = []
        group_end = max(group_end, chunk.message_end_time) if group else chunk.message_end_time
        group.append(chunk)
    if group:
        yield group


def _game_for(rules: str, path: Path) -> Any:
    from arena.games import list_games

    games = {g.rules_id: g for g in list_games()}
    if rules not in games:
        have = ", ".join(sorted(games)) or "none"
        raise ReplayError(f"{path}: replay was recorded with rules {rules}, which this Arena does not have "
                          f"(it has {have})")
    return games[rules]
