"""The batched max-plus kernel (`ai.learners.batched_selection`) chooses, problem by problem, the
joint action `selection.solve_maxplus` chooses and leaves each lane's generator where it leaves it;
the batched problem building and sampling equal the per-lane learner's, on random problems and on
the states of real fights; the interpreted kernel (``ARENA_BATCH_PURE=1``) does the same."""

from __future__ import annotations

import os
import subprocess
import sys
from functools import partial
from pathlib import Path

import numpy as np

from ai.learners import batched_selection, selection
from ai.learners.batched_features import RtsBatchFeatures
from ai.learners.batched_selection import (STATS, build_problems, coordination_problem, lane_problem, sample_lane,
                                           solve_batch, solve_lanes)
from ai.learners.domain import ConstraintInstance
from ai.learners.linear import make_domain, problem_from
from arena.games import get_game
from arena.games.batch import COMPILED
from arena.games.rts.batch import RtsBatch
from arena.testing.skips import missing
from rts_fights import step_a_fight

ACTIONS = 9


def random_problem(g: np.random.Generator, n: int = 10) -> tuple:
    """A learner's problem inputs with many ties (rounded or zero payoffs) and constraints that
    often leave no feasible joint action under max-plus's greedy choices."""
    mask = g.random((n, ACTIONS)) < 0.8
    mask[:, 0] = True
    q = np.round(g.normal(size=(n, ACTIONS)), int(g.integers(0, 3)))
    if g.random() < 0.2:
        q[:] = 0.0
    pairs = sorted({tuple(sorted(g.choice(n, 2, replace=False).tolist())) for _ in range(int(g.integers(0, 2 * n)))})
    edges = np.array(pairs, dtype=np.int64).reshape(-1, 2)
    q_pair = np.round(g.normal(size=(len(edges), ACTIONS, ACTIONS)), int(g.integers(0, 3)))
    if g.random() < 0.2:
        q_pair[:] = 0.0
    applied = [ConstraintInstance(int(g.integers(0, 2)), "pair", (i, j), g.random((ACTIONS, ACTIONS)) < g.uniform(0.1, 0.9))
               for i, j in pairs if g.random() < 0.4]
    applied += [ConstraintInstance(int(g.integers(2, 9)), "unary", (i,), g.random(ACTIONS) < 0.5)
                for i in range(n) if g.random() < 0.5]
    return mask, q, edges, q_pair, applied


def _same_generators(a: np.random.Generator, b: np.random.Generator) -> bool:
    # A 32-bit draw and a double: the spare 32-bit word and the stream both agree.
    return a.integers(1 << 20) == b.integers(1 << 20) and a.random() == b.random()


def check_random_problems(trials: int, seed: int) -> dict[str, int]:
    """Solve `trials` batches of 3 random problems both ways (the joint actions, the generators and
    the sweep, polish and fallback counts); counts of what was compared."""
    g = np.random.default_rng(seed)
    counts = {"problems": 0, "infeasible": 0, "tied": 0}
    for _ in range(trials):
        mask, q, edges, q_pair, applied = random_problem(g)
        lanes, expected = [], []
        for _ in range(3):
            lane_seed = int(g.integers(1 << 30))
            mine, theirs = np.random.default_rng(lane_seed), np.random.default_rng(lane_seed)
            mine.integers(3), theirs.integers(3)  # a spare 32-bit word pending, as after a top-level draw
            problem = lane_problem(mask, q, edges, q_pair, applied, 2, mine)
            assert problem is not None
            lanes.append(problem)
            taken = dict.fromkeys(STATS, 0)
            expected.append((selection.solve_maxplus(problem_from(mask, q, edges, q_pair, applied, 2), theirs,
                                                     iterations=8, stats=taken)[0], theirs, taken))
        stats = np.zeros((len(lanes), len(STATS)), dtype=np.int64)
        for problem, got, (want, theirs, taken), counted in zip(lanes, solve_lanes(lanes, 8, stats=stats), expected,
                                                                 stats.tolist()):
            assert (got is None) == (want is None) and (got is None or np.array_equal(got, want)), (got, want)
            assert counted == [taken[key] for key in STATS], (counted, taken)
            assert _same_generators(problem.rng, theirs), "the lane's generator is not where solve_maxplus leaves it"
            counts["problems"] += 1
            counts["infeasible"] += want is None
        counts["tied"] += bool((q == 0).all())
    return counts


def test_the_kernel_chooses_as_solve_maxplus_on_random_problems():
    counts = check_random_problems(150, seed=0)
    assert counts["problems"] == 450 and counts["infeasible"] > 5 and counts["tied"] > 5, counts


def test_dead_ends_go_to_solve_maxplus_and_still_agree(monkeypatch):
    """Dense constraints on a complete graph (each pair of actions allowed with probability 1/2):
    max-plus often dead-ends and `solve_maxplus` takes over with its exact fallback."""
    fallbacks = []
    original = selection.solve_maxplus
    monkeypatch.setattr(batched_selection.selection, "solve_maxplus",
                        lambda *a, **k: fallbacks.append(1) or original(*a, **k))
    g = np.random.default_rng(3)
    feasible = 0
    n = 7
    edges = np.array([(i, j) for i in range(n) for j in range(i + 1, n)], dtype=np.int64)
    for trial in range(30):
        mask = np.ones((n, ACTIONS), dtype=bool)
        q, q_pair = g.normal(size=(n, ACTIONS)), g.normal(size=(len(edges), ACTIONS, ACTIONS))
        applied = [ConstraintInstance(0, "pair", (i, j), g.random((ACTIONS, ACTIONS)) < 0.5) for i, j in edges.tolist()]
        mine, theirs = np.random.default_rng(trial), np.random.default_rng(trial)
        problem = lane_problem(mask, q, edges, q_pair, applied, 2, mine)
        assert problem is not None
        stats, taken = np.zeros((1, len(STATS)), dtype=np.int64), dict.fromkeys(STATS, 0)
        got = solve_lanes([problem], 8, stats=stats)[0]
        want = original(problem_from(mask, q, edges, q_pair, applied, 2), theirs, iterations=8, stats=taken)[0]
        assert (got is None) == (want is None) and (got is None or np.array_equal(got, want))
        assert stats[0].tolist() == [taken[key] for key in STATS], (stats, taken)
        assert _same_generators(mine, theirs)
        feasible += want is not None
    assert len(fallbacks) > 5 and feasible > 5, (len(fallbacks), feasible)


def _fight_states(lanes: int = 6, ticks: int = 120):
    """Team 0's features of a batch of real fights (both squads charge, a third of the actions random)."""
    game = get_game("rts")
    config = game.make_config("10v10")
    batch = RtsBatch(config, lanes, seed=21, auto_reset=True)
    policy = np.random.default_rng(2)
    features = RtsBatchFeatures(make_domain("rts", config, "narrowing"), batch, 0)
    for tick in range(ticks):
        playing = np.flatnonzero(~batch.done).tolist()
        yield tick, features, features.decisions(playing)
        step_a_fight(batch, policy)


def test_batched_problems_equal_the_learners_problems_on_real_fights():
    """Every lane's problem built at once (random payoffs, random switches, all three levels)
    equals `lane_problem` of its constraint instances, and `coordination_problem` and
    `sample_lane` agree with `problem_from` and `sample_feasible`."""
    g = np.random.default_rng(4)
    compared = constrained = 0
    for tick, features, decisions in _fight_states():
        count = len(decisions)
        n, actions = decisions[0].mask.shape
        q_unary = np.round(g.normal(size=(count, n, actions)), 1)
        q_pairs = [np.round(g.normal(size=(len(d.edges), actions, actions)), 1) for d in decisions]
        on = g.random((count, n, 9)) < 0.7
        level = g.integers(0, 3, size=count)
        edge_start = np.concatenate([[0], np.cumsum([len(d.edges) for d in decisions])]).astype(np.int64)
        edges = np.concatenate([d.edges for d in decisions]).reshape(-1, 2)
        applies, allowed, rule_cc = features.unary_rules
        batch = build_problems(np.stack([d.mask for d in decisions]), q_unary, edges, edge_start,
                               np.concatenate(q_pairs), (applies & features.grounded[:, None, None], allowed, rule_cc),
                               on & (level <= 1)[:, None, None], features.pair_instances,
                               on & (level == 0)[:, None, None], 2)
        for k, d in enumerate(decisions):
            active = [c for c in d.constraints if all(on[k, a, c.cc] for a in c.agents)]
            applied = (active, [c for c in active if c.kind == "unary"], [])[level[k]]
            seed = int(g.integers(1 << 30))
            expected = lane_problem(d.mask, q_unary[k], d.edges, q_pairs[k], applied, 2, np.random.default_rng(seed))
            got = batch.lane(k, np.random.default_rng(seed), lambda: None)
            for name in ("U0", "pi", "pj", "F", "constrained"):
                assert np.array_equal(getattr(expected, name), getattr(got, name)), f"tick {tick} lane {k}: {name}"
            constrained += int(got.constrained.any())
            if tick % 10 == 0:
                reference = problem_from(d.mask, q_unary[k], d.edges, q_pairs[k], applied, 2)
                mine, theirs = np.random.default_rng(seed), np.random.default_rng(seed)
                rebuilt = coordination_problem(batch, k, q_unary[k], q_pairs[k])
                assert np.array_equal(selection.solve_maxplus(rebuilt, mine, iterations=8)[0],
                                      selection.solve_maxplus(reference, theirs, iterations=8)[0])
                drawn, want = sample_lane(batch, k, mine), selection.sample_feasible(reference, theirs)
                assert (drawn is None) == (want is None) and (drawn is None or np.array_equal(drawn, want))
                assert _same_generators(mine, theirs)
            compared += 1
        # Some of the problems, in another order, are each solved as alone.
        order = list(range(count))[::-2]
        problems = [partial(coordination_problem, batch, k, q_unary[k], q_pairs[k]) for k in order]
        together = solve_batch(batch, [np.random.default_rng(k) for k in order],
                               lambda r, problems=problems: problems[r](), 8, rows=order)
        alone = [solve_lanes([batch.lane(k, np.random.default_rng(k), problems[r])], 8)[0] for r, k in enumerate(order)]
        assert all((a is None and b is None) or np.array_equal(a, b) for a, b in zip(together, alone))
    assert compared > 500 and constrained > 40, (compared, constrained)


def test_the_interpreted_kernel_agrees_too():
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): "
                "the kernel is interpreted already")
    probe = ("import sys; sys.path.insert(0, 'tests/ai'); import test_batched_selection as t\n"
             "from arena.games.batch import COMPILED\nassert not COMPILED\n"
             "print(t.check_random_problems(15, seed=5)['problems'])\n")
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True,
                          env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "45", done.stderr[-2000:]


def test_the_compiled_problem_building_equals_the_numpy_path(monkeypatch):
    """`build_problems` compiled (`_narrow_masks`, `_forbid_pairs`) and with numpy (the pure path)
    give the same arrays, -inf and signed zeros included, on real fights under random switches."""
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): numpy builds them")
    g = np.random.default_rng(6)
    compared = narrowed = forbidden = 0
    for tick, features, decisions in _fight_states(lanes=8, ticks=100):
        count, (n, actions) = len(decisions), decisions[0].mask.shape
        edge_start = np.concatenate([[0], np.cumsum([len(d.edges) for d in decisions])]).astype(np.int64)
        edges = np.concatenate([d.edges for d in decisions]).reshape(-1, 2)
        applies, allowed, rule_cc = features.unary_rules
        q_unary = np.round(g.normal(size=(count, n, actions)), 1)  # rounded: zeros of both signs
        q_pair = np.round(g.normal(size=(len(edges), actions, actions)), 1)
        arguments = (np.stack([d.mask for d in decisions]), q_unary, edges, edge_start, q_pair,
                     (applies & features.grounded[:, None, None], allowed, rule_cc), g.random((count, n, 9)) < 0.7,
                     features.pair_instances, g.random((count, n, 9)) < 0.7, 2)
        compiled = build_problems(*arguments)
        monkeypatch.setattr(batched_selection, "COMPILED", False)
        numpy_path = build_problems(*arguments)
        monkeypatch.setattr(batched_selection, "COMPILED", True)
        for name in ("U0", "masks", "edge_start", "pi", "pj", "F", "constrained"):
            a, b = getattr(compiled, name), getattr(numpy_path, name)
            assert a.shape == b.shape and a.dtype == b.dtype, (tick, name)
            assert np.array_equal(a, b) and np.array_equal(np.signbit(a), np.signbit(b)), (tick, name)
        compared += count
        narrowed += int((compiled.masks != arguments[0]).any(axis=2).sum())
        forbidden += int(compiled.constrained.sum())
    assert compared > 400 and narrowed > 100 and forbidden > 50, (compared, narrowed, forbidden)
