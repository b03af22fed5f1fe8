"""Training a learner against an opponent: episodes, greedy evaluations, checkpoints, resume.

Every episode is a match played through the one match loop (trusted, so without deadlines),
with the learner as team 0 (the thesis's 10 side in 10 v 13).  Episode k's seed derives from the
run's seed and k, and evaluation matches use a fixed set of seeds, so a run is reproducible and a
run resumed from its checkpoint continues exactly as if it had never stopped.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from ai.learners.config import LEARNERS, LearnerConfig
from ai.learners.distributed import load_learner, make_learner
from ai.learners.linear import LinearLearner
from ai.registry import make_team
from arena.games.base import ArenaError
from arena.match import Match, MatchSetup, TimeBudget
from arena.seeding import derive_seed

CURVE_FIELDS = ("episode", "win_rate", "draw_rate", "score_diff", "mean_reward", "seconds_per_episode", "ticks_per_second",
                "messages_per_tick")
"""`messages_per_tick`: the messages between agents of a distributed learner (0 for the others)."""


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
    max_ticks: int | None = None
    learner_config: LearnerConfig = field(default_factory=LearnerConfig)

    def __post_init__(self) -> None:
        if self.learner not in LEARNERS:
            raise ArenaError(f"unknown learner {self.learner!r} (known: {', '.join(LEARNERS)})")
        if self.episodes < 1:
            raise ArenaError("episodes must be >= 1")
        if self.eval_every <= 0:
            self.eval_every = max(1, self.episodes // 20)


def _match(setup: TrainSetup, learner: LinearLearner, seed: int) -> dict[str, Any]:
    overrides = {"max_ticks": setup.max_ticks} if setup.max_ticks else {}
    match_setup = MatchSetup(game=setup.game, teams=(setup.learner, setup.opponent), scenario=setup.scenario, seed=seed,
                             overrides=overrides, budget=TimeBudget(enforce=False))
    return Match(match_setup, teams=[learner, make_team(setup.opponent, _family(setup.game))]).run()


def _family(game: str) -> str:
    from arena.games import get_game

    return get_game(game).name


def evaluate(setup: TrainSetup, learner: LinearLearner, matches: int) -> dict[str, float]:
    """Greedy play (no exploration, no learning) on the run's fixed evaluation seeds."""
    learner.training = False
    wins = draws = 0
    diff = 0.0
    for k in range(matches):
        result = _match(setup, learner, derive_seed(setup.seed, 2, k))
        wins += result["winner"] == 0
        draws += result["winner"] is None
        diff += result["score"][0] - result["score"][1]
    return {"win_rate": wins / matches, "draw_rate": draws / matches, "score_diff": diff / matches}


def train(setup: TrainSetup, resume: bool = False, progress: Callable[[int, int, dict], None] | None = None) -> dict[str, Any]:
    """Run (or resume) a training run; writes in `setup.out`: `team.npz` (the final policy),
    `best.npz` (the policy of the best evaluation so far: score difference, then win rate),
    `curve.csv`, `run.json` and `checkpoint.npz`."""
    out = Path(setup.out)
    out.mkdir(parents=True, exist_ok=True)
    checkpoint, state_file = out / "checkpoint.npz", out / "run.json"
    if resume and checkpoint.exists() and state_file.exists():
        learner = load_learner(checkpoint)
        state = json.loads(state_file.read_text())
        if state["setup"]["learner"] != setup.learner or state["setup"]["game"] != setup.game:
            raise ArenaError(f"{out} holds a run of {state['setup']['learner']} on {state['setup']['game']}")
    else:
        if not resume and state_file.exists():
            raise ArenaError(f"{out} already holds a run: pass --resume to continue it, or choose another --out")
        learner = make_learner(setup.learner, setup.learner_config, seed=setup.seed)
        state = {"setup": _setup_data(setup), "episode": 0, "curve": [], "seconds": 0.0, "ticks": 0}
    start_episode = state["episode"]
    window_start, window_ticks, window_reward = time.perf_counter(), 0, 0.0
    window_episodes = window_messages = 0
    for episode in range(start_episode, setup.episodes):
        learner.training = True
        learner.episode = episode
        messages_before = learner.messages
        result = _match(setup, learner, derive_seed(setup.seed, 1, episode))
        window_messages += learner.messages - messages_before
        window_ticks += result["ticks"]
        window_episodes += 1
        window_reward += result["score"][0] - result["score"][1]
        done = episode + 1
        if done % setup.eval_every == 0 or done == setup.episodes:
            elapsed = time.perf_counter() - window_start
            row = {"episode": done, **evaluate(setup, learner, setup.eval_matches),
                   "mean_reward": window_reward / max(1, window_episodes),
                   "seconds_per_episode": elapsed / max(1, window_episodes),
                   "ticks_per_second": window_ticks / max(1e-9, elapsed),
                   "messages_per_tick": window_messages / max(1, window_ticks)}
            state["curve"].append({k: round(float(v), 6) for k, v in row.items()})
            quality = [row["score_diff"], row["win_rate"]]
            if state.get("best") is None or quality > state["best"]["quality"]:
                state["best"] = {"episode": done, "quality": quality}
                learner.save(out / "best.npz", extra={"trained": _setup_data(setup), "best_of": done})
            state["seconds"] += elapsed
            state["ticks"] += window_ticks
            state["episode"] = done
            learner.save(checkpoint)
            _write_json(state_file, state)
            _write_curve(out / "curve.csv", state["curve"])
            if progress:
                progress(done, setup.episodes, row)
            window_start, window_ticks, window_reward, window_episodes = time.perf_counter(), 0, 0.0, 0
            window_messages = 0
    learner.training = False
    learner.save(out / "team.npz", extra={"trained": _setup_data(setup)})
    return {"out": str(out), "team": str(out / "team.npz"), "best": str(out / "best.npz"),
            "best_episode": state["best"]["episode"], "curve": state["curve"], "weights": learner.weight_count(),
            "seconds": round(state["seconds"], 2), "ticks": state["ticks"]}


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
