"""Batched training: one learner trains over B lanes of a game's batched engine at once.

`BatchedTrainer.play` plays a list of training episodes (index, seed), B at a time: lane b starts
with the b-th episode, and a lane whose match ends takes the next episode not yet started, so the
lanes finish at different ticks and every episode is the match the single engine plays from its
seed.  Every lane has its own `LinearLearner` that shares the one learner's weight arrays and
keeps its own episode state (the pending step, the top level's choice, eligibility traces and
the generator the match's seed gives it).

A tick, on the batched path (the RTS or soccer features over the batch, a centralized learner that
selects by max-plus: more than 5 agents, as CGRL's 10 marines or soccer's 8 players;
`BatchedTrainer.batched_selection`; soccer's decisions in the path's arrays through
`batched_soccer_maxplus.SoccerMaxplusFeatures`):

1. in lane order, each lane's top level keeps or chooses its constraint switches and makes its
   SMDP update (as `LinearLearner._top_level`; a team-level one by `_team_top_level`, the same
   arithmetic with one `np.vecdot` per decision);
2. every lane's payoffs come from the bottom level's weights as they stand at the start of the
   tick (two products over the batch with relational weights; compiled, the pair payoffs come
   from the features' edge kernel, which rounds them as numpy's product and never builds the pair
   features: `RtsBatchFeatures.decisions` with the pair weights, `BatchedTrainer.fused`), every
   lane's coordination problem is built at once from the features' constraint arrays
   (`batched_selection.build_problems`, on each lane's coordination graph with the pairs of its
   pair constraints in force: `problem_graph`), and the lanes that do not explore are solved in one
   compiled max-plus call (`batched_selection.solve_batch`), each exactly as
   `selection.solve_maxplus` solves it, with the lane's own draws; the exploring lanes sample their
   feasible sets in another (`batched_explore.sample_batch`, draw for draw as `selection.sample_feasible`);
   a lane with no feasible joint action tries the unary constraints alone, then none, as
   `LinearLearner._choose_joint`;
3. each lane's SARSA update of its previous step: the TD errors from the weights as they stand
   before this tick's updates, the updates applied in lane order (`_learn_batched`, for
   one-step SARSA on the team reward with relational weights, its sums and products over the
   lanes rounded as each lane's own: `batched_sarsa`; `LinearLearner._learn` lane by lane
   otherwise).

Soccer's four players (a centralized learner selecting by exact elimination, team-level switches,
relational weights; `BatchedTrainer.soccer_selection`) take the same three steps with their own
kernels (`_act_soccer`): every lane's decision from `batched_soccer.SoccerBatchFeatures`, then
in one kernel call (`batched_soccer.select_batch`) every lane's exploration draw and either
`selection.solve_exact` with its tie-breaks or `selection.sample_feasible`, each lane's draws
made from its own generator through numpy's ctypes interface to it; a lane whose switched-on
constraints do not hold together goes on to the next levels alone; the SARSA updates as in
`_learn_batched` (`_learn_soccer`, the norms and the in-order updates over the batch).

So with B > 1 a lane acts and learns on the bottom-level weights of the start of the tick, not
on those lanes 0..b-1 have just updated (as A2C-style vectorised training does); each lane's own
draws come from its own generator in the order the learner makes them, so a run is a function
of (seed, B).  With B = 1 it is exactly the per-lane loop of `ai.learners.train` (the match
loop, one match at a time): the same weights and episodes after N episodes (a test).  On the
other path (aiming, the `random` library, soccer's four players with per-agent switches, its eight
selecting by exact elimination) the lanes act and learn one after the other, lane b with the weights lanes 0..b-1 have just
updated, also a function of (seed, B).

Features: the RTS domain's decisions come for all lanes at once from the batch's arrays
(`ai.learners.batched_features`, equal to `RtsDomain.decide`; without aiming and with the
`narrowing` or `v1` library), and the soccer domain's too (`ai.learners.batched_soccer`, equal to
`SoccerDomain.decide`; without the tactic features, either library); otherwise each lane's domain
decides from the lane's observation, built from the batch's arrays (`LaneViews`, equal to the
game's `observe`).  Where a batched tick's time goes is in bench/README.md.

Opponents: `BATCHED_OPPONENTS` act over the whole batch (the RTS `aggressive` by
`batched_opponents.rts_aggressive`, soccer's by `batched_soccer.aggressive_actions`, each tested equal
to the team; `noop`); any other team spec is one team
object per lane, built afresh for each episode and called lane by lane with the single engine's
observation, as in a match.

Greedy matches (`BatchedTrainer.evaluate`): the lanes play the learner's weights as they stand,
without exploring or learning, as the evaluation and selection matches of a run do; the lanes are
then independent, and each lane's result (winner, score, ticks) is the one the match loop gives
the same match (`ai.learners.train.BatchedMatches` plays a batched run's curve points so).  A
trainer's lanes all play the learner on one side (`side`: 0 for training, as `ai.learners.train`
trains; 1 too for evaluation), with the features built for that side and the opponent on the other.

The learners supported are the centralized ones, with any `LearnerConfig`; the distributed learners
(`DistributedLearner`: per-agent weights, neighbour messages) train over lanes in
`ai.learners.batched_distributed`.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np

from ai.learners import (batched_explore, batched_features, batched_opponents, batched_sarsa, batched_selection,
                         batched_soccer, selection)
from ai.learners.batched_soccer_maxplus import SoccerMaxplusFeatures
from ai.learners.config import LEARNERS
from ai.learners.domain import ConstraintInstance, Decision, game_actions, joint_features
from ai.learners.linear import LinearLearner, problem_from
from ai.registry import make_team
from ai.team import MatchInfo, Team
from arena.games import NOOP, get_game, kit_of
from arena.games.base import ArenaError
from arena.games.batch import BatchGame, philox_key
from arena.games.rts.batch import RtsBatch
from arena.games.soccer.batch import SoccerBatch
from arena.match.actions import MAX_ACTION, MalformedReply, read_only_observation, sanitize_actions
from arena.seeding import derive_seed

BATCHED_LEARNERS = LEARNERS
"""The learners that train over lanes: the centralized ones here, the distributed ones in
`ai.learners.batched_distributed` (`batched_trainer` builds the trainer that fits)."""
BATCHED_OPPONENTS = {"rts": ("aggressive", "noop"), "soccer": ("aggressive", "noop")}
"""Per game, the opponent specs that act over the whole batch; any other spec plays lane by lane."""


_UNREAD = np.zeros(0)
"""The units' rewards handed to a learner of the team reward (which never reads them)."""


def combined_step_cap(alpha: float, lanes: int) -> float:
    """The factor on each lane's normalised SARSA step when `lanes` lanes update from the same
    weights in one tick.  Their steps add up (alpha * lanes of one lane's, for like features), and
    past one whole normalised step the weights diverge, so the sum is capped there; with
    alpha * lanes <= 1, and so always with one lane, the steps stay as the per-lane loop makes them."""
    return 1.0 if alpha * lanes <= 1.0 else 1.0 / (alpha * lanes)


def check_envs(envs: Any, learner: str) -> int:
    """`envs` as a lane count, or a one-line `ArenaError` for a bad count or an unsupported learner."""
    if isinstance(envs, bool) or not isinstance(envs, (int, np.integer)) or envs < 1:
        raise ArenaError(f"envs must be an integer >= 1, got {envs!r}")
    if learner not in BATCHED_LEARNERS:
        raise ArenaError(f"unknown learner {learner!r} with --envs (it trains: {', '.join(BATCHED_LEARNERS)})")
    return int(envs)


@dataclass
class EpisodeResult:
    """One episode's outcome, seen from the learner: `score[0]` is the learner's, `winner` 0 the
    learner (whichever side it played)."""

    episode: int
    seed: int
    score: tuple[int, int]
    winner: int | None
    ticks: int
    messages: int = 0
    """The messages the learner's agents exchanged (a distributed learner's; 0 for the others)."""


class LaneTrainer(ABC):
    """What every batched trainer shares: `learner` (trained in place) against `opponent` on
    `envs` lanes of `game`'s batched engine, one learner object per lane sharing the learner's
    weight arrays, the episodes queued onto the lanes as lanes finish (`play`), greedy matches
    (`evaluate`), the opponents, and each episode's result.  A subclass chooses the learners'
    joint actions (`_act`) and may hook a lane's start (`_reset_lane`), its reward (`_reward`) and
    its messages (`_episode_messages`)."""

    def __init__(self, game: str, scenario: str, learner: LinearLearner, opponent: str, envs: int,
                 overrides: dict[str, Any] | None = None, learner_name: str = "", side: int = 0):
        self.envs = check_envs(envs, learner.kind)
        if side not in (0, 1):
            raise ArenaError(f"the learner's side must be 0 or 1, got {side!r}")
        self.side, self.opponent_side = side, 1 - side
        """The learner's team in every lane (training plays it as team 0, as `ai.learners.train` does)."""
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
        self.units = [tuple(self.game.team_units(self.config, side).tolist()) for side in (0, 1)]
        self._own = np.asarray(self.units[self.side], dtype=np.int64)
        self._foe = np.asarray(self.units[self.opponent_side], dtype=np.int64)
        self._batched_opponent = _batched_opponent(self.game.name, opponent, self.opponent_side)
        if self._batched_opponent is None:
            make_team(opponent, self.game.name)  # a bad spec fails now, in one line, not mid-run
        # The weights exist before any lane copies them (an untrained learner creates them at its
        # first reset, as in a match), and the learner has its domain for `save`.
        learner.reset(self._info(self.side, opponent), 0)
        self.lanes = [self._lane_learner() for _ in range(self.envs)]
        self.views = LaneViews(self.batch)
        self.features: Any = None
        """The learner's decisions over the batch (`batched_features.RtsBatchFeatures` or
        `batched_soccer.SoccerBatchFeatures`, set by the subclass), or None: each lane's domain
        decides from its observation."""
        self.lane_opponents: list[Team | None] = [None] * self.envs
        self.lane_episode: list[int | None] = [None] * self.envs
        self.lane_seed = [0] * self.envs

    # -- set-up ----------------------------------------------------------------------------------
    def _info(self, side: int, opponent: str) -> MatchInfo:
        return MatchInfo(game=self.game.name, rules=self.game.rules_id, scenario=self.scenario, config=self.config,
                         team=side, units=self.units[side], num_actions=self.game.num_actions(self.config),
                         action_names=self.game.action_names(self.config), opponent=opponent)

    def _lane_learner(self) -> LinearLearner:
        """A learner for one lane, of the learner's class, that shares its weight arrays (updated in place)."""
        lane = type(self.learner)(self.learner.kind, self.learner.config)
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
        self._reset_lane(learner)
        # The seeds the match loop gives each side of a match of `seed`.
        learner.reset(self._info(self.side, self.opponent), derive_seed(seed, 1 + self.side))
        if self.features is not None:
            learner.domain = _GivenDecisions(learner.domain)
        if self._batched_opponent is None:
            team = make_team(self.opponent, self.game.name)
            team.reset(self._info(self.opponent_side, self.learner_name), derive_seed(seed, 1 + self.opponent_side))
            self.lane_opponents[lane] = team

    def _reset_lane(self, learner: LinearLearner) -> None:
        """A lane's learner before its episode's reset (nothing here)."""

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
            self._act_opponents(playing, joint)
            step = self.batch.step(joint)
            ended, team_rewards = step.ended.tolist(), step.rewards[:, self.side].tolist()
            for lane in playing:
                done = ended[lane]
                self._reward(lane, team_rewards[lane], step, done)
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
        of `seeds`, each the match that the match loop plays of its seed (`ai.learners.train.Matches`;
        tests/ai/test_batched_evaluation.py)."""
        for lane in self.lanes:  # the learner's weights now, should they have been replaced since
            lane.weights = self.learner.weights
        self.training = False
        try:
            return self.play(list(enumerate(seeds)))
        finally:
            self.training = True

    @abstractmethod
    def _act(self, playing: list[int], joint: np.ndarray) -> None:
        """The learner's joint action in every playing lane, written into `joint`."""

    def _act_opponents(self, playing: list[int], joint: np.ndarray) -> None:
        """The opponent's joint action in every playing lane: over the batch, or team by team."""
        if self._batched_opponent is not None:
            joint[:, self._foe] = self._batched_opponent(self.batch)
            return
        for lane in playing:
            team = self.lane_opponents[lane]
            assert team is not None
            joint[lane, self._foe] = _sanitized(team.act(self._observe(lane, self.opponent_side)),
                                                self.units[self.opponent_side], self.opponent_side)

    def _reward(self, lane: int, team_reward: float, step: Any, done: bool) -> None:
        """Hand lane `lane`'s learner its reward of the tick (its units' rewards too)."""
        self.lanes[lane].reward(team_reward, step.local_rewards[lane, self._own], done)

    def _observe(self, lane: int, side: int) -> dict[str, Any]:
        """The observation the match loop gives `side` in `lane`'s current state."""
        return read_only_observation(self.views.observe(lane, side))

    def _finish(self, lane: int, step: Any) -> EpisodeResult:
        winner = int(step.winner[lane])
        score = (int(step.score[lane, 0]), int(step.score[lane, 1]))
        ticks = int(self.batch.tick[lane])
        teams = [self.learner_name, self.opponent] if self.side == 0 else [self.opponent, self.learner_name]
        outcome = {"game": self.game.name, "rules": self.game.rules_id, "scenario": self.scenario,
                   "teams": teams, "seed": self.lane_seed[lane],
                   "winner": None if winner < 0 else winner, "score": list(score), "ticks": ticks,
                   "end_reason": self.batch.REASONS[int(step.reason[lane])]}
        self.lanes[lane].end(outcome)
        messages = self._episode_messages(self.lanes[lane])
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
        return EpisodeResult(episode, self.lane_seed[lane], score, None if winner < 0 else winner, ticks, messages)

    def _episode_messages(self, learner: LinearLearner) -> int:
        """The messages a finished lane's learner sent in its episode (a centralized learner sends none)."""
        return 0


class BatchedTrainer(LaneTrainer):
    """Plays training episodes of `learner` (a centralized `LinearLearner`, trained in place)
    against `opponent` on `envs` lanes of `game`'s batched engine (`play`), or its greedy matches
    (`evaluate`), the learner as team `side` in every lane; see the module's docs."""

    def __init__(self, game: str, scenario: str, learner: LinearLearner, opponent: str, envs: int,
                 overrides: dict[str, Any] | None = None, learner_name: str = "", side: int = 0):
        if type(learner) is not LinearLearner:
            raise ArenaError(f"the batched trainer trains a centralized LinearLearner, not {type(learner).__name__}")
        super().__init__(game, scenario, learner, opponent, envs, overrides, learner_name, side)
        domain = learner.domain  # as the learner's reset built it, with every option of its config
        config = learner.config
        rts = batched_features.supports(domain)
        self.batched_selection = (learner.kind in ("cg", "unary", "cgrl") and (rts or batched_soccer.supports(domain))
                                  and (config.selection == "maxplus"
                                       or (config.selection == "auto" and learner.team_size > 5)))
        """Whether the learners' joint actions come from one max-plus kernel call per tick over the
        features' rule tables (`_act_batched`: the RTS's, or soccer's through `SoccerMaxplusFeatures`)."""
        self.relational = learner.weights is not None and learner.weights["unary"].ndim == learner.weights["pair"].ndim == 1
        """Whether one weight per feature serves every agent and edge (the payoffs are then two products over the batch)."""
        self.batched_sarsa = (self.batched_selection and self.relational and config.reward == "team"
                              and config.trace_lambda == 0.0)
        """Whether the bottom level's SARSA updates of all lanes are made together (`_learn_batched`)."""
        self.features = (batched_features.RtsBatchFeatures(domain, self.batch, self.side,
                                                           instances=not self.batched_selection)
                         if rts else self._soccer_features(domain))
        self.fused = (self.batched_sarsa and isinstance(self.features, batched_features.RtsBatchFeatures)
                      and self.features.fuses(self.learner.weights["pair"] if self.learner.weights else None))
        """Whether the RTS pair payoffs come from the features' kernel (the pair features are never
        built: `RtsBatchFeatures.decisions`; each chosen action pair's from `chosen_pair`)."""
        self.soccer_selection = (isinstance(self.features, batched_soccer.SoccerBatchFeatures)
                                 and learner.kind in ("cg", "unary", "cgrl") and self.relational
                                 and self.features.complete_graphs and not learner.per_agent_top
                                 and config.selection in ("auto", "exact"))
        """Whether soccer's four players select by one exact-elimination kernel call per tick (`_act_soccer`)."""
        self.soccer_sarsa = self.soccer_selection and config.reward == "team" and config.trace_lambda == 0.0
        """Whether soccer's SARSA updates of all lanes are made together (`_learn_soccer`)."""

    # -- set-up ----------------------------------------------------------------------------------
    def _soccer_features(self, domain: Any) -> batched_soccer.SoccerBatchFeatures | SoccerMaxplusFeatures | None:
        """The soccer domain's features over the batch (sharing the lane views' legal masks; in the
        max-plus path's arrays on the batched path), or None."""
        if not batched_soccer.supports(domain):
            return None
        features = batched_soccer.SoccerBatchFeatures(domain, self.batch, self.side, legal_masks=self.views.masks)
        return SoccerMaxplusFeatures(features) if self.batched_selection else features

    def _reward(self, lane: int, team_reward: float, step: Any, done: bool) -> None:
        learner = self.lanes[lane]
        if done and self.fused:
            _with_chosen_pair_features(learner)
        # (the units' rewards are read by a learner of local rewards only)
        unit_rewards = step.local_rewards[lane, self._own] if learner.local_reward else _UNREAD
        learner.reward(team_reward, unit_rewards, done)

    # -- playing ---------------------------------------------------------------------------------
    def _act(self, playing: list[int], joint: np.ndarray) -> None:
        """Every playing lane's joint action of the learner, over the batch or in lane order."""
        self.views.new_tick()
        if self.features is not None and self.batched_selection:
            weights = self.learner.weights
            if self.fused and weights is not None:
                decisions = self.features.decisions(playing, pair_weights=weights["pair"])
            else:
                decisions = self.features.decisions(playing)
            self._act_batched(playing, decisions, joint)
        elif self.soccer_selection:
            self._act_soccer(playing, joint)
        elif self.features is not None:
            for lane, decision in zip(playing, self.features.decisions(playing)):
                learner = self.lanes[lane]
                learner.domain.given = decision
                joint[lane, self._own] = _sanitized(learner.act({}), self.units[self.side], self.side)
        else:
            for lane in playing:
                observation = self._observe(lane, self.side)
                joint[lane, self._own] = _sanitized(self.lanes[lane].act(observation), self.units[self.side],
                                                    self.side)

    def _act_batched(self, playing: list[int], decisions: list[Decision], joint: np.ndarray) -> None:
        """The learners' joint actions, every lane's problem built at once and solved in one max-plus
        kernel call (see the module's docs): each lane as `LinearLearner.act`, its draws from its own
        generator in the same order."""
        features = self.features
        assert features is not None and features.unary_rules is not None
        kind, config = self.learner.kind, self.learner.config
        iterations, min_choices = config.maxplus_iterations, self.lanes[playing[0]].domain.min_choices
        constraint_types = len(features.domain.constraint_names)
        team = len(self._own)
        on = np.zeros((len(playing), team, constraint_types), dtype=bool)
        team_switches: list[tuple[int, list[int], list[bool]]] = []  # (lane, constraint types, on)
        allowed = self.learner.allowed_constraints()
        edge_start = np.zeros(len(playing) + 1, dtype=np.int64)
        edge_start[1:] = np.cumsum([len(d.edges) for d in decisions])
        edges = np.concatenate([d.edges for d in decisions]).astype(np.int64).reshape(-1, 2)
        starts = edge_start.tolist()
        weights = self.learner.weights
        assert weights is not None
        # Every lane's payoffs in two products, bit-equal to each lane's own `decision.unary @ w`
        # (matmul treats every row alike; tests/ai/test_batched.py checks it, the B = 1 test needs it).
        if self.relational:
            q_unary = features.unary @ weights["unary"]
            q_unary[~features.grounded] = 0.0
            q_pair = features.q_pair if self.fused and features.q_pair is not None else features.pair @ weights["pair"]
        choices: list[_LaneChoice] = []
        for k, (lane, decision) in enumerate(zip(playing, decisions)):
            learner = self.lanes[lane]
            epsilon = learner.config.epsilon_at(learner.episode) if learner.training else 0.0
            switches = (None if kind not in ("unary", "cgrl")
                        else learner._top_level(decision) if learner.per_agent_top
                        else _team_top_level(learner, decision, allowed))
            if isinstance(switches, np.ndarray):
                on[k] = switches
            elif switches:
                team_switches.append((k, list(switches), list(switches.values())))
            if self.relational:
                choices.append(_LaneChoice(lane, learner, decision, epsilon, switches, q_unary[k],
                                           q_pair[starts[k]:starts[k + 1]]))
                continue
            lane_pair = (learner._pair_values(decision) if len(decision.edges)
                         else np.zeros((0,) + decision.pair.shape[1:3]))
            choices.append(_LaneChoice(lane, learner, decision, epsilon, switches, learner._unary_values(decision),
                                       lane_pair))
        if team_switches:  # a team's switch holds for each of its agents
            rows, types, values = (np.array(column) for column in zip(*team_switches))
            on[rows[:, None], :, types] = values[:, :, None]
        if not self.relational:
            q_pair = np.concatenate([c.q_pair for c in choices])
            q_unary = np.stack([c.q_unary for c in choices])
        applies, allowed, rule_cc = features.unary_rules
        rules = (applies & features.grounded[:, None, None], allowed, rule_cc)
        masks = features.masks
        # A soccer lane's fallback problem is `problem_from`'s, of its instances: the batch's problem
        # has the same max-plus arrays but, past max-plus, not always the same elimination.
        lane_instances = features.constraint_instances if isinstance(features, SoccerMaxplusFeatures) else None
        chosen: dict[int, np.ndarray] = {}
        pending = list(range(len(playing)))
        while pending:
            level = np.array([choice.level for choice in choices])
            pair_on = on & (level == 0)[:, None, None]
            graph_edges, graph_start, graph_payoffs, pair_instances = features.problem_graph(edges, edge_start, q_pair,
                                                                                             pair_on)
            batch = batched_selection.build_problems(masks, q_unary, graph_edges, graph_start, graph_payoffs, rules,
                                                     on & (level <= 1)[:, None, None], pair_instances, pair_on,
                                                     min_choices)
            queued: list[int] = []
            exploring: list[int] = []
            retry: list[int] = []
            for k in pending:
                choice = choices[k]
                if choice.epsilon and choice.learner._rng.random() < choice.epsilon:
                    exploring.append(k)
                else:
                    queued.append(k)
            # The exploring lanes' samples in one call (each lane's draws come from its own generator,
            # after its exploration draw above, as `sample_feasible` makes them).
            sampled = batched_explore.sample_batch(batch, exploring, [choices[k].learner._rng for k in exploring])
            for k, found in zip(exploring, sampled):
                choices[k].settle(found, chosen, retry, k)
            solved = batched_selection.solve_batch(batch, [choices[k].learner._rng for k in queued],
                                                   partial(_queued_problem, batch, queued, choices, lane_instances,
                                                           min_choices), iterations, rows=queued)
            for k, found in zip(queued, solved):
                choices[k].settle(found, chosen, retry, k)
            pending = sorted(retry)
        if self.batched_sarsa:
            self._learn_batched(playing, decisions, chosen, edges, edge_start)
        if not self.batched_sarsa:
            for lane, decision in zip(playing, decisions):
                learner = self.lanes[lane]
                if learner.training:
                    learner._learn(decision, chosen[lane], terminal=False)
        # The batch's features (RTS, soccer) play every action as its own number (no `action_codes`):
        # one check for all lanes.
        actions = np.stack([chosen[lane] for lane in playing])
        if np.abs(actions).max(initial=0) < MAX_ACTION:
            joint[np.ix_(np.asarray(playing, dtype=np.int64), self._own)] = actions
        else:
            for lane, decision in zip(playing, decisions):
                joint[lane, self._own] = _learner_actions(game_actions(decision, chosen[lane]), self.units[self.side], self.side)

    def _learn_batched(self, playing: list[int], decisions: list[Decision], chosen: dict[int, np.ndarray],
                       edges: np.ndarray, edge_start: np.ndarray) -> None:
        """Every training lane's SARSA update of its previous step, as `LinearLearner._learn` makes it
        (one-step, team reward, relational weights): the joint features of this tick gathered for all
        lanes at once, each TD error from the weights as they stand before this tick's updates, and
        the updates applied in lane order.  Every product and sum is taken over the lanes in calls
        that round each lane's as its own would (`batched_sarsa`)."""
        features = self.features
        assert features is not None
        weights = self.learner.weights
        assert weights is not None
        w_unary, w_pair = weights["unary"], weights["pair"]
        count, agents = len(playing), len(self._own)
        joints = np.stack([chosen[lane] for lane in playing])
        unary = features.unary[np.arange(count)[:, None], np.arange(agents)[None, :], joints]      # (L, N, Ku)
        unary[~features.grounded] = 0.0
        lane_of = np.repeat(np.arange(count), np.diff(edge_start))
        xs, ys = joints[lane_of, edges[:, 0]], joints[lane_of, edges[:, 1]]
        pair = features.chosen_pair(xs, ys) if self.fused else features.pair[np.arange(len(edges)), xs, ys]
        # Q(s', a') of every lane, summed as `LinearLearner._q` sums it: the unary part in one
        # product (each lane's (N, Ku) block is multiplied alike), the pair part from one product
        # over all lanes' edges (with one lane: that lane's own product).
        next_q = (unary @ w_unary).sum(axis=1)
        with_edges = np.diff(edge_start) > 0  # (a lane without edges adds no pair part, not even a 0.0)
        next_q[with_edges] += batched_sarsa.row_sums(pair @ w_pair, edge_start)[with_edges]
        # This tick's gradients and step norms (its step's update, next tick, takes them), each
        # lane's `phi.sum(axis=0)` and `g @ g`.
        gradients_unary = unary.sum(axis=1)                                           # (L, Ku)
        gradients_pair = batched_sarsa.segment_sums(pair, edge_start)                 # (L, Kp)
        norms = batched_sarsa.squared_norms(gradients_unary) + batched_sarsa.squared_norms(gradients_pair) + 1.0
        steps_now = _TickSteps(unary, pair, edge_start, gradients_unary, gradients_pair, norms)
        rows, rewards, previous_steps = self._replace_pending(playing, lambda k: {
            "decision": decisions[k], "joint": chosen[playing[k]], "phi": (unary[k], pair[edge_start[k]:edge_start[k + 1]]),
            "gradient": (gradients_unary[k], gradients_pair[k], float(norms[k])), "made": (steps_now, k)})
        if not rows:
            return
        # Q(s, a) of every previous step from the weights before this tick's updates, as `_q` sums it.
        value, step_unary, step_pair, step_norms = _pending_values(previous_steps, w_unary, w_pair)
        gamma, alpha = self.learner.config.gamma, self.learner.config.alpha
        delta = np.array(rewards) + gamma * next_q[rows] - value
        steps = alpha * delta / step_norms * combined_step_cap(alpha, len(rows))
        for k, g_unary, g_pair in zip(rows, step_unary, step_pair):
            self.lanes[playing[k]]._traces = {"unary": g_unary, "pair": g_pair}
        batched_sarsa.apply_steps(w_unary, steps, step_unary)
        batched_sarsa.apply_steps(w_pair, steps, step_pair)

    def _replace_pending(self, playing: list[int], step_of: Callable[[int], dict[str, Any]],
                         ) -> tuple[list[int], list[float], list[dict[str, Any]]]:
        """Each training lane's pending step replaced by this tick's (`step_of(k)` for lane
        ``playing[k]``), its reward since then taken (the team's: units' rewards are never read);
        the rows k of the lanes that had a previous step to learn, their rewards and those steps."""
        rows: list[int] = []
        rewards: list[float] = []
        previous_steps: list[dict[str, Any]] = []
        for k, lane in enumerate(playing):
            learner = self.lanes[lane]
            if not learner.training:
                continue
            previous = learner._pending
            reward, learner._reward = learner._reward, 0.0
            learner._pending = step_of(k)
            if previous is not None:
                rows.append(k)
                rewards.append(reward)
                previous_steps.append(previous)
        return rows, rewards, previous_steps

    def _act_soccer(self, playing: list[int], joint: np.ndarray) -> None:
        """Soccer's joint actions (four players, exact elimination): every lane as `LinearLearner.act`
        makes it, its draws from its own generator in the same order: every lane's exploration
        draw, exact elimination or exploration's sampling in one kernel call
        (`batched_soccer.select_batch`); a lane whose switched-on constraints do not hold together
        goes on to the next constraint levels alone (`_choose_lane`)."""
        features = self.features
        assert isinstance(features, batched_soccer.SoccerBatchFeatures)
        decisions = features.decisions(playing, instances=False)  # (made for the lanes that choose alone)
        weights = self.learner.weights
        assert weights is not None
        kind = self.learner.kind
        count, types = len(playing), len(features.domain.constraint_names)
        switched: list[Any] = []
        epsilons = np.zeros(count)
        switch_lane: list[int] = []  # every (lane, constraint type, on) of the team switches, flat
        switch_type: list[int] = []
        switch_on: list[bool] = []
        allowed = self.learner.allowed_constraints()
        for k, lane in enumerate(playing):
            learner = self.lanes[lane]
            if learner.training:
                epsilons[k] = learner.config.epsilon_at(learner.episode)
            # (a team-level top level: `soccer_selection` excludes per-agent switches)
            switches = _team_top_level(learner, decisions[k], allowed) if kind in ("unary", "cgrl") else None
            switched.append(switches)
            if switches:
                switch_lane.extend([k] * len(switches))
                switch_type.extend(switches)
                switch_on.extend(switches.values())
        on = np.zeros((count, types), dtype=bool)
        on[switch_lane, switch_type] = switch_on
        # Payoffs of all lanes in two products (bit-equal to each lane's own, as in `_act_batched`).
        q_unary = features.unary @ weights["unary"]
        q_pair = batched_soccer.pair_payoffs(features.pair, weights["pair"])  # (every lane's graph is `COMPLETE_EDGES`)
        joints, status, explores = batched_soccer.select_batch(
            features.lane_masks, q_unary, q_pair, on, features.constraint_tables, features.domain.min_choices,
            [self.lanes[lane]._rng for lane in playing], epsilons)
        for k in np.flatnonzero(status == batched_soccer.INFEASIBLE).tolist():
            decisions[k].constraints = features.constraint_instances(k)
            joints[k] = _choose_lane(self.lanes[playing[k]], decisions[k], switched[k], float(epsilons[k]))
        if self.soccer_sarsa:
            self._learn_soccer(playing, decisions, joints)
        else:
            for k, lane in enumerate(playing):
                learner = self.lanes[lane]
                if learner.training:
                    learner._learn(decisions[k], joints[k], terminal=False)
        # Every joint action is one of the learner's own actions (0 .. A-1): written for all lanes at once.
        joint[np.array(playing)[:, None], self._own[None, :]] = joints

    def _learn_soccer(self, playing: list[int], decisions: list[Decision], joints: np.ndarray) -> None:
        """`_learn_batched` for soccer's features (complete graphs of four players): every training
        lane's SARSA update of its previous step (one-step, team reward, relational weights), this
        tick's joint features gathered for all lanes at once, each TD error from the weights as
        they stand before this tick's updates, the updates applied in lane order."""
        features = self.features
        assert isinstance(features, batched_soccer.SoccerBatchFeatures)
        weights = self.learner.weights
        assert weights is not None
        w_unary, w_pair = weights["unary"], weights["pair"]
        count, agents = joints.shape
        edges = batched_soccer.COMPLETE_EDGES
        rows = np.arange(count)[:, None]
        unary = features.unary[rows, np.arange(agents)[None, :], joints]                          # (L, N, Ku)
        pair = features.pair[rows, np.arange(len(edges))[None, :], joints[:, edges[:, 0]], joints[:, edges[:, 1]]]
        # (L, E, Kp); Q(s', a') of every lane summed as `LinearLearner._q` sums it.
        next_q = (unary @ w_unary).sum(axis=1) + (pair @ w_pair).sum(axis=1)
        gamma, alpha = self.learner.config.gamma, self.learner.config.alpha
        # The lanes with a previous step to learn.  Each step keeps where its features are: this
        # call's gathered arrays and its row in them ("phi_of").  (With one-step SARSA a lane's
        # eligibility trace is never read, so it is not kept.)
        learning, rewards, previous_steps = self._replace_pending(playing, lambda k: {
            "decision": decisions[k], "joint": joints[k], "phi_of": (unary, pair, k)})
        if not learning:
            return
        # Every pending step was made by the last call (each playing lane's is replaced every tick).
        sources = [step["phi_of"] for step in previous_steps]
        assert all(source[0] is sources[0][0] for source in sources), "a pending step of an older tick"
        rows = [source[2] for source in sources]
        phi_unary, phi_pair = sources[0][0][rows], sources[0][1][rows]                     # (M, N, Ku), (M, E, Kp)
        value = (phi_unary @ w_unary).sum(axis=1) + (phi_pair @ w_pair).sum(axis=1)
        delta = np.array(rewards) + gamma * next_q[learning] - value
        gradient_unary, gradient_pair = phi_unary.sum(axis=1), phi_pair.sum(axis=1)
        norms = (batched_soccer.row_dots(gradient_unary) + batched_soccer.row_dots(gradient_pair)) + 1.0
        steps = alpha * delta / norms * combined_step_cap(alpha, len(learning))
        batched_soccer.apply_in_order(w_unary, steps, gradient_unary)
        batched_soccer.apply_in_order(w_pair, steps, gradient_pair)

class LaneViews:
    """Each lane's observation, as the game's `observe` of the lane's single-engine state gives it,
    built from the batch's arrays (no state is rebuilt); `new_tick` after every step."""

    def __init__(self, batch: BatchGame[Any, Any]):
        self.batch = batch
        self.game = batch.game
        self.statics = [self.game.initial_state(config, 0).static for config in batch.configs]
        self._masks: np.ndarray | None = None

    def new_tick(self) -> None:
        self._masks = None

    def masks(self) -> np.ndarray:
        """(B, units, actions) the batch's legal masks of this tick (computed once a tick)."""
        if self._masks is None:
            self._masks = self.batch.legal_actions()
        return self._masks

    def observe(self, lane: int, side: int) -> dict[str, Any]:
        self.masks()
        b, config = self.batch, self.batch.lane_config(lane)
        st = self.statics[int(b.scenario[lane])]
        view: dict[str, Any] = {"game": self.game.rules_id, "tick": int(b.tick[lane]), "team": side,
                                "width": config.width, "height": config.height, "unit_team": st.team}
        if isinstance(b, RtsBatch):
            view |= {"unit_type": st.unit_type, "x": b.x[lane].copy(), "y": b.y[lane].copy(), "hp": b.hp[lane].copy(),
                     "max_hp": st.max_hp, "cooldown": b.cooldown[lane].copy(), "alive": b.hp[lane] > 0,
                     "range2": st.range2, "done": bool(b.done[lane])}
            units = np.flatnonzero(st.team == side)
        elif isinstance(b, SoccerBatch):
            view |= {"x": b.x[lane].copy(), "y": b.y[lane].copy(), "ball_holder": int(b.ball_holder[lane]),
                     "score": b.goals[lane].copy(), "goal_rows": st.goal_rows_array, "done": bool(b.done[lane])}
            units = st.units[side]
        else:
            raise ArenaError(f"no lane observations for {self.game.name}'s batched engine")
        view["units"] = units
        view["mask"] = self._masks[lane, units]
        return view


@dataclass
class _LaneChoice:
    """A lane's joint-action choice in progress: its top level's switches, its payoffs (`q_pair` on
    the decision's edges), and the constraint set it is at: all those switched on, then the unary
    ones alone, then none (as `LinearLearner._choose_joint`)."""

    lane: int
    learner: LinearLearner
    decision: Decision
    epsilon: float
    switches: dict[int, bool] | np.ndarray | None
    q_unary: np.ndarray
    q_pair: np.ndarray
    level: int = 0

    def settle(self, found: np.ndarray | None, chosen: dict[int, np.ndarray], retry: list[int], index: int) -> None:
        """Keep a joint action found at this level, or go on to the next level (`retry` gets `index`)."""
        if found is not None:
            chosen[self.lane] = found if found.dtype == np.int64 else np.asarray(found, dtype=np.int64)
            return
        self.level += 1
        if self.level < 3:
            retry.append(index)
        else:
            chosen[self.lane] = np.zeros(len(self.decision.units), dtype=np.int64)


def _queued_problem(batch: batched_selection.ProblemBatch, queued: list[int], choices: list[_LaneChoice],
                    instances: Callable[[int], list[ConstraintInstance]] | None, min_choices: int,
                    r: int) -> selection.CoordinationProblem:
    """The `CoordinationProblem` of the r-th queued lane (for `solve_maxplus`, when it takes over):
    `problem_from`'s, of the lane's constraint instances in force at its level, when `instances`
    (k -> lane k's instances) lists them; else problem k of `batch` rebuilt (the RTS's, whose
    problem graphs are the coordination graphs)."""
    k = queued[r]
    choice = choices[k]
    if instances is None:
        return batched_selection.coordination_problem(batch, k, choice.q_unary, choice.q_pair)
    active = [c for c in instances(k) if LinearLearner._switched_on(c, choice.switches)]
    applied = (active, [c for c in active if c.kind == "unary"], [])[choice.level]
    decision = choice.decision
    return problem_from(decision.mask, choice.q_unary, decision.edges, choice.q_pair, applied, min_choices)


class _GivenDecisions:
    """A lane learner's domain while the batch computes its features: `decide` hands out the
    decision computed for this tick (everything else is the domain's own)."""

    def __init__(self, domain: Any) -> None:
        self.inner = domain
        self.given: Decision | None = None

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def decide(self, observation: dict[str, Any]) -> Decision:
        decision, self.given = self.given, None
        assert decision is not None, "a lane learner acted without the batch's decision"
        return decision


def _choose_lane(learner: LinearLearner, decision: Decision, switches: Any, epsilon: float) -> np.ndarray:
    """`LinearLearner._choose_joint` from its second constraint level on (the unary constraints
    switched on, then none), for a lane whose switched-on constraints do not hold together."""
    q_unary = learner._unary_values(decision)
    q_pair = learner._pair_values(decision) if len(decision.edges) else np.zeros((0,) + decision.pair.shape[1:3])
    active = [c for c in decision.constraints if learner._switched_on(c, switches)]
    for applied in ([c for c in active if c.kind == "unary"], []):
        explore = bool(epsilon and learner._rng.random() < epsilon)
        problem = problem_from(decision.mask, q_unary, decision.edges, q_pair, applied, learner.domain.min_choices)
        found = (selection.sample_feasible(problem, learner._rng) if explore
                 else selection.solve_exact(problem, rng=learner._rng)[0])
        if found is not None:
            return np.asarray(found, dtype=np.int64)
    return np.zeros(len(decision.units), dtype=np.int64)


def _team_top_level(learner: LinearLearner, decision: Decision, allowed: list[int]) -> dict[int, bool]:
    """`learner._top_level(decision)` for a team-level top level (the constraint switches kept for
    `top_period` ticks, then chosen again and the SMDP update made), the same arithmetic and draws:
    each ``top[r] @ decision.top`` from one `np.vecdot` (which takes the same dot product per row)
    instead of one product per constraint type."""
    state = learner._top
    if state is None or state["age"] >= learner.config.top_period:
        weights = learner.weights
        assert weights is not None
        values = np.vecdot(weights["top"], decision.top)                    # (1 + C,) each row's `@`
        # `LinearLearner._choose_switches`:
        greedy = {c: float(values[c + 1]) >= 0 for c in allowed}
        switches = dict(greedy)
        config = learner.config
        flip = config.epsilon_top / max(1, len(greedy)) if learner.training else 0.0
        if switches and learner.training and learner._rng.random() < config.epsilon_top:
            flipped = list(switches)[int(learner._rng.integers(len(switches)))]
            switches[flipped] = not switches[flipped]
        centred = {c: float(on) - ((1.0 - flip) if greedy[c] else flip) for c, on in switches.items()}
        if learner.training and state is not None:  # `LinearLearner._learn_top`, not terminal
            previous_values = np.vecdot(weights["top"], state["decision"].top)
            delta = (state["reward"] + state["discount"] * _top_value(values, centred)
                     - _top_value(previous_values, state["centred"]))
            learner._update_top(state["decision"], state["centred"], delta)
            learner._top_decay = state["discount"] * config.trace_lambda
        state = learner._top = {"decision": decision, "switches": switches, "centred": centred, "age": 0,
                                "reward": 0.0, "discount": 1.0}
    state["age"] += 1
    switched: dict[int, bool] = state["switches"]
    return switched


def _top_value(values: np.ndarray, centred: dict[int, float]) -> float:
    """`LinearLearner._top_value` from the rows' products `values` (``top[r] @ decision.top``)."""
    return float(values[0] + sum(x * values[c + 1] for c, x in centred.items()))


def _with_chosen_pair_features(learner: LinearLearner) -> None:
    """Give the decision of a lane's pending step (whose pair features were never built) its chosen
    action pairs' features, for the learner's own last update (`LinearLearner._learn` reads them
    through `joint_features`): each edge's row at every action pair."""
    pending = learner._pending
    if pending is None:
        return
    decision, (_, phi_pair) = pending["decision"], pending["phi"]
    actions = decision.mask.shape[1]
    pending["decision"] = replace(decision, pair=np.broadcast_to(phi_pair[:, None, None, :],
                                                                 (len(phi_pair), actions, actions, phi_pair.shape[1])))


def _step_gradient(phi: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray, float]:
    """A step's gradients and norm from its joint features (as `LinearLearner._bottom_gradient`)."""
    phi_unary, phi_pair = phi
    gradient_unary = phi_unary.sum(axis=0)
    gradient_pair = phi_pair.sum(axis=0)
    return gradient_unary, gradient_pair, float(gradient_unary @ gradient_unary + gradient_pair @ gradient_pair + 1.0)


@dataclass
class _TickSteps:
    """One tick's SARSA steps of all lanes as `_learn_batched` makes them (row k: ``playing[k]``'s):
    the joint features (L, N, Ku) and (E, Kp) (lane k's edges in ``edge_start[k]:edge_start[k+1]``),
    the gradients (L, Ku), (L, Kp) and the step norms (L,)."""

    unary: np.ndarray
    pair: np.ndarray
    edge_start: np.ndarray
    gradients_unary: np.ndarray
    gradients_pair: np.ndarray
    norms: np.ndarray

    def previous_values(self, rows: np.ndarray, w_unary: np.ndarray, w_pair: np.ndarray,
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """`_previous_values` of the steps of `rows`, from these arrays."""
        value = (self.unary[rows] @ w_unary).sum(axis=1)
        counts = np.diff(self.edge_start)[rows]
        for count in np.unique(counts[counts > 0]).tolist():
            group = np.flatnonzero(counts == count)
            edges = self.edge_start[rows[group]][:, None] + np.arange(count)[None, :]
            value[group] += (self.pair[edges] @ w_pair).sum(axis=1)   # each (count, Kp) block as alone
        return value, self.gradients_unary[rows], self.gradients_pair[rows], self.norms[rows]


def _pending_values(steps: list[dict[str, Any]], w_unary: np.ndarray, w_pair: np.ndarray,
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`_previous_values` of the pending `steps`; when the last tick's `_learn_batched` made them
    all, gathered from its arrays' rows (the same values in the same shapes as the steps' own, so
    the same products and sums, without a list of arrays per lane)."""
    made: list[tuple[_TickSteps, int] | None] = [step.get("made") for step in steps]
    before = made[0][0] if made[0] is not None else None
    rows = [m[1] for m in made if m is not None and m[0] is before]
    if before is not None and len(rows) == len(made):
        return before.previous_values(np.array(rows, dtype=np.int64), w_unary, w_pair)
    return _previous_values(steps, w_unary, w_pair)


def _previous_values(steps: list[dict[str, Any]], w_unary: np.ndarray, w_pair: np.ndarray,
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The pending `steps`' Q(s, a) from the weights `w_unary`, `w_pair` (as `LinearLearner._q` sums
    it: the unary part, plus the pair part where there are edges), their gradients (R, Ku), (R, Kp)
    and step norms (R,)."""
    phi = [step.get("phi") or joint_features(step["decision"], step["joint"]) for step in steps]
    value = (np.stack([phi_unary for phi_unary, _ in phi]) @ w_unary).sum(axis=1)
    with_edges = np.array([len(phi_pair) > 0 for _, phi_pair in phi])
    value[with_edges] += batched_sarsa.segment_values([phi_pair for _, phi_pair in phi], w_pair)[with_edges]
    gradients = [step.get("gradient") or _step_gradient(one) for step, one in zip(steps, phi)]
    return (value, np.stack([gradient for gradient, _, _ in gradients]),
            np.stack([gradient for _, gradient, _ in gradients]), np.array([norm for _, _, norm in gradients]))


def _learner_actions(actions: np.ndarray, units: tuple[int, ...], side: int) -> Any:
    """The learner's own actions: an int64 array of one action per unit, as `_sanitized` would give them."""
    if actions.dtype == np.int64 and actions.shape == (len(units),) and np.abs(actions).max(initial=0) < MAX_ACTION:
        return actions
    return _sanitized(actions, units, side)


def _sanitized(reply: Any, units: tuple[int, ...], side: int) -> list[int]:
    """A team's reply as one action per unit, as the match loop reads it (garbage: every unit's no-op)."""
    try:
        return sanitize_actions(reply, units, side, [])
    except MalformedReply:
        return [NOOP] * len(units)


def _noop(batch: Any) -> int:
    return NOOP


def _soccer_aggressive(side: int) -> Any:
    return lambda batch: batched_soccer.aggressive_actions(batch, side)


def _rts_aggressive(side: int) -> Any:
    return lambda batch: batched_opponents.rts_aggressive(batch, side)


_OPPONENT_MAKERS: dict[str, dict[str, Any]] = {  # game -> spec -> maker (of the side); one per BATCHED_OPPONENTS entry
    "rts": {"aggressive": _rts_aggressive, "noop": lambda side: _noop},
    "soccer": {"aggressive": _soccer_aggressive, "noop": lambda side: _noop},
}


def _batched_opponent(game: str, spec: str, side: int) -> Any:
    """The function (batch -> (B, opponent units) actions) of a batched opponent spec playing `side`, or None."""
    make = _OPPONENT_MAKERS.get(game, {}).get(spec)
    return None if make is None else make(side)
