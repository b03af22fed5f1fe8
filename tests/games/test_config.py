"""Configs are immutable values: they hash and compare by value, whichever way they were built."""

import copy
import dataclasses
import json
import os
import pickle

import pytest

from arena.games import ConfigError, get_game, list_games
from arena.games.config import FrozenMap, config_from_data, config_to_data
from arena.games.rts.config import RtsConfig, Squad, UnitType
from arena.games.soccer.config import SoccerConfig

RTS = get_game("rts")
SOCCER = get_game("soccer")

EVERY_SCENARIO = [(game.name, name) for game in list_games() for name in game.scenarios()]


def _copy(config):
    return type(config)(**{f.name: getattr(config, f.name) for f in dataclasses.fields(config)})


@pytest.mark.parametrize("game_name, scenario", EVERY_SCENARIO)
def test_every_scenario_config_hashes_by_value(game_name, scenario):
    game = get_game(game_name)
    config = game.make_config(scenario)
    data = game.config_to_data(config)
    # A copy made field by field bypasses the build cache: a different object, the same value.
    rebuilt = _copy(config)
    assert rebuilt is not config
    assert rebuilt == config and hash(rebuilt) == hash(config) and {config: 1}[rebuilt] == 1
    assert game.config_from_data(data) == config
    uncached = config_from_data(game.config_type, data, "config")  # a nested build skips the cache
    assert uncached is not config and uncached == config
    assert pickle.loads(pickle.dumps(config)) == config
    assert copy.deepcopy(config) == config


def test_tables_are_read_only_and_configs_frozen():
    config = RTS.make_config("10v13_super")
    assert isinstance(config.unit_types, FrozenMap)
    assert config.unit_types["super_marine"].max_hp == 60
    assert list(config.unit_types) == ["marine", "super_marine"]
    with pytest.raises(TypeError):
        config.unit_types["tank"] = UnitType()  # type: ignore[index]
    with pytest.raises(dataclasses.FrozenInstanceError):
        config.width = 3  # type: ignore[misc]
    assert isinstance(config.squads, tuple)


def test_a_config_built_by_hand_from_dicts_and_lists_is_frozen_and_equal_to_the_built_one():
    by_hand = RtsConfig(
        unit_types={"marine": UnitType()},  # type: ignore[arg-type]
        squads=[Squad(2, "marine", [0, 0, 4, 4]), Squad(2, "marine", [10, 0, 4, 4])],  # type: ignore[arg-type]
    )
    built = RTS.config_from_data({
        "unit_types": {"marine": {}},
        "squads": [{"count": 2, "spawn": [0, 0, 4, 4]}, {"count": 2, "spawn": [10, 0, 4, 4]}],
    })
    assert isinstance(by_hand.unit_types, FrozenMap) and isinstance(by_hand.squads[0].spawn, tuple)
    assert by_hand == built and hash(by_hand) == hash(built)
    soccer = SoccerConfig(players=2, formation=[[0, 1], [2, 3]])  # type: ignore[arg-type]
    assert soccer.formation == ((0, 1), (2, 3))
    hash(soccer)


def test_equal_configs_share_their_static_facts_and_state_hashes():
    config = RTS.make_config("10v10")
    twin = _copy(config)
    assert twin is not config
    a, b = RTS.initial_state(config, 7), RTS.initial_state(twin, 7)
    assert a.static is b.static
    assert RTS.state_hash(a) == RTS.state_hash(b)
    other = RTS.make_config("10v10", {"unit_types": {"marine": {"damage": 7}}})
    assert other != config and RTS.initial_state(other, 7).static is not a.static


def test_the_build_cache_tells_true_from_one():
    assert SOCCER.make_config("4v4", {"end_on_goal": True}).end_on_goal is True
    with pytest.raises(ConfigError) as caught:
        SOCCER.make_config("4v4", {"end_on_goal": 1})
    assert caught.value.field == "end_on_goal"
    assert list(RTS.make_config("10v10", {"unit_types": {1: {}, "marine": {}}}).unit_types) == ["1", "marine"]
    assert list(RTS.make_config("10v10", {"unit_types": {True: {}, "marine": {}}}).unit_types) == ["True", "marine"]
    # Equal data gives the one cached object; an integer for a float field converts alike.
    assert RTS.make_config("10v10", {"win_bonus": 5}) is RTS.make_config("10v10", {"win_bonus": 5})
    assert RTS.make_config("10v10", {"win_bonus": 5}) == RTS.make_config("10v10", {"win_bonus": 5.0})


def test_negative_zero_reads_as_zero():
    config = RTS.make_config("10v10", {"win_bonus": -0.0})
    assert str(config_to_data(config)["win_bonus"]) == "0.0"
    assert config == RTS.make_config("10v10", {"win_bonus": 0.0})


def test_a_changed_scenario_file_is_read_again(tmp_path):
    path = tmp_path / "duel.toml"
    body = 'game = "rts"\n[[config.squads]]\ncount = {}\nspawn = [60, 100, 20, 40]\n' \
           '[[config.squads]]\ncount = 1\nspawn = [160, 100, 20, 40]\n'
    path.write_text(body.format(1))
    assert RTS.num_units(RTS.make_config(str(path))) == 2
    path.write_text(body.format(3))
    os.utime(path, ns=(path.stat().st_atime_ns, path.stat().st_mtime_ns + 1_000_000))
    assert RTS.num_units(RTS.make_config(str(path))) == 4
    # The cached parse is never handed out: a caller editing its copy changes nothing.
    RTS.scenarios()["10v10"]["config"]["max_ticks"] = 1
    assert RTS.make_config("10v10").max_ticks != 1


def test_frozen_map_compares_with_plain_mappings():
    table = FrozenMap({"a": 1, "b": 2})
    assert table == {"b": 2, "a": 1} and table == FrozenMap({"b": 2, "a": 1})
    assert hash(table) == hash(FrozenMap({"b": 2, "a": 1}))
    assert table != {"a": 1} and table != [("a", 1), ("b", 2)]
    assert repr(table) == "FrozenMap({'a': 1, 'b': 2})"


def test_a_config_class_declaring_a_dict_is_told_to_use_frozen_map():
    @dataclasses.dataclass(frozen=True)
    class Mutable:
        table: dict[str, int] = dataclasses.field(default_factory=dict)

    with pytest.raises(ConfigError, match="FrozenMap"):
        config_from_data(Mutable, {"table": {"a": 1}})


def test_a_hand_built_config_with_ints_for_floats_hashes_states_like_the_built_one():
    data = {"unit_types": {"marine": {"range": 16}}, "reward_hp_scale": 40, "win_bonus": -0.0}
    by_hand = RtsConfig(unit_types={"marine": UnitType(range=16)}, reward_hp_scale=40, win_bonus=-0.0)  # type: ignore[arg-type]
    built = RTS.config_from_data(data)
    assert by_hand == built and config_to_data(by_hand) == config_to_data(built)
    assert json.dumps(config_to_data(by_hand)) == json.dumps(config_to_data(built))
    assert RTS.state_hash(RTS.initial_state(by_hand, 3)) == RTS.state_hash(RTS.initial_state(built, 3))
    assert SoccerConfig(end_on_goal=1).end_on_goal is True  # type: ignore[arg-type]
