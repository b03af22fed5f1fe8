"""Plans and schedules: complete, balanced, reproducible; clear errors for bad plans."""

from __future__ import annotations

import itertools
from collections import Counter
from pathlib import Path

import pytest

from arena.games.base import ConfigError
from arena.tournament import load_plan, plan_from_data, schedule, swiss_round
from arena.tournament.plan import swiss_pairs, swiss_table

ROOT = Path(__file__).resolve().parents[2]


def _plan(**changes):
    data = {"name": "t", "game": "soccer", "scenario": "4v4",
            "teams": ["random", "scripted", "aggressive", "defensive"],
            "games": 4, "seed": 5, "overrides": {"max_ticks": 30}}
    data.update(changes)
    return plan_from_data(data)


def _check_balanced(entries, pairs, games):
    """Every pair plays `games` matches, half on each side, each seed once from each side."""
    by_pair = Counter(frozenset(e.teams) for e in entries)
    assert set(by_pair) == {frozenset(p) for p in pairs}
    assert all(n == games for n in by_pair.values())
    sides = Counter(e.teams for e in entries)
    for a, b in pairs:
        assert sides[(a, b)] == sides[(b, a)] == games // 2
    seeds = Counter((frozenset(e.teams), e.seed) for e in entries)
    assert all(n == 2 for n in seeds.values())  # each seed: once per side
    for e in entries:
        twin = [o for o in entries if o.seed == e.seed and o is not e]
        assert len(twin) == 1 and twin[0].teams == e.teams[::-1]


def test_round_robin_is_complete_and_balanced():
    plan = _plan()
    entries = schedule(plan)
    assert len(entries) == plan.matches_planned == 6 * 4
    _check_balanced(entries, list(itertools.combinations(plan.names, 2)), 4)
    assert [e.index for e in entries] == list(range(len(entries)))
    assert len({e.id for e in entries}) == len(entries)
    # Every team plays as often on side 0 as on side 1.
    for name in plan.names:
        assert sum(e.teams[0] == name for e in entries) == sum(e.teams[1] == name for e in entries) == 6


def test_schedule_is_reproducible_and_seeded_by_the_tournament_seed():
    a, b = schedule(_plan()), schedule(_plan())
    assert a == b
    c = schedule(_plan(seed=6))
    assert [e.teams for e in c] == [e.teams for e in a]
    assert all(x.seed != y.seed for x, y in zip(a, c))
    # Seeds of one pairing depend on the pair, not on the other teams of the plan.
    fewer = schedule(_plan(teams=["random", "scripted"]))
    assert {e.seed for e in fewer} == {e.seed for e in a if set(e.teams) == {"random", "scripted"}}


def test_odd_games_are_rounded_up_to_even():
    plan = _plan(games=3)
    assert plan.games == 4 and plan.games_requested == 3
    assert _plan(games=1).games == 2
    assert _plan(games=2).games_requested is None


def test_gauntlet_plays_the_challenger_against_every_other_team():
    plan = _plan(format="gauntlet", challenger="aggressive", games=2)
    entries = schedule(plan)
    assert len(entries) == plan.matches_planned == 3 * 2
    assert all("aggressive" in e.teams for e in entries)
    _check_balanced(entries, [("aggressive", t) for t in ("random", "scripted", "defensive")], 2)
    default = schedule(_plan(format="gauntlet"))
    assert all("random" in e.teams for e in default)


def _records_for(entries, winner_of):
    return [{"id": e.id, "index": e.index, "round": e.round, "teams": list(e.teams), "seed": e.seed,
             "winner": winner_of(e), "failed": None} for e in entries]


@pytest.mark.parametrize("n", [4, 5, 6, 7])
def test_swiss_rounds_pair_every_team_once_without_rematches(n):
    names = [f"random(seed={k})" for k in range(n)]
    plan = _plan(format="swiss", teams=names, games=2, rounds=3)
    strength = {name: k for k, name in enumerate(names)}  # the later in the list, the stronger
    records = []
    met = set()
    byes = []
    for r in range(plan.swiss_rounds):
        entries = swiss_round(plan, records, r)
        assert len(entries) == plan.matches_per_round
        assert [e.index for e in entries] == list(range(r * plan.matches_per_round, (r + 1) * plan.matches_per_round))
        assert all(e.round == r for e in entries)
        pairs = {frozenset(e.teams) for e in entries}
        playing = [t for p in pairs for t in p]
        assert len(playing) == len(set(playing)) == n - n % 2
        assert not pairs & met, "a rematch although a new pairing existed"
        met |= pairs
        _check_balanced(entries, [tuple(p) for p in pairs], 2)
        byes += [t for t in names if t not in playing]
        assert swiss_round(plan, records, r) == entries  # a pure function of the earlier results
        records += _records_for(entries, lambda e: max(e.teams, key=strength.get))
    assert len(byes) == len(set(byes)) == (plan.swiss_rounds if n % 2 else 0)
    table = swiss_table(plan, records, plan.swiss_rounds)
    assert max(table.points, key=lambda t: (table.points[t], strength[t])) == names[-1]


def test_swiss_pairs_leaders_together_and_breaks_ties_deterministically():
    plan = _plan(format="swiss", teams=[f"random(seed={k})" for k in range(1, 5)], games=2, rounds=2)
    names = plan.names
    first = swiss_round(plan, [], 0)
    assert {frozenset(e.teams) for e in first} == {frozenset(names[0:2]), frozenset(names[2:4])}
    # names[0] and names[3] win: round 1 pairs the two winners and the two losers.
    records = _records_for(first, lambda e: names[0] if names[0] in e.teams else names[3])
    assert {frozenset(p) for p in swiss_pairs(plan, records, 1)} == {frozenset((names[0], names[3])),
                                                                      frozenset((names[1], names[2]))}


def test_swiss_default_rounds_and_planned_matches():
    plan = _plan(format="swiss", teams=[f"random(seed={k})" for k in range(5)])
    assert plan.swiss_rounds == 3  # ceil(log2(5))
    assert plan.matches_planned == 3 * 2 * 4


@pytest.mark.parametrize("changes, field", [
    ({"formt": "swiss"}, "formt"),
    ({"format": "league"}, "format"),
    ({"games": 0}, "games"),
    ({"games": "two"}, "games"),
    ({"teams": ["random"]}, "teams"),
    ({"teams": ["random", "random"]}, "teams[1]"),
    ({"teams": ["random", "nosuchteam"]}, "teams[1]"),
    ({"teams": ["random", "random(speed=3)"]}, "teams[1]"),
    ({"teams": ["random", {"name": "x"}]}, "teams[1].spec"),
    ({"teams": ["random", {"spec": "random", "colour": "red"}]}, "teams[1].colour"),
    ({"overrides": {"max_tickz": 3}}, "overrides.max_tickz"),
    ({"overrides": {"max_ticks": 0}}, "overrides.max_ticks"),
    ({"scenario": "9v9"}, "scenario"),
    ({"game": "chess"}, "game"),
    ({"budget": {"tick_ms": -1}}, "budget.tick_ms"),
    ({"format": "gauntlet", "challenger": "nobody"}, "challenger"),
    ({"challenger": "random"}, "challenger"),
    ({"rounds": 3}, "rounds"),
    ({"seed": -1}, "seed"),
])
def test_bad_plans_name_the_field(changes, field):
    with pytest.raises(ConfigError) as info:
        _plan(**changes)
    assert info.value.field == field, str(info.value)


def test_same_spec_twice_under_two_names():
    plan = _plan(teams=[{"name": "a", "spec": "random"}, {"name": "b", "spec": "random"}])
    assert plan.names == ["a", "b"] and plan.spec_of("b") == "random"


def test_plan_round_trips_through_plain_data():
    plan = _plan(format="swiss", rounds=2, budget={"tick_ms": 50.0},
                 teams=["random", {"name": "s", "spec": "scripted"}])
    again = plan_from_data(plan.to_data())
    assert again == plan and not plan.differences(again)
    assert _plan().differences(_plan(seed=99)) == ["seed"]


def test_the_example_file_loads_and_flags_override_it():
    path = ROOT / "examples" / "tournament.toml"
    plan = load_plan(path)
    assert plan.name and plan.game and len(plan.teams) >= 2
    changed = load_plan(path, games=6, overrides={"max_ticks": 20}, format="gauntlet")
    assert changed.games == 6 and changed.overrides["max_ticks"] == 20 and changed.format == "gauntlet"


def test_a_bad_toml_file_is_one_clear_error(tmp_path):
    from arena.games.base import ArenaError

    bad = tmp_path / "bad.toml"
    bad.write_text('game = "soccer"\nteams = ["random", "scripted"]\ngames = "x"\n')
    with pytest.raises(ConfigError, match="bad.toml: games"):
        load_plan(bad)
    broken = tmp_path / "broken.toml"
    broken.write_text("game = \n")
    with pytest.raises(ArenaError, match="not valid TOML"):
        load_plan(broken)
    with pytest.raises(ArenaError, match="no tournament file"):
        load_plan(tmp_path / "missing.toml")
