"""Exploration's uniform feasible joint actions for many lanes in one compiled call, draw for draw
as `batched_selection.sample_lane` (so as `selection.sample_feasible`).

`sample_batch` takes the lanes of a `batched_selection.ProblemBatch` that explore this tick and
draws each one's joint action uniformly from its feasible set, with the lane's own generator:

- the same counting: sum-product bucket elimination over the pair constraints' 0/1 tables (on the
  agents' allowed actions), the agents under no constraint left out, the order min-fill's with its
  tie-breaks (fewest fill-in edges, then the smallest bucket table, then the lowest agent:
  `selection._greedy_order`, whose keys change only around an eliminated vertex, so recomputing all
  of them each step picks the same vertex).  Counts are integers (int64: 9 actions and 10 agents
  make at most 9**10), so any order of their sums and products gives the same tables;
- the same draws: `Generator.integers(size)` for each free agent in agent order, then one for each
  eliminated agent backwards through the elimination, each by numpy's Lemire method on 32-bit
  outputs (`batched_soccer._draw_below`), drawn from the lane's own generator through numpy's
  ctypes interface to it (`batched_soccer.draw_functions`), so the generator ends where
  `sample_lane` leaves it.

A lane the kernel cannot finish (a bucket table or the feasible count past its limits) is found
out before any draw and handed to `sample_lane`, so the result is the same either way.  The pure
path (``ARENA_BATCH_PURE=1``) is `sample_lane` itself, lane by lane.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ai.learners.batched_selection import ProblemBatch, sample_lane
from ai.learners.batched_soccer import _draw_below, draw_functions
from arena.games.batch import COMPILED, kernel

SOLVED, INFEASIBLE, FALLBACK = 0, 1, 2
"""A lane's status after the kernel: a joint action, none feasible, `sample_lane`'s turn (these two
with no draw made)."""
MAX_TABLE = 1 << 20
"""The largest bucket table (entries) the kernel builds; a lane that needs more goes to `sample_lane`."""
_MAX_COUNT = (1 << 32) - 1
"""Counts from here on take numpy's 64-bit bounded draws, which the kernel does not make.  Every
count drawn from is at most the feasible count (each counts completions of the draws made so far),
so a lane whose feasible count is within it never needs one."""


@kernel
def _min_fill_order(adjacent: np.ndarray, bound: np.ndarray, sizes: np.ndarray, order: np.ndarray) -> int:
    """`selection._greedy_order`'s min-fill order of the `bound` agents on the graph `adjacent`
    (N, N, consumed), into `order`; returns how many agents it orders."""
    n = adjacent.shape[0]
    remaining = bound.copy()
    count = 0
    for v in range(n):
        if remaining[v]:
            count += 1
    for step in range(count):
        best, best_fill, best_size = -1, 0, 0
        for v in range(n):
            if not remaining[v]:
                continue
            degree = 0
            size = sizes[v]
            shared = 0
            for u in range(n):
                if adjacent[v, u]:
                    degree += 1
                    size *= sizes[u]
                    for w in range(n):
                        if adjacent[u, w] and adjacent[v, w]:
                            shared += 1
            fill = 0 if degree < 2 else degree * (degree - 1) // 2 - shared // 2
            if best < 0 or fill < best_fill or (fill == best_fill and size < best_size):
                best, best_fill, best_size = v, fill, size
        order[step] = best
        remaining[best] = False
        for u in range(n):  # the eliminated agent's neighbours become a clique
            if adjacent[best, u]:
                for w in range(n):
                    if adjacent[best, w] and w != u:
                        adjacent[u, w] = True
                adjacent[u, best] = False
        for u in range(n):
            adjacent[best, u] = False
    return count


@kernel
def _offsets(member: np.ndarray, sizes: np.ndarray, stride: np.ndarray, entries: int, out: np.ndarray) -> None:
    """`out[t]`: the entry of a table over the agents `member` (row-major, ascending) under entry t
    of a table whose agents have row-major strides `stride`."""
    n = len(sizes)
    out[:entries] = 0
    step = 1
    for v in range(n - 1, -1, -1):
        if member[v]:
            for t in range(entries):
                out[t] += ((t // stride[v]) % sizes[v]) * step
            step *= sizes[v]


@kernel
def _sample_one(mask: np.ndarray, pi: np.ndarray, pj: np.ndarray, F: np.ndarray, constrained: np.ndarray,
                next32: Any, state: int, joint: np.ndarray) -> int:
    """One lane's uniform feasible joint action into `joint` (see the module's docs): its status."""
    n, actions = mask.shape
    sizes = np.zeros(n, dtype=np.int64)
    doms = np.zeros((n, actions), dtype=np.int64)
    for i in range(n):
        for a in range(actions):
            if mask[i, a]:
                doms[i, sizes[i]] = a
                sizes[i] += 1
        if sizes[i] == 0:
            return INFEASIBLE
    # The factors (each a row of `member`, its agents, and a table row-major over them, ascending):
    # each constrained edge's allowed pairs on the two agents' domains unless it allows them all,
    # then each elimination's bucket summed over its agent.
    most = len(pi) + n
    member = np.zeros((most, n), dtype=np.bool_)
    live = np.zeros(most, dtype=np.bool_)
    tables = [np.zeros(1, dtype=np.int64) for _ in range(0)]
    bound = np.zeros(n, dtype=np.bool_)
    adjacent = np.zeros((n, n), dtype=np.bool_)
    count = 0
    for e in range(len(pi)):
        if not constrained[e]:
            continue
        i, j = pi[e], pj[e]
        table = np.zeros(sizes[i] * sizes[j], dtype=np.int64)
        every = True
        for r in range(sizes[i]):
            for c in range(sizes[j]):
                if np.isfinite(F[e, doms[i, r], doms[j, c]]):
                    table[r * sizes[j] + c] = 1
                else:
                    every = False
        if every:
            continue
        member[count, i] = member[count, j] = True
        live[count] = True
        tables.append(table)
        count += 1
        bound[i] = bound[j] = True
        adjacent[i, j] = adjacent[j, i] = True
    order = np.zeros(n, dtype=np.int64)
    eliminated = _min_fill_order(adjacent, bound, sizes, order)
    # The elimination's records: each agent's bucket scope and table.
    record_scope = np.zeros((n, n), dtype=np.bool_)
    record_table = [np.zeros(1, dtype=np.int64) for _ in range(0)]
    total = 1
    scope = np.zeros(n, dtype=np.bool_)
    stride = np.zeros(n, dtype=np.int64)
    for step in range(eliminated):
        x = order[step]
        scope[:] = False
        scope[x] = True
        for f in range(count):
            if live[f] and member[f, x]:
                scope |= member[f]
        entries = 1
        for v in range(n - 1, -1, -1):  # row-major strides over the scope
            if scope[v]:
                stride[v] = entries
                entries *= sizes[v]
                if entries > MAX_TABLE:
                    return FALLBACK
        bucket = np.ones(entries, dtype=np.int64)
        offsets = np.empty(entries, dtype=np.int64)
        for f in range(count):
            if live[f] and member[f, x]:
                live[f] = False
                _offsets(member[f], sizes, stride, entries, offsets)
                factor = tables[f]
                for t in range(entries):
                    bucket[t] *= factor[offsets[t]]
        record_scope[step] = scope
        record_table.append(bucket)
        member[count] = scope
        member[count, x] = False
        rest = 1
        for v in range(n):
            if member[count, v]:
                rest *= sizes[v]
        summed = np.zeros(rest, dtype=np.int64)
        _offsets(member[count], sizes, stride, entries, offsets)
        for t in range(entries):
            summed[offsets[t]] += bucket[t]
        if rest == 1 and not member[count].any():  # a scalar: a factor of the count
            total *= summed[0]
            continue
        live[count] = True
        tables.append(summed)
        count += 1
    if total == 0:
        return INFEASIBLE
    if total > _MAX_COUNT:
        return FALLBACK
    values = np.zeros(n, dtype=np.int64)
    for v in range(n):  # the free agents first, in order
        if not bound[v]:
            values[v] = _draw_below(next32, state, sizes[v])
    cum = np.zeros(actions, dtype=np.int64)
    for step in range(eliminated - 1, -1, -1):
        x = order[step]
        entries = 1
        for v in range(n - 1, -1, -1):
            if record_scope[step, v]:
                stride[v] = entries
                entries *= sizes[v]
        base = 0
        for v in range(n):
            if record_scope[step, v] and v != x:
                base += values[v] * stride[v]
        table = record_table[step]
        running = 0
        for r in range(sizes[x]):
            running += table[base + r * stride[x]]
            cum[r] = running
        drawn = _draw_below(next32, state, running)
        chosen = 0  # numpy's searchsorted(cum, drawn, side="right"), kept inside the domain
        while chosen < sizes[x] and cum[chosen] <= drawn:
            chosen += 1
        values[x] = min(chosen, sizes[x] - 1)
    for i in range(n):
        joint[i] = doms[i, values[i]]
    return SOLVED


@kernel
def _sample_lanes(masks: np.ndarray, rows: np.ndarray, edge_start: np.ndarray, pi: np.ndarray, pj: np.ndarray,
                  F: np.ndarray, constrained: np.ndarray, next32: Any, states: np.ndarray,
                  joints: np.ndarray, status: np.ndarray) -> None:
    """`_sample_one` for problem ``rows[r]`` of the batch, for every r."""
    for r in range(len(rows)):
        k = rows[r]
        lo, hi = edge_start[k], edge_start[k + 1]
        status[r] = _sample_one(masks[k], pi[lo:hi], pj[lo:hi], F[lo:hi], constrained[lo:hi], next32,
                                states[r], joints[r])


def sample_batch(batch: ProblemBatch, rows: Sequence[int],
                 rngs: Sequence[np.random.Generator]) -> list[np.ndarray | None]:
    """`sample_lane(batch, rows[r], rngs[r])` for every r, each generator left where that leaves it."""
    if not COMPILED:
        return [sample_lane(batch, k, rng) for k, rng in zip(rows, rngs)]
    lanes, n = len(rows), batch.masks.shape[1]
    joints = np.zeros((lanes, n), dtype=np.int64)
    status = np.zeros(lanes, dtype=np.int64)
    if not lanes:
        return []
    next32, _, states = draw_functions(rngs)
    _sample_lanes(batch.masks, np.asarray(rows, dtype=np.int64), batch.edge_start, batch.pi, batch.pj, batch.F,
                  batch.constrained, next32, states, joints, status)
    return [sample_lane(batch, k, rng) if status[r] == FALLBACK else joints[r] if status[r] == SOLVED else None
            for r, (k, rng) in enumerate(zip(rows, rngs))]
