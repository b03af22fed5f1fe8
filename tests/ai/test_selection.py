"""Constrained joint action selection (ai.learners.selection) against brute force."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from ai.learners import selection
from ai.learners.selection import (
    CoordinationProblem,
    count_feasible,
    elimination_order,
    is_feasible,
    joint_value,
    sample_feasible,
    solve_exact,
    solve_maxplus,
)

# RTS action order: 0 HOLD/stay, 1 N, 2 NE, 3 E, 4 SE, 5 S, 6 SW, 7 W, 8 NW.
STAY, N, NE, E, SE, S, SW, W, NW = range(9)


# ------------------------------------------------------------------------------------------------
# Helpers
# ------------------------------------------------------------------------------------------------


def brute_force(p: CoordinationProblem):
    """(value tensor with -inf at infeasible joints, feasible mask) over the full joint space."""
    n = p.n_agents
    shape = p.n_actions

    def spread(arr, scope):
        return arr.reshape([shape[v] if v in scope else 1 for v in range(n)])

    value = np.zeros(shape)
    feasible = np.ones(shape, dtype=bool)
    for i in range(n):
        value = value + spread(p.unary[i], (i,))
        feasible = feasible & spread(p.masks[i], (i,))
    for (i, j), q in p.edges.items():
        value = value + spread(q, (i, j))
    for (i, j), c in p.pair_constraints.items():
        feasible = feasible & spread(c, (i, j))
    for scope, c in p.group_constraints.items():
        feasible = feasible & spread(c, scope)
    return np.where(feasible, value, -np.inf), feasible


def optimum(p: CoordinationProblem) -> float:
    return float(brute_force(p)[0].max())


def random_problem(rng, *, tree=False, groups=True, kind=None, n=None) -> CoordinationProblem:
    n = int(rng.integers(2, 6)) if n is None else n
    sizes = [int(a) for a in rng.integers(2, 5, size=n)]
    kind = ["zero", "ints", "normal"][int(rng.integers(3))] if kind is None else kind

    def payoff(shape):
        if kind == "zero":
            return np.zeros(shape)
        if kind == "ints":
            return rng.integers(-1, 2, size=shape).astype(float)
        return rng.normal(size=shape)

    pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
    if tree:
        graph = [(int(rng.integers(0, k)), k) for k in range(1, n)]
        edges = [e for e in graph if rng.random() < 0.8]
        constrained = [e for e in graph if rng.random() < 0.5]
    else:
        edges = [e for e in pairs if rng.random() < 0.6]
        constrained = [e for e in pairs if rng.random() < 0.4]
    density = rng.uniform(0.3, 0.9)
    cons = {}
    for i, j in constrained:
        key = (i, j) if rng.random() < 0.5 else (j, i)  # exercise canonicalisation
        allowed = rng.random((sizes[i], sizes[j])) < density
        cons[key] = allowed if key == (i, j) else allowed.T
    group = {}
    if groups and not tree and n >= 3 and rng.random() < 0.35:
        scope = tuple(int(v) for v in rng.choice(n, 3, replace=False))
        group[scope] = rng.random(tuple(sizes[v] for v in scope)) < 0.6
    masks = [rng.random(a) < 0.85 for a in sizes]
    return CoordinationProblem(
        sizes,
        unary=[payoff((a,)) for a in sizes],
        edges={(i, j): payoff((sizes[i], sizes[j])) for i, j in edges},
        pair_constraints=cons,
        group_constraints=group,
        masks=masks,
    )


def alignment_problem(unary=None, edge=None) -> CoordinationProblem:
    """The thesis's example 1.1: two marines facing one oncoming enemy, kept aligned."""
    allowed = np.zeros((9, 9), dtype=bool)
    allowed[np.ix_([NW, W, SW, STAY], [NE, E, SE, STAY])] = True
    allowed[STAY, STAY] = False
    return CoordinationProblem(
        [9, 9], unary=unary, edges=None if edge is None else {(0, 1): edge}, pair_constraints={(0, 1): allowed}
    )


def chi2_critical(df: int, z: float = 3.29) -> float:
    """Wilson-Hilferty approximation of the chi-square quantile (z = 3.29: p ~ 5e-4)."""
    return df * (1 - 2 / (9 * df) + z * math.sqrt(2 / (9 * df))) ** 3


PROBLEMS = [random_problem(np.random.default_rng(1000 + k)) for k in range(300)]
TREES = [random_problem(np.random.default_rng(5000 + k), tree=True) for k in range(200)]


# ------------------------------------------------------------------------------------------------
# Representation
# ------------------------------------------------------------------------------------------------


def test_construction_canonicalises_keys():
    q = np.arange(6.0).reshape(2, 3)
    c = np.array([[True, False, True], [False, True, True]])
    g = np.ones((3, 2, 2), dtype=bool)
    g[0, 1, 0] = False  # axes: agent 1, agent 0, agent 2
    p = CoordinationProblem(
        [2, 3, 2],
        edges={(0, 1): q, (1, 0): np.ones((3, 2))},
        pair_constraints={(1, 0): c.T, (0, 1): np.ones((2, 3), dtype=int)},
        group_constraints={(1, 0, 2): g},
    )
    assert p.n_agents == 3 and p.n_actions == (2, 3, 2) and p.n_joint == 12
    np.testing.assert_array_equal(p.edges[(0, 1)], q + 1)  # summed after transposing (1, 0)
    np.testing.assert_array_equal(p.pair_constraints[(0, 1)], c)  # AND-ed with all-true
    assert list(p.group_constraints) == [(0, 1, 2)]
    assert not p.group_constraints[(0, 1, 2)][1, 0, 0]
    assert p.group_constraints[(0, 1, 2)].sum() == 11
    assert not p.edges[(0, 1)].flags.writeable and not p.unary[0].flags.writeable
    np.testing.assert_array_equal(p.masks[2], [True, True])


@pytest.mark.parametrize(
    "kwargs",
    [
        {"n_actions": []},
        {"n_actions": [2, 0]},
        {"n_actions": [2, 2], "unary": [np.zeros(2)]},
        {"n_actions": [2, 2], "unary": [np.zeros(2), np.zeros(3)]},
        {"n_actions": [2, 2], "unary": [np.zeros(2), np.array([0.0, np.nan])]},
        {"n_actions": [2, 2], "edges": {(0, 1): np.zeros((2, 3))}},
        {"n_actions": [2, 2], "edges": {(0, 0): np.zeros((2, 2))}},
        {"n_actions": [2, 2], "edges": {(0, 2): np.zeros((2, 2))}},
        {"n_actions": [2, 2], "edges": {(0, 1): np.full((2, 2), -np.inf)}},
        {"n_actions": [2, 2], "pair_constraints": {(0, 1): np.full((2, 2), 0.5)}},
        {"n_actions": [2, 2], "pair_constraints": {(0, 1): np.full((2, 2), 2)}},
        {"n_actions": [2, 2], "group_constraints": {(0, 0): np.ones((2, 2), dtype=bool)}},
        {"n_actions": [2, 2], "group_constraints": {(0, 1): np.ones((2,), dtype=bool)}},
        {"n_actions": [2, 2], "masks": [np.ones(2, dtype=bool)]},
        {"n_actions": [2, 2], "masks": [np.ones(2, dtype=bool), np.ones(3, dtype=bool)]},
    ],
)
def test_construction_rejects_bad_input(kwargs):
    with pytest.raises(ValueError):
        CoordinationProblem(**kwargs)


def test_replace_revalidates():
    p = alignment_problem()
    q = dataclasses.replace(p, pair_constraints={})
    assert count_feasible(q) == 81
    with pytest.raises(ValueError):
        dataclasses.replace(p, pair_constraints={(0, 1): np.ones((9, 8), dtype=bool)})


def test_joint_value_and_is_feasible():
    p = CoordinationProblem(
        [2, 3, 2],
        unary=[np.array([1.0, 2.0]), np.array([0.0, 10.0, 20.0]), np.array([0.5, 0.0])],
        edges={(0, 2): np.array([[1.0, 2.0], [3.0, 4.0]])},
        pair_constraints={(0, 1): np.array([[True, True, False], [True, True, True]])},
        group_constraints={(0, 1, 2): ~np.eye(2, 3, dtype=bool)[:, :, None].repeat(2, axis=2)},
        masks=[np.ones(2, dtype=bool), np.ones(3, dtype=bool), np.array([True, False])],
    )
    assert joint_value(p, [0, 1, 0]) == 1.0 + 10.0 + 0.5 + 1.0
    assert is_feasible(p, (1, 2, 0)) and joint_value(p, (1, 2, 0)) == 2.0 + 20.0 + 0.5 + 3.0
    assert not is_feasible(p, [0, 2, 0]) and joint_value(p, [0, 2, 0]) == -np.inf  # pair constraint
    assert not is_feasible(p, [0, 1, 1])  # mask
    assert not is_feasible(p, [0, 0, 0]) and not is_feasible(p, [1, 1, 0])  # group constraint
    for bad in ([0, 1], [0, 3, 0], [0, -1, 0], [0.0, 1.0, 0.0]):
        with pytest.raises(ValueError):
            joint_value(p, bad)


def test_brute_force_helper_agrees_with_joint_value():
    rng = np.random.default_rng(3)
    for p in PROBLEMS[:40]:
        values, _ = brute_force(p)
        for joint in itertools.islice(itertools.product(*map(range, p.n_actions)), 0, None, 7):
            assert np.isclose(values[joint], joint_value(p, joint)) or values[joint] == joint_value(p, joint) == -np.inf
        joint = tuple(int(rng.integers(a)) for a in p.n_actions)
        assert is_feasible(p, joint) == bool(np.isfinite(values[joint]))


# ------------------------------------------------------------------------------------------------
# Exact elimination
# ------------------------------------------------------------------------------------------------


def test_exact_matches_brute_force():
    infeasible = 0
    for p in PROBLEMS + TREES:
        values, feasible = brute_force(p)
        joint, value = solve_exact(p)
        if not feasible.any():
            infeasible += 1
            assert joint is None and value == -np.inf
            continue
        assert joint is not None and is_feasible(p, joint)
        assert np.isclose(value, values.max()) and np.isclose(joint_value(p, joint), value)
    assert 10 <= infeasible <= 200  # the generator does produce both kinds


@pytest.mark.parametrize("order", ["minfill", "mindegree", "reversed"])
def test_exact_orders_agree(order):
    for p in PROBLEMS[:80]:
        o = list(reversed(range(p.n_agents))) if order == "reversed" else order
        joint, value = solve_exact(p, order=o)
        assert value == pytest.approx(optimum(p)) if joint is not None else optimum(p) == -np.inf


def test_exact_tie_breaking_is_deterministic_lowest_index():
    p = CoordinationProblem([3, 4, 2], edges={(0, 1): np.zeros((3, 4)), (1, 2): np.zeros((4, 2))})
    for _ in range(3):
        joint, value = solve_exact(p)
        assert joint.tolist() == [0, 0, 0] and value == 0.0
    q = alignment_problem()
    joints = {tuple(solve_exact(q)[0]) for _ in range(5)}
    assert len(joints) == 1 and is_feasible(q, joints.pop())
    # With an rng, ties in each bucket are broken at random instead.
    rng = np.random.default_rng(0)
    seen = {tuple(solve_exact(p, rng=rng)[0]) for _ in range(200)}
    assert len(seen) == 24


def test_exact_rejects_huge_tables_and_bad_orders():
    p = CoordinationProblem([9] * 6, edges={(i, j): np.zeros((9, 9)) for i in range(6) for j in range(i + 1, 6)})
    with pytest.raises(ValueError):
        solve_exact(p, max_table_size=1000)
    with pytest.raises(ValueError):
        solve_exact(p, order=[0, 1, 2])
    assert sorted(elimination_order(p)) == list(range(6))


def test_exact_soccer_all_pairs():
    rng = np.random.default_rng(7)
    pairs = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    p = CoordinationProblem(
        [9] * 4,
        unary=[rng.normal(size=9) for _ in range(4)],
        edges={e: rng.normal(size=(9, 9)) for e in pairs},
        pair_constraints={pairs[0]: rng.random((9, 9)) < 0.5, pairs[3]: rng.random((9, 9)) < 0.5},
    )
    joint, value = solve_exact(p)
    assert value == pytest.approx(optimum(p)) and is_feasible(p, joint)


# ------------------------------------------------------------------------------------------------
# Counting and uniform sampling
# ------------------------------------------------------------------------------------------------


def test_count_matches_brute_force():
    for p in PROBLEMS + TREES:
        assert count_feasible(p) == int(brute_force(p)[1].sum())


def test_count_large_space_is_exact():
    p = CoordinationProblem([9] * 25)  # 9**25 > 2**63: Python-int counting
    assert count_feasible(p) == 9**25
    joint = sample_feasible(p, np.random.default_rng(0))
    assert joint.shape == (25,) and is_feasible(p, joint)


def test_alignment_cc_has_15_joint_actions():
    p = alignment_problem()
    assert count_feasible(p) == 15
    assert not is_feasible(p, [STAY, STAY]) and is_feasible(p, [W, E]) and is_feasible(p, [STAY, NE])
    assert not is_feasible(p, [E, W]) and not is_feasible(p, [N, STAY])


def test_sample_feasible_only_returns_feasible_joints():
    rng = np.random.default_rng(11)
    for p in PROBLEMS + TREES:
        feasible = brute_force(p)[1]
        joint = sample_feasible(p, rng)
        if not feasible.any():
            assert joint is None and sample_feasible(p, rng, size=5) is None
            continue
        assert joint.shape == (p.n_agents,) and feasible[tuple(joint)]
        batch = sample_feasible(p, rng, size=20)
        assert batch.shape == (20, p.n_agents) and feasible[tuple(batch.T)].all()


def _chi2(samples: np.ndarray, support: list[tuple[int, ...]]) -> float:
    index = {j: k for k, j in enumerate(support)}
    counts = np.zeros(len(support))
    for joint in map(tuple, samples.tolist()):
        counts[index[joint]] += 1  # KeyError if an infeasible joint was drawn
    expected = len(samples) / len(support)
    return float(((counts - expected) ** 2 / expected).sum())


def test_sample_feasible_is_uniform():
    # A chain 0 - 1 - 2 whose feasible set is not a product: 7 joints, uneven per-agent marginals,
    # so sampling each agent from its own allowed set would not be uniform.
    p = CoordinationProblem(
        [2, 3, 2],
        pair_constraints={(0, 1): [[1, 1, 1], [1, 0, 0]], (1, 2): [[1, 1], [0, 1], [1, 0]]},
        masks=[[1, 1], [1, 1, 1], [1, 1]],
    )
    support = [tuple(j) for j in itertools.product(range(2), range(3), range(2)) if is_feasible(p, j)]
    assert len(support) == count_feasible(p) == 6
    rng = np.random.default_rng(2024)
    batch = sample_feasible(p, rng, size=3000)
    assert _chi2(batch, support) < chi2_critical(len(support) - 1)
    one_by_one = np.array([sample_feasible(p, rng) for _ in range(1500)])
    assert _chi2(one_by_one, support) < chi2_critical(len(support) - 1)

    q = alignment_problem()
    support = [tuple(j) for j in itertools.product(range(9), range(9)) if is_feasible(q, j)]
    assert _chi2(sample_feasible(q, rng, size=3000), support) < chi2_critical(14)

    # A 3-agent group constraint plus a pair constraint (a loop through the group factor).
    g = np.zeros((2, 2, 3), dtype=bool)
    g[0, 0, :] = g[1, 1, 0] = g[0, 1, 2] = True
    r = CoordinationProblem([2, 2, 3], pair_constraints={(0, 2): [[1, 1, 0], [1, 1, 1]]}, group_constraints={(0, 1, 2): g})
    support = [tuple(j) for j in itertools.product(range(2), range(2), range(3)) if is_feasible(r, j)]
    assert len(support) == count_feasible(r) == 3
    assert _chi2(sample_feasible(r, rng, size=2000), support) < chi2_critical(len(support) - 1)


# ------------------------------------------------------------------------------------------------
# Max-plus
# ------------------------------------------------------------------------------------------------

SETTINGS = [
    {},
    {"damping": 0.5},
    {"iterations": 1},
    {"iterations": 0},
    {"decimation": False},
    {"anytime": False},
    {"anytime": False, "decimation": False, "iterations": 2, "fallback": "search"},
    {"anytime": False, "decimation": False, "iterations": 0, "fallback": "exact"},
    {"anytime": False, "decimation": False, "iterations": 0, "fallback": "search", "polish": 0},
]


@pytest.mark.parametrize("settings", SETTINGS, ids=[str(s) for s in SETTINGS])
def test_maxplus_returns_a_feasible_joint_iff_one_exists(settings):
    rng = np.random.default_rng(17)
    for p in PROBLEMS[:150] + TREES[:50]:
        feasible = brute_force(p)[1]
        joint, value = solve_maxplus(p, rng, **settings)
        if not feasible.any():
            assert joint is None and value == -np.inf
        else:
            assert joint is not None and is_feasible(p, joint)
            assert value == joint_value(p, joint)


def test_maxplus_is_optimal_on_trees():
    for k, p in enumerate(TREES):
        joint, value = solve_maxplus(p, np.random.default_rng(k))
        best = optimum(p)
        if best == -np.inf:
            assert joint is None
        else:
            assert value == pytest.approx(best, abs=1e-6), k


def test_maxplus_is_optimal_on_tree_factor_graphs_with_a_group_constraint():
    rng = np.random.default_rng(23)
    for k in range(60):
        sizes = [int(a) for a in rng.integers(2, 5, size=5)]
        g = rng.random(tuple(sizes[:3])) < 0.5
        p = CoordinationProblem(
            sizes,
            unary=[rng.integers(-1, 2, size=a).astype(float) for a in sizes],
            edges={(2, 3): rng.normal(size=(sizes[2], sizes[3])), (1, 4): rng.normal(size=(sizes[1], sizes[4]))},
            pair_constraints={(3, 4): rng.random((sizes[3], sizes[4])) < 0.2} if k % 2 else {},
            group_constraints={(0, 1, 2): g},
        )  # factor graph: group(0, 1, 2) - 2 - 3, 1 - 4 - 3 would close a loop only via (3, 4)
        best = optimum(p)
        joint, value = solve_maxplus(p, np.random.default_rng(k))
        if best == -np.inf:
            assert joint is None
            continue
        assert is_feasible(p, joint)
        if k % 2 == 0:  # acyclic: exact
            assert value == pytest.approx(best, abs=1e-6), k


def test_maxplus_is_close_on_loopy_graphs():
    optimal, regrets, total = 0, [], 0
    for k, p in enumerate(PROBLEMS):
        best = optimum(p)
        if best == -np.inf:
            continue
        _, value = solve_maxplus(p, np.random.default_rng(k))
        total += 1
        optimal += value >= best - 1e-6
        regrets.append(best - value)
    fraction = optimal / total
    print(f"max-plus optimal on {fraction:.3f} of {total} loopy problems, mean regret {np.mean(regrets):.4f}")
    assert fraction >= 0.9
    assert np.mean(regrets) < 0.05


def test_maxplus_is_close_on_larger_dense_loopy_graphs():
    rng = np.random.default_rng(77)
    optimal, regrets = 0, []
    for _ in range(60):
        n, a = 7, 3
        pairs = [(i, j) for i in range(n) for j in range(i + 1, n)]
        p = CoordinationProblem(
            [a] * n,
            unary=[rng.normal(size=a) for _ in range(n)],
            edges={e: rng.normal(size=(a, a)) for e in pairs if rng.random() < 0.5},
            pair_constraints={e: rng.random((a, a)) < 0.6 for e in pairs if rng.random() < 0.2},
        )
        best = optimum(p)
        if best == -np.inf:
            continue
        joint, value = solve_maxplus(p, rng)
        assert is_feasible(p, joint)
        optimal += value >= best - 1e-6
        regrets.append(best - value)
    fraction = optimal / len(regrets)
    print(f"max-plus optimal on {fraction:.3f} of {len(regrets)} dense loopy 7x3 problems, mean regret {np.mean(regrets):.4f}")
    assert fraction >= 0.75


def test_edge_cases_single_agent_unary_and_wide_groups():
    rng = np.random.default_rng(0)
    p = CoordinationProblem([3], unary=[np.array([1.0, 5.0, 2.0])])
    assert solve_exact(p)[0].tolist() == [1] and solve_maxplus(p, rng)[0].tolist() == [1] and count_feasible(p) == 3
    p = CoordinationProblem([1, 1])
    assert solve_maxplus(p, rng)[0].tolist() == [0, 0] and count_feasible(p) == 1
    # Arity-1 and arity-2 group constraints act as masks and pair constraints.
    p = CoordinationProblem(
        [3, 2, 2],
        unary=[np.array([1.0, 5.0, 2.0]), np.zeros(2), np.array([0.0, 1.0])],
        group_constraints={(0,): [1, 0, 1], (2, 1): [[1, 0], [0, 0]]},
    )
    assert count_feasible(p) == 2
    for joint, value in (solve_exact(p), solve_maxplus(p, rng)):
        assert joint.tolist() == [2, 0, 0] and value == 2.0
    q = CoordinationProblem([3, 2], group_constraints={(0,): [0, 0, 0]})
    assert solve_exact(q) == (None, -np.inf) and solve_maxplus(q, rng) == (None, -np.inf)
    assert sample_feasible(q, rng) is None and count_feasible(q) == 0
    # A 4-ary constraint: agents 0 = 1 and 2 = 3.
    eq = np.eye(2, dtype=bool)
    g = eq[:, :, None, None] & eq[None, None, :, :]
    r = CoordinationProblem([2] * 4, unary=[np.array([0.0, 1.0]), np.zeros(2), np.zeros(2), np.array([1.0, 0.0])], group_constraints={(0, 1, 2, 3): g})
    assert count_feasible(r) == 4
    for joint, value in (solve_exact(r), solve_maxplus(r, rng)):
        assert joint.tolist() == [1, 1, 0, 0] and value == 2.0
    assert all(is_feasible(r, j) for j in sample_feasible(r, rng, size=30))


def test_maxplus_never_violates_hard_loopy_constraints():
    """Graph colouring CCs on dense loopy graphs with all-zero payoffs: everything is tied, so
    independent tie-breaking would violate; max-plus beliefs alone cannot detect infeasibility."""

    def coloring(n, colours, edges, payoffs=None):
        diff = ~np.eye(colours, dtype=bool)
        return CoordinationProblem(
            [colours] * n, unary=payoffs, edges={e: np.zeros((colours, colours)) for e in edges},
            pair_constraints={e: diff for e in edges},
        )

    k4 = [(i, j) for i in range(4) for j in range(i + 1, 4)]
    cycle5 = [(i, (i + 1) % 5) for i in range(5)]
    rng = np.random.default_rng(31)
    for settings in SETTINGS:
        assert solve_maxplus(coloring(4, 3, k4), rng, **settings) == (None, -np.inf)
        assert solve_maxplus(coloring(5, 2, cycle5), rng, **settings)[0] is None
        for colours, edges, n in [(4, k4, 4), (3, cycle5, 5), (3, k4[:5], 4)]:
            p = coloring(n, colours, edges)
            for _ in range(5):
                joint, value = solve_maxplus(p, rng, **settings)
                assert joint is not None and is_feasible(p, joint) and value == 0.0
    # Random dense 3-colouring instances, feasible and not.
    for _ in range(40):
        n = 7
        edges = [(i, j) for i in range(n) for j in range(i + 1, n) if rng.random() < 0.55]
        p = coloring(n, 3, edges, payoffs=[rng.integers(0, 2, size=3).astype(float) for _ in range(n)])
        feasible = count_feasible(p) > 0
        for settings in ({}, {"fallback": "search"}, {"iterations": 3, "damping": 0.3}):
            joint, value = solve_maxplus(p, rng, **settings)
            assert (joint is not None) == feasible
            if feasible:
                assert is_feasible(p, joint) and value == joint_value(p, joint) <= optimum(p) + 1e-9


def test_maxplus_fallback_search_is_complete(monkeypatch):
    calls = {"search": 0}
    original = selection._Compiled.search

    def counting(self, *args, **kwargs):
        calls["search"] += 1
        return original(self, *args, **kwargs)

    monkeypatch.setattr(selection._Compiled, "search", counting)
    rng = np.random.default_rng(41)
    for p in PROBLEMS:
        feasible = brute_force(p)[1].any()
        joint, _ = solve_maxplus(p, rng, iterations=0, anytime=False, decimation=False, fallback="search")
        assert (joint is not None) == feasible and (joint is None or is_feasible(p, joint))
    assert calls["search"] > 50  # the fallback really ran


def test_maxplus_alignment_cc_with_zero_weights():
    p = alignment_problem()
    rng = np.random.default_rng(5)
    firsts, seconds, joints = set(), set(), set()
    for _ in range(300):
        joint, value = solve_maxplus(p, rng)
        assert is_feasible(p, joint) and value == 0.0
        joints.add(tuple(joint))
        firsts.add(int(joint[0]))
        seconds.add(int(joint[1]))
    assert (STAY, STAY) not in joints
    assert firsts == {NW, W, SW, STAY} and seconds == {NE, E, SE, STAY}
    # With weights, max-plus and exact agree on the constrained optimum.
    w = np.random.default_rng(6)
    q = alignment_problem(unary=[w.normal(size=9), w.normal(size=9)], edge=w.normal(size=(9, 9)))
    assert solve_maxplus(q, rng)[1] == pytest.approx(solve_exact(q)[1]) == pytest.approx(optimum(q))


def test_maxplus_breaks_ties_uniformly_at_random():
    p = CoordinationProblem([3, 3, 3], edges={(0, 1): np.zeros((3, 3)), (1, 2): np.zeros((3, 3)), (0, 2): np.zeros((3, 3))})
    rng = np.random.default_rng(99)
    joints = np.array([solve_maxplus(p, rng)[0] for _ in range(900)])
    for i in range(3):
        counts = np.bincount(joints[:, i], minlength=3)
        assert _chi2_counts(counts) < chi2_critical(2), counts  # not biased to action 0
    assert len({tuple(j) for j in joints.tolist()}) == 27


def _chi2_counts(counts: np.ndarray) -> float:
    expected = counts.sum() / counts.size
    return float(((counts - expected) ** 2 / expected).sum())


def test_determinism_given_the_seed():
    for p in PROBLEMS[:60]:
        a = solve_maxplus(p, np.random.default_rng(8))
        b = solve_maxplus(p, np.random.default_rng(8))
        assert (a[0] is None and b[0] is None) or (np.array_equal(a[0], b[0]) and a[1] == b[1])
        s1 = sample_feasible(p, np.random.default_rng(9), size=10)
        s2 = sample_feasible(p, np.random.default_rng(9), size=10)
        assert (s1 is None and s2 is None) or np.array_equal(s1, s2)
        e1, e2 = solve_exact(p, rng=np.random.default_rng(3)), solve_exact(p, rng=np.random.default_rng(3))
        assert (e1[0] is None and e2[0] is None) or np.array_equal(e1[0], e2[0])


def test_maxplus_rejects_bad_arguments():
    p = alignment_problem()
    with pytest.raises(TypeError):
        solve_maxplus(p, 0)
    with pytest.raises(ValueError):
        solve_maxplus(p, np.random.default_rng(0), damping=1.0)
    with pytest.raises(ValueError):
        solve_maxplus(p, np.random.default_rng(0), fallback="nope")


def test_marines_sized_problem():
    """10 agents x 9 actions on a sparse loopy graph with alignment CCs: all solvers agree on
    feasibility, exact is optimal, max-plus and sampling stay feasible."""
    rng = np.random.default_rng(12)
    edges = sorted({(i, i + 1) for i in range(9)} | {(0, 5), (2, 7), (4, 9)})
    align = alignment_problem().pair_constraints[(0, 1)]
    p = CoordinationProblem(
        [9] * 10,
        unary=[rng.normal(size=9) for _ in range(10)],
        edges={e: rng.normal(size=(9, 9)) for e in edges},
        pair_constraints={edges[0]: align, edges[4]: align, (3, 8): rng.random((9, 9)) < 0.3},
    )
    joint, value = solve_exact(p)
    assert is_feasible(p, joint)
    j2, v2 = solve_maxplus(p, rng)
    assert is_feasible(p, j2) and v2 <= value + 1e-9
    assert all(is_feasible(p, s) for s in sample_feasible(p, rng, size=50))
    assert 0 < count_feasible(p) < 9**10


def test_maxplus_counts_its_sweeps_polish_passes_and_fallbacks():
    rng = np.random.default_rng(5)
    chain = CoordinationProblem(n_actions=[3, 3, 3], unary=[rng.normal(size=3) for _ in range(3)],
                                edges={(0, 1): rng.normal(size=(3, 3)), (1, 2): rng.normal(size=(3, 3))})
    stats: dict[str, int] = {}
    joint, _ = solve_maxplus(chain, np.random.default_rng(0), iterations=6, stats=stats)
    assert joint is not None and 1 <= stats["sweeps"] <= 6 and stats["polish"] >= 1 and stats["fallback"] == 0
    again = dict(stats)
    solve_maxplus(chain, np.random.default_rng(0), iterations=6, stats=stats)
    assert stats == {k: 2 * v for k, v in again.items()}, "the counters add up over calls"
