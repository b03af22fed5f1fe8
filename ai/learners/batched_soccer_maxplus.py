"""Soccer's decisions over the batch as the batched max-plus path reads them (`BatchedTrainer._act_batched`).

With more than four players (8 v 8) each player links its three nearest teammates, so the lanes'
coordination graphs are not complete and the exact elimination over the batch
(`batched_soccer.select_batch`) does not apply; a centralized learner that selects by max-plus
then takes the RTS's path: one `batched_selection.build_problems` and one max-plus kernel call for
every lane.  `SoccerMaxplusFeatures` wraps `batched_soccer.SoccerBatchFeatures` and gives, after
each `decisions` call, the arrays that path reads of `batched_features.RtsBatchFeatures`: every
lane's legal masks and unary features stacked, the pair features of all lanes' edges in lane
order, the unary constraints as `build_problems`' rules (`batched_selection.unary_rules`) and the
pair constraints on each lane's problem graph (`problem_graph`).

A soccer pair constraint may join the ball carrier to a teammate it has no edge to
(`no_bad_pass`, `pass_and_run`).  While it is in force the pair is an edge of zero payoff in the
lane's problem, as in the `CoordinationProblem` that `problem_from` builds, and only then: an edge
more, even of zero payoff, changes max-plus's messages.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ai.learners.batched_features import PairInstances
from ai.learners.batched_selection import ordered_pairs, unary_rules, with_constraint_edges
from ai.learners.batched_soccer import PAIR_FEATURES, UNARY, SoccerBatchFeatures
from ai.learners.domain import ConstraintInstance, Decision


class SoccerMaxplusFeatures:
    """`SoccerBatchFeatures`' decisions with the batch-wide arrays of the batched max-plus path (see the module's docs)."""

    def __init__(self, features: SoccerBatchFeatures):
        self.inner = features
        self.domain = features.domain
        n, actions = len(features.units), features.n_actions
        self.masks = np.zeros((0, n, actions), dtype=bool)
        """(L, N, A) the last `decisions` call's legal masks (each decision's mask is a row)."""
        self.grounded = np.zeros(0, dtype=bool)
        """(L,) the lanes whose decisions ground constraints: all of them (every player acts)."""
        self.unary = np.zeros((0, n, actions, len(self.domain.unary_names)))
        """(L, N, A, Ku) every lane's unary features."""
        self.pair = np.zeros((0, actions, actions, PAIR_FEATURES))
        """(E, A, A, Kp) the pair features of all lanes' edges, in lane order (each decision's are a slice)."""
        self.unary_rules: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        """`build_problems`' rules of the unary constraints: (L, N, R) where each applies, (L, N, R, A)
        what it allows, (R,) its constraint index."""
        self._pairs = (np.zeros(0, dtype=np.int64),) * 4 + (np.zeros((0, actions, actions), dtype=bool),)
        """The pair constraints of all lanes: lane, agents i < j, constraint index (P,), allowed (P, A, A) over (i, j)."""

    def decisions(self, lanes: Sequence[int]) -> list[Decision]:
        """One `Decision` per lane of `lanes`, in that order, their constraints in the arrays only
        (`constraint_instances` lists one lane's)."""
        features = self.inner
        decisions = features.decisions(lanes, instances=False)
        count, n = len(decisions), len(features.units)
        self.masks, self.unary = features.lane_masks, features.unary
        self.grounded = np.ones(count, dtype=bool)
        listed = np.arange(features.pair.shape[1])[None, :] < features.edge_count[:, None]
        self.pair = features.pair.reshape((-1,) + self.pair.shape[1:]) if listed.all() else features.pair[listed]
        cc, kind, agents, allowed, constraint_count = features.constraint_tables
        lane, c = np.nonzero(np.arange(cc.shape[1])[None, :] < constraint_count[:, None])  # in `decide`'s order
        unary = kind[lane, c] == UNARY
        u_lane, u_c = lane[unary], c[unary]
        self.unary_rules = unary_rules(u_lane, agents[u_lane, u_c, 0], cc[u_lane, u_c], allowed[u_lane, u_c, 0],
                                       count, n)
        p_lane, p_c = lane[~unary], c[~unary]
        i, j = agents[p_lane, p_c, 0], agents[p_lane, p_c, 1]
        low, high, tables = ordered_pairs(i, j, allowed[p_lane, p_c])
        self._pairs = (p_lane, low, high, cc[p_lane, p_c], tables)
        return decisions

    def constraint_instances(self, k: int) -> list[ConstraintInstance]:
        """The constraints of the k-th lane of the last `decisions` call, in `decide`'s order."""
        return self.inner.constraint_instances(k)

    def problem_graph(self, edges: np.ndarray, edge_start: np.ndarray, q_pair: np.ndarray, pair_on: np.ndarray,
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, PairInstances]:
        """Every lane's problem graph from its coordination edges `edges` (E, 2) (lane k's in
        ``edge_start[k]:edge_start[k+1]``, sorted, each i < j) and their payoffs `q_pair` (E, A, A),
        under the pair constraints in force (`pair_on` (L, N, C) as `build_problems` takes it): the
        edges with the pairs of those constraints added (of zero payoff), in the same form, their
        starts and payoffs, and those constraints as `build_problems`' pair instances."""
        lane, i, j, cc, tables = self._pairs
        n = len(self.inner.units)
        in_force = pair_on[lane, i, cc] & pair_on[lane, j, cc]
        codes = ((lane * n + i) * n + j)[in_force]
        lanes = len(edge_start) - 1
        edge_codes = (np.repeat(np.arange(lanes), np.diff(edge_start)) * n + edges[:, 0]) * n + edges[:, 1]
        if np.isin(codes, edge_codes).all():  # every constraint in force is on an edge: the graphs as they are
            return edges, edge_start, q_pair, (np.searchsorted(edge_codes, codes), cc[in_force], tables[in_force])
        graph_edges, starts, payoffs, pair_edges = with_constraint_edges(edge_codes, q_pair, codes, lanes, n)
        return graph_edges, starts, payoffs, (pair_edges, cc[in_force], tables[in_force])
