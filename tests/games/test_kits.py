"""The game kits: found through the registry, and what they tell the layers above."""

from __future__ import annotations

import json

import pytest

from arena.games import ConfigError, GameKit, get_game, get_kit, kit_of
from arena.games.kit import describe_events
from arena.games.rts import TARGETED_HOLD
from arena.matches import play_match


def _header(game: str) -> dict:
    """The header of a real two-tick match."""

    class Keep:
        header: dict | None = None

        def start(self, header):
            Keep.header = header

        def take_tick(self, record):
            pass

        def finish(self, result):
            pass

    play_match(game, ("scripted", "scripted"), seed=1, overrides={"max_ticks": 2}, sinks=[Keep()])
    assert Keep.header is not None
    return Keep.header


def test_each_built_in_game_has_its_kit_and_an_unknown_one_fails_clearly():
    assert get_kit("rts").controls == "orders"
    assert get_kit("soccer_v1").controls == "avatar"
    assert get_kit("rts") is kit_of(get_game("rts_v1"))
    with pytest.raises(ConfigError, match="unknown game 'chess'"):
        get_kit("chess")


def test_a_game_registered_without_a_kit_gets_the_neutral_one():
    kit = GameKit()
    assert kit.controls is None
    assert kit.validate_command({"type": "order"}) == "no human controls for this game"
    model = kit.client_model({"unit_teams": [0, 1]})
    assert [u["team"] for u in model["units"]] == [0, 1]
    assert [line.text for line in describe_events(model, 3, [{"type": "time_up"}, {"type": "shot"}])] == ["time up"]


@pytest.mark.parametrize("game", ["rts", "soccer"])
def test_the_client_model_is_json_and_names_every_unit(game):
    header = _header(game)
    model = json.loads(json.dumps(get_kit(game).client_model(header)))
    assert len(model["units"]) == len(header["unit_teams"])
    assert [u["team"] for u in model["units"]] == header["unit_teams"]
    assert model["ticks_per_second"] == get_kit(game).ticks_per_second
    assert model["jumps"] == {"rts": ["death"], "soccer": ["goal"]}[game]


def test_rts_units_carry_their_type_and_the_score_counts_the_living():
    kit = get_kit("rts")
    header = {"unit_teams": [0, 0, 1], "config": {
        "squads": [{"unit": "marine", "count": 2}, {"unit": "super_marine", "count": 1}],
        "unit_types": {"marine": {"max_hp": 40, "range": 16.0}, "super_marine": {"max_hp": 400, "range": 20.0}}}}
    units = kit.units(header)
    assert [(u.kind, u.index, u.max_hp, u.is_super) for u in units] == [
        ("marine", 0, 40, False), ("marine", 1, 40, False), ("super_marine", 0, 400, True)]
    assert kit.score({"hp": [0, 5, 7]}, [0, 0, 1]) == [1, 1]
    assert get_kit("soccer").score({"score": [2, 1]}, [0, 1]) == [2, 1]


def test_rts_events_fold_shots_into_deaths_and_count_invalid_actions():
    header = {"unit_teams": [0, 0, 1, 1], "config": {"squads": [{"unit": "marine", "count": 4}]}}
    model = get_kit("rts").client_model(header)
    events = [{"type": "shot", "unit": 0, "target": 2}, {"type": "shot", "unit": 1, "target": 2},
              {"type": "death", "unit": 2}, {"type": "death", "unit": 3},
              {"type": "invalid_action", "unit": 0}, {"type": "invalid_action", "team": 0},
              {"type": "invalid_action", "unit": 3}]
    lines = describe_events(model, 7, events)
    assert [line.text for line in lines] == [
        "marines 0 and 1 (blue) killed marine 2 (red)", "marine 3 (red) died",
        "2 invalid actions by blue", "1 invalid action by red"]
    assert lines[0].parts[0] == ("marines 0 and 1 (blue)", 0) and lines[0].parts[2] == ("marine 2 (red)", 1)
    assert lines[2].team == 0 and lines[2].tick == 7


def test_soccer_events_read_as_before():
    model = get_kit("soccer").client_model({"unit_teams": [0, 0, 1, 1], "config": {"players": 2}})
    events = [{"type": "pass", "unit": 0, "to": 1}, {"type": "shot", "unit": 1, "result": "goal", "distance": 4},
              {"type": "shot", "unit": 2, "result": "blocked", "by": 0}, {"type": "shot", "unit": 3, "result": "miss"},
              {"type": "tackle", "unit": 2, "target": 1, "success": True}, {"type": "goal", "unit": 1, "how": "shot"},
              {"type": "kickoff", "team": 1}, {"type": "team_fault", "team": 0, "faults": 2, "reason": "timeout"},
              {"type": "game_over", "winner": 0, "score": [1, 0], "reason": "time_limit"}]
    assert [line.text for line in describe_events(model, 9, events)] == [
        "pass blue 0 → blue 1", "shot by red 2 (? out) blocked by blue 0", "shot by red 3 (? out) missed",
        "red 2 tackles blue 1 and wins the ball", "goal by blue 1 (shot)", "kick-off red",
        "blue fault #2: timeout", "game over: blue wins 1 – 0 (time limit)"]


def test_commands_are_checked_by_the_kit_of_their_game():
    rts, soccer = get_kit("rts"), get_kit("soccer")
    assert rts.validate_command({"type": "order", "units": [1], "order": "attack", "target": 2}) is None
    assert rts.validate_command({"type": "input"}) == "unknown rts command 'input' (known: order)"
    assert soccer.validate_command({"type": "switch", "unit": None}) is None
    assert soccer.validate_command({"type": "order"}).startswith("unknown soccer command")
    assert (rts.targeted_hold, soccer.targeted_hold) == (TARGETED_HOLD, None)


def test_the_soccer_scene_has_its_goal_mouths():
    config = get_game("soccer").config_from_data(_header("soccer")["config"])
    west, east = get_kit("soccer").scene_fixtures(config, 20, 11)
    assert (west.x, east.x) == (-0.5, 20.5) and west.size_y == config.goal_width
    assert get_kit("rts").scene_fixtures(None, 64, 64) == []
