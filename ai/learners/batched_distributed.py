"""Batched training of the distributed learners (`distcgrl`, `distrel`) over B lanes of a game's batched engine.

`BatchedDistributedTrainer` is `ai.learners.batched.BatchedTrainer`'s sibling for a
`DistributedLearner`, with the same interface (`play`, `evaluate`, `learner`, `envs`, `side`):
lane b starts with the b-th episode, and a lane whose match ends takes the next episode not yet
started, so the lanes finish at different ticks and every episode is the match the single engine
plays from its seed.

Every lane has its own `DistributedLearner` holding its own episode state: its communication
graph (recomputed every tick from the lane's positions), its `Network` (so its messages travel
only along its own links), its agents' generators (from the seed the match loop gives the lane's
side), its pending steps and its top-level choice.  The team's weights are one set, shared by
all lanes: agent k of every lane reads and updates agent k's weights (the arrays of
`learner.weights`, updated in place).

A tick:

1. the learner's decisions of all playing lanes come at once from the batch's arrays
   (`batched_features.RtsBatchFeatures`, `batched_soccer.SoccerBatchFeatures`, each equal to the
   domain's `decide`); a domain they do not cover (aiming, tactic features, the `random` library)
   decides lane by lane from the lane's observation (`LaneViews`, equal to the game's `observe`);
2. in lane order, each lane's learner acts as `DistributedLearner.act` does: its top level keeps or
   chooses its agents' switches (max-plus among neighbours) and makes its SMDP update, its groups
   choose their joint actions by max-plus over their own links, it makes its SARSA update of the
   previous step and, for `distrel`, every `share_every` ticks each of its agents takes the mean of
   its own and its lane neighbours' weights.  So lane b acts and learns on the weights lanes
   0..b-1 have just updated, as one learner playing the lanes' ticks one after another would;
   every lane's draws come from its own generators, so a run is a function of (seed, B);
3. the opponents act (over the batch for `BATCHED_OPPONENTS`, else one team object per lane),
   the batch steps, and each lane's learner takes its agents' local rewards (a lane that ends
   makes its terminal updates then, in lane order).

Each lane's groups (bottom and top level) solve their max-plus in the compiled batch kernel,
every group of one size in one call (`DistributedLearner.solve_groups`, `batched_selection`'s
``stats`` giving the sweeps the message counts need), and draw their explorations there too:
exactly `selection.solve_maxplus` and `sample_feasible` group by group.  The lanes still call it
one after another, so that lane b chooses from the weights lanes 0..b-1 have just updated.

With B = 1 this is exactly the per-lane loop of `ai.learners.train` (the match loop, one match at a
time): the same weights, episodes and message counts after N episodes (tests/ai/test_batched_distributed.py).
Each finished episode adds its lane's messages and decisions to `learner.network` and
`learner.decisions`, so the learner counts them as the loop's learner does.

Greedy matches (`evaluate`): the lanes play the learner's weights as they stand, without exploring
or learning; each lane's result is the one the match loop gives the same match
(`ai.learners.train.BatchedMatches` plays a batched distributed run's curve points so).
`batched_trainer` builds whichever trainer fits a learner.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ai.learners import batched_features, batched_soccer
from ai.learners.batched import BatchedTrainer, LaneTrainer, _sanitized
from ai.learners.distributed import DistributedLearner, Network
from ai.learners.linear import LinearLearner
from arena.games.base import ArenaError


def batched_trainer(game: str, scenario: str, learner: LinearLearner, opponent: str, envs: int,
                    overrides: dict[str, Any] | None = None, learner_name: str = "",
                    side: int = 0) -> BatchedTrainer | BatchedDistributedTrainer:
    """The batched trainer of `learner`: `BatchedDistributedTrainer` for a distributed learner,
    `BatchedTrainer` for a centralized one (the same arguments, the same interface)."""
    if isinstance(learner, DistributedLearner):
        return BatchedDistributedTrainer(game, scenario, learner, opponent, envs, overrides, learner_name, side)
    return BatchedTrainer(game, scenario, learner, opponent, envs, overrides, learner_name, side)


class BatchedDistributedTrainer(LaneTrainer):
    """Plays training episodes of `learner` (a `DistributedLearner`, trained in place) against
    `opponent` on `envs` lanes of `game`'s batched engine (`play`), or its greedy matches
    (`evaluate`), the learner as team `side` in every lane; see the module's docs."""

    def __init__(self, game: str, scenario: str, learner: DistributedLearner, opponent: str, envs: int,
                 overrides: dict[str, Any] | None = None, learner_name: str = "", side: int = 0):
        if not isinstance(learner, DistributedLearner):
            raise ArenaError(f"the batched distributed trainer trains a DistributedLearner, not {type(learner).__name__}")
        super().__init__(game, scenario, learner, opponent, envs, overrides, learner_name, side)
        domain = learner.domain
        if batched_features.supports(domain):
            self.features = batched_features.RtsBatchFeatures(domain, self.batch, self.side)
        elif batched_soccer.supports(domain):
            self.features = batched_soccer.SoccerBatchFeatures(domain, self.batch, self.side,
                                                               legal_masks=self.views.masks)

    def _reset_lane(self, learner: LinearLearner) -> None:
        """A lane's episode starts with a fresh network and counts of its own."""
        assert isinstance(learner, DistributedLearner)
        learner.network, learner.decisions, learner.messages = Network(), 0, 0

    def _act(self, playing: list[int], joint: np.ndarray) -> None:
        """Every playing lane's joint action of the learner, the lanes in order."""
        self.views.new_tick()
        own_units, side = self.units[self.side], self.side
        if self.features is not None:
            ticks = self.batch.tick.tolist()
            for lane, decision in zip(playing, self.features.decisions(playing)):
                learner = self.lanes[lane]
                learner.domain.given = decision
                joint[lane, self._own] = _sanitized(learner.act({"tick": int(ticks[lane])}), own_units, side)
        else:
            for lane in playing:
                joint[lane, self._own] = _sanitized(self.lanes[lane].act(self._observe(lane, side)), own_units, side)

    def _episode_messages(self, lane: LinearLearner) -> int:
        """Add a finished lane's messages and decisions to the learner's (as its own matches add them)."""
        assert isinstance(lane, DistributedLearner) and isinstance(self.learner, DistributedLearner)
        network = self.learner.network
        network.total += lane.network.total
        network.by_kind.update(lane.network.by_kind)
        self.learner.decisions += lane.decisions
        self.learner.messages = network.total
        return lane.network.total
