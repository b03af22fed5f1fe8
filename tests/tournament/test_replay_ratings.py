"""A human's recorded games rate that human, by name, against the agents it played."""

from arena.cli import main
from arena.match import MatchSetup
from arena.matches import new_match
from arena.tournament.replay_ratings import player_name, rate_replays
from replays import ReplayWriter


def test_human_specs_are_rated_by_the_humans_name():
    assert player_name("human(name=alice, assist=scripted)") == "alice"
    assert player_name("scripted") == "scripted"


def test_replays_of_human_games_rate_the_human(tmp_path, capsys):
    for seed in range(3):
        setup = MatchSetup(game="soccer", teams=("human(name=alice, assist=scripted)", "random"), seed=seed,
                           overrides={"max_ticks": 40})
        new_match(setup, [ReplayWriter(tmp_path)]).run()
    setup = MatchSetup(game="soccer", teams=("aggressive", "random"), seed=9, overrides={"max_ticks": 40})
    new_match(setup, [ReplayWriter(tmp_path)]).run()
    summary = rate_replays(tmp_path, game="soccer")
    assert summary["matches_played"] == 4
    rows = {row["team"]: row for row in summary["standings"]}
    assert set(rows) == {"alice", "random", "aggressive"}
    assert rows["alice"]["wins"] + rows["alice"]["draws"] + rows["alice"]["losses"] == 3
    assert main(["ratings", str(tmp_path)]) == 0
    assert "alice" in capsys.readouterr().out
