"""The distributed learners: communication graph, cut-off agents, messages, constraints, files, CLI."""

import json

import numpy as np
import pytest

from ai.learners.distributed import DistributedLearner, communication_graph, load_learner
from ai.learners.config import LearnerConfig
from ai.learners.linear import problem_from
from ai.learners.selection import count_feasible, is_feasible
from ai.registry import make_team
from ai.team import MatchInfo
from arena.cli import main
from arena.games import TickRng, get_game
from arena.testing import check_team


def info_for(game, config, scenario, team=0):
    return MatchInfo(game.name, game.rules_id, scenario, config, team, tuple(game.team_units(config, team).tolist()),
                     game.num_actions(config), game.action_names(config))


def rts_state(own, enemies, max_ticks=500):
    """An RTS state with marines of team 0 at `own` and of team 1 at `enemies`: (x, y, hp) or
    (x, y, hp, cooldown) each."""
    rts = get_game("rts")
    squads = [{"count": len(own), "spawn": [0, 0, 20, 20]}, {"count": len(enemies), "spawn": [200, 0, 20, 20]}]
    config = rts.make_config("10v10", {"squads": squads, "max_ticks": max_ticks})
    units = list(own) + list(enemies)
    data = {"tick": 0, "x": [u[0] for u in units], "y": [u[1] for u in units], "hp": [u[2] for u in units],
            "cooldown": [u[3] if len(u) > 3 else 0 for u in units], "outcome": None}
    return rts, config, rts.state_from_data(config, data)


def test_the_communication_graph_splits_merges_and_drops_the_dead():
    positions = np.array([[0, 0], [5, 0], [10, 0], [30, 0]], dtype=float)
    alive = np.ones(4, dtype=bool)
    graph = communication_graph(positions, alive, radius=6)
    assert graph.links.tolist() == [[0, 1], [1, 2]]
    assert graph.groups == ((0, 1, 2), (3,)) and graph.neighbours == ((1,), (0, 2), (1,), ())

    positions[1] = [5, 20]  # the bridge walks away: the group splits
    assert communication_graph(positions, alive, 6).groups == ((0,), (1,), (2,), (3,))
    positions[1] = [5, 0]
    positions[3] = [14, 0]  # back again, and agent 3 comes close: one group
    graph = communication_graph(positions, alive, 6)
    assert graph.groups == ((0, 1, 2, 3),) and graph.links.tolist() == [[0, 1], [1, 2], [2, 3]]

    alive[1] = False  # the bridge dies: it leaves the graph, which splits
    graph = communication_graph(positions, alive, 6)
    assert graph.groups == ((0,), (2, 3)) and graph.neighbours[1] == () and graph.links.tolist() == [[2, 3]]
    assert communication_graph(positions, alive, 100).groups == ((0, 2, 3),)


def test_the_learner_recomputes_the_graph_from_the_live_units_of_every_observation():
    own = [(100, 120, 40), (108, 120, 40), (116, 120, 0), (124, 120, 40)]  # unit 2 (the bridge) is dead
    rts, config, state = rts_state(own, [(104, 60, 40)])
    learner = RecordingLearner("distrel", seed=0)
    learner.reset(info_for(rts, config, "10v10"), seed=0)
    learner.act(rts.observe(state, 0))
    graph = learner.graphs[-1]
    assert graph.groups == ((0, 1), (3,)) and graph.neighbours[2] == ()
    data = rts.state_to_data(state)
    data["x"][3] = 119  # unit 3 walks up to unit 1: the groups merge
    learner.act(rts.observe(rts.state_from_data(config, data), 0))
    assert learner.graphs[-1].groups == ((0, 1, 3),)


class RecordingLearner(DistributedLearner):
    """Keeps every tick's graph and choice (and checks nothing itself)."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.graphs, self.choices = [], []

    def choose_joint(self, decision, graph, switches, epsilon):
        joint, applied, reach = super().choose_joint(decision, graph, switches, epsilon)
        self.graphs.append(graph)
        self.choices.append((decision, joint.copy(), list(applied)))
        return joint, applied, reach


# Three marines in talking distance, and one far away, each side with a weak enemy in range whose
# weapon cools down (plus one enemy far from everyone, so that the match goes on).
NEAR_AND_FAR = ([(100, 120, 40), (104, 120, 40), (108, 122, 40), (30, 200, 40)],
                [(104, 106, 12, 2), (110, 106, 12, 2), (30, 188, 12, 2), (220, 20, 40)])
FAR = 3


def drive(kind, bonus=None, ticks=40, config=None):
    """Train a learner on a trajectory that does not depend on it: both teams hold (and fire), so
    every run sees the same states; `bonus` adds to some agents' local rewards."""
    rts, game_config, state = rts_state(*NEAR_AND_FAR)
    learner = RecordingLearner(kind, config or LearnerConfig(epsilon=0.3, top_period=3), seed=7)
    learner.reset(info_for(rts, game_config, "10v10"), seed=7)
    learner.training = True
    units = rts.team_units(game_config, 0)
    rng = TickRng(5)
    for _ in range(ticks):
        if rts.is_terminal(state):
            break
        learner.act(rts.observe(state, 0))
        prev = state
        state, events = rts.step(state, np.zeros(len(state.x), dtype=np.int64), rng.for_tick(state.tick))
        local = rts.local_rewards(prev, state, events)[units] + (0 if bonus is None else bonus)
        learner.reward(float(rts.rewards(prev, state, events)[0]), local, rts.is_terminal(state))
    return learner


def agent_weights(learner, agent):
    return {key: w[agent].copy() for key, w in learner.weights.items()}


def same(a, b):
    return all(np.array_equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize("kind", ["distcgrl", "distrel"])
def test_a_cut_off_agent_acts_and_learns_alone(kind):
    base = drive(kind)
    assert len(base.graphs) == 40 and all(graph.alive.all() for graph in base.graphs)
    assert all(graph.groups == ((0, 1, 2), (FAR,)) for graph in base.graphs)  # the others do talk
    for decision, joint, applied in base.choices:
        # The cut-off agent plays legal actions under its own switched-on unary constraints.
        assert decision.mask[FAR, joint[FAR]]
        mine = [c for c in applied if FAR in c.agents]
        assert all(c.kind == "unary" for c in mine)
        zeros = np.zeros(decision.mask.shape)
        assert is_feasible(problem_from(decision.mask, zeros, np.zeros((0, 2), np.int64), np.zeros((0,) + zeros.shape[1:] * 2),
                                        mine), joint)
    assert sum(bool([c for c in applied if FAR in c.agents]) for _, _, applied in base.choices) > 5
    # It learned from its own experience ...
    assert any(np.abs(w).sum() > 0 for w in agent_weights(base, FAR).values())
    # ... and nothing of it reaches the others: a different reward for it changes its weights only.
    bonus = np.zeros(4)
    bonus[FAR] = 1.0
    other = drive(kind, bonus)
    assert not same(agent_weights(base, FAR), agent_weights(other, FAR))
    for agent in range(3):
        assert same(agent_weights(base, agent), agent_weights(other, agent))
    if kind == "distrel":
        # The control: a connected agent's reward does reach its neighbours (through the links).
        bonus = np.zeros(4)
        bonus[0] = 1.0
        linked = drive(kind, bonus)
        assert not same(agent_weights(base, 1), agent_weights(linked, 1))
        assert same(agent_weights(base, FAR), agent_weights(linked, FAR))


@pytest.mark.parametrize("kind", ["distcgrl", "distrel"])
def test_the_top_level_keeps_the_agents_value_out_of_switches_they_never_flip(kind):
    """As in CGRL: a switch the policy never flips has a centred indicator of 0, so what the agents
    learn of their states' values goes to their bias rows, not to the constraints."""
    learner = drive(kind, config=LearnerConfig(epsilon=0.3, top_period=3, epsilon_top=0.0))
    prior = np.zeros_like(learner.weights["top"])
    prior[:, 1:, learner.domain.top_names.index("bias")] = LearnerConfig().switch_prior
    assert np.abs(learner.weights["top"][:, 0] - prior[:, 0]).sum() > 0
    assert np.array_equal(learner.weights["top"][:, 1:], prior[:, 1:])


def choose_switches(learner, graph, psi):
    """One agent team's top-level choice of switches, as `DistributedLearner.act` makes it."""
    plan = learner._plan_switches(graph, psi)
    learner.solve_switches([(learner, plan)])
    return learner._settle_switches(plan)


def test_top_level_exploration_flips_one_switch_per_agent():
    rts, config, state = rts_state(*NEAR_AND_FAR)
    learner = DistributedLearner("distcgrl", LearnerConfig(epsilon_top=1.0), seed=3)
    learner.reset(info_for(rts, config, "10v10"), seed=3)
    decision = learner.domain.decide(rts.observe(state, 0))
    graph = communication_graph(decision.positions, decision.alive, learner.radius)
    learner.network.begin(graph, tick=0)
    psi = learner._local_top(decision, graph)
    greedy, centred_greedy, _ = choose_switches(learner, graph, psi)
    assert np.array_equal(centred_greedy, np.zeros_like(centred_greedy))  # greedy: on with probability 1
    learner.training = True
    explored, centred, _ = choose_switches(learner, graph, psi)
    assert ((explored != greedy).sum(axis=1) == 1).all()
    flip = 1.0 / greedy.shape[1]
    assert np.allclose(centred, explored - np.where(greedy, 1 - flip, flip))


def test_messages_pass_only_between_current_neighbours():
    from arena.match import Match, MatchSetup, TimeBudget

    learner = RecordingLearner("distrel", seed=2)
    learner.training = True
    learner.network.log = []
    expected = {}

    def act(observation, act=learner.act):
        units = np.asarray(observation["units"])
        x, y = np.asarray(observation["x"])[units], np.asarray(observation["y"])[units]
        alive = np.asarray(observation["alive"])[units]
        expected[int(observation["tick"])] = {(i, j) for i in range(len(units)) for j in range(len(units))
                                               if i != j and alive[i] and alive[j]
                                               and (x[i] - x[j]) ** 2 + (y[i] - y[j]) ** 2 <= learner.radius ** 2}
        return act(observation)

    learner.act = act  # the match calls this wrapper: it notes the true links first
    setup = MatchSetup(game="rts", teams=("distrel", "aggressive"), scenario="10v10", seed=4,
                       overrides={"max_ticks": 120}, budget=TimeBudget(enforce=False))
    result = Match(setup, teams=[learner, make_team("aggressive", "rts")]).run()
    assert result["forfeit"] is None and learner.decisions == result["ticks"], "the learner failed to answer"
    log = learner.network.log
    assert log and sum(entry[4] for entry in log) == learner.network.total
    for tick, kind, sender, receiver, _ in log:
        assert (sender, receiver) in expected[tick], f"tick {tick}: {kind} from {sender} to non-neighbour {receiver}"
    kinds = {entry[1] for entry in log}
    assert {"half", "maxplus", "action", "switches", "weights"} <= kinds
    assert any(len(g.groups) > 1 for g in learner.graphs), "the graph never split: the test shows little"


def test_no_agent_depends_on_the_weights_of_agents_it_cannot_reach():
    soccer = get_game("soccer")
    config = soccer.make_config("8v8")
    learner = DistributedLearner("distcgrl", LearnerConfig(comm_radius=3.0), seed=1)
    learner.reset(info_for(soccer, config, "8v8"), seed=1)
    state, rng = soccer.initial_state(config, 1), TickRng(1)
    policy = np.random.default_rng(0)
    checked = 0
    for _ in range(30):
        obs = soccer.observe(state, 0)
        decision = learner.domain.decide(obs)
        graph = communication_graph(decision.positions, decision.alive, learner.radius)
        if len(graph.groups) > 1:
            members = list(graph.groups[0])
            others = [k for k in range(len(decision.units)) if k not in members]
            learner.weights = {k: policy.normal(size=w.shape) for k, w in learner.weights.items()}
            switches = np.ones((len(decision.units), len(learner.domain.constraint_names)), dtype=bool)
            learner._agent_rngs = [np.random.default_rng([9, k]) for k in range(len(decision.units))]
            first, _, _ = learner.choose_joint(decision, graph, switches, epsilon=0.0)
            for w in learner.weights.values():
                w[others] = policy.normal(size=w[others].shape) * 100
            learner._agent_rngs = [np.random.default_rng([9, k]) for k in range(len(decision.units))]
            second, _, _ = learner.choose_joint(decision, graph, switches, epsilon=0.0)
            assert np.array_equal(first[members], second[members])
            checked += 1
        mask = soccer.legal_actions(state)
        joint = (mask.cumsum(1) <= (policy.random(len(mask)) * mask.sum(1)).astype(int)[:, None]).sum(1)
        state, _ = soccer.step(state, joint, rng.for_tick(state.tick))
    assert checked > 10


@pytest.mark.parametrize("game_name, scenario, kind", [("rts", "10v10", "distcgrl"), ("soccer", "8v8", "distrel")])
def test_maxplus_among_neighbours_never_violates_active_constraints_when_feasible(game_name, scenario, kind):
    game = get_game(game_name)
    close = {"squads": [{"count": 10, "spawn": [100, 110, 10, 20]}, {"count": 10, "spawn": [114, 110, 10, 20]}]}
    config = game.make_config(scenario, close if game_name == "rts" else {})
    learner = DistributedLearner(kind, seed=3)
    learner.reset(info_for(game, config, scenario), seed=3)
    weights = np.random.default_rng(4)
    state, rng, policy = game.initial_state(config, 3), TickRng(3), np.random.default_rng(0)
    checked = pairs = 0
    for tick in range(60):
        if game.is_terminal(state):
            break
        learner.weights = {k: weights.normal(size=w.shape) for k, w in learner.weights.items()}
        decision = learner.domain.decide(game.observe(state, 0))
        graph = communication_graph(decision.positions, decision.alive, learner.radius)
        switches = np.ones((len(decision.units), len(learner.domain.constraint_names)), dtype=bool)
        epsilon = 1.0 if tick % 3 == 0 else 0.0  # exploration must respect the constraints too
        joint, applied, _ = learner.choose_joint(decision, graph, switches, epsilon)
        n_actions = decision.mask.shape[1]
        zeros, no_pairs = np.zeros(decision.mask.shape), np.zeros((0, n_actions, n_actions))
        no_edges = np.zeros((0, 2), dtype=np.int64)
        least = learner.domain.min_choices
        assert is_feasible(problem_from(decision.mask, zeros, no_edges, no_pairs, applied, least), joint)
        group_of = {a: g for g, members in enumerate(graph.groups) for a in members}
        for g in range(len(graph.groups)):
            active = [c for c in decision.constraints if group_of.get(int(c.agents[0])) == g
                      and all(decision.alive[list(c.agents)])
                      and (c.kind == "unary" or graph.linked(int(c.agents[0]), int(c.agents[1])))]
            if count_feasible(problem_from(decision.mask, zeros, no_edges, no_pairs, active, least)):
                mine = [c for c in applied if group_of[int(c.agents[0])] == g]
                assert len(mine) == len(active), "a feasible set of constraints was not all applied"
            pairs += sum(c.kind == "pair" for c in active)
        checked += bool(applied)
        mask = game.legal_actions(state)
        other = (mask.cumsum(1) <= (policy.random(len(mask)) * mask.sum(1)).astype(int)[:, None]).sum(1)
        other[game.team_units(config, 0)] = joint
        state, _ = game.step(state, other, rng.for_tick(state.tick))
    assert checked > 5 and pairs > 0


@pytest.mark.parametrize("kind", ["distcgrl", "distrel"])
def test_a_saved_team_loads_with_its_weights_and_plays_the_same(tmp_path, kind):
    learner = drive(kind, ticks=15)
    path = tmp_path / f"{kind}.npz"
    learner.save(path)
    loaded = make_team(f"{kind}(path={path})", "rts")
    assert isinstance(loaded, DistributedLearner) and loaded.kind == kind and loaded.config == learner.config
    assert loaded.weight_count() == learner.weight_count() == json.loads(str(np.load(path)["meta"]))["weight_count"]
    for key in learner.weights:
        np.testing.assert_array_equal(loaded.weights[key], learner.weights[key])
    rts, config, state = rts_state(*NEAR_AND_FAR)
    learner.training = False
    for team in (learner, loaded):
        team.reset(info_for(rts, config, "10v10"), seed=11)
    for _ in range(10):
        obs = rts.observe(state, 0)
        joint = learner.act(obs)
        np.testing.assert_array_equal(joint, loaded.act(obs))
        state, _ = rts.step(state, np.concatenate([joint, np.zeros(4, np.int64)]), TickRng(1).for_tick(state.tick))
    assert make_team(f"{kind}(path={path}, radius=3)", "rts").config.comm_radius == 3.0
    wrong = "distrel" if kind == "distcgrl" else "distcgrl"
    with pytest.raises(Exception, match=f"holds a {kind} team, not {wrong}"):
        make_team(f"{wrong}(path={path})", "rts")
    with pytest.raises(Exception, match="base= is for an untrained team"):
        make_team(f"{kind}(path={path}, base=cg)", "rts")
    with pytest.raises(Exception, match="must be cgrl or cg"):
        make_team(f"{kind}(base=sarsa)", "rts")
    stale = load_learner(path)
    stale.weights["unary"] = stale.weights["unary"][:, :-1]  # as if the domain had gained a feature since
    with pytest.raises(ValueError, match="do not fit this domain"):
        stale.reset(info_for(rts, config, "10v10"), seed=0)


def test_relational_weights_do_not_grow_with_the_neighbours():
    soccer = get_game("soccer")
    counts = {}
    for scenario in ("4v4", "8v8"):
        config = soccer.make_config(scenario)
        for kind in ("distcgrl", "distrel"):
            learner = DistributedLearner(kind)
            learner.reset(info_for(soccer, config, scenario), seed=0)
            counts[kind, scenario] = learner.weight_count()
    d = learner.domain
    per_agent = len(d.unary_names) + len(d.pair_names) + (len(d.constraint_names) + 1) * len(learner.top_feature_names())
    assert counts["distrel", "8v8"] == 8 * per_agent and counts["distrel", "4v4"] == 4 * per_agent
    assert counts["distcgrl", "8v8"] == 8 * (per_agent + 6 * len(d.pair_names))
    assert counts["distrel", "8v8"] < counts["distcgrl", "8v8"]


@pytest.mark.parametrize("kind, game, scenario, extra", [
    ("distcgrl", "rts", "10v10", []),
    ("distrel", "soccer", "8v8", ["--set", "distributed_base=cg", "--set", "share_every=3"]),
])
def test_training_a_distributed_learner_through_the_cli(tmp_path, capsys, kind, game, scenario, extra):
    out = tmp_path / "run"
    args = ["train", "--game", game, "--scenario", scenario, "--learner", kind, "--opponent", "aggressive",
            "--episodes", "2", "--eval-every", "1", "--eval-matches", "1", "--max-ticks", "100", "--out", str(out),
            "--json", *extra]
    assert main(args) == 0
    summary = json.loads(capsys.readouterr().out)
    assert [row["episode"] for row in summary["curve"]] == [0, 1, 2]
    assert all(row["messages_per_tick"] > 0 for row in summary["curve"][1:])  # episode 0 is before any training
    team = load_learner(summary["team"])
    assert team.kind == kind and team.weight_count() == summary["weights"]
    assert any(np.abs(w).sum() > 0 for w in team.weights.values()), "training changed no weight"
    assert ("top" in team.weights) == (not extra)
    with open(out / "curve.csv") as handle:
        assert "messages_per_tick" in handle.readline().strip().split(",")


def test_a_resumed_distributed_run_ends_where_an_uninterrupted_run_ends(tmp_path):
    from ai.learners.train import TrainSetup, train

    def setup(out, episodes):
        return TrainSetup("soccer", "8v8", "distrel", "defensive", episodes=episodes, seed=4, out=out,
                          eval_every=2, eval_matches=1, max_ticks=40)

    train(setup(tmp_path / "whole", 4))
    train(setup(tmp_path / "split", 2))
    train(setup(tmp_path / "split", 4), resume=True)
    whole, split = load_learner(tmp_path / "whole" / "team.npz"), load_learner(tmp_path / "split" / "team.npz")
    for key in whole.weights:
        np.testing.assert_array_equal(whole.weights[key], split.weights[key])


def test_a_distributed_learner_with_split_groups_conforms():
    report = check_team("distcgrl(radius=4)", "rts", ["10v10"], seeds=(1,), max_ticks=60)
    assert report["scenarios"] == {"10v10": "ok"}


def test_the_distributed_settings_name_their_learners():
    from ai.learners.experiment import SETTINGS

    for name in ("soccer-8v8-defensive", "soccer-8v8-aggressive", "rts-10v10-unpredictable",
                 "rts-10v10-aggressive-distributed"):
        assert SETTINGS[name].learners == ("cgrl", "distcgrl", "distrel")
    for name in ("soccer-8v8-relational", "rts-10v10-relational"):
        assert SETTINGS[name].learners == ("distcgrl", "distrel")
    assert SETTINGS["soccer-4v4-random"].learners == ("independent", "cg", "unary", "cgrl")


@pytest.mark.slow
def test_a_smoke_experiment_of_a_distributed_setting(tmp_path):
    out = tmp_path / "exp"
    assert main(["experiment", "rts-10v10-aggressive-distributed", "--out", str(out), "--budget", "smoke",
                 "--workers", "2", "--json"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    rows = {row["learner"]: row for row in summary["learners"]}
    assert list(rows) == ["cgrl", "distcgrl", "distrel"]
    assert rows["cgrl"]["messages_per_tick"] == 0
    assert rows["distcgrl"]["messages_per_tick"] > 0 and rows["distrel"]["messages_per_tick"] > 0
    assert rows["distrel"]["weights"] < rows["distcgrl"]["weights"]
    assert "| distrel |" in (out / "summary.md").read_text()
