"""Hand-made positions for each RTS rule (rts_v1)."""

import dataclasses

import numpy as np
import pytest

from arena.games import ConfigError, GameOverError, InvalidActionError, TickRng, get_game
from arena.games.base import le_array
from arena.games.rts import TARGETED_HOLD

RTS = get_game("rts")
HOLD, N, NE, E, SE, S, SW, W, NW = range(9)


def make_state(units, *, squads=None, max_ticks=500, tick=0):
    """A state from (team, x, y, hp, cooldown) rows; team 0's rows must come first."""
    counts = [sum(1 for u in units if u[0] == t) for t in (0, 1)]
    squads = squads or [
        {"count": counts[0], "unit": "marine", "spawn": [0, 0, 20, 20]},
        {"count": counts[1], "unit": "marine", "spawn": [100, 0, 20, 20]},
    ]
    config = RTS.make_config("10v10", {"squads": squads, "max_ticks": max_ticks})
    data = {
        "tick": tick,
        "x": [u[1] for u in units],
        "y": [u[2] for u in units],
        "hp": [u[3] for u in units],
        "cooldown": [u[4] for u in units],
        "outcome": None,
    }
    return RTS.state_from_data(config, data)


def step(state, actions, seed=0, strict=False):
    return RTS.step(state, actions, TickRng(seed).for_tick(state.tick), strict=strict)


def test_two_marines_stepping_into_one_cell_one_succeeds_and_order_varies_with_seed():
    # Units 0 and 1 (team 0) both step into (11, 10); team 1 stands far away.
    state = make_state([(0, 10, 11, 40, 0), (0, 11, 11, 40, 0), (1, 200, 200, 40, 0)])
    winners = set()
    for seed in range(20):
        nxt, _ = step(state, [NE, N, HOLD], seed)
        moved = [(int(nxt.x[i]), int(nxt.y[i])) != (int(state.x[i]), int(state.y[i])) for i in (0, 1)]
        assert sum(moved) == 1, "exactly one marine takes the contested cell"
        winners.add(moved.index(True))
        assert (int(nxt.x[moved.index(True)]), int(nxt.y[moved.index(True)])) == (11, 10)
    assert winners == {0, 1}, "the random order lets either marine win over seeds"


def test_following_into_a_vacated_cell_depends_on_the_order():
    state = make_state([(0, 10, 10, 40, 0), (0, 11, 10, 40, 0), (1, 200, 200, 40, 0)])
    outcomes = set()
    for seed in range(20):
        nxt, _ = step(state, [E, E, HOLD], seed)
        outcomes.add((int(nxt.x[0]), int(nxt.x[1])))
    assert outcomes == {(11, 12), (10, 12)}


def test_a_step_off_the_map_fails():
    state = make_state([(0, 0, 0, 40, 0), (1, 239, 239, 40, 0)])
    nxt, events = step(state, [NW, SE])
    assert (int(nxt.x[0]), int(nxt.y[0]), int(nxt.x[1]), int(nxt.y[1])) == (0, 0, 239, 239)
    assert not [e for e in events if e["type"] == "invalid_action"]


def test_damage_is_simultaneous_so_both_marines_die():
    state = make_state([(0, 10, 10, 6, 0), (1, 20, 10, 6, 0)])
    nxt, events = step(state, [HOLD, HOLD])
    assert nxt.hp.tolist() == [0, 0]
    assert sorted(e["unit"] for e in events if e["type"] == "death") == [0, 1]
    assert nxt.outcome is not None and nxt.outcome.winner is None and nxt.outcome.reason == "elimination"


def test_range_is_euclidean_and_inclusive():
    # Distance exactly 16 (dx 16) is in range; dx 12, dy 12 (16.97) is not.
    state = make_state([(0, 10, 10, 40, 0), (0, 10, 50, 40, 0), (1, 26, 10, 40, 0), (1, 22, 62, 40, 0)])
    _, events = step(state, [HOLD] * 4)
    shots = {(e["unit"], e["target"]) for e in events if e["type"] == "shot"}
    assert shots == {(0, 2), (2, 0)}


def test_cooldown_fires_every_third_tick():
    state = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 40, 0), (1, 200, 200, 40, 0)])
    fired = []
    for _ in range(7):
        state, events = step(state, [HOLD, HOLD, HOLD])
        fired.append(any(e["type"] == "shot" and e["unit"] == 0 for e in events))
    assert fired == [True, False, False, True, False, False, True]


def test_target_choice_nearest_then_lowest_hp_then_lowest_id():
    # Shooter 0 at (50, 50). Enemies: 1 at distance 10 (hp 40), 2 at distance 10 (hp 20),
    # 3 at distance 10 (hp 20), 4 at distance 5 (hp 40) but moving does not matter: 4 is nearest.
    state = make_state([(0, 50, 50, 40, 0), (1, 60, 50, 40, 3), (1, 40, 50, 20, 3), (1, 50, 60, 20, 3), (1, 50, 45, 40, 3)])
    _, events = step(state, [HOLD] * 5)
    assert [e["target"] for e in events if e["type"] == "shot"] == [4]
    # Without the nearest one: equal distance, lowest hp (20) wins, then the lowest id (2).
    state = make_state([(0, 50, 50, 40, 0), (1, 60, 50, 40, 3), (1, 40, 50, 20, 3), (1, 50, 60, 20, 3)])
    _, events = step(state, [HOLD] * 4)
    assert [e["target"] for e in events if e["type"] == "shot"] == [2]


def test_targeted_hold_fires_at_the_named_enemy_and_falls_back_when_out_of_range():
    state = make_state([(0, 50, 50, 40, 0), (1, 55, 50, 40, 3), (1, 62, 50, 40, 3), (1, 150, 50, 40, 3)])
    _, events = step(state, [TARGETED_HOLD + 2, HOLD, HOLD, HOLD])
    assert [e["target"] for e in events if e["type"] == "shot"] == [2]
    _, events = step(state, [TARGETED_HOLD + 3, HOLD, HOLD, HOLD])
    assert [e["target"] for e in events if e["type"] == "shot"] == [1]


def test_a_marine_killed_this_tick_does_not_move():
    state = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 6, 0)])
    nxt, _ = step(state, [HOLD, E])
    assert nxt.hp[1] == 0 and int(nxt.x[1]) == 20


def test_moving_marines_do_not_fire():
    state = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 40, 0)])
    _, events = step(state, [N, S])
    assert not [e for e in events if e["type"] == "shot"]


def test_invalid_actions_become_holds_with_an_event_and_strict_mode_raises():
    state = make_state([(0, 10, 10, 40, 0), (0, 12, 10, 0, 0), (1, 200, 10, 40, 0)])
    nxt, events = step(state, [99, E, TARGETED_HOLD + 1])
    reasons = {e["unit"]: e["reason"] for e in events if e["type"] == "invalid_action"}
    assert reasons == {0: "action out of range", 1: "unit is dead", 2: "target is dead"}
    assert int(nxt.x[1]) == 12
    with pytest.raises(InvalidActionError):
        step(state, [99, HOLD, HOLD], strict=True)
    with pytest.raises(InvalidActionError):
        step(state, [HOLD, HOLD], strict=False)  # wrong number of actions is always an error


def test_targeting_a_teammate_is_invalid():
    state = make_state([(0, 10, 10, 40, 0), (0, 12, 10, 40, 0), (1, 200, 10, 40, 0)])
    _, events = step(state, [TARGETED_HOLD + 1, HOLD, HOLD])
    assert [e["reason"] for e in events if e["type"] == "invalid_action"] == ["target is not an enemy"]


def test_a_finished_game_refuses_to_step():
    state = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 6, 0)])
    state, _ = step(state, [HOLD, HOLD])
    assert state.outcome.winner == 0
    with pytest.raises(GameOverError):
        step(state, [HOLD, HOLD])


def test_max_ticks_compares_counts_then_hp_then_draws():
    far = [(0, 10, 10, 40, 0), (0, 10, 12, 40, 0), (1, 200, 10, 40, 0)]
    state, _ = step(make_state(far, max_ticks=1), [HOLD] * 3)
    assert (state.outcome.winner, state.outcome.reason) == (0, "max_ticks")
    state, _ = step(make_state([(0, 10, 10, 30, 0), (1, 200, 10, 40, 0)], max_ticks=1), [HOLD] * 2)
    assert state.outcome.winner == 1
    state, events = step(make_state([(0, 10, 10, 40, 0), (1, 200, 10, 40, 0)], max_ticks=1), [HOLD] * 2)
    assert state.outcome.winner is None
    assert events[-1] == {"type": "game_over", "winner": None, "score": [1, 1], "reason": "max_ticks"}


def test_rewards_count_damage_and_the_terminal_bonus():
    state = make_state([(0, 10, 10, 40, 0), (0, 10, 14, 40, 0), (1, 20, 10, 40, 0)])
    nxt, events = step(state, [HOLD, HOLD, HOLD])
    # Team 0 deals 12, takes 6 (unit 2 fires at its nearest, unit 0).
    assert RTS.rewards(state, nxt, events).tolist() == [6 / 40, -6 / 40]
    assert RTS.local_rewards(state, nxt, events).tolist() == [0.0, 6 / 40, -6 / 40]
    final = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 6, 0)])
    done, events = step(final, [HOLD, HOLD])
    # Both lose 6 hp (simultaneous fire); team 0 wins.
    assert RTS.rewards(final, done, events).tolist() == [10.0, -10.0]


def test_local_rewards_share_the_terminal_bonus_among_a_teams_marines():
    # Unit 0 and unit 2 trade 6 hp; unit 1 stands far off; team 0 (two marines) wins.
    units = [(0, 10, 10, 40, 0), (0, 10, 200, 40, 0), (1, 20, 10, 6, 0)]
    state = make_state(units)
    done, events = step(state, [HOLD] * 3)
    assert done.outcome.winner == 0
    assert RTS.local_rewards(state, done, events).tolist() == [10 / 2, 10 / 2, -10.0]
    # The team reward keeps the whole bonus, and a team's shares add up to it.
    assert RTS.rewards(state, done, events).tolist() == [10.0, -10.0]


def test_super_marines_hit_harder_and_last_longer():
    squads = [{"count": 1, "unit": "marine", "spawn": [0, 0, 20, 20]},
              {"count": 1, "unit": "super_marine", "spawn": [100, 0, 20, 20]}]
    config = RTS.make_config("10v13_super", {"squads": squads})
    state = RTS.state_from_data(config, {"tick": 0, "x": [10, 20], "y": [10, 10], "hp": [40, 60], "cooldown": [0, 0], "outcome": None})
    nxt, _ = step(state, [HOLD, HOLD])
    assert nxt.hp.tolist() == [31, 54]


def test_scenarios_shape_the_squads():
    assert [s.count for s in RTS.make_config("10v13").squads] == [10, 13]
    assert [s.unit for s in RTS.make_config("10v13_super").squads] == ["marine", "super_marine"]
    state = RTS.initial_state(RTS.make_config("10v13"), seed=5)
    assert (state.x[:10] < 80).all() and (state.x[10:] >= 160).all()
    assert len({(int(x), int(y)) for x, y in zip(state.x, state.y)}) == 23


@pytest.mark.parametrize("overrides, field", [
    ({"unit_types": {"marine": {"max_hp": -5}}}, "unit_types.marine.max_hp"),
    ({"squads": [{"count": 10, "spawn": [230, 100, 20, 40]}, {"count": 10, "spawn": [160, 100, 20, 40]}]}, "squads[0].spawn"),
    ({"squads": [{"count": 10, "spawn": [60, 100, 2, 2]}, {"count": 10, "spawn": [160, 100, 20, 40]}]}, "squads[0].count"),
    ({"squads": [{"count": 10, "unit": "tank"}, {"count": 10, "spawn": [160, 100, 20, 40]}]}, "squads[0].unit"),
    ({"max_tick": 10}, "max_tick"),
    ({"width": "wide"}, "width"),
])
def test_impossible_configs_name_the_field(overrides, field):
    with pytest.raises(ConfigError) as caught:
        RTS.make_config("10v10", overrides)
    assert caught.value.field == field


def test_a_user_scenario_file_needs_no_code(tmp_path, monkeypatch):
    path = tmp_path / "duel.toml"
    path.write_text('name = "duel"\ngame = "rts"\ndescription = "one on one"\n'
                    '[[config.squads]]\ncount = 1\nspawn = [60, 100, 20, 40]\n'
                    '[[config.squads]]\ncount = 1\nspawn = [160, 100, 20, 40]\n')
    assert [s.count for s in RTS.make_config(str(path)).squads] == [1, 1]
    monkeypatch.setenv("ARENA_SCENARIO_PATH", str(tmp_path))
    assert "duel" in RTS.scenarios()
    assert RTS.num_units(RTS.make_config("duel")) == 2
    with pytest.raises(ConfigError):
        RTS.make_config("nonesuch")


def test_state_data_is_validated():
    state = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 40, 0)])
    data = RTS.state_to_data(state)
    for bad in ({**data, "x": [10]}, {**data, "hp": [41, 40]}, {**data, "x": [20, 20]}, {**data, "x": [-1, 20]}, {"tick": 0}):
        with pytest.raises(ConfigError):
            RTS.state_from_data(state.config, bad)


def test_state_hash_is_canonical():
    a = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 40, 0)])
    b = RTS.state_from_data(a.config, RTS.state_to_data(a))
    assert RTS.state_hash(a) == RTS.state_hash(b)
    c = make_state([(0, 10, 10, 39, 0), (1, 20, 10, 40, 0)])
    assert RTS.state_hash(a) != RTS.state_hash(c)
    assert np.array_equal(a.x, b.x)


def test_state_hash_does_not_depend_on_how_the_arrays_lie_in_memory():
    """The hash reads a state's int64 arrays in place; arrays of another byte order, width or
    stride (a hand-built state) are converted first, so the hash stays the same."""
    a = make_state([(0, 10, 10, 40, 0), (1, 20, 10, 40, 0)])
    for convert in (lambda v: v.astype(">i8"), lambda v: v.astype(np.int32), lambda v: np.repeat(v, 2)[::2]):
        b = dataclasses.replace(a, x=convert(a.x), y=convert(a.y), hp=convert(a.hp), cooldown=convert(a.cooldown))
        assert np.array_equal(b.x, a.x) and RTS.state_hash(b) == RTS.state_hash(a)
    assert le_array(np.array([1, -2], dtype=">i8")).tobytes() == (1).to_bytes(8, "little") + (-2).to_bytes(8, "little", signed=True)
