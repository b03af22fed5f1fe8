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
"""

from __future__ import annotations

import csv
import json
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ai.learners.config import LEARNERS, LearnerConfig
from ai.learners.distributed import load_learner, make_learner
from ai.learners.linear import LinearLearner, domain_class
from ai.registry import make_team
from arena.games.base import ArenaError
from arena.match import Match, MatchSetup, TimeBudget
from arena.seeding import derive_seed

CURVE_FIELDS = ("episode", "win_rate", "draw_rate", "score_diff", "score_diff_side0", "score_diff_side1",
                "select_score_diff", "select_win_rate", "mean_reward", "seconds_per_episode", "ticks_per_second",
                "messages_per_tick")
"""`score_diff_side0/1`: the evaluation's score difference with the learner as team 0 / team 1;
`select_*`: the selection matches (which pick `best.npz`); `mean_reward`: the score difference
of the training episodes since the previous row; `messages_per_tick`: the messages between
agents of a distributed learner (0 for the others)."""

TRAINING, EVALUATION, SELECTION = 1, 2, 3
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

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ArenaError(f"unknown learner {self.learner!r} (known: {', '.join(LEARNERS)})")
        if self.episodes < 1:
            raise ArenaError(f"episodes must be >= 1, got {self.episodes}")
        if self.learner_config.top_scope == "agent" and self.learner not in ("unary", "cgrl"):
            raise ArenaError(f"top_scope=agent is for the centralized two-level learners (unary, cgrl), not {self.learner}")
        if self.learner_config.aim_targets and not domain_class(self.game).aims:
            raise ArenaError(f"aim_targets is for games whose units aim, not {self.game}")
        if self.eval_matches < 0:
            raise ArenaError(f"eval_matches must be >= 0, got {self.eval_matches}")
        if self.select_matches is None:
            self.select_matches = self.eval_matches
        if self.select_matches < 0:
            raise ArenaError(f"select_matches must be >= 0, got {self.select_matches}")
        if self.max_ticks is not None and self.max_ticks < 1:
            raise ArenaError(f"max_ticks must be >= 1, got {self.max_ticks}")
        if self.eval_every <= 0:
            self.eval_every = max(1, self.episodes // 20)


def run_seeds(setup: TrainSetup) -> dict[str, list[int]]:
    """The match seeds of a run by use: training episodes, evaluation and selection matches."""
    return {"training": [derive_seed(setup.seed, TRAINING, k) for k in range(setup.episodes)],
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


def _match(setup: TrainSetup, learner: LinearLearner, seed: int, side: int = 0) -> dict[str, Any]:
    """One match with the learner as team `side`; its `score` and `winner` are seen from the
    learner (score[0] is the learner's, winner 0 the learner)."""
    overrides = {"max_ticks": setup.max_ticks} if setup.max_ticks else {}
    overrides |= side_overrides(setup.game, setup.scenario, side)
    names = (setup.learner, setup.opponent) if side == 0 else (setup.opponent, setup.learner)
    teams: list[Any] = [learner, make_team(setup.opponent, _family(setup.game))]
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


def evaluate(setup: TrainSetup, learner: LinearLearner, seeds: list[int]) -> dict[str, float | None]:
    """Greedy play (no exploration, no learning) on `seeds`, the learner's side alternating
    (match k on side k % 2); a side no match played has the score difference None."""
    learner.training = False
    wins = draws = 0
    diffs: list[list[float]] = [[], []]
    for k, seed in enumerate(seeds):
        result = _match(setup, learner, seed, side=k % 2)
        wins += result["winner"] == 0
        draws += result["winner"] is None
        diffs[k % 2].append(result["score"][0] - result["score"][1])
    n = max(1, len(seeds))
    side_mean = [sum(d) / len(d) if d else None for d in diffs]
    return {"win_rate": wins / n, "draw_rate": draws / n, "score_diff": sum(diffs[0] + diffs[1]) / n,
            "score_diff_side0": side_mean[0], "score_diff_side1": side_mean[1]}


def train(setup: TrainSetup, resume: bool = False, progress: Callable[[int, int, dict], None] | None = None,
          force: bool = False) -> dict[str, Any]:
    """Run (or resume) a training run; writes in `setup.out`: `team.npz` (the final policy),
    `best.npz` (the policy of the best selection score so far: score difference, then win rate),
    `curve.csv`, `run.json` and `checkpoint.npz`.  A folder that holds a run is only started
    afresh with `force`."""
    out = Path(setup.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint, state_file = out / "checkpoint.npz", out / "run.json"
    if resume and not force and checkpoint.exists() and state_file.exists():
        learner = load_learner(checkpoint)
        state = json.loads(state_file.read_text())
        if state["setup"]["learner"] != setup.learner or state["setup"]["game"] != setup.game:
            raise ArenaError(f"{out} holds a run of {state['setup']['learner']} on {state['setup']['game']}")
    else:
        if not force and state_file.exists():
            raise ArenaError(f"{out} already holds a run: pass --resume to continue it, --force to overwrite it, "
                             "or choose another --out")
        for stale in ("team.npz", "best.npz", "curve.csv"):
            (out / stale).unlink(missing_ok=True)
        learner = make_learner(setup.learner, setup.learner_config, seed=setup.seed)
        state = {"setup": _setup_data(setup), "episode": 0, "curve": [], "seconds": 0.0, "ticks": 0,
                 "train_score": 0.0}
    seeds = run_seeds(setup)
    if not state["curve"] and setup.eval_matches:
        _record(setup, learner, state, seeds, out, 0, window={"reward": 0.0, "episodes": 0, "ticks": 0,
                                                               "messages": 0, "start": time.perf_counter()})
        if progress:
            progress(0, setup.episodes, state["curve"][-1])
    window = {"reward": 0.0, "episodes": 0, "ticks": 0, "messages": 0, "start": time.perf_counter()}
    for episode in range(state["episode"], setup.episodes):
        learner.training = True
        learner.episode = episode
        messages_before = learner.messages
        result = _match(setup, learner, seeds["training"][episode])
        diff = result["score"][0] - result["score"][1]
        window["messages"] += learner.messages - messages_before
        window["ticks"] += result["ticks"]
        window["episodes"] += 1
        window["reward"] += diff
        state["train_score"] = state.get("train_score", 0.0) + diff
        done = episode + 1
        if done % setup.eval_every == 0 or done == setup.episodes:
            _record(setup, learner, state, seeds, out, done, window)
            if progress and state["curve"]:
                progress(done, setup.episodes, state["curve"][-1])
            window = {"reward": 0.0, "episodes": 0, "ticks": 0, "messages": 0, "start": time.perf_counter()}
    learner.training = False
    learner.save(out / "team.npz", extra={"trained": _setup_data(setup)})
    best = state.get("best") or {}
    return {"out": str(out), "team": str(out / "team.npz"), "best": str(out / "best.npz") if best else None,
            "best_episode": best.get("episode"), "curve": state["curve"], "weights": learner.weight_count(),
            "seconds": round(state["seconds"], 2), "ticks": state["ticks"],
            "train_score": state["train_score"] / max(1, state["episode"])}


def _record(setup: TrainSetup, learner: LinearLearner, state: dict[str, Any], seeds: dict[str, list[int]], out: Path,
            done: int, window: dict[str, Any]) -> None:
    """Evaluate (when the run evaluates), keep `best.npz`, checkpoint: the end of a window of episodes."""
    elapsed = time.perf_counter() - window["start"]
    if setup.eval_matches:
        row: dict[str, Any] = {"episode": done, **evaluate(setup, learner, seeds["evaluation"])}
        if seeds["selection"]:
            chosen = evaluate(setup, learner, seeds["selection"])
            row |= {"select_score_diff": chosen["score_diff"], "select_win_rate": chosen["win_rate"]}
            quality = [chosen["score_diff"], chosen["win_rate"]]
            if state.get("best") is None or quality > state["best"]["quality"]:
                state["best"] = {"episode": done, "quality": quality}
                learner.save(out / "best.npz", extra={"trained": _setup_data(setup), "best_of": done})
        row |= {"mean_reward": window["reward"] / max(1, window["episodes"]),
                "seconds_per_episode": elapsed / max(1, window["episodes"]),
                "ticks_per_second": window["ticks"] / max(1e-9, elapsed),
                "messages_per_tick": window["messages"] / max(1, window["ticks"])}
        state["curve"].append({k: v if k == "episode" or v is None else round(float(v), 6) for k, v in row.items()})
        _write_curve(out / "curve.csv", state["curve"])
    # `elapsed` ends before the evaluation: seconds per episode count the training episodes alone.
    state["seconds"] += elapsed
    state["ticks"] += window["ticks"]
    state["episode"] = done
    learner.save(out / "checkpoint.npz")
    _write_json(out / "run.json", state)


def _setup_data(setup: TrainSetup) -> dict[str, Any]:
    data = asdict(setup)
    data["out"] = str(setup.out)
    return data


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(json.dumps(data, indent=1, default=_plain))
    tmp.replace(path)


def _plain(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    return str(value)


def _write_curve(path: Path, curve: list[dict[str, Any]]) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=CURVE_FIELDS)
        writer.writeheader()
        writer.writerows(curve)
    tmp.replace(path)
