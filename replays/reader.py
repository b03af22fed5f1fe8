"""Reading replays: `open(path) -> Replay`, with seeking through the MCAP chunk index.

Every frame holds the full state data of its tick, so every frame is a keyframe: reaching tick
9,000 of a 10,000-tick replay decodes the summary and the one chunk (one second of game time)
that holds it, and nothing before it.

Anything wrong with a file (missing, not MCAP, cut off, corrupt, not an Arena replay, recorded with
rules this Arena does not have) raises `ReplayError` with one clear line; nothing here writes.
"""

from __future__ import annotations

import builtins
import inspect
import io
import json
import os
import struct
import zlib
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from mcap.reader import SeekingReader
from mcap.records import (
    AttachmentIndex,
    Channel,
    ChunkIndex,
    MetadataIndex,
    Schema,
    Statistics,
)
from mcap.stream_reader import StreamReader
from mcap.summary import Summary

from arena.games.base import ArenaError
from replays.schema import (
    METADATA_HEADER,
    METADATA_RESULT,
    METADATA_SALVAGED,
    TOPIC_FRAMES,
    from_metadata,
    ns_per_tick,
)

MAGIC = b"\x89MCAP0\r\n"
_FOOTER = struct.Struct("<BQQQI")
"""A Footer record: opcode, length (20), summary start, summary offset start, summary CRC."""
_HEADER_KEYS = ("game", "rules", "config", "teams", "seed", "initial")


class ReplayError(ArenaError):
    """A replay file that cannot be read (or a request it cannot answer): one clear line."""

    def __init__(self, message: str):
        super().__init__(" ".join(str(message).split()))


def _describe(exc: BaseException) -> str:
    text = str(exc) or type(exc).__name__
    text = " ".join(text.split())
    return text if len(text) <= 160 else text[:157] + "..."


def _parse_summary(data: bytes) -> Summary:
    """The records of a summary section (read in one piece) as an `mcap.summary.Summary`."""
    summary = Summary()
    for record in StreamReader(io.BytesIO(data + _FOOTER.pack(0x02, 20, 0, 0, 0) + MAGIC), skip_magic=True).records:
        if isinstance(record, Schema):
            summary.schemas[record.id] = record
        elif isinstance(record, Channel):
            summary.channels[record.id] = record
        elif isinstance(record, ChunkIndex):
            summary.chunk_indexes.append(record)
        elif isinstance(record, MetadataIndex):
            summary.metadata_indexes.append(record)
        elif isinstance(record, AttachmentIndex):
            summary.attachment_indexes.append(record)
        elif isinstance(record, Statistics):
            summary.statistics = record
    return summary


class _Reader(SeekingReader):
    """The stock seeking reader, given the summary section parsed from one read (not field by field)."""

    def __init__(self, stream: Any, summary: Summary):
        super().__init__(stream, validate_crcs=True)
        self._arena_summary = summary

    def get_summary(self) -> Summary:  # type: ignore[override]
        return self._arena_summary


_NEW_BOUNDS = "starting_at" in inspect.signature(SeekingReader.iter_messages).parameters
"""mcap >= 1.6 names time bounds starting_at / ending_at; older versions start_time / end_time."""


def _time_bounds(start: int | None, end_inclusive: int | None) -> dict[str, int]:
    bounds: dict[str, int] = {}
    if _NEW_BOUNDS:
        if start is not None:
            bounds["starting_at"] = start
        if end_inclusive is not None:
            bounds["ending_at"] = end_inclusive
    else:  # pragma: no cover - older mcap
        if start is not None:
            bounds["start_time"] = start
        if end_inclusive is not None:
            bounds["end_time"] = end_inclusive + 1
    return bounds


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
        except ReplayError:
            self.close()
            raise
        except Exception as exc:
            self.close()
            raise ReplayError(f"{self.path}: not a valid replay: {_describe(exc)}") from None

    # -- opening -------------------------------------------------------------------------------
    def _load(self) -> None:
        f = self._file
        self.size = os.fstat(f.fileno()).st_size
        if f.read(8) != MAGIC:
            raise ReplayError(f"{self.path}: not an MCAP file (an Arena replay is an .mcap file)")
        f.seek(max(0, self.size - 8))
        footer_size = _FOOTER.size
        if self.size < 8 + footer_size + 8 or f.read(8) != MAGIC:
            raise ReplayError(f"{self.path}: incomplete replay (it ends before the MCAP footer: the writer was "
                              f"interrupted); `arena replay salvage {self.path}` keeps its complete ticks")
        f.seek(self.size - 8 - footer_size)
        opcode, length, summary_start, summary_offset_start, crc = _FOOTER.unpack(f.read(footer_size))
        footer_at = self.size - 8 - footer_size
        if opcode != 0x02 or length != 20 or not (0 < summary_start <= footer_at):
            raise ReplayError(f"{self.path}: corrupt replay (bad MCAP footer, or no summary section)")
        f.seek(summary_start)
        summary = f.read(footer_at - summary_start)
        if crc != 0:
            actual = zlib.crc32(summary)
            actual = zlib.crc32(struct.pack("<BQQQ", 0x02, 20, summary_start, summary_offset_start), actual)
            if actual != crc:
                raise ReplayError(f"{self.path}: corrupt replay (the summary section fails its CRC check)")
        end = summary_offset_start if summary_start < summary_offset_start <= footer_at else footer_at
        summary_obj = _parse_summary(summary[: end - summary_start])
        f.seek(0)
        self._reader = _Reader(f, summary_obj)
        self._summary = summary_obj
        topics = {channel.topic: channel.id for channel in summary_obj.channels.values()}
        metadata: dict[str, dict[str, str]] = {}
        for record in self._reader.iter_metadata():
            metadata.setdefault(record.name, record.metadata)
        if METADATA_HEADER not in metadata or TOPIC_FRAMES not in topics:
            raise ReplayError(f"{self.path}: an MCAP file, but not an Arena replay (no arena header or frames)")
        try:
            header = from_metadata(metadata[METADATA_HEADER], METADATA_HEADER)
        except ValueError as exc:
            raise ReplayError(f"{self.path}: corrupt replay header: {_describe(exc)}") from None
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
        self.result: dict[str, Any] | None = None
        if METADATA_RESULT in metadata:
            try:
                self.result = from_metadata(metadata[METADATA_RESULT], METADATA_RESULT)
            except ValueError as exc:
                raise ReplayError(f"{self.path}: corrupt replay result: {_describe(exc)}") from None
        self.salvaged: dict[str, Any] | None = None
        if METADATA_SALVAGED in metadata:
            try:
                self.salvaged = {k: json.loads(v) for k, v in metadata[METADATA_SALVAGED].items()}
            except ValueError:
                self.salvaged = dict(metadata[METADATA_SALVAGED])

    # -- reading -------------------------------------------------------------------------------
    def frames(self, start_tick: int | None = None, end_tick: int | None = None) -> Iterator[dict[str, Any]]:
        """The frames from `start_tick` to `end_tick`, both inclusive (default: all), in tick order."""
        if end_tick is not None and (end_tick < 0 or (start_tick is not None and end_tick < start_tick)):
            return
        bounds = _time_bounds(None if start_tick is None else max(0, int(start_tick)) * self.ns_per_tick,
                              None if end_tick is None else int(end_tick) * self.ns_per_tick)
        try:
            for _, _, message in self._reader.iter_messages(topics=[TOPIC_FRAMES], **bounds):
                yield json.loads(message.data)
        except ReplayError:
            raise
        except Exception as exc:
            raise ReplayError(f"{self.path}: corrupt replay data: {_describe(exc)}") from None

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
            return self.header["initial"]["state"]
        return self.frame_at(tick)["state"]

    def state_at(self, tick: int) -> Any:
        """The game state object at `tick` (the first tick's comes from the header)."""
        if tick == self.first_tick:
            return self._initial
        data = self.frame_at(tick)["state"]
        try:
            return self.game.state_from_data(self.config, data)
        except ArenaError as exc:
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
        }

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


def _game_for(rules: str, path: Path) -> Any:
    from arena.games import list_games

    games = {g.rules_id: g for g in list_games()}
    if rules not in games:
        have = ", ".join(sorted(games)) or "none"
        raise ReplayError(f"{path}: replay was recorded with rules {rules}, which this Arena does not have "
                          f"(it has {have})")
    return games[rules]
