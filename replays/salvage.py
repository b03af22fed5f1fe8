"""Salvage: turn a partial replay (a killed writer's ``*.mcap.part``) into a valid replay.

The partial file is read record by record (`replays.reader.records`, which checks every length
against the file), decompressing and CRC-checking every chunk (`replays.reader.parse_chunk`), and
checking the data section's CRC if the file got that far, up to the first record that is cut off
or damaged.  Everything before it is kept: the header, and every frame of an unbroken run of
ticks with the scene and log messages of those ticks.  The header and the result are taken from
their messages, which chunk CRCs protect, when those survive (a partial file has no CRC over its
metadata records); the header metadata record, written before any chunk, is the fallback.  A
complete new file (summary and chunk index included, so it seeks like any replay) is written
beside it, read back and checked, and only then published under the final name (never replacing
a file); the ``.part`` file is removed after that.
"""

from __future__ import annotations

import builtins
import json
import os
import struct
import time
import zlib
from pathlib import Path
from typing import Any

from mcap.opcode import Opcode
from mcap.records import Channel, Message, Metadata, Schema

from replays.mcap_wire import MAGIC
from replays.reader import (
    ReplayError,
    _describe,
    _game_for,
    chunk_records,
    message,
    parse_chunk,
    read_profile,
    read_record,
)
from replays.reader import open as open_replay
from replays.reader import records as walk
from replays.schema import (
    METADATA_HEADER,
    METADATA_RESULT,
    METADATA_SALVAGED,
    READABLE_FORMATS,
    REPLAY_FORMAT,
    TOPIC_FRAMES,
    TOPIC_HEADER,
    TOPIC_RESULT,
    from_metadata,
    ns_per_tick,
    ticks_per_game_second,
    to_metadata,
)
from replays.mcap_file import McapFile
from replays.naming import publish


def _output_for(source: Path) -> Path:
    name = source.name
    if name.endswith(".mcap.part"):
        return source.with_name(name[: -len(".part")])
    if name.endswith(".mcap"):
        return source.with_name(name[: -len(".mcap")] + ".salvaged.mcap")
    return source.with_name(name + ".salvaged.mcap")


def _read_records(path: Path) -> tuple[list[Any], bool, str | None, str | None]:
    """Every intact record of a (possibly cut) MCAP file; whether its footer was reached; why it
    stopped; its profile."""
    found: list[Any] = []
    try:
        f = builtins.open(path, "rb")
    except FileNotFoundError:
        raise ReplayError(f"{path}: no such file") from None
    except OSError as exc:
        raise ReplayError(f"{path}: cannot open: {_describe(exc)}") from None
    with f:
        data = f.read()  # a partial file is a few MiB
    if data[:8] != MAGIC:
        raise ReplayError(f"{path}: not an MCAP file (nothing to salvage)")
    profile = read_profile(data[:256])
    complete, stopped = False, None
    try:
        for offset, opcode, body in walk(data):
            if opcode == Opcode.CHUNK:
                found += list(chunk_records(parse_chunk(body)[2]))
            elif opcode == Opcode.MESSAGE:
                found.append(message(body))
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL, Opcode.METADATA):
                found.append(read_record(opcode, body))
            elif opcode == Opcode.DATA_END:
                (crc,) = struct.unpack_from("<I", body)
                if crc and zlib.crc32(data[:offset]) != crc:
                    raise ValueError("the data section fails its CRC check")
            elif opcode == Opcode.FOOTER:
                complete = True
                break
    except MemoryError:
        raise
    except Exception as exc:  # a cut-off or damaged record: keep what came before it
        stopped = _describe(exc)
    return found, complete, stopped, profile


def _result_of(record: Message | None) -> dict[str, Any] | None:
    try:
        result = json.loads(record.data) if record is not None else None
    except ValueError:
        return None
    return result if isinstance(result, dict) else None


def salvage(path: str | os.PathLike[str], *, output: str | os.PathLike[str] | None = None,
            remove_partial: bool = True) -> dict[str, Any]:
    """Rebuild `path` into a valid replay of its complete ticks; returns what it did.

    The output is ``X.mcap`` for ``X.mcap.part`` (``X.salvaged.mcap`` for any other name, or
    `output`); an existing file is never replaced (a ``-2`` ... suffix is added).  The source is
    removed afterwards only when it is a ``.part`` file and `remove_partial`.
    """
    source = Path(path)
    records, complete, stopped, profile = _read_records(source)
    if profile is not None and profile not in READABLE_FORMATS:
        raise ReplayError(f"{source}: cannot salvage: replay format {profile!r} is not one this Arena reads "
                          f"({', '.join(READABLE_FORMATS)})")
    schemas = {r.id: r for r in records if isinstance(r, Schema)}
    channels = {r.id: r for r in records if isinstance(r, Channel)}
    metadata: dict[str, dict[str, str]] = {}
    for r in records:
        if isinstance(r, Metadata):
            metadata.setdefault(r.name, r.metadata)
    messages = [r for r in records if isinstance(r, Message) and r.channel_id in channels]
    topic_of = {cid: ch.topic for cid, ch in channels.items()}

    header: dict[str, Any] | None = None
    try:
        first = next((m for m in messages if topic_of[m.channel_id] == TOPIC_HEADER), None)
        if first is not None:
            header = json.loads(first.data)
            if isinstance(header, dict):
                metadata[METADATA_HEADER] = to_metadata(header, METADATA_HEADER)
        elif METADATA_HEADER in metadata:
            header = from_metadata(metadata[METADATA_HEADER], METADATA_HEADER)
    except ValueError as exc:
        raise ReplayError(f"{source}: cannot salvage: its header is damaged ({_describe(exc)})") from None
    if not isinstance(header, dict) or "rules" not in header or "initial" not in header:
        raise ReplayError(f"{source}: nothing to salvage: the file ends before the match header")
    game = _game_for(str(header["rules"]), source)
    try:
        config = game.config_from_data(header["config"])
        first_tick = game.tick(game.state_from_data(config, header["initial"]["state"]))
    except Exception as exc:
        raise ReplayError(f"{source}: cannot salvage: its header does not fit {header['rules']}: {_describe(exc)}") from None
    ns = ns_per_tick(header.get("ticks_per_second"))

    # The unbroken run of frames first_tick+1, first_tick+2, ... is what is kept.
    last_tick = first_tick
    run: set[int] = set()
    for m in messages:
        if topic_of[m.channel_id] != TOPIC_FRAMES:
            continue
        try:
            tick = json.loads(m.data)["tick"]
        except (ValueError, KeyError, TypeError):
            break
        if tick != last_tick + 1 or m.log_time != tick * ns:
            break
        last_tick = tick
        run.add(id(m))
    limit = last_tick * ns
    kept = [m for m in messages
            if id(m) in run or (topic_of[m.channel_id] != TOPIC_FRAMES and m.log_time <= limit)]
    result = _result_of(next((m for m in kept if topic_of[m.channel_id] == TOPIC_RESULT), None))
    has_result = result is not None
    ticks_kept = last_tick - first_tick

    target = Path(output) if output is not None else _output_for(source)
    if output is not None and target.exists():
        raise ReplayError(f"{target}: already exists; salvage never overwrites a file")
    temp = target.with_name(f".{target.name}.{os.getpid()}.salvaging")
    try:
        with builtins.open(temp, "xb") as out:
            mcap = McapFile(out, profile=profile or REPLAY_FORMAT)
            schema_ids = {sid: mcap.add_schema(s.name, s.encoding, s.data) for sid, s in sorted(schemas.items())}
            channel_ids = {cid: mcap.add_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0), c.metadata)
                           for cid, c in sorted(channels.items())}
            mcap.add_metadata(METADATA_HEADER, metadata[METADATA_HEADER])
            every = ticks_per_game_second(header.get("ticks_per_second")) * ns
            flushed_at = None
            for m in kept:
                if flushed_at is None:
                    flushed_at = m.log_time
                elif m.log_time - flushed_at >= every and topic_of[m.channel_id] == TOPIC_FRAMES:
                    mcap.flush_chunk()
                    flushed_at = m.log_time
                mcap.add_message(channel_ids[m.channel_id], m.log_time, m.data, m.sequence)
            mcap.flush_chunk()
            if result is not None:
                mcap.add_metadata(METADATA_RESULT, to_metadata(result, METADATA_RESULT))
            mcap.add_metadata(METADATA_SALVAGED, {
                "source": json.dumps(source.name),
                "ticks_kept": json.dumps(ticks_kept),
                "first_tick": json.dumps(first_tick),
                "last_tick": json.dumps(last_tick),
                "source_complete": json.dumps(complete),
            })
            mcap.finish()
        # Trust nothing: read the new file back before publishing it.
        with open_replay(temp) as check:
            if check.frame_count != ticks_kept or check.ticks != last_tick:
                raise ReplayError(f"{source}: salvage check failed: wrote {check.frame_count} frames to tick "
                                  f"{check.ticks}, expected {ticks_kept} to tick {last_tick}")
            if ticks_kept:
                check.frame_at(last_tick)
        final = publish(temp, target)
    except BaseException:
        if temp.exists():
            temp.unlink()
        raise
    removed = False
    if remove_partial and source.name.endswith(".part") and source.resolve() != final.resolve():
        source.unlink()
        removed = True
    return {
        "source": str(source),
        "output": str(final),
        "ticks_kept": ticks_kept,
        "first_tick": first_tick,
        "last_tick": last_tick,
        "source_complete": complete,
        "has_result": has_result,
        "stopped_at": None if complete else (stopped or "end of file"),
        "removed_partial": removed,
    }


def salvage_dir(directory: str | os.PathLike[str], *, older_than_s: float = 0.0) -> list[dict[str, Any]]:
    """Salvage every ``*.mcap.part`` in `directory` (the server calls this at start).

    Returns one report per file: `salvage`'s, or ``{"source": ..., "error": ...}`` for a file that
    could not be salvaged (it is left in place).  Files modified less than `older_than_s` seconds
    ago are skipped (a writer may still own them), and so are links, symbolic or hard (a file
    with more than one name): a link could point anywhere, and its salvage would copy what it
    points at into the folder.
    """
    folder = Path(directory)
    if not folder.is_dir():
        return []
    reports: list[dict[str, Any]] = []
    now = time.time()
    for part in sorted(folder.glob("*.mcap.part")):
        if part.is_symlink():
            reports.append({"source": str(part), "error": f"{part}: a symlink (left alone)"})
            continue
        try:
            if part.stat().st_nlink != 1:
                reports.append({"source": str(part), "error": f"{part}: a hard link (left alone)"})
                continue
            if older_than_s and now - part.stat().st_mtime < older_than_s:
                continue
            reports.append(salvage(part))
        except ReplayError as exc:
            reports.append({"source": str(part), "error": str(exc)})
        except OSError as exc:
            reports.append({"source": str(part), "error": f"{part}: {_describe(exc)}"})
    return reports
