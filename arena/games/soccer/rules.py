"""The rules of the grid soccer (`soccer_v1`), as pure functions over struct-of-arrays states.

The field is `width` x `height` cells, x growing east and y south.  Units ``0..n-1`` are team 0,
which attacks the east goal (the goal line beyond the last column, x = width), and ``n..2n-1``
team 1, which attacks the west goal (x = -1).  The goal mouths are the middle `goal_width` rows
of both edges.  The ball is always held by exactly one player, `ball_holder`.

Actions per player: ``0 STAY``, ``1 N``, ``2 E``, ``3 S``, ``4 W``, ``5 SHOOT``, then
``PASS + j`` (``PASS_1`` ...) passes to the j-th *other* teammate in id order (4 v 4: 9 actions,
8 v 8: 13).  Shoot and pass are legal for the carrier only; moves off the field are legal (they
fail, except the carrier's step over its attacking goal line inside the mouth, which scores).

Tick phases:

1. validate (the base class; a shot or pass by a non-carrier becomes ``STAY``);
2. the carrier's ball action, from the positions at the tick's start:
   ``PASS``: walk the Bresenham line from passer to receiver, endpoints excluded; the first
   opponent on it intercepts and takes the ball, else the receiver has it.
   ``SHOOT``: along the carrier's row toward the goal it attacks; the opponent on that row
   nearest the carrier, between it and the goal line, blocks and takes the ball.  Otherwise a
   shot from a mouth row at most `shoot_range` columns off the goal line (d = 1 on the last
   column) scores with probability ``1 - (d - 1) / shoot_range`` (one ``rng.random()``); a miss,
   or a shot from out of range, gives the ball to the defender nearest the goal's centre (squared
   distance to the middle of the mouth on the goal line; ties: lowest id);
3. movement: the movers (actions N/E/S/W) step one at a time in the order
   ``rng.permutation`` draws over their ids (no draw for a single mover).  "The carrier" is
   whoever holds the ball at that moment (a pass receiver can dribble on the same tick).  A step
   off the field fails, except the carrier's step over its attacking goal line inside the mouth
   (a goal).  A step into an occupied cell fails; if the mover carries the ball and the occupant is
   an opponent, the occupant takes it (a steal); if the occupant is the opposing carrier, the
   mover tackles: one ``rng.random() < tackle_p`` wins it the ball;
4. goal check.  A goal ends the tick's play at once: after a goal by a shot nobody moves, after a
   dribble goal the remaining movers do not move.  The score goes up and, unless the game ends
   there, the team that conceded kicks off (positions drawn from the tick's generator after every
   other draw of the tick).  When the game ends on a goal there is no kick-off: the players stay
   where they are and the scorer keeps the ball.

Kick-off: both teams in the mirrored formation of the config (`formation`, or the automatic one),
each player moved up to `kickoff_jitter` cells per axis inside its own half (one
``rng.random(2n)`` draw, players in id order; a player never takes a cell already taken or
reserved by a later player's formation cell), the ball with the kicking team's most central
player (squared distance to the field's centre; ties: lowest id).  The first kick-off goes to a
coin flip drawn, before the positions, from ``TickRng(seed).for_setup()``.

End: at `max_ticks`, or at the first goal with `end_on_goal`; more goals wins.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arena.games.base import ConfigError, Event, Game, Outcome, TickRng, hash_ints, le_array
from arena.games.config import config_to_data
from arena.games.scenarios import packaged_scenarios
from arena.games.soccer.config import SoccerConfig, auto_formation

ACTION_NAMES = ("STAY", "N", "E", "S", "W", "SHOOT")
"""The fixed actions; ``PASS + j`` for j in 0..players-2 follow (see `action_names_for`)."""
STAY, NORTH, EAST, SOUTH, WEST, SHOOT = range(6)
PASS = 6
"""Action ``PASS + j`` passes to the j-th other teammate of the carrier, in id order."""
DX = (0, 0, 1, 0, -1)
DY = (0, -1, 0, 1, 0)
OUTCOME_REASONS = ("max_ticks", "goal")


def action_names_for(config: SoccerConfig) -> tuple[str, ...]:
    """Every action's name for a config: the fixed six, then ``PASS_1`` .. ``PASS_{players-1}``."""
    return ACTION_NAMES + tuple(f"PASS_{j + 1}" for j in range(config.players - 1))


def _frozen(values: Any, dtype: Any = np.int64) -> np.ndarray:
    array = np.array(values, dtype=dtype)
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class SoccerStatic:
    """Facts fixed for a whole game, shared (never copied) by all its states."""

    players: int
    num_actions: int
    team: np.ndarray
    team_list: tuple[int, ...]
    units: tuple[np.ndarray, np.ndarray]
    """Each team's unit ids."""
    pass_targets: tuple[tuple[int, ...], ...]
    """Per unit: the receiver of ``PASS + j``."""
    masks: tuple[np.ndarray, ...]
    """Per ball holder: the legal-action mask of all units (read-only)."""
    team_masks: tuple[tuple[np.ndarray, np.ndarray], ...]
    """Per ball holder: the masks of each team's units (read-only)."""
    over_mask: np.ndarray
    alive: np.ndarray
    formation: tuple[tuple[int, int], ...]
    """Kick-off cell of every unit (team 1 mirrored)."""
    goal_rows: tuple[int, int]
    goal_rows_array: np.ndarray
    config_digest: bytes


@dataclass(frozen=True, eq=False)
class SoccerState:
    """One moment of a soccer game.  Arrays are indexed by unit id, read-only and never mutated."""

    config: SoccerConfig
    static: SoccerStatic
    tick: int
    x: np.ndarray
    y: np.ndarray
    ball_holder: int
    score: np.ndarray
    """Goals per team, shape (2,)."""
    outcome: Outcome | None


@functools.lru_cache(maxsize=64)
def _static(config: SoccerConfig) -> SoccerStatic:
    """The static facts of a config, cached: a state rebuilt from data shares them."""
    return _build_static(config)


def _build_static(config: SoccerConfig) -> SoccerStatic:
    n = config.players
    num_actions = PASS + n - 1
    team_list = (0,) * n + (1,) * n
    team = _frozen(team_list)
    units = (_frozen(range(n)), _frozen(range(n, 2 * n)))
    pass_targets = tuple(
        tuple(k for k in range(base, base + n) if k != i) for base in (0, n) for i in range(base, base + n)
    )
    base_mask = np.zeros((2 * n, num_actions), dtype=bool)
    base_mask[:, :SHOOT] = True
    masks, team_masks = [], []
    for holder in range(2 * n):
        mask = base_mask.copy()
        mask[holder] = True
        mask.flags.writeable = False
        masks.append(mask)
        team_masks.append((_frozen(mask[:n], bool), _frozen(mask[n:], bool)))
    over_mask = np.zeros((2 * n, num_actions), dtype=bool)
    over_mask[:, STAY] = True
    over_mask.flags.writeable = False
    cells = list(config.formation) if config.formation else auto_formation(config)
    formation = tuple((x, y) for x, y in cells) + tuple((config.width - 1 - x, y) for x, y in cells)
    digest = hashlib.blake2b(json.dumps(config_to_data(config), sort_keys=True).encode(), digest_size=16).digest()
    return SoccerStatic(
        players=n,
        num_actions=num_actions,
        team=team,
        team_list=team_list,
        units=units,
        pass_targets=pass_targets,
        masks=tuple(masks),
        team_masks=tuple(team_masks),
        over_mask=over_mask,
        alive=_frozen(np.ones(2 * n, dtype=bool), bool),
        formation=formation,
        goal_rows=config.goal_rows,
        goal_rows_array=_frozen(config.goal_rows),
        config_digest=digest,
    )


def bresenham(x0: int, y0: int, x1: int, y1: int) -> list[tuple[int, int]]:
    """The cells of the line from (x0, y0) to (x1, y1), both endpoints included, in walk order.

    The walk depends only on |dx| and |dy|; the signs only orient it, so mirroring both
    endpoints mirrors every cell (the rules are left-right symmetric).
    """
    dx, sx = abs(x1 - x0), (1 if x0 < x1 else -1)
    dy, sy = -abs(y1 - y0), (1 if y0 < y1 else -1)
    err = dx + dy
    cells = [(x0, y0)]
    while x0 != x1 or y0 != y1:
        e2 = 2 * err
        if e2 >= dy:
            err += dy
            x0 += sx
        if e2 <= dx:
            err += dx
            y0 += sy
        cells.append((x0, y0))
    return cells


class Soccer(Game[SoccerConfig, SoccerState]):
    """Grid soccer for teams (Littman 1994 extended with passes and shots)."""

    name = "soccer"
    version = 1
    config_type = SoccerConfig

    def scenarios(self) -> dict[str, dict[str, Any]]:
        return packaged_scenarios(Path(__file__).parent, self.name)

    def num_units(self, config: SoccerConfig) -> int:
        return 2 * config.players

    def num_actions(self, config: SoccerConfig) -> int:
        return PASS + config.players - 1

    def unit_teams(self, config: SoccerConfig) -> np.ndarray:
        return np.repeat(np.arange(2), config.players)

    def action_names(self, config: SoccerConfig) -> tuple[str, ...]:
        """Every action's name, pass actions included."""
        return action_names_for(config)

    def possession(self, state: SoccerState) -> int:
        """The team holding the ball."""
        return state.static.team_list[state.ball_holder]

    def initial_state(self, config: SoccerConfig, seed: int) -> SoccerState:
        static = _static(config)
        rng = TickRng(seed).for_setup()
        kicking = int(rng.integers(2))
        xs, ys, holder = _kickoff(config, static, rng, kicking)
        return SoccerState(config, static, 0, _frozen(xs), _frozen(ys), holder, _frozen([0, 0]), None)

    # -- the step ------------------------------------------------------------------------------
    def _validate(self, state: SoccerState, joint: np.ndarray, events: list[Event], strict: bool) -> np.ndarray:
        # Fast path for the common all-legal joint action; anything else takes the base's path.
        holder = state.ball_holder
        top = state.static.num_actions
        for unit, action in enumerate(joint.tolist()):
            if not 0 <= action < (top if unit == holder else SHOOT):
                return super()._validate(state, joint, events, strict)
        return joint

    def _illegal_reason(self, state: SoccerState, unit: int, action: int) -> str:
        if action >= SHOOT and unit != state.ball_holder:
            return "only the ball carrier may shoot or pass"
        return "action not legal for this unit now"

    def _step(self, s: SoccerState, joint: np.ndarray, rng: np.random.Generator, events: list[Event]) -> SoccerState:
        config, st = s.config, s.static
        team = st.team_list
        acts = joint.tolist()
        holder = s.ball_holder
        xs: list[int] | None = None
        ys: list[int] | None = None
        moved = False
        scorer, how = -1, ""

        # (2) The carrier's ball action, from the positions at the tick's start.
        action = acts[holder]
        if action >= SHOOT:
            xs, ys = s.x.tolist(), s.y.tolist()
            if action == SHOOT:
                holder, scored = _shoot(config, team, xs, ys, holder, rng, events)
                if scored:
                    scorer, how = s.ball_holder, "shot"
            else:
                holder = _pass(config, team, xs, ys, holder, st.pass_targets[holder][action - PASS], events)

        # (3) Movement in a random order.
        if scorer < 0:
            movers = [unit for unit, a in enumerate(acts) if STAY < a < SHOOT]
            if movers:
                if xs is None:
                    xs, ys = s.x.tolist(), s.y.tolist()
                assert ys is not None
                if len(movers) > 1:
                    movers = [movers[k] for k in rng.permutation(len(movers)).tolist()]
                width, height = config.width, config.height
                first, last = st.goal_rows
                tackle_p = config.tackle_p
                occupied = {xs[i] * height + ys[i]: i for i in range(len(xs))}
                for i in movers:
                    a = acts[i]
                    nx = xs[i] + DX[a]
                    ny = ys[i] + DY[a]
                    if 0 <= nx < width and 0 <= ny < height:
                        cell = nx * height + ny
                        j = occupied.get(cell)
                        if j is None:
                            del occupied[xs[i] * height + ys[i]]
                            occupied[cell] = i
                            xs[i] = nx
                            ys[i] = ny
                            moved = True
                        elif team[j] != team[i]:
                            if i == holder:
                                holder = j
                                events.append({"type": "steal", "unit": j, "team": team[j], "from": i})
                            elif j == holder:
                                success = bool(rng.random() < tackle_p)
                                events.append({"type": "tackle", "unit": i, "team": team[i], "target": j, "success": success})
                                if success:
                                    holder = i
                    elif i == holder and first <= ny <= last and nx == (width if team[i] == 0 else -1):
                        scorer, how = i, "dribble"
                        break

        # (4) Goal check, end check, kick-off.
        score = s.score
        if scorer >= 0:
            scoring = team[scorer]
            events.append({"type": "goal", "team": scoring, "unit": scorer, "how": how})
            goals = s.score.tolist()
            goals[scoring] += 1
            score = _frozen(goals)
        tick = s.tick + 1
        outcome = None
        if scorer >= 0 and config.end_on_goal:
            outcome = _outcome(score, "goal")
        elif tick >= config.max_ticks:
            outcome = _outcome(score, "max_ticks")
        if outcome is not None:
            events.append({"type": "game_over", **outcome.to_data(), "holder_team": team[holder]})
        elif scorer >= 0:
            kicking = 1 - team[scorer]
            xs, ys, holder = _kickoff(config, st, rng, kicking)
            moved = True
            events.append({"type": "kickoff", "team": kicking, "unit": holder})
        if moved:
            assert xs is not None and ys is not None
            x, y = _frozen(xs), _frozen(ys)
        else:
            x, y = s.x, s.y
        return SoccerState(config, st, tick, x, y, holder, score, outcome)

    # -- reading a state -----------------------------------------------------------------------
    def legal_actions(self, state: SoccerState) -> np.ndarray:
        if state.outcome is not None:
            return state.static.over_mask.copy()
        return state.static.masks[state.ball_holder].copy()

    def alive(self, state: SoccerState) -> np.ndarray:
        return state.static.alive

    def observe(self, state: SoccerState, team: int | None) -> dict[str, Any]:
        """The view of a team (or of spectators): arrays are the state's own, read-only."""
        st = state.static
        view: dict[str, Any] = {
            "game": self.rules_id,
            "tick": state.tick,
            "team": team,
            "width": state.config.width,
            "height": state.config.height,
            "unit_team": st.team,
            "x": state.x,
            "y": state.y,
            "ball_holder": state.ball_holder,
            "score": state.score,
            "goal_rows": st.goal_rows_array,
            "done": state.outcome is not None,
        }
        if team is not None:
            view["units"] = st.units[team]
            if state.outcome is not None:
                view["mask"] = st.over_mask[st.units[team]]
            else:
                view["mask"] = st.team_masks[state.ball_holder][team].copy()
        return view

    def render_text(self, state: SoccerState) -> str:
        config, st = state.config, state.static
        n = st.players
        width, height = config.width, config.height
        first, last = st.goal_rows
        holder = state.ball_holder
        goals = state.score.tolist()

        def letter(unit: int) -> str:
            return chr(ord("A") + unit) if unit < n else chr(ord("a") + unit - n)

        header = f"soccer_v{self.version} tick {state.tick}/{config.max_ticks}  score {goals[0]}-{goals[1]}"
        header += f"  ball {letter(holder)} (unit {holder}, team {st.team_list[holder]})"
        if state.outcome is not None:
            o = state.outcome
            header += f"  over: {'draw' if o.winner is None else f'team {o.winner} wins'} ({o.reason})"
        lines = [
            header,
            f"{letter(0)}-{letter(n - 1)} team 0 (attacks east), {letter(n)}-{letter(2 * n - 1)} team 1 "
            "(attacks west), * ball, # goal mouth",
            "+" + "-" * (2 * width) + "+",
        ]
        grid = [[". "] * width for _ in range(height)]
        for unit, (x, y) in enumerate(zip(state.x.tolist(), state.y.tolist())):
            grid[y][x] = letter(unit) + ("*" if unit == holder else " ")
        for row, cells in enumerate(grid):
            edge = "#" if first <= row <= last else "|"
            lines.append(edge + "".join(cells) + edge)
        lines.append(lines[2])
        return "\n".join(lines) + "\n"

    def rewards(self, prev: SoccerState, state: SoccerState, events: list[Event]) -> np.ndarray:
        """+1 to the team that scored this tick, -1 to the other, else 0."""
        g0 = int(state.score[0] - prev.score[0])
        g1 = int(state.score[1] - prev.score[1])
        return np.array([g0 - g1, g1 - g0], dtype=np.float64)

    def local_rewards(self, prev: SoccerState, state: SoccerState, events: list[Event]) -> np.ndarray:
        """Each player gets its team's reward."""
        per_unit: np.ndarray = self.rewards(prev, state, events)[state.static.team]
        return per_unit

    def statistics(self, events: list[Event], stats: dict[str, Any] | None) -> dict[str, Any]:
        """Fold one tick's events into per-team counts; call once per tick, `stats=None` first.

        Keys (per team lists): goals, shots, passes (completed), interceptions (won), tackles
        (attempted), tackles_won, steals (won), possession (ticks at whose end the team held the
        ball), and invalid_actions (a total).

        Possession is counted from the events alone: every change of the ball holder is an event
        that names the team holding the ball before and after it (pass, interception, shot,
        goal, kickoff, tackle, steal), and ``game_over`` carries ``holder_team``.  Ticks before
        the first such event are counted once it tells which team had the ball.  While the game
        runs, two private keys (``_ball_team``, ``_pending``) hold that bookkeeping; they are
        removed at ``game_over``.
        """
        if stats is None:
            stats = {
                "goals": [0, 0], "shots": [0, 0], "passes": [0, 0], "interceptions": [0, 0],
                "tackles": [0, 0], "tackles_won": [0, 0], "steals": [0, 0], "possession": [0, 0],
                "invalid_actions": 0, "_ball_team": None, "_pending": 0,
            }
        ball = stats.get("_ball_team")
        over = False
        for event in events:
            kind = event["type"]
            before = after = None
            if kind == "invalid_action":
                stats["invalid_actions"] += 1
                continue
            if kind == "game_over":
                # Without an earlier holder event the ball never changed teams: it is still there.
                over = True
                before = after = event.get("holder_team")
            else:
                team: int = event.get("team", 0)  # every event kind below names its team
                if kind == "pass":
                    stats["passes"][team] += 1
                    before = after = team
                elif kind == "interception":
                    stats["interceptions"][1 - team] += 1
                    before, after = team, 1 - team
                elif kind == "shot":
                    stats["shots"][team] += 1
                    before = team
                    after = team if event["by"] is None else 1 - team
                elif kind == "goal":
                    stats["goals"][team] += 1
                    before = after = team
                elif kind == "kickoff":
                    after = team
                elif kind == "tackle":
                    stats["tackles"][team] += 1
                    before = 1 - team
                    if event["success"]:
                        stats["tackles_won"][team] += 1
                        after = team
                    else:
                        after = before
                elif kind == "steal":
                    stats["steals"][team] += 1
                    before, after = 1 - team, team
            if ball is None and before is not None:
                stats["possession"][before] += stats["_pending"]
                stats["_pending"] = 0
            if after is not None:
                ball = after
        if ball is None:
            stats["_pending"] = stats.get("_pending", 0) + 1
        else:
            stats["possession"][ball] += 1
        stats["_ball_team"] = ball
        if over:
            stats.pop("_ball_team", None)
            stats.pop("_pending", None)
        return stats

    # -- plain data ----------------------------------------------------------------------------
    def state_to_data(self, state: SoccerState) -> dict[str, Any]:
        return {
            "tick": state.tick,
            "x": state.x.tolist(),
            "y": state.y.tolist(),
            "ball_holder": state.ball_holder,
            "score": state.score.tolist(),
            "outcome": state.outcome.to_data() if state.outcome else None,
        }

    def state_from_data(self, config: SoccerConfig, data: dict[str, Any]) -> SoccerState:
        static = _static(config)
        n = 2 * config.players
        if not isinstance(data, dict):
            raise ConfigError("state", f"expected a table, got {type(data).__name__}")
        unknown = sorted(set(data) - {"tick", "x", "y", "ball_holder", "score", "outcome"})
        if unknown:
            raise ConfigError(f"state.{unknown[0]}", "unknown state field")
        tick = _int_field(data, "tick")
        xs = _int_list(data, "x", n)
        ys = _int_list(data, "y", n)
        holder = _int_field(data, "ball_holder")
        score = _int_list(data, "score", 2)
        if not 0 <= tick <= config.max_ticks:
            raise ConfigError("state.tick", f"must lie in 0..{config.max_ticks}, got {tick}")
        for i, (x, y) in enumerate(zip(xs, ys)):
            if not (0 <= x < config.width and 0 <= y < config.height):
                raise ConfigError("state", f"unit {i} stands off the {config.width} x {config.height} field at {[x, y]}")
        if len(set(zip(xs, ys))) != n:
            raise ConfigError("state", "two players share a cell")
        if not 0 <= holder < n:
            raise ConfigError("state.ball_holder", f"must be a unit id in 0..{n - 1}, got {holder}")
        if min(score) < 0:
            raise ConfigError("state.score", f"goals cannot be negative, got {score}")
        outcome = self._outcome_from_data(data.get("outcome"), score)
        if outcome is None and tick >= config.max_ticks:
            raise ConfigError("state.outcome", f"a state at tick {tick} >= max_ticks must be over")
        return SoccerState(config, static, tick, _frozen(xs), _frozen(ys), holder, _frozen(score), outcome)

    @staticmethod
    def _outcome_from_data(data: Any, score: list[int]) -> Outcome | None:
        if data is None:
            return None
        if not isinstance(data, dict) or set(data) != {"winner", "score", "reason"}:
            raise ConfigError("state.outcome", "expected null or a table of winner, score, reason")
        if data["reason"] not in OUTCOME_REASONS:
            raise ConfigError("state.outcome.reason", f"expected one of {', '.join(OUTCOME_REASONS)}, got {data['reason']!r}")
        if list(data["score"]) != score:
            raise ConfigError("state.outcome.score", f"{data['score']} differs from the state's score {score}")
        expected = _outcome(np.array(score), data["reason"])
        if data["winner"] != expected.winner:
            raise ConfigError("state.outcome.winner", f"the score {score} gives winner {expected.winner}, not {data['winner']!r}")
        return expected

    def _hash_parts(self, state: SoccerState) -> list[bytes | np.ndarray]:
        outcome = state.outcome
        return [
            state.static.config_digest,
            hash_ints(state.tick, state.ball_holder, state.score[0], state.score[1],
                      -2 if outcome is None else (-1 if outcome.winner is None else outcome.winner),
                      -1 if outcome is None else OUTCOME_REASONS.index(outcome.reason)),
            le_array(state.x),
            le_array(state.y),
        ]


# -- the phases --------------------------------------------------------------------------------
def _shoot(
    config: SoccerConfig, team: tuple[int, ...], xs: list[int], ys: list[int], shooter: int,
    rng: np.random.Generator, events: list[Event],
) -> tuple[int, bool]:
    """Resolve a shot; returns (the new holder, whether it scored)."""
    side = team[shooter]
    x, y = xs[shooter], ys[shooter]
    distance = config.width - x if side == 0 else x + 1
    n = config.players
    opponents = range(n, 2 * n) if side == 0 else range(n)
    blocker, gap = -1, config.width
    for j in opponents:
        if ys[j] == y:
            ahead = xs[j] - x if side == 0 else x - xs[j]
            if 0 < ahead < gap:
                blocker, gap = j, ahead
    event: Event = {"type": "shot", "unit": shooter, "team": side, "distance": distance}
    events.append(event)
    if blocker >= 0:
        event.update(result="blocked", by=blocker)
        return blocker, False
    first, last = config.goal_rows
    if first <= y <= last and distance <= config.shoot_range:
        if rng.random() < 1.0 - (distance - 1) / config.shoot_range:
            event.update(result="goal", by=None)
            return shooter, True
        event["result"] = "miss"
    else:
        event["result"] = "out_of_range"
    # The defender nearest the centre of the goal (doubled coordinates: cell centres on integers).
    goal_x = 2 * config.width - 1 if side == 0 else -1
    goal_y = first + last
    keeper = min(opponents, key=lambda j: ((2 * xs[j] - goal_x) ** 2 + (2 * ys[j] - goal_y) ** 2, j))
    event["by"] = keeper
    return keeper, False


def _pass(
    config: SoccerConfig, team: tuple[int, ...], xs: list[int], ys: list[int], passer: int, receiver: int,
    events: list[Event],
) -> int:
    """Resolve a pass; returns the new holder."""
    side = team[passer]
    height = config.height
    n = config.players
    opponents = {xs[j] * height + ys[j]: j for j in (range(n, 2 * n) if side == 0 else range(n))}
    for cx, cy in bresenham(xs[passer], ys[passer], xs[receiver], ys[receiver])[1:-1]:
        by = opponents.get(cx * height + cy)
        if by is not None:
            events.append({"type": "interception", "unit": passer, "team": side, "to": receiver, "by": by})
            return by
    events.append({"type": "pass", "unit": passer, "team": side, "to": receiver})
    return receiver


def _kickoff(
    config: SoccerConfig, st: SoccerStatic, rng: np.random.Generator, kicking: int
) -> tuple[list[int], list[int], int]:
    """Kick-off positions and the kicker: formation cells with seeded jitter, own half only."""
    jitter = config.kickoff_jitter
    width, height = config.width, config.height
    half = config.half_width
    formation = st.formation
    units = len(formation)
    draws = rng.random(units).tolist() if jitter else None
    xs: list[int] = []
    ys: list[int] = []
    taken: set[tuple[int, int]] = set()
    for unit, (fx, fy) in enumerate(formation):
        if draws is not None:
            low, high = (0, half - 1) if st.team_list[unit] == 0 else (width - half, width - 1)
            reserved = set(formation[unit + 1:])
            cells = [
                (cx, cy)
                for cx in range(max(low, fx - jitter), min(high, fx + jitter) + 1)
                for cy in range(max(0, fy - jitter), min(height - 1, fy + jitter) + 1)
                if (cx, cy) not in taken and (cx, cy) not in reserved
            ]
            fx, fy = cells[int(draws[unit] * len(cells))]
        xs.append(fx)
        ys.append(fy)
        taken.add((fx, fy))
    kicker = min(
        st.units[kicking].tolist(),
        key=lambda u: ((2 * xs[u] - (width - 1)) ** 2 + (2 * ys[u] - (height - 1)) ** 2, u),
    )
    return xs, ys, kicker


def _outcome(score: np.ndarray, reason: str) -> Outcome:
    g0, g1 = int(score[0]), int(score[1])
    return Outcome(None if g0 == g1 else (0 if g0 > g1 else 1), (g0, g1), reason)


def _int_field(data: dict[str, Any], key: str) -> int:
    if key not in data:
        raise ConfigError(f"state.{key}", "missing")
    value = data[key]
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise ConfigError(f"state.{key}", f"expected an integer, got {value!r}")
    return int(value)


def _int_list(data: dict[str, Any], key: str, length: int) -> list[int]:
    if key not in data:
        raise ConfigError(f"state.{key}", "missing")
    values = data[key]
    if isinstance(values, np.ndarray):
        values = values.tolist()
    if not isinstance(values, (list, tuple)):
        raise ConfigError(f"state.{key}", f"expected a list of {length} integers, got {type(values).__name__}")
    if len(values) != length:
        raise ConfigError(f"state.{key}", f"expected {length} values, got {len(values)}")
    for value in values:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise ConfigError(f"state.{key}", f"expected integers, got {value!r}")
    return [int(v) for v in values]
