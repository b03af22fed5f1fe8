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
    """Without numba (`ARENA_BATCH_PURE=1`) the kernel runs as plain Python: the same decisions."""
    probe = (
        "from arena.games.batch import COMPILED\n"
        "assert not COMPILED\n"
        "from tests.ai.test_batched_soccer import compare_on_random_playouts\n"
        "compared, seen = compare_on_random_playouts('4v4', 'narrowing', 3, 60, 8)\n"
        "assert compared > 300, compared\n"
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
