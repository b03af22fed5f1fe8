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

A tick, each phase for all playing lanes before the next (`DistributedLearner.act` runs the same
phases for one learner):

1. the learner's decisions of all playing lanes come at once from the batch's arrays
   (`batched_features.RtsBatchFeatures`, `batched_soccer.SoccerBatchFeatures`, each equal to the
   domain's `decide`); a domain they do not cover (aiming, tactic features, the `random` library)
   decides lane by lane from the lane's observation (`LaneViews`, equal to the game's `observe`);
2. each lane's communication graph, and, in the lanes whose top level chooses again this tick,
   its agents' unary switches and its groups' switch problems, from the top weights of the start
   of the tick (`DistributedLearner.begin_tick`); every lane's switch groups of one size solve
   their max-plus in one kernel call (`DistributedLearner.solve_switches`), then each lane's
   agents draw their exploration flips (`settle_top`);
3. each lane's groups: their payoffs from the bottom weights of the start of the tick, the
   constraint instances in force and each group's exploration draw (`plan_groups`); every lane's
   groups of one size solve their max-plus in one kernel call (`DistributedLearner.solve_groups`,
   `batched_selection`'s ``stats`` giving the sweeps the message counts need); then each lane's
   exploring groups draw their joint actions, and a group whose constraints cannot hold together
   tries the unary ones alone, then none (`finish_groups`);
4. every lane's TD errors from the weights of the start of the tick (`tick_updates`): the top
   level's SMDP error of the choice a new one replaces, ``R + discount Q_T(new) - Q_T(previous)``
   per agent, and the SARSA error of the previous step, ``r_i + gamma Q_i(s', a') - Q_i(s, a)``;
   then, in lane order, each lane's updates (`apply_updates`): its top-level step, its
   bottom-level step and, for `distrel`, every `share_every` ticks, each of its agents taking the
   mean of its own and its lane neighbours' weights (the weights as the previous lanes' updates
   and sharing left them).  Each step is the per-lane loop's normalised step times
   `ai.learners.batched.combined_step_cap` of the lanes making such a step this tick (the lanes'
   steps of one agent add up, as the centralized trainer's do; the factor is 1 while
   alpha * lanes <= 1);
5. the opponents act (over the batch for `BATCHED_OPPONENTS`, else one team object per lane),
   the batch steps, and each lane's learner takes its agents' local rewards (a lane that ends
   makes its terminal updates then, in lane order, from the weights as they stand).

So with B > 1 every lane chooses and evaluates from the weights of the start of the tick, as the
centralized `BatchedTrainer`'s bottom level does (A2C-style), not from those lanes 0..b-1 have just
updated; its top level too, unlike the centralized trainer's (whose team-level switches are
chosen and updated lane by lane, a cheap step there): a distributed top level is a max-plus per
group, which the kernel solves for all lanes at once, and `distrel`'s sharing mixes every weight
array, so one convention holds for all of them.  Every lane's draws come from its own agents'
generators in the order the per-lane loop makes them (its switch max-plus, flips, exploration
draws, max-plus, fallback tiers), so a run is a function of (seed, B).  The messages each lane
counts by kind are those the per-lane loop counts for the same choices (each lane's `Network`
passes them).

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
from ai.learners.batched import BatchedTrainer, LaneTrainer, _learner_actions, combined_step_cap
from ai.learners.distributed import DistributedLearner, Network, communication_graphs
from ai.learners.domain import game_actions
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
        """Every playing lane's joint action of the learner, chosen from the weights of the start
        of the tick, each phase for all lanes before the next (see the module's docs)."""
        self.views.new_tick()
        own_units, side = self.units[self.side], self.side
        lanes = [self._lane(lane) for lane in playing]
        if self.features is not None:
            decisions = self.features.decisions(playing)
        else:
            decisions = [lane.domain.decide(self._observe(k, side)) for k, lane in zip(playing, lanes)]
        ticks = self.batch.tick.tolist()
        graphs = communication_graphs(np.stack([np.asarray(d.positions, dtype=np.float64) for d in decisions]),
                                      np.stack([lane.alive_of(d) for lane, d in zip(lanes, decisions)]),
                                      lanes[0].radius)
        choices = [lane.begin_tick(decision, int(ticks[k]), graph)
                   for k, lane, decision, graph in zip(playing, lanes, decisions, graphs)]
        DistributedLearner.solve_switches([(lane, choice.switch_plan) for lane, choice in zip(lanes, choices)
                                           if choice.switch_plan is not None])
        plans = [lane.plan_groups(choice.decision, choice.graph, lane.settle_top(choice), choice.epsilon)
                 for lane, choice in zip(lanes, choices)]
        kernel_groups = [(lane, group, plan.mask, plan.q_unary) for lane, plan in zip(lanes, plans)
                         if lane.batch_kernels for group in plan.groups]
        DistributedLearner.solve_groups(kernel_groups, self.learner.config.maxplus_iterations)
        for k, lane, choice, plan in zip(playing, lanes, choices, plans):
            choice.joint, _ = lane.finish_groups(plan)
            choice.reach = plan.reach
            joint[k, self._own] = _learner_actions(game_actions(choice.decision, choice.joint), own_units, side)
        # Every TD error from the weights of the start of the tick, then the updates in lane order.
        updates = [lane.tick_updates(choice) for lane, choice in zip(lanes, choices)]
        config = self.learner.config
        bottom_scale = combined_step_cap(config.alpha, sum(u.bottom is not None for u in updates))
        top_scale = combined_step_cap(config.alpha_top, sum(u.top is not None for u in updates))
        for lane, update in zip(lanes, updates):
            lane.apply_updates(update, bottom_scale, top_scale)

    def _lane(self, lane: int) -> DistributedLearner:
        learner = self.lanes[lane]
        assert isinstance(learner, DistributedLearner)
        return learner

    def _episode_messages(self, lane: LinearLearner) -> int:
        """Add a finished lane's messages and decisions to the learner's (as its own matches add them)."""
        assert isinstance(lane, DistributedLearner) and isinstance(self.learner, DistributedLearner)
        network = self.learner.network
        network.total += lane.network.total
        network.by_kind.update(lane.network.by_kind)
        self.learner.decisions += lane.decisions
        self.learner.messages = network.total
        return lane.network.total
