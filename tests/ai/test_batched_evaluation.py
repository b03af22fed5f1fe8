"""Greedy matches over lanes (`BatchedTrainer.evaluate`, `ai.learners.train.BatchedMatches`): the
weights are frozen, so every lane's match is the match loop's, to the winner, score and tick, with
the learner on either side, against a batched or a lane-by-lane opponent; and a batched run's
curve, evaluated on lanes, is the one the per-match evaluation gives."""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ai.learners import train as train_module
from ai.learners.batched import BATCHED_OPPONENTS, BatchedTrainer
from ai.learners.distributed import load_learner, make_learner
from ai.learners.linear import LinearLearner
from ai.learners.train import BatchedMatches, Game, Matches, TrainSetup, train
from arena.games import ArenaError
from arena.games.batch import COMPILED
from arena.testing.skips import missing

ROOT = Path(__file__).resolve().parents[2]
SEEDS = [11, 12, 13, 14, 15, 16, 17]
"""Sides alternate (match k on side k % 2): four matches on side 0, three on side 1."""

CASES = [  # game, scenario, learner, opponent, max_ticks
    ("rts", "10v10", "cgrl", "aggressive", 150),    # batched opponent, max-plus over the batch
    ("rts", "10v10", "cg", "scripted", 300),        # lane-by-lane opponent (it closes in slowly)
    ("rts", "10v13", "cgrl", "unpredictable", 150),  # squads of two sizes: the learner's ten move to side 1
    ("rts", "10v10", "independent", "aggressive", 150),  # the batch's features, each lane choosing alone
    ("soccer", "4v4", "cgrl", "aggressive", 120),   # batched opponent, exact elimination over the batch
    ("soccer", "4v4", "unary", "random", 120),      # lane-by-lane opponent
    ("soccer", "8v8", "cgrl", "defensive", 100),    # eight players: max-plus over the batch, on either side
]


def _setup(out: Path, game: str, scenario: str, learner: str, opponent: str, max_ticks: int, **changes) -> TrainSetup:
    return TrainSetup(**{"game": game, "scenario": scenario, "learner": learner, "opponent": opponent, "episodes": 3,
                         "seed": 4, "out": out, "max_ticks": max_ticks, "eval_matches": 0, "envs": 2, **changes})


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A learner of each case after three batched training episodes (non-trivial weights), by case."""
    learners: dict[tuple, tuple[TrainSetup, Path]] = {}

    def get(case: tuple) -> tuple[TrainSetup, LinearLearner, Path]:
        if case not in learners:
            setup = _setup(tmp_path_factory.mktemp("run"), *case)
            train(setup)
            learners[case] = (setup, setup.out / "team.npz")
        setup, path = learners[case]
        learner = load_learner(path)
        assert any(np.abs(w).sum() > 0 for w in learner.weights.values()), "untrained: the test would compare zeros"
        return setup, learner, path
    return get


def _played(results: list[dict]) -> list[tuple]:
    return [(r["winner"], list(r["score"]), r["ticks"]) for r in results]


@pytest.mark.parametrize("case", CASES, ids=["-".join(map(str, case[:4])) for case in CASES])
def test_greedy_lanes_play_the_match_loops_matches(trained, case):
    setup, learner, _ = trained(case)
    games = [Game(seed, k % 2, setup.opponent) for k, seed in enumerate(SEEDS)]
    expected = _played(Matches(setup).play(learner, games, "evaluation"))
    weights = {key: value.copy() for key, value in learner.weights.items()}
    episode = learner.episode
    # All of a side's games at once, and on two lanes that take the next game as they finish.
    for lanes in (64, 2):
        assert _played(BatchedMatches(setup, lanes=lanes).play(learner, games, "evaluation")) == expected, lanes
    assert all(np.array_equal(weights[key], learner.weights[key]) for key in weights), "greedy play wrote weights"
    assert learner.episode == episode
    assert len(set(map(str, expected))) > 1, "every match ended alike: the comparison cannot tell lanes apart"
    assert (case[3] in BATCHED_OPPONENTS[case[0]]) == (case[3] == "aggressive")


def test_the_evaluation_trainer_plays_the_side_it_is_given(trained):
    setup, learner, _ = trained(CASES[0])
    trainer = BatchedTrainer("rts", "10v10", learner, "aggressive", 3, {"max_ticks": 150}, side=1)
    assert trainer.side == 1 and trainer.opponent_side == 0
    assert trainer.features is not None and list(trainer.features.units) == list(trainer.units[1])
    results = trainer.evaluate(SEEDS[:3])
    expected = _played(Matches(setup).play(learner, [Game(seed, 1, "aggressive") for seed in SEEDS[:3]], "x"))
    assert [(r.winner, list(r.score), r.ticks) for r in results] == expected
    with pytest.raises(ArenaError, match="the learner's side must be 0 or 1, got 2"):
        BatchedTrainer("rts", "10v10", make_learner("cgrl"), "aggressive", 2, side=2)


def test_the_interpreted_kernels_play_the_same_greedy_matches(trained):
    """With `ARENA_BATCH_PURE=1` (no numba) the lanes' matches are the match loop's too."""
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): "
                "the suite already runs the interpreted kernels")
    paths = [str(trained(case)[2]) for case in (CASES[0], CASES[4])]
    probe = (
        "import sys\n"
        "from pathlib import Path\n"
        "from arena.games.batch import COMPILED\n"
        "from ai.learners.distributed import load_learner\n"
        "from ai.learners.train import BatchedMatches, Game, Matches, TrainSetup\n"
        "assert not COMPILED\n"
        "for path, (game, scenario, ticks) in zip(sys.argv[1:], [('rts', '10v10', 150), ('soccer', '4v4', 120)]):\n"
        "    setup = TrainSetup(game, scenario, 'cgrl', 'aggressive', 1, 4, Path('unused'), max_ticks=ticks, envs=2)\n"
        "    learner = load_learner(path)\n"
        "    games = [Game(seed, k % 2, 'aggressive') for k, seed in enumerate([11, 12, 13, 14])]\n"
        "    played = lambda rs: [(r['winner'], list(r['score']), r['ticks']) for r in rs]\n"
        "    assert played(BatchedMatches(setup).play(learner, games, 'x')) == played(Matches(setup).play(learner, games, 'x')), game\n"
        "print('same')\n"
    )
    done = subprocess.run([sys.executable, "-c", probe, *paths], cwd=ROOT, capture_output=True, text=True,
                          env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "same", done.stderr[-2000:]


TIMED = ("seconds_per_episode", "ticks_per_second")
"""The curve's wall-clock columns (the rest is a function of the run)."""


@pytest.mark.parametrize("game, scenario, opponent, max_ticks", [("rts", "10v10", "aggressive", 150),
                                                                 ("soccer", "4v4", "random", 100)])
def test_a_batched_runs_curve_is_the_per_match_evaluations(tmp_path, monkeypatch, game, scenario, opponent, max_ticks):
    common = dict(game=game, scenario=scenario, learner="cgrl", opponent=opponent, max_ticks=max_ticks, episodes=4,
                  eval_every=2, eval_matches=3, select_matches=2)
    evaluated = []
    original = BatchedTrainer.evaluate

    def counted(self, seeds):
        evaluated.append(len(seeds))
        return original(self, seeds)

    monkeypatch.setattr(BatchedTrainer, "evaluate", counted)
    train(_setup(tmp_path / "lanes", **common))
    # Three curve points, each a call of both sides: 3 + 2 matches on side 0 and on side 1, 2 + 1 more.
    assert evaluated == [3, 2] * 3, evaluated
    monkeypatch.setattr(train_module, "BatchedMatches", Matches)
    train(_setup(tmp_path / "per_match", **common))
    assert len(evaluated) == 6, "the reference run evaluated on lanes too"

    def curve(name: str) -> list[dict[str, str]]:
        with open(tmp_path / name / "curve.csv") as handle:
            return [{k: v for k, v in row.items() if k not in TIMED} for row in csv.DictReader(handle)]

    assert curve("lanes") == curve("per_match")
    assert [row["episode"] for row in curve("lanes")] == ["0", "2", "4"]
    assert len({row["score_diff"] + row["select_score_diff"] for row in curve("lanes")}) > 1, "a flat curve compares little"
    for saved in ("best.npz", "team.npz"):
        a, b = load_learner(tmp_path / "lanes" / saved).weights, load_learner(tmp_path / "per_match" / saved).weights
        assert all(np.array_equal(a[key], b[key]) for key in a), saved
