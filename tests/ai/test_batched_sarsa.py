"""The batched SARSA helpers round each lane's numbers as the lane's own numpy expression does."""

from __future__ import annotations

import numpy as np
import pytest

from ai.learners import batched_sarsa
from arena.games.batch import COMPILED
from arena.testing.skips import missing


@pytest.fixture(params=["compiled", "interpreted"])
def compiled(request, monkeypatch):
    """Each test twice: with the kernels compiled, and with them as ARENA_BATCH_PURE=1 runs them."""
    if request.param == "compiled" and not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): the helpers run "
                "interpreted only")
    if request.param == "interpreted":
        monkeypatch.setattr(batched_sarsa, "COMPILED", False)
    return request.param == "compiled"


def _lanes(rng: np.random.Generator, lanes: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Rows of random magnitudes (sums that round) for `lanes` lanes of 0 to 20 rows each."""
    counts = rng.integers(0, 21, lanes)
    counts[:3] = (0, 1, 9)
    start = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    rows = rng.standard_normal((int(start[-1]), width)) * 10.0 ** rng.integers(-3, 4, (int(start[-1]), 1))
    return rows, start


def test_segment_sums_equal_each_lanes_sum(compiled):
    rng = np.random.default_rng(1)
    for _ in range(20):
        rows, start = _lanes(rng, 30, 9)
        got = batched_sarsa.segment_sums(rows, start)
        for k in range(30):
            want = rows[start[k]:start[k + 1]].sum(axis=0) if start[k + 1] > start[k] else np.zeros(9)
            assert np.array_equal(got[k], want) and np.array_equal(np.signbit(got[k]), np.signbit(want)), k


def test_segment_values_and_row_sums_equal_each_lanes_own_products(compiled):
    rng = np.random.default_rng(2)
    rounded = 0
    for _ in range(20):
        rows, start = _lanes(rng, 30, 9)
        w = rng.standard_normal(9)
        blocks = [rows[start[k]:start[k + 1]] for k in range(30)]
        values = batched_sarsa.segment_values(blocks, w)
        products = rows @ w
        sums = batched_sarsa.row_sums(products, start)
        for k, block in enumerate(blocks):
            assert values[k] == (float((block @ w).sum()) if len(block) else 0.0), k
            assert sums[k] == (float(products[start[k]:start[k + 1]].sum()) if len(block) else 0.0), k
            rounded += len(block) > 1 and values[k] != float(sum(float(r @ w) for r in block))
    assert rounded  # some sums depend on their order: the test would see another one


def test_squared_norms_and_ordered_steps_equal_the_loop(compiled):
    rng = np.random.default_rng(3)
    gradients = rng.standard_normal((40, 23)) * 10.0 ** rng.integers(-3, 4, (40, 1))
    assert np.array_equal(batched_sarsa.squared_norms(gradients), [float(g @ g) for g in gradients])
    steps = rng.standard_normal(40) * 1e-3
    w = rng.standard_normal(23)
    want = w.copy()
    for step, gradient in zip(steps.tolist(), gradients):
        want += step * gradient
    batched_sarsa.apply_steps(w, steps, gradients)
    assert np.array_equal(w, want)


def test_row_sums_of_a_lane_past_one_pairwise_block_equal_its_sum(compiled):
    rng = np.random.default_rng(4)
    values = rng.standard_normal(300) * 10.0 ** rng.integers(-4, 5, 300)
    start = np.array([0, 7, 207, 300], dtype=np.int64)  # 200 entries: numpy's pairwise sum splits them
    sums = batched_sarsa.row_sums(values, start)
    assert sums.tolist() == [float(values[a:b].sum()) for a, b in zip(start[:-1], start[1:])]


def test_sums_of_negative_zeros_are_numpys_zeros(compiled):
    """numpy's sums start from its identity (0.0 + -0.0 is 0.0): so do the helpers'."""
    zeros = np.full((12, 9), -0.0)
    start = np.array([0, 1, 3, 12], dtype=np.int64)
    for got, want in ((batched_sarsa.segment_sums(zeros, start), [zeros[a:b].sum(axis=0) for a, b in zip(start, start[1:])]),
                      (batched_sarsa.row_sums(zeros[:, 0], start), [zeros[a:b, 0].sum() for a, b in zip(start, start[1:])])):
        assert np.array_equal(np.signbit(got), np.signbit(np.array(want)))
