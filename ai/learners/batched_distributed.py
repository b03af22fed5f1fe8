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

from collections.abc import Sequence
from typing import Any

import numpy as np

from ai.learners import batched_features, batched_soccer
from ai.learners.batched import (EpisodeResult, LaneViews, BatchedTrainer, _batched_opponent, _GivenDecisions,
                                 _sanitized, check_envs)
from ai.learners.distributed import DistributedLearner, Network
from ai.learners.linear import LinearLearner, make_domain
from ai.registry import make_team
from ai.team import MatchInfo, Team
from arena.games import NOOP, get_game, kit_of
from arena.games.base import ArenaError
from arena.games.batch import BatchGame, philox_key
from arena.match.actions import read_only_observation
from arena.seeding import derive_seed


def batched_trainer(game: str, scenario: str, learner: LinearLearner, opponent: str, envs: int,
                    overrides: dict[str, Any] | None = None, learner_name: str = "",
                    side: int = 0) -> BatchedTrainer | BatchedDistributedTrainer:
    """The batched trainer of `learner`: `BatchedDistributedTrainer` for a distributed learner,
    `BatchedTrainer` for a centralized one (the same arguments, the same interface)."""
    if isinstance(learner, DistributedLearner):
        return BatchedDistributedTrainer(game, scenario, learner, opponent, envs, overrides, learner_name, side)
    return BatchedTrainer(game, scenario, learner, opponent, envs, overrides, learner_name, side)


class BatchedDistributedTrainer:
    """Plays training episodes of `learner` (a `DistributedLearner`, trained in place) against
    `opponent` on `envs` lanes of `game`'s batched engine (`play`), or its greedy matches
    (`evaluate`), the learner as team `side` in every lane; see the module's docs."""

    def __init__(self, game: str, scenario: str, learner: DistributedLearner, opponent: str, envs: int,
                 overrides: dict[str, Any] | None = None, learner_name: str = "", side: int = 0):
        self.envs = check_envs(envs, learner.kind)
        if not isinstance(learner, DistributedLearner):
            raise ArenaError(f"the batched distributed trainer trains a DistributedLearner, not {type(learner).__name__}")
        if side not in (0, 1):
            raise ArenaError(f"the learner's side must be 0 or 1, got {side!r}")
        self.side, self.opponent_side = side, 1 - side
        self.training = True
        """Whether the lanes explore and learn (`play`) or play greedily with the weights frozen (`evaluate`)."""
        self.game = get_game(game)
        batch_type = kit_of(self.game).batch_engine()
        if batch_type is None:
            raise ArenaError(f"{game} has no batched engine: train it without --envs")
        self.scenario = scenario
        self.config = self.game.make_config(scenario, overrides or {})
        self.batch: BatchGame[Any, Any] = batch_type(self.config, self.envs, seed=0)
        self.learner = learner
        self.opponent = opponent
        self.learner_name = learner_name or learner.kind
        self.units = [tuple(self.game.team_units(self.config, s).tolist()) for s in (0, 1)]
        self._own = np.asarray(self.units[self.side], dtype=np.int64)
        self._foe = np.asarray(self.units[self.opponent_side], dtype=np.int64)
        self._batched_opponent = _batched_opponent(self.game.name, opponent, self.opponent_side)
        if self._batched_opponent is None:
            make_team(opponent, self.game.name)  # a bad spec fails now, in one line, not mid-run
        # The weights exist before any lane shares them (an untrained learner makes them at its first reset).
        learner.reset(self._info(self.side, opponent), 0)
        self.lanes = [self._lane_learner() for _ in range(self.envs)]
        self.views = LaneViews(self.batch)
        domain = make_domain(self.game.name, self.config, learner.config.constraints, learner.config.aim_targets,
                             learner.config.tactics)
        self.features: batched_features.RtsBatchFeatures | batched_soccer.SoccerBatchFeatures | None = None
        """The learner's decisions over the batch, or None: each lane's domain decides from its observation."""
        if batched_features.supports(domain):
            self.features = batched_features.RtsBatchFeatures(domain, self.batch, self.side)
        elif batched_soccer.supports(domain):
            self.features = batched_soccer.SoccerBatchFeatures(domain, self.batch, self.side,
                                                               legal_masks=self.views.masks)
        self.lane_opponents: list[Team | None] = [None] * self.envs
        self.lane_episode: list[int | None] = [None] * self.envs
        self.lane_seed = [0] * self.envs

    # -- set-up ----------------------------------------------------------------------------------
    def _info(self, side: int, opponent: str) -> MatchInfo:
        return MatchInfo(game=self.game.name, rules=self.game.rules_id, scenario=self.scenario, config=self.config,
                         team=side, units=self.units[side], num_actions=self.game.num_actions(self.config),
                         action_names=self.game.action_names(self.config), opponent=opponent)

    def _lane_learner(self) -> DistributedLearner:
        """A learner for one lane that shares the learner's weight arrays (updated in place)."""
        lane = DistributedLearner(self.learner.kind, self.learner.config)
        lane.weights = self.learner.weights
        lane.game, lane.team_size = self.learner.game, self.learner.team_size
        return lane

    def _start(self, lane: int, episode: int, seed: int) -> None:
        """Lane `lane` starts episode `episode`, the match of `seed`."""
        state = self.game.initial_state(self.batch.lane_config(lane), seed)
        self.batch.load_lane(lane, state)
        self.batch.seeds[lane] = seed
        self.batch.keys[lane] = philox_key(seed)
        self.lane_episode[lane], self.lane_seed[lane] = episode, seed
        learner = self.lanes[lane]
        learner.training = self.training
        learner.episode = episode
        learner.network, learner.decisions, learner.messages = Network(), 0, 0
        # The seeds the match loop gives each side of a match of `seed`.
        learner.reset(self._info(self.side, self.opponent), derive_seed(seed, 1 + self.side))
        if self.features is not None:
            learner.domain = _GivenDecisions(learner.domain)
        if self._batched_opponent is None:
            team = make_team(self.opponent, self.game.name)
            team.reset(self._info(self.opponent_side, self.learner_name), derive_seed(seed, 1 + self.opponent_side))
            self.lane_opponents[lane] = team

    # -- playing ---------------------------------------------------------------------------------
    def play(self, episodes: Sequence[tuple[int, int]]) -> list[EpisodeResult]:
        """Train on `episodes` ((index, seed) pairs, started in this order); their results in the same order."""
        queue = list(episodes)[::-1]
        for lane in range(self.envs):
            if queue:
                self._start(lane, *queue.pop())
            else:
                self.lane_episode[lane] = None
                self.batch.winner[lane] = -1  # an idle lane is a finished match: the batch skips it
        results: dict[int, EpisodeResult] = {}
        joint = np.full((self.envs, self.batch.num_units), NOOP, dtype=np.int64)
        while any(e is not None for e in self.lane_episode):
            playing = [lane for lane, e in enumerate(self.lane_episode) if e is not None]
            joint[:] = NOOP
            self._act(playing, joint)
            step = self.batch.step(joint)
            ended, team_rewards = step.ended.tolist(), step.rewards[:, self.side].tolist()
            for lane in playing:
                done = ended[lane]
                self.lanes[lane].reward(team_rewards[lane], step.local_rewards[lane, self._own], done)
                team = self.lane_opponents[lane]
                if team is not None and team.learns:
                    team.reward(float(step.rewards[lane, self.opponent_side]), step.local_rewards[lane, self._foe], done)
                if done:
                    finished = self._finish(lane, step)
                    results[finished.episode] = finished
                    if queue:
                        self._start(lane, *queue.pop())
        return [results[index] for index, _ in episodes]

    def evaluate(self, seeds: Sequence[int]) -> list[EpisodeResult]:
        """The learner's greedy matches of `seeds` (no exploration, no learning: the weights as
        they stand, not written), the learner as this trainer's side; their results in the order
        of `seeds`, each the match that the match loop plays of its seed."""
        for lane in self.lanes:  # the learner's weights now, should they have been replaced since
            lane.weights = self.learner.weights
        self.training = False
        try:
            return self.play(list(enumerate(seeds)))
        finally:
            self.training = True

    def _act(self, playing: list[int], joint: np.ndarray) -> None:
        """Every playing lane's joint action: the learners in lane order, then the opponents."""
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
                observation = read_only_observation(self.views.observe(lane, side))
                joint[lane, self._own] = _sanitized(self.lanes[lane].act(observation), own_units, side)
        if self._batched_opponent is not None:
            joint[:, self._foe] = self._batched_opponent(self.batch)
            return
        foe_units = self.units[self.opponent_side]
        for lane in playing:
            team = self.lane_opponents[lane]
            assert team is not None
            observation = read_only_observation(self.views.observe(lane, self.opponent_side))
            joint[lane, self._foe] = _sanitized(team.act(observation), foe_units, self.opponent_side)

    def _finish(self, lane: int, step: Any) -> EpisodeResult:
        winner = int(step.winner[lane])
        score = (int(step.score[lane, 0]), int(step.score[lane, 1]))
        ticks = int(self.batch.tick[lane])
        teams = [self.learner_name, self.opponent] if self.side == 0 else [self.opponent, self.learner_name]
        outcome = {"game": self.game.name, "rules": self.game.rules_id, "scenario": self.scenario,
                   "teams": teams, "seed": self.lane_seed[lane],
                   "winner": None if winner < 0 else winner, "score": list(score), "ticks": ticks,
                   "end_reason": self.batch.REASONS[int(step.reason[lane])]}
        learner = self.lanes[lane]
        learner.end(outcome)
        messages = self._count_messages(learner)
        team = self.lane_opponents[lane]
        if team is not None:
            team.end(outcome)
            team.close()
            self.lane_opponents[lane] = None
        episode = self.lane_episode[lane]
        assert episode is not None
        self.lane_episode[lane] = None
        if self.training:
            self.learner.episode = max(self.learner.episode, episode)
        if self.side == 1:  # seen from the learner
            score, winner = (score[1], score[0]), (1 - winner if winner >= 0 else winner)
        return EpisodeResult(episode, self.lane_seed[lane], score, None if winner < 0 else winner, ticks,
                                        messages)

    def _count_messages(self, lane: DistributedLearner) -> int:
        """Add a finished lane's messages and decisions to the learner's (as its own matches add them)."""
        network = self.learner.network
        network.total += lane.network.total
        network.by_kind.update(lane.network.by_kind)
        self.learner.decisions += lane.decisions
        self.learner.messages = network.total
        return lane.network.total
