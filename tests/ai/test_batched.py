"""The batched trainer (`ai.learners.batched`, `arena train --envs B`): with one lane it trains
exactly as the per-lane loop does, with more it is a function of (seed, B), and bad input gets one line."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ai.learners.batched import BATCHED_OPPONENTS, BatchedTrainer, combined_step_cap
from ai.learners.config import LearnerConfig
from ai.learners.distributed import load_learner, make_learner
from ai.learners.league import Curriculum, LeagueError, Opponent
from ai.learners.train import TrainSetup, train
from arena.cli import main
from arena.games import ArenaError


def _weights(tmp_path: Path, name: str, **kwargs) -> dict[str, np.ndarray]:
    setup = TrainSetup(out=tmp_path / name, eval_matches=0, **kwargs)
    train(setup)
    return load_learner(tmp_path / name / "team.npz").weights


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert np.array_equal(a[key], b[key]), f"weights {key!r} differ"


@pytest.mark.parametrize("game, scenario, opponent, episodes, max_ticks", [
    ("rts", "10v10", "aggressive", 3, None),     # the batched `aggressive` opponent
    ("soccer", "4v4", "aggressive", 2, 120),     # the batched soccer `aggressive`, selection in one kernel call
    ("soccer", "4v4", "defensive", 2, 120),      # a lane-by-lane soccer opponent
    ("rts", "10v13", "unpredictable", 1, 150),   # a lane-by-lane RTS opponent, squads of two sizes
    ("soccer", "8v8", "defensive", 1, 60),       # soccer's eight players: selection by one max-plus kernel call
])
def test_one_lane_trains_exactly_as_the_per_lane_loop(tmp_path, monkeypatch, game, scenario, opponent, episodes,
                                                     max_ticks):
    from ai.learners import batched_selection

    kernel_calls: list[int] = []
    kernel = batched_selection.maxplus_batch
    monkeypatch.setattr(batched_selection, "maxplus_batch", lambda *args: kernel_calls.append(1) or kernel(*args))
    common = dict(game=game, scenario=scenario, learner="cgrl", opponent=opponent, episodes=episodes, seed=7,
                  max_ticks=max_ticks)
    per_lane = _weights(tmp_path, "loop", **common)
    assert not kernel_calls
    batched = _weights(tmp_path, "batched", envs=1, **common)
    _assert_same(per_lane, batched)
    # Ten marines and eight players select by the max-plus kernel (soccer's four by `select_batch`'s exact elimination).
    assert (len(kernel_calls) > 30) == (game == "rts" or scenario == "8v8"), len(kernel_calls)
    # The same episodes: each one's opponent, score difference and length.
    assert (tmp_path / "loop" / "episodes.csv").read_text() == (tmp_path / "batched" / "episodes.csv").read_text()
    assert any(np.abs(w).sum() > 0 for w in per_lane.values()), "the run learned nothing: the test compares zeros"
    assert (opponent in BATCHED_OPPONENTS[game]) == (opponent == "aggressive")


def test_several_lanes_are_a_function_of_seed_and_lane_count(tmp_path):
    # Five episodes on three lanes (in one window, `eval_every`): lanes finish at different
    # ticks, and two lanes idle at the end.
    common = dict(game="rts", scenario="10v10", learner="cgrl", opponent="aggressive", episodes=5, seed=3, envs=3,
                  eval_every=5)
    first = _weights(tmp_path, "first", **common)
    second = _weights(tmp_path, "second", **common)
    _assert_same(first, second)
    other = _weights(tmp_path, "two_lanes", **{**common, "envs": 2})
    assert any(not np.array_equal(first[k], other[k]) for k in first), "the lane count changes the update order"


@pytest.mark.parametrize("game, scenario", [("soccer", "4v4"), ("rts", "10v10")])
def test_many_lanes_updating_at_once_do_not_diverge(tmp_path, game, scenario):
    # 64 lanes each take a normalised step from the same weights in a tick: uncapped, soccer's
    # weights reached about 1e78 in these 64 episodes.
    weights = _weights(tmp_path, "wide", game=game, scenario=scenario, learner="cgrl", opponent="aggressive",
                       episodes=64, seed=1, envs=64, eval_every=64)
    largest = max(float(np.abs(w).max()) for w in weights.values())
    assert 0 < largest < 100, largest


def test_the_step_cap_binds_only_past_one_whole_step():
    assert combined_step_cap(0.1, 1) == 1.0 and combined_step_cap(0.1, 10) == 1.0
    assert combined_step_cap(0.03, 64) * 0.03 * 64 == pytest.approx(1.0)


def test_every_episode_plays_its_own_seed_whatever_the_lane_count(tmp_path):
    """A learner that learns nothing (alpha 0) plays the same episodes on 1 lane and on 4: it explores
    (epsilon 1) with the generator each episode's seed gives its lane, and loses fast."""
    from ai.learners.config import LearnerConfig

    results = {}
    for envs in (1, 4):
        learner = make_learner("cg", LearnerConfig(alpha=0.0, alpha_top=0.0, epsilon=1.0, epsilon_final=1.0), seed=0)
        trainer = BatchedTrainer("rts", "10v10", learner, "aggressive", envs)
        played = trainer.play([(k, 100 + k) for k in range(6)])
        results[envs] = [(r.episode, r.seed, r.score, r.winner, r.ticks) for r in played]
    assert results[1] == results[4]
    assert len({r[4] for r in results[1]}) > 1, "the episodes all lasted as long: the lanes never desynchronised"


def test_bad_lane_counts_learners_and_leagues_get_one_line(tmp_path):
    base = dict(game="rts", scenario="10v10", learner="cgrl", opponent="aggressive", episodes=1, seed=0,
                out=tmp_path / "run")
    with pytest.raises(ArenaError, match="envs must be an integer >= 1, got 0"):
        TrainSetup(**base, envs=0)
    with pytest.raises(ArenaError, match="trains a centralized LinearLearner, not DistributedLearner"):
        BatchedTrainer("rts", "10v10", make_learner("distcgrl"), "aggressive", 2)  # (batched_distributed's)
    league = Curriculum.single((Opponent("aggressive", 1.0), Opponent("noop", 1.0)))
    with pytest.raises(LeagueError, match="one opponent, not a league"):
        TrainSetup(**base, envs=2, curriculum=league)
    with pytest.raises(ArenaError, match="one match at a time: drop --envs"):
        TrainSetup(**{**base, "episodes": 8}, envs=2, learner_config=LearnerConfig(fine_tune="search", search_matches=2))
    train(TrainSetup(**base, eval_matches=0, envs=2))
    with pytest.raises(ArenaError, match="holds a run with envs=2"):
        train(TrainSetup(**{**base, "episodes": 2}, eval_matches=0, envs=3), resume=True)
    with pytest.raises(ArenaError, match="holds a run with envs=2"):
        train(TrainSetup(**{**base, "episodes": 2}, eval_matches=0), resume=True)


def test_arena_train_envs_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--game", "rts", "--scenario", "10v10", "--learner", "cgrl", "--opponent", "aggressive",
            "--episodes", "4", "--eval-every", "2", "--eval-matches", "1", "--select-matches", "0", "--out", str(out), "--envs", "2"]
    assert main(argv) == 0
    assert (out / "team.npz").exists()
    curve = (out / "curve.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in curve[1:]] == ["0", "2", "4"]
    assert len((out / "episodes.csv").read_text().splitlines()) == 1 + 4
    capsys.readouterr()
    assert main(argv[:-1] + ["0", "--force"]) == 2
    assert "envs must be an integer >= 1, got 0" in capsys.readouterr().err


def test_arena_experiment_envs_refuses_a_bad_lane_count(tmp_path, capsys):
    assert main(["experiment", "rts-10v10-aggressive-distributed", "--out", str(tmp_path), "--budget", "smoke",
                 "--envs", "0"]) == 2
    assert "envs must be an integer >= 1, got 0" in capsys.readouterr().err


def test_arena_experiment_envs_runs_its_runs_batched(tmp_path):
    from ai.learners.experiment import plan_experiment

    plan = plan_experiment("rts-10v10-aggressive", tmp_path, "smoke", ("cgrl",), envs=4)
    assert {setup.envs for setup in plan.run_setups({})} == {4}


def test_one_lane_equals_the_per_lane_loop_on_the_interpreted_engine_too(tmp_path):
    """Without numba (`ARENA_BATCH_PURE=1`) the batch's kernels run as plain Python: same weights."""
    import os
    import subprocess
    import sys

    probe = (
        "import sys, numpy as np\n"
        "from pathlib import Path\n"
        "from arena.games.batch import COMPILED\n"
        "from ai.learners.train import TrainSetup, train\n"
        "from ai.learners.distributed import load_learner\n"
        "assert not COMPILED\n"
        "out = Path(sys.argv[1])\n"
        "w = []\n"
        "for name, envs in (('loop', None), ('batched', 1)):\n"
        "    train(TrainSetup('rts', '10v10', 'cgrl', 'aggressive', 1, 5, out / name, eval_matches=0, envs=envs))\n"
        "    w.append(load_learner(out / name / 'team.npz').weights)\n"
        "assert all(np.array_equal(w[0][k], w[1][k]) for k in w[0]), 'weights differ'\n"
        "print('same')\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], cwd=root, capture_output=True, text=True,
                          env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "same", done.stderr[-2000:]


def test_the_batched_path_is_the_one_that_equals_the_loop(tmp_path, monkeypatch):
    """RTS CGRL takes the batched path (one max-plus kernel call for all lanes, batched problems,
    sampling and SARSA; compiled, the pair payoffs from the features' kernel without the pair
    features), and with one lane that path still trains exactly as the per-lane loop."""
    from ai.learners import batched, batched_explore, batched_features, batched_selection
    from arena.games.batch import COMPILED

    calls = {"kernel": 0, "sample": 0, "sarsa": 0, "fused": 0}

    def counted(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(batched_selection, "maxplus_batch", counted("kernel", batched_selection.maxplus_batch))
    sample_batch = batched_explore.sample_batch
    monkeypatch.setattr(batched_explore, "sample_batch",
                        lambda batch, rows, rngs: (calls.__setitem__("sample", calls["sample"] + bool(rows))
                                                   or sample_batch(batch, rows, rngs)))
    monkeypatch.setattr(batched.BatchedTrainer, "_learn_batched", counted("sarsa", batched.BatchedTrainer._learn_batched))
    monkeypatch.setattr(batched_features.RtsBatchFeatures, "chosen_pair",
                        counted("fused", batched_features.RtsBatchFeatures.chosen_pair))
    common = dict(game="rts", scenario="10v10", learner="cgrl", opponent="aggressive", episodes=2, seed=11)
    per_lane = _weights(tmp_path, "loop", **common)
    assert calls == {"kernel": 0, "sample": 0, "sarsa": 0, "fused": 0}
    _assert_same(per_lane, _weights(tmp_path, "batched", envs=1, **common))
    assert (tmp_path / "loop" / "episodes.csv").read_text() == (tmp_path / "batched" / "episodes.csv").read_text()
    assert calls["kernel"] > 100 and calls["sample"] > 10 and calls["sarsa"] > 100, calls
    assert (calls["fused"] > 100) == (COMPILED and batched_features.fused_payoffs()), calls


def test_payoffs_over_the_batch_equal_each_lanes_own_product():
    """The batched path's payoffs (one matmul over every lane's features) are bit-equal to the
    per-lane learner's (`decision.unary @ w`, `decision.pair @ w` on its lane's slice)."""
    g = np.random.default_rng(0)
    for _ in range(50):
        lanes = int(g.integers(1, 65))
        sizes = g.integers(0, 20, size=lanes)
        pair = g.normal(size=(int(sizes.sum()), 9, 9, 9)) * (g.random((int(sizes.sum()), 9, 9, 9)) < 0.5)
        unary = g.normal(size=(lanes, 10, 9, 23))
        w_pair, w_unary = g.normal(size=9), g.normal(size=23)
        together_pair, together_unary = pair @ w_pair, unary @ w_unary
        start = 0
        for k, size in enumerate(sizes.tolist()):
            alone = np.array(pair[start:start + size])  # a lane's own array, as its decision holds it
            assert np.array_equal(alone @ w_pair, together_pair[start:start + size])
            assert np.array_equal(np.array(unary[k]) @ w_unary, together_unary[k])
            start += size


@pytest.mark.parametrize("learner, config", [
    ("cgrl", LearnerConfig(top_scope="agent")),      # per-agent switches: a pair constraint needs both agents'
    ("cgrl", LearnerConfig(constraints="v1")),       # the library whose unary constraints may leave one action
    ("unary", LearnerConfig()),
    ("cg", LearnerConfig()),                          # no top level, no constraints
    ("cgrl", LearnerConfig(relational=False, trace_lambda=0.5)),  # per-agent weights, traces: SARSA lane by lane
    ("cgrl", LearnerConfig(dead_feature=True)),       # the dead marines' term, in the batched features too
])
def test_one_lane_on_the_batched_path_equals_the_loop_for_every_learner_setting(tmp_path, learner, config):
    common = dict(game="rts", scenario="10v10", learner=learner, opponent="aggressive", episodes=1, seed=5,
                  learner_config=config)
    per_lane = _weights(tmp_path, "loop", **common)
    _assert_same(per_lane, _weights(tmp_path, "batched", envs=1, **common))
    assert (tmp_path / "loop" / "episodes.csv").read_text() == (tmp_path / "batched" / "episodes.csv").read_text()
    assert np.abs(per_lane["unary"]).sum() > 0, "the run learned nothing: the test compares zeros"


def test_the_last_ticks_steps_gathered_train_as_the_steps_one_by_one(monkeypatch):
    """The pending steps' values, gradients and norms gathered from the last tick's arrays
    (`_TickSteps.previous_values`) give the weights that the steps one by one give
    (`_previous_values`, from each lane's own step), to the bit, over 6 lanes that end at different ticks."""
    from ai.learners import batched
    from arena.seeding import derive_seed

    def trained() -> dict[str, np.ndarray]:
        learner = make_learner("cgrl", seed=3)
        BatchedTrainer("rts", "10v10", learner, "aggressive", 6).play([(k, derive_seed(3, k)) for k in range(8)])
        assert learner.weights is not None
        return learner.weights

    gathered = []
    previous_values = batched._TickSteps.previous_values
    monkeypatch.setattr(batched._TickSteps, "previous_values",
                        lambda self, rows, *w: gathered.append(len(rows)) or previous_values(self, rows, *w))
    fast = trained()
    assert len(gathered) > 100 and max(gathered) == 6, gathered
    monkeypatch.setattr(batched, "_pending_values", batched._previous_values)
    one_by_one = trained()
    _assert_same(fast, one_by_one)
    assert all(np.array_equal(np.signbit(fast[key]), np.signbit(one_by_one[key])) for key in fast)
