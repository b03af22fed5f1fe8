"""The constraint library tests the thesis fairly: unary constraints narrow a unit's choice but
never decide it, and the allowed joint space is reported per setting and constraint set."""

import json

import numpy as np
import pytest

from ai.learners.joint_space import main, measure_joint_space, sample_observations
from ai.learners.linear import LinearLearner, make_domain, problem_from
from arena.games import get_game

SCENARIOS = [(game, scenario) for game in ("rts", "soccer") for scenario in get_game(game).scenarios()]


def _allowed_counts(domain, observation):
    """Per unit: legal actions, and actions left with every unary constraint on."""
    decision = domain.decide(observation)
    mask = decision.mask
    unary = [c for c in decision.constraints if c.kind == "unary"]
    n_actions = mask.shape[1]
    problem = problem_from(mask, np.zeros(mask.shape), np.zeros((0, 2), dtype=np.int64),
                           np.zeros((0, n_actions, n_actions)), unary, domain.min_choices)
    return mask.sum(axis=1), np.array([m.sum() for m in problem.masks]), decision, unary


@pytest.mark.parametrize("game, scenario", SCENARIOS)
def test_with_every_unary_constraint_on_a_unit_that_can_choose_keeps_a_choice(game, scenario):
    config = get_game(game).make_config(scenario)
    domain = make_domain(game, config)  # the default library: narrowing
    checked = constrained = alone_deciding = instances = 0
    for observation in sample_observations(game, scenario, states=60, seed=3):
        legal, allowed, decision, unary = _allowed_counts(domain, observation)
        choosing = legal >= 2
        assert (allowed[choosing] >= 2).all(), f"a unit with {legal[choosing].min()} legal actions kept one"
        checked += int(choosing.sum())
        constrained += int((allowed < legal).sum())
        for c in unary:
            row = decision.mask[c.agents[0]]
            if row.sum() >= 2:
                instances += 1
                alone_deciding += (row & c.allowed).sum() < 2
    assert checked > 100
    if game == "rts":
        assert constrained > 0.3 * checked, "the unary constraints should still narrow the choice"
        # The constraints themselves leave a choice, not only the rule that skips one that would not.
        assert alone_deciding < 0.05 * instances


def test_the_first_library_decides_most_rts_marines_actions_and_old_team_files_keep_it(tmp_path):
    config = get_game("rts").make_config("10v10")
    v1, single, choosing = make_domain("rts", config, "v1"), 0, 0
    for observation in sample_observations("rts", "10v10", states=40, seed=3):
        legal, allowed, _, _ = _allowed_counts(v1, observation)
        single += int(((legal >= 2) & (allowed == 1)).sum())
        choosing += int((legal >= 2).sum())
    assert single > 0.5 * choosing
    fresh = LinearLearner("cgrl")
    fresh.game, fresh.team_size, fresh.domain = "soccer", 4, make_domain("soccer", get_game("soccer").make_config("4v4"))
    fresh.weights = fresh._fresh_weights(4)
    fresh.save(tmp_path / "t.npz")
    assert LinearLearner.load(tmp_path / "t.npz").config.constraints == "narrowing"
    # A team file from before the libraries (its config has no `constraints`) loads with v1.
    arrays = dict(np.load(tmp_path / "t.npz"))
    meta = json.loads(str(arrays["meta"]))
    del meta["config"]["constraints"]
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(tmp_path / "old.npz", **arrays)
    assert LinearLearner.load(tmp_path / "old.npz").config.constraints == "v1"
    # In the narrowing library, soccer's no_bad_pass is a pair constraint, so `unary` does not get it.
    assert fresh.allowed_constraints() == [0, 1, 2, 3, 4, 5]  # narrowing adds marking and pass_and_run
    unary = LinearLearner("unary")
    unary.domain = fresh.domain
    assert unary.allowed_constraints() == [1]  # shoot_when_close only


def test_the_joint_space_report_covers_both_libraries_and_every_constraint_set(capsys):
    report = measure_joint_space("rts", "10v10", states=40, seed=2)
    rows = {(row["library"], row["constraints"]): row for row in report["rows"]}
    assert set(rows) == {(lib, cs) for lib in ("narrowing", "v1", "random") for cs in ("none", "unary", "pair", "all")}
    for library in ("narrowing", "v1"):
        assert rows[library, "none"]["log10_joint"] > rows[library, "unary"]["log10_joint"] >= rows[library, "all"]["log10_joint"]
        assert rows[library, "none"]["single_allowed"] == 0.0
    # v1's unary constraints are a script; narrowing's leave a joint space to learn in.
    assert rows["v1", "unary"]["log10_joint"] < 1.5 < rows["narrowing", "unary"]["log10_joint"]
    assert rows["narrowing", "unary"]["single_allowed"] == 0.0
    # The random control restricts about as much as the real constraints.
    for constraint_set in ("unary", "all"):
        assert abs(rows["random", constraint_set]["log10_joint"] - rows["narrowing", constraint_set]["log10_joint"]) < 0.6
    aimed = {(r["library"], r["constraints"]): r for r in measure_joint_space("rts", "10v10", states=40, seed=2, aim=3)["rows"]}
    assert aimed["narrowing", "none"]["log10_joint"] > rows["narrowing", "none"]["log10_joint"]
    assert main(["--game", "soccer", "--scenario", "4v4", "--states", "10", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["states"] == 10
    assert main(["--game", "soccer", "--scenario", "4v4", "--states", "0"]) == 2
    assert "states must be >= 1" in capsys.readouterr().err


def test_the_random_control_restricts_each_constraint_as_much_with_other_actions():
    from ai.learners.domain import RandomConstraints

    config = get_game("rts").make_config("10v10")
    real, control = make_domain("rts", config), make_domain("rts", config, "random")
    assert isinstance(control, RandomConstraints) and control.constraint_names == real.constraint_names
    same = differ = 0
    for observation in sample_observations("rts", "10v10", states=30, seed=4):
        ours, drawn = real.decide(observation), control.decide(observation)
        assert [(c.cc, c.kind, c.agents) for c in ours.constraints] == [(c.cc, c.kind, c.agents) for c in drawn.constraints]
        for a, b in zip(ours.constraints, drawn.constraints):
            legal = ours.mask[a.agents[0]]
            for agent in a.agents[1:]:
                legal = np.multiply.outer(legal, ours.mask[agent])
            assert (a.allowed & legal).sum() == (b.allowed & legal).sum() == b.allowed.sum()
            same += bool(((a.allowed & legal) == b.allowed).all())
            differ += 1
        # A function of the state: the same observation draws the same constraints.
        again = control.decide(observation)
        assert all((x.allowed == y.allowed).all() for x, y in zip(drawn.constraints, again.constraints))
    assert differ > 50 and same < 0.5 * differ
