"""The dead marines' term of the RTS value (`dead_feature`): a dead marine keeps a learned share of
Q, so a death no longer takes the marine's share out of the team's value (docs/results.md, "Why
RTS learning fell")."""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.distributed import DistributedLearner
from ai.learners.experiment import SETTINGS
from ai.learners.linear import LinearLearner, make_domain
from ai.learners.td_errors import main as td_errors_main
from arena.games import get_game
from arena.games.base import ConfigError
from arena.match.actions import read_only_observation


def _observation_with_dead(dead: list[int], side: int = 0) -> dict[str, Any]:
    """Side `side`'s observation of a 10 v 10 start in which the given units of team 0 are dead."""
    game = get_game("rts")
    state = game.initial_state(game.make_config("10v10"), 3)
    hp = state.hp.copy()
    hp[dead] = 0
    return read_only_observation(game.observe(replace(state, hp=hp), side))


@pytest.mark.parametrize("aim, tactics", [(0, False), (3, True)])  # the tactic features come before `dead`
def test_a_dead_marine_has_the_dead_feature_alone_and_the_living_keep_theirs(aim, tactics):
    config = get_game("rts").make_config("10v10")
    observation = _observation_with_dead([1, 4])
    plain = make_domain("rts", config, aim=aim, tactics=tactics).decide(observation)
    with_dead = make_domain("rts", config, aim=aim, tactics=tactics, dead=True).decide(observation)
    assert with_dead.unary.shape == plain.unary.shape[:2] + (plain.unary.shape[2] + 1,)
    assert np.array_equal(with_dead.unary[..., :-1], plain.unary), "the other features must not change"
    dead = ~with_dead.alive
    assert dead.sum() == 2
    assert (with_dead.unary[dead][..., -1] == 1).all() and (with_dead.unary[~dead][..., -1] == 0).all()
    # Constant over a dead marine's actions: the term is in Q's value, never in a choice.
    assert np.array_equal(with_dead.mask, plain.mask)


def test_the_dead_term_keeps_a_dead_marines_share_of_q():
    observation = _observation_with_dead([2])
    learner = LinearLearner("cg", LearnerConfig(dead_feature=True))
    game = get_game("rts")
    from ai.team import MatchInfo

    config = game.make_config("10v10")
    units = tuple(game.team_units(config, 0).tolist())
    learner.reset(MatchInfo(game="rts", rules=game.rules_id, scenario="10v10", config=config, team=0, units=units,
                            num_actions=game.num_actions(config), action_names=game.action_names(config),
                            opponent="aggressive"), 0)
    assert learner.weights is not None
    names = learner.domain.unary_names
    assert names[-1] == "dead"
    learner.weights["unary"][names.index("dead")] = -1.5
    decision = learner.domain.decide(observation)
    joint = np.zeros(len(decision.units), dtype=np.int64)
    assert learner._q(decision, joint) == pytest.approx(-1.5), "one dead marine, every other weight zero"


def test_soccer_refuses_the_dead_feature_in_one_line():
    with pytest.raises(ValueError, match="dead_feature is for games whose units die, not soccer") as error:
        make_domain("soccer", get_game("soccer").make_config("4v4"), dead=True)
    assert "\n" not in str(error.value)


def test_arena_train_learns_a_dead_weight_on_lanes_and_the_team_plays(tmp_path, capsys):
    from arena.cli import main

    out = tmp_path / "run"
    args = ["train", "--game", "rts", "--scenario", "10v10", "--learner", "cgrl", "--opponent", "aggressive",
            "--episodes", "4", "--envs", "2", "--eval-matches", "2", "--select-matches", "0", "--max-ticks", "150",
            "--out", str(out),
            "--set", "dead_feature=true"]
    assert main(args) == 0
    team = LinearLearner.load(out / "team.npz")
    assert team.config.dead_feature and team.meta["features"]["unary"][-1] == "dead"
    assert team.weights["unary"][-1] != 0, "marines died in four 10 v 10 fights: the dead weight must have learned"
    capsys.readouterr()
    assert main(["tournament", "--game", "rts", "--scenario", "10v10", "--teams", f"cgrl(path={out / 'team.npz'})",
                 "aggressive", "--games", "2", "--seed", "1", "--max-ticks", "60", "--out", str(tmp_path / "tournament")]) == 0
    capsys.readouterr()
    assert td_errors_main([str(out / "team.npz"), "--game", "rts", "--scenario", "10v10", "--opponent", "aggressive",
                           "--matches", "1"]) == 0
    table = capsys.readouterr().out
    assert all(group in table for group in ("| own unit died |", "| other steps |", "| last step |"))
    assert td_errors_main([str(out / "team.npz"), "--game", "rts", "--scenario", "10v10", "--opponent", "aggressive",
                           "--matches", "0"]) == 2
    assert capsys.readouterr().err.strip() == "error: matches must be >= 1, got 0"


def test_td_errors_refuses_a_distributed_team_in_one_line(tmp_path, capsys):
    from arena.cli import main

    assert main(["train", "--game", "rts", "--scenario", "10v10", "--learner", "distcgrl", "--opponent", "aggressive",
                 "--episodes", "1", "--max-ticks", "10", "--eval-every", "0", "--out", str(tmp_path / "run")]) == 0
    team = tmp_path / "run" / "team.npz"
    capsys.readouterr()
    assert td_errors_main([str(team), "--game", "rts", "--scenario", "10v10", "--opponent", "aggressive"]) == 2
    error = capsys.readouterr().err.strip()
    assert error.startswith("error: ") and "is a distcgrl team" in error and "\n" not in error


def test_the_distributed_learners_refuse_the_dead_feature_in_one_line():
    with pytest.raises(ConfigError, match="dead_feature: is for the centralized learners") as error:
        DistributedLearner("distrel", LearnerConfig(dead_feature=True))
    assert "\n" not in str(error.value)


def test_the_rts_experiments_give_the_dead_feature_to_their_centralized_learners_only():
    for name, setting in SETTINGS.items():
        assert "dead_feature" not in dict(setting.learner_settings), name  # the distributed learners refuse it
        assert dict(setting.centralized_settings).get("dead_feature", False) == (setting.game == "rts"), name
