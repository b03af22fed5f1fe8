"""The rules of the tactical RTS (`rts_v1`), as pure functions over struct-of-arrays states.

Actions per marine: ``0 HOLD`` (stay; fire at the nearest enemy in range if the weapon is
ready; ties go to the lowest hp, then the lowest id) and ``1..8`` = move N, NE, E, SE, S, SW, W,
NW.  A hold may name its target: action ``9 + t`` holds and fires at unit ``t`` when ``t`` is a
living enemy in range (else it falls back to the default choice).  The learners' interface is
the 9 fixed actions; the encoded holds serve scripted and human teams.

Tick phases: validate; combat from the tick's starting positions, all damage at once; deaths;
movement in a random order drawn from the tick's generator (a step off the map or into an
occupied cell fails); cooldowns tick down; end check.
"""

from __future__ import annotations

import functools
import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from arena.games.base import ConfigError, Event, Game, Outcome, hash_ints, le_array
from arena.games.config import config_to_data
from arena.games.rts.config import RtsConfig
from arena.games.scenarios import packaged_scenarios

ACTION_NAMES = ("HOLD", "N", "NE", "E", "SE", "S", "SW", "W", "NW")
NUM_ACTIONS = len(ACTION_NAMES)
TARGETED_HOLD = NUM_ACTIONS
"""Action ``TARGETED_HOLD + t`` is a hold that fires at unit t."""
DX = (0, 0, 1, 1, 1, 0, -1, -1, -1)
DY = (0, -1, -1, 0, 1, 1, 1, 0, -1)


@dataclass(frozen=True, eq=False)
class RtsStatic:
    """Per-unit facts fixed for a whole game, shared (never copied) by all its states.

    The step reads the facts as tuples of Python ints: with tens of units, a loop over lists beats
    the fixed cost of the numpy calls it would replace."""

    team: np.ndarray
    unit_type: tuple[str, ...]
    max_hp: np.ndarray
    damage: np.ndarray
    range2: np.ndarray
    reload: np.ndarray
    config_digest: bytes
    team_list: tuple[int, ...]
    damage_list: tuple[int, ...]
    range2_list: tuple[int, ...]
    reload_list: tuple[int, ...]
    team0_count: int
    """Units of team 0 (ids 0..team0_count-1; team 1 has the rest)."""
    enemies: tuple[tuple[int, ...], tuple[int, ...]]
    """Per team: the unit ids of the other team, ascending."""
    all_legal: np.ndarray
    """The legal-action mask while every unit lives (all True; read-only, handed out as copies)."""


@dataclass(frozen=True, eq=False)
class RtsState:
    """One moment of an RTS game.  Arrays are indexed by unit id and never mutated."""

    config: RtsConfig
    static: RtsStatic
    tick: int
    x: np.ndarray
    y: np.ndarray
    hp: np.ndarray
    cooldown: np.ndarray
    outcome: Outcome | None


def local_win_bonus(config: RtsConfig) -> tuple[float, float]:
    """Per team, the terminal bonus in each of its marines' local rewards: the team's bonus shared
    among its marines.  The whole bonus to every marine would dwarf what one marine deals or takes
    in a fight (its hit points count 1), and per-marine learners then miss their own part
    (bench/terminal_bonus.py)."""
    return config.win_bonus / config.squads[0].count, config.win_bonus / config.squads[1].count


@functools.lru_cache(maxsize=64)
def _static(config: RtsConfig) -> RtsStatic:
    """The static facts of a config, cached: rebuilding a state from data (a replay's seeks, the
    replay writer) would otherwise spend most of its time here."""
    return _build_static(config)


def _build_static(config: RtsConfig) -> RtsStatic:
    team, kinds = [], []
    for t, squad in enumerate(config.squads):
        team += [t] * squad.count
        kinds += [squad.unit] * squad.count
    types = [config.unit_types[k] for k in kinds]
    digest = hashlib.blake2b(json.dumps(config_to_data(config), sort_keys=True).encode(), digest_size=16).digest()
    # Squared range, floored: a cell at distance d is in range iff d*d <= range2.
    range2 = [int(u.range * u.range + 1e-9) for u in types]
    team0 = config.squads[0].count
    n = len(team)
    return RtsStatic(
        team=np.array(team, dtype=np.int64),
        unit_type=tuple(kinds),
        max_hp=np.array([u.max_hp for u in types], dtype=np.int64),
        damage=np.array([u.damage for u in types], dtype=np.int64),
        range2=np.array(range2, dtype=np.int64),
        reload=np.array([u.cooldown for u in types], dtype=np.int64),
        config_digest=digest,
        team_list=tuple(team),
        damage_list=tuple(u.damage for u in types),
        range2_list=tuple(range2),
        reload_list=tuple(u.cooldown for u in types),
        team0_count=team0,
        enemies=(tuple(range(team0, n)), tuple(range(team0))),
        all_legal=_read_only(np.ones((n, NUM_ACTIONS), dtype=bool)),
    )


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


class Rts(Game[RtsConfig, RtsState]):
    """The tactical RTS of Lau (2012): squads of marines on a 240 x 240 grid."""

    name = "rts"
    version = 1
    config_type = RtsConfig

    def scenarios(self) -> dict[str, dict[str, Any]]:
        return packaged_scenarios(Path(__file__).parent, self.name)

    def num_units(self, config: RtsConfig) -> int:
        return config.squads[0].count + config.squads[1].count

    def num_actions(self, config: RtsConfig) -> int:
        return NUM_ACTIONS

    def action_names(self, config: RtsConfig) -> tuple[str, ...]:
        return ACTION_NAMES

    def unit_teams(self, config: RtsConfig) -> np.ndarray:
        return np.repeat(np.arange(2), [config.squads[0].count, config.squads[1].count])

    def initial_state(self, config: RtsConfig, seed: int) -> RtsState:
        from arena.games.base import TickRng

        rng = TickRng(seed).for_setup()
        xs: list[int] = []
        ys: list[int] = []
        taken: set[tuple[int, int]] = set()
        for squad in config.squads:
            x0, y0, w, h = squad.spawn
            cells = [(x0 + i % w, y0 + i // w) for i in range(w * h)]
            cells = [c for c in cells if c not in taken]
            for k in rng.choice(len(cells), size=squad.count, replace=False).tolist():
                xs.append(cells[k][0])
                ys.append(cells[k][1])
                taken.add(cells[k])
        static = _static(config)
        return RtsState(
            config=config,
            static=static,
            tick=0,
            x=np.array(xs, dtype=np.int64),
            y=np.array(ys, dtype=np.int64),
            hp=static.max_hp.copy(),
            cooldown=np.zeros(len(xs), dtype=np.int64),
            outcome=None,
        )

    # -- the step ------------------------------------------------------------------------------
    def _extra_legal(self, state: RtsState, joint: np.ndarray) -> np.ndarray:
        targeted = joint >= TARGETED_HOLD
        if not targeted.any():
            return targeted
        n = joint.shape[0]
        target = np.minimum(np.where(targeted, joint - TARGETED_HOLD, 0), n - 1)
        team = state.static.team
        legal: np.ndarray = targeted & (joint - TARGETED_HOLD < n) & (state.hp > 0) & (state.hp[target] > 0) & (team != team[target])
        return legal

    def _encoded_action_in_range(self, state: RtsState, action: int) -> bool:
        return TARGETED_HOLD <= action < TARGETED_HOLD + len(state.x)

    def _illegal_reason(self, state: RtsState, unit: int, action: int) -> str:
        if action >= TARGETED_HOLD:
            target = action - TARGETED_HOLD
            if state.static.team[target] == state.static.team[unit]:
                return "target is not an enemy"
            return "target is dead"
        return "action not legal for this unit now"

    def _validate(self, state: RtsState, joint: np.ndarray, events: list[Event], strict: bool) -> np.ndarray:
        # Fast path for the common joint action: plain holds and moves of living units (a dead
        # unit's hold is legal too).  Anything else, targeted holds included, takes the base's path.
        for action, hp in zip(joint.tolist(), state.hp.tolist()):
            if action and not (0 < action < TARGETED_HOLD and hp > 0):
                return super()._validate(state, joint, events, strict)
        return joint

    def _step(self, s: RtsState, joint: np.ndarray, rng: np.random.Generator, events: list[Event]) -> RtsState:
        st = s.static
        acts = joint.tolist()
        start_hp = s.hp.tolist()
        cooldowns = s.cooldown.tolist()
        xs, ys = s.x.tolist(), s.y.tolist()
        hp_array, cooldown_array, x_array, y_array = s.hp, s.cooldown, s.x, s.y
        hp = start_hp

        # The living units that hold with a ready weapon shoot; those given a move step.
        shooters: list[int] = []
        movers: list[int] = []
        for unit, action in enumerate(acts):
            if start_hp[unit] > 0:
                if 0 < action < TARGETED_HOLD:
                    movers.append(unit)
                elif cooldowns[unit] == 0:
                    shooters.append(unit)

        # Combat: every shooter with a target in range fires; all damage lands at once.
        fired = False
        shots = _aim(st, acts, xs, ys, start_hp, shooters) if shooters else []
        if shots:
            fired = True
            hp = list(start_hp)
            cooldowns = list(cooldowns)
            damage, reload, team = st.damage_list, st.reload_list, st.team_list
            for unit, target in shots:
                hp[target] -= damage[unit]
                cooldowns[unit] = reload[unit]
                events.append({"type": "shot", "unit": unit, "team": team[unit], "target": target, "damage": damage[unit]})
            died = False
            for unit, left in enumerate(hp):
                if left <= 0:
                    hp[unit] = 0
                    if start_hp[unit] > 0:
                        died = True
                        events.append({"type": "death", "unit": unit, "team": team[unit]})
            if died:  # a marine killed this tick does not move
                movers = [unit for unit in movers if hp[unit] > 0]
            hp_array = np.array(hp, dtype=np.int64)

        # Movement, in a random order.
        if movers and _move(s.config.width, s.config.height, acts, xs, ys, hp, movers, rng):
            x_array, y_array = np.array(xs, dtype=np.int64), np.array(ys, dtype=np.int64)

        if fired or any(cooldowns):
            cooldown_array = np.array([c - 1 if c > 0 else 0 for c in cooldowns], dtype=np.int64)
        tick = s.tick + 1
        outcome = None
        team0 = st.team0_count
        if tick >= s.config.max_ticks or max(hp[:team0]) <= 0 or max(hp[team0:]) <= 0:
            outcome = self._end_check(s.config, st, hp_array, tick)
        if outcome is not None:
            events.append({"type": "game_over", **outcome.to_data()})
        return RtsState(s.config, st, tick, x_array, y_array, hp_array, cooldown_array, outcome)

    @staticmethod
    def _end_check(config: RtsConfig, st: RtsStatic, hp: np.ndarray, tick: int) -> Outcome | None:
        alive = hp > 0
        counts = (int(np.count_nonzero(alive & (st.team == 0))), int(np.count_nonzero(alive & (st.team == 1))))
        if counts[0] == 0 or counts[1] == 0:
            winner = None if counts[0] == counts[1] else (0 if counts[0] else 1)
            return Outcome(winner, counts, "elimination")
        if tick >= config.max_ticks:
            if counts[0] != counts[1]:
                return Outcome(0 if counts[0] > counts[1] else 1, counts, "max_ticks")
            totals = (int(hp[st.team == 0].sum()), int(hp[st.team == 1].sum()))
            winner = None if totals[0] == totals[1] else (0 if totals[0] > totals[1] else 1)
            return Outcome(winner, counts, "max_ticks")
        return None

    # -- reading a state -----------------------------------------------------------------------
    def legal_actions(self, state: RtsState) -> np.ndarray:
        if state.outcome is None and min(state.hp.tolist()) > 0:  # everyone alive: everything legal
            return state.static.all_legal.copy()
        mask = np.empty((len(state.x), NUM_ACTIONS), dtype=bool)
        mask[:] = False if state.outcome is not None else (state.hp > 0)[:, None]
        mask[:, 0] = True
        return mask

    def alive(self, state: RtsState) -> np.ndarray:
        return state.hp > 0

    def observe(self, state: RtsState, team: int | None) -> dict[str, Any]:
        st = state.static
        view: dict[str, Any] = {
            "game": self.rules_id,
            "tick": state.tick,
            "team": team,
            "width": state.config.width,
            "height": state.config.height,
            "unit_team": st.team,
            "unit_type": st.unit_type,
            "x": state.x,
            "y": state.y,
            "hp": state.hp,
            "max_hp": st.max_hp,
            "cooldown": state.cooldown,
            "alive": state.hp > 0,
            "range2": st.range2,
            "done": state.outcome is not None,
        }
        if team is not None:
            units = np.flatnonzero(st.team == team)
            view["units"] = units
            view["mask"] = self.legal_actions(state)[units]
        return view

    def render_text(self, state: RtsState) -> str:
        st = state.static
        alive = state.hp > 0
        lines = [f"rts tick {state.tick}" + (f"  over: {state.outcome.to_data()}" if state.outcome else "")]
        for team in (0, 1):
            mine = alive & (st.team == team)
            lines.append(f"team {team}: {int(mine.sum())} alive, {int(state.hp[mine].sum())} hp")
        cell = 8
        cols, rows = -(-state.config.width // cell), -(-state.config.height // cell)
        grid = [["."] * cols for _ in range(rows)]
        for i in np.flatnonzero(alive).tolist():
            r, c = int(state.y[i]) // cell, int(state.x[i]) // cell
            mark = "A" if st.team[i] == 0 else "b"
            grid[r][c] = mark if grid[r][c] in (".", mark) else "*"
        lines.append(f"map ({cell} x {cell} cells per character; A team 0, b team 1, * both)")
        lines += ["".join(row) for row in grid]
        lines.append("unit team   x   y  hp cd")
        for i in range(len(state.x)):
            status = f"{int(state.hp[i]):3d} {int(state.cooldown[i]):2d}" if alive[i] else "dead"
            lines.append(f"{i:4d} {int(st.team[i]):4d} {int(state.x[i]):3d} {int(state.y[i]):3d} {status}")
        return "\n".join(lines) + "\n"

    def rewards(self, prev: RtsState, state: RtsState, events: list[Event]) -> np.ndarray:
        taken = (prev.hp - state.hp).astype(np.float64)
        team = state.static.team
        lost = np.array([taken[team == 0].sum(), taken[team == 1].sum()])
        reward: np.ndarray = (lost[::-1] - lost) / state.config.reward_hp_scale + self._terminal_bonus(state)
        return reward

    def local_rewards(self, prev: RtsState, state: RtsState, events: list[Event]) -> np.ndarray:
        taken = (prev.hp - state.hp).astype(np.float64)
        dealt = np.zeros(len(state.x))
        for event in events:
            if event["type"] == "shot":
                dealt[event["unit"]] += event["damage"]
        bonus = self._terminal_bonus(state, local_win_bonus(state.config))
        reward: np.ndarray = (dealt - taken) / state.config.reward_hp_scale + bonus[state.static.team]
        return reward

    def _terminal_bonus(self, state: RtsState, amounts: tuple[float, float] | None = None) -> np.ndarray:
        """Per team, at a decided end: +its amount to the winner, -its amount to the loser (default: win_bonus)."""
        bonus = np.zeros(2)
        if state.outcome is not None and state.outcome.winner is not None:
            won = state.outcome.winner
            amount = amounts or (state.config.win_bonus, state.config.win_bonus)
            bonus[won], bonus[1 - won] = amount[won], -amount[1 - won]
        return bonus

    def statistics(self, events: list[Event], stats: dict[str, Any] | None) -> dict[str, Any]:
        if stats is None:
            stats = {"shots": [0, 0], "damage": [0, 0], "kills": [0, 0], "invalid_actions": 0}
        for event in events:
            kind = event["type"]
            if kind == "shot":
                team = event["team"]
                stats["shots"][team] += 1
                stats["damage"][team] += event["damage"]
            elif kind == "death":
                stats["kills"][1 - event["team"]] += 1
            elif kind == "invalid_action":
                stats["invalid_actions"] += 1
        return stats

    # -- plain data ----------------------------------------------------------------------------
    def state_to_data(self, state: RtsState) -> dict[str, Any]:
        return {
            "tick": state.tick,
            "x": state.x.tolist(),
            "y": state.y.tolist(),
            "hp": state.hp.tolist(),
            "cooldown": state.cooldown.tolist(),
            "outcome": state.outcome.to_data() if state.outcome else None,
        }

    def state_from_data(self, config: RtsConfig, data: dict[str, Any]) -> RtsState:
        static = _static(config)
        n = len(static.team)
        try:
            arrays = {k: np.array(data[k], dtype=np.int64) for k in ("x", "y", "hp", "cooldown")}
            tick = int(data["tick"])
            outcome = data.get("outcome")
            outcome = Outcome(outcome["winner"], tuple(outcome["score"]), outcome["reason"]) if outcome else None
        except (KeyError, TypeError, ValueError, OverflowError) as exc:
            raise ConfigError("state", f"malformed rts state: {exc!r}") from None
        for key, array in arrays.items():
            if array.shape != (n,):
                raise ConfigError(f"state.{key}", f"expected {n} values, got shape {array.shape}")
        if ((arrays["x"] < 0) | (arrays["x"] >= config.width) | (arrays["y"] < 0) | (arrays["y"] >= config.height)).any():
            raise ConfigError("state", "a unit stands off the map")
        if (arrays["hp"] < 0).any() or (arrays["hp"] > static.max_hp).any():
            raise ConfigError("state.hp", "hp must lie in 0..max_hp")
        living = arrays["hp"] > 0
        cells = arrays["x"][living] * config.height + arrays["y"][living]
        if len(np.unique(cells)) != len(cells):
            raise ConfigError("state", "two living units share a cell")
        return RtsState(config, static, tick, arrays["x"], arrays["y"], arrays["hp"], arrays["cooldown"], outcome)

    def _hash_parts(self, state: RtsState) -> list[bytes | np.ndarray]:
        outcome = state.outcome
        return [
            state.static.config_digest,
            hash_ints(state.tick, -2 if outcome is None else (-1 if outcome.winner is None else outcome.winner)),
            le_array(state.x),
            le_array(state.y),
            le_array(state.hp),
            le_array(state.cooldown),
        ]


def _aim(
    st: RtsStatic, acts: list[int], xs: list[int], ys: list[int], hp: list[int], shooters: list[int]
) -> list[tuple[int, int]]:
    """(shooter, target) of every shooter with a living enemy in range, in shooter order.

    The default target is the nearest enemy, then the lowest hp, then the lowest id; a targeted
    hold's named enemy wins when it is in range.  `hp` is the tick's starting hp."""
    n = len(acts)
    team, range2, enemies = st.team_list, st.range2_list, st.enemies
    shots: list[tuple[int, int]] = []
    for i in shooters:
        xi, yi, reach = xs[i], ys[i], range2[i]
        best, best_key = -1, 0
        for j in enemies[team[i]]:
            if hp[j] > 0:
                dx, dy = xs[j] - xi, ys[j] - yi
                d2 = dx * dx + dy * dy
                if d2 <= reach:
                    key = (d2 * 10_001 + hp[j]) * n + j
                    if best < 0 or key < best_key:
                        best, best_key = j, key
        if best < 0:
            continue
        if acts[i] >= TARGETED_HOLD:
            # Validation let through only named targets that are living enemies.
            named = acts[i] - TARGETED_HOLD
            dx, dy = xs[named] - xi, ys[named] - yi
            if dx * dx + dy * dy <= reach:
                best = named
        shots.append((i, best))
    return shots


def _move(
    width: int, height: int, acts: list[int], xs: list[int], ys: list[int], hp: list[int], movers: list[int],
    rng: np.random.Generator,
) -> bool:
    """Step the movers in the order `rng.permutation` draws, in place; whether any of them moved.
    A step off the map or into a cell a living unit holds fails."""
    occupied = {x * height + y for x, y, h in zip(xs, ys, hp) if h > 0}
    leave, enter = occupied.discard, occupied.add
    moved = False
    for k in rng.permutation(len(movers)).tolist():
        i = movers[k]
        a = acts[i]
        x, y = xs[i], ys[i]
        nx, ny = x + DX[a], y + DY[a]
        if 0 <= nx < width and 0 <= ny < height:
            onto = nx * height + ny
            if onto not in occupied:
                leave(x * height + y)
                enter(onto)
                xs[i] = nx
                ys[i] = ny
                moved = True
    return moved
