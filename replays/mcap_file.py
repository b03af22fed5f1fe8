"""`McapFile`, a lean MCAP encoder: it packs every record itself with `struct`.

The stock `mcap.writer.Writer` and its record classes cost many times as much per message and per
record (bench/README.md, "Replays"); the records every file starts with are packed once per
process.  Layout: magic, header, then the schemas, channels and the header metadata *outside*
chunks (so that a file cut anywhere after its first kilobytes still names its channels and holds
its match header), then zstd chunks each followed by its message indexes, then the summary
(schemas, channels, statistics, chunk and metadata indexes, summary offsets) and the footer.
Every CRC of the format is written: each chunk's, the summary's and the data section's (so that
damage anywhere before the summary, the header and schemas included, is found).  Compression and
writing (which release the GIL) can run on a helper thread.
"""

from __future__ import annotations

import functools
import queue
import struct
import threading
import weakref
import zlib
from typing import IO, Any

from mcap.opcode import Opcode

from replays.mcap_wire import (
    CHUNK_HEAD,
    FOOTER_HEAD,
    INDEX_ENTRY,
    MAGIC,
    MESSAGE_OVERHEAD,
    MESSAGE_RECORD_HEAD,
    RECORD_HEAD,
    STATISTICS_HEAD,
    U32,
    U64,
)
from replays.schema import REPLAY_FORMAT

try:
    import zstandard
except ImportError:  # pragma: no cover - zstandard comes with mcap's usual install
    zstandard = None  # type: ignore[assignment]

LIBRARY = "arena-replays/1"
_MESSAGE_OPCODE = int(Opcode.MESSAGE)

# -- packing records (the layouts are the MCAP spec's; the tests read every file with the real
# `mcap` reader, CRCs checked) ---------------------------------------------------------------------


def _record(opcode: int, body: bytes) -> bytes:
    return RECORD_HEAD.pack(opcode, len(body)) + body


def _string(text: str) -> bytes:
    data = text.encode()
    return U32.pack(len(data)) + data


def _string_map(items: dict[str, str]) -> bytes:
    body = b"".join([_string(k) + _string(v) for k, v in items.items()])
    return U32.pack(len(body)) + body


def _index_map(items: dict[int, int]) -> bytes:
    """A map<uint16, uint64> (its byte length first)."""
    return U32.pack(10 * len(items)) + b"".join([INDEX_ENTRY.pack(k, v) for k, v in items.items()])


@functools.lru_cache(maxsize=64)
def _header_record(profile: str, library: str) -> bytes:
    return _record(Opcode.HEADER, _string(profile) + _string(library))


@functools.lru_cache(maxsize=64)
def schema_record(schema_id: int, name: str, encoding: str, data: bytes) -> bytes:
    return _record(Opcode.SCHEMA, struct.pack("<H", schema_id) + _string(name) + _string(encoding)
                   + U32.pack(len(data)) + data)


@functools.lru_cache(maxsize=64)
def channel_record(channel_id: int, schema_id: int, topic: str, message_encoding: str,
                    metadata: tuple[tuple[str, str], ...]) -> bytes:
    return _record(Opcode.CHANNEL, struct.pack("<HH", channel_id, schema_id) + _string(topic)
                   + _string(message_encoding) + _string_map(dict(metadata)))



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
        record = schema_record(schema_id, name, encoding, bytes(data))
        self._schema_records.append(record)
        self._write(record)
        return schema_id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: dict[str, str] | None = None) -> int:
        channel_id = len(self._channel_records) + 1
        record = channel_record(channel_id, schema_id, topic, message_encoding, tuple((metadata or {}).items()))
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
        self._metadata_indexes.append(_record(Opcode.METADATA_INDEX, U64.pack(self._offset) + U64.pack(len(record))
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
        head = MESSAGE_RECORD_HEAD.pack(_MESSAGE_OPCODE, MESSAGE_OVERHEAD + len(data), channel_id, sequence & 0xFFFFFFFF,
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
        tail = compression + U64.pack(len(payload))
        chunk_length = 9 + len(body) + len(tail) + len(payload)
        chunk_offset = self._offset
        blobs = [RECORD_HEAD.pack(Opcode.CHUNK, chunk_length - 9), body, tail, payload]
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
            U64.pack(position - index_start), U32.pack(len(compression)), compression,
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
        self._write(_record(Opcode.DATA_END, U32.pack(self._data_crc)))
        summary_start = self._offset
        statistics = _record(Opcode.STATISTICS, STATISTICS_HEAD.pack(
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
        footer_head = FOOTER_HEAD.pack(Opcode.FOOTER, 8 + 8 + 4, summary_start if summary else 0,
                                  summary_offset_start)
        crc = zlib.crc32(footer_head, zlib.crc32(summary))
        # Past the data section: no data CRC to keep, so the summary goes straight to the stream.
        self._stream.write(summary)
        self._stream.write(footer_head + U32.pack(crc) + MAGIC)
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

