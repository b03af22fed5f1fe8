"""Max-plus over many coordination problems in one compiled call, draw for draw as `selection.solve_maxplus`.

`maxplus_batch` solves P problems of N agents with A actions each (the learner's joint-action
selection for P lanes) and gives, problem by problem, exactly the joint action
`ai.learners.selection.solve_maxplus` returns for the same problem and generator (its defaults:
no damping, anytime decoding, decimation, 3 polishing passes), with every float summed in numpy's
order.  Randomness: `solve_maxplus` only draws ``rng.random(shape)`` arrays (the tie-breaking
keys of each decode and each repair), which are the generator's `next_double` one after the
other, so the kernel draws each key as it needs it from the lane's own generator through numpy's
ctypes interface to it (`batched_soccer.draw_functions`): the lane's generator ends where
`solve_maxplus` would leave it, with nothing drawn ahead.

What the kernel does not do it hands back (`FALLBACK`): a problem whose max-plus dead-ends
(`solve_maxplus` then runs exact elimination or a search).  `solve_batch` then takes back the
kernel's draws (`PCG64.advance`) and calls `solve_maxplus` itself, so the result is the same
either way.  Group constraints (three or more agents) are not in the kernel's
input: a caller with them uses `solve_maxplus`.

Problem arrays (one batch): ``U0`` (P, N, A) unary payoffs with -inf on masked actions; the
coordination graph's edges of all problems concatenated, problem p's in
``edge_start[p]:edge_start[p+1]`` sorted by (i, j) with i < j (the keys `CoordinationProblem`
sorts), ``F`` (E, A, A) their payoffs with -inf where a pair constraint forbids the pair (0 payoff
for a constrained pair that is no edge), ``constrained`` (E,) whether a pair constraint is on it.

The kernels are plain Python compiled by numba when available (`arena.games.batch.kernel`);
``ARENA_BATCH_PURE=1`` runs them interpreted (the tests run both).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from itertools import accumulate
from typing import Any

import numpy as np

from ai.learners import batched_soccer, selection
from arena.games.batch import COMPILED, kernel

STATS = ("sweeps", "polish", "fallback")
"""The columns of the counts `solve_batch` reports on request (``stats``), `solve_maxplus`'s ``stats`` keys."""
SOLVED, INFEASIBLE, FALLBACK = 0, 1, 2
"""A problem's status after `maxplus_batch`: a joint action, provably none, or `solve_maxplus`'s turn."""
NEG_INF = -np.inf


@kernel
def _pairwise_sum(values: np.ndarray, count: int) -> float:
    """numpy's pairwise summation of the first `count` values (one block: count <= 128)."""
    if count < 8:
        total = 0.0
        for k in range(count):
            total += values[k]
        return total
    r0, r1, r2, r3 = values[0], values[1], values[2], values[3]
    r4, r5, r6, r7 = values[4], values[5], values[6], values[7]
    k = 8
    while k < count - count % 8:
        r0 += values[k]
        r1 += values[k + 1]
        r2 += values[k + 2]
        r3 += values[k + 3]
        r4 += values[k + 4]
        r5 += values[k + 5]
        r6 += values[k + 6]
        r7 += values[k + 7]
        k += 8
    total = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while k < count:
        total += values[k]
        k += 1
    return float(total)


@kernel
def _value(U0: np.ndarray, pi: np.ndarray, pj: np.ndarray, F: np.ndarray, joint: np.ndarray,
           scratch: np.ndarray) -> float:
    """Q of a joint action as `_Compiled.value` sums it (-inf when it breaks a mask or constraint)."""
    n, E = U0.shape[0], pi.shape[0]
    for i in range(n):
        scratch[i] = U0[i, joint[i]]
    value = _pairwise_sum(scratch, n)
    if E:
        for e in range(E):
            scratch[e] = F[e, joint[pi[e]], joint[pj[e]]]
        value += _pairwise_sum(scratch, E)
    return value


@kernel
def _iterate(MT: np.ndarray, UT: np.ndarray, F: np.ndarray, pi: np.ndarray, pj: np.ndarray, src: np.ndarray,
             excl: np.ndarray, tol: float, new: np.ndarray, CT: np.ndarray, changed: np.ndarray,
             dirty: np.ndarray, changed_new: np.ndarray) -> tuple[bool, bool]:
    """One synchronous sweep into `new` (as `_Compiled.iterate`): (dead, converged).

    A message is a function of its sender's payoffs and the messages into the sender from its other
    neighbours, so one whose inputs are bit for bit those of the last sweep is copied, not computed
    again: `changed` says which columns of `MT` the last sweep changed (bits, not values), `dirty`
    which agents' payoffs `UT` changed since; `changed_new` gets this sweep's (for the next)."""
    A, E = UT.shape[0], pi.shape[0]
    O = 2 * E
    for a in range(A):
        new[a, O] = 0.0
    changed_new[O] = False
    if O == 0:
        return False, True
    Dx = excl.shape[0]
    converged = True
    for d in range(O):
        stale = dirty[src[d]]
        for k in range(Dx):
            stale = stale or changed[excl[k, d]]
        if not stale:
            for r in range(A):
                new[r, d] = MT[r, d]
            changed_new[d] = False
            continue
        for a in range(A):
            total = MT[a, excl[0, d]]
            for k in range(1, Dx):
                total += MT[a, excl[k, d]]
            CT[a, d] = UT[a, src[d]] + total
        for r in range(A):
            best = NEG_INF
            for s in range(A):
                f = F[d, s, r] if d < E else F[d - E, r, s]
                v = f + CT[s, d]
                if v > best:
                    best = v
            new[r, d] = best
        peak = new[0, d]
        for r in range(1, A):
            if new[r, d] > peak:
                peak = new[r, d]
        if peak == NEG_INF:
            return True, False
        moved = False
        for r in range(A):
            new[r, d] -= peak
            if abs(new[r, d] - MT[r, d]) > tol:
                converged = False
            moved = moved or new[r, d] != MT[r, d] or np.signbit(new[r, d]) != np.signbit(MT[r, d])
        changed_new[d] = moved
    return False, converged


@kernel
def _beliefs(MT: np.ndarray, UT: np.ndarray, incoming: np.ndarray, BT: np.ndarray) -> bool:
    """``(A, N)`` beliefs into `BT` (as `_Compiled.beliefs`); False when an agent has no action left."""
    A, n = UT.shape
    D = incoming.shape[0]
    alive = True
    for i in range(n):
        top = NEG_INF
        for a in range(A):
            total = MT[a, incoming[0, i]]
            for k in range(1, D):
                total += MT[a, incoming[k, i]]
            BT[a, i] = UT[a, i] + total
            if BT[a, i] > top:
                top = BT[a, i]
        if top == NEG_INF:
            alive = False
    return alive


@kernel
def _decode(BT: np.ndarray, keys: np.ndarray, tol: float, joint: np.ndarray, ties: np.ndarray) -> None:
    """Per agent the best action, near-ties broken by `keys` (A*N uniforms, action-major), and the
    number of tied actions (as `selection._decode`)."""
    A, n = BT.shape
    for i in range(n):
        top = BT[0, i]
        for a in range(1, A):
            if BT[a, i] > top:
                top = BT[a, i]
        best, chosen, tied = -2.0, 0, 0
        for a in range(A):
            key = -1.0
            if BT[a, i] >= top - tol:
                key = keys[a * n + i]
                tied += 1
            if key > best:
                best, chosen = key, a
        joint[i] = chosen
        ties[i] = tied


@kernel
def _margins(BT: np.ndarray, margin: np.ndarray) -> None:
    """Best minus second-best belief per agent, as `selection._margins` computes it from a partition."""
    A, n = BT.shape
    for i in range(n):
        if A == 1:
            margin[i] = np.inf
            continue
        lo0, lo1 = np.inf, np.inf  # the two smallest of -BT (a multiset)
        for a in range(A):
            v = -BT[a, i]
            if v < lo0:
                lo0, lo1 = v, lo0
            elif v < lo1:
                lo1 = v
        margin[i] = lo1 - lo0


@kernel
def _repair(BT: np.ndarray, keys: np.ndarray, F: np.ndarray, pi: np.ndarray, pj: np.ndarray, constrained: np.ndarray,
            tol: float, assign: np.ndarray, margin: np.ndarray) -> bool:
    """Greedy conditional decoding with forward checking (as `_Compiled.repair`); False at a dead end.
    `keys`: N*A uniforms, agent-major."""
    A, n = BT.shape
    E = pi.shape[0]
    dom = np.empty((n, A), dtype=np.bool_)
    for i in range(n):
        assign[i] = -1
        for a in range(A):
            dom[i, a] = np.isfinite(BT[a, i])
    _margins(BT, margin)
    order = np.empty(n, dtype=np.int64)  # argsort(-margin), stable: insertion sort of n agents
    for i in range(n):
        k = i
        while k > 0 and -margin[order[k - 1]] > -margin[i]:
            order[k] = order[k - 1]
            k -= 1
        order[k] = i
    for agent in order:
        i = int(agent)
        top = NEG_INF
        for a in range(A):
            if dom[i, a] and BT[a, i] > top:
                top = BT[a, i]
        if top == NEG_INF:
            return False
        best, chosen = -2.0, 0
        for a in range(A):
            s = BT[a, i] if dom[i, a] else NEG_INF
            key = keys[i * A + a] if s >= top - tol else -1.0
            if key > best:
                best, chosen = key, a
        assign[i] = chosen
        for a in range(A):
            dom[i, a] = a == chosen
        for e in range(E):
            if not constrained[e] or (pi[e] != i and pj[e] != i):
                continue
            j = pj[e] if pi[e] == i else pi[e]
            if assign[j] >= 0:
                continue
            left = False
            for b in range(A):
                allowed = np.isfinite(F[e, chosen, b]) if pi[e] == i else np.isfinite(F[e, b, chosen])
                dom[j, b] = dom[j, b] and allowed
                left = left or dom[j, b]
            if not left:
                return False
    return True


@kernel
def _polish(U0: np.ndarray, F: np.ndarray, pi: np.ndarray, pj: np.ndarray, tol: float, passes: int,
            joint: np.ndarray) -> int:
    """Sequential best response from a feasible joint action, in place (as `_Compiled.polish`);
    the passes it began (what `_Compiled.polish` counts)."""
    n, A = U0.shape
    E = pi.shape[0]
    s = np.empty(A)
    began = 0
    for _ in range(passes):
        began += 1
        changed = False
        for i in range(n):
            first = True
            for d in range(2 * E):  # the directed edges into agent i, in column order
                if (pj[d] if d < E else pi[d - E]) != i:
                    continue
                for a in range(A):
                    f = F[d, joint[pi[d]], a] if d < E else F[d - E, a, joint[pj[d - E]]]
                    s[a] = f if first else s[a] + f
                first = False
            for a in range(A):
                s[a] = U0[i, a] if first else U0[i, a] + s[a]
            chosen = 0
            for a in range(1, A):
                if s[a] > s[chosen]:
                    chosen = a
            if s[chosen] > s[joint[i]] + tol:
                joint[i] = chosen
                changed = True
        if not changed:
            break
    return began


@kernel
def _draw_keys(next_double: Any, state: int, keys: np.ndarray) -> None:
    """`keys` filled as ``rng.random(keys.shape)`` fills it, from the generator at `state`."""
    for k in range(keys.shape[0]):
        keys[k] = next_double(state)


@kernel
def _solve_one(U0: np.ndarray, pi: np.ndarray, pj: np.ndarray, F: np.ndarray, constrained: np.ndarray,
               next_double: Any, state: int, iterations: int, tol: float, polish: int,
               out: np.ndarray, counts: np.ndarray) -> tuple[int, int]:
    """One problem: (status, uniforms drawn from the generator at `state`), the joint action in `out`;
    `counts` (3,) gains its sweeps and polishing passes as `solve_maxplus`'s ``stats`` counts them (`STATS`)."""
    n, A = U0.shape
    E = pi.shape[0]
    O = 2 * E
    UT = np.ascontiguousarray(U0.T)
    for i in range(n):
        top = NEG_INF
        for a in range(A):
            top = max(top, U0[i, a])
        if top == NEG_INF:
            return INFEASIBLE, 0
    # The message columns: 0..E-1 i->j, E..2E-1 j->i, then the zero column O (the gathers' padding).
    degree = np.zeros(n, dtype=np.int64)
    for e in range(E):
        degree[pi[e]] += 1
        degree[pj[e]] += 1
    D = max(1, degree.max()) if n else 1
    incoming = np.full((D, n), O, dtype=np.int64)
    fill = np.zeros(n, dtype=np.int64)
    for e in range(E):
        incoming[fill[pj[e]], pj[e]] = e
        fill[pj[e]] += 1
        incoming[fill[pi[e]], pi[e]] = E + e
        fill[pi[e]] += 1
    src = np.empty(max(O, 1), dtype=np.int64)
    Dx = 1
    for d in range(O):
        src[d] = pi[d] if d < E else pj[d - E]
        Dx = max(Dx, degree[src[d]] - 1)
    excl = np.full((Dx, max(O, 1)), O, dtype=np.int64)
    for d in range(O):
        rev = d + E if d < E else d - E
        k = 0
        for r in range(degree[src[d]]):
            col = incoming[r, src[d]]
            if col != rev:
                excl[k, d] = col
                k += 1
    MT = np.zeros((A, O + 1))
    new = np.empty((A, O + 1))
    CT = np.empty((A, max(O, 1)))
    BT = np.empty((A, n))
    joint = np.empty(n, dtype=np.int64)
    ties = np.empty(n, dtype=np.int64)
    fixed_joint = np.empty(n, dtype=np.int64)
    margin = np.empty(n)
    scratch = np.empty(max(n, E, 1))
    best = np.empty(n, dtype=np.int64)
    keys = np.empty(A * n)
    have_best, best_value = False, NEG_INF
    used = 0
    value = NEG_INF
    decoded = False
    changed, changed_new = np.ones(O + 1, dtype=np.bool_), np.empty(O + 1, dtype=np.bool_)
    changed[O] = False
    dirty = np.ones(n, dtype=np.bool_)  # (the first sweep computes every message)
    for _ in range(iterations):
        dead, converged = _iterate(MT, UT, F, pi, pj, src, excl, tol, new, CT, changed, dirty, changed_new)
        counts[0] += 1
        if dead:
            return INFEASIBLE, used
        MT, new = new, MT
        changed, changed_new = changed_new, changed
        dirty[:] = False
        if not _beliefs(MT, UT, incoming, BT):
            return INFEASIBLE, used
        _draw_keys(next_double, state, keys)
        _decode(BT, keys, tol, joint, ties)
        used += A * n
        decoded = True
        value = _value(U0, pi, pj, F, joint, scratch)
        if value > NEG_INF:
            if value > best_value:
                best[:] = joint
                have_best, best_value = True, value
        elif not have_best:
            _draw_keys(next_double, state, keys)
            repaired = _repair(BT, keys, F, pi, pj, constrained, tol, fixed_joint, margin)
            used += A * n
            if repaired:
                fixed_value = _value(U0, pi, pj, F, fixed_joint, scratch)
                if fixed_value > best_value:
                    best[:] = fixed_joint
                    have_best, best_value = True, fixed_value
        if converged:
            break
    if not decoded:
        return FALLBACK, used
    any_tie = False
    for i in range(n):
        any_tie = any_tie or ties[i] > 1
    if value == NEG_INF or any_tie:
        UT = np.ascontiguousarray(U0.T)
        fixed = np.zeros(n, dtype=np.bool_)
        while not fixed.all():
            _margins(BT, margin)
            forced = False
            for i in range(n):
                if fixed[i]:
                    margin[i] = NEG_INF
                elif margin[i] == np.inf:
                    forced = True
            if forced:
                chosen = np.flatnonzero((margin == np.inf) & ~fixed)
            else:
                chosen = np.array([np.argmax(margin)], dtype=np.int64)
            for agent in chosen:
                i = int(agent)
                a = joint[i]
                for b in range(A):
                    UT[b, i] = NEG_INF
                UT[a, i] = U0[i, a]
                fixed[i] = True
                dirty[i] = True
            dead = False
            for _ in range(max(1, iterations)):
                dead, converged = _iterate(MT, UT, F, pi, pj, src, excl, tol, new, CT, changed, dirty, changed_new)
                counts[0] += 1
                if dead:
                    break
                MT, new = new, MT
                changed, changed_new = changed_new, changed
                dirty[:] = False
                if converged:
                    break
            if dead:
                break
            if not _beliefs(MT, UT, incoming, BT):
                break
            _draw_keys(next_double, state, keys)
            _decode(BT, keys, tol, joint, ties)
            used += A * n
            value = _value(U0, pi, pj, F, joint, scratch)
            if value > NEG_INF:
                if value > best_value:
                    best[:] = joint
                    have_best, best_value = True, value
                open_tie = False
                for i in range(n):
                    open_tie = open_tie or (ties[i] > 1 and not fixed[i])
                if not open_tie:
                    break
    if not have_best:
        return FALLBACK, used
    if polish > 0:
        counts[1] += _polish(U0, F, pi, pj, tol, polish, best)
    out[:] = best
    return SOLVED, used


@kernel
def maxplus_batch(U0: np.ndarray, edge_start: np.ndarray, pi: np.ndarray, pj: np.ndarray, F: np.ndarray,
                  constrained: np.ndarray, rows: np.ndarray, next_double: Any, states: np.ndarray,
                  iterations: int, tol: float, polish: int, joints: np.ndarray, status: np.ndarray,
                  used: np.ndarray, counts: np.ndarray) -> None:
    """Solve problems ``rows`` of the batch (see the module's docs): for each r, `joints[r]` (N,),
    `status[r]`, `used[r]` (the uniforms it drew from the generator at ``states[r]``) and
    `counts[r]` (`STATS`: its sweeps and polishing passes added)."""
    for r in range(len(rows)):
        p = rows[r]
        lo, hi = edge_start[p], edge_start[p + 1]
        status[r], used[r] = _solve_one(U0[p], pi[lo:hi], pj[lo:hi], F[lo:hi], constrained[lo:hi], next_double,
                                        int(states[r]), iterations, tol, polish, joints[r], counts[r])


@dataclass
class LaneProblem:
    """One lane's coordination problem as `maxplus_batch` reads it (see the module's docs), with
    the lane's generator and the `CoordinationProblem` to hand `solve_maxplus` on a fallback."""

    U0: np.ndarray
    pi: np.ndarray
    pj: np.ndarray
    F: np.ndarray
    constrained: np.ndarray
    rng: np.random.Generator
    problem: Callable[[], selection.CoordinationProblem]


def solve_lanes(problems: Sequence[LaneProblem], iterations: int, tol: float = 1e-9,
                polish: int = 3, stats: np.ndarray | None = None) -> list[np.ndarray | None]:
    """Each problem's joint action (None: infeasible), exactly as `selection.solve_maxplus(problem,
    rng, iterations=iterations)` returns it, each lane's generator left where that leaves it;
    `stats` as `solve_batch`'s."""
    if not problems:
        return []
    actions = problems[0].U0.shape[1]
    edge_start = np.zeros(len(problems) + 1, dtype=np.int64)
    edge_start[1:] = np.cumsum([len(p.pi) for p in problems])
    F = np.concatenate([p.F for p in problems]) if edge_start[-1] else np.zeros((0, actions, actions))
    batch = ProblemBatch(np.stack([p.U0 for p in problems]), np.stack([np.isfinite(p.U0) for p in problems]),
                         edge_start, np.concatenate([p.pi for p in problems]).astype(np.int64),
                         np.concatenate([p.pj for p in problems]).astype(np.int64), F,
                         np.concatenate([p.constrained for p in problems]).astype(np.bool_))
    return solve_batch(batch, [p.rng for p in problems], lambda r: problems[r].problem(), iterations, tol, polish,
                       stats=stats)


def solve_batch(batch: ProblemBatch, rngs: Sequence[np.random.Generator],
                problem: Callable[[int], selection.CoordinationProblem], iterations: int, tol: float = 1e-9,
                polish: int = 3, rows: Sequence[int] | None = None,
                stats: np.ndarray | None = None) -> list[np.ndarray | None]:
    """`solve_lanes` of problems `rows` of a `ProblemBatch` (all of them, in order, by default):
    the r-th draws from ``rngs[r]``; ``problem(r)`` builds its `CoordinationProblem`, called only
    when `solve_maxplus` has to take over.  `stats`, if given ((rows, 3) integers, columns
    `STATS`), gains each problem's counts as `solve_maxplus`'s ``stats`` would (its sweeps,
    polishing passes and fallback), for the distributed learners' message counts."""
    picked = np.arange(len(batch.U0), dtype=np.int64) if rows is None else np.asarray(rows, dtype=np.int64)
    count, n = len(picked), batch.U0.shape[1]
    if not count:
        return []
    joints = np.zeros((count, n), dtype=np.int64)
    status = np.zeros(count, dtype=np.int64)
    used = np.zeros(count, dtype=np.int64)
    counts = np.zeros((count, len(STATS)), dtype=np.int64)
    _, next_double, states = batched_soccer.draw_functions(rngs)
    maxplus_batch(batch.U0, batch.edge_start, batch.pi, batch.pj, batch.F, batch.constrained, picked, next_double,
                  states, iterations, tol, polish, joints, status, used, counts)
    found: list[np.ndarray | None] = [None] * count
    for r in np.flatnonzero(status != INFEASIBLE).tolist():
        if status[r] == SOLVED:
            found[r] = joints[r]
            continue
        rng = rngs[r]
        _rewind(rng.bit_generator, int(used[r]))
        taken = dict.fromkeys(STATS, 0)
        found[r], _ = selection.solve_maxplus(problem(r), rng, iterations=iterations, tol=tol, polish=polish,
                                              stats=taken)
        counts[r] = [taken[key] for key in STATS]
    if stats is not None:
        stats += counts
    return found


def _rewind(generator: Any, draws: int) -> None:
    """Take back the last `draws` doubles drawn from a PCG64 generator; its spare 32-bit word (which
    `advance` clears and doubles never touch) is put back as it was."""
    if not draws:
        return
    before = generator.state
    generator.advance(-draws)
    if before["has_uint32"]:
        state = generator.state
        state["has_uint32"], state["uinteger"] = before["has_uint32"], before["uinteger"]
        generator.state = state


def lane_problem(mask: np.ndarray, q_unary: np.ndarray, edges: np.ndarray, q_pair: np.ndarray, applied: list[Any],
                 min_choices: int, rng: np.random.Generator) -> LaneProblem | None:
    """The kernel's arrays of `ai.learners.linear.problem_from`'s problem (the same masks, edges and
    constraint tables, canonical as `CoordinationProblem` and `_Compiled` make them), or None when
    the kernel cannot take it (a group constraint, an edge not sorted or repeated)."""
    n, actions = mask.shape
    masks = np.array(mask, dtype=bool)
    allowed_pairs: dict[tuple[int, int], np.ndarray] = {}
    for cc in sorted(applied, key=lambda c: c.cc):
        if cc.kind == "unary":
            narrowed = masks[cc.agents[0]] & cc.allowed
            if narrowed.sum() >= min(min_choices, int(masks[cc.agents[0]].sum())) and narrowed.any():
                masks[cc.agents[0]] = narrowed
            continue
        if len(cc.agents) != 2:
            return None
        i, j = int(cc.agents[0]), int(cc.agents[1])
        table = np.asarray(cc.allowed, dtype=bool)
        if i > j:
            i, j, table = j, i, table.T
        previous = allowed_pairs.get((i, j))
        allowed_pairs[(i, j)] = table if previous is None else previous & table
    edge_keys = [(int(i), int(j)) for i, j in edges.tolist()]
    if any(i >= j for i, j in edge_keys) or len(set(edge_keys)) != len(edge_keys):
        return None
    keys = sorted(set(edge_keys) | set(allowed_pairs))
    F = np.zeros((len(keys), actions, actions))
    constrained = np.zeros(len(keys), dtype=bool)
    row = {key: e for e, key in enumerate(edge_keys)}
    for e, key in enumerate(keys):
        if key in row:
            F[e] = q_pair[row[key]]
        allowed = allowed_pairs.get(key)
        if allowed is not None and not allowed.all():
            F[e][~allowed] = NEG_INF
            constrained[e] = True
    pairs = np.array(keys, dtype=np.int64).reshape(-1, 2)

    def problem() -> selection.CoordinationProblem:
        from ai.learners.linear import problem_from

        return problem_from(mask, q_unary, edges, q_pair, applied, min_choices)

    return LaneProblem(np.where(masks, q_unary, NEG_INF), pairs[:, 0].copy(), pairs[:, 1].copy(), F, constrained, rng,
                       problem)


@dataclass
class ProblemBatch:
    """The coordination problems of several lanes as `maxplus_batch` reads them, with their masks."""

    U0: np.ndarray
    masks: np.ndarray
    edge_start: np.ndarray
    pi: np.ndarray
    pj: np.ndarray
    F: np.ndarray
    constrained: np.ndarray

    def lane(self, k: int, rng: np.random.Generator,
             problem: Callable[[], selection.CoordinationProblem]) -> LaneProblem:
        """Problem k alone."""
        lo, hi = self.edge_start[k], self.edge_start[k + 1]
        return LaneProblem(self.U0[k], self.pi[lo:hi], self.pj[lo:hi], self.F[lo:hi], self.constrained[lo:hi], rng,
                           problem)


def build_problems(masks: np.ndarray, q_unary: np.ndarray, edges: np.ndarray, edge_start: np.ndarray,
                   q_pair: np.ndarray, rules: tuple[np.ndarray, np.ndarray, np.ndarray], unary_on: np.ndarray,
                   pair_instances: tuple[np.ndarray, np.ndarray, np.ndarray], pair_on: np.ndarray,
                   min_choices: int) -> ProblemBatch:
    """Every lane's problem at once, as `lane_problem` (so `problem_from`) builds each.

    `masks`, `q_unary` (L, N, A); `edges` (E, 2) all lanes' edges in lane order (lane k's in
    ``edge_start[k]:edge_start[k+1]``, sorted, each i < j), `q_pair` (E, A, A); `rules`: where each
    unary rule applies (L, N, R), what it allows (L, N, R, A) and its constraint index (R,) (an
    agent's rules narrow its mask in the order of their index, rules of one index in rule order);
    `unary_on` (L, N, C) whether each agent's constraint of index c is in force; `pair_instances`
    the pair constraints on the edges as arrays: edge (P,), constraint index (P,) and allowed pairs
    (P, A, A) (several on one edge allow what all of them allow), and `pair_on` (L, N, C) as
    `unary_on` (a pair constraint is in force when it is for both its agents).  A pair constraint
    on agents with no coordination edge goes on an edge of zero payoff, as in `lane_problem`."""
    if COMPILED:
        return _build_problems_compiled(masks, q_unary, edges, edge_start, q_pair, rules, unary_on, pair_instances,
                                        pair_on, min_choices)
    applies, allowed, rule_cc = rules
    masks = np.array(masks, dtype=bool)
    floor = np.minimum(min_choices, masks.sum(axis=2))
    # Per agent, unary constraints narrow the mask in the order of their index (`problem_from`).
    for r in np.argsort(rule_cc, kind="stable").tolist():
        on = applies[:, :, r] & unary_on[:, :, rule_cc[r]]
        narrowed = masks & allowed[:, :, r]
        counts = narrowed.sum(axis=2)
        keep = on & (counts >= floor) & (counts > 0)
        masks = np.where(keep[..., None], narrowed, masks)
        floor = np.where(keep, np.minimum(min_choices, counts), floor)
    F = np.array(q_pair, dtype=np.float64)
    constrained = np.zeros(len(edges), dtype=bool)
    where, kinds, tables = pair_instances
    if len(where):
        lane_of = np.repeat(np.arange(len(edge_start) - 1), np.diff(edge_start))
        lanes, i, j = lane_of[where], edges[where, 0], edges[where, 1]
        applied = pair_on[lanes, i, kinds] & pair_on[lanes, j, kinds] & ~tables.all(axis=(1, 2))
        forbidden = np.zeros(F.shape, dtype=bool)
        np.logical_or.at(forbidden, where[applied], ~tables[applied])  # (an edge's constraints: their tables' AND)
        F[forbidden] = NEG_INF
        constrained[where[applied]] = True
    U0 = np.where(masks, q_unary, NEG_INF)
    return ProblemBatch(U0, masks, edge_start, edges[:, 0].copy(), edges[:, 1].copy(), F, constrained)


def ordered_pairs(i: np.ndarray, j: np.ndarray, tables: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pair constraints over agents (i, j) with allowed tables (P, A, A) over (a_i, a_j), as
    `build_problems` takes them: the lower agent first, each table transposed where i > j."""
    tables = tables.copy()
    swap = i > j
    tables[swap] = tables[swap].transpose(0, 2, 1)
    return np.minimum(i, j), np.maximum(i, j), tables


def with_constraint_edges(edge_codes: np.ndarray, payoffs: np.ndarray, pair_codes: np.ndarray, lanes: int, n: int
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Problem graphs of `lanes` lanes of `n` agents from their coordination edges (codes
    ``(lane * n + i) * n + j``, i < j, each once) with their `payoffs` (E, A, A), and the pairs
    `pair_codes` that pair constraints join: a pair without an edge becomes an edge of zero payoff
    (as in `lane_problem`).  Returns the edges (E', 2) in lane order, each lane's sorted, their
    starts (lanes + 1,), their payoffs, and the edge of each pair code."""
    keys = np.union1d(edge_codes, pair_codes)
    graph_payoffs = np.zeros((len(keys),) + payoffs.shape[1:])
    graph_payoffs[np.searchsorted(keys, edge_codes)] = payoffs
    pairs = keys % (n * n)
    starts = np.searchsorted(keys // (n * n), np.arange(lanes + 1)).astype(np.int64)
    return np.stack([pairs // n, pairs % n], axis=1), starts, graph_payoffs, np.searchsorted(keys, pair_codes)


def unary_rules(lane: np.ndarray, agent: np.ndarray, cc: np.ndarray, allowed: np.ndarray, count: int, n: int
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """`build_problems`' rules of unary constraint instances, given as arrays: each one's lane,
    agent and constraint index (P,) and allowed actions (P, A), of `count` lanes of `n` agents.  An
    agent's k-th instance of an index (in the arrays' order) is rule (index, k), so that its
    instances narrow its mask in the order of their index, then their own (as `problem_from`'s
    stable sort)."""
    actions = allowed.shape[1]
    if not len(lane):
        return (np.zeros((count, n, 0), dtype=bool), np.ones((count, n, 0, actions), dtype=bool),
                np.zeros(0, dtype=np.int64))
    order = np.lexsort((np.arange(len(lane)), cc, agent, lane))
    run = ((lane * n + agent) * (cc.max() + 1) + cc)[order]     # one (lane, agent, index) per run
    first = np.flatnonzero(np.r_[True, run[1:] != run[:-1]])
    repeat = np.empty(len(lane), dtype=np.int64)
    repeat[order] = np.arange(len(run)) - np.repeat(first, np.diff(np.r_[first, len(run)]))
    rule_keys, rule = np.unique(cc * len(lane) + repeat, return_inverse=True)
    applies = np.zeros((count, n, len(rule_keys)), dtype=bool)
    applies[lane, agent, rule] = True
    rule_allowed = np.ones((count, n, len(rule_keys), actions), dtype=bool)
    rule_allowed[lane, agent, rule] = allowed
    return applies, rule_allowed, rule_keys // len(lane)


def _build_problems_compiled(masks: np.ndarray, q_unary: np.ndarray, edges: np.ndarray, edge_start: np.ndarray,
                             q_pair: np.ndarray, rules: tuple[np.ndarray, np.ndarray, np.ndarray],
                             unary_on: np.ndarray, pair_instances: tuple[np.ndarray, np.ndarray, np.ndarray],
                             pair_on: np.ndarray, min_choices: int) -> ProblemBatch:
    """`build_problems` by `_narrow_masks` and `_forbid_pairs` (the numpy above is the pure path)."""
    applies, allowed, rule_cc = rules
    c = np.ascontiguousarray  # one compiled signature, whatever layout numpy gave the views
    narrowed = np.array(masks, dtype=np.bool_)
    U0 = np.empty(q_unary.shape)
    _narrow_masks(narrowed, c(q_unary, dtype=np.float64), c(applies, dtype=np.bool_), c(allowed, dtype=np.bool_),
                  np.argsort(rule_cc, kind="stable").astype(np.int64), c(rule_cc, dtype=np.int64),
                  c(unary_on, dtype=np.bool_), min_choices, U0)
    F = np.array(q_pair, dtype=np.float64)
    constrained = np.zeros(len(edges), dtype=np.bool_)
    where, kinds, tables = pair_instances
    if len(where):
        lane_of = np.repeat(np.arange(len(edge_start) - 1), np.diff(edge_start))
        _forbid_pairs(c(where, dtype=np.int64), c(kinds, dtype=np.int64), c(tables, dtype=np.bool_), lane_of,
                      c(edges, dtype=np.int64), c(pair_on, dtype=np.bool_), F, constrained)
    return ProblemBatch(U0, narrowed, edge_start, edges[:, 0].copy(), edges[:, 1].copy(), F, constrained)


@kernel
def _narrow_masks(masks: np.ndarray, q_unary: np.ndarray, applies: np.ndarray, allowed: np.ndarray,
                  rule_order: np.ndarray, rule_cc: np.ndarray, unary_on: np.ndarray, min_choices: int,
                  U0: np.ndarray) -> None:
    """`build_problems`' unary part in place on `masks` (L, N, A), agent by agent: each rule in
    force, in `rule_order`, narrows the mask when it leaves at least as many actions as the floor
    (and one); then `U0` the payoffs with -inf on the masked actions."""
    lanes, agents, actions = masks.shape
    for k in range(lanes):
        for n in range(agents):
            size = 0
            for a in range(actions):
                size += masks[k, n, a]
            floor = min(min_choices, size)
            for r in rule_order:
                if not (applies[k, n, r] and unary_on[k, n, rule_cc[r]]):
                    continue
                count = 0
                for a in range(actions):
                    count += masks[k, n, a] and allowed[k, n, r, a]
                if count >= floor and count > 0:
                    for a in range(actions):
                        masks[k, n, a] = masks[k, n, a] and allowed[k, n, r, a]
                    floor = min(min_choices, count)
            for a in range(actions):
                U0[k, n, a] = q_unary[k, n, a] if masks[k, n, a] else NEG_INF


@kernel
def _forbid_pairs(where: np.ndarray, kinds: np.ndarray, tables: np.ndarray, lane_of: np.ndarray, edges: np.ndarray,
                  pair_on: np.ndarray, F: np.ndarray, constrained: np.ndarray) -> None:
    """`build_problems`' pair part in place on `F` and `constrained`: each pair constraint in force
    for both its agents that forbids some pair puts -inf there (the tables' AND, in any order)."""
    actions = F.shape[1]
    for p in range(len(where)):
        e, kind = where[p], kinds[p]
        lane, i, j = lane_of[e], edges[e, 0], edges[e, 1]
        if not (pair_on[lane, i, kind] and pair_on[lane, j, kind]):
            continue
        every = True
        for a in range(actions):
            for b in range(actions):
                if not tables[p, a, b]:
                    every = False
        if every:
            continue
        for a in range(actions):
            for b in range(actions):
                if not tables[p, a, b]:
                    F[e, a, b] = NEG_INF
        constrained[e] = True


def sample_lane(batch: ProblemBatch, k: int, rng: np.random.Generator) -> np.ndarray | None:
    """A joint action drawn uniformly from problem k's feasible set, draw for draw as
    `selection.sample_feasible` of its `CoordinationProblem` (the same elimination over the same
    constraint tables; counts are integers, so any order of their sums and products is exact)."""
    masks = batch.masks[k]
    sizes = masks.sum(axis=1).tolist()
    if 0 in sizes:
        return None
    columns = np.nonzero(masks)[1]
    ends = list(accumulate(sizes))
    doms = [columns[end - size:end] for size, end in zip(sizes, ends)]  # agent by agent, ascending (np.split's)
    lo, hi = batch.edge_start[k], batch.edge_start[k + 1]
    if not batch.constrained[lo:hi].any():  # every agent is free: one draw each, in agent order
        return np.array([d[int(rng.integers(len(d)))] for d in doms], dtype=np.int64)
    tables: dict[tuple[int, ...], np.ndarray] = {}
    for e in np.flatnonzero(batch.constrained[lo:hi]).tolist():
        i, j = int(batch.pi[lo + e]), int(batch.pj[lo + e])
        allowed = np.isfinite(batch.F[lo + e])[doms[i]][:, doms[j]]
        if not allowed.all():
            tables[(i, j)] = allowed
    _, count, records, dtype, free = selection.count_tables(doms, tables)
    if count == 0:
        return None
    return selection.draw_one(doms, records, dtype, free, rng)


def coordination_problem(batch: ProblemBatch, k: int, q_unary: np.ndarray,
                         q_pair: np.ndarray) -> selection.CoordinationProblem:
    """Problem k as a `CoordinationProblem` that `solve_maxplus` solves as it does `problem_from`'s
    (the same payoffs, masks and constraint tables; a pair constraint that allows every pair, which
    changes nothing, left out): `q_unary` (N, A) and `q_pair` (E, A, A) are the lane's payoffs."""
    lo, hi = batch.edge_start[k], batch.edge_start[k + 1]
    keys = list(zip(batch.pi[lo:hi].tolist(), batch.pj[lo:hi].tolist()))
    forbidding = {key: np.isfinite(batch.F[lo + e]) for e, key in enumerate(keys) if batch.constrained[lo + e]}
    n, actions = q_unary.shape
    return selection.CoordinationProblem(n_actions=[actions] * n, unary=list(q_unary),
                                         edges={key: q_pair[e] for e, key in enumerate(keys)},
                                         pair_constraints=forbidding, masks=list(batch.masks[k]))
