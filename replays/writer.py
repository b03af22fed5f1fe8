"""Writing replays: `ReplayWriter`, the match sink (the file's encoding is `replays.mcap_file`,
its name and publishing `replays.naming`).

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

import functools
import os
from pathlib import Path
from typing import IO, Any, Callable

from arena.json_bytes import json_bytes
from arena.match.loop import TickRecord

from replays.foxglove import log_messages, scene_builder, win_prob_message
from replays.mcap_file import McapFile, channel_record, schema_record
from replays.naming import publish, replay_name, unique_stem
from replays.schema import (
    CHANNELS,
    METADATA_HEADER,
    METADATA_RESULT,
    TOPIC_FRAMES,
    TOPIC_HEADER,
    TOPIC_LOG,
    TOPIC_RESULT,
    TOPIC_SCENE,
    TOPIC_WIN_PROB,
    ns_per_tick,
    schema_bytes,
    ticks_per_game_second,
    to_metadata,
)

MAX_CHUNK_BYTES = 4 * 1024 * 1024
"""A chunk is closed early (at a tick boundary) when it grows past this."""

REALTIME_SCENE_HZ = 10.0
HEADLESS_SCENE_HZ = 2.0
"""Default Foxglove scene rates, per second of game time (headless: 10 ticks per second)."""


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
        schemas.append(schema_record(len(schemas) + 1, title, "jsonschema", encoded))
        ids[topic] = len(channels) + 1
        channels.append(channel_record(ids[topic], len(schemas), topic, "json", ()))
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
        self._win_prob_channel = channels[TOPIC_WIN_PROB]
        mcap.add_metadata(METADATA_HEADER, metadata)
        t = self.first_tick * self._ns
        mcap.add_message(channels[TOPIC_HEADER], t, json_bytes(header), self.first_tick)
        if self._scene is not None:
            self._write_scene(self.first_tick, header["initial"]["state"])
        win_prob = header["initial"].get("win_prob")
        if win_prob is not None:
            mcap.add_message(self._win_prob_channel, t, win_prob_message(self.first_tick, win_prob), self.first_tick)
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
            win_prob = frame.get("win_prob")
            if win_prob is not None:
                mcap.add_message(self._win_prob_channel, t, win_prob_message(tick, win_prob), tick)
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
