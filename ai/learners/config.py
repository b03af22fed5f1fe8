"""The hyperparameters of every learner, in one typed config."""

from __future__ import annotations

from dataclasses import dataclass

from arena.games.base import ConfigError
from arena.games.config import param

CONSTRAINT_LIBRARIES = ("narrowing", "v1", "random")
"""`narrowing`: unary constraints narrow a unit's choice but never decide it (a unit with two or
more legal actions keeps two or more), and soccer's no-bad-pass is a pair constraint over passer
and receiver; `v1`: the library the shipped teams were trained with (its unary constraints often
leave a unit one action, and no-bad-pass is unary); `random`: the control, narrowing's
constraints restricting as much but allowing actions drawn at random
(`ai.learners.domain.RandomConstraints`)."""
CENTRALIZED = ("independent", "cg", "unary", "cgrl")
"""independent SARSA learners; the single-level coordination-graph learner (max-plus, no CCs);
the two-level learner with unary constraints only; CGRL (two levels, learned CC selection)."""
DISTRIBUTED = ("distcgrl", "distrel")
"""DistCGRL (per-agent weights, local rewards, max-plus among current neighbours); distributed
relational TD (the same, with relational features and weights combined over live links)."""
LEARNERS = CENTRALIZED + DISTRIBUTED
COMM_RADIUS = {"rts": 12.0, "soccer": 5.0}
"""The distributed learners' default communication radius per game, in cells (Euclidean)."""


@dataclass(frozen=True)
class LearnerConfig:
    """Step sizes, discounting, exploration and joint-action selection of the linear learners."""

    alpha: float = param(0.1, "bottom-level step size (normalised: divided by |phi|^2 + 1)", min=0.0, max=1.0)
    alpha_top: float = param(0.1, "top-level step size (normalised likewise)", min=0.0, max=1.0)
    gamma: float = param(0.95, "discount per tick", min=0.0, max=1.0)
    trace_lambda: float = param(0.0, "centralized learners: eligibility-trace decay of SARSA(lambda) at both levels "
                                     "(0: one-step SARSA; a trace decays by gamma * lambda per tick, by gamma^k * "
                                     "lambda per top-level choice of k ticks)", min=0.0, max=1.0)
    traces: str = param("accumulating", "eligibility traces: accumulating (e <- gamma lambda e + grad Q) or "
                                        "replacing (a weight whose feature is non-zero in the step gets the step's "
                                        "gradient as its trace)")
    reward: str = param("team", "centralized learners' bottom level: team (one TD error from the team reward) or "
                                "local (a TD error per unit from its own reward, Game.local_rewards; see "
                                "ai.learners.linear)")
    epsilon: float = param(0.2, "bottom-level exploration rate at the first episode", min=0.0, max=1.0)
    epsilon_final: float = param(0.02, "exploration rate after the decay", min=0.0, max=1.0)
    epsilon_decay_episodes: int = param(500, "episodes over which exploration decays linearly", min=1)
    epsilon_top: float = param(0.1, "top level: probability of flipping one constraint switch, chosen at random, per choice", min=0.0, max=1.0)
    switch_prior: float = param(0.5, "initial advantage of each constraint switch (its top-level bias weight): "
                                "constraints start as guidance and are dropped on evidence, not on noise", min=-100.0, max=100.0)
    top_scope: str = param("team", "two-level centralized learners: team (one switch per constraint type) or agent (a "
                                   "switch per agent and type, from the agent's local features; a pair or group "
                                   "constraint applies when every agent in it switches it on)")
    top_period: int = param(5, "ticks a top-level choice of constraints lasts (a semi-MDP step)", min=1, max=10_000)
    selection: str = param("auto", "joint-action selection: exact, maxplus, or auto (exact for <= 5 agents)")
    maxplus_iterations: int = param(8, "max-plus message-passing iterations", min=1, max=1000)
    relational: bool = param(True, "share one weight per feature over agents (false: one weight vector per agent)")
    comm_radius: float = param(0.0, "distributed learners: agents within this distance (cells) talk; 0: the game's "
                                    "default (rts 12, soccer 5)", min=0.0, max=1e9)
    share_every: int = param(1, "distrel: ticks between two exchanges of learned weights with the neighbours", min=1,
                             max=1_000_000)
    constraints: str = param("narrowing", "the constraint library: narrowing, v1 or random (see CONSTRAINT_LIBRARIES; a "
                                          "team file from before the field existed loads as v1)")
    aim_targets: int = param(0, "RTS: hold-and-fire-at actions per marine, one per nearest living enemy in range, "
                                "played as the rules' targeted hold (0: HOLD fires at the nearest enemy)", min=0, max=8)
    tactics: bool = param(False, "add the features of the scripted tactic's knowledge (RTS: its fire plan, approach "
                                 "step and cell-score terms, ai.learners.rts_domain.TACTIC_UNARY, needing "
                                 "aim_targets >= 1; soccer: its plan, pass values, open lanes and marking, "
                                 "ai.learners.soccer_domain.TACTIC_UNARY)")
    dead_feature: bool = param(False, "RTS, centralized learners: a dead marine keeps a term in Q, its learned `dead` "
                                      "weight, so the team's value does not lose a marine's share when it dies (see "
                                      "ai.learners.rts_domain)")
    fine_tune: str = param("td", "what a training episode teaches the centralized learners: td (their SARSA updates) "
                                 "or search (paired policy search over the bottom level's unary weights: see "
                                 "ai.learners.train; meant to improve on an imitated start)")
    imitation_keep: float = param(0.95, "imitation: a constraint type starts switched on when it allowed at least this "
                                        "share of the teacher's recorded actions (ai.learners.imitation)", min=0.0,
                                  max=1.0)
    search_sigma: float = param(0.3, "search: a candidate's noise, relative to the root mean square of the nonzero "
                                     "unary weights", min=0.0, max=10.0)
    search_matches: int = param(10, "search: matches a candidate and the incumbent each play per round, on the same "
                                    "seeds and opponents (a round is 2 x this many training episodes)", min=1,
                                max=10_000)
    distributed_base: str = param("cgrl", "distributed learners: cgrl (two levels, learned CC switches) or cg "
                                          "(single level: max-plus among neighbours, no CCs)")

    def __post_init__(self) -> None:
        if self.selection not in ("auto", "exact", "maxplus"):
            raise ConfigError("selection", f"must be auto, exact or maxplus, got {self.selection!r}")
        if self.top_scope not in ("team", "agent"):
            raise ConfigError("top_scope", f"must be team or agent, got {self.top_scope!r}")
        if self.constraints not in CONSTRAINT_LIBRARIES:
            raise ConfigError("constraints", f"must be one of {', '.join(CONSTRAINT_LIBRARIES)}, got {self.constraints!r}")
        if self.traces not in ("accumulating", "replacing"):
            raise ConfigError("traces", f"must be accumulating or replacing, got {self.traces!r}")
        if self.reward not in ("team", "local"):
            raise ConfigError("reward", f"must be team or local, got {self.reward!r}")
        if self.fine_tune not in ("td", "search"):
            raise ConfigError("fine_tune", f"must be td or search, got {self.fine_tune!r}")
        if self.distributed_base not in ("cgrl", "cg"):
            raise ConfigError("distributed_base", f"must be cgrl or cg, got {self.distributed_base!r}")

    def radius_for(self, game: str) -> float:
        """The communication radius of the distributed learners in `game`."""
        return self.comm_radius or COMM_RADIUS.get(game, 0.0)

    def epsilon_at(self, episode: int) -> float:
        """The bottom-level exploration rate of a training episode."""
        share = min(1.0, episode / self.epsilon_decay_episodes)
        return self.epsilon + (self.epsilon_final - self.epsilon) * share
