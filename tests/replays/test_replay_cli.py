"""`arena replay info|dump|verify|salvage`, `arena match --from-replay --at-tick`, `--no-replay`."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import replays
from arena.cli import main


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_info(capsys, recorded):
    code, out, err = run(capsys, "replay", "info", recorded["path"])
    assert code == 0 and err == ""
    assert "random vs random(seed=5)" in out and "rules rts_v1" in out and "scenario 10v10" in out
    assert f"ticks     0..{recorded['result']['ticks']}" in out and "won by" in out
    code, out, _ = run(capsys, "replay", "info", recorded["path"], "--json")
    info = json.loads(out)
    assert code == 0 and info["last_tick"] == recorded["result"]["ticks"] and info["size"] > 0
    assert info["result"]["winner"] == recorded["result"]["winner"]


def test_dump(capsys, recorded):
    with replays.open(recorded["path"]) as replay:
        board = replay.game.render_text(replay.state_at(12))
        last = replay.game.render_text(replay.state_at(replay.ticks))
    code, out, _ = run(capsys, "replay", "dump", recorded["path"], "--tick", "12")
    assert code == 0 and board in out and "tick 12 of 0.." in out
    code, out, _ = run(capsys, "replay", "dump", recorded["path"])
    assert code == 0 and last in out
    code, out, _ = run(capsys, "replay", "dump", recorded["path"], "--tick", "0", "--json")
    assert json.loads(out)["tick"] == 0
    code, out, err = run(capsys, "replay", "dump", recorded["path"], "--tick", "5000")
    assert code == 2 and "tick 5000 is not in this replay" in err and err.count("\n") == 1


def test_verify(capsys, recorded, tmp_path, rewrite_replay):
    code, out, _ = run(capsys, "replay", "verify", recorded["path"])
    assert code == 0 and out.startswith("OK")

    def alter(frame):
        if frame["tick"] == 2:
            frame["actions"] = [(a % 8) + 1 for a in frame["actions"]]  # every unit moves elsewhere
        return frame

    forged = rewrite_replay(recorded["path"], tmp_path / "forged.mcap", frame=alter)
    code, out, _ = run(capsys, "replay", "verify", forged)
    assert code == 1 and "DIVERGED" in out and "first divergent tick 2" in out
    code, out, _ = run(capsys, "replay", "verify", forged, "--json")
    assert code == 1 and json.loads(out)["divergent_tick"] == 2


def test_salvage(capsys, recorded, tmp_path):
    data = recorded["path"].read_bytes()
    part = tmp_path / "m.mcap.part"
    part.write_bytes(data[: len(data) * 3 // 4])
    code, out, _ = run(capsys, "replay", "salvage", part)
    assert code == 0 and "kept" in out and "m.mcap" in out
    kept = int(out.split("kept ")[1].split()[0])
    assert kept > 0 and not part.exists()
    code, out, _ = run(capsys, "replay", "info", tmp_path / "m.mcap", "--json")
    assert json.loads(out)["last_tick"] == kept


@pytest.mark.parametrize("action", ["info", "dump", "verify", "salvage"])
@pytest.mark.parametrize("content", [b"this is not an mcap file\n" * 10, None])
def test_bad_files_are_one_line_errors(capsys, tmp_path, action, content):
    path = tmp_path / "bad.mcap"
    if content is not None:
        path.write_bytes(content)
    code, out, err = run(capsys, "replay", action, path)
    assert code == 2 and out == ""
    assert err.startswith("arena: error: ") and err.count("\n") == 1 and "Traceback" not in err
    assert ("not an MCAP file" if content is not None else "no such file") in err


def test_fork_from_a_replay(capsys, recorded, tmp_path):
    code, out, err = run(capsys, "match", "--game", "rts", "--teams", "random(seed=9)", "random", "--seed", "4",
                         "--from-replay", recorded["path"], "--at-tick", "20", "--replay-dir", tmp_path, "--json")
    assert code == 0, err
    result = json.loads(out)
    fork = Path(result["replay"])
    assert fork.parent == tmp_path and fork.exists()
    with replays.open(recorded["path"]) as source, replays.open(fork) as forked:
        assert forked.header["forked_from"] == {"replay": str(recorded["path"]), "tick": 20}
        assert forked.header["initial"]["state"] == source.state_data_at(20)
        assert forked.header["config"] == source.header["config"]
        assert forked.header["teams"] == ["random(seed=9)", "random"] and forked.header["seed"] == 4
        assert forked.first_tick == 20 and forked.ticks == result["ticks"] > 20
        assert [f["tick"] for f in forked.frames()][:2] == [21, 22]
    assert replays.verify(fork).ok
    code, _, err = run(capsys, "match", "--game", "soccer", "--teams", "random", "random",
                       "--from-replay", recorded["path"], "--no-replay")
    assert code == 2 and "is a rts_v1 replay" in err
    code, _, err = run(capsys, "match", "--game", "rts", "--teams", "random", "random", "--at-tick", "3", "--no-replay")
    assert code == 2 and "--at-tick needs --from-replay" in err


def test_match_writes_a_replay_unless_told_not_to(capsys, tmp_path):
    code, out, _ = run(capsys, "match", "--game", "rts", "--teams", "random", "random", "--max-ticks", "15",
                       "--replay-dir", tmp_path / "on", "--json")
    result = json.loads(out)
    assert code == 0 and Path(result["replay"]).parent == tmp_path / "on"
    with replays.open(result["replay"]) as replay:
        assert replay.ticks == 15 and replay.result["ticks"] == 15
    code, out, _ = run(capsys, "match", "--game", "rts", "--teams", "random", "random", "--max-ticks", "15",
                       "--replay-dir", tmp_path / "off", "--no-replay", "--json")
    assert code == 0 and json.loads(out)["replay"] is None and not (tmp_path / "off").exists()
    code, out, _ = run(capsys, "match", "--game", "rts", "--teams", "random", "random", "--max-ticks", "5",
                       "--replay-dir", tmp_path / "on")
    assert code == 0 and "replay: " in out


def test_truncated_and_unknown_rules_files_are_one_line_errors(capsys, recorded, tmp_path, rewrite_replay):
    data = recorded["path"].read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    for action in ("info", "dump", "verify"):
        code, out, err = run(capsys, "replay", action, cut)
        assert code == 2 and "incomplete replay" in err and "arena replay salvage" in err and err.count("\n") == 1
    forged = rewrite_replay(recorded["path"], tmp_path / "v9.mcap",
                            metadata=lambda name, d: {**d, "rules": "rts_v9"} if name == "arena" else d)
    code, out, err = run(capsys, "replay", "info", forged)
    assert code == 2 and "recorded with rules rts_v9, which this Arena does not have" in err
    assert err.count("\n") == 1
    assert cut.read_bytes() == data[: len(data) // 2]


def test_replay_formats(capsys, recorded, tmp_path, rewrite_replay):
    """A version 1 replay (its hashes the old scheme's) reads but does not verify; an unknown
    format is refused; each is one line."""
    old = rewrite_replay(recorded["path"], tmp_path / "v1.mcap", profile="arena-replay/1")
    code, out, _ = run(capsys, "replay", "info", old, "--json")
    assert code == 0 and json.loads(out)["last_tick"] == recorded["result"]["ticks"]
    code, out, _ = run(capsys, "replay", "dump", old, "--tick", "3")
    assert code == 0 and "tick 3" in out
    code, out, err = run(capsys, "replay", "verify", old)
    assert code == 2 and out == "" and err.count("\n") == 1
    assert "a arena-replay/1 replay, whose state hashes this Arena does not compute" in err
    newer = rewrite_replay(recorded["path"], tmp_path / "v9.mcap", profile="arena-replay/9")
    for action in ("info", "dump", "verify", "salvage"):
        code, out, err = run(capsys, "replay", action, newer)
        assert code == 2 and err.count("\n") == 1 and "'arena-replay/9' is not one this Arena reads" in err
    assert newer.exists()


def test_salvage_keeps_the_format(recorded, tmp_path, rewrite_replay):
    old = rewrite_replay(recorded["path"], tmp_path / "v1.mcap", profile="arena-replay/1")
    data = old.read_bytes()
    part = tmp_path / "cut.mcap.part"
    part.write_bytes(data[: len(data) * 3 // 4])
    report = replays.salvage(part)
    with replays.open(report["output"]) as salvaged:
        assert salvaged.format == "arena-replay/1" and salvaged.ticks > 0
    with replays.open(recorded["path"]) as current:
        assert current.format == replays.REPLAY_FORMAT == "arena-replay/3"
