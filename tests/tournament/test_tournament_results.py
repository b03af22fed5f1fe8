"""The results file and the ratings: crash-tolerant reading, pure standings, the side handicap."""

from __future__ import annotations

import json
import random

import pytest

from arena.tournament import plan_from_data, schedule, summarize
from arena.tournament.ratings import rate
from arena.tournament.results import ResultsError, ResultsFile, read_results


def _record(i, teams=("a", "b"), winner=None, **extra):
    return {"id": f"m{i:04d}", "index": i, "round": 0, "teams": list(teams), "seed": i, "winner": winner,
            "failed": None, **extra}


def test_append_then_read(tmp_path):
    path = tmp_path / "results.jsonl"
    with ResultsFile(path) as results:
        results.append(_record(0, winner="a"))
        results.append(_record(1))
    assert [r["id"] for r in read_results(path)] == ["m0000", "m0001"]
    assert path.read_bytes().endswith(b"\n")


def test_a_torn_last_line_is_ignored_and_cut_before_appending(tmp_path):
    path = tmp_path / "results.jsonl"
    with ResultsFile(path) as results:
        results.append(_record(0, winner="a"))
        results.append(_record(1, winner="b"))
    intact = path.read_bytes()
    line = json.dumps(_record(2, winner="a")).encode()
    for cut in (1, len(line) // 2, len(line)):  # a kill in the middle of a write, or before its newline
        path.write_bytes(intact + line[:cut])
        assert [r["id"] for r in read_results(path)] == ["m0000", "m0001"]
        results = ResultsFile(path)
        assert sorted(results.load()) == ["m0000", "m0001"]
        assert path.read_bytes() == intact
        results.append(_record(2, winner="a"))
        results.close()
        assert [r["id"] for r in read_results(path)] == ["m0000", "m0001", "m0002"]


def test_damage_before_the_last_line_is_an_error(tmp_path):
    path = tmp_path / "results.jsonl"
    path.write_text(json.dumps(_record(0)) + "\n{not json\n" + json.dumps(_record(1)) + "\n")
    with pytest.raises(ResultsError, match="line 2"):
        read_results(path)


def test_a_match_recorded_twice_keeps_its_first_record(tmp_path):
    path = tmp_path / "results.jsonl"
    with ResultsFile(path) as results:
        results.append(_record(0, winner="a"))
        results.append(_record(0, winner="b"))
    assert ResultsFile(path).load()["m0000"]["winner"] == "a"


def _plan(**changes):
    data = {"name": "t", "game": "soccer", "scenario": "4v4", "teams": ["random", "scripted", "aggressive"],
            "games": 4, "overrides": {"max_ticks": 30}}
    data.update(changes)
    return plan_from_data(data)


def _fake_results(plan, winner_of):
    return [{**e.to_data(), "winner": winner_of(e), "winner_side": None, "failed": None, "score": [0, 0], "ticks": 30}
            for e in schedule(plan)]


def test_standings_are_a_pure_function_of_the_results():
    plan = _plan()
    strength = {"random": 0, "aggressive": 1, "scripted": 2}
    records = _fake_results(plan, lambda e: max(e.teams, key=strength.get) if e.seed % 3 else None)
    shuffled = records[:]
    random.Random(4).shuffle(shuffled)
    a, b = summarize(plan, records), summarize(plan, shuffled)
    assert a["standings"] == b["standings"] and a["sides"] == b["sides"] and a["matrix"] == b["matrix"]
    assert [row["team"] for row in a["standings"]] == ["scripted", "aggressive", "random"]
    top = a["standings"][0]
    assert top["wins"] + top["draws"] + top["losses"] == top["matches"] == 8
    assert a["matrix"]["scripted"]["random"][0] == a["matrix"]["random"]["scripted"][2]
    for row in a["standings"]:
        assert row["uncertainty"] < 25 / 3  # rated: less uncertain than a new team


def test_the_side_handicap_absorbs_an_asymmetric_scenario():
    # Side 1 wins every match (as in rts 10v13), and every pairing plays both sides: the teams
    # are equal, the side is not.
    plan = _plan(teams=["random", "scripted"], games=20)
    records = _fake_results(plan, lambda e: e.teams[1])
    ratings, sides = rate(plan.names, records, side_handicap=True)
    assert sides[1].mu - sides[0].mu > 10
    assert abs(ratings["random"].mu - ratings["scripted"].mu) < 1.5
    # A team that beats the other on both sides is rated higher, whatever the handicap.
    records = _fake_results(plan, lambda e: "scripted")
    ratings, sides = rate(plan.names, records, side_handicap=True)
    assert ratings["scripted"].mu - ratings["random"].mu > 10
    assert abs(sides[0].mu - sides[1].mu) < 1.5
    plain, none = rate(plan.names, records, side_handicap=False)
    assert none is None and plain["scripted"].mu > plain["random"].mu


def test_failed_matches_are_left_out_unless_a_team_is_to_blame():
    plan = _plan(teams=["random", "scripted"], games=2)
    records = _fake_results(plan, lambda e: None)
    records[0] = {**records[0], "failed": "worker process died", "winner": None}
    records[1] = {**records[1], "failed": "worker process died", "winner": "scripted",
                  "forfeit": {"team": 1 if records[1]["teams"][1] == "random" else 0, "reason": "crash"}}
    summary = summarize(plan, records)
    assert summary["matches_failed"] == 2 and summary["matches_played"] == 1 and summary["matches_recorded"] == 2
    rows = {row["team"]: row for row in summary["standings"]}
    assert rows["scripted"]["wins"] == 1 and rows["random"]["losses"] == 1 and rows["random"]["forfeits"] == 1
    assert rows["random"]["failed"] == rows["scripted"]["failed"] == 2
    assert len(summary["failures"]) == 2
