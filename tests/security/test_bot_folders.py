"""Bot folders end to end: the manifest, `arena bot check`, the build cache, `bot(path=DIR)` and
`bot:NAME` wherever a spec goes, the refusal on a host that cannot sandbox, --unsafe-bots."""

from __future__ import annotations

import json
import shutil
import sys
import warnings
from pathlib import Path

import pytest

from ai.registry import make_team
from ai.sandbox import jail
from ai.sandbox.manifest import ManifestError, load_manifest
from ai.sandbox.team import BotTeam
from arena.cli import main

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "bots" / "nearest"


def folder_with(tmp_path: Path, manifest: str, name: str = "b") -> Path:
    folder = tmp_path / name
    folder.mkdir()
    (folder / "bot.toml").write_text(manifest)
    shutil.copy(EXAMPLE / "bot.py", folder / "bot.py")
    return folder


@pytest.mark.parametrize("manifest, message", [
    (None, "has no bot.toml"),
    ("name = 'x'\nrun = [", "not valid TOML"),
    ("name = 'x'", "'run' is required"),
    ("run = 'python3 bot.py'", "'name' is required"),
    ("name = 'no spaces'\nrun = 'python3 bot.py'", "must be 1-64 letters"),
    ("name = 'x'\nrun = 'python3 bot.py'\nentry = 'x'", "unknown field 'entry'"),
    ("name = 'x'\nrun = 'python3 \"bot.py'", "cannot be split into words"),
    ("name = 'x'\nrun = 'python3 bot.py'\n[resources]\nmemory_mb = 100000", "outside what the server allows"),
    ("name = 'x'\nrun = 'python3 bot.py'\n[resources]\ncpus = 'all'", "must be a number"),
    ("name = 'x'\nrun = 'python3 bot.py'\n[resources]\nmax_processes = 2.5", "must be an integer"),
    ("name = 'x'\nrun = 'python3 bot.py'\n[resources]\ndisk_mb = 5", "unknown resource 'disk_mb'"),
])
def test_a_bad_manifest_is_one_clear_line(tmp_path: Path, manifest: str | None, message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    folder = tmp_path / "b"
    folder.mkdir()
    if manifest is not None:
        (folder / "bot.toml").write_text(manifest)
    with pytest.raises(ManifestError, match=message):
        load_manifest(folder)
    assert main(["bot", "check", str(folder)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("arena: error: ") and message.strip("'") in err and err.count("\n") == 1


def test_a_manifest_gets_the_server_caps_for_what_it_does_not_request(tmp_path: Path) -> None:
    manifest = load_manifest(folder_with(tmp_path, "name = 'x'\nrun = 'python3 bot.py'\n[resources]\ncpus = 0.25\n"))
    assert (manifest.resources.cpus, manifest.resources.memory_mb, manifest.resources.max_processes) == (0.25, 512, 64)


def test_bot_check_plays_a_smoke_match_and_reports_decision_times(sandbox_host: None,
                                                                   capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["bot", "check", str(EXAMPLE), "--max-ticks", "20"]) == 0
    out = capsys.readouterr().out
    assert "sandbox:   bwrap namespaces, seccomp filter" in out and "first fault: none" in out
    assert "decision ms: mean" in out and "over 20 decisions" in out and "result: OK" in out
    assert main(["bot", "check", str(EXAMPLE), "--max-ticks", "5", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["ok"] and report["match"]["ticks"] == 5 and report["decision_ms"]["decisions"] == 5


def test_a_build_runs_once_in_the_sandbox_and_its_output_is_what_runs(sandbox_host: None, tmp_path: Path,
                                                                       monkeypatch: pytest.MonkeyPatch,
                                                                       capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("ARENA_BOT_CACHE", str(tmp_path / "cache"))
    folder = folder_with(tmp_path, "name = 'built'\nbuild = \"sh -c 'echo building; cp bot.py made.py; id -u'\"\n"
                                   "run = 'python3 made.py'\n")
    (folder / "bot.py").rename(folder / "source.py")
    (folder / "bot.toml").write_text((folder / "bot.toml").read_text().replace("cp bot.py", "cp source.py"))
    assert main(["bot", "check", str(folder), "--max-ticks", "5"]) == 0
    out = capsys.readouterr().out
    assert "| building" in out and "| 65534" in out and "first fault: none" in out, out
    assert not (folder / "made.py").exists()  # built in a copy: the submitted folder is untouched
    assert main(["bot", "check", str(folder), "--max-ticks", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["build"]["cached"] is True


def test_a_failing_build_is_reported_with_its_log(sandbox_host: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv("ARENA_BOT_CACHE", str(tmp_path / "cache"))
    folder = folder_with(tmp_path, "name = 'broken'\nbuild = \"sh -c 'echo compiling; echo error: no such file >&2; exit 4'\"\n"
                                   "run = 'python3 bot.py'\n")
    assert main(["bot", "check", str(folder)]) == 1
    out = capsys.readouterr().out
    assert "FAILED: the build exited with code 4" in out and "| error: no such file" in out
    assert "first fault: build failed: the build exited with code 4" in out and "result: NOT OK" in out


def test_a_host_that_cannot_sandbox_refuses_bots_unless_unsafe_bots_is_given(tmp_path: Path,
                                                                             monkeypatch: pytest.MonkeyPatch,
                                                                             capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setattr(jail, "missing", lambda: ("no bwrap (apt-get install bubblewrap)",))
    monkeypatch.delenv(jail.UNSAFE_ENV, raising=False)
    spec = f"bot(path={EXAMPLE})"
    assert main(["match", "--game", "rts", "--teams", spec, "random", "--max-ticks", "5", "--no-replay"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("arena: error: ") and err.count("\n") == 1, err
    assert err.endswith("cannot sandbox bot 'nearest' on this host: no bwrap (apt-get install bubblewrap) "
                        "(--unsafe-bots runs it anyway, unsandboxed)\n"), err
    assert main(["match", "--game", "rts", "--teams", spec, "random", "--max-ticks", "5", "--no-replay",
                 "--unsafe-bots", "--json"]) == 0
    captured = capsys.readouterr()
    assert "bots run WITHOUT a sandbox (no bwrap" in captured.err
    assert "runs without a sandbox (--unsafe-bots)" in captured.err
    assert json.loads(captured.out)["ticks"] == 5
    team = make_team(spec, "rts")
    assert isinstance(team, BotTeam) and team.sandboxed is False and team.cpus == 0.0


def test_tournaments_take_bot_folders_and_refuse_process_entrants(sandbox_host: None, tmp_path: Path,
                                                                  capsys: pytest.CaptureFixture[str]) -> None:
    process = f"process(cmd='{sys.executable} {EXAMPLE / 'bot.py'}')"
    assert main(["tournament", "--game", "rts", "--teams", process, "random", "--runner", "serial",
                 "--out", str(tmp_path / "t1")]) == 2
    assert "runs unsandboxed: tournaments take bot(path=DIR) entrants" in capsys.readouterr().err
    other = shutil.copytree(EXAMPLE, tmp_path / "other")
    assert main(["tournament", "--game", "rts", "--teams", f"bot(path={EXAMPLE})", f"bot(path={other})", "random",
                 "--runner", "serial", "--max-ticks", "10", "--out", str(tmp_path / "t2"), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["matches_played"] == 6 and summary["matches_failed"] == 0
    assert [row["faults"] for row in summary["standings"]] == [0, 0, 0]


def test_bot_name_picks_a_folder_of_the_bots_directory_and_a_lobby_client_may_ask_for_it(
        sandbox_host: None, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from web_viewer.server import client_team_problem

    shutil.copytree(EXAMPLE, tmp_path / "bots" / "nearest")
    monkeypatch.setenv("ARENA_BOTS_DIR", str(tmp_path / "bots"))
    from ai.sandbox.team import installed_bots

    assert installed_bots() == ["bot:nearest"]
    from web_viewer.server import ArenaServer, ServerOptions

    lobby = ArenaServer(ServerOptions(port=0, replay_dir=tmp_path / "replays")).lobby_message()
    assert "bot:nearest" in lobby["games"]["rts"]["teams"]
    assert client_team_problem("bot:nearest") is None
    assert client_team_problem(f"bot(path={tmp_path})") is not None  # a client names no folder
    team = make_team("bot:nearest", "soccer")
    assert isinstance(team, BotTeam) and team.manifest.name == "nearest" and team.sandboxed
    with pytest.raises(ValueError, match="not a plain word"):
        make_team("bot(name='../etc')", "rts")


def test_process_teams_warn_that_they_run_unsandboxed() -> None:
    from ai.process import UnsandboxedBotWarning

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        make_team(f"process(cmd='{sys.executable} {EXAMPLE / 'bot.py'}')", "rts")
    assert [w.category for w in caught] == [UnsandboxedBotWarning]


def test_arena_play_takes_a_bot_folder_as_the_opponent(sandbox_host: None, tmp_path: Path) -> None:
    from web_viewer.pygame_client import play_local  # `arena play --game rts --vs "bot(path=DIR)"`

    result = play_local("rts", "10v10", f"bot(path={EXAMPLE})", ticks_per_second=50, seed=1, replay_dir=tmp_path,
                        size="800x600", until=lambda c: c.scene is not None and c.scene.tick >= 10)
    assert result["end_reason"] == "human quit" and result["ticks"] >= 10
    assert result["teams"][1] == f"bot(path={EXAMPLE})"
    assert result["stats"]["teams"][1]["faults"] == 0
