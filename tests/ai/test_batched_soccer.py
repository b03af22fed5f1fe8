"""The batched soccer features (`ai.learners.batched_soccer`) equal `SoccerDomain.decide` lane by
lane on random states, compiled and interpreted, and the trainer uses them."""

from __future__ import annotations

import os
import subprocess
import sys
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


def test_the_interpreted_kernel_equals_the_domain_too():
    """Without numba (`ARENA_BATCH_PURE=1`) the kernels run as plain Python: the same decisions,
    joint actions and draws."""
    probe = (
        "from arena.games.batch import COMPILED\n"
        "assert not COMPILED\n"
        "from tests.ai.test_batched_soccer import compare_on_random_playouts\n"
        "compared, seen = compare_on_random_playouts('4v4', 'narrowing', 3, 60, 8)\n"
        "assert compared > 300, compared\n"
        "from tests.ai.test_batched_soccer import compare_exact, compare_sample\n"
        "outcomes, tied = compare_exact(3)\n"
        "assert outcomes[0] > 40 and tied > 10, (outcomes, tied)\n"
        "assert compare_sample(3)[0] > 40\n"
        "print('same')\n"
    )
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", probe], cwd=root, capture_output=True, text=True,
                          env={**os.environ, "ARENA_BATCH_PURE": "1"}, timeout=300)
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
    """`_bounded` is `Generator.integers(size)` (Lemire on PCG64's 32-bit draws), spare half included."""
    from ai.learners.batched_soccer import _bounded

    g = np.random.default_rng(4)
    for trial in range(3000):
        rng = np.random.default_rng(trial)
        if g.random() < 0.5:
            rng.integers(7, dtype=np.uint32)  # leaves a spare 32-bit half
        size = int(g.integers(2, 12)) if trial % 3 else int(g.integers(2, 2**32 - 1))
        state = rng.bit_generator.state
        words = rng.bit_generator.random_raw(8)
        draw_state = np.array([0, state["has_uint32"], state["uinteger"]], dtype=np.int64)
        rng.bit_generator.state = state
        assert _bounded(words, draw_state, size) == rng.integers(size), (trial, size)
        after = rng.bit_generator.state
        assert (after["has_uint32"], after["uinteger"]) == (draw_state[1], draw_state[2]), trial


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


def test_exact_batch_equals_solve_exact_draw_for_draw():
    """Joint actions, infeasibility and every generator's state after, against `problem_from` + `solve_exact`."""
    outcomes, tied = compare_exact(40)
    assert outcomes[0] > 800 and outcomes[1] > 50 and tied > 300, (outcomes, tied)


def compare_exact(rounds: int) -> tuple[dict[int, int], int]:
    """`exact_batch` against `solve_exact` on `rounds` batches of 32 random problems: (outcomes, lanes with ties drawn)."""
    from ai.learners.batched_soccer import COMPLETE_EDGES, INFEASIBLE, MORE_WORDS, SOLVED, exact_batch
    from ai.learners.domain import ConstraintInstance
    from ai.learners.linear import problem_from
    from ai.learners.selection import solve_exact

    g = np.random.default_rng(9)
    outcomes = {SOLVED: 0, INFEASIBLE: 0, MORE_WORDS: 0}
    tied = 0
    for round_ in range(rounds):
        lanes = 32
        masks, q_unary, q_pair, on, tables = _random_problems(g, lanes)
        cc, kind, agents, allowed, count = tables
        min_choices = int(g.integers(1, 3))
        rngs = [np.random.default_rng([round_, k]) for k in range(lanes)]
        for k, rng in enumerate(rngs):
            if k % 2:
                rng.integers(3, dtype=np.uint32)  # a spare 32-bit half pending
        copies = [np.random.default_rng([round_, k]) for k in range(lanes)]
        for rng, copy in zip(rngs, copies):
            copy.bit_generator.state = rng.bit_generator.state
        joints, status = exact_batch(masks, q_unary, q_pair, on, tables, min_choices, rngs)
        for k in range(lanes):
            active = [ConstraintInstance(int(cc[k, c]), "pair" if kind[k, c] else "unary",
                                         (int(agents[k, c, 0]), int(agents[k, c, 1])) if kind[k, c] else
                                         (int(agents[k, c, 0]),), allowed[k, c] if kind[k, c] else allowed[k, c, 0])
                      for c in range(int(count[k])) if on[k, cc[k, c]]]
            problem = problem_from(masks[k], q_unary[k], COMPLETE_EDGES, q_pair[k], active, min_choices)
            before = copies[k].bit_generator.state
            expected, _ = solve_exact(problem, rng=copies[k])
            tied += copies[k].bit_generator.state != before
            outcomes[int(status[k])] += 1
            if status[k] == MORE_WORDS:
                copies[k].bit_generator.state = before
            else:
                assert (status[k] == INFEASIBLE) == (expected is None), (round_, k)
                if expected is not None:
                    assert np.array_equal(joints[k], expected), (round_, k, joints[k], expected)
            assert rngs[k].bit_generator.state == copies[k].bit_generator.state, (round_, k)
            assert rngs[k].random() == copies[k].random()
    return outcomes, tied


@pytest.mark.parametrize("scenario", ["4v4", "8v8"])
def test_the_batched_aggressive_team_equals_the_team_lane_by_lane(scenario):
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
    for tick in range(300):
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
    assert compared > 3000 and shots > 20, (compared, shots)


def _weights(tmp_path: Path, name: str, **kwargs) -> dict[str, np.ndarray]:
    from ai.learners.distributed import load_learner
    from ai.learners.train import TrainSetup, train

    train(TrainSetup(out=tmp_path / name, eval_matches=0, **kwargs))
    return load_learner(tmp_path / name / "team.npz").weights


def test_one_soccer_lane_on_the_kernel_path_equals_the_loop(tmp_path, monkeypatch):
    """Soccer CGRL against `aggressive` takes the batched path (features, opponent, selection and
    SARSA over the batch), and with one lane it trains exactly as the per-lane loop."""
    from ai.learners import batched, batched_soccer

    calls = {"kernel": 0, "sample": 0, "alone": 0, "opponent": 0, "sarsa": 0}

    def counted(module, name, key):
        function = getattr(module, name)

        def wrapper(*args, **kwargs):
            calls[key] += 1
            return function(*args, **kwargs)
        monkeypatch.setattr(module, name, wrapper)

    counted(batched_soccer, "exact_batch", "kernel")
    counted(batched_soccer, "sample_batch", "sample")
    counted(batched, "_choose_lane", "alone")
    counted(batched_soccer, "aggressive_actions", "opponent")
    counted(batched.BatchedTrainer, "_learn_soccer", "sarsa")
    common = dict(game="soccer", scenario="4v4", learner="cgrl", opponent="aggressive", episodes=3, seed=4,
                  max_ticks=150)
    per_lane = _weights(tmp_path, "loop", **common)
    assert calls == {"kernel": 0, "sample": 0, "alone": 0, "opponent": 0, "sarsa": 0}
    batched_weights = _weights(tmp_path, "batched", envs=1, **common)
    assert per_lane.keys() == batched_weights.keys()
    for key in per_lane:
        assert np.array_equal(per_lane[key], batched_weights[key]), key
    assert any(np.abs(w).sum() > 0 for w in per_lane.values()), "the run learned nothing: the test compares zeros"
    assert (tmp_path / "loop" / "episodes.csv").read_text() == (tmp_path / "batched" / "episodes.csv").read_text()
    assert calls["kernel"] > 300 and calls["sample"] > 30 and calls["opponent"] > 300 and calls["sarsa"] > 300, calls


def test_several_soccer_lanes_are_a_function_of_seed_and_lane_count(tmp_path):
    common = dict(game="soccer", scenario="4v4", learner="cgrl", opponent="aggressive", episodes=5, seed=3, envs=3,
                  eval_every=5, max_ticks=100)
    first = _weights(tmp_path, "first", **common)
    second = _weights(tmp_path, "second", **common)
    assert all(np.array_equal(first[k], second[k]) for k in first)
    other = _weights(tmp_path, "two_lanes", **{**common, "envs": 2})
    assert any(not np.array_equal(first[k], other[k]) for k in first), "the lane count changes the update order"


def test_sample_batch_equals_sample_feasible_draw_for_draw():
    """Exploration's joint actions, infeasibility and every generator's state after, against
    `problem_from` + `sample_feasible` (min-fill orders over every kind of constraint graph)."""
    outcomes = compare_sample(40)
    assert outcomes[0] > 800 and outcomes[1] > 50, outcomes


def compare_sample(rounds: int) -> dict[int, int]:
    """`sample_batch` against `sample_feasible` on `rounds` batches of 32 random problems: the outcomes."""
    from ai.learners.batched_soccer import COMPLETE_EDGES, INFEASIBLE, MORE_WORDS, SOLVED, sample_batch
    from ai.learners.domain import ConstraintInstance
    from ai.learners.linear import problem_from
    from ai.learners.selection import sample_feasible

    g = np.random.default_rng(12)
    outcomes = {SOLVED: 0, INFEASIBLE: 0, MORE_WORDS: 0}
    for round_ in range(rounds):
        lanes = 32
        masks, q_unary, q_pair, on, tables = _random_problems(g, lanes)
        cc, kind, agents, allowed, count = tables
        min_choices = int(g.integers(1, 3))
        rngs = [np.random.default_rng([round_, k, 1]) for k in range(lanes)]
        for k, rng in enumerate(rngs):
            if k % 2:
                rng.integers(3, dtype=np.uint32)  # a spare 32-bit half pending
        copies = [np.random.default_rng(0) for _ in range(lanes)]
        for rng, copy in zip(rngs, copies):
            copy.bit_generator.state = rng.bit_generator.state
        joints, status = sample_batch(masks, on, tables, min_choices, rngs)
        for k in range(lanes):
            active = [ConstraintInstance(int(cc[k, c]), "pair" if kind[k, c] else "unary",
                                         (int(agents[k, c, 0]), int(agents[k, c, 1])) if kind[k, c] else
                                         (int(agents[k, c, 0]),), allowed[k, c] if kind[k, c] else allowed[k, c, 0])
                      for c in range(int(count[k])) if on[k, cc[k, c]]]
            problem = problem_from(masks[k], q_unary[k], COMPLETE_EDGES, q_pair[k], active, min_choices)
            before = copies[k].bit_generator.state
            expected = sample_feasible(problem, copies[k])
            outcomes[int(status[k])] += 1
            if status[k] == MORE_WORDS:
                copies[k].bit_generator.state = before
            else:
                assert (status[k] == INFEASIBLE) == (expected is None), (round_, k)
                if expected is not None:
                    assert np.array_equal(joints[k], expected), (round_, k, joints[k], expected)
            assert rngs[k].bit_generator.state == copies[k].bit_generator.state, (round_, k)
            assert rngs[k].random() == copies[k].random()
    return outcomes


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
