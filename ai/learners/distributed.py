"""The distributed learners: DistCGRL (`distcgrl`) and distributed relational TD (`distrel`).

No learner component lives in one place.  Each agent (a live unit of the team) keeps its own
weights, sees its local features, receives its own local reward (the game's ``unit_rewards``) and talks only to its
current neighbours: the agents within the communication radius (`LearnerConfig.comm_radius`, by
default 12 cells in the RTS and 5 in soccer).  The communication graph is recomputed every tick
from the agents' positions; it may split into groups that cannot reach each other, and dead
agents leave it.  Everything that passes between two agents goes through the `Network`, which
delivers only along the tick's live links and counts the messages.

Bottom level (joint action).  Agent i's local value is its unary term plus its half of every
incident coordination edge, ``Q_i(s, a) = w_u^i . phi_u(i, a_i) + sum_(j in N_i) w_p^i . phi_ij(a_i, a_j)``,
where N_i are its coordination-graph neighbours (the domain's edges) that it can talk to; the
edge payoff ``q_ij = w_p^i . phi_ij + w_p^j . phi_ij`` is the sum of the two agents' halves, so
``sum_i Q_i`` is the team's coordination-graph value.  Each tick the linked agents exchange their
halves, then every group maximises its value by max-plus (`selection.solve_maxplus`, with its
decimation and feasibility guarantee) over its own agents and links only, under the coordination
constraints its agents switched on, and the agents announce their actions to their neighbours.
With probability epsilon a group explores instead: a joint action drawn uniformly from those
that satisfy its constraints.  (The groups' max-plus runs through the compiled batch kernel,
`batched_selection.solve_batch`, every group of one size in one call, their problems built
together: the same joint actions, generator draws and sweep counts as `solve_maxplus` group by
group; so do the exploration draws and the top level's max-plus; `batch_kernels`.  A tick runs
in phases, `act` for one learner, `ai.learners.batched_distributed` each phase for all lanes.)
Learning is Kok and Vlassis's agent-based SARSA(0): agent i
updates only its own weights, with its own reward, ``delta_i = r_i + gamma Q_i(s', a') - Q_i(s, a)``,
by the normalised step of the centralized learners; an agent that dies takes a terminal update.
(A choice: agent i's "half" of an edge is its own contribution ``w_p^i . phi_ij``, exactly half
of ``q_ij`` when the two agents' weights agree, rather than ``q_ij / 2`` itself, so that Q_i and
its TD error depend on agent i's weights alone.)  An agent's features are those of its own
action and of its incident edges, computed from the observation it sees (both games are fully
observable); in soccer the game gives every player the team's reward as its local reward.

Top level (`distributed_base="cgrl"`, the default).  Each agent switches the coordination
constraint types on or off for itself, every `top_period` ticks, from local top-level features
(the domain's top features, the share of teammates it can talk to, and which constraints concern
it now).  A unary constraint applies when its agent switched it on; a pair constraint when both
agents did and they are linked.  So the pair switches are coordinated: agent i's local value
``Q_T^i = w_0^i . psi_i + sum_(c unary) b_ic w_c^i . psi_i + sum_(c pair) b_ic agree_ic w_c^i . psi_i``
(``agree_ic``: the share of its neighbours that switched c on) sums over the group to pair
payoffs on the links, and the group chooses its pair switches by max-plus among neighbours too
(exact ties go to "on": untrained constraints start as guidance).  As in CGRL, ``b_ic`` enters
``Q_T^i`` centred, ``b_ic - pi_ic`` with pi_ic the probability that the agent's policy turns it
on, so that the state's value stays in ``w_0^i`` and a switch that is nearly always on does not
absorb it; and each agent explores by flipping one of its switches, chosen at random, with
probability `epsilon_top`.  The switches learn by SMDP SARSA per agent from the agent's
discounted local reward.
With ``distributed_base="cg"`` there is no top level and no constraint: the single-level
coordinated learner, distributed.

Messages (counted in `Network.by_kind`): per coordination edge and tick, the two halves
(``half``) and the two actions (``action``); per edge of a group's problem, two per max-plus
sweep (``maxplus``: `solve_maxplus` reports its sweeps, decimation's included, its
best-response passes and a fallback, each counted as one round along the group's links) or one
round for an exploration draw (``explore``); at a top-level choice, per link, the halves of the
switch payoffs (``top_half``), the max-plus rounds (``top_maxplus``) and the switches
(``switches``); for `distrel`'s sharing, the weight vectors (``weights``).

`distcgrl` is propositional: agent i keeps a separate pair weight vector for every teammate it
may meet.  `distrel` is relational: *internal generalisation* (agent i has one pair weight vector,
shared over its interactions with all its neighbours) and *external generalisation* (while
training, every `share_every` ticks each agent replaces every weight by the mean of its own and
its current neighbours', received over the live links).
"""

from __future__ import annotations

from collections import Counter, deque
from dataclasses import dataclass, field
from functools import cached_property, partial
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from ai.learners import batched_selection, selection
from ai.learners.config import DISTRIBUTED, LearnerConfig
from ai.learners.domain import ConstraintInstance, Decision, game_actions
from ai.learners.linear import LinearLearner, narrows, problem_from
from ai.team import MatchInfo
from arena.games.base import ConfigError

SWITCH_ON_TIE = 1e-6
"""A top-level preference per switched-on constraint, far above the solver's tie tolerance, so
that switches whose values are exactly equal (untrained) come out on."""


# -- the communication graph ---------------------------------------------------------------------
@dataclass(frozen=True)
class CommunicationGraph:
    """Who can talk to whom in one tick: links between live agents within the radius."""

    links: np.ndarray
    """(L, 2) agent pairs (i < j), sorted."""
    neighbours: tuple[tuple[int, ...], ...]
    """Each agent's linked agents (a dead agent has none)."""
    groups: tuple[tuple[int, ...], ...]
    """The connected components of the live agents, each sorted, in order of their first agent."""
    alive: np.ndarray

    @cached_property
    def adjacency(self) -> np.ndarray:
        """(N, N) whether two agents are linked (symmetric, False on the diagonal)."""
        n = len(self.alive)
        linked = np.zeros((n, n), dtype=bool)
        linked[self.links[:, 0], self.links[:, 1]] = True
        linked[self.links[:, 1], self.links[:, 0]] = True
        return linked

    def linked(self, i: int, j: int) -> bool:
        return j in self.neighbours[i]


def communication_graph(positions: np.ndarray, alive: np.ndarray, radius: float) -> CommunicationGraph:
    """The links (Euclidean distance at most `radius`) and groups of the live agents."""
    alive = np.asarray(alive, dtype=bool)
    positions = np.asarray(positions, dtype=np.float64)
    n = len(alive)
    if positions.shape != (n, 2):
        raise ValueError(f"positions: shape {positions.shape}, expected ({n}, 2)")
    return communication_graphs(positions[None], alive[None], radius)[0]


def communication_graphs(positions: np.ndarray, alive: np.ndarray, radius: float) -> list[CommunicationGraph]:
    """`communication_graph` of several lanes at once, (L, N, 2) positions and (L, N) alive: the
    distances of all lanes in one pass of numpy, then each lane's neighbours and groups."""
    alive = np.asarray(alive, dtype=bool)
    positions = np.asarray(positions, dtype=np.float64)
    lanes, n = alive.shape
    if positions.shape != (lanes, n, 2):
        raise ValueError(f"positions: shape {positions.shape}, expected ({lanes}, {n}, 2)")
    offset = positions[:, :, None, :] - positions[:, None, :, :]
    near = np.hypot(offset[..., 0], offset[..., 1]) <= radius
    near &= alive[:, :, None] & alive[:, None, :]
    lane, a, b = np.nonzero(np.triu(near, k=1))  # per lane, (i, j) in order: the links sorted
    links = np.stack([a, b], axis=1).astype(np.int64)
    starts = np.searchsorted(lane, np.arange(lanes + 1)).tolist()
    return [_graph(links[starts[k]:starts[k + 1]], alive[k]) for k in range(lanes)]


def _graph(links: np.ndarray, alive: np.ndarray) -> CommunicationGraph:
    """The graph of one lane's sorted `links` among its live agents: neighbours and groups."""
    n = len(alive)
    neighbours: list[list[int]] = [[] for _ in range(n)]
    for i, j in links.tolist():
        neighbours[i].append(j)
        neighbours[j].append(i)
    groups, seen = [], set()
    for start in np.flatnonzero(alive).tolist():
        if start in seen:
            continue
        seen.add(start)
        group, queue = [], deque([start])
        while queue:
            k = queue.popleft()
            group.append(k)
            for m in neighbours[k]:
                if m not in seen:
                    seen.add(m)
                    queue.append(m)
        groups.append(tuple(sorted(group)))
    return CommunicationGraph(links, tuple(tuple(sorted(x)) for x in neighbours), tuple(groups), alive)


class Network:
    """The one channel between agents: messages along the live links of the current tick.

    `exchange` sends one message each way along every given pair, `rounds` times, and refuses a
    pair that is not linked this tick.  `total` and `by_kind` count the messages; set `log` to a
    list to record every exchange as ``(tick, kind, sender, receiver, messages)``.
    """

    def __init__(self) -> None:
        self.total = 0
        self.by_kind: Counter[str] = Counter()
        self.log: list[tuple[int, str, int, int, int]] | None = None
        self.tick = 0
        self._linked = np.zeros((0, 0), dtype=bool)

    def begin(self, graph: CommunicationGraph, tick: int) -> None:
        self._linked, self.tick = graph.adjacency, tick

    def exchange(self, kind: str, pairs: Iterable[tuple[int, int]] | np.ndarray, rounds: int = 1) -> None:
        if rounds <= 0:
            return
        ends = np.asarray(pairs if isinstance(pairs, np.ndarray) else list(pairs), dtype=np.int64).reshape(-1, 2)
        if not len(ends):
            return
        # One look-up for all pairs (an agent outside the tick's graph is linked to no one).
        if ends.min() >= 0 and ends.max() < len(self._linked):
            linked = self._linked[ends[:, 0], ends[:, 1]]
        else:
            inside = (ends >= 0).all(axis=1) & (ends < len(self._linked)).all(axis=1)
            linked = inside.copy()
            linked[inside] = self._linked[ends[inside, 0], ends[inside, 1]]
        if not linked.all():
            i, j = ends[int(np.argmin(linked))].tolist()
            raise RuntimeError(f"tick {self.tick}: agents {i} and {j} are not linked, {kind} cannot pass")
        count = 2 * len(ends) * rounds
        self.total += count
        self.by_kind[kind] += count
        if self.log is not None:
            for i, j in ends.tolist():
                self.log += [(self.tick, kind, i, j, rounds), (self.tick, kind, j, i, rounds)]


# -- the learners --------------------------------------------------------------------------------
@dataclass
class GroupChoice:
    """One group of the tick's communication graph as `DistributedLearner.choose_joint` solves it."""

    members: list[int]
    edges: np.ndarray
    """Its reachable coordination edges (E, 2), in the team's agent indices."""
    payoff: np.ndarray
    """Their pair payoffs (E, A, A)."""
    instances: list[ConstraintInstance]
    """The constraint instances in force among its agents."""
    explore: bool = False
    """Whether it explores this tick (its leader's draw)."""
    solved: tuple[np.ndarray | None, np.ndarray, int] | None = None
    """Its max-plus (or, exploring, its draw) under all its instances made ahead
    (`DistributedLearner.solve_groups`): the joint action (None: infeasible), the pairs that passed
    messages and the rounds they passed."""

    @property
    def alone(self) -> bool:
        """Nothing couples its agents: no edge, no pair constraint."""
        return not len(self.edges) and all(c.kind == "unary" for c in self.instances)

    def local(self, instances: list[ConstraintInstance]) -> tuple[np.ndarray, list[ConstraintInstance]]:
        """Its edges and `instances` in its own agent indices (0 .. len(members) - 1)."""
        if self.members[-1] == len(self.members) - 1:  # (sorted, distinct) agents 0 .. n - 1: their own indices
            return self.edges.astype(np.int64).reshape(-1, 2), list(instances)
        index = {agent: k for k, agent in enumerate(self.members)}
        edges = np.searchsorted(self.members, self.edges).astype(np.int64)  # the members are sorted
        remapped = [ConstraintInstance(c.cc, c.kind, tuple(index[int(a)] for a in c.agents), c.allowed)
                    for c in instances]
        return edges.reshape(-1, 2), remapped


@dataclass
class GroupsPlan:
    """A tick's groups up to their max-plus (`DistributedLearner.plan_groups`)."""

    mask: np.ndarray
    q_unary: np.ndarray
    """(N, A) every agent's unary payoffs."""
    reach: np.ndarray
    """The coordination edges (indices into the decision's) whose agents can talk."""
    groups: list[GroupChoice]


@dataclass
class SwitchPlan:
    """A top-level choice of switches up to its groups' max-plus (`DistributedLearner._plan_switches`)."""

    graph: CommunicationGraph
    psi: np.ndarray
    """(N, K) every agent's local top-level features."""
    switches: np.ndarray
    """(N, C) the unary switches chosen (the pair switches on until their groups' choice)."""
    pair_cc: np.ndarray
    bits: np.ndarray
    """(P, C_pair) every pattern of the pair switches."""
    groups: list[list[int]]
    """The groups of two agents or more (with pair constraint types to switch)."""
    group_links: list[list[tuple[int, int]]]
    tables: list[np.ndarray]
    """Per group, (links, P, P) the switch payoffs of its links."""
    unary: np.ndarray
    """(P,) every agent's preference for a pattern (`SWITCH_ON_TIE` per switch on)."""
    solved: list[tuple[np.ndarray, int]] = field(default_factory=list)
    """Per group, its agents' patterns and the max-plus rounds they took (`DistributedLearner.solve_switches`)."""


@dataclass
class TickChoice:
    """One learner's tick between the phases of its choice (`DistributedLearner.begin_tick`)."""

    decision: Decision
    graph: CommunicationGraph
    tick: int
    epsilon: float
    switch_plan: SwitchPlan | None = None
    """The top level's new choice of switches, when one is due this tick."""
    previous_top: dict[str, Any] | None = None
    """The top-level choice the new one replaces (its SMDP update is this tick's)."""
    new_top: dict[str, Any] | None = None
    joint: np.ndarray | None = None
    reach: np.ndarray | None = None


@dataclass
class TickUpdates:
    """A tick's learning, its TD errors taken (`DistributedLearner.tick_updates`), to apply."""

    graph: CommunicationGraph
    tick: int
    top: tuple[dict[str, Any], np.ndarray] | None = None
    """The previous top-level choice and every agent's SMDP TD error of it."""
    bottom: tuple[dict[str, Any], np.ndarray] | None = None
    """The previous step and every agent's SARSA TD error of it."""


class DistributedLearner(LinearLearner):
    """`distcgrl` (per-agent propositional weights) or `distrel` (relational, weights shared with
    the neighbours); see the module docs."""

    batch_kernels = True
    """Whether the groups' max-plus (bottom and top level) and exploration draws run through the
    compiled batch kernels of `batched_selection` (`solve_groups`, `_solve_tier`,
    `solve_switches`); False: `selection.solve_maxplus` and `selection.sample_feasible` group
    by group, the reference they equal (tests/ai/test_batched_distributed.py)."""

    def __init__(self, kind: str = "distcgrl", config: LearnerConfig | None = None, seed: int = 0):
        if kind not in DISTRIBUTED:
            raise ValueError(f"unknown distributed learner {kind!r} (known: {', '.join(DISTRIBUTED)})")
        super().__init__(kind, config, seed)
        if self.config.trace_lambda:
            raise ConfigError("trace_lambda", f"is for the centralized learners; {kind} learns one-step SARSA from local rewards")
        if self.config.dead_feature:
            raise ConfigError("dead_feature", f"is for the centralized learners; {kind} keeps per-agent values")
        self.network = Network()
        self.decisions = 0

    @property
    def relational(self) -> bool:
        return self.kind == "distrel"

    @property
    def two_level(self) -> bool:
        return self.config.distributed_base == "cgrl"

    # -- set-up ----------------------------------------------------------------------------------
    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        n = len(info.units)
        for key, fresh in self._fresh_weights(n).items():
            if key not in self.weights or self.weights[key].shape != fresh.shape:
                raise ValueError(f"these {self.kind} weights do not fit this domain: {key!r} has shape "
                                 f"{self.weights[key].shape if key in self.weights else None}, expected {fresh.shape} "
                                 f"(were the game's features changed since they were learned?)")
        self.radius = self.config.radius_for(info.game)
        self._agent_rngs = [np.random.default_rng([seed, k]) for k in range(n)]
        self._rewards = np.zeros(n)

    def top_feature_names(self) -> tuple[str, ...]:
        """An agent's local top-level features."""
        d = self.domain
        return tuple(d.top_names) + ("neighbour_share",) + tuple(f"has_{c}" for c in d.constraint_names)

    def _fresh_weights(self, n: int) -> dict[str, np.ndarray]:
        d = self.domain
        ku, kp = len(d.unary_names), len(d.pair_names)
        weights = {"unary": np.zeros((n, ku)), "pair": np.zeros((n, kp) if self.relational else (n, n, kp))}
        if self.two_level:
            weights["top"] = np.zeros((n, len(d.constraint_names) + 1, len(self.top_feature_names())))
            weights["top"][:, 1:, d.top_names.index("bias")] = self.config.switch_prior
        return weights

    def allowed_constraints(self) -> list[int]:
        return list(range(len(self.domain.constraint_names))) if self.two_level else []

    def weight_count(self) -> int:
        """The learned weights (a propositional agent has no pair weights for itself)."""
        if not self.weights:
            return 0
        unused = 0 if self.relational else self.weights["pair"].shape[0] * self.weights["pair"].shape[2]
        return int(sum(w.size for w in self.weights.values())) - unused

    # -- choosing --------------------------------------------------------------------------------
    def act(self, observation: dict[str, Any]) -> np.ndarray:
        decision = self.domain.decide(observation)
        choice = self.begin_tick(decision, int(observation.get("tick", self.decisions)))
        if choice.switch_plan is not None:
            self.solve_switches([(self, choice.switch_plan)])
        switches = self.settle_top(choice)
        choice.joint, _, choice.reach = self.choose_joint(decision, choice.graph, switches, choice.epsilon)
        self.apply_updates(self.tick_updates(choice))
        return game_actions(decision, choice.joint)

    # The phases of a tick (`act` runs them for one learner; `BatchedDistributedTrainer` runs each
    # for all its lanes before the next, so that the kernels solve every lane's groups together):
    # `begin_tick`, `solve_switches`, `settle_top`, `plan_groups`, `solve_groups`, `finish_groups`,
    # `tick_updates` (the TD errors from the weights as they stand) and `apply_updates`.
    def begin_tick(self, decision: Decision, tick: int, graph: CommunicationGraph | None = None) -> TickChoice:
        """A tick's choice begins: the communication graph (unless given: `communication_graphs`
        of several lanes), and the top level's switch problems if a new choice of switches is due
        (from the top weights as they stand)."""
        if graph is None:
            graph = communication_graph(decision.positions, self.alive_of(decision), self.radius)
        self.network.begin(graph, tick)
        epsilon = self.config.epsilon_at(self.episode) if self.training else 0.0
        choice = TickChoice(decision, graph, tick, epsilon)
        if self.two_level and (self._top is None or self._top["age"] >= self.config.top_period):
            psi = self._local_top(decision, graph)
            choice.switch_plan = self._plan_switches(graph, psi)
        return choice

    @staticmethod
    def alive_of(decision: Decision) -> np.ndarray:
        """Which of a decision's agents are alive (all, when it does not say)."""
        return np.ones(len(decision.units), dtype=bool) if decision.alive is None else np.asarray(decision.alive, bool)

    def settle_top(self, choice: TickChoice) -> np.ndarray | None:
        """Every agent's switches this tick (None without a top level): a new choice from the solved
        switch problems (its exploration flips drawn; its SMDP update left to `tick_updates`), or
        the current one kept another tick."""
        if not self.two_level:
            return None
        plan = choice.switch_plan
        if plan is not None:
            switches, centred, agree = self._settle_switches(plan)
            choice.new_top = {"psi": plan.psi, "centred": centred, "agree": agree, "alive": choice.graph.alive}
            choice.previous_top = self._top
            self._top = {"psi": plan.psi, "switches": switches, "centred": centred, "agree": agree,
                         "alive": choice.graph.alive.copy(), "age": 0, "reward": np.zeros(len(plan.psi)),
                         "discount": 1.0}
        assert self._top is not None
        self._top["age"] += 1
        top_switches: np.ndarray = self._top["switches"]
        return top_switches

    def tick_updates(self, choice: TickChoice) -> TickUpdates:
        """The tick's learning, its TD errors from the weights as they stand now (its updates are
        made by `apply_updates`): the top level's SMDP error of the choice a new one replaces, and
        the SARSA error of the previous step, whose place this tick's step takes."""
        updates = TickUpdates(choice.graph, choice.tick)
        if not self.training:
            return updates
        assert choice.joint is not None and choice.reach is not None
        if choice.new_top is not None and choice.previous_top is not None:
            updates.top = (choice.previous_top, self._top_delta(choice.previous_top, choice.new_top))
        step = self._step_record(choice.decision, choice.graph, choice.joint, choice.reach)
        updates.bottom = self._bottom_delta(step, terminal=False)
        return updates

    def apply_updates(self, updates: TickUpdates, bottom_scale: float = 1.0, top_scale: float = 1.0) -> None:
        """A tick's updates (`tick_updates`), each step times its scale (below 1 when several lanes
        update from the same weights: `ai.learners.batched.combined_step_cap`): the top level's,
        the bottom level's, then `distrel`'s sharing every `share_every` ticks."""
        if updates.top is not None:
            previous, delta = updates.top
            self._update_top(previous, delta * top_scale)
        if updates.bottom is not None:
            previous, delta = updates.bottom
            self._update_bottom_agents(previous, delta * bottom_scale)
        if self.training and self.relational and updates.tick % self.config.share_every == 0:
            self._share(updates.graph)
        self.decisions += 1
        self.messages = self.network.total

    def choose_joint(self, decision: Decision, graph: CommunicationGraph, switches: np.ndarray | None,
                     epsilon: float) -> tuple[np.ndarray, list[ConstraintInstance], np.ndarray]:
        """The joint action, the constraint instances it was chosen under, and the coordination
        edges (indices into ``decision.edges``) whose agents could talk.  Each group of the
        communication graph chooses by itself, from its agents' weights only."""
        plan = self.plan_groups(decision, graph, switches, epsilon)
        if self.batch_kernels:
            self.solve_groups([(self, group, plan.mask, plan.q_unary) for group in plan.groups],
                              self.config.maxplus_iterations)
        joint, applied = self.finish_groups(plan)
        return joint, applied, plan.reach

    def plan_groups(self, decision: Decision, graph: CommunicationGraph, switches: np.ndarray | None,
                    epsilon: float) -> GroupsPlan:
        """The groups' problems (payoffs from the bottom weights as they stand, their halves
        exchanged), the constraint instances in force and each group's exploration draw."""
        self.network.begin(graph, self.network.tick)
        w = self.weights
        mask = np.asarray(decision.mask, dtype=bool)
        q_unary = np.einsum("nak,nk->na", decision.unary, w["unary"])
        edges = np.asarray(decision.edges, dtype=np.int64).reshape(-1, 2)
        reach = np.flatnonzero(graph.adjacency[edges[:, 0], edges[:, 1]]).astype(np.int64)
        payoff = np.zeros((0,) + mask.shape[1:] * 2)
        if len(reach):
            i, j = edges[reach, 0], edges[reach, 1]
            own, other = (w["pair"][i], w["pair"][j]) if self.relational else (w["pair"][i, j], w["pair"][j, i])
            table = decision.pair[reach]
            payoff = np.einsum("eabk,ek->eab", table, own) + np.einsum("eabk,ek->eab", table, other)
            self.network.exchange("half", edges[reach])
        active = self._instances_on(decision.constraints, switches, graph)
        group_of = np.full(len(mask), -1, dtype=np.int64)  # (the dead are in no group)
        for g, members in enumerate(graph.groups):
            group_of[list(members)] = g
        reach_group = group_of[edges[reach, 0]]
        instances: list[list[ConstraintInstance]] = [[] for _ in graph.groups]
        for c, g in zip(active, group_of[[int(c.agents[0]) for c in active]].tolist()):
            if g >= 0:  # (an instance in force has live agents, so always)
                instances[g].append(c)
        groups = []
        with_edges = np.bincount(reach_group, minlength=len(graph.groups)).tolist()
        for g, members in enumerate(graph.groups):
            if not with_edges[g]:  # (a lone agent, say): empty views, no look-up
                groups.append(GroupChoice(list(members), edges[:0], payoff[:0], instances[g]))
                continue
            mine = np.flatnonzero(reach_group == g)
            groups.append(GroupChoice(list(members), edges[reach[mine]], payoff[mine], instances[g]))
        for group in groups:  # each group's leader draws first, as in `_solve_group`
            group.explore = bool(epsilon) and self._agent_rngs[group.members[0]].random() < epsilon
        return GroupsPlan(mask, q_unary, reach, groups)

    def finish_groups(self, plan: GroupsPlan) -> tuple[np.ndarray, list[ConstraintInstance]]:
        """The joint action of a planned tick (its groups solved ahead by `solve_groups`, or here)
        and the instances it was chosen under; the groups announce their actions."""
        mask, q_unary = plan.mask, plan.q_unary
        joint = np.array([int(np.argmax(row)) for row in mask], dtype=np.int64)  # the dead: their only action
        applied: list[ConstraintInstance] = []
        for group in plan.groups:
            chosen, used = self._solve_group(group, mask, q_unary)
            joint[group.members] = chosen
            applied += used
            if len(group.edges):
                self.network.exchange("action", group.edges)
        return joint, applied

    @staticmethod
    def _instances_on(instances: list[ConstraintInstance], switches: np.ndarray | None,
                      graph: CommunicationGraph) -> list[ConstraintInstance]:
        """The instances in force: every agent of one alive and switched it on, and they are all linked."""
        if switches is None:
            return []
        on = (switches & graph.alive[:, None]).tolist()  # plain lists: looked up once per instance and agent
        linked = graph.adjacency.tolist()
        active = []
        for c in instances:
            agents = [int(a) for a in c.agents]
            if all(on[a][c.cc] for a in agents) and all(linked[a][b] for k, a in enumerate(agents)
                                                        for b in agents[k + 1:]):
                active.append(c)
        return active

    @staticmethod
    def solve_groups(choices: list[tuple[DistributedLearner, GroupChoice, np.ndarray, np.ndarray]],
                     iterations: int) -> None:
        """Solve ahead, in one compiled call per group size, the max-plus under all its instances of
        every (learner, group, mask, q_unary) whose group is not alone and whose problem the kernel
        takes (no group constraint; its edges sorted, none repeated, as
        `batched_selection.lane_problem` requires), or draw its exploration from that problem
        (`batched_selection.sample_lane`) when it explores: each draws from its leader's generator
        exactly as `solve_maxplus` (or `sample_feasible`) would, so `_solve_group` then goes on as
        if it had solved it itself (`GroupChoice.solved`).  Groups of several learners (of one
        config, `iterations` their max-plus sweeps) may come together; their problems are built
        together (`_group_batch`)."""
        by_size: dict[tuple[int, int], list[tuple[DistributedLearner, GroupChoice, np.ndarray, np.ndarray]]] = {}
        for learner, group, mask, q_unary in choices:
            if not group.alone:
                by_size.setdefault((len(group.members), learner.domain.min_choices), []).append(
                    (learner, group, mask, q_unary))
        for (_, min_choices), jobs in by_size.items():
            built = _group_batch(jobs, min_choices)
            if built is None:
                continue
            batch, solvable = built
            starts = batch.edge_start.tolist()
            rngs = [learner._agent_rngs[group.members[0]] for learner, group, _, _ in solvable]
            maxplus = [r for r, (_, group, _, _) in enumerate(solvable) if not group.explore]
            stats = np.zeros((len(maxplus), len(batched_selection.STATS)), dtype=np.int64)
            found = batched_selection.solve_batch(batch, [rngs[r] for r in maxplus],
                                                  partial(_group_problem, [solvable[r] for r in maxplus], min_choices),
                                                  iterations, rows=maxplus, stats=stats)
            solved = dict(zip(maxplus, zip(found, stats.sum(axis=1).tolist())))
            for r, (_, group, _, _) in enumerate(solvable):
                # exploring: one round (counts in, samples out)
                joint, rounds = (batched_selection.sample_lane(batch, r, rngs[r]), 1) if group.explore else solved[r]
                members = np.asarray(group.members, dtype=np.int64)
                pairs = np.stack([members[batch.pi[starts[r]:starts[r + 1]]], members[batch.pj[starts[r]:starts[r + 1]]]],
                                 axis=1)
                group.solved = (joint, pairs, int(rounds))

    def _solve_group(self, group: GroupChoice, mask: np.ndarray, q_unary: np.ndarray
                     ) -> tuple[np.ndarray, list[ConstraintInstance]]:
        """One group's joint action: max-plus over its links (or its agents alone when nothing
        couples them), or an exploration draw when it explores; constraints that cannot hold
        together fall back to the unary ones alone, then to none, as in the centralized learners."""
        members, instances, explore = group.members, group.instances, group.explore
        if group.alone:
            return self._alone(members, mask, q_unary, instances, explore), instances
        tiers = (instances, [c for c in instances if c.kind == "unary"], [])
        for k, applied in enumerate(tiers):
            if k and len(applied) == len(tiers[k - 1]):
                continue
            if k == 0 and group.solved is not None:
                (joint, pairs, rounds), kind = group.solved, "explore" if explore else "maxplus"
            else:
                joint, pairs, kind, rounds = self._solve_tier(group, applied, mask, q_unary)
            # max-plus: a round per sweep, polishing pass and fallback; exploring: one (counts in, samples out)
            self.network.exchange(kind, pairs, rounds)
            if joint is not None:
                return np.asarray(joint, dtype=np.int64), applied
        return np.array([int(np.argmax(mask[a])) for a in members], dtype=np.int64), []

    def _solve_tier(self, group: GroupChoice, applied: list[ConstraintInstance], mask: np.ndarray,
                    q_unary: np.ndarray) -> tuple[np.ndarray | None, Any, str, int]:
        """A group's joint action under the instances `applied` (None: they cannot hold together),
        the pairs that passed messages, their kind (``explore`` or ``maxplus``) and their rounds;
        through the batch kernels (`batch_kernels`) when they take the problem."""
        members, leader = group.members, self._agent_rngs[group.members[0]]
        local_edges, remapped = group.local(applied)
        fast = None
        if self.batch_kernels:
            fast = batched_selection.lane_problem(mask[members], q_unary[members], local_edges, group.payoff,
                                                  remapped, self.domain.min_choices, leader)
        if fast is not None:
            pairs = np.asarray(members, dtype=np.int64)[np.stack([fast.pi, fast.pj], axis=1)]
            if group.explore:
                one = batched_selection.ProblemBatch(fast.U0[None], np.isfinite(fast.U0)[None],
                                                     np.array([0, len(fast.pi)], dtype=np.int64), fast.pi, fast.pj,
                                                     fast.F, fast.constrained)
                return batched_selection.sample_lane(one, 0, leader), pairs, "explore", 1
            counts = np.zeros((1, len(batched_selection.STATS)), dtype=np.int64)
            joint = batched_selection.solve_lanes([fast], self.config.maxplus_iterations, stats=counts)[0]
            return joint, pairs, "maxplus", int(counts.sum())
        problem = problem_from(mask[members], q_unary[members], local_edges, group.payoff, remapped,
                               self.domain.min_choices)
        pairs = [(members[i], members[j]) for i, j in set(problem.edges) | set(problem.pair_constraints)]
        if group.explore:
            return selection.sample_feasible(problem, leader), pairs, "explore", 1
        stats = dict.fromkeys(batched_selection.STATS, 0)
        joint, _ = selection.solve_maxplus(problem, leader, iterations=self.config.maxplus_iterations, stats=stats)
        return joint, pairs, "maxplus", sum(stats.values())

    def _alone(self, members: list[int], mask: np.ndarray, q_unary: np.ndarray,
               instances: list[ConstraintInstance], explore: bool) -> np.ndarray:
        """Agents with nothing to coordinate: each its best (or a random) action under its own
        unary constraints, applied in constraint order while they leave it enough actions (`narrows`)."""
        chosen = np.empty(len(members), dtype=np.int64)
        for k, agent in enumerate(members):
            allowed = mask[agent].copy()
            for c in sorted((c for c in instances if int(c.agents[0]) == agent), key=lambda c: c.cc):
                narrowed = narrows(allowed, c.allowed, self.domain.min_choices)
                if narrowed is not None:
                    allowed = narrowed
            rng = self._agent_rngs[agent]
            legal = np.flatnonzero(allowed)
            if explore:
                chosen[k] = rng.choice(legal)
            else:
                values = q_unary[agent, legal]
                best = legal[values >= values.max() - 1e-9]
                chosen[k] = best[0] if len(best) == 1 else rng.choice(best)
        return chosen

    # -- the top level ---------------------------------------------------------------------------
    def _local_top(self, decision: Decision, graph: CommunicationGraph) -> np.ndarray:
        n, kt = len(decision.units), len(decision.top)
        psi = np.zeros((n, len(self.top_feature_names())))
        psi[:, :kt] = decision.top
        psi[:, kt] = [len(x) / max(1, n - 1) for x in graph.neighbours]
        for c in decision.constraints:
            psi[list(c.agents), kt + 1 + c.cc] = 1.0
        psi[~graph.alive] = 0.0
        return psi

    def _plan_switches(self, graph: CommunicationGraph, psi: np.ndarray) -> SwitchPlan:
        """A choice of switches up to its groups' max-plus: the unary switches (each agent alone,
        from the top weights as they stand) and every group's switch problem."""
        kinds = np.array(self.domain.constraint_kinds)
        pair_cc = np.flatnonzero(kinds == "pair")
        values = np.einsum("nck,nk->nc", self.weights["top"][:, 1:], psi)     # (N, C)
        switches = values >= 0
        switches[:, pair_cc] = True                                          # alone: irrelevant, on
        bits = (np.arange(2 ** len(pair_cc))[:, None] >> np.arange(len(pair_cc))) & 1
        half = values[:, pair_cc] / np.maximum(1, [len(x) for x in graph.neighbours])[:, None]
        groups = [list(members) for members in graph.groups if len(members) >= 2 and len(pair_cc)]
        group_links = [[(i, j) for i, j in graph.links.tolist() if i in members] for members in groups]
        tables = [np.stack([(bits * (half[i] + half[j])) @ bits.T for i, j in links]) for links in group_links]
        return SwitchPlan(graph, psi, switches, pair_cc, bits, groups, group_links, tables,
                          SWITCH_ON_TIE * bits.sum(axis=1))

    def _settle_switches(self, plan: SwitchPlan) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Every agent's switches (N, C) from a solved plan, their centred indicators (on or off minus
        the probability that the agent's policy turns them on) and, for pair switches, the share of
        the agent's neighbours that switched them on; the groups' messages are counted and the
        exploration flips drawn here."""
        graph, switches, pair_cc, bits = plan.graph, plan.switches, plan.pair_cc, plan.bits
        kinds = self.domain.constraint_kinds
        for members, links, (chosen, rounds) in zip(plan.groups, plan.group_links, plan.solved):
            self.network.exchange("top_half", links)
            self.network.exchange("top_maxplus", links, rounds)
            for k, agent in enumerate(members):
                switches[agent, pair_cc] = bits[chosen[k]].astype(bool)
        greedy = switches.copy()
        flip = self.config.epsilon_top / len(kinds) if self.training else 0.0
        if self.training:
            # One switch at a time, as in CGRL: flipping each independently would disturb most
            # choices and train the bottom level under random guidance.
            for agent in np.flatnonzero(graph.alive).tolist():
                rng = self._agent_rngs[agent]
                if rng.random() < self.config.epsilon_top:
                    flipped = int(rng.integers(len(kinds)))
                    switches[agent, flipped] = not switches[agent, flipped]
        switches[~graph.alive] = False
        centred = (switches - np.where(greedy, 1.0 - flip, flip)) * graph.alive[:, None]
        self.network.exchange("switches", graph.links)
        agree = np.zeros(switches.shape)
        for agent, near in enumerate(graph.neighbours):
            if near:
                agree[agent, pair_cc] = switches[list(near)][:, pair_cc].mean(axis=0)
        return switches, centred, agree

    @staticmethod
    def solve_switches(plans: list[tuple[DistributedLearner, SwitchPlan]]) -> None:
        """Each plan's groups' pair switches by max-plus over their links (the same unary payoff for
        every agent, a table per link), drawing from the group leader's generator: the joint of
        switch patterns and the rounds of messages it took (`solve_maxplus`'s sweeps, polishing
        passes and fallback), into ``plan.solved``.  Every group of one size (of all the plans:
        several learners' may come together) in one call of the compiled batch kernel
        (`batch_kernels`), each exactly as `solve_maxplus` alone."""
        by_size: dict[tuple[int, int], list[tuple[SwitchPlan, int, batched_selection.LaneProblem]]] = {}
        for learner, plan in plans:
            plan.solved = [(np.zeros(0, dtype=np.int64), 0)] * len(plan.groups)
            iterations = learner.config.maxplus_iterations
            for g, (members, links, table) in enumerate(zip(plan.groups, plan.group_links, plan.tables)):
                leader = learner._agent_rngs[members[0]]
                if not learner.batch_kernels:
                    stats = dict.fromkeys(batched_selection.STATS, 0)
                    chosen, _ = selection.solve_maxplus(learner._switch_problem(members, links, table, plan.unary),
                                                        leader, iterations=iterations, stats=stats)
                    assert chosen is not None  # no constraint: max-plus always finds a joint action
                    plan.solved[g] = (chosen, sum(stats.values()))
                    continue
                local = {agent: k for k, agent in enumerate(members)}
                pairs = np.array([[local[i], local[j]] for i, j in links], dtype=np.int64)
                by_size.setdefault((len(members), iterations), []).append((plan, g, batched_selection.LaneProblem(
                    np.tile(plan.unary, (len(members), 1)), pairs[:, 0].copy(), pairs[:, 1].copy(), table,
                    np.zeros(len(links), dtype=bool), leader,
                    partial(learner._switch_problem, members, links, table, plan.unary))))
        for (_, iterations), jobs in by_size.items():
            counts = np.zeros((len(jobs), len(batched_selection.STATS)), dtype=np.int64)
            found = batched_selection.solve_lanes([problem for _, _, problem in jobs], iterations, stats=counts)
            for (plan, g, _), chosen, rounds in zip(jobs, found, counts.sum(axis=1).tolist()):
                assert chosen is not None
                plan.solved[g] = (chosen, int(rounds))

    @staticmethod
    def _switch_problem(members: list[int], links: list[tuple[int, int]], table: np.ndarray,
                        unary: np.ndarray) -> selection.CoordinationProblem:
        """A group's switch problem for `solve_maxplus` (see `solve_switches`)."""
        local = {agent: k for k, agent in enumerate(members)}
        return selection.CoordinationProblem(n_actions=[len(unary)] * len(members), unary=[unary] * len(members),
                                             edges={(local[i], local[j]): t for (i, j), t in zip(links, table)})

    def _top_coefficients(self, centred: np.ndarray, agree: np.ndarray) -> np.ndarray:
        """(N, C + 1): how much each row of an agent's top weights counts in its Q_T."""
        pair = np.array(self.domain.constraint_kinds) == "pair"
        coef = np.ones((len(centred), centred.shape[1] + 1))
        coef[:, 1:] = centred * np.where(pair[None, :], agree, 1.0)
        return coef

    def _top_values(self, choice: dict[str, Any]) -> np.ndarray:
        coef = self._top_coefficients(choice["centred"], choice["agree"])
        return np.einsum("nr,nrk,nk->n", coef, self.weights["top"], choice["psi"])

    def _learn_top(self, choice: dict[str, Any] | None, terminal: bool) -> None:
        """SMDP SARSA of every agent's previous top-level choice, from its own discounted reward."""
        previous = self._top
        if previous is None:
            return
        self._update_top(previous, self._top_delta(previous, None if terminal else choice))

    def _top_delta(self, previous: dict[str, Any], choice: dict[str, Any] | None) -> np.ndarray:
        """Every agent's SMDP TD error of its `previous` top-level choice, followed by `choice`
        (None: the end), from the top weights as they stand."""
        after = np.zeros(len(previous["psi"])) if choice is None else self._top_values(choice) * choice["alive"]
        delta: np.ndarray = previous["reward"] + previous["discount"] * after - self._top_values(previous)
        return delta

    def _update_top(self, previous: dict[str, Any], delta: np.ndarray) -> None:
        """Every agent's normalised top-level step of its `previous` choice for its TD error `delta`."""
        coef = self._top_coefficients(previous["centred"], previous["agree"])
        psi = previous["psi"]
        step = self.config.alpha_top * delta / ((coef ** 2).sum(axis=1) * (psi ** 2).sum(axis=1) + 1.0)
        step *= previous["alive"]
        self.weights["top"] += step[:, None, None] * coef[:, :, None] * psi[:, None, :]

    # -- the bottom level ------------------------------------------------------------------------
    def _step_record(self, decision: Decision, graph: CommunicationGraph, joint: np.ndarray,
                     reach: np.ndarray) -> dict[str, Any]:
        """What each agent remembers of its step: its features and its coordination edges'."""
        n = len(joint)
        feat_u = decision.unary[np.arange(n), joint] * graph.alive[:, None]
        edges = np.asarray(decision.edges, dtype=np.int64).reshape(-1, 2)[reach] if len(reach) else np.zeros((0, 2), np.int64)
        if len(edges):
            feat_p = decision.pair[reach, joint[edges[:, 0]], joint[edges[:, 1]]]
        else:
            feat_p = np.zeros((0, decision.pair.shape[-1]))
        return {"alive": graph.alive.copy(), "feat_u": feat_u, "edges": edges, "feat_p": feat_p}

    def _agent_values(self, step: dict[str, Any]) -> np.ndarray:
        """Q_i of every agent at a remembered step, with its current weights."""
        w = self.weights
        q = np.einsum("nk,nk->n", step["feat_u"], w["unary"])
        if len(step["edges"]):
            a, b = step["edges"][:, 0], step["edges"][:, 1]
            f = step["feat_p"]
            own, other = (w["pair"][a], w["pair"][b]) if self.relational else (w["pair"][a, b], w["pair"][b, a])
            np.add.at(q, a, np.einsum("ek,ek->e", f, own))
            np.add.at(q, b, np.einsum("ek,ek->e", f, other))
        return q * step["alive"]

    def _learn_bottom(self, step: dict[str, Any] | None, terminal: bool) -> None:
        """Agent-based SARSA(0) for the previous step, now that the next one (or the end) is known."""
        learned = self._bottom_delta(step, terminal)
        if learned is not None:
            self._update_bottom_agents(*learned)

    def _bottom_delta(self, step: dict[str, Any] | None, terminal: bool
                      ) -> tuple[dict[str, Any], np.ndarray] | None:
        """The previous step and every agent's SARSA TD error of it (None: no previous step), from
        the weights as they stand, its rewards taken; `step` becomes the pending one."""
        previous = self._pending
        rewards, self._rewards = self._rewards, np.zeros_like(self._rewards)
        self._pending = None if terminal else step
        if previous is None:
            return None
        after = np.zeros(len(rewards)) if terminal or step is None else self._agent_values(step) * step["alive"]
        delta = (rewards + self.config.gamma * after - self._agent_values(previous)) * previous["alive"]
        return previous, delta

    def _update_bottom_agents(self, step: dict[str, Any], delta: np.ndarray) -> None:
        w = self.weights
        feat_u, edges, f = step["feat_u"], step["edges"], step["feat_p"]
        norm = (feat_u * feat_u).sum(axis=1) + 1.0
        a, b = (edges[:, 0], edges[:, 1]) if len(edges) else (np.zeros(0, np.int64),) * 2
        if self.relational:
            summed = np.zeros((len(delta), f.shape[1]))
            np.add.at(summed, a, f)
            np.add.at(summed, b, f)
            norm += (summed * summed).sum(axis=1)
        else:
            squares = (f * f).sum(axis=1)
            np.add.at(norm, a, squares)
            np.add.at(norm, b, squares)
        step_size = self.config.alpha * delta / norm
        w["unary"] += step_size[:, None] * feat_u
        if self.relational:
            w["pair"] += step_size[:, None] * summed
        elif len(edges):
            np.add.at(w["pair"], (a, b), step_size[a, None] * f)
            np.add.at(w["pair"], (b, a), step_size[b, None] * f)

    def _share(self, graph: CommunicationGraph) -> None:
        """External generalisation: each linked agent takes the mean of its and its neighbours' weights."""
        if not len(graph.links):
            return
        n = len(graph.alive)
        mix = np.eye(n)
        mix[graph.links[:, 0], graph.links[:, 1]] = 1.0
        mix[graph.links[:, 1], graph.links[:, 0]] = 1.0
        mix /= mix.sum(axis=1, keepdims=True)
        self.network.exchange("weights", graph.links)
        for weights in self.weights.values():
            weights[...] = (mix @ weights.reshape(n, -1)).reshape(weights.shape)

    # -- rewards ---------------------------------------------------------------------------------
    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        if not self.training:
            return
        local = np.asarray(unit_rewards, dtype=np.float64)
        self._rewards += local
        if self._top is not None:
            self._top["reward"] += self._top["discount"] * local
            self._top["discount"] *= self.config.gamma
        if done:
            self._learn_bottom(None, terminal=True)
            if self._top is not None:
                self._learn_top(None, terminal=True)
                self._top = None

    # -- files -----------------------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict[str, Any] | None = None) -> None:
        """The centralized learners' file format, with the agents' local top-level features."""
        local = {"top_features": list(self.top_feature_names()), "messages_per_tick":
                 round(self.network.total / max(1, self.decisions), 3)}
        super().save(path, extra={"distributed": local, **(extra or {})})


def _group_batch(jobs: list[tuple[DistributedLearner, GroupChoice, np.ndarray, np.ndarray]], min_choices: int,
                 ) -> tuple[batched_selection.ProblemBatch, list[tuple[DistributedLearner, GroupChoice, np.ndarray,
                                                                        np.ndarray]]] | None:
    """The kernel's problems of groups of one size (each `batched_selection.lane_problem` of the
    group under all its instances: the same masks, edges and constraint tables), built together by
    `batched_selection.build_problems`, and the groups they are (those the kernel takes, in order;
    None: none).  A group's problem has an edge on every pair of its agents that a coordination
    edge or a pair constraint joins (of zero payoff without a coordination edge)."""
    n = len(jobs[0][1].members)
    solvable: list[tuple[DistributedLearner, GroupChoice, np.ndarray, np.ndarray]] = []
    unary: list[tuple[int, int, int, np.ndarray]] = []            # (group, agent, constraint index, allowed)
    pair: list[tuple[int, int, int, int, np.ndarray]] = []        # (group, agent, agent, constraint index, allowed)
    edges: list[np.ndarray] = []
    for learner, group, mask, q_unary in jobs:
        members = group.members
        local = None if members[-1] == n - 1 else {agent: k for k, agent in enumerate(members)}
        g = len(solvable)
        mine_unary: list[tuple[int, int, int, np.ndarray]] = []
        mine_pair: list[tuple[int, int, int, int, np.ndarray]] = []
        for c in group.instances:
            agents = [int(a) for a in c.agents] if local is None else [local[int(a)] for a in c.agents]
            if c.kind == "unary":
                mine_unary.append((g, agents[0], c.cc, c.allowed))
            elif len(agents) != 2:
                break  # a group constraint: `solve_maxplus` alone takes it
            else:
                mine_pair.append((g, agents[0], agents[1], c.cc, c.allowed))
        else:
            local_edges = group.edges if local is None else np.searchsorted(members, group.edges)
            codes = (local_edges[:, 0] * n + local_edges[:, 1]).tolist() if len(local_edges) else []
            if (len(local_edges) and (local_edges[:, 0] >= local_edges[:, 1]).any()) or len(set(codes)) != len(codes):
                continue  # edges the kernel's canonical form does not take
            solvable.append((learner, group, mask, q_unary))
            unary += mine_unary
            pair += mine_pair
            edges.append(np.asarray(codes, dtype=np.int64) + g * n * n)
    if not solvable:
        return None
    count = len(solvable)
    masks = np.stack([mask[group.members] for _, group, mask, _ in solvable])                  # (G, n, A)
    values = np.stack([q_unary[group.members] for _, group, _, q_unary in solvable])          # (G, n, A)
    actions = masks.shape[2]
    edge_codes = np.concatenate(edges)
    pair_codes, pair_cc = np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    tables = np.zeros((0, actions, actions), dtype=bool)
    if pair:
        g_of, i, j, pair_cc = (np.array(column, dtype=np.int64) for column in list(zip(*pair))[:4])
        low, high, tables = batched_selection.ordered_pairs(i, j, np.stack([np.asarray(c[4], dtype=bool) for c in pair]))
        pair_codes = g_of * n * n + low * n + high
    payoffs = np.concatenate([group.payoff for _, group, _, _ in solvable])
    graph_edges, edge_start, q_pair, pair_edges = batched_selection.with_constraint_edges(edge_codes, payoffs, pair_codes,
                                                                                        count, n)
    types = 1 + max([c[2] for c in unary] + [c[3] for c in pair], default=0)
    in_force = np.ones((count, n, types), dtype=bool)  # (a group's instances are those in force, `_instances_on`)
    group_of, agent, unary_cc = (np.array([c[k] for c in unary], dtype=np.int64) for k in range(3))
    allowed = np.array([c[3] for c in unary], dtype=bool).reshape(len(unary), actions)
    rules = batched_selection.unary_rules(group_of, agent, unary_cc, allowed, count, n)
    return batched_selection.build_problems(masks, values, graph_edges, edge_start, q_pair, rules, in_force,
                                            (pair_edges, pair_cc, tables), in_force, min_choices), solvable


def _group_problem(solvable: list[tuple[DistributedLearner, GroupChoice, np.ndarray, np.ndarray]], min_choices: int,
                   r: int) -> selection.CoordinationProblem:
    """The r-th solvable group's `CoordinationProblem` (for `solve_maxplus`, when it takes over)."""
    _, group, mask, q_unary = solvable[r]
    edges, remapped = group.local(group.instances)
    return problem_from(mask[group.members], q_unary[group.members], edges, group.payoff, remapped, min_choices)


def make_learner(kind: str, config: LearnerConfig | None = None, seed: int = 0) -> LinearLearner:
    """An untrained learner of any kind (see `ai.learners.config.LEARNERS`)."""
    if kind in DISTRIBUTED:
        return DistributedLearner(kind, config, seed)
    return LinearLearner(kind, config, seed)


def load_learner(path: str | Path) -> LinearLearner:
    """A learner of any kind from its saved team file (greedy, not training)."""
    learner = LinearLearner.load(path)
    return DistributedLearner.load(path) if learner.kind in DISTRIBUTED else learner
