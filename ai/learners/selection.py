"""Constrained joint action selection over a coordination graph.

The bottom level of coordination guided RL maximises ``Q(a) = sum_i q_i(a_i) + sum_(i,j) in E q_ij(a_i, a_j)`` over the
joint actions that satisfy every active coordination constraint (CC), and explores by drawing a joint
action uniformly from that feasible set.  Everything here is a pure function of a
`CoordinationProblem`; randomness only ever comes from an explicit ``np.random.Generator``.

Problem representation (`CoordinationProblem`)
----------------------------------------------
* ``n_actions[i] = A_i``: agent i's actions are ``0 .. A_i - 1`` (sizes may differ between agents).
* ``masks[i]``: boolean ``(A_i,)``, the actions agent i may take (unary constraints).
* ``unary[i]``: float ``(A_i,)``, ``q_i``.
* ``edges[(i, j)]``: float ``(A_i, A_j)``, ``q_ij`` (the coordination graph's edges).
* ``pair_constraints[(i, j)]``: boolean ``(A_i, A_j)``, True where the pair of actions is allowed
  (a CC over two agents: a factor that is 0 when satisfied and -inf when violated).
* ``group_constraints[(i, j, k, ...)]``: boolean ``(A_i, A_j, A_k, ...)``, a CC over any number of
  distinct agents, same 0/-inf semantics.

Keys are canonicalised on construction: pairs become ``(min, max)`` (the table is transposed when
needed) and group scopes are sorted (axes permuted); duplicate keys after canonicalisation are summed
(edges) or AND-ed (constraints).  Payoffs must be finite: hard constraints go into the constraint
tables, never into payoffs as -inf.  Arrays are copied and made read-only.  A joint action is an int
array of shape ``(N,)``.  Use ``dataclasses.replace(problem, pair_constraints=...)`` to build the
problem for another subset of active CCs (it is validated again).

Solvers
-------
* `solve_exact`: bucket (variable) elimination, CC factors 0/-inf, min-fill order.  Exact.  Cost
  ``O(sum over buckets of prod of domain sizes in the bucket)``, i.e. exponential in the induced
  width only: ~1e4 table entries for 4 all-pairs soccer players, trivial for sparse marine graphs.
* `solve_maxplus`: max-plus message passing (Kok and Vlassis 2006) on the factor graph: pairwise
  factors (payoff + pair CC) exchange variable-to-variable messages, CCs over three or more agents
  are factor nodes with variable->factor and factor->variable messages.  Anytime, with decimation,
  and with a complete fallback, so it never returns an infeasible joint action when a feasible one
  exists (and returns None only when the problem is infeasible).
* `sample_feasible`, `count_feasible`: exact uniform sampling from / counting of the feasible set
  ``A_b(s)`` by sum-product elimination over the 0/1 constraint factors (payoffs are ignored), then
  backward sampling.  Cost ``O(sum over buckets of prod of domain sizes)`` on the constraint graph
  (usually much sparser than the coordination graph), plus ``O(N * max A)`` per extra sample.

Tie-breaking
------------
* `solve_exact` is deterministic by default: in back-substitution each agent takes the lowest action
  index that attains its bucket's maximum given the agents chosen before it (so the joint is a
  deterministic function of the problem, but not necessarily the lexicographically smallest optimal
  joint).  Pass ``rng`` to break those ties uniformly at random instead.
* `solve_maxplus` breaks ties among (near-)equal beliefs uniformly at random with ``rng`` -- at the
  start of learning, when all weights are zero, every action is tied and a fixed rule (e.g.
  ``argmax``) would bias exploration towards action 0.  Decimation fixes agents in order of decreasing
  belief margin (forced agents first; equal margins: lowest agent index), each to a randomly
  tie-broken best action.  The returned joint is therefore random among the tied choices, though
  not uniform over all optimal joints; exploration proper should use `sample_feasible`.

Costs per call are in bench/README.md ("Learners").  Elimination orders are memoised on the graph
structure.
"""

from __future__ import annotations

import operator
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property, lru_cache
from math import prod
from typing import Any

import numpy as np

__all__ = [
    "CoordinationProblem",
    "count_feasible",
    "elimination_order",
    "is_feasible",
    "joint_value",
    "sample_feasible",
    "solve_exact",
    "solve_maxplus",
]

_NEG_INF = -np.inf
_max = np.maximum.reduce
_add = np.add.reduce
_DEFAULT_MAX_TABLE = 10_000_000
_AUTO_EXACT_BUDGET = 1_000_000


# ------------------------------------------------------------------------------------------------
# Problem
# ------------------------------------------------------------------------------------------------


def _agent(v: Any, n: int) -> int:
    try:
        i = operator.index(v)
    except TypeError:
        raise ValueError(f"agent index {v!r} is not an integer") from None
    if not 0 <= i < n:
        raise ValueError(f"agent index {i} out of range for {n} agents")
    return i


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


def _payoff(x: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.array(x, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{what}: shape {arr.shape}, expected {shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{what}: payoffs must be finite (put hard constraints in the constraint tables)")
    return arr


def _boolean(x: Any, shape: tuple[int, ...], what: str) -> np.ndarray:
    arr = np.array(x)
    if arr.dtype != bool:
        if arr.dtype.kind not in "iu" or not np.isin(arr, (0, 1)).all():
            raise ValueError(f"{what}: expected a boolean (or 0/1 integer) array, got dtype {arr.dtype}")
        arr = arr.astype(bool)
    if arr.shape != shape:
        raise ValueError(f"{what}: shape {arr.shape}, expected {shape}")
    return arr


@dataclass(frozen=True, eq=False)
class CoordinationProblem:
    """A constrained coordination-graph maximisation problem over N agents (see the module docs).

    ``n_actions`` is required; every other field defaults to "none" (zero payoffs, no edges, no
    constraints, every action allowed).  After construction every field is canonical: ``n_actions``
    a tuple of ints, ``unary`` and ``masks`` tuples of N read-only arrays, and the three mappings
    dicts keyed by sorted agent tuples.
    """

    n_actions: Sequence[int]
    unary: Sequence[Any] | None = None
    edges: Mapping[tuple[int, int], Any] | None = None
    pair_constraints: Mapping[tuple[int, int], Any] | None = None
    group_constraints: Mapping[tuple[int, ...], Any] | None = None
    masks: Sequence[Any] | None = None

    def __post_init__(self) -> None:
        sizes = tuple(operator.index(a) for a in self.n_actions)
        if not sizes:
            raise ValueError("a problem needs at least one agent")
        if min(sizes) < 1:
            raise ValueError(f"every agent needs at least one action, got {sizes}")
        n = len(sizes)

        if self.unary is None:
            unary = tuple(np.zeros(a) for a in sizes)
        else:
            if len(self.unary) != n:
                raise ValueError(f"unary: {len(self.unary)} arrays for {n} agents")
            unary = tuple(_payoff(u, (a,), f"unary[{i}]") for i, (u, a) in enumerate(zip(self.unary, sizes)))

        if self.masks is None:
            masks = tuple(np.ones(a, dtype=bool) for a in sizes)
        else:
            if len(self.masks) != n:
                raise ValueError(f"masks: {len(self.masks)} arrays for {n} agents")
            masks = tuple(_boolean(m, (a,), f"masks[{i}]") for i, (m, a) in enumerate(zip(self.masks, sizes)))

        def pairs(table: Mapping | None, what: str, convert, merge) -> dict:
            out: dict[tuple[int, int], np.ndarray] = {}
            for key, value in (table or {}).items():
                try:
                    i, j = key
                except (TypeError, ValueError):
                    raise ValueError(f"{what}: key {key!r} is not a pair of agents") from None
                i, j = _agent(i, n), _agent(j, n)
                if i == j:
                    raise ValueError(f"{what}: key {key!r} pairs an agent with itself")
                arr = convert(value, (sizes[i], sizes[j]), f"{what}[{key!r}]")
                if i > j:
                    i, j, arr = j, i, arr.T.copy()
                out[(i, j)] = merge(out[(i, j)], arr) if (i, j) in out else arr
            return {k: _frozen(v) for k, v in out.items()}

        edges = pairs(self.edges, "edges", _payoff, np.add)
        pair_constraints = pairs(self.pair_constraints, "pair_constraints", _boolean, np.logical_and)

        groups: dict[tuple[int, ...], np.ndarray] = {}
        for key, value in (self.group_constraints or {}).items():
            try:
                scope = tuple(_agent(v, n) for v in key)
            except TypeError:
                raise ValueError(f"group_constraints: key {key!r} is not a tuple of agents") from None
            if not scope or len(set(scope)) != len(scope):
                raise ValueError(f"group_constraints: key {key!r} must name distinct agents")
            arr = _boolean(value, tuple(sizes[v] for v in scope), f"group_constraints[{key!r}]")
            perm = np.argsort(scope, kind="stable")
            scope = tuple(scope[p] for p in perm)
            arr = np.ascontiguousarray(np.transpose(arr, perm))
            groups[scope] = np.logical_and(groups[scope], arr) if scope in groups else arr
        groups = {k: _frozen(v) for k, v in groups.items()}

        for arr in unary + masks:
            _frozen(arr)
        object.__setattr__(self, "n_actions", sizes)
        object.__setattr__(self, "unary", unary)
        object.__setattr__(self, "masks", masks)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "pair_constraints", pair_constraints)
        object.__setattr__(self, "group_constraints", groups)

    @property
    def n_agents(self) -> int:
        """N, the number of agents."""
        return len(self.n_actions)

    @property
    def n_joint(self) -> int:
        """The size of the unconstrained joint action space, ``prod(A_i)``."""
        return prod(self.n_actions)

    @cached_property
    def _compiled(self) -> _Compiled:
        return _Compiled(self)

    def _check_joint(self, joint: Any) -> np.ndarray:
        a = np.asarray(joint)
        if a.shape != (self.n_agents,) or (a.size and a.dtype.kind not in "iu"):
            raise ValueError(f"a joint action is {self.n_agents} integers, got {joint!r}")
        a = a.astype(np.int64)
        if (a < 0).any() or (a >= np.asarray(self.n_actions)).any():
            raise ValueError(f"joint action {a.tolist()} out of range for action counts {self.n_actions}")
        return a


def is_feasible(problem: CoordinationProblem, joint: Any) -> bool:
    """True when ``joint`` satisfies every mask, pair constraint and group constraint."""
    a = problem._check_joint(joint)
    if not all(m[x] for m, x in zip(problem.masks, a)):
        return False
    if not all(c[a[i], a[j]] for (i, j), c in problem.pair_constraints.items()):
        return False
    return all(c[tuple(a[list(s)])] for s, c in problem.group_constraints.items())


def joint_value(problem: CoordinationProblem, joint: Any) -> float:
    """``sum_i q_i(a_i) + sum_(i,j) q_ij(a_i, a_j)``, or -inf when ``joint`` violates a constraint."""
    a = problem._check_joint(joint)
    if not is_feasible(problem, a):
        return _NEG_INF
    value = sum(float(u[x]) for u, x in zip(problem.unary, a))
    return value + sum(float(q[a[i], a[j]]) for (i, j), q in problem.edges.items())


# ------------------------------------------------------------------------------------------------
# Elimination (exact maximisation, counting, sampling)
# ------------------------------------------------------------------------------------------------


def _domains(problem: CoordinationProblem) -> list[np.ndarray] | None:
    """The allowed actions of each agent (masks and unary group constraints); None if one is empty."""
    masks = [m.copy() for m in problem.masks]
    for scope, allowed in problem.group_constraints.items():
        if len(scope) == 1:
            masks[scope[0]] &= allowed
    doms = [np.flatnonzero(m) for m in masks]
    return None if any(d.size == 0 for d in doms) else doms


def _restrict(table: np.ndarray, scope: tuple[int, ...], doms: list[np.ndarray], sizes: Sequence[int]) -> np.ndarray:
    """``table`` (over ``scope``'s full action sets) restricted to the allowed-action domains."""
    if all(len(doms[v]) == sizes[v] for v in scope):
        return table
    return table[np.ix_(*(doms[v] for v in scope))]


def _constraint_tables(problem: CoordinationProblem, doms: list[np.ndarray]) -> dict[tuple[int, ...], np.ndarray]:
    """Constraint factors of arity >= 2 restricted to ``doms``, AND-merged by scope."""
    tables: dict[tuple[int, ...], np.ndarray] = {}
    items = list(problem.pair_constraints.items()) + [
        (s, c) for s, c in problem.group_constraints.items() if len(s) >= 2
    ]
    for scope, allowed in items:
        sub = _restrict(allowed, scope, doms, problem.n_actions)
        tables[scope] = tables[scope] & sub if scope in tables else sub
    return tables


def _interaction_graph(n: int, scopes) -> list[set[int]]:
    adj: list[set[int]] = [set() for _ in range(n)]
    for scope in scopes:
        if len(scope) > 1:
            for v in scope:
                adj[v].update(scope)
    for v in range(n):
        adj[v].discard(v)
    return adj


def _eliminate_vertex(adj: list[set[int]], v: int) -> None:
    nb = adj[v]
    for u in nb:
        adj[u] |= nb
        adj[u].discard(u)
        adj[u].discard(v)
    adj[v] = set()


def _greedy_order(n: int, scopes, sizes: Sequence[int], heuristic: str) -> tuple[list[int], int]:
    """Greedy elimination order and the largest bucket table (entries) it creates.

    ``"minfill"``: fewest fill-in edges; ``"mindegree"``: fewest neighbours; ties go to the smaller
    bucket table, then to the lowest agent index.  Memoised on the graph structure (a pure
    function of it), since the same coordination graphs recur tick after tick."""
    if heuristic not in ("minfill", "mindegree"):
        raise ValueError(f"unknown elimination heuristic {heuristic!r}")
    structure = tuple(sorted({tuple(sc) for sc in scopes if len(sc) > 1}))
    order, worst = _greedy_order_cached(n, structure, tuple(sizes), heuristic)
    return list(order), worst


@lru_cache(maxsize=1024)
def _greedy_order_cached(n: int, scopes: tuple, sizes: tuple, heuristic: str) -> tuple[tuple[int, ...], int]:
    adj = _interaction_graph(n, scopes)

    def key(v: int) -> tuple[int, int, int]:
        nb = adj[v]
        d = len(nb)
        if heuristic == "mindegree":
            first = d
        else:
            first = 0 if d < 2 else d * (d - 1) // 2 - sum(len(adj[u] & nb) for u in nb) // 2
        return (first, sizes[v] * prod(sizes[u] for u in nb), v)

    keys = {v: key(v) for v in range(n)}
    order, worst = [], 1
    while keys:
        best_key = min(keys.values())
        best = best_key[2]
        worst = max(worst, best_key[1])
        touched = set(adj[best])
        for u in adj[best]:
            touched |= adj[u]
        _eliminate_vertex(adj, best)
        del keys[best]
        order.append(best)
        for u in touched:  # only their fill-in or weight can have changed
            if u in keys:
                keys[u] = key(u)
    return tuple(order), worst


def _elimination_cost(n: int, scopes, sizes: Sequence[int], order: Sequence[int]) -> int:
    """The largest bucket table (entries) that eliminating in ``order`` creates."""
    adj = _interaction_graph(n, scopes)
    worst = 1
    for v in order:
        worst = max(worst, sizes[v] * prod(sizes[u] for u in adj[v]))
        _eliminate_vertex(adj, v)
    return worst


def _order_from_scopes(n: int, scopes, sizes: Sequence[int], heuristic: str) -> list[int]:
    return _greedy_order(n, scopes, sizes, heuristic)[0]


def _resolve_order(problem: CoordinationProblem, order, scopes, sizes) -> list[int]:
    n = problem.n_agents
    if isinstance(order, str):
        return _order_from_scopes(n, scopes, sizes, order)
    result = [operator.index(v) for v in order]
    if sorted(result) != list(range(n)):
        raise ValueError(f"order must be a permutation of range({n}), got {order!r}")
    return result


def elimination_order(problem: CoordinationProblem, heuristic: str = "minfill", *, constraints_only: bool = False) -> list[int]:
    """The greedy elimination order `solve_exact` uses (diagnostics).

    ``heuristic`` is ``"minfill"`` (fewest fill-in edges) or ``"mindegree"``; ties go to the smaller
    bucket table, then to the lowest agent index.  Sizes are those of the allowed-action domains.
    With ``constraints_only`` the graph has only the constraint scopes (what counting and sampling
    eliminate over; they additionally leave out agents under no constraint).
    """
    doms = _domains(problem)
    sizes = [len(d) for d in doms] if doms is not None else list(problem.n_actions)
    scopes = list(problem.pair_constraints) + [s for s in problem.group_constraints if len(s) >= 2]
    if not constraints_only:
        scopes += list(problem.edges)
    return _order_from_scopes(problem.n_agents, scopes, sizes, heuristic)


def _combine(tables, scope: tuple[int, ...], sizes: Sequence[int], op, fill, dtype) -> np.ndarray:
    """Broadcast-combine factors (each over a sorted sub-scope of the sorted ``scope``)."""
    shape = tuple(sizes[v] for v in scope)
    out = None
    for sub, table in tables:
        t = table.reshape(tuple(sizes[v] if v in sub else 1 for v in scope))
        out = t if out is None else op(out, t)
    if out is None:
        return np.full(shape, fill, dtype=dtype)
    if out.shape != shape:
        out = op(out, np.full(shape, fill, dtype=dtype))
    return out


def _eliminate(tables: dict, sizes: Sequence[int], order: Sequence[int], mode: str, dtype):
    """Bucket elimination; returns (constant, records) with records[k] = (var, scope, bucket table)."""
    if mode == "max":
        op, fill, reduce = np.add, 0.0, np.max
    else:
        op, fill, reduce = np.multiply, 1, np.sum
    pool = [(scope, t) for scope, t in tables.items()]
    records = []
    for x in order:
        bucket = [f for f in pool if x in f[0]]
        pool = [f for f in pool if x not in f[0]]
        scope = tuple(sorted(set().union((x,), *(s for s, _ in bucket))))
        table = _combine(bucket, scope, sizes, op, fill, dtype)
        records.append((x, scope, table))
        rest = tuple(v for v in scope if v != x)
        pool.append((rest, reduce(table, axis=scope.index(x))))
    const = fill  # combined with Python operators: np.multiply(1, 9) would turn Python ints into int64
    for _, t in pool:
        t = t[()] if isinstance(t, np.ndarray) else t
        const = const + t if mode == "max" else const * t
    return const, records


def _pick(weights: np.ndarray, rng: np.random.Generator | None, tol: float) -> int:
    best = weights.max()
    if rng is None:
        return int(np.argmax(weights))
    tied = np.flatnonzero(weights >= best - tol)
    return int(tied[0] if tied.size == 1 else tied[rng.integers(tied.size)])


def solve_exact(
    problem: CoordinationProblem,
    *,
    order: str | Sequence[int] = "minfill",
    rng: np.random.Generator | None = None,
    max_table_size: int = _DEFAULT_MAX_TABLE,
    tol: float = 1e-9,
) -> tuple[np.ndarray | None, float]:
    """The best feasible joint action and its value by bucket elimination; ``(None, -inf)`` if none.

    Factors: the unary payoffs, the edge payoffs and every constraint as a 0/-inf table, over the
    agents' allowed-action domains (masks are applied by shrinking the domains first).  ``order`` is
    an elimination heuristic (``"minfill"``, ``"mindegree"``) or an explicit permutation.  Ties: see
    the module docs (lowest index, or uniform among tied actions of each bucket when ``rng`` is given).
    Raises ValueError if a bucket table would exceed ``max_table_size`` entries (use `solve_maxplus`).
    """
    if rng is not None and not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator or None")
    doms = _domains(problem)
    if doms is None:
        return None, _NEG_INF
    sizes = [len(d) for d in doms]
    full = problem.n_actions
    tables: dict[tuple[int, ...], np.ndarray] = {(i,): _restrict(problem.unary[i], (i,), doms, full) for i in range(len(doms))}
    for (i, j), q in problem.edges.items():
        tables[(i, j)] = _restrict(q, (i, j), doms, full)
    for scope, allowed in _constraint_tables(problem, doms).items():
        if allowed.all():
            continue
        penalty = np.where(allowed, 0.0, _NEG_INF)
        tables[scope] = tables[scope] + penalty if scope in tables else penalty
    if isinstance(order, str):
        order, cost = _greedy_order(problem.n_agents, list(tables), sizes, order)
    else:
        order = _resolve_order(problem, order, list(tables), sizes)
        cost = _elimination_cost(problem.n_agents, list(tables), sizes, order)
    if cost > max_table_size:
        raise ValueError(f"exact elimination needs a {cost}-entry table (max_table_size={max_table_size})")
    with np.errstate(invalid="ignore"):
        best, records = _eliminate(tables, sizes, order, "max", float)
    if not np.isfinite(best):
        return None, _NEG_INF
    choice = np.full(problem.n_agents, -1, dtype=np.int64)
    for x, scope, table in reversed(records):
        idx = tuple(slice(None) if v == x else choice[v] for v in scope)
        choice[x] = _pick(table[idx], rng, tol)
    joint = np.array([doms[i][c] for i, c in enumerate(choice)], dtype=np.int64)
    return joint, joint_value(problem, joint)


def _count_setup(problem: CoordinationProblem):
    """Sum-product elimination over the problem's 0/1 constraint factors (`count_tables`), or None
    when some agent has no allowed action."""
    doms = _domains(problem)
    if doms is None:
        return None
    return count_tables(doms, _constraint_tables(problem, doms))


def count_tables(doms: list[np.ndarray], constraint_tables: dict[tuple[int, ...], np.ndarray]):
    """Sum-product elimination over 0/1 constraint tables (scope -> allowed, over the agents'
    domains `doms`): (domains, count, records, dtype, free agents).  Agents under no constraint
    ("free") are left out of the elimination: they multiply the count and are sampled alone."""
    sizes = [len(d) for d in doms]
    dtype = np.int64 if prod(sizes) < 2**62 else object  # counts never exceed prod(sizes)
    tables = {s: t.astype(dtype) for s, t in constraint_tables.items() if not t.all()}
    bound = sorted(set().union(*tables))
    local = {v: k for k, v in enumerate(bound)}
    free = [v for v in range(len(doms)) if v not in local]
    order, _ = _greedy_order(
        len(bound), [tuple(local[v] for v in sc) for sc in tables], [sizes[v] for v in bound], "minfill"
    )
    total, records = _eliminate(tables, sizes, [bound[k] for k in order], "sum", dtype)
    return doms, int(total) * prod(sizes[v] for v in free), records, dtype, free


def draw_one(doms: list[np.ndarray], records, dtype, free: list[int], rng: np.random.Generator) -> np.ndarray:
    """One uniform feasible joint action from a `count_tables` elimination (its count > 0): the
    free agents first, in order, then the eliminated ones backwards through their records."""
    vals = [0] * len(doms)
    for v in free:
        vals[v] = int(rng.integers(len(doms[v])))
    for x, scope, table in reversed(records):
        w = table[tuple(slice(None) if v == x else vals[v] for v in scope)]
        cum = np.cumsum(w.astype(float) if dtype is object else w)
        u = rng.random() * cum[-1] if dtype is object else rng.integers(cum[-1])
        vals[x] = min(int(np.searchsorted(cum, u, side="right")), len(cum) - 1)
    return np.array([doms[i][v] for i, v in enumerate(vals)], dtype=np.int64)


def count_feasible(problem: CoordinationProblem) -> int:
    """The number of feasible joint actions ``|A_b(s)|`` (exact, by sum-product elimination)."""
    setup = _count_setup(problem)
    return 0 if setup is None else setup[1]


def sample_feasible(problem: CoordinationProblem, rng: np.random.Generator, size: int | None = None) -> np.ndarray | None:
    """A feasible joint action drawn uniformly from the feasible set, or None if it is empty.

    With ``size``, an ``(size, N)`` array of independent uniform draws (the elimination is shared).
    Exactly uniform while counts fit in int64 (integer arithmetic throughout); beyond that float.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    setup = _count_setup(problem)
    if setup is None or setup[1] == 0:
        return None
    doms, _, records, dtype, free = setup
    if size is None:  # one draw: plain indexing, no batching machinery
        return draw_one(doms, records, dtype, free, rng)
    k = operator.index(size)
    vals = np.zeros((k, problem.n_agents), dtype=np.int64)
    for v in free:
        vals[:, v] = rng.integers(0, len(doms[v]), size=k)
    for x, scope, table in reversed(records):
        others = [v for v in scope if v != x]
        moved = np.moveaxis(table, scope.index(x), -1)
        w = moved[tuple(vals[:, v] for v in others)] if others else np.broadcast_to(moved, (k, moved.shape[-1]))
        if dtype is object:
            w = w.astype(float)
        cum = np.cumsum(w, axis=1)
        u = rng.random(k) * cum[:, -1] if dtype is object else rng.integers(0, cum[:, -1])
        vals[:, x] = np.minimum((cum <= u[:, None]).sum(axis=1), w.shape[1] - 1)
    return np.stack([doms[i][vals[:, i]] for i in range(problem.n_agents)], axis=1)


# ------------------------------------------------------------------------------------------------
# Max-plus
# ------------------------------------------------------------------------------------------------


class _Compiled:
    """Padded arrays for max-plus.  Every agent gets ``amax`` action slots; padding is -inf.

    Layout is action-major ("transposed"): messages ``MT`` are ``(amax, R)``, one column per message
    slot, so that every reduction over actions is a reduction over axis 0 (elementwise maxima of
    contiguous rows, much faster in numpy than reducing a short last axis).  Columns: ``0..E-1``
    pairwise messages i->j (edge e = (i, j), i < j), ``E..2E-1`` j->i, then one column per
    (group factor, member) slot for factor->variable messages, then a zero column used as padding
    by the gather index arrays.  Variable->factor messages are "cavities": the agent's unary plus
    its incoming messages except the one from the receiver, gathered through ``out_excl`` (never
    obtained by subtraction, which -inf would turn into nan).
    """

    def __init__(self, p: CoordinationProblem):
        n = p.n_agents
        sizes = p.n_actions
        amax = max(sizes)
        self.n, self.sizes, self.amax = n, sizes, amax

        masks = list(p.masks)
        pair_allowed: dict[tuple[int, int], np.ndarray] = dict(p.pair_constraints)
        groups = []
        for scope, allowed in p.group_constraints.items():
            if len(scope) == 1:
                masks[scope[0]] = masks[scope[0]] & allowed
            elif len(scope) == 2:
                pair_allowed[scope] = pair_allowed[scope] & allowed if scope in pair_allowed else allowed
            else:
                groups.append((scope, allowed))

        U0 = np.full((n, amax), _NEG_INF)
        for i in range(n):
            U0[i, : sizes[i]] = np.where(masks[i], p.unary[i], _NEG_INF)
        self.U0 = U0
        self.UT0 = np.ascontiguousarray(U0.T)
        self.U0_flat = U0.ravel()
        self.row_base = np.arange(n) * amax

        keys = sorted(set(p.edges) | set(pair_allowed))
        E = len(keys)
        self.E = E
        self.pi = np.array([k[0] for k in keys], dtype=np.int64)
        self.pj = np.array([k[1] for k in keys], dtype=np.int64)
        F = np.full((E, amax, amax), _NEG_INF)
        self.constrained_edges = []
        for e, key in enumerate(keys):
            q = p.edges.get(key)
            allowed = pair_allowed.get(key)
            block = F[e, : sizes[key[0]], : sizes[key[1]]]
            block[...] = 0.0 if q is None else q
            if allowed is not None and not allowed.all():
                block[~allowed] = _NEG_INF
                self.constrained_edges.append(e)
        self.F = F
        self.F_flat = F.ravel()
        self.F_base = np.arange(E) * (amax * amax)
        FdT = np.empty((amax, amax, 2 * E))  # (sender's action, receiver's action, directed edge)
        FdT[:, :, :E] = F.transpose(1, 2, 0)
        FdT[:, :, E:] = F.transpose(2, 1, 0)
        self.FdT = FdT

        self.groups = groups
        self.group_tables = [np.where(allowed, 0.0, _NEG_INF) for _, allowed in groups]
        slots = []  # (group, agent)
        self.group_cols: list[list[int]] = []
        for g, (scope, _) in enumerate(groups):
            self.group_cols.append([2 * E + len(slots) + r for r in range(len(scope))])
            slots.extend((g, v) for v in scope)
        self.n_out = 2 * E + len(slots)
        zero = self.n_out

        incoming: list[list[int]] = [[] for _ in range(n)]
        for e in range(E):
            incoming[self.pj[e]].append(e)
            incoming[self.pi[e]].append(E + e)
        for s, (_, v) in enumerate(slots):
            incoming[v].append(2 * E + s)
        D = max(1, max(len(x) for x in incoming))
        self.in_idx = np.array([x + [zero] * (D - len(x)) for x in incoming], dtype=np.int64).T.copy()  # (D, n)

        out_src, out_excl = [], []
        for d in range(2 * E):
            src = int(self.pi[d] if d < E else self.pj[d - E])
            rev = d + E if d < E else d - E
            out_src.append(src)
            out_excl.append([r for r in incoming[src] if r != rev])
        for s, (_, v) in enumerate(slots):
            out_src.append(v)
            out_excl.append([r for r in incoming[v] if r != 2 * E + s])
        Dx = max([1] + [len(x) for x in out_excl])
        self.out_src = np.array(out_src, dtype=np.int64)
        self.out_excl = np.array([x + [zero] * (Dx - len(x)) for x in out_excl], dtype=np.int64).reshape(-1, Dx).T.copy()
        self._search_structs = None
        self._in_dir = None

    # -- message passing ------------------------------------------------------------------------

    def initial_messages(self) -> np.ndarray:
        return np.zeros((self.amax, self.n_out + 1))

    def iterate(self, MT: np.ndarray, UT: np.ndarray, damping: float, tol: float):
        """One synchronous max-plus sweep; returns (new messages, dead, converged)."""
        O, twoE = self.n_out, 2 * self.E
        CT = UT.take(self.out_src, axis=1)  # cavities (amax, O): sender's unary + other incoming
        CT += _add(MT.take(self.out_excl, axis=1), axis=1)
        new = np.empty_like(MT)
        new[:, O] = 0.0
        if twoE:
            _max(self.FdT + CT[:, None, :twoE], axis=0, out=new[:, :twoE])
        for g, (scope, _) in enumerate(self.groups):
            cols = self.group_cols[g]
            k = len(scope)
            cav = []
            for r, v in enumerate(scope):
                shape = [1] * k
                shape[r] = self.sizes[v]
                cav.append(CT[: self.sizes[v], cols[r]].reshape(shape))
            table = self.group_tables[g]
            for r, v in enumerate(scope):
                total = table
                for q in range(k):
                    if q != r:
                        total = total + cav[q]
                new[: self.sizes[v], cols[r]] = total.max(axis=tuple(q for q in range(k) if q != r))
                new[self.sizes[v] :, cols[r]] = _NEG_INF
        if not O:
            return new, False, True
        body = new[:, :O]
        peak = _max(body, axis=0)
        if _NEG_INF in peak:
            return MT, True, False  # a message that is -inf everywhere: no feasible joint action
        body -= peak
        old = MT[:, :O]
        if damping:
            body *= 1.0 - damping
            body += damping * old
        # nan (both -inf) compares False, a changed -inf pattern gives inf > tol.
        converged = not (np.abs(body - old) > tol).any()
        return new, False, converged

    def beliefs(self, MT: np.ndarray, UT: np.ndarray) -> np.ndarray:
        """``(amax, n)`` beliefs: unary plus every incoming message."""
        return UT + _add(MT.take(self.in_idx, axis=1), axis=1)

    def value(self, joint: np.ndarray) -> float:
        """Q of a joint action (index array), -inf when it violates a constraint or mask."""
        v = float(self.U0_flat.take(self.row_base + joint).sum())
        if self.E:
            v += float(self.F_flat.take(self.F_base + joint[self.pi] * self.amax + joint[self.pj]).sum())
        if v == _NEG_INF:
            return v
        for scope, allowed in self.groups:
            if not allowed[tuple(joint[list(scope)])]:
                return _NEG_INF
        return v

    def polish(self, joint: np.ndarray, tol: float, passes: int, counts: dict[str, int] | None = None) -> np.ndarray:
        """Sequential best-response (iterated conditional modes) from a feasible joint action.

        Each agent in turn switches to its best action given the others' (the constraints make
        incompatible actions -inf), only when that gains more than ``tol``.  The value never
        decreases, so feasibility is kept; stops after ``passes`` sweeps or a sweep without change.
        """
        if self._in_dir is None:
            dst = np.concatenate([self.pj, self.pi])
            src = np.concatenate([self.pi, self.pj])
            self._in_dir = [np.flatnonzero(dst == i) for i in range(self.n)]
            self._in_src = [src[ds] for ds in self._in_dir]
        _, var_groups = self._structs()
        joint = joint.copy()
        for _ in range(passes):
            if counts is not None:
                counts["polish"] += 1
            changed = False
            for i in range(self.n):
                ds = self._in_dir[i]
                if ds.size:
                    s = self.U0[i] + _add(self.FdT[joint[self._in_src[i]], :, ds], axis=0)
                else:
                    s = self.U0[i].copy()
                for g in var_groups[i]:
                    scope, allowed = self.groups[g]
                    sub = allowed[tuple(slice(None) if v == i else joint[v] for v in scope)]
                    s[: self.sizes[i]][~sub] = _NEG_INF
                a = int(np.argmax(s))
                if s[a] > s[joint[i]] + tol:
                    joint[i] = a
                    changed = True
            if not changed:
                break
        return joint

    # -- constraint search ---------------------------------------------------------------------

    def _structs(self):
        if self._search_structs is None:
            nbrs: list[list[tuple[int, np.ndarray]]] = [[] for _ in range(self.n)]
            finite = np.isfinite(self.F)
            for e in self.constrained_edges:
                i, j = int(self.pi[e]), int(self.pj[e])
                nbrs[i].append((j, finite[e]))
                nbrs[j].append((i, finite[e].T.copy()))
            var_groups: list[list[int]] = [[] for _ in range(self.n)]
            for g, (scope, _) in enumerate(self.groups):
                for v in scope:
                    var_groups[v].append(g)
            self._search_structs = (nbrs, var_groups)
        return self._search_structs

    def _propagate(self, dom: np.ndarray, assign: np.ndarray, i: int) -> bool:
        """Forward checking after assigning agent i (``dom`` is updated in place); False on a wipe-out."""
        nbrs, var_groups = self._structs()
        a = assign[i]
        for j, compat in nbrs[i]:
            if assign[j] < 0:
                dom[j] &= compat[a]
                if not dom[j].any():
                    return False
        for g in var_groups[i]:
            scope, allowed = self.groups[g]
            sub = allowed[tuple(slice(None) if assign[v] < 0 else assign[v] for v in scope)]
            free = [v for v in scope if assign[v] < 0]
            if not free:
                if not sub:
                    return False
                continue
            for r, v in enumerate(free):
                shape = [1] * len(free)
                shape[r] = self.sizes[v]
                sub = sub & dom[v, : self.sizes[v]].reshape(shape)
            for r, v in enumerate(free):
                support = sub.any(axis=tuple(q for q in range(len(free)) if q != r))
                dom[v, : self.sizes[v]] &= support
                if not support.any():
                    return False
        return True

    def repair(self, BT: np.ndarray, rng: np.random.Generator, tol: float) -> np.ndarray | None:
        """Greedy conditional decoding: agents in order of decreasing belief margin each take their
        best action (near-ties at random) among those consistent with the agents before them
        (forward checking through the constraints).  None at a dead end."""
        B = BT.T
        dom = np.isfinite(B)
        keys = rng.random(B.shape)
        assign = np.full(self.n, -1, dtype=np.int64)
        for i in np.argsort(-_margins(BT), kind="stable").tolist():
            s = np.where(dom[i], B[i], _NEG_INF)
            top = s.max()
            if top == _NEG_INF:
                return None
            a = int(np.argmax(np.where(s >= top - tol, keys[i], -1.0)))
            assign[i] = a
            dom[i] = False
            dom[i, a] = True
            if not self._propagate(dom, assign, i):
                return None
        return assign

    def search(self, BT: np.ndarray, dom0: np.ndarray, rng: np.random.Generator, tol: float) -> np.ndarray | None:
        """Complete depth-first search for a feasible joint action, with forward checking.

        Agents: fewest remaining actions first (ties: lowest index); actions: highest belief first,
        near-ties (within tol) in random order.  ``dom0`` (n, amax): the actions to consider; it
        must contain every feasible joint action (e.g. the finite beliefs, which are sound) for the
        search to be complete -- then it returns None only if no feasible joint action exists.
        """
        scores = np.where(np.isfinite(BT.T), BT.T, -1e300)
        dom0 = dom0 & np.isfinite(self.U0)
        assign = np.full(self.n, -1, dtype=np.int64)

        def order_values(i: int, dom: np.ndarray) -> np.ndarray:
            cand = np.flatnonzero(dom[i])
            s = scores[i, cand]
            top = s.max()
            prio = np.where(s >= top - tol, top, s)
            return cand[np.lexsort((rng.random(cand.size), -prio))]

        def rec(dom: np.ndarray, depth: int) -> bool:
            if depth == self.n:
                return True
            counts = np.where(assign < 0, dom.sum(axis=1), self.amax + 1)
            i = int(np.argmin(counts))
            for a in order_values(i, dom).tolist():
                assign[i] = a
                d2 = dom.copy()
                d2[i] = False
                d2[i, a] = True
                if self._propagate(d2, assign, i) and rec(d2, depth + 1):
                    return True
                assign[i] = -1
            return False

        if not dom0.any(axis=1).all():
            return None
        return assign.copy() if rec(dom0, 0) else None


def _decode(BT: np.ndarray, rng: np.random.Generator, tol: float):
    """Per-agent argmax of ``(amax, n)`` beliefs, near-ties (within tol) broken uniformly at random.

    Returns (joint, tied) with ``tied`` the ``(amax, n)`` boolean matrix of best actions."""
    tied = BT >= _max(BT, axis=0) - tol
    joint = np.where(tied, rng.random(BT.shape), -1.0).argmax(axis=0)
    return joint, tied


def _margins(BT: np.ndarray) -> np.ndarray:
    """Best minus second-best belief per agent (inf when only one action is still possible)."""
    if BT.shape[0] == 1:
        return np.full(BT.shape[1], np.inf)
    part = np.partition(-BT, 1, axis=0)
    return part[1] - part[0]


def solve_maxplus(
    problem: CoordinationProblem,
    rng: np.random.Generator,
    *,
    iterations: int = 10,
    damping: float = 0.0,
    anytime: bool = True,
    decimation: bool = True,
    tol: float = 1e-9,
    fallback: str = "auto",
    polish: int = 3,
    stats: dict[str, int] | None = None,
) -> tuple[np.ndarray | None, float]:
    """Approximate constrained maximisation by max-plus; ``(joint, value)`` or ``(None, -inf)``.

    * Messages: synchronous sweeps (at most ``iterations``; stops early once no message moves by
      more than ``tol``), each message normalised so that its maximum is 0, optionally damped
      (``m = damping * m_old + (1 - damping) * m_new``).  Constraint factors carry -inf entries.
      -inf entries are sound (an action whose message or belief is -inf is in no feasible joint
      action, by induction over the sweeps), so a message or a belief that is -inf everywhere
      proves the problem infeasible.
    * ``anytime``: after every sweep the beliefs are decoded (argmax, near-ties within ``tol``
      broken uniformly at random) and the decoded joint is validated; while no feasible joint has
      been found an infeasible decode is repaired (greedy conditional decoding with forward
      checking, most decided agents first).  The best feasible joint seen is kept.  Without
      ``anytime`` only the last sweep is decoded (and repaired).
    * ``decimation``: if the last decode had ties or was infeasible, agents are fixed (agents left
      with a single possible action all at once, otherwise the one with the largest belief margin;
      equal margins: lowest index), each to its best action (near-ties at random), by restricting
      its mask to that action.  The next sweeps fold its payoffs into its neighbours and restrict
      their actions through the constraints; message passing is re-run (warm, at most
      ``iterations`` sweeps) until the decode is feasible and has no ties among the free agents.
    * Guarantee: if no feasible joint was found (decimation dead-ended, or was disabled),
      ``fallback`` runs: ``"exact"`` (`solve_exact` with random tie-breaking), ``"search"``
      (complete backtracking search ordered by the beliefs) or ``"auto"`` (exact when its largest
      table has at most 1e6 entries, else search).  So a joint action is returned iff the problem
      is feasible, and it is always feasible.
    * ``polish``: up to that many sweeps of sequential best response (each agent in turn switches
      to its best action given the others, only on a gain larger than ``tol``) on the returned
      joint; the value never decreases and feasibility is kept.  0 disables it.
    * ``tol``: absolute tolerance for belief ties, message convergence and polishing gains.
    * ``stats``: if given, a dict whose counters ``sweeps`` (message-passing sweeps, decimation's
      included), ``polish`` (best-response passes) and ``fallback`` (1 if the fallback ran) are
      increased, for learners that account for the messages of a distributed max-plus.

    Exact on acyclic factor graphs when ``iterations`` is at least the graph's diameter (ties are
    resolved by decimation); approximate, but always feasible, on loopy ones.
    """
    if not isinstance(rng, np.random.Generator):
        raise TypeError("rng must be a numpy.random.Generator")
    if not 0.0 <= damping < 1.0:
        raise ValueError(f"damping must be in [0, 1), got {damping}")
    if fallback not in ("auto", "exact", "search"):
        raise ValueError(f"unknown fallback {fallback!r}")
    cp: _Compiled = problem._compiled
    UT = cp.UT0
    if (UT.max(axis=0) == _NEG_INF).any():
        return None, _NEG_INF
    best_joint, best_value = None, _NEG_INF
    counts = {"sweeps": 0, "polish": 0, "fallback": 0} if stats is None else stats
    for key in ("sweeps", "polish", "fallback"):
        counts.setdefault(key, 0)

    def keep(joint: np.ndarray, value: float) -> None:
        nonlocal best_joint, best_value
        if value > best_value:
            best_joint, best_value = joint.copy(), value

    def decode(MT: np.ndarray, repair: bool):
        BT = cp.beliefs(MT, UT)
        if (BT.max(axis=0) == _NEG_INF).any():
            return None  # some agent has no action left: infeasible
        joint, tied = _decode(BT, rng, tol)
        value = cp.value(joint)
        if value > _NEG_INF:
            keep(joint, value)
        elif repair and best_joint is None:
            fixed = cp.repair(BT, rng, tol)
            if fixed is not None:
                keep(fixed, cp.value(fixed))
        return BT, joint, tied, value

    with np.errstate(invalid="ignore", over="ignore"):
        MT = cp.initial_messages()
        state = decode(MT, repair=True) if iterations <= 0 else None
        for t in range(max(0, iterations)):
            MT, dead, converged = cp.iterate(MT, UT, damping, tol)
            counts["sweeps"] += 1
            if dead:
                return None, _NEG_INF
            last = converged or t == iterations - 1
            if anytime or last:
                state = decode(MT, repair=True)
                if state is None:
                    return None, _NEG_INF
            if converged:
                break
        if state is None:
            return None, _NEG_INF
        BT, joint, tied, value = state
        BT_main = BT

        if decimation and (value == _NEG_INF or (_add(tied, axis=0) > 1).any()):
            UT = cp.UT0.copy()
            fixed = np.zeros(cp.n, dtype=bool)
            while not fixed.all():
                margin = np.where(fixed, -np.inf, _margins(BT))
                forced = ~fixed & (margin == np.inf)
                for i in np.flatnonzero(forced) if forced.any() else [int(np.argmax(margin))]:
                    a = joint[i]
                    UT[:, i] = _NEG_INF
                    UT[a, i] = cp.U0[i, a]
                    fixed[i] = True
                dead = False
                for _ in range(max(1, iterations)):
                    MT, dead, converged = cp.iterate(MT, UT, damping, tol)
                    counts["sweeps"] += 1
                    if dead or converged:
                        break
                if dead:
                    break
                BT = cp.beliefs(MT, UT)
                if (BT.max(axis=0) == _NEG_INF).any():
                    break  # dead end: the fixed agents admit no completion
                joint, tied = _decode(BT, rng, tol)
                value = cp.value(joint)
                if value > _NEG_INF:
                    keep(joint, value)
                    if not ((_add(tied, axis=0) > 1) & ~fixed).any():
                        break

        if best_joint is None:
            counts["fallback"] += 1
            if fallback == "auto":
                fallback = "exact" if _exact_cost(problem) <= _AUTO_EXACT_BUDGET else "search"
            if fallback == "exact":
                best_joint, _ = solve_exact(problem, rng=rng, tol=tol, max_table_size=2**62)
            else:
                best_joint = cp.search(BT_main, np.isfinite(BT_main.T), rng, tol)
            if best_joint is None:
                return None, _NEG_INF
        if polish > 0:
            best_joint = cp.polish(best_joint, tol, polish, counts)
    return best_joint, joint_value(problem, best_joint)


def _exact_cost(problem: CoordinationProblem) -> int:
    doms = _domains(problem)
    if doms is None:
        return 0
    sizes = [len(d) for d in doms]
    scopes = [(i,) for i in range(problem.n_agents)] + list(problem.edges) + list(problem.pair_constraints)
    scopes += [s for s in problem.group_constraints if len(s) >= 2]
    return _greedy_order(problem.n_agents, scopes, sizes, "minfill")[1]
