"""RTS learners that aim: hold and fire at one of the K nearest living enemies in range."""

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.distributed import make_learner
from ai.learners.linear import LinearLearner
from ai.learners.rts_domain import AIM_PAIR, AIM_UNARY, RtsDomain
from ai.learners.train import TrainSetup, train
from arena.games import get_game
from arena.games.rts.rules import TARGETED_HOLD
from arena.match import Match, MatchSetup, TimeBudget


def _state(units):
    rts = get_game("rts")
    counts = [sum(1 for u in units if u[0] == t) for t in (0, 1)]
    squads = [{"count": counts[0], "spawn": [0, 0, 20, 20]}, {"count": counts[1], "spawn": [100, 0, 20, 20]}]
    config = rts.make_config("10v10", {"squads": squads})
    data = {"tick": 0, "x": [u[1] for u in units], "y": [u[2] for u in units], "hp": [u[3] for u in units],
            "cooldown": [u[4] for u in units], "outcome": None}
    return rts, config, rts.state_from_data(config, data)


def test_aimed_holds_name_the_nearest_enemies_in_range_and_see_what_a_shot_does():
    # Marines 0 and 1 (ready) and 2 (cooling); enemies 3 (10 cells, 5 hp), 4 (12 cells), 5 (30 cells: out of range).
    rts, _, state = _state([(0, 100, 100, 40, 0), (0, 100, 102, 40, 0), (0, 100, 104, 40, 2),
                                 (1, 110, 100, 5, 0), (1, 112, 100, 40, 0), (1, 130, 100, 40, 0)])
    domain = RtsDomain(aim=3, damage={"marine": 6})
    decision = domain.decide(rts.observe(state, 0))
    assert decision.mask.shape == (3, 12) and decision.unary.shape[1] == 12
    assert decision.unary.shape[2] == len(RtsDomain.unary_names) + len(AIM_UNARY)
    assert decision.pair.shape[-1] == len(RtsDomain.pair_names) + len(AIM_PAIR)
    assert decision.mask[0, 9:].tolist() == [True, True, False]  # two enemies in range
    assert decision.mask[2, 9:].tolist() == [False, False, False]  # the weapon cools down
    assert decision.action_codes[0, 9:11].tolist() == [TARGETED_HOLD + 3, TARGETED_HOLD + 4]
    column = {name: len(RtsDomain.unary_names) + k for k, name in enumerate(AIM_UNARY)}
    assert decision.unary[0, 9, column["aim_one_shot"]] == 1.0 and decision.unary[0, 10, column["aim_one_shot"]] == 0.0
    assert decision.unary[0, 9, column["aim_focus"]] == 1.0  # both ready marines reach it; it is the weakest
    assert decision.unary[0, 9, column["aim_weak"]] == pytest.approx(35 / 40)
    assert decision.unary[0, 9, RtsDomain.unary_names.index("fire")] == 1.0
    # Two marines firing at enemy 3 (5 hp, one shot kills it) overkill; at 3 and 4 they do not.
    (edge,) = [e for e, (i, j) in enumerate(decision.edges.tolist()) if (i, j) == (0, 1)]
    same, over = len(RtsDomain.pair_names), len(RtsDomain.pair_names) + 1
    assert decision.pair[edge, 9, 9, same] == decision.pair[edge, 9, 9, over] == 1.0
    assert decision.pair[edge, 10, 10, over] == 0.0 and decision.pair[edge, 9, 10, same] == 0.0
    # Unaimed, the domain is the one the shipped teams were trained with.
    plain = RtsDomain().decide(rts.observe(state, 0))
    assert plain.mask.shape == (3, 9) and plain.action_codes is None


@pytest.mark.parametrize("kind", ["cgrl", "distcgrl", "distrel"])
def test_an_aiming_learner_fires_targeted_holds_in_a_match(kind):
    learner = make_learner(kind, LearnerConfig(aim_targets=2), seed=1)
    learner.training = True
    played = []
    original = learner.act

    def recording(observation):
        actions = original(observation)
        played.extend(np.asarray(actions).tolist())
        return actions

    learner.act = recording
    overrides = {"squads": [{"count": 10, "spawn": [100, 110, 10, 20]}, {"count": 10, "spawn": [114, 110, 10, 20]}],
                 "max_ticks": 40}
    setup = MatchSetup(game="rts", teams=(kind, "aggressive"), scenario="10v10", seed=2, overrides=overrides,
                       budget=TimeBudget(enforce=False))
    from ai.registry import make_team

    result = Match(setup, teams=[learner, make_team("aggressive", "rts")]).run()
    assert result["forfeit"] is None and result["stats"]["teams"][0]["faults"] == 0
    assert result["stats"]["game"]["invalid_actions"] == 0 and result["stats"]["game"]["shots"][0] > 0
    assert any(a >= TARGETED_HOLD for a in played), "the learner never aimed"


def test_an_aiming_team_trains_saves_and_loads(tmp_path):
    summary = train(TrainSetup("rts", "10v10", "cgrl", "aggressive", episodes=1, seed=1, out=tmp_path, eval_every=1,
                               eval_matches=1, max_ticks=60, learner_config=LearnerConfig(aim_targets=2)))
    team = LinearLearner.load(summary["team"])
    assert team.config.aim_targets == 2 and team.weights["unary"].shape == (len(RtsDomain.unary_names) + len(AIM_UNARY),)
    assert team.weights["top"].shape[0] == len(RtsDomain.constraint_names) + 2  # the state's row, + no_overkill


def test_aiming_is_for_the_rts():
    with pytest.raises(Exception, match="aim_targets is for games whose units aim, not soccer"):
        TrainSetup("soccer", "4v4", "cgrl", "random", episodes=1, seed=1, out="x",
                   learner_config=LearnerConfig(aim_targets=2))


def test_no_overkill_lets_only_the_shots_that_kill_fire_at_an_enemy():
    # Three ready marines reach enemy 3 (5 hp: one shot kills it) and enemy 4 (40 hp).
    rts, _, state = _state([(0, 100, 100, 40, 0), (0, 100, 102, 40, 0), (0, 100, 104, 40, 0),
                            (1, 110, 102, 5, 0), (1, 113, 102, 40, 0)])
    domain = RtsDomain(aim=2, damage={"marine": 6})
    assert domain.constraint_names[-1] == "no_overkill" and domain.constraint_kinds[-1] == "group"
    decision = domain.decide(rts.observe(state, 0))
    groups = [c for c in decision.constraints if domain.constraint_names[c.cc] == "no_overkill"]
    (group,) = [c for c in groups if c.kind == "group"]  # enemy 4 needs 7 shots: no constraint
    assert sorted(group.agents) == [0, 1, 2] and group.allowed.shape == (11, 11, 11)  # nearest to enemy 3 first
    fire_at_3 = [a for a in range(11) if a in (0, 9)]  # HOLD and the first aimed hold: enemy 3 is nearest
    assert all(decision.action_codes[i, 9] == TARGETED_HOLD + 3 for i in range(3))
    assert not group.allowed[9, 9, 5] and not group.allowed[0, 9, 5] and not group.allowed[9, 9, 9]
    assert group.allowed[9, 10, 10] and group.allowed[10, 10, 10] and group.allowed[0, 10, 5]
    assert int(group.allowed.sum()) == 11 ** 3 - sum(1 for a in range(11) for b in range(11) for c in range(11)
                                                     if sum(x in fire_at_3 for x in (a, b, c)) > 1)
    # The learner honours it: its greedy joint action never fires twice at enemy 3.
    learner = make_learner("cgrl", LearnerConfig(aim_targets=2), seed=1)
    from ai.team import MatchInfo

    config = state.config
    learner.reset(MatchInfo("rts", rts.rules_id, "10v10", config, 0, (0, 1, 2), rts.num_actions(config),
                            rts.action_names(config)), seed=1)
    for seed in range(5):
        learner._rng = np.random.default_rng(seed)
        played = learner.act(rts.observe(state, 0))
        assert sum(int(a) in (0, TARGETED_HOLD + 3) for a in played) <= 1
