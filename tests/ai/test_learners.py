"""The learning domains, the linear learners, training, checkpoints and team files."""

import json

import numpy as np
import pytest

from ai.learners.config import LearnerConfig
from ai.learners.linear import LinearLearner, problem_from
from ai.learners.rts_domain import RtsDomain
from ai.learners.selection import count_feasible, is_feasible
from ai.learners.soccer_domain import SoccerDomain
from ai.learners.train import TrainSetup, train
from ai.registry import make_team
from ai.team import MatchInfo
from arena.games import TickRng, get_game
from arena.match import Match, MatchSetup, TimeBudget
from arena.matches import play_match


def rts_state(units, max_ticks=500):
    rts = get_game("rts")
    counts = [sum(1 for u in units if u[0] == t) for t in (0, 1)]
    squads = [{"count": counts[0], "spawn": [0, 0, 20, 20]}, {"count": counts[1], "spawn": [100, 0, 20, 20]}]
    config = rts.make_config("10v10", {"squads": squads, "max_ticks": max_ticks})
    data = {"tick": 0, "x": [u[1] for u in units], "y": [u[2] for u in units], "hp": [u[3] for u in units],
            "cooldown": [0] * len(units), "outcome": None}
    return rts, rts.state_from_data(config, data)


def test_the_thesis_alignment_constraint_allows_15_of_81_joint_actions():
    # Two marines side by side, one enemy due north just out of range (16 < d <= 26).
    rts, state = rts_state([(0, 100, 120, 40), (0, 102, 120, 40), (1, 101, 100, 40)])
    decision = RtsDomain().decide(rts.observe(state, 0))
    align = [c for c in decision.constraints if RtsDomain.constraint_names[c.cc] == "align"]
    assert len(align) == 1
    allowed = align[0].allowed
    assert allowed.sum() == 15
    NW, W, SW, NE, E, SE = 8, 7, 6, 2, 3, 4
    expected = {(a, b) for a in (NW, W, SW, 0) for b in (NE, E, SE, 0)} - {(0, 0)}
    assert {tuple(p) for p in np.argwhere(allowed)} == expected


def test_rts_features_see_fire_and_kiting():
    rts, state = rts_state([(0, 100, 100, 40), (1, 110, 100, 40)])
    decision = RtsDomain().decide(rts.observe(state, 0))
    names = RtsDomain.unary_names
    assert decision.unary[0, 0, names.index("fire")] == 1.0
    assert [RtsDomain.constraint_names[c.cc] for c in decision.constraints] == ["fire_when_ready"]


def test_soccer_no_bad_pass_forbids_a_blocked_lane():
    soccer = get_game("soccer")
    config = soccer.make_config("4v4")
    # Team 0 carrier 0 at (2, 4); teammate 1 at (6, 4) behind opponent 4 at (4, 4); teammate 2 at
    # (2, 1) with opponent 5 east of it at (3, 1); teammate 3 free.
    data = {"tick": 0, "x": [2, 6, 2, 1, 4, 3, 10, 11], "y": [4, 4, 1, 6, 4, 1, 6, 3], "ball_holder": 0,
            "score": [0, 0], "outcome": None}
    state = soccer.state_from_data(config, {**soccer.state_to_data(soccer.initial_state(config, 0)), **data})
    obs = soccer.observe(state, 0)
    old = SoccerDomain(config.shoot_range, constraints="v1").decide(obs)
    bad = [c for c in old.constraints if SoccerDomain.constraint_names[c.cc] == "no_bad_pass"]
    assert len(bad) == 1 and bad[0].kind == "unary" and bad[0].agents == (0,)
    assert not bad[0].allowed[6] and bad[0].allowed[7] and bad[0].allowed[8]  # PASS_1 (to unit 1) is blocked
    # The narrowing library: one pair constraint per receiver it concerns, over passer and receiver.
    domain = SoccerDomain(config.shoot_range)
    assert domain.constraint_kinds[0] == "pair"
    bad = {c.agents: c.allowed for c in domain.decide(obs).constraints if c.cc == 0}
    assert set(bad) == {(0, 1), (0, 2)}
    assert not bad[0, 1][6].any() and bad[0, 1][7:].all()  # the blocked lane, whatever the receiver does
    E = 2
    assert not bad[0, 2][7, E] and bad[0, 2][7].sum() == 8  # PASS_2 while unit 2 steps into opponent 5
    assert bad[0, 2][6].all() and bad[0, 2][8].all()
    # pass_and_run: a pass to a free teammate (unit 3, PASS_3) goes with it running N, E or S.
    runs = {c.agents: c.allowed for c in domain.decide(obs).constraints
            if domain.constraint_names[c.cc] == "pass_and_run"}
    assert set(runs) == {(0, 2), (0, 3)}  # the free lanes
    assert np.flatnonzero(runs[0, 3][8]).tolist() == [1, 2, 3] and runs[0, 3][7].all() and runs[0, 3][:6].all()


@pytest.mark.parametrize("game, scenario", [("rts", "10v10"), ("soccer", "4v4"), ("soccer", "8v8")])
def test_active_constraints_always_hold_in_the_chosen_joint_action(game, scenario):
    g = get_game(game)
    config = g.make_config(scenario, {"squads": [{"count": 10, "spawn": [100, 110, 10, 20]},
                                                 {"count": 10, "spawn": [114, 110, 10, 20]}]} if game == "rts" else {})
    learner = LinearLearner("cgrl", seed=3)
    info = MatchInfo(game, g.rules_id, scenario, config, 0, tuple(g.team_units(config, 0).tolist()),
                     g.num_actions(config), g.action_names(config))
    learner.reset(info, seed=3)
    state, rng, policy = g.initial_state(config, 3), TickRng(3), np.random.default_rng(0)
    checked = 0
    for _ in range(60):
        if g.is_terminal(state):
            break
        obs = g.observe(state, 0)
        decision = learner.domain.decide(obs)
        switches = {c.cc: True for c in decision.constraints}
        joint, applied = learner._choose_joint(decision, switches, epsilon=0.0)
        zeros_pair = np.zeros((len(decision.edges),) + decision.mask.shape[1:] * 2)
        least = learner.domain.min_choices
        problem = problem_from(decision.mask, np.zeros(decision.mask.shape), decision.edges, zeros_pair, applied, least)
        assert is_feasible(problem, joint)
        everything = problem_from(decision.mask, np.zeros(decision.mask.shape), decision.edges, zeros_pair,
                                  decision.constraints, least)
        if count_feasible(everything):
            assert len(applied) == len(decision.constraints), "a feasible set of constraints was not all applied"
        checked += bool(applied)
        mask = g.legal_actions(state)
        other = (mask.cumsum(1) <= (policy.random(len(mask)) * mask.sum(1)).astype(int)[:, None]).sum(1)
        other[g.team_units(config, 0)] = joint
        state, _ = g.step(state, other, rng.for_tick(state.tick))
    assert checked > 5


@pytest.mark.parametrize("kind", ["cgrl", "cg", "unary", "independent"])
def test_training_learns_saves_and_loads(tmp_path, kind):
    summary = train(TrainSetup("soccer", "4v4", kind, "aggressive", episodes=2, seed=1, out=tmp_path,
                               eval_every=1, eval_matches=1, max_ticks=60))
    assert [row["episode"] for row in summary["curve"]] == [0, 1, 2]
    team = LinearLearner.load(summary["team"])
    assert team.kind == kind and team.weight_count() == summary["weights"] > 0
    assert any(np.abs(w).sum() > 0 for w in team.weights.values()), "training changed no weight"
    result = play_match("soccer", [f"{kind}(path={summary['team']})", "random"], overrides={"max_ticks": 30})
    assert result["ticks"] == 30 and result["forfeit"] is None
    with open(tmp_path / "curve.csv") as handle:
        assert handle.readline().startswith("episode,win_rate")


def test_a_resumed_run_ends_where_an_uninterrupted_run_ends(tmp_path):
    def setup(out, episodes):
        return TrainSetup("rts", "10v10", "cgrl", "aggressive", episodes=episodes, seed=4, out=out,
                          eval_every=2, eval_matches=1, max_ticks=80)

    train(setup(tmp_path / "whole", 4))
    train(setup(tmp_path / "split", 2))
    train(setup(tmp_path / "split", 4), resume=True)
    whole, split = LinearLearner.load(tmp_path / "whole" / "team.npz"), LinearLearner.load(tmp_path / "split" / "team.npz")
    for key in whole.weights:
        np.testing.assert_array_equal(whole.weights[key], split.weights[key])
    curve = lambda p: [{k: v for k, v in row.items() if k not in ("seconds_per_episode", "ticks_per_second")}
                       for row in json.loads((p / "run.json").read_text())["curve"]]
    assert curve(tmp_path / "whole") == curve(tmp_path / "split")


def test_learner_specs_and_errors(tmp_path):
    assert make_team("cgrl", "rts").kind == "cgrl"
    with pytest.raises(Exception, match="no shipped cgrl team 'nonesuch'"):
        make_team("cgrl:nonesuch", "rts")
    (tmp_path / "junk.npz").write_bytes(b"not a team")
    with pytest.raises(Exception, match="cannot read team file"):
        make_team(f"cgrl(path={tmp_path / 'junk.npz'})", "rts")


@pytest.mark.parametrize("game, scenario, spec, matches, least", [("soccer", "4v4", "cgrl:soccer_4v4", 6, 4),
                                                                  ("rts", "10v10", "cgrl:rts_10v10", 12, 8)])
def test_the_shipped_teams_load_by_name_and_beat_aggressive(game, scenario, spec, matches, least):
    """Sides alternate; the 100-match figures are in ai/learners/trained/README.md."""
    from ai.learners.teams import shipped_specs
    from arena.match import TimeBudget

    assert spec in shipped_specs(game)
    wins = 0
    for seed in range(matches):
        side = seed % 2
        teams = [spec, "aggressive"] if side == 0 else ["aggressive", spec]
        result = play_match(game, teams, scenario=scenario, seed=10_000 + seed, budget=TimeBudget(enforce=False))
        wins += result["winner"] == side
    assert wins >= least, f"the shipped team won {wins} of {matches} against aggressive"


def test_the_shipped_soccer_team_beats_scripted():
    """24 matches, sides alternating, wins 1 and draws 1/2: the shipped team takes 17 points; its
    start, the imitation of `scripted` (level with it), takes 10.5 on the same matches."""
    from arena.match import TimeBudget

    points = 0.0
    for seed in range(24):
        side = seed % 2
        teams = ["cgrl:soccer_4v4", "scripted"] if side == 0 else ["scripted", "cgrl:soccer_4v4"]
        result = play_match("soccer", teams, scenario="4v4", seed=10_000 + seed, budget=TimeBudget(enforce=False))
        points += 0.5 if result["winner"] is None else float(result["winner"] == side)
    assert points >= 15, f"the shipped team took {points} of 24 points against scripted"


def test_keep_spacing_forbids_stepping_next_to_a_teammate_and_stand_ground_holds():
    # Two marines 3 cells apart, both near an enemy to the east (out of range, within contact).
    rts, state = rts_state([(0, 100, 120, 40), (0, 100, 123, 40), (1, 122, 121, 40)])
    decision = RtsDomain().decide(rts.observe(state, 0))
    names = RtsDomain.constraint_names
    spacing = [c for c in decision.constraints if names[c.cc] == "keep_spacing"]
    assert len(spacing) == 1
    allowed = spacing[0].allowed
    S, N = 5, 1  # marine 0 stepping south and marine 1 north would leave them adjacent
    assert not allowed[S, N] and allowed[0, 0] and allowed[N, S]
    # In range with the weapon cooling, not close enough to kite: v1 holds the firing position; the
    # narrowing library also allows the steps that keep the enemy (due east, 14 cells) in range
    # without closing on it: N, S, and the three westward steps.
    data = {**rts.state_to_data(state), "x": [100, 100, 114], "y": [120, 140, 120], "cooldown": [2, 0, 0]}
    observation = rts.observe(rts.state_from_data(state.config, data), 0)
    for library, expected in (("v1", [0]), ("narrowing", [0, 1, 5, 6, 7, 8])):
        stand = [c for c in RtsDomain(library).decide(observation).constraints if names[c.cc] == "stand_ground"]
        assert len(stand) == 1 and stand[0].agents == (0,) and np.flatnonzero(stand[0].allowed).tolist() == expected


def test_the_top_level_keeps_a_losing_teams_value_out_of_its_switches():
    """A switch that the policy never flips carries no value of its own (its centred indicator is
    0): the state's value, here a losing one, goes to the bias row, not to the constraints."""
    learner = LinearLearner("cgrl", LearnerConfig(epsilon_top=0.0, alpha_top=0.1), seed=1)
    learner.training = True
    learner.reset(MatchInfo("rts", "", "10v10", get_game("rts").make_config("10v10"), 0, tuple(range(10)), 9, ()), 0)
    switches_before = learner.weights["top"][1:].copy()
    setup = MatchSetup(game="rts", teams=("cgrl", "aggressive"), scenario="10v10", seed=4,
                       overrides={"max_ticks": 200}, budget=TimeBudget(enforce=False))
    Match(setup, teams=[learner, make_team("aggressive", "rts")]).run()
    top = learner.weights["top"]
    assert np.abs(top[0]).sum() > 0
    assert np.array_equal(top[1:], switches_before)
    assert (switches_before[:, 0] == LearnerConfig().switch_prior).all()
