"""Team 0's win probability in the frames and the header, what the teams see of it, and the
result's summary (per-unit statistics, turning points)."""

from __future__ import annotations

from typing import Any

import pytest

from ai.team import Team
from arena import winprob
from arena.games import get_game
from arena.match import MatchSetup, TimeBudget
from arena.match.summary import MIN_SWING, MatchSummary
from arena.matches import new_match

INLINE = TimeBudget(enforce=False)


class Keep:
    """A sink keeping the header, the tick records and the result."""

    def start(self, header: dict[str, Any]) -> None:
        self.header = header
        self.records: list[Any] = []

    def take_tick(self, record: Any) -> None:
        self.records.append(record)

    def finish(self, result: dict[str, Any]) -> None:
        self.result = result


class Watcher(Team):
    """Holds still and keeps every observation it is given."""

    def __init__(self) -> None:
        self.seen: list[dict[str, Any]] = []

    def act(self, observation: dict[str, Any]) -> Any:
        self.seen.append(observation)
        return [0] * len(observation["units"])


CLOSE = {"rts": ("scripted", "aggressive"), "soccer": ("scripted", "cgrl:soccer_4v4")}
"""Pairings whose probability swings: the soccer model knows from the specs that scripted beats
aggressive (its team prior), so only an even pairing's figure moves much."""


def play(game: str, scenario: str, teams: tuple[str, str] = ("scripted", "aggressive"), **options: Any) -> tuple[Keep, Any]:
    keep = Keep()
    match = new_match(MatchSetup(game=game, teams=teams, scenario=scenario, seed=2, budget=INLINE, **options), [keep])
    match.run()
    return keep, match


@pytest.mark.parametrize("game,scenario", [("rts", "10v13"), ("soccer", "4v4")])
def test_every_frame_carries_the_shipped_models_probability(game, scenario):
    keep, match = play(game, scenario, CLOSE[game])
    predict = winprob.shipped(game).predictor(scenario, match.config, teams=match.specs)
    assert keep.header["initial"]["win_prob"] == round(predict(match.game.initial_state(match.config, 2)), 4)
    frames = [r.frame() for r in keep.records]
    assert frames and all(f["win_prob"] == round(predict(r.state), 4) for f, r in zip(frames, keep.records))
    assert len({f["win_prob"] for f in frames}) > 3, "the probability moves during a match"
    winner = keep.result["winner"]
    assert frames[-1]["win_prob"] == (0.5 if winner is None else float(winner == 0))
    assert b'"win_prob":' in keep.records[-1].frame_json()
    assert match.win_prob == frames[-1]["win_prob"]


def test_a_match_without_a_model_has_no_field_and_plays_on():
    keep, match = play("rts", "10v13", overrides={"max_ticks": 50})  # another config: the model does not fit
    assert match.win_prob_model is None and match.win_prob is None
    assert "win_prob" not in keep.header["initial"]
    assert keep.records and all("win_prob" not in r.frame() for r in keep.records)
    summary = keep.result["summary"]
    assert summary["turning_points"] is None and summary["stats"]["teams"][0]["units"] == 10


def test_the_option_turns_it_off():
    keep, match = play("rts", "10v13", win_prob=False)
    assert match.win_prob is None and all("win_prob" not in r.frame() for r in keep.records)


@pytest.mark.parametrize("allowed", [False, True])
def test_teams_see_the_probability_only_where_the_setup_allows(allowed):
    from arena.match import Match

    watchers = [Watcher(), Watcher()]
    setup = MatchSetup(game="rts", teams=("watcher", "watcher"), scenario="10v13", seed=1, budget=INLINE,
                       bots_see_win_prob=allowed)
    keep = Keep()
    match = Match(setup, [keep], teams=watchers)
    original = keep.take_tick

    def take_tick(record: Any) -> None:  # two holding squads never meet: 30 ticks will do
        original(record)
        if len(keep.records) == 30:
            match.stop()

    keep.take_tick = take_tick  # type: ignore[method-assign]
    match.run()
    zero, one = watchers[0].seen, watchers[1].seen
    assert len(zero) == len(one) == 30
    if not allowed:
        assert all("win_prob" not in o for o in zero + one)
        return
    probs = [keep.header["initial"]["win_prob"]] + [r.win_prob for r in keep.records]
    assert [o["win_prob"] for o in zero] == probs[:30]
    assert all(abs(a["win_prob"] + b["win_prob"] - 1) < 1e-9 for a, b in zip(zero, one))


def test_rts_statistics_add_up():
    keep, match = play("rts", "10v13")
    stats = keep.result["summary"]["stats"]
    deaths = [e for r in keep.records for e in r.events if e["type"] == "death"]
    teams, units = stats["teams"], stats["units"]
    assert teams[0]["damage_dealt"] == teams[1]["damage_taken"] > 0
    assert teams[1]["damage_dealt"] == teams[0]["damage_taken"] > 0
    assert teams[0]["kills"] + teams[1]["kills"] == len(deaths) > 0
    assert sum(u["shots"] for u in units) == sum(1 for r in keep.records for e in r.events if e["type"] == "shot")
    max_hp = match.state.static.max_hp.tolist()
    for unit in units:
        assert unit["hits"] <= unit["shots"] and (unit["hit_rate"] is None) == (unit["shots"] == 0)
        assert unit["damage_taken"] == max_hp[unit["unit"]] - int(match.state.hp[unit["unit"]])
        assert unit["alive"] == (unit["unit"] not in {d["unit"] for d in deaths})


def test_soccer_statistics_match_the_rules_counts():
    keep, match = play("soccer", "4v4")
    stats = keep.result["summary"]["stats"]
    game_stats = keep.result["stats"]["game"]
    for team in stats["teams"]:
        for key in ("goals", "shots", "passes", "tackles", "tackles_won"):
            assert team[key] == game_stats[key][team["team"]]
            assert team[key] == sum(u[key] for u in stats["units"] if u["team"] == team["team"])
    assert sum(t["possession_pct"] for t in stats["teams"]) == pytest.approx(100.0, abs=0.11)
    assert keep.result["score"] == [t["goals"] for t in stats["teams"]]


def test_turning_points_are_the_largest_swings_and_leave_out_the_end():
    game = get_game("rts")
    config = game.make_config("10v10", {})
    state = game.initial_state(config, 0)
    series = [0.5] * 30 + [0.5 + 0.04 * k for k in range(1, 11)] + [0.9] * 30 + [0.7] * 20 + [0.2] * 10 + [1.0]
    summary = MatchSummary(game, config, state, series[0])
    death = {"type": "death", "unit": 12, "team": 1}
    for tick, p in enumerate(series[1:], start=1):
        summary.add(tick, [death] if tick == 35 else [], p)
    points = summary.turning_points()
    assert points is not None
    assert [(p["from_tick"], p["tick"]) for p in points] == [(80, 90), (29, 39), (60, 70)]
    assert points[0]["swing"] == -0.5 and points[1]["events"] == [{"tick": 35, **death}]
    assert all(abs(p["swing"]) >= MIN_SWING for p in points)
    assert all(p["tick"] != len(series) - 1 for p in points), "the jump to the result is no turning point"
    summary.add(len(series), [], None)
    assert summary.turning_points() is None


@pytest.mark.parametrize("bad", ["damaged", "another_game", "missing"])
def test_a_bad_shipped_model_file_leaves_the_frames_without_the_field(bad, tmp_path, monkeypatch):
    import shutil

    from arena.winprob import model

    if bad == "damaged":
        (tmp_path / "rts.npz").write_bytes(b"PK\x03\x04 not a zip at all")
    elif bad == "another_game":
        shutil.copy(model.SHIPPED_DIR / "soccer.npz", tmp_path / "rts.npz")
    monkeypatch.setattr(model, "SHIPPED_DIR", tmp_path)
    with pytest.raises(winprob.WinProbError) as error:
        winprob.shipped("rts")
    assert "\n" not in str(error.value)
    keep, match = play("rts", "10v13")
    assert match.win_prob_model is None and keep.result["winner"] is not None
    assert all("win_prob" not in r.frame() for r in keep.records)


@pytest.mark.parametrize("flag", [[], ["--bots-see-win-prob"]])
def test_a_process_bot_gets_the_probability_over_the_protocol_only_with_the_flag(flag, tmp_path, capsys):
    import sys
    from pathlib import Path

    from arena.cli import main

    seen = tmp_path / "seen.txt"
    bot = Path(__file__).parent / "bots" / "win_prob_bot.py"
    code = main(["match", "--game", "rts", "--scenario", "10v13", "--teams", f"process(cmd='{sys.executable} {bot} {seen}')",
                 "aggressive", "--no-replay", *flag])
    capsys.readouterr()
    lines = seen.read_text().split()
    assert code == 0 and len(lines) > 10
    if not flag:
        assert set(lines) == {"absent"}
    else:
        probabilities = [float(p) for p in lines]
        assert all(0 <= p <= 1 for p in probabilities) and len(set(probabilities)) > 1


def test_the_match_table_shows_the_rates_and_the_turning_points():
    from arena.cli import format_result

    keep, match = play("soccer", "4v4", CLOSE["soccer"])
    table = format_result(keep.result)
    assert "possession %" in table
    points = keep.result["summary"]["turning_points"]
    assert points and f"tick {points[0]['tick']} (" in table
    keep, match = play("rts", "10v13", overrides={"max_ticks": 300})  # no model: no turning points line
    table = format_result(keep.result)
    assert "hit rate" in table and "turning points" not in table
