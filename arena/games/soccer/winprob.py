"""The soccer's win-probability kit: the numbers `arena.winprob` reads from a state.

`features(state)` describes a state for the fitted model, from team 0's side: the goal
difference (also scaled by the time gone, since a lead counts for more the less time is left to
answer it), who has the ball and how close it is to the goal its holder attacks, whether the
holder could shoot now, how many defenders stand goal-side of the ball, where the teams stand,
and the time.  `baseline_features(state)` is only the goal difference and the time, for the
baseline the model must beat.  A model file records the feature names, so changing them means
refitting.
"""

from __future__ import annotations

import numpy as np

from arena.games.soccer.rules import SoccerState

GAME = "soccer"
FEATURES = (
    "goal_diff", "goal_diff_x_time", "goal_diff_x_time2", "lead_x_time4", "level", "goals",
    "holder_side", "ball_advance", "holder_side_x_near_goal", "holder_can_shoot",
    "goal_side_defenders_0", "goal_side_defenders_1", "mean_x_0", "mean_x_1", "time_gone",
)
BASELINE_FEATURES = ("goal_diff", "time_gone", "goal_diff_x_time")


def _goal_diff(state: SoccerState) -> float:
    score = state.score
    return float(score[0] - score[1])


def features(state: SoccerState) -> np.ndarray:
    """The model's features of one state, in the order of `FEATURES` (float64)."""
    config = state.config
    st = state.static
    holder = state.ball_holder
    holder_team = st.team_list[holder]
    side = 1.0 if holder_team == 0 else -1.0
    x, y = state.x, state.y
    width = config.width
    bx, by = int(x[holder]), int(y[holder])
    # Columns from the ball to the goal line its holder attacks (1 on the last column).
    to_goal = width - bx if holder_team == 0 else bx + 1
    first, last = st.goal_rows
    can_shoot = first <= by <= last and to_goal <= config.shoot_range
    team0, team1 = st.units
    x0, x1 = x[team0], x[team1]
    players = float(config.players)
    diff = _goal_diff(state)
    time_gone = state.tick / config.max_ticks
    return np.array([
        diff, diff * time_gone, diff * time_gone ** 2, float(np.sign(diff)) * time_gone ** 4, float(diff == 0),
        float(state.score[0] + state.score[1]),
        side, (bx + 0.5) / width - 0.5, side * (1.0 - to_goal / width), side * float(can_shoot),
        # Team 0 defends the west goal: its players west of the ball are goal-side; team 1 the east.
        float(np.count_nonzero(x0 < bx)) / players, float(np.count_nonzero(x1 > bx)) / players,
        float(x0.mean()) / width, float(x1.mean()) / width,
        time_gone,
    ])


def baseline_features(state: SoccerState) -> np.ndarray:
    """The baseline's features: the goal difference and the time (`BASELINE_FEATURES`)."""
    diff = _goal_diff(state)
    time_gone = state.tick / state.config.max_ticks
    return np.array([diff, time_gone, diff * time_gone])
