"""Conformance checks shipped for users: run them on your own game, scenario or team.

`check_game(game)` plays random playouts of every scenario of a game and checks the invariants
every Arena game must keep; `check_team(spec, game)` checks that a team answers with legal
actions, within its budget, and deterministically.  Both raise `ConformanceError` with a
message naming what broke, and return a small report when everything holds.
"""

from __future__ import annotations

import copy
import json
import pickle
import time
from typing import TYPE_CHECKING, Any, Iterable

import numpy as np

from arena.games import Game, GameOverError, TickRng, get_game
from arena.games.base import NOOP

if TYPE_CHECKING:
    from arena.match import TickRecord


class ConformanceError(AssertionError):
    """A game or team broke one of the rules every game or team must keep."""


def _require(condition: bool, message: str) -> None:
    if not condition:
        raise ConformanceError(message)


def _random_joint(game: Game, state: Any, rng: np.random.Generator, junk_rate: float) -> np.ndarray:
    mask = game.legal_actions(state)
    counts = mask.sum(axis=1)
    picks = (rng.random(len(counts)) * counts).astype(np.int64)
    joint = (mask.cumsum(axis=1) <= picks[:, None]).sum(axis=1)
    if junk_rate:
        junk = rng.random(len(joint)) < junk_rate
        # Junk: negative, mask-illegal or far out of range (clear of any game's encoded actions).
        choices = np.concatenate([np.arange(-3, mask.shape[1]), [1 << 40]])
        joint[junk] = rng.choice(choices, int(junk.sum()))
    return joint


def _check_state(game: Game, state: Any, where: str) -> None:
    config = game.config(state)
    n = game.num_units(config)
    view = game.observe(state, None)
    alive = np.asarray(game.alive(state), dtype=bool)
    _require(alive.shape == (n,), f"{where}: alive() has shape {alive.shape}, expected ({n},)")
    x, y = np.asarray(view["x"]), np.asarray(view["y"])
    cells = list(zip(x[alive].tolist(), y[alive].tolist()))
    _require(len(set(cells)) == len(cells), f"{where}: two living units share a cell")
    _require(bool((x >= 0).all() and (x < view["width"]).all() and (y >= 0).all() and (y < view["height"]).all()),
             f"{where}: a unit stands off the map")
    if "hp" in view:
        hp = np.asarray(view["hp"])
        _require(bool((hp <= np.asarray(view["max_hp"])).all()), f"{where}: hp above max_hp")
        _require(bool(((hp > 0) == alive).all()), f"{where}: 'alive' disagrees with hp")
    if "ball_holder" in view:
        holder = int(view["ball_holder"])
        _require(0 <= holder < n and bool(alive[holder]), f"{where}: ball holder {holder} is not a living player")
    mask = game.legal_actions(state)
    _require(mask.shape == (n, game.num_actions(config)), f"{where}: legal_actions has shape {mask.shape}")
    _require(bool(mask[:, NOOP].all()), f"{where}: the no-op is not legal for every unit")
    _require(bool((mask[~alive].sum(axis=1) == 1).all()), f"{where}: a dead unit has a legal action besides the no-op")
    for team in (0, 1):
        own = game.observe(state, team)
        units = game.team_units(config, team)
        _require(np.array_equal(own["units"], units), f"{where}: observe(team {team})['units'] is not its unit list")
        _require(np.array_equal(own["mask"], mask[units]), f"{where}: observe(team {team})['mask'] differs from legal_actions")
    data = game.state_to_data(state)
    restored = game.state_from_data(config, json.loads(json.dumps(data)))
    _require(game.state_hash(restored) == game.state_hash(state), f"{where}: state_to_data -> JSON -> state_from_data changes the hash")
    _require(isinstance(game.render_text(state), str), f"{where}: render_text did not return text")


def _playout(game: Game, config: Any, seed: int, max_ticks: int, junk_rate: float, check_every: int) -> list[str]:
    """One random playout; returns the hash of every state, checking invariants along the way."""
    state = game.initial_state(config, seed)
    tick_rng = TickRng(seed)
    policy = np.random.default_rng(seed + 7_777)
    hashes = [game.state_hash(state)]
    _check_state(game, state, f"seed {seed} tick 0")
    while not game.is_terminal(state) and game.tick(state) < max_ticks:
        tick = game.tick(state)
        joint = _random_joint(game, state, policy, junk_rate)
        alive_before = game.alive(state).copy()
        legal_before = game.legal_actions(state)
        before = game.observe(state, None)
        prev_data = game.state_to_data(state)
        state, events = game.step(state, joint, tick_rng.for_tick(tick))
        _require(game.tick(state) == tick + 1, f"seed {seed}: tick went from {tick} to {game.tick(state)}")
        _require(game.state_hash(game.state_from_data(config, prev_data)) == hashes[-1],
                 f"seed {seed} tick {tick}: step modified its input state")
        for event in events:
            _require(isinstance(event, dict) and isinstance(event.get("type"), str),
                     f"seed {seed} tick {tick}: event without a 'type': {event!r}")
        json.dumps(events)
        flagged = {e["unit"] for e in events if e["type"] == "invalid_action"}
        in_range = (joint >= 0) & (joint < legal_before.shape[1])
        illegal = set(np.flatnonzero(~in_range).tolist())
        illegal |= {u for u in np.flatnonzero(in_range).tolist() if not legal_before[u, joint[u]]}
        _require(illegal <= flagged, f"seed {seed} tick {tick}: illegal actions of units {sorted(illegal - flagged)} gave no invalid_action event")
        alive_after = game.alive(state)
        _require(not (alive_after & ~alive_before).any(), f"seed {seed} tick {tick}: a dead unit came back to life")
        after = game.observe(state, None)
        dead = ~alive_before
        _require(np.array_equal(before["x"][dead], after["x"][dead]) and np.array_equal(before["y"][dead], after["y"][dead]),
                 f"seed {seed} tick {tick}: a dead unit moved")
        hashes.append(game.state_hash(state))
        if game.tick(state) % check_every == 0 or game.is_terminal(state):
            _check_state(game, state, f"seed {seed} tick {game.tick(state)}")
    if game.is_terminal(state):
        _require(game.outcome(state) is not None, f"seed {seed}: terminal state without an outcome")
        try:
            game.step(state, np.zeros(game.num_units(config), dtype=np.int64), tick_rng.for_tick(game.tick(state)))
        except GameOverError:
            pass
        else:
            raise ConformanceError(f"seed {seed}: a finished game accepted another step")
    return hashes


SNAPSHOTS = {
    "state_to_data -> JSON -> state_from_data": lambda game, config, state: game.state_from_data(
        config, json.loads(json.dumps(game.state_to_data(state)))),
    "pickle": lambda game, config, state: pickle.loads(pickle.dumps(state)),
    "copy.deepcopy": lambda game, config, state: copy.deepcopy(state),
}
"""The ways a state can be kept and restored (states are immutable, so keeping the object works too):
plain data for files and the wire, pickle for other processes, deepcopy."""


def _resume_matches(game: Game, config: Any, seed: int, max_ticks: int, at: int) -> None:
    """Snapshot at tick `at` in every way of `SNAPSHOTS`, restore, continue: the hashes equal the
    uninterrupted run's."""
    tick_rng = TickRng(seed)
    policy = np.random.default_rng(seed)
    state = game.initial_state(config, seed)
    joints, hashes, snapshot = [], [], None
    while not game.is_terminal(state) and game.tick(state) < max_ticks:
        if game.tick(state) == at:
            snapshot = {name: snap(game, config, state) for name, snap in SNAPSHOTS.items()}
        joint = _random_joint(game, state, policy, 0.0)
        joints.append(joint)
        state, _ = game.step(state, joint, tick_rng.for_tick(game.tick(state)))
        hashes.append(game.state_hash(state))
    if snapshot is None:
        return
    for name, restored in snapshot.items():
        fresh_rng = TickRng(seed)
        state = restored
        for joint, expected in zip(joints[at:], hashes[at:]):
            state, _ = game.step(state, joint, fresh_rng.for_tick(game.tick(state)))
            _require(game.state_hash(state) == expected,
                     f"seed {seed}: restored ({name}) at tick {at}, diverged at tick {game.tick(state)}")


def check_game(game: str | Game, scenarios: Iterable[str] | None = None, *, seeds: Iterable[int] = (0, 1, 2),
               max_ticks: int = 300, check_every: int = 1, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """Random playouts of every scenario (or those given, with config `overrides`), checking
    every game invariant; `check_every` spaces out the costlier whole-state checks."""
    game = get_game(game) if isinstance(game, str) else game
    names = list(scenarios) if scenarios is not None else list(game.scenarios())
    report: dict[str, Any] = {"game": game.rules_id, "scenarios": {}}
    for name in names:
        config = game.make_config(name, overrides)
        ticks = 0
        started = time.perf_counter()
        for seed in seeds:
            first = _playout(game, config, seed, max_ticks, junk_rate=0.05, check_every=check_every)
            again = _playout(game, config, seed, max_ticks, junk_rate=0.05, check_every=10**9)
            _require(first == again, f"{name} seed {seed}: the same seed and actions gave different states")
            _resume_matches(game, config, seed, max_ticks, at=min(len(first) - 1, 1 + seed * 17) if len(first) > 1 else 0)
            ticks += len(first) - 1
        report["scenarios"][name] = {"ticks": ticks, "seconds": round(time.perf_counter() - started, 3)}
    return report


def check_team(spec: str, game: str, scenarios: Iterable[str] | None = None, *, seeds: Iterable[int] = (0, 1),
               max_ticks: int = 200, budget_ms: float = 100.0, opponent: str = "random") -> dict[str, Any]:
    """A team answers legal actions for its own units, within budget, deterministically."""
    from ai.registry import make_team
    from arena.match import Match, MatchSetup, TimeBudget

    family = get_game(game)
    names = list(scenarios) if scenarios is not None else list(family.scenarios())
    report: dict[str, Any] = {"team": spec, "game": family.rules_id, "scenarios": {}}
    for name in names:
        for seed in seeds:
            for side in (0, 1):
                specs = (spec, opponent) if side == 0 else (opponent, spec)
                runs = []
                for _ in range(2):
                    recorder = _Recorder()
                    setup = MatchSetup(game=family.rules_id, teams=specs, scenario=name, seed=seed,
                                       overrides={"max_ticks": max_ticks},
                                       budget=TimeBudget(tick_ms=budget_ms, max_faults=1))
                    result = Match(setup, [recorder], [make_team(s, family.name) for s in specs]).run()
                    runs.append((recorder, result))
                (first, result), (second, _) = runs
                where = f"{spec} on {name} seed {seed} side {side}"
                _require(result["forfeit"] is None, f"{where}: forfeited: {result['forfeit']}")
                faults = [e for f in first.frames for e in f["events"] if e["type"] == "team_fault" and e["team"] == side]
                _require(not faults, f"{where}: {faults[0]['reason'] if faults else ''}")
                invalid = [e for f in first.frames for e in f["events"]
                           if e["type"] == "invalid_action" and (e.get("team") == side or
                                                                 (e.get("unit") is not None and first.unit_teams[e["unit"]] == side))]
                _require(not invalid, f"{where}: illegal action: {invalid[0] if invalid else ''}")
                # One late answer in fifty is the machine's doing (a loaded CI box), not the team's.
                overruns = result["stats"]["teams"][side]["overruns"]
                _require(overruns <= max(1, result["ticks"] // 50),
                         f"{where}: answered after its {budget_ms} ms budget {overruns} times in {result['ticks']} ticks")
                _require([f["hash"] for f in first.frames] == [f["hash"] for f in second.frames],
                         f"{where}: the same seed and observations gave different actions")
        report["scenarios"][name] = "ok"
    return report


class _Recorder:
    """A sink that keeps every frame in memory."""

    def start(self, header: dict[str, Any]) -> None:
        self.unit_teams = header["unit_teams"]
        self.frames: list[dict[str, Any]] = []

    def take_tick(self, record: TickRecord) -> None:
        self.frames.append(record.frame())

    def finish(self, result: dict[str, Any]) -> None:
        return None
