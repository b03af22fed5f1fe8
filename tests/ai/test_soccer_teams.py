"""The built-in soccer teams: legal actions, determinism, the shared geometry, and `scripted`'s strength."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from ai.registry import list_teams, make_team
from ai.soccer.tactics import EAST, SHOOT, WEST, Pitch, lane_offsets
from ai.team import MatchInfo
from arena.games import get_game
from arena.games.soccer import PASS, bresenham
from arena.match import TimeBudget
from arena.matches import play_match

SOCCER_TEAMS = ("aggressive", "defensive", "scripted")
FAST = TimeBudget(enforce=False)
G = get_game("soccer")


class Recorder:
    """A sink that keeps every event of a match."""

    def start(self, header):
        self.events = []

    def take_tick(self, record):
        self.events += record.events

    def finish(self, result):
        return None


def _team_for(name: str, scenario: str, side: int, overrides: dict | None = None):
    config = G.make_config(scenario, overrides or {})
    team = make_team(name, "soccer")
    units = tuple(G.team_units(config, side).tolist())
    team.reset(MatchInfo("soccer", G.rules_id, scenario, config, side, units, G.num_actions(config),
                         G.action_names(config)), seed=0)
    return team, config


def _state(config, cells: list[tuple[int, int]], holder: int):
    data = {"tick": 0, "x": [c[0] for c in cells], "y": [c[1] for c in cells], "ball_holder": holder,
            "score": [0, 0], "outcome": None}
    return G.state_from_data(config, data)


def test_the_soccer_teams_are_registered_with_a_docstring():
    entries = {e.name: e for e in list_teams("soccer")}
    for name in SOCCER_TEAMS + ("random",):
        assert name in entries
        assert entries[name].doc and "\n" not in entries[name].doc


@pytest.mark.parametrize("scenario", ["4v4", "8v8"])
def test_only_legal_actions_in_short_matches(scenario):
    everyone = SOCCER_TEAMS + ("random",)
    pairs = [(a, b) for a, b in itertools.product(everyone, repeat=2) if a in SOCCER_TEAMS or b in SOCCER_TEAMS]
    for a, b in pairs:
        rec = Recorder()
        result = play_match("soccer", [a, b], scenario=scenario, seed=3, budget=FAST, sinks=[rec],
                            overrides={"max_ticks": 120})
        bad = [e for e in rec.events if e["type"] in ("invalid_action", "team_fault")]
        assert not bad, (a, b, bad[:3])
        assert result["forfeit"] is None and result["ticks"] == 120


@pytest.mark.parametrize("name", SOCCER_TEAMS)
def test_same_seed_same_match(name):
    def play(seed):
        return play_match("soccer", [name, "random"], scenario="4v4", seed=seed, budget=FAST,
                          overrides={"max_ticks": 150})["final_hash"]

    assert play(5) == play(5)
    assert play(5) != play(6)


def test_scripted_beats_aggressive_and_defensive_on_both_sides():
    for scenario, opponent, seed, side in itertools.product(("4v4", "8v8"), ("aggressive", "defensive"), (0, 1), (0, 1)):
        teams = ["scripted", opponent] if side == 0 else [opponent, "scripted"]
        result = play_match("soccer", teams, scenario=scenario, seed=seed, budget=FAST)
        mine, theirs = result["score"][side], result["score"][1 - side]
        assert result["winner"] == side and mine - theirs >= 5, (scenario, opponent, seed, side, result["score"])


# -- the shared geometry -----------------------------------------------------------------------
def test_lane_offsets_follow_the_engines_line():
    for x0, y0, x1, y1 in [(0, 0, 5, 2), (3, 7, 11, 1), (6, 4, 6, 0), (9, 2, 2, 5), (1, 1, 2, 2)]:
        assert [(x0 + dx, y0 + dy) for dx, dy in lane_offsets(x1 - x0, y1 - y0)] == bresenham(x0, y0, x1, y1)[1:-1]


def test_the_canonical_frame_mirrors_team_1():
    config = G.make_config("4v4", {"kickoff_jitter": 0})
    cells = [(0, 3), (2, 2), (2, 5), (5, 3), (11, 3), (9, 2), (9, 5), (6, 3)]
    state = _state(config, cells, holder=7)
    pitch = Pitch(G.observe(state, 1))
    assert pitch.mine == [(11 - x, y) for x, y in cells[4:]]
    assert pitch.carrier == 3 and pitch.foe_carrier == -1
    assert pitch.real([EAST, WEST, SHOOT, PASS]) == [WEST, EAST, SHOOT, PASS]
    assert pitch.pass_action(3, 0) == PASS and pitch.pass_action(0, 3) == PASS + 2


# -- scripted's finishing -----------------------------------------------------------------------
@pytest.mark.parametrize("side", [0, 1])
def test_scripted_shoots_from_the_last_column_of_the_mouth(side):
    team, config = _team_for("scripted", "4v4", side, {"kickoff_jitter": 0})
    cells = [(0, 0), (0, 7), (1, 0), (11, 3), (11, 7), (10, 0), (10, 7), (6, 6)]  # team 0's carrier on x = 11
    if side == 1:
        cells = [(11 - x, y) for x, y in cells[4:]] + [(11 - x, y) for x, y in cells[:4]]
    holder = 3 if side == 0 else 7
    state = _state(config, cells, holder)
    actions = team.act(G.observe(state, side))
    assert actions[3] == SHOOT


def test_scripted_passes_to_the_open_striker_who_steps_over_the_line():
    team, config = _team_for("scripted", "4v4", 0, {"kickoff_jitter": 0})
    # Carrier A at (6, 1) pressed by b; striker D waits in the mouth on the last column with a free lane.
    cells = [(6, 1), (1, 7), (2, 6), (11, 4), (0, 0), (6, 0), (3, 5), (7, 7)]
    state = _state(config, cells, holder=0)
    actions = list(team.act(G.observe(state, 0)))
    assert actions[0] == PASS + 2  # to D, the third other teammate
    assert actions[3] == EAST  # over the goal line on the same tick
    _, events = G.step(state, np.array(actions + [0] * 4), np.random.default_rng(0))
    assert [e["type"] for e in events][:2] == ["pass", "goal"]
