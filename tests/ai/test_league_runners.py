"""`arena train --runner`: a league run's greedy matches (the policy search's rounds, the
evaluations and selections) on the tournament runners give the in-process run's weights, search
log, curve and episodes; a kill -9 mid-round resumes exactly; bad combinations are one line."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.distributed import make_learner
from ai.learners.league import Curriculum, parse_league
from ai.learners.train import Game, Matches, TrainSetup, train
from arena.games.base import ArenaError
from arena.tournament.runners import PoolRunner, SerialRunner

ROOT = Path(__file__).resolve().parents[2]
TIMINGS = ("seconds_per_episode", "ticks_per_second")
SEARCH = LearnerConfig(fine_tune="search", search_matches=2, search_sigma=3.0)
"""Rounds of 4 matches; on seed 6 the second round's candidate wins (the search log has an accepted round)."""


def _setup(out: Path, config: LearnerConfig = SEARCH, league: str = "scripted:1,aggressive:1", **changes: Any) -> TrainSetup:
    fields: dict[str, Any] = {"episodes": 8, "seed": 6, "eval_every": 4, "eval_matches": 2, "max_ticks": 40} | changes
    return TrainSetup("soccer", "4v4", "cgrl", "scripted", out=out, learner_config=config,
                      curriculum=Curriculum.single(parse_league(league)), **fields)


def _weights(path: Path) -> dict[str, np.ndarray]:
    with np.load(path) as data:
        return {key: data[key] for key in data.files if key != "meta"}


def _results(out: Path) -> dict[str, Any]:
    """Everything a run decided: its final weights, search log, curve (timings aside) and episodes."""
    state = json.loads((out / "run.json").read_text())
    with open(out / "episodes.csv") as handle:
        episodes = list(csv.DictReader(handle))
    curve = [{k: v for k, v in row.items() if k not in TIMINGS} for row in state["curve"]]
    return {"weights": _weights(out / "team.npz"), "search": state.get("search"), "curve": curve, "episodes": episodes,
            "best": state["best"]}


def _assert_same(a: dict[str, Any], b: dict[str, Any]) -> None:
    assert a["weights"].keys() == b["weights"].keys() and a["weights"]
    for key in a["weights"]:
        np.testing.assert_array_equal(a["weights"][key], b["weights"][key], err_msg=key)
    assert {k: v for k, v in a.items() if k != "weights"} == {k: v for k, v in b.items() if k != "weights"}


def test_the_search_on_serial_and_pool_runners_gives_the_in_process_run(tmp_path):
    here = train(_setup(tmp_path / "here"))
    assert here["search"] == {"rounds": 2, "accepted": 1}, "the seed no longer accepts a candidate: pick another"
    expected = _results(tmp_path / "here")
    train(_setup(tmp_path / "serial"), runner=SerialRunner())
    _assert_same(_results(tmp_path / "serial"), expected)
    with PoolRunner(2) as pool:
        train(_setup(tmp_path / "pool"), runner=pool)
    _assert_same(_results(tmp_path / "pool"), expected)


def test_league_sarsa_training_evaluates_on_the_runner_with_the_same_result(tmp_path):
    """The SARSA episodes (self-play included) stay in this process; their evaluations and
    selections go to the workers."""
    curriculum = Curriculum.single(parse_league("aggressive:1,scripted:1,self:1"), snapshot_every=2, pool_size=2)

    def setup(name: str) -> TrainSetup:
        return TrainSetup("soccer", "4v4", "cgrl", "scripted", episodes=6, seed=2, out=tmp_path / name, eval_every=3,
                          eval_matches=2, max_ticks=30, curriculum=curriculum)

    here = train(setup("here"))
    with PoolRunner(2) as pool:
        on_pool = train(setup("pool"), runner=pool)
    assert on_pool["pool"] == here["pool"] and len(here["curve"]) == 3
    _assert_same(_results(tmp_path / "pool"), _results(tmp_path / "here"))


@pytest.mark.parametrize("learner", ["independent", "distrel"])
def test_every_kind_of_learner_evaluates_on_a_runner_as_in_process(tmp_path, learner):
    """A job rebuilds the learner from its policy: the per-agent and the distributed learners too."""
    def setup(name: str) -> TrainSetup:
        return TrainSetup("soccer", "4v4", learner, "scripted", episodes=4, seed=2, out=tmp_path / name, eval_every=2,
                          eval_matches=2, max_ticks=30)

    train(setup("here"))
    train(setup("serial"), runner=SerialRunner())
    _assert_same(_results(tmp_path / "serial"), _results(tmp_path / "here"))


def test_a_match_that_keeps_failing_on_the_runner_is_named_in_one_line(tmp_path):
    matches = Matches(_setup(tmp_path / "run"), SerialRunner())
    learner = make_learner("cgrl", SEARCH)
    with pytest.raises(ArenaError) as error:
        matches.play(learner, [Game(11, 0, "scripted"), Game(12, 1, "no_such_team")], "evaluation at episode 0")
    text = str(error.value)
    assert text.startswith("evaluation at episode 0: match 2 (seed 12, the learner on side 1, against no_such_team) "
                           "failed 2 times on the serial runner: ") and "\n" not in text


@pytest.mark.parametrize("extra, message", [
    (["--address", "localhost:1"], "--address is for --runner ray"),
    (["--workers", "2"], "--workers is for --runner pool or ray"),
    (["--runner", "serial", "--workers", "2"], "--workers is for --runner pool or ray"),
    (["--runner", "pool", "--workers", "0"], "--workers must be at least 1, got 0"),
    (["--runner", "pool", "--envs", "2", "--set", "fine_tune=td"], "the batched trainer (--envs) plays its own"),
    (["--runner", "pool", "--eval-matches", "0", "--set", "fine_tune=td"], "this run has neither (--eval-matches 0)"),
])
def test_bad_runner_combinations_are_one_line(tmp_path, capsys, extra, message):
    from arena.cli import main

    base = ["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
            "--episodes", "4", "--max-ticks", "20", "--out", str(tmp_path / "run"), "--set", "search_matches=2"]
    if "fine_tune=td" not in extra:
        base += ["--set", "fine_tune=search"]
    assert main(base + extra) == 2
    err = capsys.readouterr().err.strip()
    assert message in err and "\n" not in err
    assert not (tmp_path / "run").exists(), "refused before anything was written or started"


def test_the_cli_trains_the_search_on_a_runner(tmp_path, capsys):
    from arena.cli import main

    out = tmp_path / "cli"
    assert main(["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
                 "--league", "scripted:1,aggressive:1", "--episodes", "8", "--eval-every", "4", "--eval-matches", "2",
                 "--max-ticks", "40", "--seed", "6", "--set", "fine_tune=search", "--set", "search_matches=2",
                 "--set", "search_sigma=3.0", "--runner", "serial", "--out", str(out), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["search"] == {"rounds": 2, "accepted": 1}
    train(_setup(tmp_path / "here"))
    _assert_same(_results(out), _results(tmp_path / "here"))


def _children(pid: int) -> set[int]:
    found = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1]) == pid:
                    found.add(int(entry.name))
            except (OSError, IndexError, ValueError):
                continue
    return found


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


def kill_mid_round_and_resume(tmp_path: Path, runner: list[str], workers_must_go: bool = True) -> None:
    """kill -9 of `arena train --runner ...` while a round's matches are on the workers (after the
    first round's checkpoint), then --resume: the in-process run's weights, log, curve and episodes."""
    args = ["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
            "--league", "scripted:1,aggressive:1", "--episodes", "16", "--eval-every", "8", "--eval-matches", "2",
            "--max-ticks", "40", "--seed", "6", "--set", "fine_tune=search", "--set", "search_matches=2",
            "--set", "search_sigma=3.0", "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    killed = tmp_path / "killed"
    command = [sys.executable, "-m", "arena.cli", *args, "--out", str(killed), *runner]
    process = subprocess.Popen(command, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    workers: set[int] = set()
    try:
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:
            workers |= {pid for child in _children(process.pid) for pid in {child} | _children(child)}
            try:
                episode = json.loads((killed / "run.json").read_text())["episode"]
            except (OSError, ValueError, KeyError):
                episode = 0
            if episode >= 4:  # the first round's checkpoint: the next round is being played
                break
            assert process.poll() is None, "the run ended before it could be killed"
            time.sleep(0.02)
        process.send_signal(signal.SIGKILL)
        process.wait()
    finally:
        if process.poll() is None:
            process.kill()
    state = json.loads((killed / "run.json").read_text())
    assert 4 <= state["episode"] < 16 and state["episode"] % 4 == 0, "the kill landed mid-run, after a round's end"
    assert workers, "the workers run in child processes of the command"
    if workers_must_go:
        deadline = time.monotonic() + 30
        while any(_alive(pid) for pid in workers) and time.monotonic() < deadline:
            time.sleep(0.2)
        assert not [pid for pid in workers if _alive(pid)], "the workers outlived the killed run"
    resumed = subprocess.run([*command, "--resume"], cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    whole = tmp_path / "whole"
    train(_setup(whole, episodes=16, eval_every=8))
    _assert_same(_results(killed), _results(whole))
    assert json.loads(resumed.stdout)["search"]["rounds"] == 4


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process tree from /proc (Linux)")
def test_a_search_killed_mid_round_on_the_pool_resumes_exactly(tmp_path):
    kill_mid_round_and_resume(tmp_path, ["--runner", "pool", "--workers", "2"])
