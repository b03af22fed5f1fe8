"""The learners as registered teams: `cgrl`, `cg`, `unary`, `independent`, and the distributed
`distcgrl` and `distrel` (both games).

`cgrl(path=runs/train/x/team.npz)` loads a trained team file; `cgrl:soccer_4v4` (that is,
`cgrl(name=soccer_4v4)`) loads one shipped with Arena from `ai/learners/trained/`; `cgrl` alone
is an untrained learner (what training starts from).  The distributed teams also take
`radius=` (their communication radius, also for a loaded team) and, untrained, `base=cg` (the
single-level coordinated learner instead of the two-level one).
"""

from __future__ import annotations

from pathlib import Path

from dataclasses import replace

from ai.learners.distributed import load_learner, make_learner
from ai.learners.linear import LinearLearner
from ai.registry import register_team

TRAINED = Path(__file__).parent / "trained"


def shipped_specs(game: str) -> list[str]:
    """The spec strings of the trained teams shipped for `game` (e.g. ``cgrl:soccer_4v4``)."""
    specs = []
    for path in sorted(TRAINED.glob("*.npz")):
        kind, _, name = path.stem.partition("_")
        if name.startswith(game + "_"):
            specs.append(f"{kind}:{name}")
    return specs


def _learner(kind: str, path: str | None, name: str | None, seed: int) -> LinearLearner:
    if path and name:
        raise ValueError("give path or name, not both")
    if name:
        file = TRAINED / f"{kind}_{name}.npz"
        if not file.exists():
            shipped = sorted(p.stem.removeprefix(kind + "_") for p in TRAINED.glob(f"{kind}_*.npz"))
            raise ValueError(f"no shipped {kind} team {name!r} (shipped: {', '.join(shipped) or 'none'})")
        path = str(file)
    if path:
        learner = load_learner(path)
        if learner.kind != kind:
            raise ValueError(f"{path} holds a {learner.kind} team, not {kind}")
        return learner
    return make_learner(kind, seed=seed)


def _distributed(kind: str, path: str | None, name: str | None, seed: int, radius: float | None,
                 base: str | None) -> LinearLearner:
    learner = _learner(kind, path, name, seed)
    if base is not None:
        if path or name:
            raise ValueError("base= is for an untrained team (a team file keeps the base it was trained with)")
        learner.config = replace(learner.config, distributed_base=base)
    if radius is not None:
        if not radius > 0:
            raise ValueError(f"radius must be > 0, got {radius}")
        learner.config = replace(learner.config, comm_radius=float(radius))
    return learner


@register_team("cgrl", games=("rts", "soccer"))
def cgrl(path: str | None = None, name: str | None = None, seed: int = 0) -> LinearLearner:
    """Coordination guided RL: learned choice of coordination constraints, then constrained joint action."""
    return _learner("cgrl", path, name, seed)


@register_team("cg", games=("rts", "soccer"))
def coordination_graph(path: str | None = None, name: str | None = None, seed: int = 0) -> LinearLearner:
    """Single-level coordination-graph SARSA with max-plus (no constraints)."""
    return _learner("cg", path, name, seed)


@register_team("unary", games=("rts", "soccer"))
def unary_only(path: str | None = None, name: str | None = None, seed: int = 0) -> LinearLearner:
    """Two-level learner with unary constraints only."""
    return _learner("unary", path, name, seed)


@register_team("independent", games=("rts", "soccer"))
def independent(path: str | None = None, name: str | None = None, seed: int = 0) -> LinearLearner:
    """Independent SARSA learners, one per unit (no coordination)."""
    return _learner("independent", path, name, seed)


@register_team("distcgrl", games=("rts", "soccer"))
def distcgrl(path: str | None = None, name: str | None = None, seed: int = 0, radius: float | None = None,
             base: str | None = None) -> LinearLearner:
    """DistCGRL: per-agent weights and local rewards, max-plus among the current neighbours only."""
    return _distributed("distcgrl", path, name, seed, radius, base)


@register_team("distrel", games=("rts", "soccer"))
def distrel(path: str | None = None, name: str | None = None, seed: int = 0, radius: float | None = None,
            base: str | None = None) -> LinearLearner:
    """Distributed relational TD: relational per-agent weights, combined with the neighbours'."""
    return _distributed("distrel", path, name, seed, radius, base)
