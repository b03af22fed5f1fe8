"""The run-time model: shipped files, predictions, and bad input (one clear line each)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import replays
from arena.cli import main
from arena.games import get_game
from arena.match import TimeBudget
from arena.matches import play_match
from arena.winprob import WinProbError, kit, load, shipped, shipped_predictor
from arena.winprob.data import EVAL_FRACTIONS, match_samples
from replays import ReplayWriter


@pytest.mark.parametrize("game_name", ["rts", "soccer"])
def test_every_packaged_scenario_has_a_shipped_model(game_name):
    game = get_game(game_name)
    model = shipped(game_name)
    assert set(model.scenarios) == set(game.scenarios())
    for scenario in game.scenarios():
        config = game.make_config(scenario)
        predict = model.predictor(scenario, config)
        state = game.initial_state(config, seed=4)
        assert 0.0 < predict(state) < 1.0
        assert 0.0 < model.predictor(scenario, config, baseline=True)(state) < 1.0


def test_shipped_predictor_is_none_without_a_model():
    game = get_game("rts")
    assert shipped_predictor("rts", "10v10", game.make_config("10v10")) is not None
    assert shipped_predictor("rts", "10v10", game.make_config("10v10", {"max_ticks": 60})) is None
    assert shipped_predictor(game, "duel", game.make_config("10v10")) is None


def test_the_shipped_model_knows_the_scenarios_asymmetry():
    game = get_game("rts")
    model = shipped("rts")

    def at_start(scenario: str) -> float:
        config = game.make_config(scenario)
        return float(np.mean([model.predictor(scenario, config)(game.initial_state(config, seed)) for seed in range(5)]))

    even, outnumbered, outgunned = at_start("10v10"), at_start("10v13"), at_start("10v13_super")
    assert abs(even - 0.5) < 0.1
    assert outgunned < outnumbered < even


def test_a_finished_state_gets_its_result():
    game = get_game("rts")
    config = game.make_config("10v10")
    state = game.initial_state(config, seed=1)
    predict = shipped("rts").predictor("10v10", config)
    hp = state.hp.copy()
    hp[game.team_units(config, 1)] = 0
    ended = game.state_from_data(config, {**game.state_to_data(state), "hp": hp.tolist(),
                                          "outcome": {"winner": 0, "score": [10, 0], "reason": "elimination"}})
    assert predict(ended) == 1.0


def test_predictions_follow_the_fight():
    """Team 0 losing marines late in a match drives its probability down."""
    game = get_game("rts")
    config = game.make_config("10v10")
    state = game.initial_state(config, seed=2)
    predict = shipped("rts").predictor("10v10", config)
    data = game.state_to_data(state)
    hp = np.array(data["hp"])
    hp[game.team_units(config, 0)[:6]] = 0
    behind = game.state_from_data(config, {**data, "tick": 300, "hp": hp.tolist()})
    level = game.state_from_data(config, {**data, "tick": 300})
    assert predict(behind) < 0.2 < predict(level)


def test_soccer_lead_late_is_nearly_decisive():
    game = get_game("soccer")
    config = game.make_config("4v4")
    data = game.state_to_data(game.initial_state(config, seed=1))
    model = shipped("soccer")
    ahead = game.state_from_data(config, {**data, "tick": 380, "score": [2, 0]})
    behind = game.state_from_data(config, {**data, "tick": 380, "score": [0, 2]})
    assert model.predictor("4v4", config)(ahead) > 0.9 and model.predictor("4v4", config)(behind) < 0.1


def test_live_and_replayed_features_are_one_path(tmp_path):
    """The probability a live match put in its frames is the shipped model's on the features that
    `arena.winprob.data` reads from the replay, with the team prior of the header's specs."""
    play_match("soccer", ("scripted", "cgrl:soccer_4v4"), scenario="4v4", seed=3, budget=TimeBudget(enforce=False),
               sinks=[ReplayWriter(tmp_path, name="m", scene_hz=0)])
    match = match_samples(tmp_path / "m.mcap", EVAL_FRACTIONS)
    entry = shipped("soccer").scenarios["4v4"]
    assert entry.prior is not None and entry.prior.difference(match.teams) != 0.0
    with replays.open(tmp_path / "m.mcap") as replay:
        recorded = [replay.header["initial"]["win_prob"] if t == replay.first_tick else replay.frame_at(int(t))["win_prob"]
                    for t in match.ticks]
    assert len(recorded) == len(EVAL_FRACTIONS)
    assert [round(float(p), 4) for p in entry.model.probability(entry.inputs(match.features, match.teams))] == recorded
    assert len(set(recorded)) > 5


def test_a_predictor_reads_each_state_alone():
    """A predictor keeps nothing between calls: a match's states in reverse order, or each given to
    a new predictor, get the figures they get in order (what lets a replay sample only some states)."""
    game = get_game("soccer")
    config = game.make_config("4v4")
    teams = ("scripted", "cgrl:soccer_4v4")
    states: list[Any] = []

    class KeepStates:
        def start(self, header: dict[str, Any]) -> None:
            states.append(game.state_from_data(config, header["initial"]["state"]))

        def take_tick(self, record: Any) -> None:
            states.append(record.state)

        def finish(self, result: dict[str, Any]) -> None:
            pass

    play_match("soccer", teams, scenario="4v4", seed=5, budget=TimeBudget(enforce=False), sinks=[KeepStates()])
    model = shipped("soccer")
    predict = model.predictor("4v4", config, teams=teams)
    in_order = [predict(s) for s in states]
    assert len(set(in_order)) > 3, "the states differ enough for the figures to move"
    backwards = model.predictor("4v4", config, teams=teams)
    assert [backwards(s) for s in reversed(states)] == in_order[::-1]
    assert [model.predictor("4v4", config, teams=teams)(s) for s in states] == in_order


def test_the_team_prior_rates_the_shipped_teams_and_an_unknown_team_is_neutral():
    """At kick-off the model leans toward the stronger team, as a live match knows it from the
    specs; a team the fit never saw (a user's bot) gets the mean team's rating."""
    game = get_game("soccer")
    config = game.make_config("4v4")
    state = game.initial_state(config, seed=1)
    model = shipped("soccer")
    prior = model.scenarios["4v4"].prior
    assert prior is not None and prior.ratings["scripted"] > prior.ratings["random"]
    assert abs(sum(prior.ratings.values())) < 1e-9
    assert prior.difference(("my_bot", "their_bot")) == prior.difference(None) == 0.0
    assert prior.difference(("my_bot", "random")) == -prior.ratings["random"]

    def kick_off(teams: tuple[str, str] | None) -> float:
        return model.predictor("4v4", config, teams=teams)(state)

    assert kick_off(("scripted", "random")) > 0.8 > 0.2 > kick_off(("random", "scripted"))
    assert kick_off(("my_bot", "their_bot")) == kick_off(None) == kick_off(("x", "y"))
    predictor = shipped_predictor("soccer", "4v4", config, ("scripted", "random"))
    assert predictor is not None and predictor(state) == kick_off(("scripted", "random"))


# -- bad input -------------------------------------------------------------------------------------
def one_line_error(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("arena: error: "), err
    return err


def test_a_model_of_another_game(recorded, tmp_path, capsys):
    soccer_model = shipped("soccer").source
    err = one_line_error(capsys, ["winprob", "eval", soccer_model, str(recorded["rts_10v10"]), "--png", str(tmp_path / "x.png")])
    assert "a win-probability model of soccer, not of rts" in err


def test_a_model_of_another_scenario(fitted, recorded, tmp_path, capsys):
    err = one_line_error(capsys, ["winprob", "eval", str(fitted), str(recorded["rts_10v13"]), "--png", str(tmp_path / "x.png")])
    assert "no model of the rts scenario '10v13' (it has 10v10)" in err
    game = get_game("rts")
    with pytest.raises(WinProbError, match="no model of the rts scenario 'duel'"):
        load(fitted).predictor("duel", game.make_config("10v10"))


def test_a_soccer_model_of_another_scenario(recorded, tmp_path, capsys):
    """The shipped soccer file has no model of a 4 v 4 with another config (the recorded matches'
    --max-ticks 150), nor of an unknown scenario: one line each."""
    err = one_line_error(capsys, ["winprob", "eval", shipped("soccer").source, str(recorded["soccer_4v4"]),
                                  "--png", str(tmp_path / "x.png")])
    assert "the model of '4v4' was fitted on another config" in err
    game = get_game("soccer")
    with pytest.raises(WinProbError, match="no model of the soccer scenario '11v11' \\(it has 4v4, 8v8\\)"):
        shipped("soccer").predictor("11v11", game.make_config("8v8"), teams=("scripted", "random"))
    with pytest.raises(WinProbError, match="fitted on another config"):
        shipped("soccer").predictor("4v4", game.make_config("8v8"))


def test_a_model_of_another_config_of_the_scenario(fitted, recorded, tmp_path, capsys):
    err = one_line_error(capsys, ["winprob", "eval", str(fitted), str(recorded["rts_10v10_short"]), "--png", str(tmp_path / "x.png")])
    assert "fitted on another config" in err


def test_a_version_1_file_still_loads(fitted, tmp_path):
    """Files of format arena-winprob/1 (logistic models only) load as before."""
    with np.load(fitted, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"][()]))
    arrays["meta"] = np.array(json.dumps({**meta, "format": "arena-winprob/1",
                                          "scenarios": [{k: v for k, v in s.items() if k != "kind"} for s in meta["scenarios"]]}))
    np.savez(tmp_path / "v1.npz", **arrays)
    game = get_game("rts")
    config = game.make_config("10v10")
    state = game.initial_state(config, seed=1)
    assert load(tmp_path / "v1.npz").predictor("10v10", config)(state) == load(fitted).predictor("10v10", config)(state)


def test_an_old_soccer_model_file_fails_in_one_line(tmp_path, capsys):
    """A soccer model of features this Arena no longer computes (the match's folded evidence) is refused."""
    source = shipped("soccer").source
    with np.load(source, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"][()]))
    arrays["meta"] = np.array(json.dumps({**meta, "features": [*kit("soccer").FEATURES, "possession"]}))
    np.savez(tmp_path / "old.npz", **arrays)
    err = one_line_error(capsys, ["winprob", "info", str(tmp_path / "old.npz")])
    assert "fitted on other soccer features than this Arena computes" in err


@pytest.mark.parametrize("damage", ["tree_loop", "tree_feature", "tree_kind", "no_prior", "prior_text", "prior_nan"])
def test_damaged_trees(tmp_path, capsys, damage):
    with np.load(shipped("soccer").source, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"][()]))
    if damage == "tree_loop":
        left = arrays["s0.model.left"].copy()
        second_root = arrays["s0.model.roots"][1]
        assert left[second_root] != second_root, "the second tree has a split"
        left[second_root] = 0  # an inner node pointing back at the first tree's root
        arrays["s0.model.left"] = left
    elif damage == "tree_feature":
        arrays["s0.model.feature"] = arrays["s0.model.feature"] + len(meta["features"])
    else:
        first = dict(meta["scenarios"][0])
        if damage == "tree_kind":
            first["kind"] = "forest"
        elif damage == "no_prior":
            del first["prior"]
        else:
            first["prior"] = {"ratings": {"scripted": "strong" if damage == "prior_text" else float("nan")}}
        arrays["meta"] = np.array(json.dumps({**meta, "scenarios": [first] + meta["scenarios"][1:]}))
    np.savez(tmp_path / "bad.npz", **arrays)
    err = one_line_error(capsys, ["winprob", "info", str(tmp_path / "bad.npz")])
    assert "damaged model file" in err


@pytest.mark.parametrize("damage", ["garbage", "truncated", "no_meta", "nan", "wrong_width", "other_format", "changed_features"])
def test_damaged_model_files(fitted, tmp_path, capsys, damage):
    path = tmp_path / "bad.npz"
    source = fitted.read_bytes()
    with np.load(fitted, allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    meta = json.loads(str(arrays["meta"][()]))
    if damage == "garbage":
        path.write_bytes(b"not a model at all")
    elif damage == "truncated":
        path.write_bytes(source[: len(source) // 2])
    else:
        if damage == "no_meta":
            del arrays["meta"]
        elif damage == "nan":
            arrays["s0.model.coef"] = arrays["s0.model.coef"] * np.nan
        elif damage == "wrong_width":
            arrays["s0.model.coef"] = arrays["s0.model.coef"][:-1]
        elif damage == "other_format":
            arrays["meta"] = np.array(json.dumps({**meta, "format": "arena-winprob/99"}))
        elif damage == "changed_features":
            arrays["meta"] = np.array(json.dumps({**meta, "features": meta["features"][:-1] + ["renamed"]}))
        np.savez(path, **arrays)
    with pytest.raises(WinProbError) as caught:
        load(path)
    assert "\n" not in str(caught.value) and str(path) in str(caught.value)
    one_line_error(capsys, ["winprob", "info", str(path)])


def test_a_pickled_model_file_is_not_unpickled(tmp_path):
    path = tmp_path / "pickled.npz"
    np.savez(path, meta=np.array([{"format": "arena-winprob/1"}], dtype=object))
    with pytest.raises(WinProbError, match="not a win-probability model file"):
        load(path)


def test_missing_model_file(tmp_path, capsys):
    err = one_line_error(capsys, ["winprob", "info", str(tmp_path / "none.npz")])
    assert "no such file" in err


class Unfinished:
    """A sink that records like a `ReplayWriter` but is killed before the match's end: no result."""

    def __init__(self, folder: Path):
        self.writer = ReplayWriter(folder, name="unfinished")

    def start(self, header: dict) -> None:
        self.writer.start(header)

    def take_tick(self, record: object) -> None:
        self.writer.take_tick(record)

    def finish(self, result: dict) -> None:
        return None


def test_a_replay_without_a_result(tmp_path, capsys):
    play_match("rts", ("random", "random"), scenario="10v10", seed=1, budget=TimeBudget(enforce=False),
               sinks=[Unfinished(tmp_path)])
    salvaged = Path(replays.salvage(tmp_path / "unfinished.mcap.part")["output"])
    with replays.open(salvaged) as replay:
        assert replay.result is None and replay.ticks > 100
    err = one_line_error(capsys, ["winprob", "eval", shipped("rts").source, str(salvaged), "--png", str(tmp_path / "x.png")])
    assert "the match did not finish (no result)" in err


def test_not_a_replay_and_empty_folders(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    err = one_line_error(capsys, ["winprob", "fit", str(tmp_path / "empty"), "--out", str(tmp_path / "m.npz")])
    assert "no replays" in err
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "x.mcap").write_bytes(b"junk")
    err = one_line_error(capsys, ["winprob", "eval", shipped("rts").source, str(tmp_path / "junk"), "--png", str(tmp_path / "x.png")])
    assert "not an MCAP file" in err


def test_samples_skip_the_final_state(recorded):
    path = next(iter(sorted(recorded["rts_10v10"].glob("*.mcap"))))
    match = match_samples(path, EVAL_FRACTIONS)
    with replays.open(path) as replay:
        assert match.ticks.max() < replay.ticks
        assert not any(replay.game.is_terminal(replay.state_at(int(t))) for t in match.ticks)
    assert match.features.shape == (len(EVAL_FRACTIONS), len(kit("rts").FEATURES))
