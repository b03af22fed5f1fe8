"""The batched RTS features equal `RtsDomain.decide` lane by lane, on random states of random playouts."""

from __future__ import annotations


import numpy as np
import pytest

from ai.learners.batched import BatchedTrainer
from ai.learners.batched_features import RtsBatchFeatures, supports
from ai.learners.distributed import make_learner
from ai.learners.domain import Decision
from ai.learners.linear import make_domain
from ai.learners.rts_domain import RtsDomain
from arena.games import get_game
from arena.games.batch import COMPILED, random_actions
from arena.games.rts.batch import RtsBatch
from arena.testing.skips import missing
from arena.match.actions import read_only_observation
from rts_fights import step_a_fight


def _assert_same_decision(expected: Decision, got: Decision, where: str) -> None:
    for name in ("units", "mask", "unary", "edges", "pair", "top", "alive", "positions", "local_top"):
        a, b = getattr(expected, name), getattr(got, name)
        assert a.shape == b.shape and a.dtype == b.dtype, f"{where}: {name} {a.shape} {a.dtype} != {b.shape} {b.dtype}"
        assert np.array_equal(a, b), f"{where}: {name} differs"
    assert got.action_codes is None and expected.action_codes is None
    assert [(c.cc, c.kind, c.agents) for c in expected.constraints] == [(c.cc, c.kind, c.agents) for c in got.constraints], \
        f"{where}: constraints differ"
    for c, g in zip(expected.constraints, got.constraints):
        assert np.array_equal(c.allowed, g.allowed), f"{where}: constraint {c.cc} of {c.agents} allows other actions"


@pytest.mark.parametrize("scenario, library", [("10v10", "narrowing"), ("10v13_super", "v1")])
def test_batched_rts_features_equal_the_domain_lane_by_lane(scenario, library):
    game = get_game("rts")
    config = game.make_config(scenario)
    batch = RtsBatch(config, 5, seed=11, auto_reset=True)
    policy = np.random.default_rng(5)
    domains = [make_domain("rts", config, library) for _ in (0, 1)]
    features = [RtsBatchFeatures(domains[side], batch, side) for side in (0, 1)]
    compared, fights, seen = 0, 0, set()
    for tick in range(130):
        lanes = np.flatnonzero(~batch.done).tolist()
        for side in (0, 1):
            for lane, got in zip(lanes, features[side].decisions(lanes)):
                observation = read_only_observation(game.observe(batch.lane_state(lane), side))
                expected = domains[side].decide(observation)
                _assert_same_decision(expected, got, f"tick {tick}, lane {lane}, side {side}")
                compared += 1
                fights += bool(expected.unary[:, :, 18].any())  # some marine has an enemy in range
                seen |= {c.cc for c in expected.constraints}
        step_a_fight(batch, policy)
    assert compared > 1000 and fights > 100, (compared, fights)
    assert seen == set(range(len(RtsDomain.constraint_names))), f"constraints never grounded: {seen}"


def test_the_batched_features_cover_the_default_domain_only():
    config = get_game("rts").make_config("10v10")
    assert supports(make_domain("rts", config))
    assert not supports(make_domain("rts", config, aim=2))
    assert not supports(make_domain("rts", config, "random"))
    assert not supports(make_domain("soccer", get_game("soccer").make_config("4v4")))
    grown = make_domain("rts", config)
    grown.unary_names = grown.unary_names + ("a_new_feature",)
    assert not supports(grown), "a domain with a feature this module does not compute must be decided per lane"


@pytest.mark.parametrize("game_name, scenario", [("rts", "10v13"), ("soccer", "4v4")])
def test_lane_views_equal_the_games_observations(game_name, scenario):
    """What the lane-by-lane opponents (and soccer's learner) see, built from the batch's arrays."""
    from ai.learners.batched import LaneViews
    from arena.games import kit_of

    game = get_game(game_name)
    batch = kit_of(game).batch_engine()(game.make_config(scenario), 4, seed=2, auto_reset=True)
    views = LaneViews(batch)
    policy = np.random.default_rng(1)
    for tick in range(60):
        views.new_tick()
        for lane in range(batch.batch_size):
            for side in (0, 1):
                expected = game.observe(batch.lane_state(lane), side)
                got = views.observe(lane, side)
                assert expected.keys() == got.keys()
                for key, value in expected.items():
                    if isinstance(value, np.ndarray):
                        assert isinstance(got[key], np.ndarray) and got[key].dtype == value.dtype, (tick, key)
                        assert np.array_equal(got[key], value), (tick, lane, side, key)
                    else:
                        assert type(got[key]) is type(value) and got[key] == value, (tick, lane, side, key)
        batch.step(random_actions(batch, policy))


def test_every_lanes_edges_equal_the_domains_on_random_squads():
    """Grid positions tie often: the nearest teammates must be sorted exactly as the domain sorts them."""
    g = np.random.default_rng(0)
    domain = RtsDomain()
    compared = 0
    for _ in range(400):
        lanes, n = 8, 10
        alive = g.random((lanes, n)) < g.uniform(0.1, 1.0)
        px, py = g.integers(0, 30, (lanes, n)).astype(float), g.integers(0, 30, (lanes, n)).astype(float)
        grounded = g.random(lanes) < 0.9
        got = RtsBatchFeatures._all_edges(alive, px, py, grounded)
        for k in range(lanes):
            live = np.flatnonzero(alive[k])
            filler = np.zeros(len(live))
            actions = np.zeros((len(live), 9))
            want = (domain._pairs(live, px[k, live], py[k, live], actions, actions, live * 0, filler, actions, filler > 0,
                                  filler > 0, filler)[0] if grounded[k] else np.zeros((0, 2), dtype=np.int64))
            assert got[k].dtype == np.int64 and np.array_equal(got[k].reshape(-1, 2), want.reshape(-1, 2)), k
            compared += len(want)
    assert compared > 10_000


def test_the_compiled_edges_equal_the_numpy_path(monkeypatch):
    """`_lane_edges` (numba) gives `_nearest_pairs_numpy`'s edges (numpy's stable sort of each row)."""
    import ai.learners.batched_features as module

    g = np.random.default_rng(2)
    compared = 0
    for _ in range(100):
        alive = g.random((8, 10)) < g.uniform(0.1, 1.0)
        px, py = g.integers(0, 20, (8, 10)).astype(float), g.integers(0, 20, (8, 10)).astype(float)
        grounded = g.random(8) < 0.9
        monkeypatch.setattr(module, "COMPILED", True)
        compiled = RtsBatchFeatures._all_edges(alive, px, py, grounded)
        monkeypatch.setattr(module, "COMPILED", False)
        expected = RtsBatchFeatures._all_edges(alive, px, py, grounded)
        for want, have in zip(expected, compiled):
            assert want.dtype == have.dtype == np.int64 and np.array_equal(want.reshape(-1, 2), have.reshape(-1, 2))
            compared += len(want)
    assert compared > 1000


def test_the_compiled_edge_terms_equal_the_numpy_path():
    """`_fill_edge_terms` (numba) gives what `_edge_terms` (numpy, the pure path) gives, bit for bit:
    the pair features, which edges ground `keep_spacing` and `align`, and `keep_spacing`'s tables."""
    from ai.learners.batched_features import _edge_terms, _fill_edge_terms_compiled

    g = np.random.default_rng(1)
    lanes, marines, actions = 6, 10, 9
    domain = RtsDomain()
    px, py = (g.integers(0, 6, (lanes, marines)).astype(float) for _ in range(2))  # marines share cells often
    nx = np.clip(px[:, :, None] + domain.dx, 0, 5)
    ny = np.clip(py[:, :, None] + domain.dy, 0, 5)
    my_range = g.choice([3.0, 4.0], (lanes, marines))
    dn = my_range + g.choice([-1.0, 0.0, 0.5, 8.0, 10.0, 12.0], (lanes, marines))  # on every threshold
    dn_next = dn[:, :, None] + g.choice([-1.0, 0.0, 1.0], (lanes, marines, actions))
    nearest = g.integers(0, 2, (lanes, marines))
    ready, in_range, near = (g.random((lanes, marines)) < 0.5 for _ in range(3))
    pairs = np.array([(k, a, b) for k in range(lanes) for a in range(marines) for b in range(a + 1, marines)
                      if g.random() < 0.4])
    arguments = (pairs[:, 0], pairs[:, 1], pairs[:, 2], px, py, nx, ny, nearest, dn, dn_next, ready, in_range, near,
                 my_range, len(domain.pair_names))
    expected, got = _edge_terms(*arguments), _fill_edge_terms_compiled(*arguments)
    for index, (want, have) in enumerate(zip(expected, got)):
        assert want.shape == have.shape and want.dtype == have.dtype, index
        assert np.array_equal(want, have) and np.array_equal(np.signbit(want), np.signbit(have)), index
    features, spacing, aligning, spacing_allowed = expected
    assert 0 < spacing.mean() < 1 and 0 < aligning.mean() < 1 and 0 < spacing_allowed.mean() < 1
    assert 0 < (features[..., 5] != 0).mean() < 1 and features[..., 0].any() and features[:, 0, 0, 1].any()


def test_the_compiled_unary_terms_equal_the_numpy_path():
    """`_fill_unary_terms` (numba) gives what `_unary_terms` (numpy, the pure path) gives, bit for bit,
    on random fights with dead marines, dead enemies and lanes where one side is wiped out."""
    from ai.learners.batched_features import _fill_unary_terms_compiled, _unary_terms

    game = get_game("rts")
    compared = ungrounded = 0
    for scenario in ("10v10", "10v13_super"):
        config = game.make_config(scenario)
        batch = RtsBatch(config, 8, seed=4)
        domain = make_domain("rts", config)
        features = RtsBatchFeatures(domain, batch, 0)
        policy = np.random.default_rng(3)
        for tick in range(140):
            scenarios = batch.scenario
            for side in (0, 1) if tick % 4 == 0 else ():  # every fourth tick: the interpreted kernel is slow
                own, foe = np.flatnonzero(batch.unit_team == side), np.flatnonzero(batch.unit_team != side)
                arguments = (batch.x, batch.y, batch.hp, batch.cooldown, features.max_hp[scenarios],
                             features.reach[scenarios], batch.geometry[scenarios], own, foe, domain.dx, domain.dy,
                             domain.is_hold, len(domain.unary_names), len(domain.local_top_names))
                with np.errstate(invalid="ignore"):
                    expected = _unary_terms(*arguments)
                got = _fill_unary_terms_compiled(*arguments)
                grounded = expected[-1]
                assert np.array_equal(grounded, got[-1]), (scenario, tick)
                for index, (want, have) in enumerate(zip(expected, got)):
                    assert want.shape == have.shape and want.dtype == have.dtype, (scenario, tick, index)
                    # A lane without both sides alive is never read (its decision is zeros): NaN there is allowed.
                    want, have = want[grounded], have[grounded]
                    assert np.array_equal(want, have), (scenario, tick, side, index)
                    if want.dtype == np.float64:
                        assert np.array_equal(np.signbit(want), np.signbit(have)), (scenario, tick, side, index)
                compared += int(grounded.sum())
                ungrounded += int((~grounded).sum())
            step_a_fight(batch, policy)
    assert compared > 600 and ungrounded > 100, (compared, ungrounded)


def test_the_fused_pair_payoffs_equal_numpys_product_of_the_features():
    """With the pair weights, `decisions` gives the payoffs `pair @ w` of the features it did not
    build, bit for bit, and `chosen_pair` each edge's features at any action pair; the same
    constraints and decisions otherwise.  Where the kernel does not round as this machine's
    matmul, the trainer builds the pair features instead (and the fused path is never used)."""
    from ai.learners.batched_features import fused_payoffs

    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): no fused payoffs")
    if not fused_payoffs():
        learner = make_learner("cgrl")
        assert not BatchedTrainer("rts", "10v10", learner, "aggressive", 2).fused
        return
    game = get_game("rts")
    config = game.make_config("10v10")
    batch = RtsBatch(config, 8, seed=13, auto_reset=True)
    domain = make_domain("rts", config)
    built, fused = RtsBatchFeatures(domain, batch, 0, instances=False), RtsBatchFeatures(domain, batch, 0, instances=False)
    policy = np.random.default_rng(8)
    compared = 0
    for _ in range(120):
        lanes = np.flatnonzero(~batch.done).tolist()
        w = np.round(policy.normal(size=9), int(policy.integers(0, 4))) * 10.0 ** policy.integers(-3, 2)
        want, got = built.decisions(lanes), fused.decisions(lanes, pair_weights=w)
        assert built.q_pair is None and fused.q_pair is not None
        product = built.pair @ w
        assert np.array_equal(fused.q_pair, product) and np.array_equal(np.signbit(fused.q_pair), np.signbit(product))
        xs, ys = (policy.integers(0, 9, len(built.pair)) for _ in range(2))
        assert np.array_equal(fused.chosen_pair(xs, ys), built.pair[np.arange(len(xs)), xs, ys])
        for a, b in zip(built.pair_instances, fused.pair_instances):
            assert np.array_equal(a, b)
        for a, b in zip(want, got):
            assert np.array_equal(a.edges, b.edges) and np.array_equal(a.unary, b.unary) and np.isnan(b.pair).all()
        compared += len(product)
        step_a_fight(batch, policy)
    assert compared > 3000, compared


@pytest.mark.parametrize("library", ["narrowing", "v1"])
def test_the_compiled_unary_rules_equal_the_numpy_path(library, monkeypatch):
    """`_fill_unary_rules` (numba) gives `_unary_constraints`' numpy arrays: where each rule applies
    and what it allows, marine by marine, on real fights."""
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): numpy only")
    import ai.learners.batched_features as module

    game = get_game("rts")
    config = game.make_config("10v10")
    batch = RtsBatch(config, 6, seed=17, auto_reset=True)
    features = RtsBatchFeatures(make_domain("rts", config, library), batch, 0)
    policy = np.random.default_rng(9)
    applied = 0
    for _ in range(120):
        lanes = np.flatnonzero(~batch.done).tolist()
        monkeypatch.setattr(module, "COMPILED", False)
        features.decisions(lanes)
        want = features.unary_rules
        monkeypatch.setattr(module, "COMPILED", True)
        features.decisions(lanes)
        got = features.unary_rules
        assert want is not None and got is not None
        for a, b in zip(want, got):
            assert a.shape == b.shape and np.array_equal(a, b)
        applied += int(got[0].sum())
        step_a_fight(batch, policy)
    assert applied > 1000, applied


def test_the_payoff_rows_round_as_numpys_matmul_zeros_signs_included():
    if not COMPILED:
        missing("numba is not installed (the optional batch extra: pip install -e '.[batch]'): no fused payoffs")
    from ai.learners.batched_features import _payoffs

    g = np.random.default_rng(12)
    P = np.round(g.standard_normal((300, 9, 9)), 1) * 10.0 ** g.integers(-4, 5, (300, 9, 1))
    P[:50] *= -0.0  # rows of signed zeros: numpy's product adds them to a zeroed output
    P[50:60, :, :8] = 0.0
    for w in (g.standard_normal(9), -np.abs(g.standard_normal(9)), np.zeros(9)):
        out = np.empty((300, 9))
        _payoffs(P, w, out)
        want = P @ w
        assert np.array_equal(out, want) and np.array_equal(np.signbit(out), np.signbit(want))


def test_the_distance_table_gives_numpys_hypot_of_every_integer_offset():
    """`_hypot_cells` (the kernels' distances between cells) is ``np.hypot`` to the bit for integer
    offsets of either sign, inside the table and past it (where it takes hypot itself); the
    kernels called from Python (``ARENA_BATCH_PURE=1``) and compiled alike."""
    from ai.learners.batched_features import HYPOT_CELLS, HYPOT_TABLE, _hypot_cells

    if COMPILED:
        import numba

        @numba.njit
        def lookups(gx, gy, out):
            for m in range(len(gx)):
                out[m] = _hypot_cells(HYPOT_TABLE, gx[m], gy[m])
    else:
        def lookups(gx, gy, out):
            for m in range(len(gx)):
                out[m] = _hypot_cells(HYPOT_TABLE, gx[m], gy[m])
    g = np.random.default_rng(0)
    gx = g.integers(-HYPOT_CELLS - 40, HYPOT_CELLS + 40, 200_000).astype(np.float64)
    gy = g.integers(-HYPOT_CELLS - 40, HYPOT_CELLS + 40, 200_000).astype(np.float64)
    gx[:9], gy[:9] = [0.0, -0.0, 0.0, 3.0, -3.0, HYPOT_CELLS - 1, -HYPOT_CELLS, 4095.0, -1.0], [-0.0, 0.0, 0.0, -4.0, 4.0, 0.0, 1.0, 4095.0, -1.0]
    out = np.empty(len(gx))
    lookups(gx, gy, out)
    want = np.hypot(gx, gy)
    assert np.array_equal(out, want) and np.array_equal(np.signbit(out), np.signbit(want))
    assert (np.abs(gx) >= HYPOT_CELLS).sum() > 1000  # the fallback was taken too
