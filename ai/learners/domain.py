"""What a learner knows of a game: features, the coordination graph and coordination constraints.

A `Domain` turns one observation into a `Decision`: for the team's units (agents), the legal
actions, the unary features of every (agent, action), the state's coordination graph (edges
between agents that should coordinate now) with the pair features of every (edge, action pair),
the coordination constraints that *could* be applied in this state, and the top-level features
that the two-level learners use to choose which constraints to apply.

Features are built from the game's predicates (see `ai.learners.rts_domain` and
`ai.learners.soccer_domain`) and are relational: the same feature means the same thing for every
agent and every edge, so one weight per feature can be shared across agents (the propositional
variant keeps one weight vector per agent instead).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from arena.seeding import derive_seed


@dataclass(frozen=True)
class ConstraintInstance:
    """One coordination constraint grounded in one state.

    `kind` is ``"unary"`` (`agents` has one agent, `allowed` has shape (A,)) or ``"pair"``
    (two agents, `allowed` (A, A)).  `cc` is the index of the constraint in the domain's
    `constraint_names`, i.e. which top-level switch turns it on.
    """

    cc: int
    kind: str
    agents: tuple[int, ...]
    allowed: np.ndarray


@dataclass
class Decision:
    """Everything a learner needs of one state to choose and to learn a joint action."""

    units: np.ndarray
    """The team's unit ids; agent k is units[k]."""
    mask: np.ndarray
    """(N, A) legal actions."""
    unary: np.ndarray
    """(N, A, Ku) features of each agent taking each action."""
    edges: np.ndarray
    """(E, 2) agent indices of the coordination graph's edges in this state."""
    pair: np.ndarray
    """(E, A, A, Kp) features of each edge's action pairs."""
    constraints: list[ConstraintInstance] = field(default_factory=list)
    top: np.ndarray = field(default_factory=lambda: np.ones(1))
    """(Kt,) state features for the top level's choice of constraints."""
    alive: np.ndarray | None = None
    """(N,) agents that can act (the others only have the no-op)."""
    positions: np.ndarray | None = None
    """(N, 2) agent positions, for communication graphs of the distributed learners."""
    local_top: np.ndarray | None = None
    """(N, Kl) each agent's local features for a per-agent top level (`top_scope = "agent"`)."""
    action_codes: np.ndarray | None = None
    """(N, A) the game action each of an agent's actions is played as (None: the same number);
    an RTS learner that aims plays its action 9 + k as the rules' targeted hold of its k-th target."""


def game_actions(decision: Decision, joint: np.ndarray) -> np.ndarray:
    """The joint action as the game's actions (see `Decision.action_codes`)."""
    if decision.action_codes is None:
        return joint
    return decision.action_codes[np.arange(len(joint)), joint]


class Domain(Protocol):
    """The features and constraints of one game, for one team."""

    unary_names: tuple[str, ...]
    pair_names: tuple[str, ...]
    constraint_names: tuple[str, ...]
    constraint_kinds: tuple[str, ...]
    """``"unary"`` or ``"pair"`` for each constraint name."""
    top_names: tuple[str, ...]

    def decide(self, observation: dict[str, Any]) -> Decision: ...


def joint_features(decision: Decision, joint: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """phi(s, a) split into its unary part (N, Ku) and pair part (E, Kp), for a joint action."""
    agents = np.arange(len(joint))
    unary = decision.unary[agents, joint]
    if len(decision.edges):
        i, j = decision.edges[:, 0], decision.edges[:, 1]
        pair = decision.pair[np.arange(len(i)), joint[i], joint[j]]
    else:
        pair = np.zeros((0, decision.pair.shape[-1]))
    return unary, pair


class RandomConstraints:
    """The control of the constraint library: the `narrowing` library's constraints, each grounded
    where the real one is, restricting as much (the same number of allowed legal actions, or
    legal action pairs), but which ones it allows drawn at random.

    The draw is a function of the state (its tick, the team and the units' positions), so a
    match stays a function of its seed."""

    def __init__(self, domain: Any) -> None:
        self.inner = domain

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def decide(self, observation: dict[str, Any]) -> Decision:
        decision = self.inner.decide(observation)
        if not decision.constraints:
            return decision
        where = 0 if decision.positions is None else int(np.abs(decision.positions).sum() * 1000) % (2**62)
        rng = np.random.default_rng(derive_seed(int(observation.get("tick", 0)), int(observation["team"]), where))
        mask = np.asarray(decision.mask, dtype=bool)
        drawn = []
        for c in decision.constraints:
            space = mask[c.agents[0]]
            for agent in c.agents[1:]:
                space = np.multiply.outer(space, mask[agent])
            kept = int((c.allowed & space).sum())
            allowed = np.zeros(c.allowed.shape, dtype=bool)
            allowed.flat[rng.choice(np.flatnonzero(space), kept, replace=False)] = True
            drawn.append(replace(c, allowed=allowed))
        decision.constraints = drawn
        return decision
