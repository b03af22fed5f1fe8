"""Engine throughput: ticks per second of each game and scenario with random legal actions.

Single process, no sinks, no teams: the joint action is drawn from the legal-action masks with
vectorised numpy (its cost is included).  Each figure is the median of --runs runs of at least
--seconds seconds.  `python bench/engine.py --json` prints one JSON object.

When MAgent2 is installed (`pip install -e '.[bench]'`), its battle (12 v 12, the parallel env of
its own package, random actions drawn the same way) runs in the same process as the reference:
`magent2_battle_12v12_steps_per_s` and `rts_vs_magent2` (the median ratio of RTS 10 v 10 ticks to
battle steps over runs of the two taken in turn).
A battle step also builds every agent's observation, which the engine figures do not; the
adapter figures below do.

With PettingZoo installed, `pettingzoo_*_agent_steps_per_s` steps the PettingZoo adapter (both
teams' units are agents, dict observations, random legal actions from the masks in the infos), and
with the rl extra `vec_*_agent_steps_per_s` steps `arena.rl.vec_env` (8 copies, both teams agents).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from arena.games import TickRng, get_game  # noqa: E402

CASES = {
    "rts_10v10_ticks_per_s": ("rts", "10v10"),
    "rts_10v13_ticks_per_s": ("rts", "10v13"),
    "soccer_4v4_ticks_per_s": ("soccer", "4v4"),
    "soccer_8v8_ticks_per_s": ("soccer", "8v8"),
}


def ticks_per_second(game_name: str, scenario: str, seconds: float, seed: int) -> float:
    game = get_game(game_name)
    config = game.make_config(scenario)
    rng = np.random.default_rng(seed)
    tick_rng = TickRng(seed)
    state = game.initial_state(config, seed)
    ticks = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(200):
            if game.is_terminal(state):
                seed += 1
                state = game.initial_state(config, seed)
                tick_rng = TickRng(seed)
            joint = pick_legal(game.legal_actions(state), rng)
            state, _ = game.step(state, joint, tick_rng.for_tick(game.tick(state)))
            ticks += 1
        now = time.perf_counter()
        if now >= deadline:
            return ticks / (now - start)


def pick_legal(masks: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """One uniformly random legal action per row of a 0/1 mask matrix."""
    picks = (rng.random(masks.shape[0]) * masks.sum(axis=1)).astype(np.int64)
    return (masks.cumsum(axis=1) <= picks[:, None]).sum(axis=1)


def adapter_agent_steps_per_second(game: str, scenario: str, seconds: float, seed: int) -> float | None:
    """Agent-steps per second of the PettingZoo adapter; None without pettingzoo."""
    try:
        from arena.pettingzoo import parallel_env
    except ImportError:
        return None
    env = parallel_env(game, scenario)
    rng = np.random.default_rng(seed)
    _, infos = env.reset(seed=seed)
    agent_steps = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(50):
            if not env.agents:
                _, infos = env.reset()
            agents = env.agents
            picks = pick_legal(np.stack([infos[a]["action_mask"] for a in agents]), rng).tolist()
            _, _, _, _, infos = env.step(dict(zip(agents, picks)))
            agent_steps += len(agents)
        now = time.perf_counter()
        if now >= deadline:
            return agent_steps / (now - start)


def vec_agent_steps_per_second(game: str, scenario: str, seconds: float, seed: int) -> float | None:
    """Agent-steps per second of `arena.rl.vec_env`, 8 copies, both teams agents; None without the rl extra."""
    try:
        from arena.rl import vec_env
    except ImportError:
        return None
    env = vec_env(game, scenario, copies=8, seed=seed)
    rng = np.random.default_rng(seed)
    env.reset()
    agent_steps = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(20):
            env.step(pick_legal(env.action_masks(), rng))
            agent_steps += env.num_envs
        now = time.perf_counter()
        if now >= deadline:
            return agent_steps / (now - start)


ADAPTER_CASES = {
    "pettingzoo_rts_10v10_agent_steps_per_s": (adapter_agent_steps_per_second, "rts", "10v10"),
    "pettingzoo_soccer_4v4_agent_steps_per_s": (adapter_agent_steps_per_second, "soccer", "4v4"),
    "vec_rts_10v10_agent_steps_per_s": (vec_agent_steps_per_second, "rts", "10v10"),
    "vec_soccer_4v4_agent_steps_per_s": (vec_agent_steps_per_second, "soccer", "4v4"),
}

MAGENT2_MAP_SIZE = 20
"""The battle map on which MAgent2 places 12 agents a side."""


def magent2_steps_per_second(seconds: float, seed: int) -> float | None:
    """Steps per second of MAgent2's battle, 12 v 12, random actions; None without the package."""
    try:
        from magent2.environments import battle_v4
    except ImportError:
        return None
    env = battle_v4.parallel_env(map_size=MAGENT2_MAP_SIZE)
    env.reset(seed=seed)
    if len(env.agents) != 24:
        raise RuntimeError(f"MAgent2's battle placed {len(env.agents)} agents, not 12 v 12")
    actions = env.action_space(env.agents[0]).n
    rng = np.random.default_rng(seed)
    steps = 0
    start = time.perf_counter()
    deadline = start + seconds
    while True:
        for _ in range(200):
            if not env.agents:
                seed += 1
                env.reset(seed=seed)
            picks = rng.integers(0, actions, len(env.agents)).tolist()
            env.step(dict(zip(env.agents, picks)))
            steps += 1
        now = time.perf_counter()
        if now >= deadline:
            env.close()
            return steps / (now - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seconds", type=float, default=5.0, help="length of one run (default 5)")
    parser.add_argument("--runs", type=int, default=3, help="runs per case; the median is reported (default 3)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures: dict[str, Any] = {}
    for key, (game, scenario) in CASES.items():
        runs = [ticks_per_second(game, scenario, args.seconds, seed) for seed in range(args.runs)]
        figures[key] = round(statistics.median(runs), 1)
        if not args.json:
            print(f"{key:26s} {figures[key]:10.0f}  (runs: {', '.join(f'{r:.0f}' for r in runs)})")
    # MAgent2 runs interleaved with RTS 10 v 10 runs, so that both see the same load.
    pairs = []
    for seed in range(args.runs):
        magent = magent2_steps_per_second(args.seconds, seed)
        if magent is None:
            break
        pairs.append((ticks_per_second("rts", "10v10", args.seconds, seed), magent))
    if pairs:
        figures["magent2_battle_12v12_steps_per_s"] = round(statistics.median(m for _, m in pairs), 1)
        figures["rts_vs_magent2"] = round(statistics.median(r / m for r, m in pairs), 2)
        if not args.json:
            print(f"{'magent2_battle_12v12_steps_per_s':26s} {figures['magent2_battle_12v12_steps_per_s']:10.0f}  "
                  f"(runs: {', '.join(f'{m:.0f}' for _, m in pairs)}; "
                  f"beside rts 10 v 10 runs of {', '.join(f'{r:.0f}' for r, _ in pairs)})")
    elif not args.json:
        print("magent2 is not installed: no reference figure (pip install -e '.[bench]')")
    for key, (measure, game, scenario) in ADAPTER_CASES.items():
        adapter_runs = [run for seed in range(args.runs)
                        if (run := measure(game, scenario, args.seconds, seed)) is not None]
        if adapter_runs:
            figures[key] = round(statistics.median(adapter_runs), 1)
            if not args.json:
                print(f"{key:26s} {figures[key]:10.0f}  (runs: {', '.join(f'{r:.0f}' for r in adapter_runs)})")
    figures["floors"] = {"rts_10v10_ticks_per_s": 10_000, "soccer_4v4_ticks_per_s": 20_000}
    figures["rts_10v10_vs_floor"] = round(figures["rts_10v10_ticks_per_s"] / 10_000, 2)
    figures["soccer_4v4_vs_floor"] = round(figures["soccer_4v4_ticks_per_s"] / 20_000, 2)
    if args.json:
        print(json.dumps(figures))
    else:
        print(f"ratios to the floors: rts {figures['rts_10v10_vs_floor']}x, soccer {figures['soccer_4v4_vs_floor']}x")
        if "rts_vs_magent2" in figures:
            print(f"rts 10 v 10 against MAgent2's battle 12 v 12, runs in turn: {figures['rts_vs_magent2']}x")


if __name__ == "__main__":
    main()
