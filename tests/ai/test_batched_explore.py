"""The compiled exploration sampler draws as `sample_lane` (so as `selection.sample_feasible`), and
leaves every lane's generator where `sample_lane` leaves it."""

from __future__ import annotations


import numpy as np
import pytest

from ai.learners import batched_explore
from ai.learners.batched_selection import ProblemBatch, build_problems, lane_problem, sample_lane
from arena.games.batch import COMPILED
from arena.testing.skips import missing
from test_batched_selection import _fight_states, _same_generators, random_problem

if not COMPILED:
    missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): exploration samples with "
            "`sample_lane` itself", module=True)


def _compare(batch: ProblemBatch, rows: list[int], seeds: list[int], spare: bool) -> int:
    """Sample `rows` both ways from generators of `seeds` (with a spare 32-bit word pending when
    `spare`): the same joint actions, the same generators after; how many found none."""
    mine, theirs = [np.random.default_rng(s) for s in seeds], [np.random.default_rng(s) for s in seeds]
    if spare:
        for rng in mine + theirs:
            rng.integers(3)
    got = batched_explore.sample_batch(batch, rows, mine)
    infeasible = 0
    for r, k in enumerate(rows):
        want = sample_lane(batch, k, theirs[r])
        assert (got[r] is None) == (want is None) and (want is None or np.array_equal(got[r], want)), (k, got[r], want)
        assert _same_generators(mine[r], theirs[r]), f"problem {k}: the generator is not where sample_lane leaves it"
        infeasible += want is None
    return infeasible


def _single(problem) -> ProblemBatch:
    return ProblemBatch(problem.U0[None], np.isfinite(problem.U0)[None], np.array([0, len(problem.pi)]), problem.pi,
                        problem.pj, problem.F, problem.constrained)


def test_it_samples_as_sample_lane_on_random_problems():
    g = np.random.default_rng(0)
    infeasible = constrained = 0
    for trial in range(300):
        mask, q, edges, q_pair, applied = random_problem(g)
        batch = _single(lane_problem(mask, q, edges, q_pair, applied, 2, None))
        constrained += bool(batch.constrained.any())
        infeasible += _compare(batch, [0], [int(g.integers(1 << 30))], spare=trial % 2 == 0)
    assert infeasible > 5 and constrained > 200, (infeasible, constrained)


def test_it_samples_as_sample_lane_on_real_fights(monkeypatch):
    """Every lane of real fights under random switches, in a shuffled order, none handed back."""
    handed_back = []
    original = batched_explore.sample_lane
    monkeypatch.setattr(batched_explore, "sample_lane", lambda *a: handed_back.append(1) or original(*a))
    g = np.random.default_rng(4)
    compared = 0
    for tick, features, decisions in _fight_states(lanes=8, ticks=150):
        count, (n, actions) = len(decisions), decisions[0].mask.shape
        edge_start = np.concatenate([[0], np.cumsum([len(d.edges) for d in decisions])]).astype(np.int64)
        edges = np.concatenate([d.edges for d in decisions]).reshape(-1, 2)
        applies, allowed, rule_cc = features.unary_rules
        on = g.random((count, n, 9)) < 0.8
        batch = build_problems(np.stack([d.mask for d in decisions]), np.zeros((count, n, actions)), edges, edge_start,
                               np.zeros((len(edges), actions, actions)),
                               (applies & features.grounded[:, None, None], allowed, rule_cc), on,
                               features.pair_instances, on, 2)
        rows = g.permutation(count).tolist()
        _compare(batch, rows, [int(g.integers(1 << 30)) for _ in rows], spare=tick % 2 == 0)
        compared += len(np.unique(np.repeat(np.arange(count), np.diff(edge_start))[batch.constrained]))
    assert compared > 300 and not handed_back, (compared, len(handed_back))


@pytest.mark.parametrize("limit", ["_MAX_COUNT", "MAX_TABLE"])
def test_a_lane_past_the_kernels_limits_goes_to_sample_lane(limit, monkeypatch):
    handed_back = []
    original = batched_explore.sample_lane
    monkeypatch.setattr(batched_explore, "sample_lane", lambda *a: handed_back.append(1) or original(*a))
    monkeypatch.setattr(batched_explore, limit, 4)
    # The kernel reads its constants at compile time: run it interpreted.
    monkeypatch.setattr(batched_explore, "_sample_one", batched_explore._sample_one.py_func)
    monkeypatch.setattr(batched_explore, "_sample_lanes", batched_explore._sample_lanes.py_func)
    g = np.random.default_rng(5)
    for trial in range(40):
        mask, q, edges, q_pair, applied = random_problem(g)
        _compare(_single(lane_problem(mask, q, edges, q_pair, applied, 2, None)), [0], [trial], spare=True)
    assert len(handed_back) > 10, len(handed_back)
