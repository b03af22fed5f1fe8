"""The replay folder as the server shows it: the listing, safe name lookups, and what the replay
routes answer (header, frames, event feed, summary and timeline), with their caches.

It reads files and nothing else: no sockets, no event loop.  The server calls it on worker
threads; tests call it directly.  Every answer is keyed by the file's name, modification time and
size, so a replay rewritten under the same name (a salvaged one) is read again.
"""

from __future__ import annotations

import re
from pathlib import Path
from stat import S_ISREG
from typing import Any

import replays
from arena.games import get_kit
from arena.games.base import ArenaError
from web_viewer.hub import client_model

REPLAY_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,200}\.mcap")
"""Used with fullmatch: `$` would let a name end in a newline."""
EVENTS_CACHED = 32
"""Replays whose event lists (and summaries) are kept, the newest asked for, so that a
long-running server's memory stays bounded (bench/README.md, "Soak")."""
FEED_EVENTS = frozenset({"death", "goal", "shot", "interception", "tackle", "forfeit", "team_fault", "game_over"})
"""The event types a replay's event feed lists."""

_FileKey = tuple[str, float, int]


def probability(value: Any) -> float | None:
    """`value` if it is a probability (a number in 0..1, not a bool), else None."""
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) and 0 <= value <= 1 else None


def _file_key(path: Path) -> _FileKey:
    stat = path.stat()
    return (path.name, stat.st_mtime, stat.st_size)


class ReplayCatalogue:
    """The replays of one folder.  `path` is the only way from a client's name to a file."""

    def __init__(self, folder: Path):
        self.folder = folder
        self._entries: dict[_FileKey, dict[str, Any]] = {}
        self._events: dict[_FileKey, list[dict[str, Any]]] = {}
        self._summaries: dict[_FileKey, dict[str, Any]] = {}
        self._damage: dict[tuple[str, int, int], str | None] = {}

    def path(self, name: str) -> Path | None:
        """The replay file of that name inside the folder, or None (never outside it).

        Links are refused: a symlink, and a hard link (a file with more than one name), which
        could be a name in the folder for a file anywhere else on the same file system."""
        if not REPLAY_NAME.fullmatch(name):
            return None
        folder = self.folder.resolve()
        candidate = folder / name
        try:
            info = candidate.lstat()
        except (OSError, ValueError):
            return None
        if not S_ISREG(info.st_mode) or info.st_nlink != 1 or candidate.resolve().parent != folder:
            return None
        return candidate

    def damage(self, path: Path) -> str | None:
        """Why a replay file must not be served (it fails a CRC check, or is no replay), or None.

        Every CRC of the file is checked once per version of it (name, mtime, size)."""
        try:
            stat = path.stat()
        except OSError as exc:
            return f"{path.name}: cannot read: {exc.strerror or exc}"
        key = (path.name, stat.st_mtime_ns, stat.st_size)
        if key not in self._damage:
            try:
                replays.check(path)
                self._damage[key] = None
            except ArenaError as exc:
                self._damage[key] = str(exc)
        return self._damage[key]

    def meta(self, path: Path) -> dict[str, Any]:
        """The header, the kit's client model, the result and the tick range."""
        with replays.open(path) as replay:
            first = replay.header.get("initial", {}).get("state", {}).get("tick", 0)
            return {"header": replay.header, "kit": client_model(replay.header), "result": replay.result,
                    "ticks": replay.ticks, "first_tick": first}

    def frames(self, path: Path, start: int, end: int) -> list[dict[str, Any]]:
        """The frames of ticks `start` to `end`, both included."""
        with replays.open(path) as replay:
            return list(replay.frames(start_tick=start, end_tick=end))

    def events(self, path: Path) -> list[dict[str, Any]]:
        """The replay's feed: its `FEED_EVENTS`, each with its tick."""
        key = _file_key(path)
        events = self._events.pop(key, None)
        if events is None:
            with replays.open(path) as replay:
                events = [{"tick": f["tick"], **e} for f in replay.frames() for e in f["events"] if e["type"] in FEED_EVENTS]
        _keep_newest(self._events, key, events)
        return events

    def summary(self, path: Path) -> dict[str, Any]:
        """A replay's summary (`Replay.summary`) and its timeline: per tick, team 0's win
        probability (null where the frames have none) and the score or units alive."""
        key = _file_key(path)
        entry = self._summaries.pop(key, None)
        if entry is None:
            with replays.open(path) as replay:
                summary = replay.summary()
                unit_teams = list(replay.header.get("unit_teams") or [])
                initial = replay.header["initial"]
                ticks = [replay.first_tick]
                try:
                    score_of = get_kit(replay.header["game"]).score
                    win_prob = [probability(initial.get("win_prob"))]
                    score = [score_of(initial["state"], unit_teams)]
                    for frame in replay.frames():
                        ticks.append(int(frame["tick"]))
                        win_prob.append(probability(frame.get("win_prob")))
                        score.append(score_of(frame["state"], unit_teams))
                except (KeyError, TypeError, ValueError) as exc:
                    raise replays.ReplayError(f"{path.name}: tick {ticks[-1]}: a frame the timeline cannot read: "
                                              f"{type(exc).__name__}: {exc}") from None
            entry = {"summary": summary, "timeline": {"ticks": ticks, "win_prob": win_prob, "score": score}}
        _keep_newest(self._summaries, key, entry)
        return entry

    def listing(self) -> list[dict[str, Any]]:
        """The replays `path` serves (no links), newest first; a file that is no readable
        replay is listed with its error.  Headers are read once per version of a file."""
        entries = []
        for path in self.folder.glob("*.mcap") if self.folder.is_dir() else []:
            if self.path(path.name) is None:
                continue
            try:
                stat = path.stat()
            except OSError:
                continue
            key = (path.name, stat.st_mtime, stat.st_size)
            entry = self._entries.get(key)
            if entry is None:
                try:
                    with replays.open(path) as replay:
                        header, result, ticks = replay.header, replay.result or {}, replay.ticks
                    entry = {"file": path.name, "size": stat.st_size, "mtime": stat.st_mtime, "game": header.get("game"),
                             "scenario": header.get("scenario"), "teams": header.get("teams"),
                             "winner": result.get("winner"), "score": result.get("score"), "ticks": ticks}
                except ArenaError as exc:
                    entry = {"file": path.name, "size": stat.st_size, "mtime": stat.st_mtime, "error": str(exc)}
                self._entries[key] = entry
            entries.append(entry)
        return sorted(entries, key=lambda e: e["mtime"], reverse=True)

    def cached_event_lists(self) -> int:
        """How many replays' event lists are cached (at most `EVENTS_CACHED`)."""
        return len(self._events)


def _keep_newest(cache: dict[_FileKey, Any], key: _FileKey, value: Any) -> None:
    """Put `value` last (the newest) and drop the oldest beyond `EVENTS_CACHED`."""
    cache[key] = value
    while len(cache) > EVENTS_CACHED:
        cache.pop(next(iter(cache)), None)
