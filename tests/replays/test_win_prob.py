"""Win probability in replays (arena-replay/3): the frames' field, the Foxglove topic, `verify`
on /3 and /2 files, and `arena replay info`'s statistics and turning points, also for old,
model-less and damaged files."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import replays
from arena.cli import main
from arena.match import MatchSetup, TimeBudget
from replays.schema import TOPIC_WIN_PROB

from conftest import START, record


def run(capsys: Any, *argv: Any) -> tuple[int, str, str]:
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def modelled(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    """A packaged scenario, as shipped: the shipped model fits it."""
    setup = MatchSetup(game="rts", teams=("scripted", "aggressive"), scenario="10v13", seed=4,
                       budget=TimeBudget(enforce=False), start_time=START)
    return record(tmp_path_factory.mktemp("modelled"), setup)


def test_frames_and_the_foxglove_topic_carry_it(modelled, read_replay):
    frames = modelled["frames"]
    assert all(0 <= f["win_prob"] <= 1 for f in frames)
    with replays.open(modelled["path"]) as replay:
        assert replay.format == "arena-replay/3"
        assert [f["win_prob"] for f in replay.frames()] == [f["win_prob"] for f in frames]
        assert replay.info()["win_prob"] == modelled["header"]["initial"]["win_prob"]
    everything = read_replay(modelled["path"])
    plotted = [(json.loads(data), schema) for topic, _, _, data, schema in everything["messages"] if topic == TOPIC_WIN_PROB]
    assert plotted and plotted[0][1].name == "arena.WinProb"
    values = sorted((m["tick"], m["team0"], m["team1"]) for m, _ in plotted)
    expected = [(0, modelled["header"]["initial"]["win_prob"])] + [(f["tick"], f["win_prob"]) for f in frames]
    assert [(t, p) for t, p, _ in values] == expected
    assert all(abs(a + b - 1) < 1e-9 for _, a, b in values)
    assert replays.verify(modelled["path"]).ok


def test_info_prints_turning_points_and_the_summary(capsys, modelled):
    code, out, err = run(capsys, "replay", "info", modelled["path"])
    assert code == 0 and err == ""
    assert "turning point" in out and "for team 0 at the start" in out
    assert "team 0 scripted:" in out and "hit rate" in out and "unit  22 (team 1)" in out
    code, out, _ = run(capsys, "replay", "info", modelled["path"], "--json")
    info = json.loads(out)
    assert info["summary"] == json.loads(json.dumps(modelled["result"]["summary"]))
    assert info["summary"]["turning_points"], "a decisive fight swings the probability"
    assert info["summary"]["stats"]["teams"][1]["units"] == 13


def test_a_version_2_file_without_the_field_reads_and_verifies(capsys, modelled, tmp_path, rewrite_replay):
    def strip(frame: dict[str, Any]) -> dict[str, Any]:
        frame.pop("win_prob", None)
        return frame

    def old_header(name: str, data: dict[str, str]) -> dict[str, str]:
        if name == "arena":
            initial = json.loads(data["initial"])
            initial.pop("win_prob", None)
            data = {**data, "initial": json.dumps(initial)}
        return data

    old = rewrite_replay(modelled["path"], tmp_path / "v2.mcap", frame=strip, metadata=old_header,
                         profile="arena-replay/2")
    with replays.open(old) as replay:
        assert replay.format == "arena-replay/2" and replay.info()["win_prob"] is None
        assert replay.summary()["turning_points"] is None
    code, out, _ = run(capsys, "replay", "verify", old)
    assert code == 0 and out.startswith("OK")
    code, out, err = run(capsys, "replay", "info", old)
    assert code == 0 and err == "" and "win prob  none in this replay" in out and "team 0 scripted:" in out


def test_a_match_without_a_model_has_an_empty_topic(capsys, recorded, read_replay):
    # `recorded` overrides the scenario's config: the shipped model does not fit it.
    assert all("win_prob" not in f for f in recorded["frames"])
    assert not [m for m in read_replay(recorded["path"])["messages"] if m[0] == TOPIC_WIN_PROB]
    code, out, _ = run(capsys, "replay", "info", recorded["path"])
    assert code == 0 and "win prob  none in this replay" in out and "summary" in out


def test_damaged_probabilities_and_events_give_one_line(capsys, modelled, tmp_path, rewrite_replay):
    def bad_probability(frame: dict[str, Any]) -> dict[str, Any]:
        frame["win_prob"] = "high" if frame["tick"] == 5 else 7.5 if frame["tick"] == 6 else frame["win_prob"]
        return frame

    damaged = rewrite_replay(modelled["path"], tmp_path / "bad_p.mcap", frame=bad_probability)
    code, out, err = run(capsys, "replay", "info", damaged)
    assert code == 0 and err == "" and "win prob  none in this replay" in out

    def bad_event(frame: dict[str, Any]) -> dict[str, Any]:
        if frame["tick"] == 9:
            frame["events"] = [{"type": "shot", "unit": "x", "target": None}]
        return frame

    hostile = rewrite_replay(modelled["path"], tmp_path / "bad_e.mcap", frame=bad_event)
    code, out, err = run(capsys, "replay", "info", hostile)
    lines = [line for line in out.splitlines() if line.startswith("summary")]
    assert code == 0 and err == "" and len(lines) == 1
    assert "unavailable" in lines[0] and "tick 9: events the statistics cannot read" in lines[0]
    code, out, _ = run(capsys, "replay", "info", hostile, "--json")
    assert code == 0 and json.loads(out)["summary"] is None


def test_the_replays_summary_is_the_live_one(modelled):
    with replays.open(modelled["path"]) as replay:
        assert replay.summary() == json.loads(json.dumps(modelled["result"]["summary"]))
    assert Path(modelled["path"]).suffix == ".mcap"
