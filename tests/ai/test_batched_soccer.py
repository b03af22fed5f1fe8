"""The batched soccer features (`ai.learners.batched_soccer`) equal `SoccerDomain.decide` lane by
lane on random states, compiled and interpreted, and the trainer uses them."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from ai.learners.batched import LaneViews
from ai.learners.batched_soccer import SoccerBatchFeatures, supports
from ai.learners.domain import Decision
from ai.learners.linear import make_domain
from ai.learners.soccer_domain import SoccerDomain
from arena.games import get_game
from arena.games.batch import random_actions
from arena.games.soccer.batch import SoccerBatch
from arena.match.actions import read_only_observation


def _assert_same_decision(expected: Decision, got: Decision, where: str) -> None:
    for name in ("units", "mask", "unary", "edges", "pair", "top", "alive", "positions", "local_top"):
        a, b = getattr(expected, name), getattr(got, name)
        assert a.shape == b.shape and a.dtype == b.dtype, f"{where}: {name} {a.shape} {a.dtype} != {b.shape} {b.dtype}"
        assert np.array_equal(a, b), f"{where}: {name} differs"
        # The sign of a zero is part of the value: it can change a sum's last bit downstream.
        assert np.array_equal(np.signbit(a), np.signbit(b)), f"{where}: {name} has a zero of the other sign"
    assert got.action_codes is None and expected.action_codes is None
    assert [(c.cc, c.kind, c.agents) for c in expected.constraints] == [(c.cc, c.kind, c.agents) for c in got.constraints], \
        f"{where}: constraints differ"
    for c, g in zip(expected.constraints, got.constraints):
        assert c.allowed.shape == g.allowed.shape and np.array_equal(c.allowed, g.allowed), \
            f"{where}: constraint {c.cc} of {c.agents} allows other actions"


def compare_on_random_playouts(scenario: str, library: str, lanes: int, ticks: int, seed: int) -> tuple[int, set[int]]:
    """Decisions compared (both sides, every playing lane, every tick) and the constraint types grounded."""
    game = get_game("soccer")
    config = game.make_config(scenario)
    batch = SoccerBatch(config, lanes, seed=seed, auto_reset=True)
    views = LaneViews(batch)
    policy = np.random.default_rng(seed)
    domains = [make_domain("soccer", config, library) for _ in (0, 1)]
    features = [SoccerBatchFeatures(domains[side], batch, side) for side in (0, 1)]
    compared, seen = 0, set()
    for tick in range(ticks):
        views.new_tick()
        playing = np.flatnonzero(~batch.done).tolist()
        for side in (0, 1):
            for lane, got in zip(playing, features[side].decisions(playing)):
                expected = domains[side].decide(read_only_observation(views.observe(lane, side)))
                _assert_same_decision(expected, got, f"tick {tick}, lane {lane}, side {side}")
                compared += 1
                seen |= {c.cc for c in expected.constraints}
        batch.step(random_actions(batch, policy))
    return compared, seen


@pytest.mark.parametrize("scenario, library", [("4v4", "narrowing"), ("4v4", "v1"), ("8v8", "narrowing")])
def test_batched_soccer_features_equal_the_domain_lane_by_lane(scenario, library):
    compared, seen = compare_on_random_playouts(scenario, library, lanes=6, ticks=150, seed=3)
    assert compared > 1500, compared
    names = make_domain("soccer", get_game("soccer").make_config(scenario), library).constraint_names
    assert seen == set(range(len(names))), f"constraints never grounded: {seen}"


def test_the_interpreted_kernel_equals_the_domain_too(tmp_path):
    """Without numba (`ARENA_BATCH_PURE=1`) the kernels run as plain Python: the same decisions,
    joint actions and draws, the same `aggressive` team, and one lane trains as the loop."""
    probe = (
        "from arena.games.batch import COMPILED\n"
        "assert not COMPILED\n"
        "from tests.ai.test_batched_soccer import compare_on_random_playouts\n"
        "compared, seen = compare_on_random_playouts('4v4', 'narrowing', 3, 60, 8)\n"
        "assert compared > 300, compared\n"
        "from tests.ai.test_batched_soccer import compare_select\n"
        "outcomes, tied = compare_select(6, epsilons=(0.0, 0.3, 0.9))\n"
        "assert min(outcomes.values()) > 5 and tied > 10, (outcomes, tied)\n"
        "from tests.ai.test_batched_soccer import compare_aggressive\n"
        "compared, shots = compare_aggressive('4v4', 120)\n"
        "assert compared > 1000 and shots > 5, (compared, shots)\n"
        "from tests.ai.test_batched_soccer import one_lane_equals_the_loop\n"
        "one_lane_equals_the_loop(__import__('pathlib').Path(sys.argv[1]), episodes=1, max_ticks=40)\n"
        "print('same')\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", "import sys\n" + probe, str(tmp_path)], cwd=root, capture_output=True,
                          text=True, env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
    assert done.returncode == 0 and done.stdout.strip() == "same", done.stderr[-2000:]


def test_the_batched_soccer_features_cover_the_domain_without_tactics_only():
    config = get_game("soccer").make_config("4v4")
    assert supports(make_domain("soccer", config))
    assert supports(make_domain("soccer", config, "v1"))
    assert not supports(make_domain("soccer", config, tactics=True))
    assert not supports(make_domain("soccer", config, "random"))
    assert not supports(make_domain("rts", get_game("rts").make_config("10v10")))
    grown = SoccerDomain()
    grown.unary_names = grown.unary_names + ("a_new_feature",)
    assert not supports(grown), "a domain with a feature this module does not compute must be decided per lane"


def test_the_bounded_draws_equal_numpys_integers():
    """`_bounded` is `Generator.integers(size)` (Lemire on PCG64's 32-bit draws), drawn through the
    generator's ctypes interface, spare half included."""
    from ai.learners.batched_soccer import _bounded, draw_functions

    g = np.random.default_rng(4)
    for trial in range(3000):
        rng = np.random.default_rng(trial)
        if g.random() < 0.5:
            rng.integers(7, dtype=np.uint32)  # leaves a spare 32-bit half
        size = int(g.integers(2, 12)) if trial % 3 else int(g.integers(2, 2**32 - 1))
        copy = np.random.default_rng(0)
        copy.bit_generator.state = rng.bit_generator.state
        next32, _, states = draw_functions([rng])
        assert _bounded(next32, int(states[0]), size) == copy.integers(size), (trial, size)
        assert rng.bit_generator.state == copy.bit_generator.state, trial


def _random_problems(g: np.random.Generator, lanes: int, actions: int = 9, types: int = 6):
    """Four-player problems with many ties (payoffs from a few values), masks, and constraints of every kind."""
    from ai.learners.batched_soccer import COMPLETE_EDGES

    masks = g.random((lanes, 4, actions)) < 0.7
    masks[:, :, 0] |= g.random((lanes, 4)) < 0.8
    q_unary = g.choice([0.0, 0.0, 0.5, 1.0, -0.25], size=(lanes, 4, actions))
    q_pair = g.choice([0.0, 0.0, 0.25, -0.5], size=(lanes, len(COMPLETE_EDGES), actions, actions))
    slots = 12
    count = g.integers(0, slots + 1, size=lanes)
    cc = g.integers(0, types, size=(lanes, slots))
    kind = (g.random((lanes, slots)) < 0.6).astype(np.int64)  # PAIR = 1
    agents = np.stack([g.permutation(4)[:2] for _ in range(lanes * slots)]).reshape(lanes, slots, 2)
    allowed = g.random((lanes, slots, actions, actions)) < g.choice([0.9, 0.2])  # some rounds mostly infeasible
    on = g.random((lanes, types)) < 0.6
    return masks, q_unary, q_pair, on, (cc, kind, agents, allowed, count)


def test_select_batch_solves_exactly_as_solve_exact_draw_for_draw():
    """Greedy lanes: joint actions, infeasibility and every generator's state after, against
    `problem_from` + `solve_exact`."""
    outcomes, tied = compare_select(40, epsilons=(0.0,))
    assert outcomes["exact"] > 800 and outcomes["infeasible"] > 50 and tied > 300, (outcomes, tied)


def test_select_batch_samples_as_sample_feasible_draw_for_draw():
    """Exploring lanes (min-fill orders over every kind of constraint graph) against `sample_feasible`."""
    outcomes, _ = compare_select(40, epsilons=(1.0,))
    assert outcomes["sampled"] > 800 and outcomes["infeasible"] > 50, outcomes


def test_select_batch_draws_exploration_as_the_learner():
    """Mixed lanes: the exploration draw of `LinearLearner._select` (none at epsilon 0), then the
    elimination or the sampling."""
    outcomes, _ = compare_select(20, epsilons=(0.0, 0.3, 0.9))
    assert min(outcomes.values()) > 20, outcomes


def compare_select(rounds: int, epsilons: tuple[float, ...]) -> tuple[dict[str, int], int]:
    """`select_batch` against `LinearLearner._select`'s draw and `solve_exact` or `sample_feasible`
    on `rounds` batches of 32 random problems: (outcomes, greedy lanes whose tie-breaks drew)."""
    from ai.learners.batched_soccer import COMPLETE_EDGES, INFEASIBLE, select_batch
    from ai.learners.domain import ConstraintInstance
    from ai.learners.linear import problem_from
    from ai.learners.selection import sample_feasible, solve_exact

    g = np.random.default_rng(9)
    outcomes = {"exact": 0, "sampled": 0, "infeasible": 0}
    tied = 0
    for round_ in range(rounds):
        lanes = 32
        masks, q_unary, q_pair, on, tables = _random_problems(g, lanes)
        cc, kind, agents, allowed, count = tables
        min_choices = int(g.integers(1, 3))
        epsilon = g.choice(epsilons, size=lanes)
        rngs = [np.random.default_rng([round_, k]) for k in range(lanes)]
        for k, rng in enumerate(rngs):
            if k % 2:
                rng.integers(3, dtype=np.uint32)  # a spare 32-bit half pending
        copies = [np.random.default_rng(0) for _ in range(lanes)]
        for rng, copy in zip(rngs, copies):
            copy.bit_generator.state = rng.bit_generator.state
        joints, status, explores = select_batch(masks, q_unary, q_pair, on, tables, min_choices, rngs, epsilon)
        for k in range(lanes):
            explore = bool(epsilon[k] and copies[k].random() < epsilon[k])
            assert explores[k] == explore, (round_, k)
            active = [ConstraintInstance(int(cc[k, c]), "pair" if kind[k, c] else "unary",
                                         (int(agents[k, c, 0]), int(agents[k, c, 1])) if kind[k, c] else
                                         (int(agents[k, c, 0]),), allowed[k, c] if kind[k, c] else allowed[k, c, 0])
                      for c in range(int(count[k])) if on[k, cc[k, c]]]
            problem = problem_from(masks[k], q_unary[k], COMPLETE_EDGES, q_pair[k], active, min_choices)
            before = copies[k].bit_generator.state
            expected = sample_feasible(problem, copies[k]) if explore else solve_exact(problem, rng=copies[k])[0]
            tied += not explore and copies[k].bit_generator.state != before
            assert (status[k] == INFEASIBLE) == (expected is None), (round_, k)
            if expected is not None:
                assert np.array_equal(joints[k], expected), (round_, k, joints[k], expected)
            outcomes["infeasible" if expected is None else "sampled" if explore else "exact"] += 1
            assert rngs[k].bit_generator.state == copies[k].bit_generator.state, (round_, k)
            assert rngs[k].random() == copies[k].random()
    return outcomes, tied


@pytest.mark.parametrize("scenario", ["4v4", "8v8"])
def test_the_batched_aggressive_team_equals_the_team_lane_by_lane(scenario):
    compared, shots = compare_aggressive(scenario, 300)
    assert compared > 3000 and shots > 20, (compared, shots)


def compare_aggressive(scenario: str, ticks: int) -> tuple[int, int]:
    """`aggressive_actions` against `AggressiveTeam` on 6 lanes, both sides: (lane-sides compared, shots)."""
    from ai.learners.batched_soccer import aggressive_actions
    from ai.soccer.aggressive import AggressiveTeam
    from ai.team import MatchInfo

    game = get_game("soccer")
    config = game.make_config(scenario)
    batch = SoccerBatch(config, 6, seed=5, auto_reset=True)
    views = LaneViews(batch)
    teams = []
    for side in (0, 1):
        team = AggressiveTeam()
        team.reset(MatchInfo(game="soccer", rules=game.rules_id, scenario=scenario, config=config, team=side,
                             units=tuple(game.team_units(config, side).tolist()), num_actions=game.num_actions(config),
                             action_names=game.action_names(config), opponent="x"), 0)
        teams.append(team)
    policy = np.random.default_rng(2)
    compared, shots = 0, 0
    for tick in range(ticks):
        views.new_tick()
        joint = random_actions(batch, policy)
        for side in (0, 1):
            got = aggressive_actions(batch, side)
            units = np.flatnonzero(batch.unit_team == side)
            for lane in range(batch.batch_size):
                expected = teams[side].act(read_only_observation(views.observe(lane, side)))
                assert got[lane].tolist() == list(expected), (tick, lane, side, got[lane], expected)
                compared += 1
                shots += int(np.sum(got[lane] == 5))
            # Side 0 plays `aggressive` most of the time (goals, tackles, kick-offs), side 1 at random.
            if side == 0:
                keep = policy.random(len(units)) < 0.8
                joint[:, units] = np.where(keep[None, :], got, joint[:, units])
        batch.step(joint)
    return compared, shots


def _weights(tmp_path: Path, name: str, **kwargs) -> dict[str, np.ndarray]:
    from ai.learners.distributed import load_learner
    from ai.learners.train import TrainSetup, train

    train(TrainSetup(out=tmp_path / name, eval_matches=0, **kwargs))
    return load_learner(tmp_path / name / "team.npz").weights


def test_one_soccer_lane_on_the_kernel_path_equals_the_loop(tmp_path, monkeypatch):
    """Soccer CGRL against `aggressive` takes the batched path (features, opponent, selection and
    SARSA over the batch), and with one lane it trains exactly as the per-lane loop."""
    from ai.learners import batched, batched_soccer

    calls = {"kernel": 0, "explored": 0, "alone": 0, "opponent": 0, "sarsa": 0}

    def counted(module, name, key):
        function = getattr(module, name)

        def wrapper(*args, **kwargs):
            calls[key] += 1
            return function(*args, **kwargs)
        monkeypatch.setattr(module, name, wrapper)

    counted(batched_soccer, "select_batch", "kernel")
    select = batched_soccer.select_batch

    def exploring(*args, **kwargs):
        joints, status, explores = select(*args, **kwargs)
        calls["explored"] += int(explores.sum())
        return joints, status, explores
    monkeypatch.setattr(batched_soccer, "select_batch", exploring)
    counted(batched, "_choose_lane", "alone")
    counted(batched_soccer, "aggressive_actions", "opponent")
    counted(batched.BatchedTrainer, "_learn_soccer", "sarsa")
    one_lane_equals_the_loop(tmp_path, episodes=3, max_ticks=150,
                             before_batched=lambda: calls == {key: 0 for key in calls})
    assert calls["kernel"] > 300 and calls["explored"] > 30 and calls["opponent"] > 300 and calls["sarsa"] > 300, calls


def one_lane_equals_the_loop(out: Path, episodes: int, max_ticks: int,
                             before_batched: Callable[[], bool] = lambda: True) -> None:
    """Soccer CGRL against `aggressive` trained by the per-lane loop and on one lane: the same
    weights and episodes (`before_batched` checks what the loop alone left, e.g. no kernel calls)."""
    common = dict(game="soccer", scenario="4v4", learner="cgrl", opponent="aggressive", episodes=episodes, seed=4,
                  max_ticks=max_ticks)
    per_lane = _weights(out, "loop", **common)
    assert before_batched(), "the per-lane loop took the batched path"
    batched_weights = _weights(out, "batched", envs=1, **common)
    assert per_lane.keys() == batched_weights.keys()
    for key in per_lane:
        assert np.array_equal(per_lane[key], batched_weights[key]), key
    assert any(np.abs(w).sum() > 0 for w in per_lane.values()), "the run learned nothing: the test compares zeros"
    assert (out / "loop" / "episodes.csv").read_text() == (out / "batched" / "episodes.csv").read_text()


def test_several_soccer_lanes_are_a_function_of_seed_and_lane_count(tmp_path):
    common = dict(game="soccer", scenario="4v4", learner="cgrl", opponent="aggressive", episodes=5, seed=3, envs=3,
                  eval_every=5, max_ticks=100)
    first = _weights(tmp_path, "first", **common)
    second = _weights(tmp_path, "second", **common)
    assert all(np.array_equal(first[k], second[k]) for k in first)
    other = _weights(tmp_path, "two_lanes", **{**common, "envs": 2})
    assert any(not np.array_equal(first[k], other[k]) for k in first), "the lane count changes the update order"


@pytest.mark.parametrize("learner, config", [
    ("unary", {}),                                   # unary switches only
    ("cg", {}),                                      # no top level, no constraints
    ("cgrl", {"constraints": "v1"}),                 # the library with unary no_bad_pass
    ("cgrl", {"top_scope": "agent"}),                # per-agent switches: lane by lane on the batch's features
])
def test_one_soccer_lane_equals_the_loop_for_every_learner_setting(tmp_path, learner, config):
    from ai.learners.config import LearnerConfig

    common = dict(game="soccer", scenario="4v4", learner=learner, opponent="aggressive", episodes=1, seed=6,
                  max_ticks=100, learner_config=LearnerConfig(**config))
    per_lane = _weights(tmp_path, "loop", **common)
    batched_weights = _weights(tmp_path, "batched", envs=1, **common)
    for key in per_lane:
        assert np.array_equal(per_lane[key], batched_weights[key]), key
    assert any(np.abs(w).sum() > 0 for w in per_lane.values())


@pytest.mark.parametrize("pure", [False, True])
def test_the_batched_sarsa_norms_and_in_order_updates_equal_numpys_lane_by_lane(pure):
    """`_learn_soccer`'s norms (`row_dots`) and in-order updates (`apply_in_order`) are each lane's
    `g @ g` and `w += step * g` to the bit, compiled and interpreted."""
    from ai.learners import batched_soccer

    compiled = batched_soccer.apply_in_order
    apply = getattr(compiled, "py_func", compiled) if pure else compiled  # (uncompiled, both are the plain function)
    g = np.random.default_rng(11)
    for trial in range(50):
        size = int(g.integers(1, 40))
        gradients = g.standard_normal((int(g.integers(1, 65)), size)) * g.choice([1e-4, 1.0, 1e4], size=(1, size))
        steps = g.standard_normal(len(gradients)) * 1e-2
        weights = g.standard_normal(size)
        expected = weights.copy()
        for m in range(len(steps)):
            expected += steps[m] * gradients[m]
        apply(weights, steps, gradients)
        assert np.array_equal(weights, expected), trial
        assert np.array_equal(batched_soccer.row_dots(gradients), [row @ row for row in gradients]), trial


def test_a_lane_whose_constraints_conflict_goes_on_alone_as_the_learner():
    """`select_batch` finds a lane's switched-on constraints infeasible (after its exploration
    draw alone), and `_choose_lane` goes on from the unary level: together the joint action and
    the generator after it are those of `LinearLearner._choose_joint`."""
    from ai.learners import batched
    from ai.learners.batched_soccer import INFEASIBLE, PAIR, UNARY, select_batch
    from ai.learners.distributed import make_learner

    trainer = batched.BatchedTrainer("soccer", "4v4", make_learner("cgrl", seed=1), "aggressive", 4)
    features = trainer.features
    assert isinstance(features, SoccerBatchFeatures)
    g = np.random.default_rng(3)
    weights = trainer.learner.weights
    assert weights is not None
    weights["unary"][:] = g.choice([0.0, 0.5, -1.0], size=weights["unary"].shape)
    weights["pair"][:] = g.choice([0.0, 0.25], size=weights["pair"].shape)
    policy = np.random.default_rng(5)
    lanes, types = [0, 1, 2, 3], len(features.domain.constraint_names)
    for k in lanes:
        trainer._start(k, k, 10 + k)
    checked, narrowed = 0, 0
    for tick in range(40):
        trainer.views.new_tick()
        decisions = features.decisions(lanes, instances=False)
        cc, kind, agents, allowed, count = features.constraint_tables
        rows = np.arange(len(lanes))
        cc[rows, count], kind[rows, count], agents[rows, count] = 2, PAIR, (0, 1)  # two players who can do nothing together
        allowed[rows, count] = False
        count += 1
        cc[rows, count], kind[rows, count], agents[rows, count, 0] = 4, UNARY, 2  # a player told to stay or go north
        allowed[rows, count] = False
        allowed[rows, count, 0, :2] = True
        count += 1
        switches = [{c: bool(on) for c, on in enumerate(g.random(types) < 0.7)} | {2: True} for _ in lanes]
        narrowed += sum(s[4] for s in switches)
        on = np.array([[s[c] for c in range(types)] for s in switches])
        epsilons = g.choice([0.0, 0.5, 1.0], size=len(lanes))
        rngs = [np.random.default_rng([tick, k]) for k in lanes]
        copies = [np.random.default_rng(0) for _ in lanes]
        for rng, copy in zip(rngs, copies):
            copy.bit_generator.state = rng.bit_generator.state
        q_unary, q_pair = features.unary @ weights["unary"], features.pair @ weights["pair"]
        _, status, _ = select_batch(features.lane_masks, q_unary, q_pair, on, features.constraint_tables,
                                    features.domain.min_choices, rngs, epsilons)
        assert np.all(status == INFEASIBLE), status
        for k in lanes:
            learner = trainer.lanes[k]
            decisions[k].constraints = features.constraint_instances(k)
            learner._rng = rngs[k]
            got = batched._choose_lane(learner, decisions[k], switches[k], float(epsilons[k]))
            learner._rng = copies[k]
            expected, _ = learner._choose_joint(decisions[k], switches[k], float(epsilons[k]))
            assert np.array_equal(got, expected), (tick, k)
            assert rngs[k].bit_generator.state == copies[k].bit_generator.state, (tick, k)
            checked += 1
        trainer.batch.step(random_actions(trainer.batch, policy))
    assert checked == 160 and narrowed > 50, (checked, narrowed)


def test_the_compiled_pair_payoffs_equal_numpys_product_on_real_fields():
    """`batched_soccer.pair_payoffs` gives numpy's ``pair @ w`` to the bit, signs of zeros
    included, on the pair features of real games: compiled (`_four_term_payoffs`) where it rounds
    as this machine's matmul (`four_term_payoffs`), numpy's own product elsewhere."""
    from ai.learners import batched_soccer
    from arena.games.batch import COMPILED
    from arena.testing.skips import missing

    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): no compiled payoffs")
    game = get_game("soccer")
    config = game.make_config("4v4")
    batch = SoccerBatch(config, 8, seed=5, auto_reset=True)
    features = SoccerBatchFeatures(make_domain("soccer", config, "narrowing"), batch, 0)
    policy, g = np.random.default_rng(6), np.random.default_rng(7)
    compared = 0
    for tick in range(60):
        features.decisions(range(8))
        w = g.standard_normal(features.pair.shape[-1]) * 10.0 ** g.integers(-3, 3)
        w[g.random(len(w)) < 0.2] = 0.0
        want = features.pair @ w
        if batched_soccer.four_term_payoffs():
            got = np.empty(want.shape)
            batched_soccer._four_term_payoffs(features.pair.reshape(-1, features.pair.shape[-1]), w, got.reshape(-1))
            assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want)), f"tick {tick}"
        got = batched_soccer.pair_payoffs(features.pair, w)
        assert np.array_equal(got, want) and np.array_equal(np.signbit(got), np.signbit(want)), f"tick {tick}"
        compared += got.size
        batch.step(random_actions(batch, policy))
    assert compared > 100_000
