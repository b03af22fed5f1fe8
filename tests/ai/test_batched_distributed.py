"""The distributed learners over lanes (`ai.learners.batched_distributed`, `arena train --envs B`
with distcgrl or distrel): with one lane they train exactly as the per-lane loop does (weights,
episodes, messages), with more they are a function of (seed, B), and their greedy matches over
lanes are the match loop's."""

from __future__ import annotations

import copy
import csv
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ai.learners import batched_selection
from ai.learners.batched import BATCHED_OPPONENTS, _sanitized, check_envs
from ai.learners.batched_distributed import BatchedDistributedTrainer, batched_trainer
from ai.learners.config import LearnerConfig
from ai.learners.distributed import DistributedLearner, GroupChoice, _group_batch, load_learner, make_learner
from ai.learners.domain import ConstraintInstance
from ai.learners.linear import narrows
from arena.games.batch import COMPILED
from arena.testing.skips import missing
from ai.learners.train import TrainSetup, _match, side_overrides, train
from arena.cli import main
from arena.games import ArenaError

SEEDS = [21, 22, 23]


def _setup(tmp_path: Path, game: str, scenario: str, kind: str, opponent: str, max_ticks: int,
           config: LearnerConfig) -> TrainSetup:
    return TrainSetup(game=game, scenario=scenario, learner=kind, opponent=opponent, episodes=len(SEEDS), seed=0,
                      out=tmp_path, max_ticks=max_ticks, eval_matches=0, learner_config=config)


def _per_lane_loop(setup: TrainSetup, seeds: list[int]) -> tuple[DistributedLearner, list[dict[str, Any]]]:
    """`ai.learners.train`'s loop: one training match after another through the match loop."""
    learner = make_learner(setup.learner, setup.learner_config)
    assert isinstance(learner, DistributedLearner)
    results = []
    for episode, seed in enumerate(seeds):
        learner.training, learner.episode = True, episode
        results.append(_match(setup, learner, seed))
    return learner, results


def _assert_same_weights(a: DistributedLearner, b: DistributedLearner) -> None:
    assert a.weights is not None and b.weights is not None and a.weights.keys() == b.weights.keys()
    for key in a.weights:
        assert np.array_equal(a.weights[key], b.weights[key]), f"weights {key!r} differ"


@pytest.mark.parametrize("game, scenario, kind, opponent, max_ticks, base", [
    ("rts", "10v10", "distcgrl", "aggressive", 150, "cgrl"),     # the batched opponent
    ("rts", "10v10", "distrel", "unpredictable", 300, "cgrl"),   # a lane-by-lane opponent (slow to close in)
    ("rts", "10v10", "distrel", "aggressive", 150, "cg"),        # no top level
    ("soccer", "8v8", "distrel", "aggressive", 120, "cgrl"),
    ("soccer", "8v8", "distcgrl", "defensive", 120, "cg"),
    ("soccer", "8v8", "distcgrl", "aggressive", 120, "cgrl"),
])
def test_one_lane_trains_exactly_as_the_per_lane_loop(tmp_path, game, scenario, kind, opponent, max_ticks, base):
    setup = _setup(tmp_path, game, scenario, kind, opponent, max_ticks, LearnerConfig(distributed_base=base))
    loop, played = _per_lane_loop(setup, SEEDS)
    learner = make_learner(kind, setup.learner_config)
    assert isinstance(learner, DistributedLearner)
    trainer = batched_trainer(game, scenario, learner, opponent, 1, {"max_ticks": max_ticks})
    assert isinstance(trainer, BatchedDistributedTrainer) and trainer.features is not None  # the batch's features
    results = trainer.play(list(enumerate(SEEDS)))
    _assert_same_weights(loop, learner)
    assert ("top" in learner.weights) == (base == "cgrl")
    assert [(r.score, r.ticks) for r in results] == [(tuple(m["score"]), m["ticks"]) for m in played]
    assert learner.network.by_kind == loop.network.by_kind and learner.decisions == loop.decisions
    assert sum(r.messages for r in results) == loop.network.total > 0
    assert np.abs(loop.weights["unary"]).sum() > 0, "nothing learned: the test would compare zeros"
    assert (opponent in BATCHED_OPPONENTS[game]) == (trainer._batched_opponent is not None)


def test_one_lane_trains_as_the_loop_when_each_lane_decides_from_its_observation(tmp_path):
    """A domain the batch's features do not cover (the `random` constraint library) decides lane by lane."""
    setup = _setup(tmp_path, "rts", "10v10", "distrel", "aggressive", 120, LearnerConfig(constraints="random"))
    loop, _ = _per_lane_loop(setup, SEEDS[:2])
    learner = make_learner("distrel", setup.learner_config)
    trainer = batched_trainer("rts", "10v10", learner, "aggressive", 1, {"max_ticks": 120})
    assert isinstance(trainer, BatchedDistributedTrainer) and trainer.features is None
    trainer.play(list(enumerate(SEEDS[:2])))
    assert isinstance(learner, DistributedLearner)
    _assert_same_weights(loop, learner)
    assert learner.network.by_kind == loop.network.by_kind


@pytest.mark.parametrize("game, scenario, kind, opponent, max_ticks", [
    ("rts", "10v10", "distcgrl", "aggressive", 150), ("soccer", "8v8", "distrel", "aggressive", 120)])
def test_the_groups_selection_in_the_batch_kernels_equals_the_python_reference(tmp_path, monkeypatch, game, scenario,
                                                                               kind, opponent, max_ticks):
    """`DistributedLearner.batch_kernels` (the batch kernels for the groups' max-plus, bottom and top
    level, and their exploration draws) change nothing of the per-lane loop: the same weights,
    matches and messages of every kind."""
    setup = _setup(tmp_path, game, scenario, kind, opponent, max_ticks, LearnerConfig())
    fast, fast_played = _per_lane_loop(setup, SEEDS)
    monkeypatch.setattr(DistributedLearner, "batch_kernels", False)
    reference, reference_played = _per_lane_loop(setup, SEEDS)
    _assert_same_weights(fast, reference)
    assert [(m["score"], m["ticks"]) for m in fast_played] == [(m["score"], m["ticks"]) for m in reference_played]
    assert fast.network.by_kind == reference.network.by_kind
    assert min(reference.network.by_kind[kind] for kind in ("maxplus", "top_maxplus", "explore")) > 0


def _random_groups(g: np.random.Generator, team: int = 12, size: int = 4, actions: int = 7
                   ) -> tuple[np.ndarray, np.ndarray, list[GroupChoice]]:
    """A team's mask and unary payoffs and groups of `size` of its agents (some the agents 0 ..
    size - 1, whose indices are their own) with edges (now and then one reversed or repeated, which
    the kernel does not take), unary instances (several of one index on an agent, narrow ones the
    floor refuses) and pair instances on edges and on pairs that are no edge, either way round,
    several of one index on a pair, some allowing every pair; now and then a group constraint."""
    mask = g.random((team, actions)) < 0.7
    mask[:, 0] = True
    q_unary = np.round(g.normal(size=(team, actions)), 1)
    groups = []
    for _ in range(40):
        members = list(range(size)) if g.random() < 0.3 else sorted(g.choice(team, size, replace=False).tolist())
        pairs = [(a, b) for k, a in enumerate(members) for b in members[k + 1:]]
        edges = [pair for pair in pairs if g.random() < 0.4]
        if edges and g.random() < 0.05:
            edges[0] = edges[0][::-1]
        if edges and g.random() < 0.05:
            edges.append(edges[-1])
        instances = [ConstraintInstance(int(g.integers(2, 5)), "unary", (agent,), g.random(actions) < g.uniform(0.1, 0.7))
                     for agent in members for _ in range(int(g.integers(0, 3)))]
        for a, b in pairs:
            for _ in range(int(g.integers(0, 3)) if g.random() < 0.4 else 0):
                allowed = np.ones((actions, actions), dtype=bool) if g.random() < 0.15 else g.random((actions,) * 2) < 0.6
                instances.append(ConstraintInstance(int(g.integers(0, 2)), "pair", (a, b) if g.random() < 0.5 else (b, a),
                                                    allowed))
        if g.random() < 0.05:
            instances.append(ConstraintInstance(0, "group", tuple(members[:3]), np.ones((actions,) * 3, dtype=bool)))
        g.shuffle(instances)
        payoff = np.round(g.normal(size=(len(edges), actions, actions)), 1)
        group = GroupChoice(members, np.array(edges, dtype=np.int64).reshape(-1, 2), payoff, instances)
        if not group.alone:
            groups.append(group)
    return mask, q_unary, groups


@pytest.mark.parametrize("compiled", [True, False])
def test_the_groups_problems_built_together_are_each_groups_lane_problem(monkeypatch, compiled):
    """`_group_batch` (the groups' problems in one `build_problems`, compiled and numpy) gives, group
    by group, `batched_selection.lane_problem` of the group under all its instances, the problem
    `_solve_tier` builds alone: the same masks, payoffs, edges (a pair constraint's pair with no
    coordination edge among them) and constraint tables; the groups the kernel cannot take left out."""
    if compiled and not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): numpy builds them")
    monkeypatch.setattr(batched_selection, "COMPILED", compiled)
    g = np.random.default_rng(8)
    learner = make_learner("distcgrl")
    seen = dict.fromkeys(("groups", "left_out", "refused", "no_edge", "repeated_pair"), 0)
    for _ in range(30):
        mask, q_unary, groups = _random_groups(g)
        jobs = [(learner, group, mask, q_unary) for group in groups]
        expected = []
        for group in groups:
            local_edges, remapped = group.local(group.instances)
            expected.append(batched_selection.lane_problem(mask[group.members], q_unary[group.members], local_edges,
                                                           group.payoff, remapped, 2, None))
        built = _group_batch(jobs, 2)
        assert built is not None
        batch, solvable = built
        assert [job[1] for job in solvable] == [group for group, want in zip(groups, expected) if want is not None]
        wanted = [want for want in expected if want is not None]
        for r, (want, (_, group, _, _)) in enumerate(zip(wanted, solvable)):
            got = batch.lane(r, g, lambda: None)
            for name in ("U0", "pi", "pj", "F", "constrained"):
                a, b = getattr(got, name), getattr(want, name)
                assert a.shape == b.shape and np.array_equal(a, b), name
                assert np.array_equal(np.signbit(a), np.signbit(b)), name
            assert np.array_equal(batch.masks[r], np.isfinite(want.U0))
            edges = {tuple(sorted(e)) for e in group.edges.tolist()}
            pairs = [(tuple(sorted(c.agents)), c.cc) for c in group.instances if c.kind == "pair"]
            seen["no_edge"] += sum(pair not in edges for pair, _ in pairs)
            seen["repeated_pair"] += len(pairs) - len(set(pairs))
            for agent in group.members:
                allowed = mask[agent]
                for c in sorted((c for c in group.instances if c.kind == "unary" and c.agents[0] == agent),
                                key=lambda c: c.cc):
                    narrowed = narrows(allowed, c.allowed, 2)
                    seen["refused"] += narrowed is None
                    allowed = allowed if narrowed is None else narrowed
        seen["groups"] += len(solvable)
        seen["left_out"] += len(groups) - len(solvable)
    assert min(seen.values()) > 10, seen


def _lanes_run(kind: str, lanes: int, game: str = "rts", scenario: str = "10v10") -> DistributedLearner:
    learner = make_learner(kind, LearnerConfig(), seed=0)
    assert isinstance(learner, DistributedLearner)
    batched_trainer(game, scenario, learner, "aggressive", lanes, {"max_ticks": 120}).play(
        [(k, 40 + k) for k in range(5)])
    return learner


@pytest.mark.parametrize("kind, game, scenario", [("distrel", "rts", "10v10"), ("distcgrl", "soccer", "8v8")])
def test_several_lanes_are_a_function_of_seed_and_lane_count(kind, game, scenario):
    # Five episodes on three lanes: lanes finish at different ticks, and two idle at the end.
    first, second = _lanes_run(kind, 3, game, scenario), _lanes_run(kind, 3, game, scenario)
    _assert_same_weights(first, second)
    assert first.network.by_kind == second.network.by_kind
    other = _lanes_run(kind, 2, game, scenario)
    assert first.weights is not None and other.weights is not None
    assert any(not np.array_equal(first.weights[k], other.weights[k]) for k in first.weights), \
        "the lane count changes the update order"


def _copy_lane(lane: Any) -> DistributedLearner:
    """A copy of a lane's learner as it stands (its weights copied too), taking decisions as the lane does."""
    given = lane.domain  # the batch hands the lane its decisions (`batched._GivenDecisions`)
    lane.domain = given.inner
    try:
        twin = copy.deepcopy(lane)
    finally:
        lane.domain = given
    twin.domain = type(given)(twin.domain)
    assert isinstance(twin, DistributedLearner)
    return twin


@pytest.mark.parametrize("kind", ["distcgrl", "distrel"])
def test_several_lanes_choose_and_learn_from_the_weights_of_the_start_of_the_tick(kind):
    """Two lanes: at every tick, lane 1's joint action and messages are those its learner makes
    alone from a copy of the weights before lane 0's updates, and (distcgrl: no sharing) the
    weights after the tick are the start's plus each lane's own update from them; one learner
    playing the lanes in turn (lane 1 after lane 0's updates) would choose and learn otherwise."""
    learner = make_learner(kind, LearnerConfig(alpha=0.5), seed=0)  # large steps: choices that move
    assert isinstance(learner, DistributedLearner) and learner.config.alpha * 2 <= 1  # no step cap with 2 lanes
    trainer = batched_trainer("rts", "10v10", learner, "aggressive", 2, {"max_ticks": 80})
    trainer.play([(0, 38), (1, 39)])  # weights that are not the prior's
    assert isinstance(trainer, BatchedDistributedTrainer) and trainer.features is not None
    features, real_act = trainer.features, trainer._act
    made: list[Any] = []
    recorded = features.decisions
    features.decisions = lambda playing: made.append(recorded(playing)) or made[-1]  # type: ignore[method-assign]
    ticks = other_choice = other_learning = 0

    def act_and_check(playing: list[int], joint: np.ndarray) -> None:
        nonlocal ticks, other_choice, other_learning
        if playing != [0, 1]:
            return real_act(playing, joint)
        start = {key: w.copy() for key, w in learner.weights.items()}
        alone_0, alone_1, after_0 = (_copy_lane(trainer.lanes[k]) for k in (0, 1, 1))
        tick = int(trainer.batch.tick[1])
        real_act(playing, joint)
        decisions = copy.deepcopy(made[-1])
        own = trainer.units[0]

        def alone(lane: DistributedLearner, decision: Any) -> list[int]:
            lane.domain.given = decision
            return _sanitized(lane.act({"tick": tick}), own, 0)

        alone(alone_0, copy.deepcopy(decisions[0]))
        assert alone(alone_1, copy.deepcopy(decisions[1])) == joint[1, trainer._own].tolist()
        assert alone_1.network.by_kind == trainer.lanes[1].network.by_kind
        after_0.weights = {key: w.copy() for key, w in alone_0.weights.items()}  # lane 0's updates made
        other_choice += alone(after_0, decisions[1]) != joint[1, trainer._own].tolist()
        ticks += 1
        if kind == "distcgrl":
            for key, w in learner.weights.items():
                expected = start[key] + (alone_0.weights[key] - start[key]) + (alone_1.weights[key] - start[key])
                assert np.allclose(w, expected, rtol=0, atol=1e-12), f"{key}: not the start's plus each lane's update"
                other_learning += not np.allclose(w, after_0.weights[key], rtol=0, atol=1e-9)

    trainer._act = act_and_check  # type: ignore[method-assign]
    trainer.play([(0, 40), (1, 41)])
    assert ticks > 20
    assert other_choice > 0, "lane 0's updates never changed lane 1's choice: the test would not tell"
    assert kind != "distcgrl" or other_learning > 0


def test_several_lanes_selection_in_the_batch_kernels_equals_the_python_reference(monkeypatch):
    """Every lane's groups solved together in the batch kernels (bottom and top level) are, lane
    by lane, `solve_maxplus` and `sample_feasible` group by group: the same weights and messages."""
    fast = _lanes_run("distcgrl", 3)
    monkeypatch.setattr(DistributedLearner, "batch_kernels", False)
    reference = _lanes_run("distcgrl", 3)
    _assert_same_weights(fast, reference)
    assert fast.network.by_kind == reference.network.by_kind
    assert min(fast.network.by_kind[kind] for kind in ("maxplus", "top_maxplus", "explore")) > 0


@pytest.mark.parametrize("game, scenario, kind, opponent", [
    ("rts", "10v10", "distrel", "aggressive"), ("soccer", "8v8", "distcgrl", "defensive")])
def test_greedy_matches_over_lanes_are_the_match_loops(tmp_path, game, scenario, kind, opponent):
    setup = _setup(tmp_path, game, scenario, kind, opponent, 100, LearnerConfig())
    learner, _ = _per_lane_loop(setup, SEEDS[:1])  # trained a little: weights that are not the prior's
    seeds = [31, 32, 33]
    for side in (0, 1):
        weights = {key: w.copy() for key, w in learner.weights.items()}
        overrides = {"max_ticks": 100} | side_overrides(game, scenario, side)
        trainer = batched_trainer(game, scenario, learner, opponent, 2, overrides, side=side)
        over_lanes = trainer.evaluate(seeds)
        learner.training = False
        one_by_one = [_match(setup, learner, seed, side) for seed in seeds]
        assert [(r.winner, list(r.score), r.ticks) for r in over_lanes] == \
            [(m["winner"], m["score"], m["ticks"]) for m in one_by_one]
        assert all(np.array_equal(weights[k], learner.weights[k]) for k in weights), "greedy play wrote the weights"


def test_arena_train_envs_trains_a_distributed_learner_end_to_end(tmp_path, capsys):
    out = tmp_path / "run"
    argv = ["train", "--game", "rts", "--scenario", "10v10", "--learner", "distrel", "--opponent", "aggressive",
            "--episodes", "4", "--eval-every", "2", "--eval-matches", "2", "--select-matches", "0",
            "--max-ticks", "120", "--out", str(out), "--envs", "2"]
    assert main(argv) == 0
    curve = (out / "curve.csv").read_text().splitlines()
    assert [row.split(",")[0] for row in curve[1:]] == ["0", "2", "4"]
    header = curve[0].split(",")
    messages = [float(row.split(",")[header.index("messages_per_tick")]) for row in curve[2:]]
    assert all(m > 0 for m in messages), "the training windows count their messages"
    assert load_learner(out / "team.npz").kind == "distrel"
    capsys.readouterr()
    assert main(argv[:-1] + ["0", "--force"]) == 2
    assert "envs must be an integer >= 1, got 0" in capsys.readouterr().err


def test_arena_experiment_envs_runs_the_distributed_settings_batched(tmp_path):
    from ai.learners.experiment import plan_experiment

    plan = plan_experiment("rts-10v10-aggressive-distributed", tmp_path, "smoke", None, envs=4)
    setups = plan.run_setups({})
    assert {setup.envs for setup in setups} == {4} and {"distcgrl", "distrel"} <= {s.learner for s in setups}


def test_bad_input_keeps_its_one_line_errors(tmp_path):
    base = dict(game="soccer", scenario="8v8", learner="distcgrl", opponent="aggressive", episodes=1, seed=0,
                out=tmp_path / "run")
    for bad in (0, -3, 1.5, True):
        with pytest.raises(ArenaError, match="envs must be an integer >= 1"):
            TrainSetup(**base, envs=bad)
    assert check_envs(3, "distrel") == 3 == check_envs(np.int64(3), "distcgrl")
    with pytest.raises(ArenaError, match="unknown learner 'nonsense' with --envs"):
        check_envs(2, "nonsense")
    learner = make_learner("distrel")
    with pytest.raises(ArenaError, match="side must be 0 or 1"):
        BatchedDistributedTrainer("rts", "10v10", learner, "aggressive", 2, side=2)
    with pytest.raises(ArenaError, match="trains a DistributedLearner, not LinearLearner"):
        BatchedDistributedTrainer("rts", "10v10", make_learner("cgrl"), "aggressive", 2)  # type: ignore[arg-type]
    with pytest.raises(ArenaError):
        BatchedDistributedTrainer("rts", "10v10", learner, "no-such-team", 2)


@pytest.mark.slow
def test_arena_experiment_envs_trains_a_distributed_setting_end_to_end(tmp_path):
    out = tmp_path / "experiment"
    assert main(["experiment", "rts-10v10-aggressive-distributed", "--out", str(out), "--budget", "smoke",
                 "--envs", "2", "--workers", "1", "--learners", "distrel"]) == 0
    runs = sorted((out / "runs" / "distrel").glob("seed*/run.json"))
    assert runs and all(json.loads(run.read_text())["setup"]["envs"] == 2 for run in runs)
    for run in runs:
        rows = list(csv.DictReader((run.parent / "curve.csv").open()))
        assert all(float(row["messages_per_tick"]) > 0 for row in rows[1:]), "the lanes' messages reach the curve"


@pytest.mark.slow
def test_one_lane_equals_the_per_lane_loop_on_the_interpreted_kernels_too(tmp_path):
    """Without numba (`ARENA_BATCH_PURE=1`) the batch's engine, features and max-plus kernel run as plain
    Python: the same weights, and the same as `solve_maxplus` group by group; on three lanes too,
    whose weights are the compiled kernels' three lanes'."""
    import os
    import subprocess
    import sys

    probe = (
        "import sys, numpy as np\n"
        "from pathlib import Path\n"
        "from arena.games.batch import COMPILED\n"
        "from ai.learners.train import TrainSetup, train\n"
        "from ai.learners.distributed import DistributedLearner, load_learner\n"
        "assert not COMPILED\n"
        "out = Path(sys.argv[1])\n"
        "for game, scenario in (('rts', '10v10'), ('soccer', '8v8')):\n"
        "    w = []\n"
        "    for name, envs, kernel in (('loop', None, True), ('batched', 1, True), ('reference', None, False)):\n"
        "        DistributedLearner.batch_kernels = kernel\n"
        "        train(TrainSetup(game, scenario, 'distcgrl', 'aggressive', 1, 5, out / game / name, eval_matches=0,\n"
        "                         max_ticks=100, envs=envs))\n"
        "        w.append(load_learner(out / game / name / 'team.npz').weights)\n"
        "    assert all(np.array_equal(w[0][k], x[k]) for x in w[1:] for k in w[0]), f'{game}: weights differ'\n"
        "    assert np.abs(w[0]['unary']).sum() > 0, f'{game}: nothing learned'\n"
        "    w = []\n"
        "    for name, kernel in (('lanes', True), ('lanes-reference', False)):\n"
        "        DistributedLearner.batch_kernels = kernel\n"
        "        train(TrainSetup(game, scenario, 'distcgrl', 'aggressive', 4, 5, out / game / name, eval_matches=0,\n"
        "                         max_ticks=100, envs=3))\n"
        "        w.append(load_learner(out / game / name / 'team.npz').weights)\n"
        "    assert all(np.array_equal(w[0][k], w[1][k]) for k in w[0]), f'{game}: lanes differ from the reference'\n"
        "print('same')\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe, str(tmp_path)], cwd=root, capture_output=True, text=True,
                          env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "same", done.stderr[-2000:]
    for game, scenario in (("rts", "10v10"), ("soccer", "8v8")):
        train(TrainSetup(game, scenario, "distcgrl", "aggressive", 4, 5, tmp_path / game / "compiled", eval_matches=0,
                         max_ticks=100, envs=3))
        _assert_same_weights(load_learner(tmp_path / game / "compiled" / "team.npz"),
                             load_learner(tmp_path / game / "lanes" / "team.npz"))
