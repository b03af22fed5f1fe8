"""`scripted`: the strongest hand-written RTS team of Arena, the bar the learners must beat.

What it does:

1. **Scored positions** (worth most).  Every marine that does not fire picks, among its 9
   moves, the cell that maximises

       w_att * (it will have a live enemy in range when its weapon is ready)
     - w_act * (enemies that would get a target only because of this cell: new enemy guns)
     - w_exp * (damage it would take next tick as the nearest marine of enemies whose weapon is
                ready then, relative to its hp left; plus a penalty if that would kill it)
     - w_app * (distance to the focus target).

   Enemies that hold shoot their nearest marine in range, so the fire of this tick and of the
   next can be predicted from their positions and cooldowns: wounded marines step behind healthy
   ones, and marines do not wake up enemies that are still walking in (a walking enemy is
   assumed to come `margin` cells closer), so that enemies arrive one by one into many guns.
2. **Fire control.**  Ready marines fire (targeted holds) at the weakest enemy that they can
   kill this tick, each enemy getting just enough shots (`tactics.assign_targets`); a marine
   whose every target is already doomed keeps its shot and repositions instead.
3. **A compact approach.**  Before contact the squad gathers into a blob and walks toward the
   nearest enemy only while every marine is within `compact` cells of its centre.

Measured in 10v13 as the 10-marine side against `aggressive` (seeds 0..39): 36 wins of 40;
with plain nearest-target holds instead of the fire control, 8; with `aggressive`'s movement
instead of the scored positions, 5; with `margin` 0 or 2 instead of 1, 28 and 24; advancing
without waiting to be compact, 30.  Waiting for an approaching enemy instead of walking on
made no difference and was dropped.

The team is deterministic (it draws no random numbers) and stateless but for the unit damages
of the match.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ai.registry import register_team
from ai.rts.tactics import (
    TARGETED_HOLD,
    View,
    assign_targets,
    candidate_cells,
    step_toward,
    unit_damage,
)
from ai.team import MatchInfo, Team

_FAR = np.iinfo(np.int64).max // 4


@register_team("scripted", games=("rts",))
class ScriptedTeam(Team):
    """Focus fire without overkill, a squad that lets the enemy come to it, wounded marines kept out of fire."""

    def __init__(
        self,
        engage: float = 30.0,
        margin: float = 1.0,
        w_att: float = 3.0,
        w_act: float = 1.0,
        w_exp: float = 1.0,
        w_app: float = 0.2,
        death: float = 5.0,
        compact: float = 6.0,
    ):
        self.engage = float(engage)
        """Distance (cells) from the nearest enemy below which marines fight with scored moves."""
        self.margin = float(margin)
        """How many cells closer a walking (not yet engaged) enemy is assumed to come."""
        self.w_att, self.w_act, self.w_exp, self.w_app = float(w_att), float(w_act), float(w_exp), float(w_app)
        self.death = float(death)
        """Extra cost of a cell where the predicted fire of the next tick would kill the marine."""
        self.compact = float(compact)
        """The squad advances only while every marine is within this distance of its centre."""

    def reset(self, info: MatchInfo, seed: int) -> None:
        super().reset(info, seed)
        self.damage: np.ndarray | None = None

    def act(self, observation: dict[str, Any]) -> np.ndarray:
        view = View.of(observation)
        if len(view.me) == 0 or len(view.foe) == 0:
            return np.zeros(len(view.units), dtype=np.int64)
        if self.damage is None:
            self.damage = unit_damage(getattr(self.info, "config", None), observation)
        grid = view.occupied()
        if np.sqrt(view.d2.min()) > self.engage:
            return view.full(self._approach(view, grid))
        return view.full(self._fight(view, observation, grid))

    # -- before contact ------------------------------------------------------------------------
    def _approach(self, view: View, grid: np.ndarray) -> np.ndarray:
        return approach_actions(view, grid, self.compact)

    # -- in contact ----------------------------------------------------------------------------
    def _fight(self, view: View, obs: dict[str, Any], grid: np.ndarray) -> np.ndarray:
        assert self.damage is not None
        terms = fight_terms(view, obs, grid, self.damage, self.margin, self.death)
        score = (self.w_att * terms.attack - self.w_act * terms.new_guns - self.w_exp * terms.exposure
                 - self.w_app * terms.to_focus)
        actions: np.ndarray = np.where(terms.ok, score, -np.inf).argmax(axis=1)
        firing = terms.target >= 0
        actions[firing] = TARGETED_HOLD + view.foe[terms.target[firing]]
        return actions


@dataclass
class FightTerms:
    """What `scripted` scores its marines' cells with in contact, per living marine and action
    0..8 (shape (marines, 9)), and its fire plan (see the module's docs)."""

    attack: np.ndarray
    """A live enemy in range of the cell when the weapon is ready (plus half for the focus)."""
    new_guns: np.ndarray
    """Enemies that would get a target only because of this cell."""
    exposure: np.ndarray
    """Predicted damage taken next tick on the cell over hp left, plus `death` if it would kill."""
    to_focus: np.ndarray
    """Distance from the cell to the focus target."""
    ok: np.ndarray
    """Steps that can work (on the map, into a free cell; the stay always)."""
    target: np.ndarray
    """(marines,) the enemy (index into `view.foe`) the fire plan gives each ready marine, -1 for none."""


def approach_actions(view: View, grid: np.ndarray, compact: float) -> np.ndarray:
    """Before contact, each living marine's step toward a blob around the squad's centre, which
    walks toward the nearest enemy while every marine is within `compact` cells of it."""
    cx, cy = view.mx.mean(), view.my.mean()
    gaps = np.hypot(view.fx - cx, view.fy - cy)
    nearest = int(gaps.argmin())
    gap = float(gaps[nearest])
    tx, ty = cx, cy
    spread = np.hypot(view.mx - cx, view.my - cy).max()
    if spread <= compact and gap > 0:
        tx += 2 * (view.fx[nearest] - cx) / gap
        ty += 2 * (view.fy[nearest] - cy) / gap
    n = len(view.me)
    return step_toward(view, np.full(n, round(float(tx))), np.full(n, round(float(ty))), grid)


def fight_terms(view: View, obs: dict[str, Any], grid: np.ndarray, damage: np.ndarray, margin: float = 1.0,
                death: float = 5.0) -> FightTerms:
    """`scripted`'s fire plan and cell-score terms for the living marines of `view` (`damage`:
    every unit's shot, by id; `margin`, `death`: as `ScriptedTeam`'s)."""
    n = len(view.me)
    cooldown = obs["cooldown"][view.me]
    hp = obs["hp"][view.me]
    foe_hp = obs["hp"][view.foe]
    foe_cooldown = obs["cooldown"][view.foe]
    my_range2 = obs["range2"][view.me]
    foe_range2 = obs["range2"][view.foe]
    my_damage = damage[view.me]
    foe_damage = damage[view.foe]

    # Fire control for the marines that are ready now.
    target, remaining = assign_targets(view.in_range & (cooldown == 0)[:, None], foe_hp, my_damage)
    alive_after = remaining > 0

    # Which enemies have a marine in range now ("engaged"), and whose weapon is ready next
    # tick: cooldown 1 now, or ready now but with nothing to shoot this tick.
    enemy_sees = view.d2 <= foe_range2[None, :]
    cover = enemy_sees.sum(axis=0)
    engaged = cover > 0
    ready_next = (foe_cooldown == 1) | ((foe_cooldown == 0) & ~engaged)

    # The focus: the weakest engaged enemy that survives this tick, else the one nearest
    # to the squad's centre.
    if (engaged & alive_after).any():
        focus = int(np.where(engaged & alive_after, remaining * 1000 + cover, _FAR).argmin())
    else:
        cx, cy = view.mx.mean(), view.my.mean()
        d2c = (view.fx - cx) ** 2 + (view.fy - cy) ** 2
        focus = int(np.where(alive_after, d2c, _FAR).argmin())

    # Every marine's 9 cells against every enemy: (marine, move, enemy).
    cells_x, cells_y, ok = candidate_cells(view, grid)
    d2 = (cells_x[:, :, None] - view.fx[None, None, :]) ** 2 + (cells_y[:, :, None] - view.fy[None, None, :]) ** 2
    in_my_range = d2 <= my_range2[:, None, None]
    reach2 = np.where(engaged, foe_range2, (np.sqrt(foe_range2) + margin) ** 2)
    seen = d2 <= reach2[None, None, :]

    # New enemy guns: enemies that see the cell and that no other marine engages.
    engaged_by_others = (cover[None, :] - enemy_sees) > 0
    new_guns = (seen & ~engaged_by_others[:, None, :]).sum(axis=2)

    # This tick's fire, from the tick's starting positions: every engaged enemy that is
    # ready shoots its nearest marine in range (ties: lowest hp, then lowest id).  It tells
    # the hp each marine has left next tick, and which marines will not be there at all.
    shooting_now = engaged & (foe_cooldown == 0)
    key = np.where(enemy_sees, (view.d2 * 1000 + hp[:, None]) * 1000 + np.arange(n)[:, None], _FAR)
    hit = np.bincount(key.argmin(axis=0)[shooting_now], weights=foe_damage[shooting_now], minlength=n)
    hp = hp - hit.astype(np.int64)
    standing = np.where((hp <= 0)[:, None], _FAR, view.d2)

    # Predicted fire next tick: ready enemies for which the cell is nearer than every other
    # marine still standing (taken where it stands now).
    others = np.where(np.eye(n, dtype=bool)[:, :, None], _FAR, standing[None, :, :]).min(axis=1)
    shot_at = seen & (d2 < others[:, None, :]) & ready_next[None, None, :]
    incoming = (shot_at * foe_damage[None, None, :]).sum(axis=2)
    hp_left = np.maximum(hp, 1)[:, None]
    exposure = incoming / hp_left + death * (incoming >= hp_left)

    # Attack value: a live enemy in range when the weapon is ready (next tick or soon).
    live_in_range = (in_my_range & alive_after[None, None, :]).any(axis=2)
    focus_in_range = in_my_range[:, :, focus]
    soon = (cooldown <= 1)[:, None]
    attack = np.where(soon, live_in_range + 0.5 * focus_in_range, 0.3 * live_in_range)

    to_focus = np.sqrt((cells_x - view.fx[focus]) ** 2 + (cells_y - view.fy[focus]) ** 2)
    return FightTerms(attack, new_guns, exposure, to_focus, ok, target)
