"""The built-in RTS teams: legal actions on every scenario, determinism, and `scripted`'s strength."""

from __future__ import annotations

import numpy as np
import pytest

from ai.registry import list_teams, make_team
from ai.rts.tactics import assign_targets
from ai.team import MatchInfo
from arena.games import TickRng, get_game
from arena.games.rts.rules import NUM_ACTIONS, TARGETED_HOLD
from arena.match import TimeBudget
from arena.matches import play_match
from arena.match.actions import read_only_observation

RTS_TEAMS = ("aggressive", "unpredictable", "defensive", "scripted")
FAST = TimeBudget(enforce=False)


def _check_actions(actions, observation: dict) -> None:
    units = observation["units"]
    actions = np.asarray(actions)
    assert actions.shape == (len(units),), "one action per own unit"
    assert np.issubdtype(actions.dtype, np.integer)
    alive = observation["alive"]
    enemy = observation["unit_team"] != observation["team"]
    for unit, action in zip(units.tolist(), actions.tolist()):
        if not alive[unit]:
            assert action == 0, "a dead unit can only hold"
        elif action >= TARGETED_HOLD:
            target = action - TARGETED_HOLD
            assert target < len(alive) and alive[target] and enemy[target], "targeted holds name a living enemy"
        else:
            assert 0 <= action < NUM_ACTIONS


@pytest.mark.parametrize("scenario", ["10v10", "10v13", "10v13_super"])
@pytest.mark.parametrize("name", RTS_TEAMS)
def test_actions_are_legal_on_every_scenario(name: str, scenario: str) -> None:
    game = get_game("rts")
    assert scenario in game.scenarios()
    config = game.make_config(scenario, {"max_ticks": 160})
    # The team under test plays both sides in turn, against `aggressive` so that there is a fight.
    for side in (0, 1):
        teams = [make_team("aggressive", "rts"), make_team("aggressive", "rts")]
        teams[side] = make_team(name, "rts")
        for t, team in enumerate(teams):
            units = tuple(game.team_units(config, t).tolist())
            info = MatchInfo("rts", game.rules_id, scenario, config, t, units, NUM_ACTIONS, game.action_names)
            team.reset(info, 100 + t)
        state = game.initial_state(config, seed=3)
        rng = TickRng(3)
        while not game.is_terminal(state):
            joint = np.zeros(game.num_units(config), dtype=np.int64)
            for t, team in enumerate(teams):
                observation = read_only_observation(game.observe(state, t))
                actions = team.act(observation)
                if t == side:
                    _check_actions(actions, observation)
                joint[observation["units"]] = np.asarray(actions)
            state, events = game.step(state, joint, rng.for_tick(game.tick(state)), strict=True)
            assert not [e for e in events if e["type"] == "invalid_action"]


@pytest.mark.parametrize("name", RTS_TEAMS)
def test_same_seed_same_match(name: str) -> None:
    first = play_match("rts", [name, "unpredictable"], scenario="10v13", seed=11, budget=FAST)
    second = play_match("rts", [name, "unpredictable"], scenario="10v13", seed=11, budget=FAST)
    assert first["final_hash"] == second["final_hash"]
    assert (first["winner"], first["score"], first["ticks"]) == (second["winner"], second["score"], second["ticks"])
    assert first["forfeit"] is None
    assert first["stats"]["game"]["invalid_actions"] == 0


@pytest.mark.parametrize("opponent", ["aggressive", "random"])
def test_scripted_beats(opponent: str) -> None:
    wins = 0
    for seed in range(3):
        for side in (0, 1):
            teams = ["scripted", opponent] if side == 0 else [opponent, "scripted"]
            result = play_match("rts", teams, scenario="10v10", seed=seed, budget=FAST)
            wins += result["winner"] == side
    assert wins >= 5, f"scripted won only {wins} of 6 against {opponent}"


def test_registered_with_a_description() -> None:
    entries = {e.name: e for e in list_teams("rts")}
    for name in RTS_TEAMS:
        assert name in entries
        assert entries[name].doc, f"{name} needs a one-line docstring"


def test_focus_fire_wastes_no_damage() -> None:
    # Three ready shooters (6 damage each) all reach both enemies: 10 hp needs two shots, and
    # the third goes to the other enemy instead of overkilling.
    can = np.ones((3, 2), dtype=bool)
    target, remaining = assign_targets(can, np.array([10, 40]), np.array([6, 6, 6]))
    assert sorted(target.tolist()) == [0, 0, 1]
    assert remaining.tolist() == [-2, 34]
    # A shooter whose only target is already doomed keeps its shot.
    can = np.array([[True, False], [True, False], [True, False]])
    target, _ = assign_targets(can, np.array([6, 40]), np.array([6, 6, 6]))
    assert sorted(target.tolist()) == [-1, -1, 0]
