"""Soccer's tactic features (`tactics=true`) and the imitation of soccer `scripted`."""

from __future__ import annotations

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.imitation import Recorder, imitate
from ai.learners.linear import LinearLearner
from ai.learners.soccer_domain import PASS, TACTIC_UNARY, SoccerDomain
from ai.learners.train import TrainSetup
from ai.registry import make_team
from ai.soccer.scripted import ScriptedTeam
from ai.soccer.tactics import Pitch
from ai.team import Team
from arena.games.base import ArenaError
from arena.games.soccer.rules import bresenham
from arena.match import Match, MatchSetup, TimeBudget

TACTICS = LearnerConfig(tactics=True)


def _play(teams: list, names: tuple[str, str], seed: int, max_ticks: int = 120) -> dict:
    setup = MatchSetup(game="soccer", teams=names, scenario="4v4", seed=seed, overrides={"max_ticks": max_ticks},
                       budget=TimeBudget(enforce=False))
    return Match(setup, teams=teams).run()


@pytest.mark.parametrize("seed, names, score", [
    (3, ("scripted", "aggressive"), [14, 1]),
    (4, ("defensive", "scripted"), [2, 9]),
])
def test_scripted_plays_as_before_its_plan_was_shared(seed, names, score):
    # The scores of these 200-tick matches before `plan` and `options` were split out of `act`.
    result = _play([make_team(name, "soccer") for name in names], names, seed, max_ticks=200)
    assert result["score"] == score


class _Checking(ScriptedTeam):
    """`scripted`, comparing its actions with the tactic features of the learner's domain every tick."""

    def reset(self, info, seed):
        super().reset(info, seed)
        self.domain = SoccerDomain(shoot_range=self.shoot_range, tactics=True, tackle_p=self.tackle_p)
        self.column = {name: self.domain.unary_names.index(name) for name in TACTIC_UNARY}
        self.ticks = self.carrier_ticks = self.best_weighed = 0

    def act(self, observation):
        actions = np.asarray(super().act(observation))
        decision = self.domain.decide(observation)
        plan = decision.unary[:, :, self.column["plan_step"]]
        assert (plan.sum(axis=1) == 1).all()
        assert (plan.argmax(axis=1) == actions).all()
        self.ticks += 1
        pitch = Pitch(observation, self.shoot_range)
        if pitch.carrier >= 0:
            values = decision.unary[pitch.carrier, :, self.column["pass_value"]]
            assert values.max() == 0.0 and values.min() >= -1.0
            self.carrier_ticks += 1
            self.best_weighed += int(values[actions[pitch.carrier]] == 0.0)
            scores = decision.unary[pitch.carrier, PASS:, self.column["receiver_scores"]]
            assert ((scores >= 0) & (scores <= 1)).all()
        else:
            assert not decision.unary[:, :, self.column["pass_value"]].any()
        return actions.tolist()


@pytest.mark.parametrize("side", [0, 1])
def test_the_plan_feature_marks_what_scripted_does_from_either_side(side):
    checking = _Checking()
    teams = [checking, make_team("aggressive", "soccer")]
    names = ("scripted", "aggressive")
    if side:
        teams.reverse()
        names = names[::-1]
    _play(teams, names, seed=7)
    assert checking.ticks == 120 and checking.carrier_ticks > 20
    # The carrier plays the option it values best (the weighed options' maximum).
    assert checking.best_weighed == checking.carrier_ticks


def test_the_lane_features_read_the_pitch():
    domain = SoccerDomain(tactics=True)
    # 4 v 4 on 12 x 8 (mouth rows 3-4), team 0 attacks east; unit 0 carries at (4, 4), an
    # opponent stands on (6, 4).
    obs = {"team": 0, "units": [0, 1, 2, 3], "width": 12, "height": 8, "goal_rows": [3, 4], "tick": 0,
           "score": [0, 0], "ball_holder": 0, "unit_team": [0, 0, 0, 0, 1, 1, 1, 1], "done": False,
           "x": [4, 8, 4, 11, 6, 0, 0, 0], "y": [4, 4, 1, 3, 4, 0, 7, 6], "mask": np.ones((4, 9), dtype=bool)}
    column = {name: domain.unary_names.index(name) for name in TACTIC_UNARY}
    attacking = domain.decide(obs).unary
    assert attacking[1, 0, column["open_lane"]] == 0.0  # (8, 4): behind the opponent on (6, 4)
    assert attacking[1, 1, column["open_lane"]] == 1.0  # (8, 3): a clear lane from (4, 4)
    scores = attacking[0, PASS:, column["receiver_scores"]]
    assert scores.tolist() == [0.25, 0.0, 1.0]  # 4 columns out in the mouth; off the mouth; on its last column
    assert not attacking[:, :, column["marks_lane"]].any()
    defending = domain.decide(dict(obs, ball_holder=4)).unary
    lanes = {cell for foe in (5, 6, 7) for cell in bresenham(6, 4, obs["x"][foe], obs["y"][foe])[1:-1]}
    for k in range(4):
        for a, (dx, dy) in enumerate(((0, 0), (0, -1), (1, 0), (0, 1), (-1, 0))):
            on_lane = (obs["x"][k] + dx, obs["y"][k] + dy) in lanes
            assert defending[k, a, column["marks_lane"]] == float(on_lane)
    assert defending[:, :, column["marks_lane"]].any()
    assert not defending[:, :, column["open_lane"]].any() and not defending[:, :, column["pass_value"]].any()


@pytest.mark.parametrize("keep", [0.95, 1.0])
def test_imitation_of_soccer_scripted_agrees_on_held_out_choices(keep):
    learner = LinearLearner("cgrl", LearnerConfig(tactics=True, imitation_keep=keep))
    recorder = Recorder(ScriptedTeam(), learner)
    for k in range(5):
        teams = [recorder, make_team("aggressive", "soccer")]
        names = ("scripted", "aggressive")
        if k % 2:
            teams.reverse()
            names = names[::-1]
        _play(teams, names, seed=40 + k, max_ticks=100)
    figures = imitate(learner, recorder, epochs=5, seed=1)
    assert figures["held_out_samples"] > 100 and figures["dropped"] == 0
    assert figures["agreement_untrained"] < 0.5
    assert figures["agreement_held_out"] >= 0.98
    if keep < 1.0:
        assert "pass_and_run" in figures["switches_on"]  # it forbids a receiver that stays: 1-5% of passes
        return
    # Every constraint that ever forbade scripted's choice starts off: the greedy start plays as scripted.
    assert "pass_and_run" in figures["switches_off"]
    shadow = _Shadowed(learner)
    _play([shadow, make_team("aggressive", "soccer")], ("cgrl", "aggressive"), seed=9, max_ticks=200)
    assert shadow.choices == 800 and shadow.differ <= 8


class _Shadowed(Team):
    """Plays a learner and counts its unit choices that differ from `scripted`'s in the same observation."""

    def __init__(self, learner: LinearLearner) -> None:
        self.learner = learner
        self.teacher = ScriptedTeam()
        self.choices = self.differ = 0

    def reset(self, info, seed):
        super().reset(info, seed)
        self.learner.reset(info, seed)
        self.teacher.reset(info, seed)

    def act(self, observation):
        actions = np.asarray(self.learner.act(observation))
        self.choices += len(actions)
        self.differ += int((actions != np.asarray(self.teacher.act(observation))).sum())
        return actions

    def reward(self, team_reward, unit_rewards, done):
        self.learner.reward(team_reward, unit_rewards, done)

    def end(self, result):
        self.learner.end(result)


def test_soccer_tactics_need_no_aiming_but_the_rts_ones_do(tmp_path):
    common = dict(learner="cgrl", opponent="aggressive", episodes=2, seed=1, out=tmp_path / "run", eval_matches=2,
                  select_matches=0)
    TrainSetup(game="soccer", scenario="4v4", learner_config=TACTICS, **common)
    with pytest.raises(ArenaError, match="aim_targets") as caught:
        TrainSetup(game="rts", scenario="10v10", learner_config=TACTICS, **common)
    assert "\n" not in str(caught.value)
    with pytest.raises(ArenaError, match="no tactic features"):
        TrainSetup(game="soccer", scenario="4v4", learner_config=TACTICS, envs=4, **common)
    assert SoccerDomain(tactics=True).unary_names[-len(TACTIC_UNARY):] == TACTIC_UNARY
    assert len(SoccerDomain().unary_names) == len(SoccerDomain.unary_names)
