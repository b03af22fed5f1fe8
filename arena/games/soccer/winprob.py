"""The soccer's win-probability kit: the numbers `arena.winprob` reads from a match.

`MatchTracker` folds a match tick by tick (each tick's state and events) and describes the newest
state for the fitted model, from team 0's side: what `features(state)` reads from the state alone
(below), and the evidence of strength that the score does not show yet, folded over the ticks so
far: the share of possession, the territory (the ball's mean position), shots, ticks and entries
in shooting range, tackles won, passes, steals and interceptions, as team 0's lead in each, each
also scaled by the time left (evidence counts for more the more match there is to play), the
goal rate of both teams, and how each team plays (how many of its players move a tick, their
mean distance to the ball), which tells the built-in teams apart within a few ticks.

`features(state)` is the state's part, from team 0's side: the goal
difference, the time gone and their product (what the baseline sees too), the log-odds of a
Poisson model of the rest of the match at each team's goal rate so far, who holds the ball,
whether the holder could shoot now and how close it is to the goal it attacks, and how many
players of each team stand goal-side of the ball.  `baseline_features(state)` is only the goal
difference and the time, for the baseline the model must beat.  A model file records the feature
names, so changing them means refitting.

Features were chosen on matches held out from the fit (docs/winprob.md).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from arena.games.base import Event
from arena.games.soccer.config import SoccerConfig
from arena.games.soccer.rules import SoccerState

GAME = "soccer"
MODEL = "boosted"
"""The kind of model `arena.winprob.fit` fits over `FEATURES` (the baseline is always logistic)."""
STATE_FEATURES = (
    "goal_diff", "time_gone", "goal_diff_x_time", "poisson_logit", "holder_side", "holder_can_shoot",
    "holder_side_x_near_goal", "goal_side_defenders_0", "goal_side_defenders_1",
)
_EVIDENCE = ("possession", "territory", "shots", "in_range_ticks", "in_range_entries", "tackles_won", "passes",
             "steals")
_STYLE = ("moved_diff", "moved_0", "moved_1", "ball_distance_diff", "ball_distance_0", "ball_distance_1")
FEATURES = (STATE_FEATURES + _EVIDENCE + tuple(f"{name}_x_left" for name in _EVIDENCE) + ("goal_rate_total",)
            + _STYLE)
BASELINE_FEATURES = ("goal_diff", "time_gone", "goal_diff_x_time")
PRIOR_GOALS = 1.0
PRIOR_TIME = 0.1
"""The goal rates are (goals + PRIOR_GOALS) / (time gone + PRIOR_TIME), in goals per match: a
prior of 10 goals a match, worth a tenth of a match of evidence."""


def poisson_expected_score(goals: tuple[float, float], time_gone: float) -> float:
    """Team 0's expected score if each team goes on scoring at the rate it has so far.

    The rest of the match's goal difference is taken as normal with the mean and variance of a
    difference of two Poisson counts (a Skellam), with a continuity correction: the result is
    P(win) + P(draw) / 2 for the final difference.
    """
    left = max(1.0 - time_gone, 0.0)
    rate0 = (goals[0] + PRIOR_GOALS) / (time_gone + PRIOR_TIME)
    rate1 = (goals[1] + PRIOR_GOALS) / (time_gone + PRIOR_TIME)
    mean = goals[0] - goals[1] + (rate0 - rate1) * left
    sd = math.sqrt((rate0 + rate1) * left + 1e-3)
    # P(final >= 1) + P(final == 0) / 2 = 1 - (Phi((0.5 - mean) / sd) + Phi((-0.5 - mean) / sd)) / 2
    phi_hi = 0.5 * (1.0 + math.erf((0.5 - mean) / (sd * math.sqrt(2.0))))
    phi_lo = 0.5 * (1.0 + math.erf((-0.5 - mean) / (sd * math.sqrt(2.0))))
    return 1.0 - (phi_hi + phi_lo) / 2.0


def features(state: SoccerState) -> np.ndarray:
    """The state's own features, in the order of `STATE_FEATURES` (float64)."""
    config = state.config
    st = state.static
    holder = state.ball_holder
    holder_team = st.team_list[holder]
    side = 1.0 if holder_team == 0 else -1.0
    x = state.x
    width = config.width
    bx, by = int(x[holder]), int(state.y[holder])
    # Columns from the ball to the goal line its holder attacks (1 on the last column).
    to_goal = width - bx if holder_team == 0 else bx + 1
    first, last = st.goal_rows
    can_shoot = first <= by <= last and to_goal <= config.shoot_range
    team0, team1 = st.units
    players = float(config.players)
    g0, g1 = state.score.tolist()
    diff = float(g0 - g1)
    time_gone = state.tick / config.max_ticks
    expected = min(max(poisson_expected_score((g0, g1), time_gone), 1e-4), 1 - 1e-4)
    return np.array([
        diff, time_gone, diff * time_gone, math.log(expected / (1.0 - expected)),
        side, side * float(can_shoot), side * (1.0 - to_goal / width),
        # Team 0 defends the west goal: its players west of the ball are goal-side; team 1 the east.
        float(np.count_nonzero(x[team0] < bx)) / players, float(np.count_nonzero(x[team1] > bx)) / players,
    ])


def baseline_features(state: SoccerState) -> np.ndarray:
    """The baseline's features: the goal difference and the time (`BASELINE_FEATURES`)."""
    diff = float(state.score[0] - state.score[1])
    time_gone = state.tick / state.config.max_ticks
    return np.array([diff, time_gone, diff * time_gone])


PER_MATCH = 40.0
"""Counts (shots, passes, ...) are leads per 40th of the match played so far, plus one: the
``+ 1`` damps the first ticks, where one shot is no evidence of strength yet."""


class MatchTracker:
    """Folds one match tick by tick: `add(state, events)` for its first state (no events) and
    then once per tick, in order; `features(state)` describes the newest state (`FEATURES`)."""

    def __init__(self, config: SoccerConfig):
        self.config = config
        self.previous: SoccerState | None = None
        self.ticks = 0
        self.possession = [0, 0]
        self.ball_x_sum = 0.0
        self.in_range_ticks = [0, 0]
        self.in_range_entries = [0, 0]
        self.in_range_team: int | None = None
        self.counts = {kind: [0, 0] for kind in ("shot", "tackle_won", "pass", "steal")}
        self.moved = [0.0, 0.0]
        self.ball_distance = [0.0, 0.0]

    def add(self, state: SoccerState, events: Sequence[Event]) -> None:
        """Fold one tick: its state and the events that led to it."""
        config, st = self.config, state.static
        holder = state.ball_holder
        team = st.team_list[holder]
        bx, by = int(state.x[holder]), int(state.y[holder])
        to_goal = config.width - bx if team == 0 else bx + 1
        first, last = st.goal_rows
        in_range = first <= by <= last and to_goal <= config.shoot_range
        self.ticks += 1
        self.possession[team] += 1
        self.ball_x_sum += (bx + 0.5) / config.width
        if in_range:
            self.in_range_ticks[team] += 1
            if self.in_range_team != team:
                self.in_range_entries[team] += 1
        self.in_range_team = team if in_range else None
        previous = self.previous if self.previous is not None else state
        # Team 0 is units 0..n-1, team 1 the next n: one array operation for both teams.
        n = config.players
        moved = (state.x != previous.x) | (state.y != previous.y)
        distance = np.abs(state.x - bx) + np.abs(state.y - by)
        self.moved[0] += np.count_nonzero(moved[:n]) / n
        self.moved[1] += np.count_nonzero(moved[n:]) / n
        self.ball_distance[0] += int(distance[:n].sum()) / n / config.width
        self.ball_distance[1] += int(distance[n:].sum()) / n / config.width
        self.previous = state
        counts = self.counts
        for event in events:
            kind, team_of = event.get("type"), event.get("team")
            if team_of not in (0, 1):
                continue
            side = int(team_of)
            if kind == "shot" or kind == "pass" or kind == "steal":
                counts[kind][side] += 1
            elif kind == "tackle" and event.get("success"):
                counts["tackle_won"][side] += 1
            elif kind == "interception":
                # The event names the passing team; the interceptor's team wins the ball.
                counts["steal"][1 - side] += 1

    def features(self, state: SoccerState) -> np.ndarray:
        """The model's features of the newest state added, in the order of `FEATURES` (float64)."""
        ticks = float(self.ticks)
        time_gone = state.tick / self.config.max_ticks
        left = 1.0 - time_gone
        per = ticks / PER_MATCH + 1.0
        counts = self.counts
        evidence = [
            (self.possession[0] + 5.0) / (sum(self.possession) + 10.0) - 0.5,
            (self.ball_x_sum + 2.5) / (ticks + 5.0) - 0.5,
            (counts["shot"][0] - counts["shot"][1]) / per,
            (self.in_range_ticks[0] - self.in_range_ticks[1]) / (ticks + 10.0),
            (self.in_range_entries[0] - self.in_range_entries[1]) / per,
            (counts["tackle_won"][0] - counts["tackle_won"][1]) / per,
            (counts["pass"][0] - counts["pass"][1]) / per,
            (counts["steal"][0] - counts["steal"][1]) / per,
        ]
        goals = float(state.score[0] + state.score[1])
        moved = [m / ticks for m in self.moved]
        distance = [d / ticks for d in self.ball_distance]
        folded = (evidence + [e * left for e in evidence] + [(goals + PRIOR_GOALS) / (time_gone + PRIOR_TIME)]
                  + [moved[0] - moved[1], moved[0], moved[1], distance[0] - distance[1], distance[0], distance[1]])
        return np.concatenate((features(state), np.array(folded)))
