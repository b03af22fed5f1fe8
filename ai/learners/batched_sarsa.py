"""The batched trainer's SARSA arithmetic over many lanes at once, float for float as each lane's own.

`LinearLearner._learn` (one-step SARSA on the team reward, relational weights) makes, per lane,
products and sums whose rounding depends on how numpy and its BLAS take them.  The helpers here
take them for many lanes in calls that round each lane's numbers exactly as that lane's own calls
do (tests/ai/test_batched_sarsa.py holds each equal to the per-lane expression, bit for bit):

- `segment_sums`: each lane's rows of an (E, K) array summed as ``rows.sum(axis=0)`` sums them
  (row after row, in order), compiled (`arena.games.batch.kernel`), the pure path lane by lane;
- `row_sums`: each lane's entries summed as ``.sum()`` sums them (numpy's pairwise summation),
  compiled, the pure path the lanes with as many entries stacked;
- `segment_values`: each lane's ``(rows @ w).sum()``: the lanes with as many rows are stacked into
  one (G, e, K) product (a stacked product multiplies each matrix as the matrix alone) and summed
  along the rows (each row as a 1-D sum);
- `squared_norms`: each row's ``g @ g`` (`np.vecdot` calls the dot product `@` calls);
- `apply_steps`: ``w += step * g`` for each lane in order (the weights after lane m are those lane
  m + 1 starts from, as in a loop), compiled without fused multiply-adds, the pure path a loop.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ai.learners.batched_selection import _pairwise_sum
from arena.games.batch import COMPILED, kernel


@kernel
def _segment_sums(rows: np.ndarray, start: np.ndarray, out: np.ndarray) -> None:
    """`out[k]` = rows ``start[k]:start[k+1]`` summed row after row (zeros for none)."""
    for k in range(len(start) - 1):
        for e in range(start[k], start[k + 1]):
            for j in range(rows.shape[1]):
                out[k, j] += rows[e, j]


def segment_sums(rows: np.ndarray, start: np.ndarray) -> np.ndarray:
    """(L, K): lane k's rows ``rows[start[k]:start[k+1]]`` summed as ``.sum(axis=0)`` sums them."""
    out = np.zeros((len(start) - 1, rows.shape[1]))
    if COMPILED:
        _segment_sums(np.ascontiguousarray(rows, dtype=np.float64), np.ascontiguousarray(start, dtype=np.int64), out)
        return out
    for k in range(len(start) - 1):
        if start[k + 1] > start[k]:
            out[k] = rows[start[k]:start[k + 1]].sum(axis=0)
    return out


def segment_values(blocks: Sequence[np.ndarray], w: np.ndarray) -> np.ndarray:
    """(L,): each block's ``float((block @ w).sum())`` ((e, K) blocks; 0.0 for a block of no rows)."""
    values = np.zeros(len(blocks))
    lengths = np.array([len(block) for block in blocks], dtype=np.int64)
    for length in np.unique(lengths[lengths > 0]).tolist():
        lanes = np.flatnonzero(lengths == length)
        stacked = np.stack([blocks[k] for k in lanes.tolist()])                     # (G, e, K)
        values[lanes] = (stacked @ w).sum(axis=1)
    return values


@kernel
def _row_sums(values: np.ndarray, start: np.ndarray, sums: np.ndarray) -> bool:
    """`row_sums` by numpy's pairwise summation of each lane's entries; False (nothing summed) when
    a lane has more than one block of them (128)."""
    for k in range(len(start) - 1):
        if start[k + 1] - start[k] > 128:
            return False
    for k in range(len(start) - 1):
        lo, hi = start[k], start[k + 1]
        if hi > lo:  # (numpy adds the pairwise sum to its identity: -0.0 sums to 0.0)
            sums[k] = 0.0 + _pairwise_sum(values[lo:hi], hi - lo)
    return True


def row_sums(values: np.ndarray, start: np.ndarray) -> np.ndarray:
    """(L,): each lane's ``float(values[start[k]:start[k+1]].sum())`` (0.0 for none): compiled, by
    numpy's pairwise summation (`batched_selection._pairwise_sum`); with numpy, the lanes with as
    many entries summed as the rows of one (G, e) array (each row as a 1-D sum)."""
    sums = np.zeros(len(start) - 1)
    if COMPILED and _row_sums(np.ascontiguousarray(values, dtype=np.float64),
                              np.ascontiguousarray(start, dtype=np.int64), sums):
        return sums
    counts = np.diff(start)
    for count in np.unique(counts[counts > 0]).tolist():
        lanes = np.flatnonzero(counts == count)
        sums[lanes] = values[start[lanes][:, None] + np.arange(count)[None, :]].sum(axis=1)
    return sums


def squared_norms(rows: np.ndarray) -> np.ndarray:
    """(L,): each row's ``float(row @ row)``."""
    return np.vecdot(rows, rows) if len(rows) else np.zeros(0)


@kernel
def _apply_steps(w: np.ndarray, steps: np.ndarray, gradients: np.ndarray) -> None:
    for m in range(len(steps)):
        for j in range(w.shape[0]):
            w[j] += steps[m] * gradients[m, j]


def apply_steps(w: np.ndarray, steps: np.ndarray, gradients: np.ndarray) -> None:
    """``w += steps[m] * gradients[m]`` for m in order, in place (`w` a contiguous 1-D weight array)."""
    if COMPILED and w.flags.c_contiguous:
        _apply_steps(w, np.ascontiguousarray(steps, dtype=np.float64),
                     np.ascontiguousarray(gradients, dtype=np.float64))
        return
    for step, gradient in zip(steps.tolist(), gradients):
        w += step * gradient
