"""League and curriculum training: parsing and bad input, seeded opponent draws, the self-play
pool, exact resumption after a kill -9, and evaluation against the fixed opponent."""

from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from ai.learners.league import Curriculum, LeagueError, LeagueState, Opponent, Phase, load_curriculum, parse_league
from ai.learners.linear import LinearLearner
from ai.learners.train import TrainSetup, evaluate, run_seeds, train
from arena.games.base import ArenaError

ROOT = Path(__file__).resolve().parents[2]
TIMINGS = ("seconds_per_episode", "ticks_per_second")


def _setup(out: Path, curriculum: Curriculum | None, episodes: int = 8, seed: int = 3, **kwargs) -> TrainSetup:
    return TrainSetup("soccer", "4v4", "cgrl", "scripted", episodes=episodes, seed=seed, out=out,
                      eval_every=kwargs.pop("eval_every", 4), eval_matches=kwargs.pop("eval_matches", 2),
                      max_ticks=30, curriculum=curriculum, **kwargs)


def _self_play(snapshot_every: int = 2, pool_size: int = 2) -> Curriculum:
    return Curriculum((Phase(parse_league("aggressive"), 2), Phase(parse_league("aggressive:1,scripted:1,self:2"))),
                      snapshot_every=snapshot_every, pool_size=pool_size)


def _episodes(out: Path) -> list[dict[str, str]]:
    with open(out / "episodes.csv") as handle:
        return list(csv.DictReader(handle))


def _curve(out: Path) -> list[dict]:
    return [{k: v for k, v in row.items() if k not in TIMINGS} for row in json.loads((out / "run.json").read_text())["curve"]]


def _assert_same_weights(a: Path, b: Path) -> None:
    first, second = LinearLearner.load(a), LinearLearner.load(b)
    assert first.weights.keys() == second.weights.keys()
    for key in first.weights:
        np.testing.assert_array_equal(first.weights[key], second.weights[key])


def test_a_league_string_parses_specs_weights_and_self():
    league = parse_league("aggressive:1, scripted(goal=2):2.5,self,cgrl:soccer_4v4,cgrl:soccer_4v4:3")
    assert league == (Opponent("aggressive", 1.0), Opponent("scripted(goal=2)", 2.5), Opponent("self", 1.0),
                      Opponent("cgrl:soccer_4v4", 1.0), Opponent("cgrl:soccer_4v4", 3.0))


@pytest.mark.parametrize("text, message", [
    ("aggressive:-1", "the weight of 'aggressive' must be a finite number >= 0, got -1.0"),
    ("aggressive:inf", "must be a finite number"),
    ("aggressive:0,self:0", "every weight is 0"),
    ("aggressive,,self", "an empty entry"),
    ("scripted(goal=", "bad team spec"),
])
def test_impossible_weights_and_malformed_specs_name_the_problem(text, message):
    with pytest.raises(LeagueError, match=message.replace("(", r"\(").replace(")", r"\)")) as caught:
        parse_league(text)
    assert "\n" not in str(caught.value)


def test_an_unknown_opponent_or_learner_in_a_curriculum_is_one_line(tmp_path):
    with pytest.raises(LeagueError, match="league opponent 'agressive': unknown team 'agressive' for soccer"):
        _setup(tmp_path, Curriculum.single(parse_league("agressive:1,self:1")))
    (tmp_path / "junk.npz").write_bytes(b"not a team")
    with pytest.raises(LeagueError, match="cannot read team file"):
        _setup(tmp_path, Curriculum.single(parse_league(f"cgrl(path={tmp_path / 'junk.npz'})")))
    file = tmp_path / "c.toml"
    file.write_text('learner = "cgrll"\n[[phase]]\nleague = "aggressive"\n')
    with pytest.raises(LeagueError, match="unknown learner 'cgrll' in the curriculum"):
        load_curriculum(file)
    file.write_text('learner = "unary"\n[[phase]]\nleague = "aggressive"\n')
    with pytest.raises(LeagueError, match="the curriculum is written for unary, not cgrl"):
        _setup(tmp_path, load_curriculum(file))
    for text, message in [('[[phase]]\nleague = "aggressive"\n[[phase]]\nleague = "self"\n', "phase 1 needs `episodes`"),
                          ('[[phase]]\nleague = { aggressive = -2 }\n', "the weight of 'aggressive' must be"),
                          ('[[phase]]\nleague = "a"\nrounds = 3\n', "unknown key 'rounds'"),
                          ('pool_size = 0\n[[phase]]\nleague = "self"\n', "pool_size must be >= 1"),
                          ("[[phase]\n", "not valid TOML"), ("snapshot_every = 5\n", "needs at least one [[phase]]")]:
        file.write_text(text)
        with pytest.raises(LeagueError, match=message.replace("[", r"\[")):
            load_curriculum(file)


def test_self_play_needs_alike_squads(tmp_path):
    with pytest.raises(LeagueError, match="self-play needs a scenario whose two squads are alike, not 10v13"):
        TrainSetup("rts", "10v13", "cgrl", "aggressive", 4, 0, tmp_path, curriculum=Curriculum.single(parse_league("self")))


def test_the_curriculum_file_reads_phases_and_the_example_file_loads(tmp_path):
    file = tmp_path / "c.toml"
    file.write_text('snapshot_every = 7\npool_size = 2\n[[phase]]\nepisodes = 3\nleague = "aggressive"\n'
                    '[[phase]]\nleague = { scripted = 2, self = 1 }\n')
    curriculum = load_curriculum(file)
    assert (curriculum.snapshot_every, curriculum.pool_size) == (7, 2)
    assert [curriculum.phase_of(e) for e in range(5)] == [0, 0, 0, 1, 1]
    assert curriculum.phases[1].league == (Opponent("scripted", 2.0), Opponent("self", 1.0))
    assert load_curriculum(ROOT / "examples" / "curriculum.toml").self_play


def test_draws_follow_the_weights_and_the_pool():
    league = LeagueState.fresh(11)
    phase = Phase(parse_league("aggressive:1,scripted:3,random:0"))
    drawn = [league.draw(phase) for _ in range(4000)]
    assert "random" not in drawn
    assert abs(drawn.count("scripted") / len(drawn) - 0.75) < 0.03
    assert league.add_snapshot(5, pool_size=2) == [] and league.add_snapshot(10, pool_size=2) == [0]
    selves = {league.draw(Phase(parse_league("self"))) for _ in range(50)}
    assert selves == {"self@5", "self@10"}
    again = LeagueState.from_data(json.loads(json.dumps(league.to_data())))
    assert [again.draw(phase) for _ in range(20)] == [league.draw(phase) for _ in range(20)]


def test_a_league_run_is_deterministic_records_its_opponents_and_bounds_its_pool(tmp_path):
    summaries = [train(_setup(tmp_path / name, _self_play())) for name in ("a", "b")]
    _assert_same_weights(tmp_path / "a" / "team.npz", tmp_path / "b" / "team.npz")
    episodes = _episodes(tmp_path / "a")
    assert episodes == _episodes(tmp_path / "b") and [int(row["episode"]) for row in episodes] == list(range(1, 9))
    assert {row["opponent"] for row in episodes[:2]} == {"aggressive"}, "phase 0 plays its own league"
    opponents = {row["opponent"] for row in episodes}
    assert opponents & {"scripted"} and any(name.startswith("self@") for name in opponents)
    for row in episodes:
        if row["opponent"].startswith("self@"):
            snapshot = int(row["opponent"][5:])
            assert snapshot < int(row["episode"]) and snapshot % 2 == 0
    assert summaries[0]["pool"] == [4, 6] and sorted(p.name for p in (tmp_path / "a" / "league").iterdir()) == \
        ["self_4.npz", "self_6.npz"]
    counts = [row["opponents"] for row in summaries[0]["curve"]]
    assert counts[0] == "" and sum(int(part.split("=")[1]) for c in counts[1:] for part in c.split(";")) == 8
    other_seed = train(_setup(tmp_path / "c", _self_play(), seed=4))
    assert _episodes(tmp_path / "c") != episodes and other_seed["curve"] != summaries[0]["curve"]


def test_evaluation_plays_the_fixed_opponent_not_the_league(tmp_path):
    summary = train(_setup(tmp_path / "run", Curriculum.single(parse_league("aggressive:1,self:1"), 2, 2), episodes=4))
    team = LinearLearner.load(summary["team"])
    plain = _setup(tmp_path / "plain", None, episodes=4)
    again = evaluate(plain, team, run_seeds(plain)["evaluation"])
    assert {k: round(v, 6) for k, v in again.items()} == \
        {k: summary["curve"][-1][k] for k in again}, "the final evaluation is against scripted, on the evaluation seeds"


def test_nothing_trained_is_overwritten_and_a_damaged_snapshot_is_named(tmp_path):
    out = tmp_path / "run"
    train(_setup(out, _self_play()))
    with pytest.raises(ArenaError, match="already holds a run: pass --resume"):
        train(_setup(out, _self_play()))
    with pytest.raises(LeagueError, match="another league or curriculum"):
        train(_setup(out, Curriculum.single(parse_league("aggressive"))), resume=True)
    (out / "league" / "self_6.npz").write_bytes(b"\x00 damaged")
    with pytest.raises(LeagueError, match=f"the league's snapshot {out / 'league' / 'self_6.npz'} is damaged"):
        train(_setup(out, _self_play()), resume=True)
    (out / "league" / "self_6.npz").unlink()
    with pytest.raises(LeagueError, match="self_6.npz is missing"):
        train(_setup(out, _self_play()), resume=True)
    fresh = train(_setup(out, _self_play()), force=True)
    assert fresh["pool"] == [4, 6] and (out / "league" / "self_6.npz").exists()


def test_a_resume_deletes_the_snapshots_its_checkpoint_dropped(tmp_path):
    """A kill between a checkpoint and the deletion of the snapshots it dropped leaves their files:
    the resume deletes every snapshot its pool does not name, and keeps the pool's."""
    out = tmp_path / "run"
    train(_setup(out, _self_play(), episodes=8))
    for left_behind in ("self_2.npz", "self_8.npz"):
        (out / "league" / left_behind).write_bytes((out / "league" / "self_4.npz").read_bytes())
    summary = train(_setup(out, _self_play(), episodes=8), resume=True)
    assert summary["pool"] == [4, 6]
    assert sorted(p.name for p in (out / "league").iterdir()) == ["self_4.npz", "self_6.npz"]


def test_the_cli_trains_a_league_and_refuses_bad_input(tmp_path, capsys):
    from arena.cli import main

    base = ["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
            "--episodes", "3", "--eval-matches", "1", "--max-ticks", "20", "--out", str(tmp_path / "run")]
    assert main(base + ["--league", "aggressive:1,self:1", "--snapshot-every", "1", "--pool-size", "2"]) == 0
    assert "training episodes by opponent:" in capsys.readouterr().out
    assert main(base + ["--league", "aggressive:0"]) == 2
    assert capsys.readouterr().err.strip() == ("arena: error: --league: every weight is 0; at least one opponent "
                                               "needs a weight > 0")
    assert main(base + ["--league", "aggressive", "--curriculum", "x.toml"]) == 2
    assert "give --league or --curriculum, not both" in capsys.readouterr().err
    assert main(base + ["--league", "aggressive:1,self:1", "--snapshot-every", "1", "--pool-size", "2"]) == 2
    assert "already holds a run" in capsys.readouterr().err


@pytest.mark.slow
def test_a_killed_league_run_resumes_exactly(tmp_path):
    """kill -9 of `arena train` mid-run (between two curve rows, with a pool that has dropped
    snapshots), then --resume: weights, curve, episodes and pool equal an uninterrupted run's."""
    args = ["train", "--game", "soccer", "--scenario", "4v4", "--learner", "cgrl", "--opponent", "scripted",
            "--episodes", "14", "--eval-every", "5", "--eval-matches", "2", "--max-ticks", "30", "--seed", "5",
            "--league", "aggressive:1,scripted:1,self:2", "--snapshot-every", "2", "--pool-size", "2", "--json"]
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    whole = subprocess.run([sys.executable, "-m", "arena.cli", *args, "--out", str(tmp_path / "whole")], cwd=ROOT,
                           env=env, capture_output=True, text=True, timeout=120)
    assert whole.returncode == 0, whole.stderr
    killed = tmp_path / "killed"
    process = subprocess.Popen([sys.executable, "-m", "arena.cli", *args, "--out", str(killed)], cwd=ROOT, env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        try:
            episode = json.loads((killed / "run.json").read_text())["episode"]
        except (OSError, ValueError, KeyError):
            episode = 0
        if episode >= 6:  # a snapshot checkpoint past the first curve row, its window open
            break
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    process.wait()
    state = json.loads((killed / "run.json").read_text())
    assert 6 <= state["episode"] < 14, "the kill landed mid-run"
    resumed = subprocess.run([sys.executable, "-m", "arena.cli", *args, "--out", str(killed), "--resume"], cwd=ROOT,
                             env=env, capture_output=True, text=True, timeout=120)
    assert resumed.returncode == 0, resumed.stderr
    _assert_same_weights(tmp_path / "whole" / "team.npz", killed / "team.npz")
    assert _curve(tmp_path / "whole") == _curve(killed)
    assert _episodes(tmp_path / "whole") == _episodes(killed)
    assert json.loads(resumed.stdout)["pool"] == json.loads(whole.stdout)["pool"] == [10, 12]
    assert sorted(p.name for p in (killed / "league").iterdir()) == ["self_10.npz", "self_12.npz"]
