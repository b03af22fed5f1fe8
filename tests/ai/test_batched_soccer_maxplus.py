"""Soccer 8 v 8's centralized learners on the batched max-plus path (`ai.learners.batched_soccer_maxplus`,
`BatchedTrainer._act_batched`): every lane's problem is the learner's own, and with one lane the
path trains exactly as the per-lane loop; with more it is a function of (seed, B)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from ai.learners import batched, batched_selection
from ai.learners.batched import BatchedTrainer, LaneViews
from ai.learners.batched_selection import build_problems, lane_problem
from ai.learners.batched_soccer import SoccerBatchFeatures
from ai.learners.batched_soccer_maxplus import SoccerMaxplusFeatures
from ai.learners.config import LearnerConfig
from ai.learners.distributed import load_learner, make_learner
from ai.learners.linear import make_domain
from ai.learners.train import TrainSetup, train
from arena.games import get_game
from arena.games.batch import COMPILED, random_actions
from arena.games.soccer.batch import SoccerBatch
from arena.testing.skips import missing


@pytest.mark.parametrize("compiled", [True, False])
@pytest.mark.parametrize("library", ["narrowing", "v1"])
def test_every_lanes_problem_built_together_is_its_lane_problem(monkeypatch, compiled, library):
    """On random 8 v 8 playouts under random per-agent switches and constraint levels,
    `problem_graph` and `build_problems` (compiled and numpy) give every lane `lane_problem` of its
    constraint instances in force, the problem `problem_from` builds: the same masks, payoffs,
    edges (the pairs of the pair constraints in force that are no coordination edge among them,
    and only those) and constraint tables.  (`narrowing` passes by pair constraints, which may
    join players with no edge; `v1` forbids blocked passes by unary ones.)"""
    if compiled and not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): numpy builds them")
    monkeypatch.setattr(batched_selection, "COMPILED", compiled)
    config = get_game("soccer").make_config("8v8")
    batch = SoccerBatch(config, 6, seed=2, auto_reset=True)
    views = LaneViews(batch)
    domain = make_domain("soccer", config, library)
    features = SoccerMaxplusFeatures(SoccerBatchFeatures(domain, batch, 0, legal_masks=views.masks))
    types = len(domain.constraint_names)
    g, policy = np.random.default_rng(1), np.random.default_rng(2)
    seen = dict.fromkeys(("lanes", "added", "no_edge_off", "unary_on"), 0)
    for tick in range(80):
        views.new_tick()
        playing = np.flatnonzero(~batch.done).tolist()
        decisions = features.decisions(playing)
        count = len(decisions)
        n, actions = decisions[0].mask.shape
        q_unary = np.round(g.normal(size=(count, n, actions)), 1)
        q_pairs = [np.round(g.normal(size=(len(d.edges), actions, actions)), 1) for d in decisions]
        on = g.random((count, n, types)) < 0.7
        level = g.integers(0, 3, size=count)
        edge_start = np.concatenate([[0], np.cumsum([len(d.edges) for d in decisions])]).astype(np.int64)
        edges = np.concatenate([d.edges for d in decisions]).reshape(-1, 2)
        pair_on = on & (level == 0)[:, None, None]
        graph_edges, graph_start, payoffs, instances = features.problem_graph(edges, edge_start,
                                                                              np.concatenate(q_pairs), pair_on)
        assert features.unary_rules is not None
        problems = build_problems(features.masks, q_unary, graph_edges, graph_start, payoffs, features.unary_rules,
                                  on & (level <= 1)[:, None, None], instances, pair_on, domain.min_choices)
        for k, decision in enumerate(decisions):
            active = [c for c in features.constraint_instances(k) if all(on[k, a, c.cc] for a in c.agents)]
            applied = (active, [c for c in active if c.kind == "unary"], [])[level[k]]
            expected = lane_problem(decision.mask, q_unary[k], decision.edges, q_pairs[k], applied, domain.min_choices,
                                    np.random.default_rng(0))
            assert expected is not None
            got = problems.lane(k, np.random.default_rng(0), lambda: None)
            for name in ("U0", "pi", "pj", "F", "constrained"):
                a, b = getattr(got, name), getattr(expected, name)
                assert a.shape == b.shape and np.array_equal(a, b), f"tick {tick}, lane {k}: {name}"
                assert np.array_equal(np.signbit(a), np.signbit(b)), f"tick {tick}, lane {k}: {name}"
            assert np.array_equal(problems.masks[k], np.isfinite(expected.U0))
            coordination = {tuple(e) for e in decision.edges.tolist()}
            off_edge = {tuple(sorted(c.agents)) for c in features.constraint_instances(k)
                        if c.kind == "pair"} - coordination
            in_force = {tuple(sorted(c.agents)) for c in applied if c.kind == "pair"} - coordination
            seen["added"] += len(in_force)
            seen["no_edge_off"] += len(off_edge - in_force)
            seen["unary_on"] += any(c.kind == "unary" for c in applied)
            seen["lanes"] += 1
        batch.step(random_actions(batch, policy))
    grounded = ("added", "no_edge_off") if library == "narrowing" else ("unary_on",)
    assert seen["lanes"] > 400 and min(seen[key] for key in grounded) > 20, seen


def _weights(out: Path, name: str, **kwargs: Any) -> dict[str, np.ndarray]:
    train(TrainSetup(out=out / name, eval_matches=0, **kwargs))
    return load_learner(out / name / "team.npz").weights


def _counting(monkeypatch: pytest.MonkeyPatch, fallback: bool = False) -> dict[str, int]:
    """Counts of the batched path's calls: the max-plus kernel, graphs with pairs added, SARSA over
    the batch, the fallback problems built; with `fallback`, every problem the kernel solves is
    handed back to `solve_maxplus` (as a dead end would be)."""
    calls = dict.fromkeys(("kernel", "added", "sarsa", "fallback"), 0)
    kernel = batched_selection.maxplus_batch

    def maxplus_batch(*args: Any) -> None:
        calls["kernel"] += 1
        kernel(*args)
        if fallback:
            status = args[-3]
            status[status == batched_selection.SOLVED] = batched_selection.FALLBACK

    graph = SoccerMaxplusFeatures.problem_graph

    def problem_graph(self: SoccerMaxplusFeatures, edges: np.ndarray, *args: Any) -> Any:
        built = graph(self, edges, *args)
        calls["added"] += built[0] is not edges
        return built

    queued_problem = batched._queued_problem

    def fallback_problem(*args: Any) -> Any:
        calls["fallback"] += 1
        return queued_problem(*args)

    learn = BatchedTrainer._learn_batched

    def learn_batched(*args: Any) -> None:
        calls["sarsa"] += 1
        learn(*args)

    monkeypatch.setattr(batched_selection, "maxplus_batch", maxplus_batch)
    monkeypatch.setattr(SoccerMaxplusFeatures, "problem_graph", problem_graph)
    monkeypatch.setattr(batched, "_queued_problem", fallback_problem)
    monkeypatch.setattr(BatchedTrainer, "_learn_batched", learn_batched)
    return calls


def _assert_one_lane_is_the_loop(out: Path, calls: dict[str, int], **common: Any) -> dict[str, np.ndarray]:
    per_lane = _weights(out, "loop", **common)
    assert calls == dict.fromkeys(calls, 0), "the per-lane loop took the batched path"
    batched_weights = _weights(out, "batched", envs=1, **common)
    assert per_lane.keys() == batched_weights.keys()
    for key in per_lane:
        assert np.array_equal(per_lane[key], batched_weights[key]), f"weights {key!r} differ"
    assert (out / "loop" / "episodes.csv").read_text() == (out / "batched" / "episodes.csv").read_text()
    assert np.abs(per_lane["unary"]).sum() > 0, "the run learned nothing: the test compares zeros"
    return per_lane


@pytest.mark.parametrize("learner, config", [
    ("cgrl", LearnerConfig()),
    ("cgrl", LearnerConfig(top_scope="agent")),   # per-agent switches: a pair constraint needs both agents'
    ("unary", LearnerConfig()),                   # unary switches only: no pair added to any graph
    ("cg", LearnerConfig()),                      # no top level, no constraints
])
def test_one_8v8_lane_on_the_maxplus_path_trains_as_the_loop(tmp_path, monkeypatch, learner, config):
    calls = _counting(monkeypatch)
    _assert_one_lane_is_the_loop(tmp_path, calls, game="soccer", scenario="8v8", learner=learner, opponent="defensive",
                                 episodes=2, seed=3, max_ticks=100, learner_config=config)
    assert calls["kernel"] > 100 and calls["sarsa"] > 100, calls
    assert (calls["added"] > 10) == (learner == "cgrl"), calls


def test_a_lane_handed_back_to_solve_maxplus_solves_the_loops_problem(tmp_path, monkeypatch):
    """Every problem the kernel solves handed back to `solve_maxplus` (rebuilt by `_queued_problem`
    from the lane's constraint instances at its level): still the per-lane loop's run."""
    calls = _counting(monkeypatch, fallback=True)
    _assert_one_lane_is_the_loop(tmp_path, calls, game="soccer", scenario="8v8", learner="cgrl", opponent="defensive",
                                 episodes=1, seed=5, max_ticks=100)
    assert calls["fallback"] > 50 and calls["added"] > 5, calls


def test_several_8v8_lanes_are_a_function_of_seed_and_lane_count(tmp_path, monkeypatch):
    calls = _counting(monkeypatch)
    common = dict(game="soccer", scenario="8v8", learner="cgrl", opponent="defensive", episodes=5, seed=3, envs=3,
                  eval_every=5, max_ticks=80)
    first = _weights(tmp_path, "first", **common)
    assert calls["kernel"] > 50 and calls["sarsa"] > 50, calls
    second = _weights(tmp_path, "second", **common)
    assert all(np.array_equal(first[k], second[k]) for k in first)
    other = _weights(tmp_path, "two_lanes", **{**common, "envs": 2})
    assert any(not np.array_equal(first[k], other[k]) for k in first), "the lane count changes the update order"


def test_soccer_8v8_takes_the_maxplus_path_only_where_the_loop_selects_by_maxplus():
    """`selection = "auto"` (eight players: max-plus) and "maxplus" take the path; "exact" does not."""
    for selection, expected in (("auto", True), ("maxplus", True), ("exact", False)):
        learner = make_learner("cgrl", LearnerConfig(selection=selection), seed=0)
        trainer = BatchedTrainer("soccer", "8v8", learner, "defensive", 2)
        assert trainer.batched_selection == expected == isinstance(trainer.features, SoccerMaxplusFeatures), selection
