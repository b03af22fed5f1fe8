"""The TD errors of a trained team's bottom level along greedy matches, by what the step holds.

    python -m ai.learners.td_errors runs/x/team.npz --game rts --scenario 10v10 --opponent aggressive

The team plays side 0 of `--matches` greedy matches (seeds `--seed`, `--seed` + 1, ...); at each
of its decisions the value Q(s, a) of the joint action it chose is recorded with its living units,
and each step's one-step error ``delta = r + gamma Q(s', a') - Q(s, a)`` (at the last step, ``r -
Q(s, a)``) is put in one of three groups: the steps in which one of its own units died, the last
step, and the others.  A value that is consistent with its own play has errors near 0 in every
group; "Why RTS learning fell" (docs/results.md) used it to find that without the dead marines'
term (`dead_feature`) the steps with a death have a clearly positive mean error: a death took the
dead marine's (negative) share out of Q and read as relief.  The table also gives the value of the
first decision beside the discounted return that followed it."""

from __future__ import annotations

import argparse
import json
import sys
from dataclasses import dataclass
from typing import Any

import numpy as np

from ai.learners.config import CENTRALIZED
from ai.learners.domain import Decision
from ai.learners.linear import LinearLearner
from ai.registry import make_team
from arena.games.base import ArenaError
from arena.match import Match, MatchSetup, TimeBudget


@dataclass
class _Step:
    value: float
    living: int
    reward: float = 0.0
    """The reward that followed the decision, until the next one."""


class _RecordingLearner(LinearLearner):
    """A greedy learner that records the value and the living units of each joint action it chooses."""

    def __init__(self, kind: str = "cgrl", config: Any = None, seed: int = 0) -> None:
        super().__init__(kind, config, seed)
        self.steps: list[_Step] = []

    def _choose_joint(self, decision: Decision, switches: Any, epsilon: float) -> tuple[np.ndarray, list[Any]]:
        joint, applied = super()._choose_joint(decision, switches, epsilon)
        self._record(decision, joint)
        return joint, applied

    def _independent(self, decision: Decision, epsilon: float) -> np.ndarray:
        joint = super()._independent(decision, epsilon)
        self._record(decision, joint)
        return joint

    def _record(self, decision: Decision, joint: np.ndarray) -> None:
        living = len(joint) if decision.alive is None else int(np.count_nonzero(decision.alive))
        self.steps.append(_Step(self._q(decision, joint), living))

    def reward(self, team_reward: float, unit_rewards: np.ndarray, done: bool) -> None:
        if self.steps:
            self.steps[-1].reward += team_reward


def td_errors(team_file: str, game: str, scenario: str, opponent: str, matches: int, seed: int) -> dict[str, Any]:
    """The mean TD error per group of steps over `matches` greedy matches (see the module's docs)."""
    if matches < 1:
        raise ArenaError(f"matches must be >= 1, got {matches}")
    learner = _RecordingLearner.load(team_file)
    assert isinstance(learner, _RecordingLearner)  # `load` builds its own class
    if learner.kind not in CENTRALIZED:
        raise ArenaError(f"{team_file} is a {learner.kind} team: the TD errors are the centralized learners' "
                         f"({', '.join(CENTRALIZED)}), whose one Q sums the team's terms")
    gamma = learner.config.gamma
    groups: dict[str, list[float]] = {"own unit died": [], "other steps": [], "last step": []}
    start_values, start_returns = [], []
    for k in range(matches):
        learner.steps = []
        setup = MatchSetup(game=game, teams=(learner.kind, opponent), scenario=scenario, seed=seed + k,
                           budget=TimeBudget(enforce=False))
        Match(setup, teams=[learner, make_team(opponent, game)]).run()
        steps = learner.steps
        if not steps:
            continue
        for now, after in zip(steps, steps[1:]):
            group = "own unit died" if after.living < now.living else "other steps"
            groups[group].append(now.reward + gamma * after.value - now.value)
        groups["last step"].append(steps[-1].reward - steps[-1].value)
        start_values.append(steps[0].value)
        start_returns.append(sum(step.reward * gamma ** t for t, step in enumerate(steps)))
    return {"team": team_file, "game": game, "scenario": scenario, "opponent": opponent, "matches": matches,
            "seed": seed, "gamma": gamma,
            "groups": {name: {"steps": len(errors), "mean": float(np.mean(errors)) if errors else None}
                       for name, errors in groups.items()},
            "first_value": float(np.mean(start_values)), "first_return": float(np.mean(start_returns))}


def td_errors_markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table."""
    lines = [f"{report['team']} against {report['opponent']} ({report['game']} {report['scenario']}), "
             f"{report['matches']} greedy matches from seed {report['seed']}, gamma {report['gamma']:g}",
             "", "| steps | count | mean TD error |", "|---|---|---|"]
    for name, group in report["groups"].items():
        mean = "-" if group["mean"] is None else f"{group['mean']:+.3f}"
        lines.append(f"| {name} | {group['steps']} | {mean} |")
    lines.append("")
    lines.append(f"first decision: Q {report['first_value']:+.2f}, discounted return {report['first_return']:+.2f}")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ai.learners.td_errors", description=__doc__.split("\n\n")[0])
    parser.add_argument("team", help="a trained team file (team.npz)")
    parser.add_argument("--game", required=True)
    parser.add_argument("--scenario", required=True)
    parser.add_argument("--opponent", required=True)
    parser.add_argument("--matches", type=int, default=4)
    parser.add_argument("--seed", type=int, default=900001)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    try:
        report = td_errors(args.team, args.game, args.scenario, args.opponent, args.matches, args.seed)
    except (ArenaError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(report) if args.json else td_errors_markdown(report), end="" if not args.json else "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
