"""How much the coordination constraints leave the learners to choose: the allowed joint space.

`measure_joint_space("rts", "10v10")` samples states of a scenario from seeded playouts (both
teams play a built-in team, every unit's action replaced by a random legal one with probability
`noise`, so that the states range from the spawn to the thick of the fight), and reports, for
each constraint library and constraint set (none, unary only, pair only, all), the mean over the
states of log10 of the number of allowed joint actions of team 0, the share of the units with
two or more legal actions that the set's unary constraints leave only one, and the share of
states in which the set cannot hold (the learners then fall back to its unary constraints, then
none, and so does the count).

    python -m ai.learners.joint_space --game rts --scenario 10v10 [--states 200] [--seed 1] [--aim 3] [--json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from ai.learners.config import CONSTRAINT_LIBRARIES
from ai.learners.linear import domain_class, make_domain, problem_from
from ai.learners.selection import count_feasible
from ai.registry import make_team
from ai.team import MatchInfo
from arena.games import TickRng, get_game
from arena.games.base import ArenaError
from arena.seeding import derive_seed

CONSTRAINT_SETS = ("none", "unary", "pair", "all")
PLAYOUT_TEAMS = {"rts": ("aggressive", "aggressive"), "soccer": ("scripted", "aggressive")}
"""The built-in teams whose (noisy) playouts give the sampled states."""


def sample_observations(game_name: str, scenario: str, states: int, seed: int, *, every: int = 3,
                        noise: float = 0.25) -> list[dict[str, Any]]:
    """Team 0's observations in `states` states of seeded playouts, one every `every` ticks."""
    if states < 1:
        raise ArenaError(f"states must be >= 1, got {states}")
    if not 0.0 <= noise <= 1.0:
        raise ArenaError(f"noise must be within [0, 1], got {noise}")
    game = get_game(game_name)
    config = game.make_config(scenario)
    specs = PLAYOUT_TEAMS.get(game.name, ("random", "random"))
    found: list[dict[str, Any]] = []
    playout = 0
    while len(found) < states:
        match_seed = derive_seed(seed, playout)
        state, ticks = game.initial_state(config, match_seed), TickRng(match_seed)
        noise_rng = np.random.default_rng(derive_seed(match_seed, 7))
        teams = []
        for side, spec in enumerate(specs):
            team = make_team(spec, game.name)
            units = tuple(int(u) for u in game.team_units(config, side))
            team.reset(MatchInfo(game.name, game.rules_id, scenario, config, side, units, game.num_actions(config),
                                 game.action_names(config)), derive_seed(match_seed, side))
            teams.append((team, units))
        while not game.is_terminal(state) and len(found) < states:
            if state.tick % every == 0:
                found.append(game.observe(state, 0))
            mask = game.legal_actions(state)
            actions = np.zeros(len(mask), dtype=np.int64)
            for side, (team, units) in enumerate(teams):
                chosen = team.act(game.observe(state, side))
                if isinstance(chosen, dict):
                    chosen = [chosen.get(u, 0) for u in units]
                actions[list(units)] = np.asarray(chosen, dtype=np.int64)
            for unit in np.flatnonzero(noise_rng.random(len(mask)) < noise):
                actions[unit] = noise_rng.choice(np.flatnonzero(mask[unit]))
            state, _ = game.step(state, actions, ticks.for_tick(state.tick))
        playout += 1
    return found


@dataclass
class _Tally:
    log10: list[float]
    single: int = 0
    choosers: int = 0
    infeasible: int = 0


def measure_joint_space(game_name: str, scenario: str, states: int = 200, seed: int = 1,
                        libraries: tuple[str, ...] = CONSTRAINT_LIBRARIES, aim: int = 0) -> dict[str, Any]:
    """Per library and constraint set: mean log10 allowed joint actions, share of choosing units
    (two or more legal actions) left one, share of states where the set cannot hold; `aim`: the
    RTS learners' aimed holds per marine (see `ai.learners.rts_domain`)."""
    game = get_game(game_name)
    if aim and not domain_class(game.name).aims:
        raise ArenaError(f"aim is for games whose units aim, not {game.name}")
    config = game.make_config(scenario)
    observations = sample_observations(game_name, scenario, states, seed)
    rows = []
    for library in libraries:
        domain = make_domain(game.name, config, library, aim)
        tallies = {name: _Tally([]) for name in CONSTRAINT_SETS}
        for obs in observations:
            decision = domain.decide(obs)
            mask = decision.mask
            n_actions = mask.shape[1]
            zeros, no_edges = np.zeros(mask.shape), np.zeros((0, 2), dtype=np.int64)
            no_pairs = np.zeros((0, n_actions, n_actions))
            choosers = mask.sum(axis=1) >= 2
            for name, tally in tallies.items():
                active = [c for c in decision.constraints if name == "all" or c.kind == name
                          or (name == "pair" and c.kind == "group")]
                # As the learners do: a set that cannot hold falls back to its unary constraints, then none.
                for applied in (active, [c for c in active if c.kind == "unary"], []):
                    problem = problem_from(mask, zeros, no_edges, no_pairs, applied, domain.min_choices)
                    count = count_feasible(problem)
                    if count:
                        break
                tally.log10.append(math.log10(count))
                tally.infeasible += applied is not active  # the whole set could not hold
                allowed = np.array([m.sum() for m in problem.masks or ()])
                tally.single += int((allowed[choosers] == 1).sum())
                tally.choosers += int(choosers.sum())
        for name, tally in tallies.items():
            rows.append({"library": library, "constraints": name, "log10_joint": round(float(np.mean(tally.log10)), 2),
                         "single_allowed": round(tally.single / max(1, tally.choosers), 3),
                         "infeasible": round(tally.infeasible / len(observations), 3)})
    return {"game": game.name, "scenario": scenario, "states": len(observations), "seed": seed, "aim": aim,
            "rows": rows}


def joint_space_markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table."""
    aiming = f", {report['aim']} aimed holds per marine" if report.get("aim") else ""
    title = (f"{report['game']} {report['scenario']}: team 0 in {report['states']} sampled states "
             f"(seed {report['seed']}){aiming}; pair sets include group constraints")
    lines = [title,
             "", "| library | constraints | log10 allowed joint actions | choosing units left one action | states where the set cannot hold |",
             "|---|---|---|---|---|"]
    for row in report["rows"]:
        lines.append(f"| {row['library']} | {row['constraints']} | {row['log10_joint']:.2f} | "
                     f"{100 * row['single_allowed']:.1f}% | {100 * row['infeasible']:.1f}% |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ai.learners.joint_space", description=__doc__.split("\n\n")[0])
    parser.add_argument("--game", required=True)
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--states", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--aim", type=int, default=0, help="RTS: aimed holds per marine (the learners' aim_targets)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        report = measure_joint_space(args.game, args.scenario, args.states, args.seed, aim=args.aim)
    except (ArenaError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report) if args.json else joint_space_markdown(report), end="" if not args.json else "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
