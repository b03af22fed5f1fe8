"""The replay catalogue without a server: names to files, the listing, damage, and the routes' answers."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from arena.matches import play_match
from replays import ReplayWriter
from web_viewer.catalogue import EVENTS_CACHED, FEED_EVENTS, ReplayCatalogue, probability


@pytest.fixture(scope="module")
def folder(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replays")
    play_match("rts", ("scripted", "aggressive"), seed=2, overrides={"max_ticks": 80}, sinks=[ReplayWriter(path)])
    (replay,) = path.glob("*.mcap")
    replay.rename(path / "good.mcap")
    (path / "junk.mcap").write_bytes(b"not a replay at all")
    return path


def test_names_resolve_only_to_plain_files_inside_the_folder(folder: Path, tmp_path: Path):
    catalogue = ReplayCatalogue(folder)
    assert catalogue.path("good.mcap") == folder.resolve() / "good.mcap"
    for name in ("../good.mcap", "good.mcap\n", "/etc/passwd", "good.txt", ".mcap", "missing.mcap", "x/good.mcap"):
        assert catalogue.path(name) is None, name
    links = ReplayCatalogue(tmp_path)
    (tmp_path / "outside.mcap").write_bytes((folder / "good.mcap").read_bytes())
    (tmp_path / "soft.mcap").symlink_to(folder / "good.mcap")
    os.link(tmp_path / "outside.mcap", tmp_path / "hard.mcap")
    assert links.path("soft.mcap") is None and links.path("hard.mcap") is None
    assert links.path("outside.mcap") is None  # it now has two names


def test_the_listing_shows_replays_and_unreadable_files_with_their_error(folder: Path):
    entries = {e["file"]: e for e in ReplayCatalogue(folder).listing()}
    assert set(entries) == {"good.mcap", "junk.mcap"}
    good = entries["good.mcap"]
    assert good["game"] == "rts" and good["teams"] == ["scripted", "aggressive"] and good["ticks"] > 0
    assert "error" in entries["junk.mcap"] and "\n" not in entries["junk.mcap"]["error"]


def test_damage_is_found_once_per_version_of_a_file(folder: Path, tmp_path: Path):
    catalogue = ReplayCatalogue(tmp_path)
    data = (folder / "good.mcap").read_bytes()
    copy = tmp_path / "copy.mcap"
    copy.write_bytes(data)
    assert catalogue.damage(copy) is None
    flipped = bytearray(data)
    flipped[len(data) // 2] ^= 0xFF
    copy.write_bytes(bytes(flipped))
    os.utime(copy, ns=(1, 1))  # a new version: another mtime
    assert catalogue.damage(copy) is not None
    assert catalogue.damage(tmp_path / "gone.mcap").startswith("gone.mcap: cannot read")


def test_meta_frames_events_and_summary_of_a_replay(folder: Path):
    catalogue = ReplayCatalogue(folder)
    path = folder / "good.mcap"
    meta = catalogue.meta(path)
    assert meta["header"]["game"] == "rts" and meta["ticks"] > 0 and "units" in meta["kit"]
    frames = catalogue.frames(path, 5, 9)
    assert [f["tick"] for f in frames] == [5, 6, 7, 8, 9]
    events = catalogue.events(path)
    assert all(e["type"] in FEED_EVENTS and isinstance(e["tick"], int) for e in events)
    assert catalogue.events(path) is events and catalogue.cached_event_lists() == 1
    summary = catalogue.summary(path)
    timeline = summary["timeline"]
    assert len(timeline["ticks"]) == len(timeline["score"]) == len(timeline["win_prob"]) == meta["ticks"] + 1
    assert "stats" in summary["summary"]
    assert EVENTS_CACHED >= 1


def test_probability_accepts_only_numbers_in_0_to_1():
    assert [probability(v) for v in (0, 0.25, 1, 1.5, -0.1, True, "0.5", None)] == [0.0, 0.25, 1.0, None, None, None, None, None]
