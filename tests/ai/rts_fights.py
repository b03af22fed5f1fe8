"""A batch of RTS lanes driven into real fights, for tests of the batched learners' parts."""

from __future__ import annotations

import numpy as np

from arena.games.batch import random_actions
from arena.games.rts.batch import RtsBatch
from arena.vector import rts_aggressive


def step_a_fight(batch: RtsBatch, policy: np.random.Generator) -> None:
    """Step every lane once: both squads charge (the batched `aggressive`), a third of the actions
    random, so that they meet and fight."""
    joint = random_actions(batch, policy)
    charge = policy.random(joint.shape) > 0.3
    for side in (0, 1):
        units = np.flatnonzero(batch.unit_team == side)
        joint[:, units] = np.where(charge[:, units], rts_aggressive(batch, side), joint[:, units])
    batch.step(joint)
