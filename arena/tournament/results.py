"""The results file: one JSON line per finished match, appended and fsynced as each match ends.

A process killed at any moment (kill -9, power loss after the fsync) leaves every line it had
appended, plus at most one torn last line; `read_results` ignores a torn last line and
`ResultsFile` cuts it off before appending, so a resumed tournament continues the same file.
A match's line is written only once its replay is finished, so the file never links a partial
replay.  Resuming = the plan's matches minus the ids present here.

A line (a "record"):

    {"id": "m0007", "index": 7, "round": 0, "teams": ["scripted", "random"],     # side 0, side 1
     "specs": ["scripted", "random(seed=3)"], "seed": 123..., "winner": "scripted" | null,
     "winner_side": 0 | 1 | null, "score": [3, 1], "ticks": 400, "end_reason": "max_ticks",
     "forfeit": null | {"team": 1, "reason": "..."}, "replay": "replays/m0007_....mcap",
     "failed": null | "worker crashed: ...", "attempts": 1, "stats": {...}, "timing": {...}}

`winner` is a team name (or null: a draw, or a failed match); `replay` is relative to the
tournament folder.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import IO, Any, Iterator

from arena.games.base import ArenaError

RESULTS_NAME = "results.jsonl"


class ResultsError(ArenaError):
    """A results file that is damaged other than at its last line."""


def _parse_lines(data: bytes, path: Path) -> tuple[list[dict[str, Any]], int]:
    """The records of `data` and the byte length of its intact part (without a torn last line)."""
    records: list[dict[str, Any]] = []
    good = 0
    position = 0
    length = len(data)
    line_no = 0
    while position < length:
        end = data.find(b"\n", position)
        complete = end != -1
        line = data[position:end] if complete else data[position:]
        line_no += 1
        last = not complete or end + 1 >= length
        try:
            record = json.loads(line) if line.strip() else None
        except ValueError:
            if last:
                break  # a torn last line: the write that a kill interrupted
            raise ResultsError(f"{path}: line {line_no} is not valid JSON") from None
        if not complete:
            # Valid JSON without its newline: the newline may still have been lost; keep nothing
            # half-written, the match will be played again.
            break
        if record is not None:
            if not isinstance(record, dict) or "id" not in record:
                raise ResultsError(f"{path}: line {line_no} is not a match record")
            records.append(record)
        position = end + 1
        good = position
    return records, good


def read_results(path: str | Path) -> list[dict[str, Any]]:
    """Every intact record of a results file, in file order (a missing file has none)."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return []
    return _parse_lines(data, path)[0]


def latest_by_id(records: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """One record per match id (the first written wins: a match is never recorded twice)."""
    out: dict[str, dict[str, Any]] = {}
    for record in records:
        out.setdefault(str(record["id"]), record)
    return out


class ResultsFile:
    """The append-only results file of one tournament."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self._file: IO[bytes] | None = None

    def load(self) -> dict[str, dict[str, Any]]:
        """The records present, by id; cuts off a torn last line so that appends stay clean."""
        try:
            data = self.path.read_bytes()
        except FileNotFoundError:
            return {}
        records, good = _parse_lines(data, self.path)
        if good < len(data):
            with open(self.path, "r+b") as f:
                f.truncate(good)
                f.flush()
                os.fsync(f.fileno())
        return latest_by_id(records)

    def append(self, record: dict[str, Any]) -> None:
        """Append one record and fsync it: once this returns, the record survives a kill."""
        if self._file is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.path, "ab")
        line = json.dumps(record, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_jsonable)
        self._file.write(line.encode() + b"\n")
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> "ResultsFile":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __iter__(self) -> Iterator[dict[str, Any]]:
        return iter(read_results(self.path))


def _jsonable(value: Any) -> Any:
    try:
        import numpy as np

        if isinstance(value, np.generic):
            return value.item()
        if isinstance(value, np.ndarray):
            return value.tolist()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(value, (set, tuple)):
        return list(value)
    return str(value)
