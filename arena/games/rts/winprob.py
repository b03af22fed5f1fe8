"""The RTS's win-probability kit: the numbers `arena.winprob` reads from a state.

`features(state)` describes a state for the fitted model (team 0 against team 1: units alive, hit
points, firepower, ready weapons, who is in range of whom, where the squads stand, and the time
left, with the strength differences also scaled by the time gone, since a lead counts for more
the less time there is to overturn it).  `baseline_features(state)` is only the alive-count
difference and the time, for the baseline the model must beat.  Both are plain numpy on the
state's arrays; a model file records the feature names, so changing them means refitting.
"""

from __future__ import annotations

import numpy as np

from arena.games.rts.rules import RtsState, RtsStatic

GAME = "rts"
FEATURES = (
    "alive_diff", "hp_diff", "strength_log_ratio", "alive_frac_0", "alive_frac_1",
    "ready_frac_0", "ready_frac_1", "in_range_0", "in_range_1", "mean_x_0", "mean_x_1",
    "gap_x", "spread_0", "spread_1", "advance_0", "advance_1", "time_gone",
    "alive_diff_x_time", "hp_diff_x_time", "strength_x_time", "leader_at_end", "hp_leader_at_end",
)
BASELINE_FEATURES = ("alive_diff", "time_gone", "alive_diff_x_time")


_FACTS: dict[int, tuple[RtsStatic, tuple[np.ndarray, np.ndarray, float, float]]] = {}
"""id(static) -> (static, its facts): a state's static part is shared by every state of a game."""


def _squad_facts(state: RtsState) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Each unit's damage per tick, whether it is team 0's, the larger squad and the larger full hp."""
    st = state.static
    cached = _FACTS.get(id(st))
    if cached is not None and cached[0] is st:
        return cached[1]
    mine = st.team == 0
    facts = (st.damage / st.reload, mine, float(max(np.count_nonzero(mine), np.count_nonzero(~mine))),
             float(max(st.max_hp[mine].sum(), st.max_hp[~mine].sum())))
    if len(_FACTS) >= 64:
        _FACTS.clear()
    _FACTS[id(st)] = (st, facts)
    return facts


def features(state: RtsState) -> np.ndarray:
    """The model's features of one state, in the order of `FEATURES` (float64)."""
    st = state.static
    config = state.config
    dps, mine, squad, squad_hp = _squad_facts(state)
    theirs = ~mine
    hp = state.hp
    alive = hp > 0
    alive0, alive1 = alive & mine, alive & theirs
    n0, n1 = float(np.count_nonzero(alive0)), float(np.count_nonzero(alive1))
    hp0, hp1 = float(hp[alive0].sum()), float(hp[alive1].sum())
    fire0, fire1 = float(dps[alive0].sum()), float(dps[alive1].sum())
    # Lanchester's square law: a squad's fighting strength is its firepower times its hit points.
    strength = np.log((fire0 * hp0 + 1.0) / (fire1 * hp1 + 1.0)) / 4.0
    ready = alive & (state.cooldown == 0)
    x, y = state.x, state.y
    dx = x[:, None] - x[None, :]
    dy = y[:, None] - y[None, :]
    reach = ((dx * dx + dy * dy) <= st.range2[:, None]) & alive[:, None] & alive[None, :] & (mine[:, None] != mine[None, :])
    has_target = reach.any(axis=1)
    width = float(config.width)
    xs0, xs1 = x[alive0] / width, x[alive1] / width
    ys0, ys1 = y[alive0] / width, y[alive1] / width
    mean_x0 = float(xs0.mean()) if n0 else 0.0
    mean_x1 = float(xs1.mean()) if n1 else 1.0
    spawn0, spawn1 = config.squads[0].spawn, config.squads[1].spawn
    home0 = (spawn0[0] + spawn0[2] / 2.0) / width
    home1 = (spawn1[0] + spawn1[2] / 2.0) / width
    toward = 1.0 if home1 >= home0 else -1.0
    time_gone = state.tick / config.max_ticks
    alive_diff = (n0 - n1) / squad
    hp_diff = (hp0 - hp1) / squad_hp
    late = time_gone ** 4
    return np.array([
        alive_diff, hp_diff, strength, n0 / squad, n1 / squad,
        float(np.count_nonzero(ready & mine)) / squad, float(np.count_nonzero(ready & theirs)) / squad,
        float(np.count_nonzero(has_target & mine)) / squad, float(np.count_nonzero(has_target & theirs)) / squad,
        mean_x0, mean_x1,
        (float(xs1.min()) - float(xs0.max())) * toward if n0 and n1 else 0.0,
        float(xs0.std() + ys0.std()) if n0 else 0.0, float(xs1.std() + ys1.std()) if n1 else 0.0,
        (mean_x0 - home0) * toward if n0 else 0.0, (home1 - mean_x1) * toward if n1 else 0.0,
        time_gone,
        alive_diff * time_gone, hp_diff * time_gone, strength * time_gone,
        # At max_ticks the side with more marines wins, then the side with more hp.
        float(np.sign(n0 - n1)) * late, float(np.sign(hp0 - hp1)) * late * (n0 == n1),
    ])


def baseline_features(state: RtsState) -> np.ndarray:
    """The baseline's features: the alive-count difference and the time (`BASELINE_FEATURES`)."""
    _, mine, squad, _ = _squad_facts(state)
    alive = state.hp > 0
    alive_diff = (np.count_nonzero(alive & mine) - np.count_nonzero(alive & ~mine)) / squad
    time_gone = state.tick / state.config.max_ticks
    return np.array([alive_diff, time_gone, alive_diff * time_gone])
