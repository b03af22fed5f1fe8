"""The soccer's win-probability kit: the numbers `arena.winprob` reads from a match.

`features(state)` describes a state from team 0's side: the goal difference, the time gone and
their product (what the baseline sees too), the log-odds of a Poisson model of the rest of the
match at each team's goal rate so far, who holds the ball, whether the holder could shoot now and
how close it is to the goal it attacks, and how many players of each team stand goal-side of the
ball.  The model also reads a team prior (`TEAM_PRIOR`): the two teams' Bradley-Terry ratings,
fitted on the training matches by the specs their headers name, as their difference and that
times the time left.  `baseline_features(state)` is only the goal difference and the time, for
the baseline the model must beat.  A model file records the feature names, so changing them means
refitting.

Features were chosen on matches held out from the fit (docs/winprob.md): the match's evidence
folded tick by tick (possession, territory, shots, tackles, styles of play) and features of the
next few ticks (open shot lanes, players ahead of the ball, time since the last goal) scored
no better than these once the prior names the teams.
"""

from __future__ import annotations

import math

import numpy as np

from arena.games.soccer.rules import SoccerState

GAME = "soccer"
MODEL = "boosted"
"""The kind of model `arena.winprob.fit` fits over `FEATURES` (the baseline is always logistic)."""
TEAM_PRIOR = True
"""The model also reads a team prior (`arena.winprob.TeamPrior`): who the two teams are, as the
match's header names them, says most of what the first goals will say (docs/winprob.md)."""
FEATURES = (
    "goal_diff", "time_gone", "goal_diff_x_time", "poisson_logit", "holder_side", "holder_can_shoot",
    "holder_side_x_near_goal", "goal_side_defenders_0", "goal_side_defenders_1",
)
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
    """The state's features, in the order of `FEATURES` (float64)."""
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
