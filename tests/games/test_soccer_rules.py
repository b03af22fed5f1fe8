"""Hand-made scenario tests of the soccer rules (`soccer_v1`).

States are built with `state_from_data` on the 4 v 4 field (12 x 8, goal mouths on rows 2..5;
units 0..3 = A..D are team 0, attacking east; 4..7 = a..d team 1, attacking west) and stepped
with a fixed `TickRng`.  Players a test does not care about are parked in the corners.
"""

from __future__ import annotations

import numpy as np
import pytest

from arena.games import ConfigError, GameOverError, InvalidActionError, TickRng, get_game
from arena.games.soccer import PASS, SHOOT, SoccerState, bresenham
from arena.games.soccer.config import auto_formation

G = get_game("soccer_v1")
STAY, N, E, S, W = range(5)
CFG = G.make_config("4v4", {"kickoff_jitter": 0})
W_, H_ = CFG.width, CFG.height
PARKED = [(0, 0), (0, 7), (1, 0), (1, 7), (11, 0), (11, 7), (10, 0), (10, 7)]


def make(cells: dict[int, tuple[int, int]], holder: int, *, config=CFG, tick: int = 0, score=(0, 0)) -> SoccerState:
    """A state with the given units placed and the others parked."""
    n = G.num_units(config)
    spare = [c for c in PARKED if c not in cells.values()] if config is CFG else None
    pos = []
    for unit in range(n):
        if unit in cells:
            pos.append(cells[unit])
        else:
            assert spare is not None, f"place unit {unit} explicitly"
            pos.append(spare.pop(0))
    data = {"tick": tick, "x": [p[0] for p in pos], "y": [p[1] for p in pos], "ball_holder": holder,
            "score": list(score), "outcome": None}
    return G.state_from_data(config, data)


def acts(n: int = 8, **by_unit: int) -> np.ndarray:
    joint = np.zeros(n, dtype=np.int64)
    for unit, action in by_unit.items():
        joint[int(unit[1:])] = action
    return joint


def step(state, joint, seed: int = 0, *, strict: bool = False):
    return G.step(state, joint, TickRng(seed).for_tick(state.tick), strict=strict)


def pos(state, unit: int) -> tuple[int, int]:
    return int(state.x[unit]), int(state.y[unit])


def of_type(events, kind):
    return [e for e in events if e["type"] == kind]


# -- actions, masks, setup ---------------------------------------------------------------------
def test_action_counts_and_masks():
    assert G.num_actions(G.make_config("4v4")) == 9
    assert G.num_actions(G.make_config("8v8")) == 13
    state = make({}, holder=2)
    mask = G.legal_actions(state)
    assert mask.shape == (8, 9)
    assert mask[2].all()
    others = np.delete(mask, 2, axis=0)
    assert others[:, :SHOOT].all() and not others[:, SHOOT:].any()
    view = G.observe(state, 1)
    assert view["units"].tolist() == [4, 5, 6, 7]
    assert view["mask"].shape == (4, 9) and not view["mask"][:, SHOOT:].any()
    assert view["goal_rows"].tolist() == [2, 5]
    for key in ("game", "tick", "team", "width", "height", "unit_team", "x", "y", "ball_holder", "score", "done"):
        assert key in view
    assert "units" not in G.observe(state, None)


def test_initial_state_is_seeded_and_sound():
    config = G.make_config("4v4")
    kickers = set()
    for seed in range(40):
        state = G.initial_state(config, seed)
        assert G.state_hash(state) == G.state_hash(G.initial_state(config, seed))
        xs, ys = state.x.tolist(), state.y.tolist()
        assert len(set(zip(xs, ys))) == 8
        assert all(x < 6 for x in xs[:4]) and all(x >= 6 for x in xs[4:])
        team = state.ball_holder // 4
        kickers.add(team)
        # The ball is with the kicking team's most central player (ties: lowest id).
        central = min(range(4 * team, 4 * team + 4), key=lambda u: ((2 * xs[u] - 11) ** 2 + (2 * ys[u] - 7) ** 2, u))
        assert state.ball_holder == central
    assert kickers == {0, 1}  # the coin flip
    assert len({G.state_hash(G.initial_state(config, s)) for s in range(40)}) > 30


# -- movement ----------------------------------------------------------------------------------
def test_two_players_into_one_cell():
    # B (1) at (3,3) steps E and a (4) at (5,3) steps W: both want (4,3); the random order decides.
    state = make({0: (0, 3), 1: (3, 3), 4: (5, 3)}, holder=0)
    winners = set()
    for seed in range(30):
        new, events = step(state, acts(u1=E, u4=W), seed)
        order = TickRng(seed).for_tick(0).permutation(2).tolist()  # movers in id order: [1, 4]
        first = [1, 4][order[0]]
        assert pos(new, first) == (4, 3)
        other = 4 if first == 1 else 1
        assert pos(new, other) == pos(state, other)
        assert not events  # nobody carries the ball there: no tackle, no steal
        winners.add(first)
    assert winners == {1, 4}


def test_blocked_and_off_field_moves_fail():
    state = make({0: (5, 5), 1: (4, 3), 2: (5, 3), 5: (11, 2), 6: (6, 0)}, holder=0)
    new, events = step(state, acts(u1=E, u5=E, u6=N), 3)
    assert pos(new, 1) == (4, 3)  # into a teammate who stays
    assert pos(new, 5) == (11, 2)  # off the east edge, not carrying
    assert pos(new, 6) == (6, 0)  # off the north edge
    assert not events
    # Following a teammate who moves away first works when the order allows it.
    moved = {pos(step(state, acts(u1=E, u2=E), seed)[0], 1) for seed in range(20)}
    assert moved == {(4, 3), (5, 3)}


def test_carrier_stepping_into_an_opponent_loses_the_ball():
    state = make({0: (5, 3), 4: (6, 3)}, holder=0)
    new, events = step(state, acts(u0=E), 1)
    assert new.ball_holder == 4
    assert pos(new, 0) == (5, 3) and pos(new, 4) == (6, 3)
    assert events == [{"type": "steal", "unit": 4, "team": 1, "from": 0}]
    # Into a teammate: just a failed step.
    state = make({0: (5, 3), 1: (6, 3)}, holder=0)
    new, events = step(state, acts(u0=E), 1)
    assert new.ball_holder == 0 and pos(new, 0) == (5, 3) and not events


def test_tackle_succeeds_about_half_the_time():
    state = make({0: (5, 3), 4: (6, 3)}, holder=0)
    wins = 0
    rng = TickRng(11)
    trials = 1000
    for t in range(trials):
        new, events = G.step(state, acts(u4=W), rng.for_tick(t))
        (tackle,) = of_type(events, "tackle")
        assert tackle["unit"] == 4 and tackle["team"] == 1 and tackle["target"] == 0
        assert pos(new, 4) == (6, 3) and pos(new, 0) == (5, 3)
        assert new.ball_holder == (4 if tackle["success"] else 0)
        wins += tackle["success"]
    assert abs(wins / trials - 0.5) < 0.06
    for p, expected in ((0.0, 0), (1.0, 4)):
        config = G.make_config("4v4", {"kickoff_jitter": 0, "tackle_p": p})
        state = G.state_from_data(config, G.state_to_data(make({0: (5, 3), 4: (6, 3)}, holder=0)))
        assert {step(state, acts(u4=W), seed)[0].ball_holder for seed in range(20)} == {expected}


def test_teammate_stepping_into_the_carrier_does_not_tackle():
    state = make({0: (5, 3), 1: (4, 3)}, holder=0)
    new, events = step(state, acts(u1=E))
    assert new.ball_holder == 0 and not events


# -- passes ------------------------------------------------------------------------------------
def test_bresenham_line():
    assert bresenham(0, 0, 4, 2) == [(0, 0), (1, 1), (2, 1), (3, 2), (4, 2)]
    assert bresenham(4, 2, 4, 2) == [(4, 2)]
    # Mirroring the endpoints mirrors the line (the left-right symmetry of the rules).
    line = bresenham(1, 6, 9, 1)
    assert bresenham(W_ - 1 - 1, 6, W_ - 1 - 9, 1) == [(W_ - 1 - x, y) for x, y in line]


def test_pass_completed_and_received_on_the_run():
    # A (0) passes to B (1): B is A's first other teammate, so the action is PASS + 0.
    state = make({0: (2, 2), 1: (6, 2), 4: (4, 3), 5: (4, 1)}, holder=0)  # opponents beside the lane
    new, events = step(state, acts(u0=PASS + 0))
    assert new.ball_holder == 1 and events == [{"type": "pass", "unit": 0, "team": 0, "to": 1}]
    assert pos(new, 0) == (2, 2)
    # The receiver may dribble on the same tick.
    new, _ = step(state, acts(u0=PASS + 0, u1=E))
    assert new.ball_holder == 1 and pos(new, 1) == (7, 2)
    # PASS + 2 from C (2) goes to D (3): C's other teammates are A, B, D.
    state = make({2: (3, 6), 3: (8, 6)}, holder=2)
    new, events = step(state, acts(u2=PASS + 2))
    assert new.ball_holder == 3 and events[0]["to"] == 3


def test_pass_intercepted_on_the_bresenham_line():
    # From (0,0) to (4,2) the line crosses (1,1), (2,1), (3,2).
    base = {0: (0, 0), 1: (4, 2)}
    new, events = step(make({**base, 5: (2, 1)}, holder=0), acts(u0=PASS + 0))
    assert new.ball_holder == 5
    assert events == [{"type": "interception", "unit": 0, "team": 0, "to": 1, "by": 5}]
    # Off the line (2,2) does not intercept; nor does a teammate on it.
    new, events = step(make({**base, 5: (2, 2), 2: (1, 1)}, holder=0), acts(u0=PASS + 0))
    assert new.ball_holder == 1 and events[0]["type"] == "pass"
    # Two opponents on the line: the first along the walk from the passer wins the ball.
    new, _ = step(make({**base, 6: (3, 2), 7: (1, 1)}, holder=0), acts(u0=PASS + 0))
    assert new.ball_holder == 7
    # The interception uses the positions at the tick's start: a defender stepping in is too late.
    new, _ = step(make({**base, 5: (2, 0)}, holder=0), acts(u0=PASS + 0, u5=S))
    assert new.ball_holder == 1 and pos(new, 5) == (2, 1)


def test_passer_does_not_move():
    state = make({0: (2, 2), 1: (6, 2)}, holder=0)
    new, _ = step(state, acts(u0=PASS + 0))
    assert pos(new, 0) == (2, 2)


# -- shots -------------------------------------------------------------------------------------
def test_shot_blocked_by_the_nearest_opponent_on_the_row():
    state = make({0: (6, 3), 1: (7, 3), 4: (9, 3), 5: (8, 3), 6: (4, 3)}, holder=0)
    new, events = step(state, acts(u0=SHOOT))
    assert new.ball_holder == 5
    assert events == [{"type": "shot", "unit": 0, "team": 0, "distance": 6, "result": "blocked", "by": 5}]


def test_shot_scores_with_the_documented_probability():
    rng = TickRng(5)
    trials = 600
    for d in (1, 2, 3, 4):
        state = make({0: (W_ - d, 3), 4: (11, 2), 5: (10, 4), 6: (11, 5)}, holder=0)  # mouth row, lane clear
        goals = 0
        for t in range(trials):
            new, events = G.step(state, acts(u0=SHOOT), rng.for_tick(t))
            shot = events[0]
            assert shot["distance"] == d
            if shot["result"] == "goal":
                goals += 1
                assert new.score.tolist() == [1, 0] and events[1]["type"] == "goal"
            else:
                assert shot["result"] == "miss"
                # The defender nearest the goal centre (11.5, 3.5): (11,2) and (11,5) tie, lowest id.
                assert shot["by"] == 4 and new.ball_holder == 4
        expected = 1 - (d - 1) / CFG.shoot_range
        assert abs(goals / trials - expected) < 0.06, (d, goals / trials, expected)


def test_shot_out_of_range_goes_to_the_defender_nearest_the_goal_centre():
    defenders = {4: (10, 0), 5: (9, 3), 6: (11, 7), 7: (6, 6)}
    # Too far (d = 5).
    new, events = step(make({0: (7, 2), **defenders}, holder=0), acts(u0=SHOOT))
    assert events == [{"type": "shot", "unit": 0, "team": 0, "distance": 5, "result": "out_of_range", "by": 5}]
    assert new.ball_holder == 5
    # Close but outside the mouth rows.
    new, events = step(make({0: (11, 1), **defenders}, holder=0), acts(u0=SHOOT))
    assert events[0]["result"] == "out_of_range" and events[0]["distance"] == 1 and new.ball_holder == 5
    # Team 1 shoots west: the west goal's centre is (-0.5, 3.5).
    state = make({4: (6, 4), 0: (0, 0), 1: (2, 3), 2: (1, 7), 3: (5, 5)}, holder=4)
    new, events = step(state, acts(u4=SHOOT))
    assert events[0] == {"type": "shot", "unit": 4, "team": 1, "distance": 7, "result": "out_of_range", "by": 1}


def test_shooter_does_not_move_and_a_shot_goal_stops_the_tick():
    state = make({0: (11, 3), 1: (5, 5), 4: (9, 1)}, holder=0)
    new, events = step(state, acts(u0=SHOOT, u1=E, u4=S))
    assert [e["type"] for e in events] == ["shot", "goal", "kickoff"]
    assert events[1] == {"type": "goal", "team": 0, "unit": 0, "how": "shot"}


# -- goals and kick-offs -----------------------------------------------------------------------
def formation_cells(config=CFG):
    cells = auto_formation(config)
    return cells + [(config.width - 1 - x, y) for x, y in cells]


def test_dribble_goal_and_kickoff_to_the_conceding_team():
    state = make({0: (11, 3)}, holder=0)
    new, events = step(state, acts(u0=E))
    assert new.score.tolist() == [1, 0]
    assert events[0] == {"type": "goal", "team": 0, "unit": 0, "how": "dribble"}
    kickoff = events[1]
    assert kickoff["type"] == "kickoff" and kickoff["team"] == 1
    assert list(zip(new.x.tolist(), new.y.tolist())) == formation_cells()
    assert new.ball_holder == kickoff["unit"] == 7  # team 1's most central player, (7, 3)
    assert G.rewards(state, new, events).tolist() == [1.0, -1.0]
    assert G.local_rewards(state, new, events).tolist() == [1.0] * 4 + [-1.0] * 4
    # Team 1 scores west; team 0 kicks off.
    new, events = step(make({4: (0, 4)}, holder=4), acts(u4=W))
    assert new.score.tolist() == [0, 1] and events[1]["team"] == 0 and new.ball_holder == 3
    assert G.rewards(state, new, events).tolist() == [-1.0, 1.0]


def test_no_goal_outside_the_mouth_or_into_the_own_goal():
    for cell, action in (((11, 1), E), ((11, 6), E), ((0, 3), W)):
        state = make({0: cell}, holder=0)
        new, events = step(state, acts(u0=action))
        assert not events and pos(new, 0) == cell and new.score.tolist() == [0, 0]
        assert G.rewards(state, new, events).tolist() == [0.0, 0.0]


def test_kickoff_jitter_stays_in_the_own_half():
    config = G.make_config("4v4")  # kickoff_jitter 1
    state = G.state_from_data(config, G.state_to_data(make({0: (11, 3)}, holder=0)))
    formation = formation_cells(config)
    seen = set()
    for seed in range(30):
        new, events = step(state, acts(u0=E), seed)
        cells = list(zip(new.x.tolist(), new.y.tolist()))
        assert len(set(cells)) == 8
        for unit, ((x, y), (fx, fy)) in enumerate(zip(cells, formation)):
            assert abs(x - fx) <= 1 and abs(y - fy) <= 1
            assert (x < 6) if unit < 4 else (x >= 6)
        assert new.ball_holder >= 4 and events[-1] == {"type": "kickoff", "team": 1, "unit": new.ball_holder}
        seen.add(tuple(cells))
    assert len(seen) > 20


# -- the end ------------------------------------------------------------------------------------
def test_max_ticks_ends_the_game_and_a_finished_game_refuses_to_step():
    state = make({0: (5, 3)}, holder=0, tick=CFG.max_ticks - 1, score=(2, 1))
    new, events = step(state, acts())
    assert G.is_terminal(new)
    assert G.outcome(new).to_data() == {"winner": 0, "score": [2, 1], "reason": "max_ticks"}
    assert events[-1] == {"type": "game_over", "winner": 0, "score": [2, 1], "reason": "max_ticks", "holder_team": 0}
    assert G.legal_actions(new)[:, 1:].sum() == 0 and G.legal_actions(new)[:, 0].all()
    with pytest.raises(GameOverError):
        step(new, acts())
    # A draw.
    new, _ = step(make({0: (5, 3)}, holder=0, tick=CFG.max_ticks - 1, score=(1, 1)), acts())
    assert G.outcome(new).winner is None


def test_end_on_goal():
    config = G.make_config("4v4", {"end_on_goal": True, "kickoff_jitter": 0})
    state = G.state_from_data(config, G.state_to_data(make({4: (0, 2)}, holder=4)))
    new, events = step(state, acts(u4=W))
    assert G.outcome(new).to_data() == {"winner": 1, "score": [0, 1], "reason": "goal"}
    assert [e["type"] for e in events] == ["goal", "game_over"]
    assert pos(new, 4) == (0, 2) and new.ball_holder == 4  # no kick-off: the scorer keeps the ball
    with pytest.raises(GameOverError):
        step(new, acts())


# -- invalid actions ----------------------------------------------------------------------------
def test_shot_by_a_non_carrier_is_a_noop_or_raises_when_strict():
    state = make({0: (5, 3), 1: (11, 3)}, holder=0)
    new, events = step(state, acts(u1=SHOOT, u0=E))
    assert events[0] == {"type": "invalid_action", "unit": 1, "action": SHOOT, "reason": "only the ball carrier may shoot or pass"}
    assert new.score.tolist() == [0, 0] and pos(new, 1) == (11, 3) and pos(new, 0) == (6, 3)
    with pytest.raises(InvalidActionError):
        step(state, acts(u1=SHOOT), strict=True)
    new, events = step(state, acts(u2=99))
    assert events[0]["reason"] == "action out of range"
    with pytest.raises(InvalidActionError):
        step(state, np.zeros(7, dtype=np.int64))


# -- configs and data ---------------------------------------------------------------------------
@pytest.mark.parametrize(
    "overrides, field",
    [
        ({"players": 25}, "players"),  # 24 cells in a 6 x 4 half
        ({"height": 4, "goal_width": 5}, "goal_width"),
        ({"tackle_p": -0.1}, "tackle_p"),
        ({"tackle_p": 1.5}, "tackle_p"),
        ({"shoot_range": 0}, "shoot_range"),
        ({"kick_off": 1}, "kick_off"),
        ({"end_on_goal": 1}, "end_on_goal"),
        ({"formation": [[0, 0]]}, "formation"),
        ({"formation": [[0, 0], [1, 1], [6, 2], [2, 2]]}, "formation[2]"),
        ({"formation": [[0, 0], [1, 1], [1, 1], [2, 2]]}, "formation[2]"),
    ],
)
def test_config_errors_name_the_field(overrides, field):
    if field == "players":
        overrides = {**overrides, "height": 4}
    with pytest.raises(ConfigError) as info:
        G.make_config("4v4", overrides)
    assert info.value.field == field


def test_explicit_formation_is_used_and_mirrored():
    config = G.make_config("4v4", {"formation": [[0, 3], [3, 1], [3, 6], [5, 4]], "kickoff_jitter": 0})
    state = G.initial_state(config, 1)
    assert list(zip(state.x.tolist(), state.y.tolist())) == [
        (0, 3), (3, 1), (3, 6), (5, 4), (11, 3), (8, 1), (8, 6), (6, 4)]
    assert state.ball_holder in (3, 7)


def test_state_data_round_trip_and_errors():
    state = G.initial_state(G.make_config("8v8"), 4)
    config = state.config
    data = G.state_to_data(state)
    again = G.state_from_data(config, data)
    assert G.state_hash(again) == G.state_hash(state) and G.state_to_data(again) == data
    assert G.state_hash(G.initial_state(G.make_config("8v8", {"max_ticks": 401}), 4)) != G.state_hash(state)

    def broken(**changes):
        with pytest.raises(ConfigError) as info:
            G.state_from_data(config, {**data, **changes})
        return info.value.field

    assert broken(x=[data["x"][1]] + data["x"][1:], y=[data["y"][1]] + data["y"][1:]) == "state"  # shared cell
    assert broken(ball_holder=16) == "state.ball_holder"
    assert broken(ball_holder=-1) == "state.ball_holder"
    assert broken(x=data["x"][:-1]) == "state.x"
    assert broken(x=[1.5] + data["x"][1:]) == "state.x"
    assert broken(y=[10] + data["y"][1:]) == "state"
    assert broken(score=[0, -1]) == "state.score"
    assert broken(tick=401) == "state.tick"
    assert broken(bogus=1) == "state.bogus"
    assert broken(outcome={"winner": 1, "score": [0, 0], "reason": "max_ticks"}) == "state.outcome.winner"
    with pytest.raises(ConfigError):
        G.state_from_data(config, {k: v for k, v in data.items() if k != "y"})


def test_render_text_is_a_readable_deterministic_board():
    state = make({0: (0, 3), 1: (4, 4), 2: (2, 6), 3: (5, 3), 4: (11, 4), 5: (7, 2), 6: (8, 0), 7: (6, 3)}, holder=3,
                 tick=7, score=(1, 2))
    expected = """\
soccer_v1 tick 7/400  score 1-2  ball D (unit 3, team 0)
A-D team 0 (attacks east), a-d team 1 (attacks west), * ball, # goal mouth
+------------------------+
|. . . . . . . . c . . . |
|. . . . . . . . . . . . |
#. . . . . . . b . . . . #
#A . . . . D*d . . . . . #
#. . . . B . . . . . . a #
#. . . . . . . . . . . . #
|. . C . . . . . . . . . |
|. . . . . . . . . . . . |
+------------------------+
"""
    assert G.render_text(state) == expected


# -- statistics -----------------------------------------------------------------------------------
def random_game(config, seed: int, ticks: int | None = None):
    """Play uniformly random legal actions; yields (prev, state, events, joint) per tick."""
    rng = np.random.default_rng(seed)
    tick_rng = TickRng(seed)
    state = G.initial_state(config, seed)
    n, k = G.num_units(config), G.num_actions(config)
    while not G.is_terminal(state) and (ticks is None or state.tick < ticks):
        joint = rng.integers(0, SHOOT, n)
        joint[state.ball_holder] = rng.integers(0, k)
        new, events = G.step(state, joint, tick_rng.for_tick(state.tick))
        yield state, new, events, joint
        state = new


def test_statistics_count_possession_and_events():
    config = G.make_config("4v4", {"max_ticks": 300})
    for seed in range(3):
        stats = None
        holders = [0, 0]
        goals = [0, 0]
        for _, state, events, _ in random_game(config, seed):
            stats = G.statistics(events, stats)
            holders[state.ball_holder // 4] += 1
            goals = state.score.tolist()
        assert stats["possession"] == holders and sum(holders) == 300
        assert stats["goals"] == goals
        assert "_ball_team" not in stats and "_pending" not in stats
        assert sum(stats["shots"]) > 0 and sum(stats["passes"]) > 0 and sum(stats["tackles"]) > 0
        assert all(won <= tried for won, tried in zip(stats["tackles_won"], stats["tackles"]))
    # Nothing happens to the ball at all: game_over still tells who had it.
    config = G.make_config("4v4", {"max_ticks": 5})
    state, stats = G.initial_state(config, 2), None
    while not G.is_terminal(state):
        state, events = step(state, acts())
        stats = G.statistics(events, stats)
    assert stats["possession"][state.ball_holder // 4] == 5


def test_replay_is_deterministic_and_ticks_resimulate_alone():
    config = G.make_config("8v8", {"max_ticks": 120})
    played = list(random_game(config, 9))
    first = [(G.state_hash(new), events) for _, new, events, _ in played]
    second = [(G.state_hash(new), events) for _, new, events, _ in random_game(config, 9)]
    assert first == second and len(first) == 120
    before = [G.state_hash(prev) for prev, _, _, _ in played]
    for prev, new, events, joint in played[::7]:
        # Rebuilt from plain data, with a fresh TickRng: the same tick again.
        again, again_events = G.step(G.state_from_data(config, G.state_to_data(prev)), joint, TickRng(9).for_tick(prev.tick))
        assert G.state_hash(again) == G.state_hash(new) and again_events == events
    assert before == [G.state_hash(prev) for prev, _, _, _ in played]  # stepping never mutates a state


# -- mirror symmetry ----------------------------------------------------------------------------
# The mirror maps x -> W-1-x and swaps the teams: unit i of team 0 becomes unit i+n of team 1
# and back, actions E <-> W, PASS + j stays PASS + j (the j-th other teammate maps to the j-th).
# The rules are symmetric, but the random move order is a permutation of the movers in id order,
# and the team swap does not keep the id order of movers from both teams.  The swap keeps the
# order within a team, so with all movers in one team the same generator gives the mirrored
# order; shot and tackle draws then come in the same sequence.  Kick-off jitter draws in id
# order too, so the test runs with kickoff_jitter = 0.  Movers of both teams are covered by
# hand-made moves that cannot conflict.
ID_KEYS = ("unit", "to", "by", "target", "from")


def mirror_state(state):
    config = state.config
    n = config.players
    data = G.state_to_data(state)

    def swap(values):
        return values[n:] + values[:n]

    outcome = data["outcome"]
    if outcome is not None:
        outcome = {"winner": None if outcome["winner"] is None else 1 - outcome["winner"],
                   "score": outcome["score"][::-1], "reason": outcome["reason"]}
    return G.state_from_data(config, {
        "tick": data["tick"], "x": swap([config.width - 1 - x for x in data["x"]]), "y": swap(data["y"]),
        "ball_holder": (data["ball_holder"] + n) % (2 * n), "score": data["score"][::-1], "outcome": outcome,
    })


def mirror_actions(joint, n):
    flipped = [{E: W, W: E}.get(a, a) for a in joint.tolist()]
    return np.array(flipped[n:] + flipped[:n], dtype=np.int64)


def mirror_event(event, n):
    out = dict(event)
    for key in ID_KEYS:
        if out.get(key) is not None:
            out[key] = (out[key] + n) % (2 * n)
    for key in ("team", "holder_team", "winner"):
        if out.get(key) is not None:
            out[key] = 1 - out[key]
    if "score" in out:
        out["score"] = out["score"][::-1]
    return out


def check_mirror(state, joint, seed):
    n = state.config.players
    new, events = step(state, joint, seed)
    mirrored, mirrored_events = step(mirror_state(state), mirror_actions(joint, n), seed)
    assert G.state_to_data(mirrored) == G.state_to_data(mirror_state(new))
    assert mirrored_events == [mirror_event(e, n) for e in events]
    return events


@pytest.mark.parametrize("scenario", ["4v4", "8v8"])
def test_mirror_symmetry(scenario):
    config = G.make_config(scenario, {"kickoff_jitter": 0, "max_ticks": 50})
    n, width, height = config.players, config.width, config.height
    rng = np.random.default_rng(12)
    kinds = set()
    for trial in range(300):
        # A crowded random state: all players within five columns (half the time at an edge, for
        # goals), so that lanes and cells collide.
        start = rng.integers(0, width - 4) if trial % 2 else (width - 5) * (trial % 4 // 2)
        cols = start + np.arange(5)
        cells = [(int(c), int(r)) for c in cols for r in range(height)]
        picks = rng.choice(len(cells), size=2 * n, replace=False)
        holder = int(rng.integers(2 * n))
        data = {"tick": int(rng.integers(50)), "x": [cells[p][0] for p in picks], "y": [cells[p][1] for p in picks],
                "ball_holder": holder, "score": [int(v) for v in rng.integers(0, 3, 2)], "outcome": None}
        state = G.state_from_data(config, data)
        moving = int(rng.integers(2))
        joint = np.zeros(2 * n, dtype=np.int64)
        for unit in range(2 * n):
            if unit // n == moving:
                joint[unit] = rng.integers(0, SHOOT)
        if holder // n == moving or rng.random() < 0.7:
            joint[holder] = rng.integers(SHOOT if holder // n != moving else 0, G.num_actions(config))
        events = check_mirror(state, joint, seed=trial)
        kinds |= {e["type"] for e in events}
    assert {"pass", "interception", "shot", "goal", "kickoff", "tackle", "steal", "game_over"} <= kinds
    # Movers of both teams whose steps cannot interact.
    state = make({0: (3, 3), 4: (8, 5), 1: (2, 6), 5: (9, 1)}, holder=0)
    check_mirror(state, acts(u0=E, u4=W, u1=N, u5=S), seed=4)
