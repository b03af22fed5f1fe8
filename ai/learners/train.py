"""Training a learner against an opponent: episodes, greedy evaluations, checkpoints, resume.

Every episode is a match played through the one match loop (trusted, so without deadlines),
with the learner as team 0 (the thesis's 10 side in 10 v 13).  A run is reproducible, and a run
resumed from its checkpoint continues exactly as if it had never stopped.

Three seed streams of the run's seed keep what is measured apart from what is tuned on
(`run_seeds` lists them): the training episodes (stream 1), the evaluation matches that make the
learning curve (stream 2) and the selection matches that pick `best.npz` (stream 3).  The curve
starts with an evaluation of the untrained policy (episode 0), and evaluation and selection
matches alternate the learner's side (team 0, then team 1): in a scenario whose squads differ
(10 v 13), the learner's squad moves to the other side, so it still commands the same units.

The training episodes' opponents come from a curriculum of leagues (`ai.learners.league`; without
one, every episode plays `opponent`), drawn by a generator of stream 4; evaluation and selection
always play the fixed `opponent`.  `episodes.csv` records each training episode's opponent.

With `imitate`, the run first fits the learner to a teacher's play (`ai.learners.imitation`;
its demonstration matches on stream 5, the fitted start saved as `imitated.npz`), so episode 0
evaluates the imitation.  With ``fine_tune = "search"`` the training episodes are rounds of
paired policy search (`_search`; its noise on stream 6) instead of SARSA updates.

The greedy matches of a run, the search's rounds and the evaluation and selection matches, are
independent of one another (no learning happens in them, and each reseeds the learner), so with
a tournament runner (`train(..., runner=...)`: serial, pool or Ray) they are played as
`GreedyMatchJob`s on its workers, the policy copied into each job, with the results of the
in-process loop.  The SARSA episodes stay in this process, one after the other: each learns
from the weights the one before left (docs/league.md says why).  A batched run (`envs`) trains
on lanes of the game's batched engine (`ai.learners.batched`) and plays its evaluation and
selection matches on lanes too (`BatchedMatches`), with the results of the match loop.
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from ai.learners.config import LEARNERS, LearnerConfig
from ai.learners.distributed import load_learner, make_learner
from ai.learners.league import SELF, Curriculum, LeagueError, LeagueState, Opponent, snapshot_path
from ai.learners.linear import LinearLearner, domain_class
from ai.registry import make_team
from ai.team import Team
from arena.games.base import ArenaError
from arena.match import Match, MatchSetup, TimeBudget
from arena.seeding import derive_seed

CURVE_FIELDS = ("episode", "win_rate", "draw_rate", "score_diff", "score_diff_side0", "score_diff_side1",
                "select_score_diff", "select_win_rate", "mean_reward", "seconds_per_episode", "ticks_per_second",
                "messages_per_tick", "opponents")
"""`score_diff_side0/1`: the evaluation's score difference with the learner as team 0 / team 1;
`select_*`: the selection matches (which pick `best.npz`); `mean_reward`: the score difference
of the training episodes since the previous row; `messages_per_tick`: the messages between
agents of a distributed learner (0 for the others); `opponents`: how many of the training
episodes since the previous row played each opponent (``scripted=3;self=2``)."""

EPISODE_FIELDS = ("episode", "phase", "opponent", "score_diff", "ticks")
"""`episodes.csv`: per training episode (1-based), its curriculum phase (0-based), its opponent
(a team spec, or ``self@E``: the learner's snapshot after E episodes) and its result."""

TRAINING, EVALUATION, SELECTION, LEAGUE, IMITATION, SEARCH = 1, 2, 3, 4, 5, 6
"""The seed streams of a run (see the module's docs)."""


@dataclass
class TrainSetup:
    """One training run."""

    game: str
    scenario: str
    learner: str
    opponent: str
    episodes: int
    seed: int
    out: Path
    eval_every: int = 0
    """Evaluate every this many episodes (0: 20 evaluations over the run)."""
    eval_matches: int = 10
    """Evaluation matches per curve point, sides alternating (0: no evaluation, training only)."""
    max_ticks: int | None = None
    learner_config: LearnerConfig = field(default_factory=LearnerConfig)
    select_matches: int | None = None
    """Selection matches per curve point, which pick `best.npz` (None: as many as `eval_matches`)."""
    curriculum: Curriculum | None = None
    """The training opponents by phase (None: every episode plays `opponent`)."""
    envs: int | None = None
    """Train on this many lanes of the game's batched engine at once (`ai.learners.batched`), and
    play the greedy matches on lanes (`BatchedMatches`); None: one match at a time through the match loop."""
    imitate: str | None = None
    """A teacher's team spec: before training, fit the learner to its play (`ai.learners.imitation`)."""
    imitate_episodes: int = 0
    """Demonstration matches of the teacher against `opponent` (the last fifth held out)."""
    imitate_epochs: int = 5
    """Passes of the imitation fit over the demonstrations."""

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ArenaError(f"unknown learner {self.learner!r} (known: {', '.join(LEARNERS)})")
        if self.episodes < (0 if self.imitate else 1):
            raise ArenaError(f"episodes must be >= {0 if self.imitate else 1}, got {self.episodes}")
        if self.learner_config.top_scope == "agent" and self.learner not in ("unary", "cgrl"):
            raise ArenaError(f"top_scope=agent is for the centralized two-level learners (unary, cgrl), not {self.learner}")
        if self.learner_config.aim_targets and not domain_class(self.game).aims:
            raise ArenaError(f"aim_targets is for games whose units aim, not {self.game}")
        if self.learner_config.tactics and domain_class(self.game).aims and not self.learner_config.aim_targets:
            raise ArenaError("tactics needs aim_targets >= 1 in the RTS (the fire plan's target is an aimed hold)")
        if self.eval_matches < 0:
            raise ArenaError(f"eval_matches must be >= 0, got {self.eval_matches}")
        if self.select_matches is None:
            self.select_matches = self.eval_matches
        if self.select_matches < 0:
            raise ArenaError(f"select_matches must be >= 0, got {self.select_matches}")
        if self.max_ticks is not None and self.max_ticks < 1:
            raise ArenaError(f"max_ticks must be >= 1, got {self.max_ticks}")
        if self.imitate is not None:
            if self.learner not in ("cg", "unary", "cgrl"):
                raise ArenaError(f"--imitate fits the centralized learners cg, unary and cgrl, not {self.learner}")
            if not self.learner_config.relational:
                raise ArenaError("--imitate fits relational (shared) weights: drop --set relational=false")
            if self.imitate_episodes < 2:
                raise ArenaError(f"--imitate-episodes must be >= 2 (the last fifth is held out), got {self.imitate_episodes}")
            if self.imitate_epochs < 1:
                raise ArenaError(f"imitate_epochs must be >= 1, got {self.imitate_epochs}")
            try:
                make_team(self.imitate, _family(self.game))
            except (ArenaError, ValueError) as exc:
                raise ArenaError(f"imitation teacher {self.imitate!r}: {exc}") from None
        elif self.imitate_episodes:
            raise ArenaError("--imitate-episodes needs --imitate TEACHER")
        if self.learner_config.fine_tune == "search":
            per_round = 2 * self.learner_config.search_matches
            if self.learner not in ("cg", "unary", "cgrl") or not self.learner_config.relational:
                raise ArenaError(f"fine_tune=search is for the relational centralized learners cg, unary and cgrl, "
                                 f"not {self.learner}")
            if self.episodes % per_round:
                raise ArenaError(f"with fine_tune=search, episodes must be a multiple of 2 x search_matches = "
                                 f"{per_round}, got {self.episodes}")
            if self.curriculum is not None and self.curriculum.self_play:
                raise ArenaError("fine_tune=search plays a league of fixed opponents: drop self from it")
        if self.eval_every <= 0:
            self.eval_every = max(1, self.episodes // 20)
        if self.envs is not None:
            from ai.learners.batched import check_envs

            self.envs = check_envs(self.envs, self.learner)
            if self.curriculum is not None:
                raise LeagueError("the batched trainer (envs) trains against one opponent, not a league or curriculum")
            if self.learner_config.fine_tune == "search":
                raise ArenaError("fine_tune=search plays its paired rounds one match at a time: drop --envs")
            if self.learner_config.tactics:
                raise ArenaError("the batched trainer (envs) has no tactic features: drop --envs or tactics")
        if self.curriculum is not None:
            if self.curriculum.learner not in (None, self.learner):
                raise LeagueError(f"the curriculum is written for {self.curriculum.learner}, not {self.learner}")
            if self.curriculum.self_play and side_overrides(self.game, self.scenario, 1):
                raise LeagueError(f"self-play needs a scenario whose two squads are alike, not {self.scenario}")
            for spec in self.curriculum.opponents():
                try:
                    make_team(spec, _family(self.game))
                except (ArenaError, ValueError) as exc:
                    raise LeagueError(f"league opponent {spec!r}: {exc}") from None

    @property
    def league(self) -> Curriculum:
        """The curriculum the training episodes draw their opponents from."""
        return self.curriculum or Curriculum.single((Opponent(self.opponent, 1.0),))


class JobRunner(Protocol):
    """What `train` needs of a tournament runner (`arena.tournament.runners.Runner`, which this
    layer does not import): its name, and `run`, which yields the jobs' records as they finish."""

    name: str

    def run(self, jobs: Sequence["GreedyMatchJob"]) -> Iterator[dict[str, Any]]:
        ...


def check_runner(setup: TrainSetup, runner: JobRunner | str | None) -> None:
    """A one-line `ArenaError` when a runner (or a runner's name) is given to a run that has
    nothing to play on it."""
    if runner is None:
        return
    if setup.envs is not None:
        raise ArenaError("--runner plays the greedy matches of the one-match-at-a-time loop; the batched trainer "
                         "(--envs) plays its own: drop one of them")
    if not setup.eval_matches and setup.learner_config.fine_tune != "search":
        raise ArenaError("--runner plays the search's rounds (--set fine_tune=search) and the evaluation matches on its "
                         "workers, and this run has neither (--eval-matches 0); the SARSA episodes stay in this process")


def run_seeds(setup: TrainSetup) -> dict[str, list[int]]:
    """The match seeds of a run by use: training episodes, evaluation and selection matches (and
    the teacher's demonstrations, with imitation)."""
    demonstrations = {"imitation": [derive_seed(setup.seed, IMITATION, k) for k in range(setup.imitate_episodes)]}
    return {**(demonstrations if setup.imitate else {}),"training": [derive_seed(setup.seed, TRAINING, k) for k in range(setup.episodes)],
            "evaluation": [derive_seed(setup.seed, EVALUATION, k) for k in range(setup.eval_matches)],
            "selection": [derive_seed(setup.seed, SELECTION, k) for k in range(setup.select_matches or 0)]}


def side_overrides(game: str, scenario: str, side: int) -> dict[str, Any]:
    """Config overrides that put the learner's squad (the scenario's team 0) on `side`.

    Side 1 of a scenario with two equal teams needs none; where the squads differ (10 v 13), the
    two squads trade their units but keep their spawn boxes."""
    if side == 0:
        return {}
    from arena.games import get_game
    from arena.games.config import config_to_data

    squads = config_to_data(get_game(game).make_config(scenario)).get("squads")
    if not squads or squads[0]["count"] == squads[1]["count"] and squads[0]["unit"] == squads[1]["unit"]:
        return {}
    return {"squads": [{**squads[0], "count": squads[1]["count"], "unit": squads[1]["unit"]},
                       {**squads[1], "count": squads[0]["count"], "unit": squads[0]["unit"]}]}


def _match(setup: TrainSetup, learner: LinearLearner, seed: int, side: int = 0,
           opponent: tuple[str, Team] | None = None) -> dict[str, Any]:
    """One match with the learner as team `side` against `opponent` (name, team; default the
    setup's opponent); its `score` and `winner` are seen from the learner (score[0] is the
    learner's, winner 0 the learner)."""
    overrides = {"max_ticks": setup.max_ticks} if setup.max_ticks else {}
    overrides |= side_overrides(setup.game, setup.scenario, side)
    name, team = opponent or (setup.opponent, make_team(setup.opponent, _family(setup.game)))
    names = (setup.learner, name) if side == 0 else (name, setup.learner)
    teams: list[Any] = [learner, team]
    if side == 1:
        teams.reverse()
    match_setup = MatchSetup(game=setup.game, teams=names, scenario=setup.scenario, seed=seed,
                             overrides=overrides, budget=TimeBudget(enforce=False))
    result = Match(match_setup, teams=teams).run()
    if side == 1:
        result = {**result, "score": list(reversed(result["score"])),
                  "winner": None if result["winner"] is None else 1 - result["winner"]}
    return result


def _family(game: str) -> str:
    from arena.games import get_game

    return get_game(game).name


def evaluate(setup: TrainSetup, learner: LinearLearner, seeds: list[int],
             matches: "Matches | None" = None) -> dict[str, float | None]:
    """Greedy play (no exploration, no learning) on `seeds`, the learner's side alternating
    (match k on side k % 2); a side no match played has the score difference None.  `matches`:
    where the matches are played (default: in this process)."""
    learner.training = False
    games = [Game(seed, k % 2, setup.opponent) for k, seed in enumerate(seeds)]
    return _evaluation(games, (matches or Matches(setup)).play(learner, games, "evaluation"))


def _evaluation(games: Sequence["Game"], results: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """Win and draw rates and score differences (overall and by the learner's side) of played `games`."""
    wins = draws = 0
    diffs: list[list[float]] = [[], []]
    for game, result in zip(games, results):
        wins += result["winner"] == 0
        draws += result["winner"] is None
        diffs[game.side].append(result["score"][0] - result["score"][1])
    n = max(1, len(games))
    side_mean = [sum(d) / len(d) if d else None for d in diffs]
    return {"win_rate": wins / n, "draw_rate": draws / n, "score_diff": sum(diffs[0] + diffs[1]) / n,
            "score_diff_side0": side_mean[0], "score_diff_side1": side_mean[1]}


@dataclass(frozen=True)
class Game:
    """One greedy match of a run: its seed, the learner's side and the opponent's team spec."""

    seed: int
    side: int
    opponent: str


@dataclass(frozen=True)
class Policy:
    """A learner's greedy policy as plain data: what a worker needs to play it as the learner would."""

    kind: str
    config: LearnerConfig
    game: str
    team_size: int
    weights: dict[str, np.ndarray]

    @classmethod
    def of(cls, learner: LinearLearner, **weights: np.ndarray) -> "Policy":
        """`learner`'s policy, with `weights` in place of its own of those names."""
        assert learner.weights is not None
        return cls(learner.kind, learner.config, learner.game, learner.team_size, {**learner.weights, **weights})

    def learner(self) -> LinearLearner:
        """A greedy learner that plays this policy (each match reseeds it, as it does the run's own)."""
        learner = make_learner(self.kind, self.config)
        learner.weights = {key: value.copy() for key, value in self.weights.items()}
        learner.game, learner.team_size, learner.training = self.game, self.team_size, False
        return learner


@dataclass(frozen=True)
class GreedyMatchJob:
    """One greedy match of a training run as a runner's job (`arena.tournament.runners.Job`)."""

    id: str
    out_dir: str
    setup: TrainSetup
    policy: Policy
    game: Game
    watch: bool = False
    """Unused: the runners set it, and a crash of this job's worker has no team to blame."""

    def execute(self) -> dict[str, Any]:
        started, cpu = time.time(), time.process_time()
        try:
            opponent = (self.game.opponent, make_team(self.game.opponent, _family(self.setup.game)))
            result = _match(self.setup, self.policy.learner(), self.game.seed, self.game.side, opponent)
        except Exception as exc:
            import traceback

            record = self.failure(f"{type(exc).__name__}: {exc}", 1)
            record["traceback"] = traceback.format_exc(limit=-3)[-2000:]
            return record
        return {"id": self.id, "failed": None, "attempts": 1, "winner": result["winner"],
                "score": list(result["score"]), "ticks": result["ticks"], "started": started,
                "seconds": time.time() - started, "cpu_seconds": time.process_time() - cpu}

    def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
        return {"id": self.id, "failed": reason, "attempts": attempts}


class Matches:
    """Where a run's greedy matches are played: in this process with the run's own learner
    (`runner` None), or as `GreedyMatchJob`s on a runner's workers, all of a call's at once."""

    def __init__(self, setup: TrainSetup, runner: JobRunner | None = None):
        self.setup, self.runner = setup, runner

    def play(self, learner: LinearLearner, games: Sequence[Game], what: str,
             policies: Sequence[Policy] | None = None) -> list[dict[str, Any]]:
        """Each game's result (``winner``, ``score`` seen from the learner, ``ticks``), in the
        order of `games`; game k plays `policies[k]` (default: the learner's own weights).  A
        match that fails twice on the runner raises `ArenaError`, naming it."""
        learner.training = False
        results: list[dict[str, Any]] = []
        if policies is None and learner.weights is None and games:
            # An untrained learner makes its weights in its first match: that one is played here.
            results.append(self._here(learner, games[0]))
            games = games[1:]
        if policies is None:
            policies = [Policy.of(learner)] * len(games)
        if self.runner is None:
            own = learner.weights
            try:
                for policy, game in zip(policies, games):
                    learner.weights = policy.weights  # greedy play reads the weights and never writes them
                    results.append(self._here(learner, game))
            finally:
                learner.weights = own
            return results
        return results + self._on_runner(self.runner, games, what, policies, first=len(results))

    def _here(self, learner: LinearLearner, game: Game) -> dict[str, Any]:
        opponent = (game.opponent, make_team(game.opponent, _family(self.setup.game)))
        return _match(self.setup, learner, game.seed, game.side, opponent)

    def _on_runner(self, runner: JobRunner, games: Sequence[Game], what: str, policies: Sequence[Policy],
                   first: int) -> list[dict[str, Any]]:
        out_dir = str(Path(self.setup.out).resolve())
        jobs = [GreedyMatchJob(f"{what.replace(' ', '-')}-{first + k + 1}", out_dir, self.setup, policy, game)
                for k, (policy, game) in enumerate(zip(policies, games))]
        by_id = {job.id: k for k, job in enumerate(jobs)}
        records: list[dict[str, Any] | None] = [None] * len(jobs)
        for record in runner.run(jobs):
            k = by_id[record["id"]]
            if record["failed"]:
                game = games[k]
                raise ArenaError(f"{what}: match {first + k + 1} (seed {game.seed}, the learner on side {game.side}, "
                                 f"against {game.opponent}) failed {record['attempts']} times on the {runner.name} "
                                 f"runner: {record['failed']}")
            records[k] = record
        return [record for record in records if record is not None]


class GreedyMatches(Protocol):
    """What `_record` needs of where a run's evaluation and selection matches are played
    (`Matches`, `BatchedMatches`)."""

    def play(self, learner: LinearLearner, games: Sequence[Game], what: str) -> list[dict[str, Any]]:
        ...


EVALUATION_LANES = 64
"""At most this many lanes play a batched run's greedy matches of one side at once (a memory bound:
a call with more games refills its lanes as they finish)."""


class BatchedMatches:
    """A batched run's greedy matches (`setup.envs` set), played over lanes of the game's batched
    engine (`ai.learners.batched.BatchedTrainer.evaluate`): the games of a call with the learner on
    one side and one opponent all at once (up to `lanes`), each with the result `Matches` gives it
    (tests/ai/test_batched_evaluation.py).  A trainer per (side, opponent) is kept between calls."""

    def __init__(self, setup: TrainSetup, lanes: int = EVALUATION_LANES):
        from ai.learners.batched import check_envs

        self.setup, self.lanes = setup, check_envs(lanes, setup.learner)
        self._trainers: dict[tuple[int, str, int], Any] = {}

    def play(self, learner: LinearLearner, games: Sequence[Game], what: str) -> list[dict[str, Any]]:
        """Each game's result (``winner``, ``score`` seen from the learner, ``ticks``), in the
        order of `games`, the learner's weights as they stand (`what` names the call, as in `Matches`)."""
        learner.training = False
        groups: dict[tuple[int, str], list[int]] = {}
        for k, game in enumerate(games):
            groups.setdefault((game.side, game.opponent), []).append(k)
        results: list[dict[str, Any]] = [{} for _ in games]
        for (side, opponent), indices in groups.items():
            trainer = self._trainer(learner, side, opponent, min(self.lanes, len(indices)))
            for k, played in zip(indices, trainer.evaluate([games[k].seed for k in indices])):
                results[k] = {"winner": played.winner, "score": list(played.score), "ticks": played.ticks}
        return results

    def _trainer(self, learner: LinearLearner, side: int, opponent: str, lanes: int) -> Any:
        from ai.learners.batched_distributed import batched_trainer

        key = (side, opponent, lanes)
        trainer = self._trainers.get(key)
        if trainer is None or trainer.learner is not learner:
            overrides = {"max_ticks": self.setup.max_ticks} if self.setup.max_ticks else {}
            overrides |= side_overrides(self.setup.game, self.setup.scenario, side)
            trainer = batched_trainer(self.setup.game, self.setup.scenario, learner, opponent, lanes, overrides,
                                      learner_name=self.setup.learner, side=side)
            self._trainers[key] = trainer
        return trainer


def train(setup: TrainSetup, resume: bool = False, progress: Callable[[int, int, dict[str, Any]], None] | None = None,
          force: bool = False, runner: JobRunner | None = None) -> dict[str, Any]:
    """Run (or resume) a training run; writes in `setup.out`: `team.npz` (the final policy),
    `best.npz` (the policy of the best selection score so far: score difference, then win rate),
    `curve.csv`, `episodes.csv`, `run.json`, `checkpoint.npz` and, with self-play, the snapshot
    pool in `league/`.  A folder that holds a run is only started afresh with `force`.

    With `runner` (left open for the caller to close), the greedy matches (the search's rounds,
    the evaluations and selections) are played on its workers, with the same results."""
    check_runner(setup, runner)
    matches = Matches(setup, runner)
    greedy: GreedyMatches = BatchedMatches(setup) if setup.envs is not None else matches
    out = Path(setup.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint, state_file = out / "checkpoint.npz", out / "run.json"
    curriculum = setup.league
    if resume and not force and checkpoint.exists() and state_file.exists():
        learner = load_learner(checkpoint)
        state = json.loads(state_file.read_text())
        if state["setup"]["learner"] != setup.learner or state["setup"]["game"] != setup.game:
            raise ArenaError(f"{out} holds a run of {state['setup']['learner']} on {state['setup']['game']}")
        if state["setup"].get("curriculum") != _setup_data(setup).get("curriculum"):
            raise LeagueError(f"{out} holds a run with another league or curriculum: resume it with the same one, "
                              "or pass --force to start afresh")
        league = LeagueState.from_data(state["league"]) if "league" in state else _fresh_league(setup)
        _check_pool(setup, out, league)
        # A kill between a checkpoint and the deletion of the snapshots it dropped leaves them
        # behind, and one after a snapshot's save leaves one the checkpoint never named.
        pooled = {snapshot_path(out, episode) for episode in league.pool}
        for stale_snapshot in set((out / "league").glob("self_*.npz")) - pooled:
            stale_snapshot.unlink()
    else:
        if not force and state_file.exists():
            raise ArenaError(f"{out} already holds a run: pass --resume to continue it, --force to overwrite it, "
                             "or choose another --out")
        for stale in ("team.npz", "best.npz", "curve.csv", "episodes.csv"):
            (out / stale).unlink(missing_ok=True)
        for stale_snapshot in (out / "league").glob("self_*.npz"):
            stale_snapshot.unlink()
        learner = make_learner(setup.learner, setup.learner_config, seed=setup.seed)
        league = _fresh_league(setup)
        state = {"setup": _setup_data(setup), "episode": 0, "curve": [], "seconds": 0.0, "ticks": 0,
                 "train_score": 0.0, "episodes": []}
    seeds = run_seeds(setup)
    if setup.imitate and "imitation" not in state:
        state["imitation"] = _imitate(setup, learner, seeds["imitation"])
        learner.save(out / "imitated.npz", extra={"trained": _setup_data(setup), "imitation": state["imitation"]})
        _checkpoint(learner, state, out, 0, _window(), league)
    if not state["curve"] and setup.eval_matches:
        _record(setup, learner, state, seeds, out, 0, _window(), league, greedy)
        if progress:
            progress(0, setup.episodes, state["curve"][-1])
    window = _window(state.get("window"))
    if state["setup"].get("envs") != setup.envs:
        raise ArenaError(f"{out} holds a run with envs={state['setup'].get('envs')}: resume it with the same "
                         "--envs, or pass --force to start afresh")
    if setup.envs is not None:
        window = _train_batched(setup, learner, state, seeds, out, window, league, greedy, progress)
    opponents = _Opponents(setup, out)
    if setup.learner_config.fine_tune == "search":
        _search(setup, learner, state, seeds, out, league, window, matches, progress)
    for episode in range(state["episode"], setup.episodes):
        learner.training = True
        learner.episode = episode
        messages_before = learner.messages
        phase = curriculum.phase_of(episode)
        drawn = league.draw(curriculum.phases[phase])
        result = _match(setup, learner, seeds["training"][episode], opponent=(drawn, opponents.team(drawn)))
        diff = result["score"][0] - result["score"][1]
        window["messages"] += learner.messages - messages_before
        window["ticks"] += result["ticks"]
        window["episodes"] += 1
        window["reward"] += diff
        kind = SELF if drawn.startswith(SELF + "@") else drawn
        window["opponents"][kind] = window["opponents"].get(kind, 0) + 1
        state["train_score"] = state.get("train_score", 0.0) + diff
        done = episode + 1
        state.setdefault("episodes", []).append({"episode": done, "phase": phase, "opponent": drawn,
                                                 "score_diff": diff, "ticks": result["ticks"]})
        snapshot = curriculum.self_play and done % curriculum.snapshot_every == 0 and done < setup.episodes
        dropped: list[int] = []
        if snapshot:
            snapshot_path(out, done).parent.mkdir(exist_ok=True)
            learner.save(snapshot_path(out, done), extra={"snapshot_of": done})
            dropped = league.add_snapshot(done, curriculum.pool_size)
        if done % setup.eval_every == 0 or done == setup.episodes:
            _record(setup, learner, state, seeds, out, done, window, league, matches)
            window = _window()
            if progress and state["curve"]:
                progress(done, setup.episodes, state["curve"][-1])
        elif snapshot:
            _checkpoint(learner, state, out, done, window, league)
        # Deleted only once the checkpoint no longer names them: a kill in between leaves one file too
        # many, which the resume deletes.
        for left in dropped:
            if left:
                snapshot_path(out, left).unlink(missing_ok=True)
    learner.training = False
    learner.save(out / "team.npz", extra={"trained": _setup_data(setup)})
    best = state.get("best") or {}
    played: dict[str, int] = {}
    for row in state.get("episodes", []):
        name = SELF if row["opponent"].startswith(SELF + "@") else row["opponent"]
        played[name] = played.get(name, 0) + 1
    return {"out": str(out), "team": str(out / "team.npz"), "best": str(out / "best.npz") if best else None,
            "best_episode": best.get("episode"), "curve": state["curve"], "weights": learner.weight_count(),
            "seconds": round(state["seconds"], 2), "ticks": state["ticks"],
            "train_score": state["train_score"] / max(1, state["episode"]), "opponents": played,
            "pool": list(league.pool), **{key: state[key] for key in ("imitation", "search") if key in state}}


def _search(setup: TrainSetup, learner: LinearLearner, state: dict[str, Any], seeds: dict[str, list[int]], out: Path,
            league: LeagueState, window: dict[str, Any], matches: Matches,
            progress: Callable[[int, int, dict[str, Any]], None] | None) -> None:
    """Paired policy search (`fine_tune = "search"`), in rounds of 2 x `search_matches` episodes.

    A round perturbs the bottom level's unary weights (the incumbent) by Gaussian noise of
    `search_sigma` times their root mean square (seed stream 6, by round), plays the incumbent and
    the candidate greedily on the same training seeds and drawn opponents (sides alternating),
    and keeps the candidate only if it scores more: wins count 1, draws 0.5, and 0.05 per point
    of score difference breaks ties.  Comparing on the same seeds makes the comparison paired.
    The round's matches are independent: on a runner they are all played at once.
    A kill resumes at the last round's end (the checkpoint)."""
    config = setup.learner_config
    per_round = 2 * config.search_matches
    curriculum = setup.league
    search = state.setdefault("search", {"rounds": 0, "accepted": 0})
    assert learner.weights is not None
    while state["episode"] + per_round <= setup.episodes:
        start = state["episode"]
        rng = np.random.default_rng(derive_seed(setup.seed, SEARCH, search["rounds"]))
        incumbent = learner.weights["unary"].copy()
        nonzero = incumbent[incumbent != 0]
        scale = float(np.sqrt(np.mean(nonzero ** 2))) if len(nonzero) else 1.0
        candidate = incumbent + config.search_sigma * scale * rng.standard_normal(incumbent.shape)
        count = config.search_matches
        round_seeds = seeds["training"][start:start + count]
        phases = [curriculum.phase_of(start + k) for k in range(count)]
        drawn = [league.draw(curriculum.phases[phase]) for phase in phases]
        games = [Game(seed, k % 2, name) for k, (seed, name) in enumerate(zip(round_seeds, drawn))]
        policies = [Policy.of(learner, unary=weights) for weights in (incumbent, candidate) for _ in games]
        results = matches.play(learner, games + games, f"search round {search['rounds'] + 1}", policies)
        points = []
        for offset in (0, count):
            total = 0.0
            for k, (game, result) in enumerate(zip(games, results[offset:offset + count])):
                diff = result["score"][0] - result["score"][1]
                total += (result["winner"] == 0) + 0.5 * (result["winner"] is None) + 0.05 * diff
                window["ticks"] += result["ticks"]
                window["episodes"] += 1
                window["reward"] += diff
                window["opponents"][game.opponent] = window["opponents"].get(game.opponent, 0) + 1
                state["train_score"] = state.get("train_score", 0.0) + diff
                state.setdefault("episodes", []).append({"episode": start + offset + k + 1, "phase": phases[k],
                                                         "opponent": game.opponent, "score_diff": diff,
                                                         "ticks": result["ticks"]})
            points.append(total)
        accepted = points[1] > points[0]
        learner.weights["unary"] = candidate if accepted else incumbent
        search["rounds"] += 1
        search["accepted"] += int(accepted)
        done = start + per_round
        if done // setup.eval_every > start // setup.eval_every or done == setup.episodes:
            _record(setup, learner, state, seeds, out, done, window, league, matches)
            window.clear()
            window.update(_window())
            if progress and state["curve"]:
                progress(done, setup.episodes, state["curve"][-1])
        else:
            _checkpoint(learner, state, out, done, window, league)


def _imitate(setup: TrainSetup, learner: LinearLearner, seeds: list[int]) -> dict[str, Any]:
    """Record the teacher's demonstrations (sides alternating) and fit `learner` to them."""
    from ai.learners.imitation import Recorder, imitate

    recorder = Recorder(make_team(setup.imitate or "", _family(setup.game)), learner)
    wins = 0
    for k, seed in enumerate(seeds):
        wins += _match(setup, recorder, seed, side=k % 2)["winner"] == 0  # type: ignore[arg-type]
    figures = imitate(learner, recorder, setup.imitate_epochs, derive_seed(setup.seed, IMITATION, len(seeds)))
    return {"teacher": setup.imitate, "episodes": len(seeds), "teacher_win_rate": wins / len(seeds), **figures}


def _train_batched(setup: TrainSetup, learner: LinearLearner, state: dict[str, Any], seeds: dict[str, list[int]],
                   out: Path, window: dict[str, Any], league: LeagueState, matches: GreedyMatches,
                   progress: Callable[[int, int, dict[str, Any]], None] | None) -> dict[str, Any]:
    """The training episodes on `setup.envs` lanes of the batched engine, a window of
    `eval_every` episodes at a time, each window ending as in the per-lane loop (evaluation on
    `matches`, checkpoint); returns the open window (none is left open: every window is recorded)."""
    from ai.learners.batched_distributed import batched_trainer

    overrides = {"max_ticks": setup.max_ticks} if setup.max_ticks else {}
    assert setup.envs is not None
    trainer = batched_trainer(setup.game, setup.scenario, learner, setup.opponent, setup.envs, overrides,
                              learner_name=setup.learner)
    while state["episode"] < setup.episodes:
        start = state["episode"]
        end = min(setup.episodes, (start // setup.eval_every + 1) * setup.eval_every)
        for result in trainer.play([(k, seeds["training"][k]) for k in range(start, end)]):
            diff = result.score[0] - result.score[1]
            window["messages"] += result.messages
            window["ticks"] += result.ticks
            window["episodes"] += 1
            window["reward"] += diff
            window["opponents"][setup.opponent] = window["opponents"].get(setup.opponent, 0) + 1
            state["train_score"] = state.get("train_score", 0.0) + diff
            state.setdefault("episodes", []).append({"episode": result.episode + 1, "phase": 0,
                                                     "opponent": setup.opponent, "score_diff": diff,
                                                     "ticks": result.ticks})
        _record(setup, learner, state, seeds, out, end, window, league, matches)
        window = _window()
        if progress and state["curve"]:
            progress(end, setup.episodes, state["curve"][-1])
    return window


def _fresh_league(setup: TrainSetup) -> LeagueState:
    return LeagueState.fresh(derive_seed(setup.seed, LEAGUE))


def _window(saved: dict[str, Any] | None = None) -> dict[str, Any]:
    """The running sums of the training episodes since the last curve row (a checkpoint between
    two rows keeps them, so a resumed run's rows are the uninterrupted run's)."""
    window: dict[str, Any] = {"reward": 0.0, "episodes": 0, "ticks": 0, "messages": 0, "opponents": {}}
    window |= {k: v for k, v in (saved or {}).items() if k in window}
    window["opponents"] = dict(window["opponents"])
    window["start"] = time.perf_counter()
    return window


def _check_pool(setup: TrainSetup, out: Path, league: LeagueState) -> None:
    """Every snapshot the pool names loads as a team of the run's learner, or one line says which not."""
    for episode in league.pool:
        if episode:
            _load_snapshot(setup, snapshot_path(out, episode))


def _load_snapshot(setup: TrainSetup, path: Path) -> LinearLearner:
    if not path.exists():
        raise LeagueError(f"the league's snapshot {path} is missing: restore it, or pass --force to start afresh")
    try:
        snapshot = load_learner(path)
    except (ValueError, KeyError, TypeError) as exc:
        raise LeagueError(f"the league's snapshot {path} is damaged ({exc}); restore it, or pass --force to "
                          "start afresh") from None
    if snapshot.kind != setup.learner or snapshot.game != setup.game:
        raise LeagueError(f"the league's snapshot {path} holds {snapshot.kind} on {snapshot.game}, "
                          f"not {setup.learner} on {setup.game}")
    return snapshot


class _Opponents:
    """The training opponents of a run: a team spec is built afresh for each episode (as a match
    would), a snapshot of the pool is loaded once (``self@0``: the untrained learner)."""

    def __init__(self, setup: TrainSetup, out: Path):
        self.setup, self.out = setup, out
        self.snapshots: dict[str, Team] = {}

    def team(self, drawn: str) -> Team:
        if not drawn.startswith(SELF + "@"):
            return make_team(drawn, _family(self.setup.game))
        if drawn not in self.snapshots:
            if len(self.snapshots) > 4 * self.setup.league.pool_size:
                self.snapshots.clear()  # a long self-play run: forget the snapshots that left the pool
            episode = int(drawn.partition("@")[2])
            self.snapshots[drawn] = (make_learner(self.setup.learner, self.setup.learner_config, seed=self.setup.seed)
                                     if episode == 0 else _load_snapshot(self.setup, snapshot_path(self.out, episode)))
        return self.snapshots[drawn]


def _checkpoint(learner: LinearLearner, state: dict[str, Any], out: Path, done: int, window: dict[str, Any],
                league: LeagueState) -> None:
    """Save the learner and the run's state (league and the open window included) after `done` episodes."""
    state["episode"] = done
    state["league"] = league.to_data()
    state["window"] = {k: v for k, v in window.items() if k != "start"}
    learner.save(out / "checkpoint.npz")
    _write_json(out / "run.json", state)
    _write_csv(out / "episodes.csv", state.get("episodes", []), EPISODE_FIELDS)


def _record(setup: TrainSetup, learner: LinearLearner, state: dict[str, Any], seeds: dict[str, list[int]], out: Path,
            done: int, window: dict[str, Any], league: LeagueState, matches: GreedyMatches | None = None) -> None:
    """Evaluate (when the run evaluates), keep `best.npz`, checkpoint: the end of a window of episodes.
    The evaluation and selection matches are played together (on `matches`' workers or lanes, if any)."""
    elapsed = time.perf_counter() - window["start"]
    if setup.eval_matches:
        evaluation = [Game(seed, k % 2, setup.opponent) for k, seed in enumerate(seeds["evaluation"])]
        selection = [Game(seed, k % 2, setup.opponent) for k, seed in enumerate(seeds["selection"])]
        results = (matches or Matches(setup)).play(learner, evaluation + selection, f"evaluation at episode {done}")
        row: dict[str, Any] = {"episode": done, **_evaluation(evaluation, results[:len(evaluation)])}
        if seeds["selection"]:
            chosen = _evaluation(selection, results[len(evaluation):])
            row |= {"select_score_diff": chosen["score_diff"], "select_win_rate": chosen["win_rate"]}
            quality = [chosen["score_diff"], chosen["win_rate"]]
            if state.get("best") is None or quality > state["best"]["quality"]:
                state["best"] = {"episode": done, "quality": quality}
                learner.save(out / "best.npz", extra={"trained": _setup_data(setup), "best_of": done})
        row |= {"mean_reward": window["reward"] / max(1, window["episodes"]),
                "seconds_per_episode": elapsed / max(1, window["episodes"]),
                "ticks_per_second": window["ticks"] / max(1e-9, elapsed),
                "messages_per_tick": window["messages"] / max(1, window["ticks"])}
        row = {k: v if k == "episode" or v is None else round(float(v), 6) for k, v in row.items()}
        row["opponents"] = ";".join(f"{name}={count}" for name, count in sorted(window["opponents"].items()))
        state["curve"].append(row)
        _write_csv(out / "curve.csv", state["curve"], CURVE_FIELDS)
    # `elapsed` ends before the evaluation: seconds per episode count the training episodes alone.
    state["seconds"] += elapsed
    state["ticks"] += window["ticks"]
    _checkpoint(learner, state, out, done, _window(), league)


def _setup_data(setup: TrainSetup) -> dict[str, Any]:
    data = asdict(setup)
    data["out"] = str(setup.out)
    # A run without a curriculum keeps the form it had before leagues (experiments compare it).
    if setup.envs is None:
        del data["envs"]  # and one of the per-lane loop likewise
    if setup.curriculum is None:
        del data["curriculum"]
    else:
        data["curriculum"] = setup.curriculum.to_data()
    if setup.imitate is None:
        for key in ("imitate", "imitate_episodes", "imitate_epochs"):
            del data[key]
    return data


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_plain))
    tmp.replace(path)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _write_csv(path: Path, rows: list[dict[str, Any]], fields: Sequence[str]) -> None:
    """Replace `path` with `rows` as CSV, through a temporary file so a kill leaves the old one."""
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=fields)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
