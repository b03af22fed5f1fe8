"""The hyperparameters of every learner, in one typed config."""

from __future__ import annotations

from dataclasses import dataclass

from arena.games.base import ConfigError
from arena.games.config import param

LEARNERS = ("independent", "cg", "unary", "cgrl")
"""independent SARSA learners; the single-level coordination-graph learner (max-plus, no CCs);
the two-level learner with unary constraints only; CGRL (two levels, learned CC selection)."""


@dataclass(frozen=True)
class LearnerConfig:
    """Step sizes, discounting, exploration and joint-action selection of the linear learners."""

    alpha: float = param(0.1, "bottom-level step size (normalised: divided by |phi|^2 + 1)", min=0.0, max=1.0)
    alpha_top: float = param(0.1, "top-level step size (normalised likewise)", min=0.0, max=1.0)
    gamma: float = param(0.95, "discount per tick", min=0.0, max=1.0)
    epsilon: float = param(0.2, "bottom-level exploration rate at the first episode", min=0.0, max=1.0)
    epsilon_final: float = param(0.02, "exploration rate after the decay", min=0.0, max=1.0)
    epsilon_decay_episodes: int = param(500, "episodes over which exploration decays linearly", min=1)
    epsilon_top: float = param(0.1, "top level: probability of flipping one constraint switch, chosen at random, per choice", min=0.0, max=1.0)
    top_period: int = param(5, "ticks a top-level choice of constraints lasts (a semi-MDP step)", min=1, max=10_000)
    selection: str = param("auto", "joint-action selection: exact, maxplus, or auto (exact for <= 5 agents)")
    maxplus_iterations: int = param(8, "max-plus message-passing iterations", min=1, max=1000)
    relational: bool = param(True, "share one weight per feature over agents (false: one weight vector per agent)")

    def __post_init__(self) -> None:
        if self.selection not in ("auto", "exact", "maxplus"):
            raise ConfigError("selection", f"must be auto, exact or maxplus, got {self.selection!r}")

    def epsilon_at(self, episode: int) -> float:
        """The bottom-level exploration rate of a training episode."""
        share = min(1.0, episode / self.epsilon_decay_episodes)
        return self.epsilon + (self.epsilon_final - self.epsilon) * share
