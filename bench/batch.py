"""Batched engines: agent-steps per second of B lanes on one core, checked against the single engine.

Pinned to one core (the first this process may use) for the whole run, and timed by default with
this process's CPU time, so that the other jobs sharing the core do not count (``--clock wall``
for elapsed time).  Per game it measures: the batched engine with random legal actions drawn
from its masks by numpy over the batch (the drawing included, as bench/engine.py includes it),
the same with the kernel alone (one fixed action array), and the single engine with
bench/engine.py's loop in the same run as the reference; then the lanes are
checked against the single engine (`batch_bit_exact`), the memory of 1,024 RTS 10 v 10 lanes is
measured with tracemalloc, `arena.vector`'s rate is taken (its observations and masks
included), and, as the reason for compiling, what numpy's own per-lane
generators would cost per tick at this batch size.  `--json` prints one JSON object.

`--train` adds the batched trainer (`ai.learners.batched`, `arena train --envs B`): CGRL's training
ticks per second against `aggressive` on `--train-lanes` lanes, and the per-lane loop
(`ai.learners.train`, one match at a time through the match loop) in the same run as the
reference (`train_*_speedup`); `--train-only` measures that alone.

`--train-distributed` measures the distributed learners over lanes instead
(`ai.learners.batched_distributed`, `arena train --learner distrel --envs B`): distcgrl on RTS 10 v 10
and distrel on soccer 8 v 8 against `aggressive` on `--dist-lanes` lanes, and the per-lane loop on
the same episodes, in turn `--runs` times (`train_*_dist*_speedup`: the median of the rounds' ratios).
Training over lanes plays other matches than the loop once B > 1 (its lanes learn from the weights
of the start of a tick), so it also reports its messages per tick (`train_*_messages_per_tick`,
the work a tick takes: compare them across versions) and, as work that is the same in every
version, the untrained learner's greedy matches of the same seeds over the lanes
(`train_*_greedy_ticks_per_s`: each lane is the match loop's match).

`--eval-only` measures a batched run's greedy matches (`ai.learners.train.BatchedMatches`, the
evaluation and selection matches of a curve point, 10 + 10, sides alternating): ticks per second
over lanes (`--eval-lanes`, each: at most that many lanes a side) against the same matches one at a
time through the match loop (`Matches`), in turn in the same run, with CGRL after
`--eval-train-episodes` batched training episodes; `eval_*_equal` checks that every lane's result
is the match loop's.

`--ray` measures instead an experiment's training runs on 2 Ray workers against 1
(`ray_2_worker_speedup`, see bench/ray_experiment.py); it needs both cores, so nothing is pinned.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import tracemalloc
from pathlib import Path
from typing import Any, Callable

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from arena.games import TickRng, get_game  # noqa: E402
from arena.games.batch import COMPILED, BatchGame, random_actions, verify_against_single_engine  # noqa: E402
from arena.games.rts.batch import RtsBatch  # noqa: E402
from arena.games.soccer.batch import SoccerBatch  # noqa: E402
from bench import ray_experiment  # noqa: E402

CASES: dict[str, tuple[str, str, type[BatchGame]]] = {
    "rts_10v10": ("rts", "10v10", RtsBatch),
    "soccer_4v4": ("soccer", "4v4", SoccerBatch),
}
TARGETS = {"rts_10v10_agent_steps_per_s": 1_000_000, "soccer_4v4_agent_steps_per_s": 2_000_000}
TRAIN_TARGETS = {"train_rts_10v10_ticks_per_s": 10_000, "train_rts_10v10_speedup": 15,
                 "train_soccer_4v4_ticks_per_s": 20_000}
TRAIN_CASES = {"rts_10v10": ("rts", "10v10", None), "soccer_4v4": ("soccer", "4v4", 200),
               "soccer_8v8": ("soccer", "8v8", 200)}
"""Training cases: game, scenario, max_ticks (soccer: the experiments' 200)."""
EVAL_CASES = {"rts_10v10_aggressive": ("rts", "10v10", "aggressive", None),
              "soccer_4v4_random": ("soccer", "4v4", "random", 200)}
"""Greedy-match cases: game, scenario, opponent (batched RTS `aggressive`, lane-by-lane soccer `random`), max_ticks."""


def pin_to_one_core() -> int:
    core = min(os.sched_getaffinity(0))
    os.sched_setaffinity(0, {core})
    return core


CLOCKS: dict[str, Callable[[], float]] = {"cpu": time.process_time, "wall": time.perf_counter}
_clock = time.process_time


def _rate(step: Callable[[], object], agent_steps_per_call: int, seconds: float) -> float:
    """Agent-steps per second of repeated `step` calls over at least `seconds` of the clock."""
    calls = 0
    start = _clock()
    while True:
        for _ in range(20):
            step()
        calls += 20
        elapsed = _clock() - start
        if elapsed >= seconds:
            return calls * agent_steps_per_call / elapsed


def batched_rates(game: str, scenario: str, cls: type[BatchGame], lanes: int, seconds: float,
                  runs: int) -> dict[str, float]:
    config = get_game(game).make_config(scenario)
    batch = cls(config, lanes, seed=0, auto_reset=True)
    start = time.perf_counter()
    batch.step(np.zeros((lanes, batch.num_units), np.int64))  # compiles, or loads the cache
    warm_up = time.perf_counter() - start
    policy = np.random.default_rng(0)
    per_call = lanes * batch.num_units
    with_actions = [_rate(lambda: batch.step(random_actions(batch, policy)), per_call, seconds) for _ in range(runs)]
    fixed = random_actions(batch, policy)
    kernel_only = [_rate(lambda: batch.step(fixed), per_call, seconds) for _ in range(runs)]
    return {"agent_steps_per_s": statistics.median(with_actions),
            "kernel_agent_steps_per_s": statistics.median(kernel_only), "warm_up_s": warm_up}


def vector_rate(game: str, scenario: str, lanes: int, seconds: float, runs: int, opponent: str = "random") -> float:
    """`arena.vector` against a batched opponent: agent-steps of the controlled team's units per
    second, the agents' random legal actions drawn from the env's masks included."""
    from arena.vector import make

    env = make(game, scenario, num_envs=lanes, opponent=opponent, seed=0)
    _, infos = env.reset()
    policy = np.random.default_rng(0)
    state = {"infos": infos}

    def step() -> None:
        mask = state["infos"]["action_mask"]
        state["infos"] = env.step(np.argmax(policy.random(mask.shape) * mask, axis=2))[4]

    return statistics.median(_rate(step, lanes * len(env.units), seconds) for _ in range(runs))


def single_rate(game_name: str, scenario: str, seconds: float, runs: int) -> float:
    """The single engine, one match after another, with bench/engine.py's loop."""
    game = get_game(game_name)
    config = game.make_config(scenario)
    policy = np.random.default_rng(0)
    match = {"seed": 0, "state": game.initial_state(config, 0), "rng": TickRng(0)}

    def step() -> None:
        state = match["state"]
        if game.is_terminal(state):
            match["seed"] += 1
            state = match["state"] = game.initial_state(config, match["seed"])
            match["rng"] = TickRng(match["seed"])
        mask = game.legal_actions(state)
        picks = (policy.random(mask.shape[0]) * mask.sum(axis=1)).astype(np.int64)
        joint = (mask.cumsum(axis=1) <= picks[:, None]).sum(axis=1)
        match["state"], _ = game.step(state, joint, match["rng"].for_tick(game.tick(state)))

    return statistics.median(_rate(step, game.num_units(config), seconds) for _ in range(runs))


def bit_exact(lanes: int, ticks: int) -> dict[str, Any]:
    """Check staggered lanes (matches ending at different ticks, auto-reset) of both games."""
    checked = 0
    for game, scenario, cls in CASES.values():
        configs = [get_game(game).make_config(scenario, {"max_ticks": 40 + 13 * (lane % 7)}) for lane in range(lanes)]
        try:
            checked += verify_against_single_engine(cls(configs, seed=1000, auto_reset=True), ticks, junk_rate=0.02)
        except AssertionError as exc:
            return {"batch_bit_exact": False, "bit_exact_failure": f"{game} {scenario}: {exc}"}
    return {"batch_bit_exact": True, "bit_exact_lane_ticks": checked}


def rts_memory(lanes: int = 1024) -> dict[str, float]:
    config = get_game("rts").make_config("10v10")
    tracemalloc.start()
    try:
        batch = RtsBatch(config, lanes)
        held, _ = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return {"rts_10v10_1024_lanes_mb": round(held / 2 ** 20, 3), "rts_10v10_1024_lanes_state_mb": round(batch.memory_bytes() / 2 ** 20, 3)}


def numpy_generator_cost(lanes: int, movers: int = 18, ticks: int = 20) -> float:
    """Milliseconds per tick that numpy's own generators take for `lanes` lanes: re-keying each
    lane's `TickRng` to the tick and drawing one permutation, one Python call per lane."""
    rngs = [TickRng(seed) for seed in range(lanes)]
    start = _clock()
    for tick in range(ticks):
        for rng in rngs:
            rng.for_tick(tick).permutation(movers)
    return (_clock() - start) / ticks * 1e3


def interpreted_rates(seconds: float, clock: str) -> dict[str, float]:
    """The kernels run as plain Python (no numba), in a child process, on 16 lanes."""
    probe = (
        "import sys, json; sys.path.insert(0, 'bench'); import batch as b\n"
        f"assert not b.COMPILED; b._clock = b.CLOCKS[{clock!r}]\n"
        f"print(json.dumps({{k: b.batched_rates(g, s, c, 16, {seconds}, 1)['agent_steps_per_s'] "
        "for k, (g, s, c) in b.CASES.items()}))\n"
    )
    env = {**os.environ, "ARENA_BATCH_PURE": "1"}
    out = subprocess.run([sys.executable, "-c", probe], cwd=ROOT, env=env, capture_output=True, text=True, check=True)
    return {f"interpreted_{key}_agent_steps_per_s": round(value) for key, value in json.loads(out.stdout).items()}


def sb3_rates(lanes: int = 64, rollouts: int = 4) -> dict[str, float]:
    """MaskablePPO's training agent-steps/s through `arena.rl.batched_vec_env` (RTS against the
    batched `aggressive`, soccer against the batched `random`), and through `arena.rl.vec_env`
    (copies of the PettingZoo adapter, opponents lane by lane) in the same run; torch on one thread."""
    import torch
    from sb3_contrib import MaskablePPO

    from arena.rl import batched_vec_env, vec_env

    torch.set_num_threads(1)
    figures: dict[str, float] = {}
    cases = {"rts_10v10": ("rts", "10v10", "aggressive"), "soccer_4v4": ("soccer", "4v4", "random")}

    def rate(env: Any) -> float:
        model = MaskablePPO("MlpPolicy", env, n_steps=64, batch_size=1024, n_epochs=1, seed=1, device="cpu")
        model.learn(env.num_envs * 64)  # the first rollout: imports, allocations
        start = _clock()
        model.learn(env.num_envs * 64 * rollouts, reset_num_timesteps=False)
        return env.num_envs * 64 * rollouts / (_clock() - start)

    for key, (game, scenario, opponent) in cases.items():
        figures[f"sb3_{key}_agent_steps_per_s"] = round(rate(batched_vec_env(game, scenario, lanes, opponent=opponent,
                                                                             seed=1)))
        reference = rate(vec_env(game, scenario, opponent, copies=lanes, seed=1))
        figures[f"sb3_{key}_adapter_agent_steps_per_s"] = round(reference)
        figures[f"sb3_{key}_vs_adapter"] = round(figures[f"sb3_{key}_agent_steps_per_s"] / reference, 1)
    return figures


def train_rates(lanes: int, episodes: int, loop_episodes: int) -> dict[str, float]:
    """CGRL training ticks per second against `aggressive`: the batched trainer on `lanes` lanes
    (`episodes` episodes after one to warm up) and the per-lane loop (`loop_episodes`), in turn."""
    from tempfile import TemporaryDirectory

    from ai.learners.batched import BatchedTrainer
    from ai.learners.distributed import make_learner
    from ai.learners.train import TrainSetup, train
    from arena.seeding import derive_seed

    figures: dict[str, float] = {"train_lanes": lanes}
    for key, (game, scenario, max_ticks) in TRAIN_CASES.items():
        overrides = {"max_ticks": max_ticks} if max_ticks else {}
        trainer = BatchedTrainer(game, scenario, make_learner("cgrl", seed=1), "aggressive", lanes, overrides)
        trainer.play([(0, derive_seed(1, 0))])  # compiles, or loads the cache
        start = _clock()
        played = trainer.play([(k, derive_seed(1, 1, k)) for k in range(episodes)])
        batched = sum(r.ticks for r in played) / (_clock() - start)
        with TemporaryDirectory() as out:
            setup = TrainSetup(game, scenario, "cgrl", "aggressive", loop_episodes, 1, Path(out), eval_matches=0,
                               max_ticks=max_ticks)
            start = _clock()
            summary = train(setup)
            loop = summary["ticks"] / (_clock() - start)
        figures[f"train_{key}_ticks_per_s"] = round(batched)
        figures[f"train_{key}_loop_ticks_per_s"] = round(loop)
        figures[f"train_{key}_speedup"] = round(batched / loop, 2)
    return figures


DISTRIBUTED_TRAIN_CASES = {"rts_10v10_distcgrl": ("rts", "10v10", "distcgrl", None),
                           "soccer_8v8_distrel": ("soccer", "8v8", "distrel", 200)}
"""Distributed training cases: game, scenario, learner, max_ticks (soccer: the experiments' 200)."""


def distributed_train_rates(lanes: int, episodes: int, rounds: int) -> dict[str, float]:
    """Distributed learners' training ticks per second against `aggressive` over `lanes` lanes and
    in the per-lane loop, in turn `rounds` times (medians), each from an untrained learner on the
    same `episodes` training episodes (the run's seeds; the lanes after one episode that warms up
    the compiled features); with the lanes' messages per tick and the untrained learner's greedy
    matches of those seeds over the lanes (the same matches in every version)."""
    from tempfile import TemporaryDirectory

    from ai.learners.batched_distributed import BatchedDistributedTrainer
    from ai.learners.distributed import DistributedLearner, make_learner
    from ai.learners.train import TrainSetup, run_seeds, train

    figures: dict[str, float] = {"train_distributed_lanes": lanes, "train_distributed_episodes": episodes,
                                 "train_distributed_rounds": rounds}
    for key, (game, scenario, kind, max_ticks) in DISTRIBUTED_TRAIN_CASES.items():
        overrides = {"max_ticks": max_ticks} if max_ticks else {}
        batched, loop, greedy, messages = [], [], [], []
        with TemporaryDirectory() as out:
            setup = TrainSetup(game, scenario, kind, "aggressive", episodes, 1, Path(out), eval_matches=0,
                               max_ticks=max_ticks)
            seeds = run_seeds(setup)["training"]
            BatchedDistributedTrainer(game, scenario, make_learner(kind), "aggressive", 1, overrides).play([(0, seeds[0])])
            for _ in range(rounds):
                learner = make_learner(kind, setup.learner_config, seed=setup.seed)
                assert isinstance(learner, DistributedLearner)
                trainer = BatchedDistributedTrainer(game, scenario, learner, "aggressive", lanes, overrides)
                start = _clock()
                played = trainer.play(list(enumerate(seeds)))
                batched.append(sum(r.ticks for r in played) / (_clock() - start))
                messages.append(sum(r.messages for r in played) / sum(r.ticks for r in played))
                untrained = make_learner(kind, setup.learner_config, seed=setup.seed)
                matches = BatchedDistributedTrainer(game, scenario, untrained, "aggressive", lanes, overrides)
                start = _clock()
                greedy.append(sum(r.ticks for r in matches.evaluate(seeds)) / (_clock() - start))
                start = _clock()
                summary = train(setup, force=True)
                loop.append(summary["ticks"] / (_clock() - start))
        figures[f"train_{key}_ticks_per_s"] = round(statistics.median(batched))
        figures[f"train_{key}_loop_ticks_per_s"] = round(statistics.median(loop))
        figures[f"train_{key}_speedup"] = round(statistics.median([b / l for b, l in zip(batched, loop)]), 2)
        figures[f"train_{key}_messages_per_tick"] = round(statistics.median(messages), 1)
        figures[f"train_{key}_greedy_ticks_per_s"] = round(statistics.median(greedy))
    return figures


TRAIN_PHASES = {
    "engine": (("step", "games/batch.py"),),
    "features_batched": (("_decisions", "batched_features.py"), ("decisions", "batched_soccer.py")),
    "features_per_lane": (("decide", "_domain.py"),),
    "observations": (("_observe", "learners/batched.py"),),
    "problem_building": (("problem_from", "linear.py"), ("build_problems", "batched_selection.py")),
    "selection": (("solve_maxplus", "selection.py"), ("solve_exact", "selection.py"), ("sample_feasible", "selection.py"),
                  ("solve_batch", "batched_selection.py"), ("sample_lane", "batched_selection.py"),
                  ("select_batch", "batched_soccer.py"), ("sample_batch", "batched_explore.py"),
                  ("_choose_lane", "learners/batched.py")),
    "top_level": (("_top_level", "linear.py"), ("_team_top_level", "learners/batched.py")),
    "sarsa_updates": (("_learn", "linear.py"), ("reward", "linear.py"), ("_learn_batched", "learners/batched.py"),
                      ("_learn_soccer", "learners/batched.py")),
    "opponent": (("rts_aggressive", "vector.py"), ("rts_aggressive", "batched_opponents.py"), ("act", "ai/soccer"),
                 ("act", "ai/rts"), ("aggressive_actions", "batched_soccer.py")),
}
"""Where a batched training tick goes: profile entries (function, file) summed by phase (a
`solve_maxplus` that the batched selection hands back counts twice, in its caller and itself; it is rare)."""


def train_profile(lanes: int, episodes: int) -> dict[str, float]:
    """The share of each phase (`TRAIN_PHASES`) in the batched trainer's time under cProfile."""
    import cProfile
    import pstats

    from ai.learners.batched import BatchedTrainer
    from ai.learners.distributed import make_learner
    from arena.seeding import derive_seed

    figures: dict[str, float] = {}
    for key, (game, scenario, max_ticks) in TRAIN_CASES.items():
        trainer = BatchedTrainer(game, scenario, make_learner("cgrl", seed=1), "aggressive", lanes,
                                 {"max_ticks": max_ticks} if max_ticks else {})
        trainer.play([(0, derive_seed(1, 0))])
        profile = cProfile.Profile()
        profile.enable()
        trainer.play([(k, derive_seed(1, 1, k)) for k in range(episodes)])
        profile.disable()
        stats = pstats.Stats(profile)
        total = stats.total_tt  # type: ignore[attr-defined]
        accounted = 0.0
        for phase, entries in TRAIN_PHASES.items():
            spent = sum(row[3] for (path, _, name), row in stats.stats.items()  # type: ignore[attr-defined]
                        if any(name == fn and part in path for fn, part in entries))
            figures[f"train_{key}_share_{phase}"] = round(spent / total, 3)
            accounted += spent
        # The trainer's own loops: payoffs, switches to arrays, stacking, the actions' bookkeeping.
        figures[f"train_{key}_share_other"] = round(1.0 - accounted / total, 3)
    return figures


def eval_rates(lane_counts: list[int], train_episodes: int, rounds: int) -> dict[str, Any]:
    """Greedy-match ticks per second of a curve point's 20 matches, over lanes (per lane count) and
    one match at a time, `rounds` times in turn (medians), each after one warm-up call."""
    from tempfile import TemporaryDirectory

    from ai.learners.distributed import load_learner
    from ai.learners.train import BatchedMatches, Game, Matches, TrainSetup, run_seeds, train

    figures: dict[str, Any] = {"eval_train_episodes": train_episodes}
    for key, (game, scenario, opponent, max_ticks) in EVAL_CASES.items():
        with TemporaryDirectory() as out:
            setup = TrainSetup(game, scenario, "cgrl", opponent, train_episodes, 1, Path(out), eval_matches=10,
                               select_matches=10, max_ticks=max_ticks, envs=min(16, train_episodes))
            train(TrainSetup(**{**setup.__dict__, "eval_matches": 0, "select_matches": 0}))
            learner = load_learner(Path(out) / "team.npz")
        seeds = run_seeds(setup)
        games = [Game(seed, k % 2, opponent) for use in ("evaluation", "selection") for k, seed in enumerate(seeds[use])]
        backends: dict[str, Any] = {"per_match": Matches(setup)}
        backends |= {f"lanes_{lanes}": BatchedMatches(setup, lanes) for lanes in lane_counts}
        rates: dict[str, list[float]] = {name: [] for name in backends}
        results: dict[str, Any] = {}
        for name, backend in backends.items():
            start = _clock()
            results[name] = [(r["winner"], list(r["score"]), r["ticks"]) for r in backend.play(learner, games, "warm-up")]
            figures[f"eval_{key}_{name}_first_call_s"] = round(_clock() - start, 2)
        for _ in range(rounds):
            for name, backend in backends.items():
                start = _clock()
                played = backend.play(learner, games, "evaluation")
                rates[name].append(sum(r["ticks"] for r in played) / (_clock() - start))
        reference = statistics.median(rates["per_match"])
        figures[f"eval_{key}_per_match_ticks_per_s"] = round(reference)
        for name in backends:
            if name != "per_match":
                figures[f"eval_{key}_{name}_ticks_per_s"] = round(statistics.median(rates[name]))
                figures[f"eval_{key}_{name}_speedup"] = round(statistics.median(rates[name]) / reference, 2)
        figures[f"eval_{key}_equal"] = all(results[name] == results["per_match"] for name in results)
        figures[f"eval_{key}_ticks_per_call"] = sum(ticks for _, _, ticks in results["per_match"])
    return figures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--lanes", type=int, default=1024, help="lanes per batch (default 1024)")
    parser.add_argument("--seconds", type=float, default=2.0, help="length of one run (default 2)")
    parser.add_argument("--runs", type=int, default=3, help="runs per figure; the median is reported (default 3)")
    parser.add_argument("--check-lanes", type=int, default=32, help="lanes checked against the single engine")
    parser.add_argument("--check-ticks", type=int, default=200, help="ticks of that check")
    parser.add_argument("--clock", choices=CLOCKS, default="cpu",
                        help="cpu: this process's CPU time, so that other jobs on the core do not count "
                             "(default); wall: elapsed time")
    parser.add_argument("--sb3", action="store_true",
                        help="also measure MaskablePPO training through arena.rl's two vector envs (the rl extra)")
    parser.add_argument("--ray", action="store_true",
                        help="instead: an experiment's training runs on 2 Ray workers against 1 (bench/ray_experiment.py; "
                             "it needs both cores, so nothing is pinned)")
    parser.add_argument("--train", action="store_true", help="also measure the batched trainer against the per-lane loop")
    parser.add_argument("--train-only", action="store_true", help="measure the batched trainer alone")
    parser.add_argument("--train-profile", action="store_true",
                        help="with --train-only: also the share of each phase of a batched training tick (cProfile)")
    parser.add_argument("--train-lanes", type=int, default=64, help="the batched trainer's lanes (default 64)")
    parser.add_argument("--train-episodes", type=int, default=64, help="its training episodes (default 64)")
    parser.add_argument("--loop-episodes", type=int, default=12, help="the per-lane loop's episodes (default 12)")
    parser.add_argument("--train-distributed", action="store_true",
                        help="measure the distributed learners over lanes against the per-lane loop alone")
    parser.add_argument("--dist-lanes", type=int, default=16, help="their lanes (default 16)")
    parser.add_argument("--dist-episodes", type=int, default=16,
                        help="their training episodes, the same over lanes and in the loop (default 16)")
    parser.add_argument("--eval-only", action="store_true",
                        help="measure a batched run's greedy matches over lanes against the match loop, alone")
    parser.add_argument("--eval-lanes", type=int, nargs="+", default=[4, 16, 64],
                        help="the lane counts (per side) of the batched greedy matches (default 4 16 64)")
    parser.add_argument("--eval-train-episodes", type=int, default=16,
                        help="CGRL's batched training episodes before the greedy matches (default 16)")
    parser.add_argument("--eval-rounds", type=int, default=3, help="timed calls per backend; the median (default 3)")
    ray_experiment.add_arguments(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    if args.ray:
        ray_figures = ray_experiment.from_arguments(args)
        print(json.dumps(ray_figures) if args.json else "\n".join(f"{k:32s} {v}" for k, v in ray_figures.items()))
        return
    global _clock
    _clock = CLOCKS[args.clock]
    if not COMPILED:
        sys.exit("bench/batch.py measures the compiled kernels: install numba (the `batch` extra) "
                 "and leave ARENA_BATCH_PURE unset")
    figures: dict[str, Any] = {"core": pin_to_one_core(), "clock": args.clock, "lanes": args.lanes,
                               "compiled": COMPILED, "load_average": os.getloadavg()[0]}
    if args.eval_only or args.train_distributed:
        del figures["lanes"]
        figures.update(eval_rates(args.eval_lanes, args.eval_train_episodes, args.eval_rounds) if args.eval_only
                       else distributed_train_rates(args.dist_lanes, args.dist_episodes, args.runs))
        figures["load_average_after"] = os.getloadavg()[0]
        print(json.dumps(figures) if args.json else "\n".join(f"{k:52s} {v}" for k, v in figures.items()))
        return
    if args.train_only:
        del figures["lanes"]
        figures.update(train_rates(args.train_lanes, args.train_episodes, args.loop_episodes))
        if args.train_profile:
            figures.update(train_profile(args.train_lanes, max(1, args.train_episodes // 2)))
        figures["targets"] = TRAIN_TARGETS
        figures["targets_met"] = all(figures[key] >= floor for key, floor in TRAIN_TARGETS.items())
        figures["load_average_after"] = os.getloadavg()[0]
        print(json.dumps(figures) if args.json else "\n".join(f"{k:44s} {v}" for k, v in figures.items()))
        return
    for key, (game, scenario, cls) in CASES.items():
        rates = batched_rates(game, scenario, cls, args.lanes, args.seconds, args.runs)
        single = single_rate(game, scenario, args.seconds, args.runs)
        figures[f"{key}_agent_steps_per_s"] = round(rates["agent_steps_per_s"])
        figures[f"{key}_kernel_agent_steps_per_s"] = round(rates["kernel_agent_steps_per_s"])
        figures[f"{key}_warm_up_s"] = round(rates["warm_up_s"], 3)
        figures[f"single_{key}_agent_steps_per_s"] = round(single)
        figures[f"{key}_vs_single"] = round(rates["agent_steps_per_s"] / single, 1)
        figures[f"vector_{key}_agent_steps_per_s"] = round(vector_rate(game, scenario, args.lanes, args.seconds, args.runs))
        if game == "rts":
            figures[f"vector_{key}_vs_aggressive_agent_steps_per_s"] = round(
                vector_rate(game, scenario, args.lanes, args.seconds, args.runs, "aggressive"))
    figures.update(bit_exact(args.check_lanes, args.check_ticks))
    figures.update(rts_memory())
    figures["numpy_generators_ms_per_tick"] = round(numpy_generator_cost(args.lanes), 3)
    figures.update(interpreted_rates(min(args.seconds, 1.0), args.clock))
    if args.sb3:
        figures.update(sb3_rates())
    targets = dict(TARGETS)
    if args.train:
        figures.update(train_rates(args.train_lanes, args.train_episodes, args.loop_episodes))
        targets |= TRAIN_TARGETS
    figures["targets"] = {**targets, "rts_10v10_1024_lanes_mb": 50}
    figures["targets_met"] = bool(
        all(figures[key] >= floor for key, floor in targets.items()) and figures["rts_10v10_1024_lanes_mb"] <= 50
        and figures["batch_bit_exact"])
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:44s} {value}")


if __name__ == "__main__":
    main()
