"""The top level choosing constraints per agent from local features (`top_scope = "agent"`)."""

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.linear import LinearLearner
from ai.learners.rts_domain import RtsDomain
from ai.learners.train import TrainSetup, train
from ai.team import MatchInfo
from arena.games import get_game
from arena.matches import play_match


def _learner_in(state, rts, config):
    learner = LinearLearner("cgrl", config)
    units = tuple(int(u) for u in rts.team_units(state.config, 0))
    learner.reset(MatchInfo("rts", rts.rules_id, "10v10", state.config, 0, units, rts.num_actions(state.config),
                            rts.action_names(state.config)), seed=1)
    return learner


def _state(units):
    rts = get_game("rts")
    counts = [sum(1 for u in units if u[0] == t) for t in (0, 1)]
    squads = [{"count": counts[0], "spawn": [0, 0, 20, 20]}, {"count": counts[1], "spawn": [100, 0, 20, 20]}]
    config = rts.make_config("10v10", {"squads": squads})
    data = {"tick": 0, "x": [u[1] for u in units], "y": [u[2] for u in units], "hp": [u[3] for u in units],
            "cooldown": [0] * len(units), "outcome": None}
    return rts, rts.state_from_data(config, data)


@pytest.mark.parametrize("wounded_hp, aligned", [(40, True), (10, False)])
def test_the_thesis_example_a_wounded_marine_is_not_kept_aligned(wounded_hp, aligned):
    # Two marines side by side, an enemy due north just out of range: the alignment CC grounds on them.
    rts, state = _state([(0, 100, 120, 40), (0, 102, 120, wounded_hp), (1, 101, 100, 40)])
    learner = _learner_in(state, rts, LearnerConfig(top_scope="agent"))
    names = RtsDomain.local_top_names
    align = RtsDomain.constraint_names.index("align")
    learner.weights["top_local"][align, names.index("wounded")] = -5.0  # learned: do not align the wounded
    decision = learner.domain.decide(rts.observe(state, 0))
    assert decision.local_top[1, names.index("wounded")] == float(wounded_hp < 16)
    switches, centred = learner._choose_switches(decision)
    assert switches.shape == (2, len(RtsDomain.constraint_names)) and switches[0, align]
    assert switches[1, align] == aligned
    _, applied = learner._choose_joint(decision, switches, epsilon=0.0)
    assert any(c.cc == align for c in applied) == aligned
    assert learner._top_value(decision, centred) == pytest.approx(0.0)  # untrained team value


def test_a_per_agent_top_level_trains_saves_loads_and_plays(tmp_path):
    config = LearnerConfig(top_scope="agent", alpha_top=0.2)
    summary = train(TrainSetup("soccer", "4v4", "cgrl", "aggressive", episodes=3, seed=2, out=tmp_path, eval_every=3,
                               eval_matches=1, max_ticks=60, learner_config=config))
    team = LinearLearner.load(summary["team"])
    assert team.config.top_scope == "agent" and team.weights["top"].shape[0] == 1
    prior = np.zeros_like(team.weights["top_local"])
    prior[:, 0] = config.switch_prior
    assert not np.allclose(team.weights["top_local"], prior), "the per-agent top level learned nothing"
    assert team.weight_count() == summary["weights"]
    result = play_match("soccer", [f"cgrl(path={summary['team']})", "random"], overrides={"max_ticks": 30})
    assert result["ticks"] == 30 and result["forfeit"] is None
    with pytest.raises(Exception, match="top_scope=agent is for the centralized two-level learners"):
        TrainSetup("soccer", "4v4", "distcgrl", "random", episodes=1, seed=1, out=tmp_path, learner_config=config)
