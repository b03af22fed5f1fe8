"""The RTS's win-probability kit: the numbers `arena.winprob` reads from a state.

`features(state)` describes a state for the fitted model (team 0 against team 1: units alive, hit
points, firepower, ready weapons, who is in range of whom, where the squads stand, and the time
left, with the strength differences also scaled by the time gone, since a lead counts for more
the less time there is to overturn it).  `baseline_features(state)` is only the alive-count
difference and the time, for the baseline the model must beat.  Both are plain numpy on the
state's arrays; a model file records the feature names, so changing them means refitting.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arena.games.rts.rules import RtsState, RtsStatic

GAME = "rts"
FEATURES = (
    "alive_diff", "hp_diff", "strength_log_ratio", "alive_frac_0", "alive_frac_1",
    "ready_frac_0", "ready_frac_1", "in_range_0", "in_range_1", "mean_x_0", "mean_x_1",
    "centre_gap_x", "spread_0", "spread_1", "advance_0", "advance_1", "time_gone",
    "alive_diff_x_time", "hp_diff_x_time", "strength_x_time", "leader_at_end", "hp_leader_at_end",
)
BASELINE_FEATURES = ("alive_diff", "time_gone", "alive_diff_x_time")


@dataclass(frozen=True, eq=False)
class _Facts:
    """What a game's static part fixes for the features, computed once per game."""

    dps: np.ndarray
    """Each unit's damage per tick."""
    teams: np.ndarray
    """(units, 2) one-hot team membership: a matrix product sums any per-unit row per team."""
    enemies: np.ndarray
    """(units, units): whether unit j is an enemy of unit i."""
    squad: float
    """The larger squad's size."""
    squad_hp: float
    """The larger squad's hit points when whole."""
    home: tuple[float, float]
    """Each squad's spawn centre x, as a fraction of the width."""
    toward: float
    """+1 when team 1 starts east of team 0, else -1: "advancing" for team 0 is x growing."""


_FACTS: dict[int, tuple[RtsStatic, _Facts]] = {}
"""id(static) -> (static, its facts): a state's static part is shared by every state of a game."""


def _facts(state: RtsState) -> _Facts:
    st = state.static
    cached = _FACTS.get(id(st))
    if cached is not None and cached[0] is st:
        return cached[1]
    mine = st.team == 0
    width = float(state.config.width)
    spawns = [squad.spawn for squad in state.config.squads]
    home = ((spawns[0][0] + spawns[0][2] / 2.0) / width, (spawns[1][0] + spawns[1][2] / 2.0) / width)
    facts = _Facts(
        dps=st.damage / st.reload,
        teams=np.stack([mine, ~mine], axis=1).astype(np.float64),
        enemies=st.team[:, None] != st.team[None, :],
        squad=float(max(np.count_nonzero(mine), np.count_nonzero(~mine))),
        squad_hp=float(max(st.max_hp[mine].sum(), st.max_hp[~mine].sum())),
        home=home,
        toward=1.0 if home[1] >= home[0] else -1.0,
    )
    if len(_FACTS) >= 64:
        _FACTS.clear()
    _FACTS[id(st)] = (st, facts)
    return facts


def features(state: RtsState) -> np.ndarray:
    """The model's features of one state, in the order of `FEATURES` (float64)."""
    facts = _facts(state)
    x, y, hp = state.x, state.y, state.hp
    alive = hp > 0
    dx = x[:, None] - x
    dy = y[:, None] - y
    in_range = (dx * dx + dy * dy <= state.static.range2[:, None]) & facts.enemies & alive
    live = alive.astype(np.float64)
    xa, ya = x * live, y * live
    # Per-unit rows, summed per team by one matrix product (dead units have hp 0 and count 0).
    rows = np.vstack((live, hp, facts.dps * live, (state.cooldown == 0) * live, in_range.any(axis=1) * live,
                      xa, ya, xa * x, ya * y))
    (n0, n1), (hp0, hp1), (fire0, fire1), (ready0, ready1), (reach0, reach1), (sx0, sx1), (sy0, sy1), \
        (sxx0, sxx1), (syy0, syy1) = (rows @ facts.teams).tolist()
    squad, width, toward = facts.squad, float(state.config.width), facts.toward
    # Lanchester's square law: a squad's fighting strength is its firepower times its hit points.
    strength = math.log((fire0 * hp0 + 1.0) / (fire1 * hp1 + 1.0)) / 4.0
    mean_x0 = sx0 / n0 / width if n0 else facts.home[0]
    mean_x1 = sx1 / n1 / width if n1 else facts.home[1]
    spread0 = (math.sqrt(max(sxx0 / n0 - (sx0 / n0) ** 2, 0.0)) + math.sqrt(max(syy0 / n0 - (sy0 / n0) ** 2, 0.0))) / width if n0 else 0.0
    spread1 = (math.sqrt(max(sxx1 / n1 - (sx1 / n1) ** 2, 0.0)) + math.sqrt(max(syy1 / n1 - (sy1 / n1) ** 2, 0.0))) / width if n1 else 0.0
    time_gone = state.tick / state.config.max_ticks
    alive_diff = (n0 - n1) / squad
    hp_diff = (hp0 - hp1) / facts.squad_hp
    late = time_gone ** 4
    return np.array([
        alive_diff, hp_diff, strength, n0 / squad, n1 / squad, ready0 / squad, ready1 / squad,
        reach0 / squad, reach1 / squad, mean_x0, mean_x1, (mean_x1 - mean_x0) * toward, spread0, spread1,
        (mean_x0 - facts.home[0]) * toward, (facts.home[1] - mean_x1) * toward, time_gone,
        alive_diff * time_gone, hp_diff * time_gone, strength * time_gone,
        # At max_ticks the side with more marines wins, then the side with more hp.
        float((n0 > n1) - (n0 < n1)) * late, float((hp0 > hp1) - (hp0 < hp1)) * late * (n0 == n1),
    ])


def baseline_features(state: RtsState) -> np.ndarray:
    """The baseline's features: the alive-count difference and the time (`BASELINE_FEATURES`)."""
    facts = _facts(state)
    n0, n1 = ((state.hp > 0) @ facts.teams).tolist()
    alive_diff = (n0 - n1) / facts.squad
    time_gone = state.tick / state.config.max_ticks
    return np.array([alive_diff, time_gone, alive_diff * time_gone])
