"""Replay file names, and publishing a finished file under its name without replacing another."""

from __future__ import annotations

import datetime as _dt
import errno
import functools
import os
import re
from pathlib import Path
from typing import Any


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
