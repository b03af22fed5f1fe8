"""Grid tag (`tag_v1`): cross the field to the far edge without being tagged in the other half.

Two teams of `players` start on their back edges (team 0 the west, team 1 the east).  Every tick
each player stays or steps N, E, S or W; the steps are made one player at a time in an order drawn
from the tick's generator, and a step into a cell a living player holds is blocked, so no two
players ever share a cell.  Then a player standing in the other team's home half next to (four
neighbours) a living opponent who is at home is tagged: it is out for the rest of the game.  A
player who reaches the far edge scores a crossing and goes back to the nearest free cell of its own
back edge.  The first team to `target_score` crossings wins; a team with nobody left loses; at
`max_ticks` the team with more crossings wins.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arena.games.base import ConfigError, Event, Game, Outcome, TickRng, hash_ints, le_array
from arena.games.config import config_to_data
from arena.games.scenarios import packaged_scenarios

from .config import TagConfig

STAY, NORTH, EAST, SOUTH, WEST = range(5)
ACTION_NAMES = ("stay", "north", "east", "south", "west")
STEPS = ((0, 0), (0, -1), (1, 0), (0, 1), (-1, 0))
"""(dx, dy) of each action; y grows south."""
OUTCOME_REASONS = ("target_score", "elimination", "max_ticks")


@dataclass(frozen=True, eq=False)
class TagState:
    """One tick of grid tag.  Arrays are per unit in id order (team 0's first) and never mutated."""

    config: TagConfig
    tick: int
    x: np.ndarray
    y: np.ndarray
    alive: np.ndarray
    score: tuple[int, int]
    outcome: Outcome | None = None


def _config_digest(config: TagConfig) -> bytes:
    return hashlib.blake2b(json.dumps(config_to_data(config), sort_keys=True).encode(), digest_size=16).digest()


def _frozen(array: np.ndarray) -> np.ndarray:
    array.setflags(write=False)
    return array


class Tag(Game[TagConfig, TagState]):
    """Grid tag, rules version 1."""

    name = "tag"
    version = 1
    config_type = TagConfig

    def scenarios(self) -> dict[str, dict[str, Any]]:
        return packaged_scenarios(Path(__file__).parent, self.name)

    def num_units(self, config: TagConfig) -> int:
        return 2 * config.players

    def num_actions(self, config: TagConfig) -> int:
        return len(ACTION_NAMES)

    def action_names(self, config: TagConfig) -> tuple[str, ...]:
        return ACTION_NAMES

    def unit_teams(self, config: TagConfig) -> np.ndarray:
        return np.repeat(np.arange(2, dtype=np.int64), config.players)

    @staticmethod
    def home_column(config: TagConfig, team: int) -> int:
        """The back edge a team starts on and returns to (the far edge of the other team)."""
        return 0 if team == 0 else config.width - 1

    @staticmethod
    def at_home(config: TagConfig, team: int, x: int) -> bool:
        """Whether column `x` lies in `team`'s home half."""
        return x < config.half_width if team == 0 else x >= config.width - config.half_width

    def initial_state(self, config: TagConfig, seed: int) -> TagState:
        rows = TickRng(seed).for_setup().choice(config.height, config.players, replace=False).astype(np.int64)
        x = np.concatenate([np.zeros(config.players, np.int64), np.full(config.players, config.width - 1, np.int64)])
        y = np.concatenate([rows, rows])
        return TagState(config, 0, _frozen(x), _frozen(y), _frozen(np.ones(2 * config.players, bool)), (0, 0))

    def legal_actions(self, state: TagState) -> np.ndarray:
        config = state.config
        n = self.num_units(config)
        mask = np.zeros((n, len(ACTION_NAMES)), dtype=bool)
        mask[:, STAY] = True
        if state.outcome is not None:
            return mask
        live = state.alive
        mask[:, NORTH] = live & (state.y > 0)
        mask[:, EAST] = live & (state.x < config.width - 1)
        mask[:, SOUTH] = live & (state.y < config.height - 1)
        mask[:, WEST] = live & (state.x > 0)
        return mask

    def _step(self, state: TagState, joint: np.ndarray, rng: np.random.Generator, events: list[Event]) -> TagState:
        config = state.config
        n = self.num_units(config)
        teams = self.unit_teams(config).tolist()
        xs, ys, alive = state.x.tolist(), state.y.tolist(), state.alive.tolist()
        taken = {(xs[u], ys[u]) for u in range(n) if alive[u]}
        for unit in rng.permutation(n).tolist():
            action = int(joint[unit])
            if action == STAY or not alive[unit]:
                continue
            dx, dy = STEPS[action]
            target = (xs[unit] + dx, ys[unit] + dy)
            if target in taken:
                continue
            taken.discard((xs[unit], ys[unit]))
            taken.add(target)
            xs[unit], ys[unit] = target

        tagged: dict[int, int] = {}
        for unit in range(n):
            team = teams[unit]
            if not alive[unit] or not self.at_home(config, 1 - team, xs[unit]):
                continue
            for other in range(n):
                if (teams[other] != team and alive[other] and self.at_home(config, 1 - team, xs[other])
                        and abs(xs[other] - xs[unit]) + abs(ys[other] - ys[unit]) == 1):
                    tagged[unit] = other
                    break
        for unit, by in tagged.items():
            alive[unit] = False
            events.append({"type": "tag", "unit": by, "target": unit, "team": teams[by]})

        score = list(state.score)
        for unit in range(n):
            team = teams[unit]
            if alive[unit] and xs[unit] == self.home_column(config, 1 - team):
                score[team] += 1
                events.append({"type": "crossing", "unit": unit, "team": team, "score": list(score)})
                taken.discard((xs[unit], ys[unit]))
                xs[unit], ys[unit] = self._free_cell(config, team, ys[unit], taken)
                taken.add((xs[unit], ys[unit]))

        tick = state.tick + 1
        outcome = self._outcome(config, tick, score, alive, teams)
        if outcome is not None:
            events.append({"type": "game_over", **outcome.to_data()})
        return TagState(config, tick, _frozen(np.array(xs, np.int64)), _frozen(np.array(ys, np.int64)),
                        _frozen(np.array(alive, bool)), (score[0], score[1]), outcome)

    def _free_cell(self, config: TagConfig, team: int, row: int, taken: set[tuple[int, int]]) -> tuple[int, int]:
        """The free cell nearest to (own back edge, `row`): its own edge first, then inward."""
        home = self.home_column(config, team)
        inward = 1 if team == 0 else -1
        for step in range(config.width):
            column = home + inward * step
            for y in sorted(range(config.height), key=lambda r: (abs(r - row), r)):
                if (column, y) not in taken:
                    return column, y
        raise AssertionError("no free cell: the config admits more players than cells")

    @staticmethod
    def _outcome(config: TagConfig, tick: int, score: list[int], alive: list[bool], teams: list[int]) -> Outcome | None:
        def leader() -> int | None:
            return None if score[0] == score[1] else int(score[1] > score[0])

        if max(score) >= config.target_score:
            return Outcome(leader(), (score[0], score[1]), "target_score")
        standing = [any(a for a, t in zip(alive, teams) if t == side) for side in (0, 1)]
        if not all(standing):
            winner = None if not any(standing) else standing.index(True)
            return Outcome(winner, (score[0], score[1]), "elimination")
        if tick >= config.max_ticks:
            return Outcome(leader(), (score[0], score[1]), "max_ticks")
        return None

    def alive(self, state: TagState) -> np.ndarray:
        return state.alive

    def observe(self, state: TagState, team: int | None) -> dict[str, Any]:
        """The whole field is visible to everyone; a team's view adds its units and their legal actions."""
        config = state.config
        view: dict[str, Any] = {
            "game": self.rules_id,
            "tick": state.tick,
            "team": team,
            "width": config.width,
            "height": config.height,
            "half_width": config.half_width,
            "unit_team": _frozen(self.unit_teams(config)),
            "x": state.x,
            "y": state.y,
            "alive": state.alive,
            "score": state.score,
            "done": state.outcome is not None,
        }
        if team is not None:
            units = self.team_units(config, team)
            view["units"] = units
            view["mask"] = self.legal_actions(state)[units]
        return view

    def render_text(self, state: TagState) -> str:
        config = state.config
        rows = [["." for _ in range(config.width)] for _ in range(config.height)]
        for unit in range(self.num_units(config)):
            team, index = divmod(unit, config.players)
            letter = chr((ord("A") if team == 0 else ord("a")) + index % 26)
            rows[int(state.y[unit])][int(state.x[unit])] = letter if state.alive[unit] else "x"
        head = f"tag_v{self.version} tick {state.tick}/{config.max_ticks}  crossings {state.score[0]}-{state.score[1]}"
        if state.outcome is not None:
            o = state.outcome
            head += f"  over: {'draw' if o.winner is None else f'team {o.winner} wins'} ({o.reason})"
        return "\n".join([head, *("".join(r) for r in rows)])

    def rewards(self, prev: TagState, state: TagState, events: list[Event]) -> np.ndarray:
        """Crossings gained less the opponent's."""
        gained = [state.score[t] - prev.score[t] for t in (0, 1)]
        return np.array([gained[0] - gained[1], gained[1] - gained[0]], dtype=np.float64)

    def local_rewards(self, prev: TagState, state: TagState, events: list[Event]) -> np.ndarray:
        """+1 to a player who crosses, +0.5 to a tagger, -1 to the tagged."""
        rewards = np.zeros(self.num_units(state.config), dtype=np.float64)
        for event in events:
            if event["type"] == "crossing":
                rewards[event["unit"]] += 1.0
            elif event["type"] == "tag":
                rewards[event["unit"]] += 0.5
                rewards[event["target"]] -= 1.0
        return rewards

    def statistics(self, events: list[Event], stats: dict[str, Any] | None) -> dict[str, Any]:
        stats = stats if stats is not None else {"crossings": [0, 0], "tags": [0, 0]}
        for event in events:
            if event["type"] == "crossing":
                stats["crossings"][event["team"]] += 1
            elif event["type"] == "tag":
                stats["tags"][event["team"]] += 1
        return stats

    def state_to_data(self, state: TagState) -> dict[str, Any]:
        return {
            "tick": state.tick,
            "x": state.x.tolist(),
            "y": state.y.tolist(),
            "alive": state.alive.tolist(),
            "score": list(state.score),
            "outcome": None if state.outcome is None else state.outcome.to_data(),
        }

    def state_from_data(self, config: TagConfig, data: dict[str, Any]) -> TagState:
        n = self.num_units(config)
        try:
            x = np.array(data["x"], dtype=np.int64)
            y = np.array(data["y"], dtype=np.int64)
            alive = np.array(data["alive"], dtype=bool)
            score = (int(data["score"][0]), int(data["score"][1]))
            tick = int(data["tick"])
            raw = data.get("outcome")
            outcome = None if raw is None else Outcome(raw["winner"], (int(raw["score"][0]), int(raw["score"][1])),
                                                       str(raw["reason"]))
        except (KeyError, TypeError, ValueError, IndexError) as exc:
            raise ConfigError("state", f"malformed tag state data: {type(exc).__name__}: {exc}") from None
        if not (x.shape == y.shape == alive.shape == (n,)):
            raise ConfigError("state", f"tag state data needs {n} x, y and alive values")
        if outcome is not None and outcome.reason not in OUTCOME_REASONS:
            raise ConfigError("state", f"unknown outcome reason {outcome.reason!r}")
        return TagState(config, tick, _frozen(x), _frozen(y), _frozen(alive), score, outcome)

    def _hash_parts(self, state: TagState) -> list[bytes | np.ndarray]:
        outcome = state.outcome
        return [
            _config_digest(state.config),
            hash_ints(state.tick, state.score[0], state.score[1],
                      -2 if outcome is None else (-1 if outcome.winner is None else outcome.winner),
                      -1 if outcome is None else OUTCOME_REASONS.index(outcome.reason)),
            le_array(state.x),
            le_array(state.y),
            le_array(state.alive.astype(np.int64)),
        ]
