"""Playing tournaments: runners agree, resume is exact, faulty teams lose, the lobby sees them."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arena.match.runner import TimeBudget
from arena.tournament import (
    PoolRunner,
    SerialRunner,
    TournamentBusy,
    list_tournaments,
    plan_from_data,
    read_plan,
    run_tournament,
)
from arena.tournament import _Lock
from arena.tournament.results import read_results

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
FAULTY = str(HERE / "faulty_teams.py")
CRASH_BOT = f"process(cmd='{sys.executable} {HERE / 'bots' / 'crash_bot.py'}')"


def _plan(**changes):
    # A generous budget, so that a loaded machine cannot make a team time out (and change a match).
    data = {"name": "t", "game": "soccer", "scenario": "4v4", "teams": ["random", "scripted", "aggressive"],
            "games": 2, "seed": 3, "overrides": {"max_ticks": 30}, "budget": {"tick_ms": 1000.0, "bank_s": 60.0}}
    data.update(changes)
    return plan_from_data(data)


def _same_standings(a, b):
    assert a["standings"] == b["standings"]
    assert a["matrix"] == b["matrix"]
    assert a["sides"] == b["sides"]


def _check_folder(out: Path, plan) -> list[dict]:
    records = read_results(out / "results.jsonl")
    ids = [r["id"] for r in records]
    assert len(ids) == len(set(ids)) == plan.matches_planned, "every planned match exactly once"
    for record in records:
        if record["failed"] is None:
            replay = out / record["replay"]
            assert replay.is_file() and replay.suffix == ".mcap", record["replay"]
    assert not list((out / "replays").glob("*.part"))
    return records


def test_serial_and_pool_runners_give_the_same_standings(tmp_path):
    plan = _plan()
    serial = run_tournament(plan, tmp_path / "serial", SerialRunner(), progress=False)
    with PoolRunner(2) as pool:
        pooled = run_tournament(plan, tmp_path / "pool", pool, progress=False)
    _same_standings(serial, pooled)
    assert serial["matches_played"] == pooled["matches_played"] == plan.matches_planned == 6
    records = _check_folder(tmp_path / "pool", plan)
    replays = sorted(p.name for p in (tmp_path / "pool" / "replays").iterdir())
    assert replays == sorted(Path(r["replay"]).name for r in records)
    for name in ("standings.json", "leaderboard.md", "leaderboard.csv", "matches.csv", "plan.json"):
        assert (tmp_path / "pool" / name).is_file()
    markdown = (tmp_path / "pool" / "leaderboard.md").read_text()
    assert "Win-draw-loss matrix" in markdown and "scripted" in markdown
    csv_lines = (tmp_path / "pool" / "leaderboard.csv").read_text().splitlines()
    assert csv_lines[0].startswith("rank,team,spec,rating,uncertainty") and len(csv_lines) == 4
    stored = json.loads((tmp_path / "pool" / "standings.json").read_text())
    assert stored["standings"] == pooled["standings"]
    record = records[0]
    assert set(record) >= {"id", "teams", "specs", "seed", "winner", "score", "ticks", "end_reason", "replay", "failed"}
    assert record["winner"] in (None, *record["teams"])


def test_resume_plays_only_the_missing_matches(tmp_path):
    plan = _plan()
    full = run_tournament(plan, tmp_path / "full", SerialRunner(), progress=False)
    # An interrupted run: two matches recorded, a torn third line, a stale replay of a match in play.
    part = tmp_path / "part"
    part.mkdir()
    shutil.copy(tmp_path / "full" / "plan.json", part / "plan.json")
    lines = (tmp_path / "full" / "results.jsonl").read_bytes().splitlines(keepends=True)
    (part / "results.jsonl").write_bytes(b"".join(lines[:2]) + lines[2][:40])
    (part / "replays").mkdir()
    for record in map(json.loads, lines[:2]):
        shutil.copy(tmp_path / "full" / record["replay"], part / record["replay"])
    stale = json.loads(lines[2])["replay"]
    (part / (stale + ".part")).write_bytes(b"half a replay")
    played = []
    resumed = run_tournament(plan, part, SerialRunner(), resume=True, progress=False, on_record=played.append)
    assert len(played) == plan.matches_planned - 2
    assert {r["id"] for r in played}.isdisjoint(json.loads(line)["id"] for line in lines[:2])
    _same_standings(full, resumed)
    _check_folder(part, plan)
    # Resuming a finished tournament plays nothing.
    again = run_tournament(plan, part, SerialRunner(), resume=True, progress=False, on_record=played.append)
    assert len(played) == plan.matches_planned - 2
    _same_standings(full, again)


def test_a_folder_with_results_needs_resume_and_the_same_plan(tmp_path):
    from arena.games.base import ArenaError

    plan = _plan(teams=["random", "scripted"])
    run_tournament(plan, tmp_path, SerialRunner(), progress=False)
    with pytest.raises(ArenaError, match="--resume"):
        run_tournament(plan, tmp_path, SerialRunner(), progress=False)
    with pytest.raises(ArenaError, match="plan differs.*seed"):
        run_tournament(_plan(teams=["random", "scripted"], seed=4), tmp_path, SerialRunner(), resume=True,
                       progress=False)
    assert read_plan(tmp_path) == plan


def test_swiss_resumes_round_by_round(tmp_path):
    plan = _plan(format="swiss", teams=[f"random(seed={k})" for k in range(4)] + ["scripted"], rounds=3)
    full = run_tournament(plan, tmp_path / "full", SerialRunner(), progress=False)
    assert full["matches_played"] == plan.matches_planned == 3 * 2 * 2
    assert sum(row["byes"] for row in full["standings"]) == 3
    lines = (tmp_path / "full" / "results.jsonl").read_bytes().splitlines(keepends=True)
    for keep in (3, 5):  # in the middle of round 0, of round 1
        part = tmp_path / f"part{keep}"
        part.mkdir()
        shutil.copy(tmp_path / "full" / "plan.json", part / "plan.json")
        (part / "results.jsonl").write_bytes(b"".join(lines[:keep]))
        resumed = run_tournament(plan, part, SerialRunner(), resume=True, progress=False)
        _same_standings(full, resumed)
        assert {r["id"]: r["teams"] for r in read_results(part / "results.jsonl")} == \
               {json.loads(line)["id"]: json.loads(line)["teams"] for line in lines}


def test_teams_that_crash_in_every_match_lose_and_the_tournament_finishes(tmp_path):
    plan = _plan(teams=["random", {"name": "crash-bot", "spec": CRASH_BOT}, "raiser"], modules=[FAULTY])
    summary = run_tournament(plan, tmp_path, SerialRunner(), progress=False)
    assert summary["matches_played"] == plan.matches_planned
    rows = {row["team"]: row for row in summary["standings"]}
    assert rows["random"]["wins"] == 4 and rows["random"]["losses"] == 0
    # Each faulty team forfeits both matches against random; between the two, the one that
    # reaches max_faults first forfeits.
    assert rows["crash-bot"]["losses"] >= 2 and rows["raiser"]["losses"] >= 2
    assert rows["crash-bot"]["forfeits"] + rows["raiser"]["forfeits"] == 6
    assert summary["standings"][0]["team"] == "random"
    _check_folder(tmp_path, plan)


def test_a_team_that_kills_its_worker_loses_after_one_retry(tmp_path):
    plan = _plan(teams=["random", "worker_killer"], modules=[FAULTY])
    with PoolRunner(2) as pool:
        summary = run_tournament(plan, tmp_path, pool, progress=False)
    assert summary["matches_failed"] == 2 and summary["status"] == "finished"
    for record in read_results(tmp_path / "results.jsonl"):
        assert record["attempts"] == 2
        assert record["failed"] == "worker process exited with status 13"
        assert record["winner"] == "random" and record["end_reason"] == "crash"
    rows = {row["team"]: row for row in summary["standings"]}
    assert rows["random"]["wins"] == 2 and rows["worker_killer"]["losses"] == 2
    assert summary["standings"][0]["team"] == "random"


@pytest.mark.parametrize("runner", ["serial", "pool"])
def test_a_team_that_cannot_be_built_loses(tmp_path, runner):
    from arena.tournament import make_runner

    data = {"name": "t", "game": "soccer", "scenario": "4v4", "teams": ["random", "unbuildable"], "games": 2,
            "overrides": {"max_ticks": 30}, "modules": [FAULTY]}
    plan = plan_from_data(data, validate=False)  # (validating the plan would have caught it)
    with make_runner(runner, 1) as r:
        summary = run_tournament(plan, tmp_path, r, progress=False)
    for record in read_results(tmp_path / "results.jsonl"):
        assert record["failed"].startswith("team ") and "no weights at runs/missing.npz" in record["failed"]
        assert record["winner"] == "random" and record["attempts"] == 2
    assert summary["standings"][0]["team"] == "random"


def test_a_hung_worker_is_killed_after_the_match_timeout(tmp_path):
    import dataclasses

    plan = dataclasses.replace(_plan(teams=["random", "sleeper"], modules=[FAULTY], games=2),
                               budget=TimeBudget(enforce=False))
    started = time.monotonic()
    with PoolRunner(2, match_timeout_s=1.0) as pool:
        summary = run_tournament(plan, tmp_path, pool, progress=False)
    assert time.monotonic() - started < 30
    records = read_results(tmp_path / "results.jsonl")
    assert len(records) == 2
    for record in records:
        assert record["failed"].startswith("timed out after 1 s") and record["attempts"] == 2
        assert record["winner"] == "random"
    assert summary["standings"][0]["team"] == "random"


def test_list_tournaments_shows_running_finished_and_interrupted(tmp_path):
    plan = _plan(teams=["random", "scripted"])
    run_tournament(plan, tmp_path / "done", SerialRunner(), progress=False)
    shutil.copytree(tmp_path / "done", tmp_path / "cut")
    lines = (tmp_path / "cut" / "results.jsonl").read_bytes().splitlines(keepends=True)
    (tmp_path / "cut" / "results.jsonl").write_bytes(lines[0])
    shutil.copytree(tmp_path / "cut", tmp_path / "busy")
    (tmp_path / "not-a-tournament").mkdir()
    lock = _Lock(tmp_path / "busy")
    lock.acquire()
    try:
        with pytest.raises(TournamentBusy):
            run_tournament(plan, tmp_path / "busy", SerialRunner(), resume=True, progress=False)
        listed = {Path(t["path"]).name: t for t in list_tournaments(tmp_path)}
    finally:
        lock.release()
    assert set(listed) == {"done", "cut", "busy"}
    assert listed["done"]["status"] == "finished"
    assert listed["cut"]["status"] == "interrupted"
    assert listed["busy"]["status"] == "running"
    for entry in listed.values():
        assert entry["name"] == "t" and entry["matches_planned"] == 2
        assert len(entry["standings"]) == 2
        assert {"team", "rating", "uncertainty", "wins"} <= set(entry["standings"][0])
    assert listed["done"]["matches_played"] == 2 and listed["cut"]["matches_played"] == 1
    assert list_tournaments(tmp_path / "missing") == []
    assert list_tournaments(tmp_path / "done")[0]["status"] == "finished"


def test_progress_bar_on_stderr(tmp_path, capsys):
    run_tournament(_plan(teams=["random", "scripted"]), tmp_path, SerialRunner(), progress=True)
    captured = capsys.readouterr()
    assert "2/2" in captured.err and captured.out == ""


def _cli(*args: str, **kwargs):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "arena.cli", "tournament", *args], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=120, **kwargs)


def test_cli_json_summary_and_errors(tmp_path):
    out = tmp_path / "cli"
    args = ["--game", "soccer", "--scenario", "4v4", "--teams", "random", "scripted", "--games", "2",
            "--max-ticks", "20", "--out", str(out), "--workers", "1"]
    done = _cli(*args, "--json")
    assert done.returncode == 0, done.stderr
    lines = done.stdout.strip().splitlines()
    assert len(lines) == 1
    summary = json.loads(lines[0])
    assert summary["matches_played"] == 2
    for row in summary["standings"]:
        assert {"team", "rating", "uncertainty", "wins", "draws", "losses"} <= set(row)
    again = _cli(*args)
    assert again.returncode == 2 and "--resume" in again.stderr and len(again.stderr.strip().splitlines()) == 1
    resumed = _cli("--resume", "--out", str(out), "--json")
    assert resumed.returncode == 0, resumed.stderr
    assert json.loads(resumed.stdout)["standings"] == summary["standings"]
    bad = _cli("--game", "soccer", "--teams", "random", "nobody")
    assert bad.returncode == 2 and "teams[1]" in bad.stderr
    text = _cli("--resume", "--out", str(out), "--runner", "serial")
    assert text.returncode == 0 and "scripted" in text.stdout and "rating" in text.stdout


@pytest.mark.slow
def test_kill_9_mid_tournament_then_resume_gives_the_same_standings(tmp_path):
    # A generous time budget: however loaded the machine, no team times out, so both runs play
    # exactly the same matches (the test is about resuming, not about budgets).
    args = ["--game", "soccer", "--scenario", "4v4", "--teams", "random", "scripted", "aggressive",
            "--games", "8", "--max-ticks", "200", "--seed", "9", "--workers", "2", "--json",
            "--tick-ms", "1000", "--bank-s", "60"]
    killed = tmp_path / "killed"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "arena.cli", "tournament", *args, "--out", str(killed)], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    results = killed / "results.jsonl"
    deadline = time.monotonic() + 60
    try:
        while time.monotonic() < deadline:
            if results.exists() and len(results.read_bytes().splitlines()) >= 4:
                break
            if proc.poll() is not None:
                break
            time.sleep(0.01)
        assert proc.poll() is None, "the tournament finished before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.kill()
        proc.wait()
    before = read_results(results)
    assert 4 <= len(before) < 24
    # The workers of the killed run go with it (they watch the tournament's process).
    workers = {int(r["worker"].rsplit(":", 1)[1]) for r in before}
    deadline = time.monotonic() + 5
    while time.monotonic() < deadline and any(_alive(pid) for pid in workers):
        time.sleep(0.05)
    assert not [pid for pid in workers if _alive(pid)], "workers outlived the killed tournament"
    resumed = _cli(*args, "--out", str(killed), "--resume")
    assert resumed.returncode == 0, resumed.stderr
    whole = _cli(*args, "--out", str(tmp_path / "whole"))
    assert whole.returncode == 0, whole.stderr
    a, b = json.loads(resumed.stdout), json.loads(whole.stdout)
    outcome = lambda r: (r["teams"], r["seed"], r["winner"], r["score"], r["ticks"], r["final_hash"])  # noqa: E731
    whole_records = {r["id"]: outcome(r) for r in read_results(tmp_path / "whole" / "results.jsonl")}
    for record in read_results(results):
        assert outcome(record) == whole_records[record["id"]], f"match {record['id']} differs: {record}"
    _same_standings(a, b)
    assert a["matches_played"] == b["matches_played"] == 24
    plan = read_plan(killed)
    _check_folder(killed, plan)


def _alive(pid: int) -> bool:
    from arena.tournament.runners import _alive as alive

    return alive(pid)
