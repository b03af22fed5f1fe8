"""The thesis's experiments: every learner x several seeds on one setting, in parallel workers (local or Ray).

`run_experiment("soccer-4v4-defensive", out)` first sweeps each learner's step sizes (`alpha` and
`alpha_top` scaled together by each of the budget's factors), each with each of the budget's
(gamma, trace_lambda) pairs, in short runs that play training episodes only, on the
experiment's own training seeds, and keeps the candidate with the best mean training score
(`sweep.json`).  It then trains each learner (the centralized settings:
independent, cg, unary, cgrl; the distributed ones: cgrl, distcgrl, distrel, or the distributed
learners alone, relational against propositional) with each seed through `ai.learners.train`
(reproducible, checkpointed, resumable), and writes in `out`: `curves.csv` (every evaluation of
every run), `curve.png` (the mean learning curve of each learner with its 95% band) and
`summary.md` / `summary.json`.

What the summary measures (every interval a 95% Student t interval over the seeds):
- each learner's start (the untrained policy: the curve's episode-0 evaluation), final value,
  area under the curve, and its gain over its own start: final minus start, and the area of the
  curve above its start (the mean of value - start over the training span);
- the value of `best.npz` on the evaluation seeds (it was picked on the selection seeds);
- every pair of learners as paired differences over the seeds they share (learner A's seed k
  trains on the same episodes and is evaluated on the same matches as B's), and the thesis's
  claims from those: **holds** when the interval lies above 0, **does not hold** when it lies
  below, **not resolved** when it contains 0.
A finished run is not run again and a killed experiment resumes; a folder holding runs of other
settings is only overwritten with `force`.

Where the runs go is a tournament runner (`arena.tournament.runners`), each run a `TrainJob`:
``serial`` (in this process), ``pool`` (local worker processes, the default) or ``ray`` (Ray tasks
on a local or remote cluster, one CPU a run; the experiment's folder must be on a filesystem the
nodes share).  A run is a pure function of its setup, so the curves do not depend on the runner
or on the order the runs finish in.  A run that fails (its worker died, or training raised) is
retried once, resuming from its checkpoint; a second failure stops the experiment with an error
naming the run, and the finished runs stay for the next resume.
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from ai.learners.config import CENTRALIZED, LEARNERS, LearnerConfig
from ai.learners.linear import domain_class
from ai.learners.train import TrainSetup, train
from arena.games.base import ArenaError
from arena.tournament.runners import Runner, make_runner


@dataclass(frozen=True)
class Setting:
    """One experiment of the thesis: a game, a scenario and the opponent the learners face."""

    game: str
    scenario: str
    opponent: str
    episodes: int
    metric: str = "score_diff"
    """The curve's measure: goal difference (soccer) or living-marine difference (RTS)."""
    max_ticks: int | None = None
    """Episode length, if shorter than the scenario's (the budget's own limit wins)."""
    learner_settings: tuple[tuple[str, Any], ...] = ()
    """`LearnerConfig` fields that differ from the defaults, the same for every learner."""
    centralized_settings: tuple[tuple[str, Any], ...] = ()
    """More fields for the centralized learners only (settings the distributed ones refuse)."""
    learners: tuple[str, ...] = CENTRALIZED
    """The learners compared (the default of `run_experiment`)."""


CENTRALIZED_VS_DISTRIBUTED = ("cgrl", "distcgrl", "distrel")
RELATIONAL_VS_PROPOSITIONAL = ("distcgrl", "distrel")


_SOCCER = (("alpha", 0.03), ("alpha_top", 0.03))
"""Soccer's value estimates oscillate with the default steps; these made `cgrl:soccer_4v4`."""
_RTS = (("alpha", 0.05), ("alpha_top", 0.02))
"""Smaller steps than the defaults, the top level's smallest: these made `cgrl:rts_10v10`."""
_DEAD_TERM = (("dead_feature", True),)
"""What the RTS settings give their centralized learners only: the dead marines' term, without which their values read
a death as relief and two of them ended behind their start (docs/results.md); the distributed
learners keep per-agent values and refuse it."""
_RTS_SETTINGS: dict[str, Any] = {"learner_settings": _RTS, "centralized_settings": _DEAD_TERM}

SETTINGS = {
    "soccer-4v4-random": Setting("soccer", "4v4", "random", 1000, max_ticks=200, learner_settings=_SOCCER),
    "soccer-4v4-defensive": Setting("soccer", "4v4", "defensive", 1500, max_ticks=200, learner_settings=_SOCCER),
    "soccer-4v4-aggressive": Setting("soccer", "4v4", "aggressive", 1500, max_ticks=200, learner_settings=_SOCCER),
    "rts-10v10-aggressive": Setting("rts", "10v10", "aggressive", 800, **_RTS_SETTINGS),
    "rts-10v13-unpredictable": Setting("rts", "10v13", "unpredictable", 800, **_RTS_SETTINGS),
    "rts-10v13-aggressive": Setting("rts", "10v13", "aggressive", 800, **_RTS_SETTINGS),
    "rts-10v13-super": Setting("rts", "10v13_super", "unpredictable", 800, **_RTS_SETTINGS),
}
_SOCCER_8V8 = {"max_ticks": 200, "learner_settings": _SOCCER}
SETTINGS |= {
    # Distributed [thesis, chapters 5 and 6]: centralized CGRL against DistCGRL and distributed
    # relational TD; then the distributed learners alone, relational against propositional.
    "soccer-8v8-defensive": Setting("soccer", "8v8", "defensive", 1000, **_SOCCER_8V8, learners=CENTRALIZED_VS_DISTRIBUTED),
    "soccer-8v8-aggressive": Setting("soccer", "8v8", "aggressive", 1000, **_SOCCER_8V8, learners=CENTRALIZED_VS_DISTRIBUTED),
    "rts-10v10-unpredictable": Setting("rts", "10v10", "unpredictable", 800, **_RTS_SETTINGS,
                                       learners=CENTRALIZED_VS_DISTRIBUTED),
    "rts-10v10-aggressive-distributed": Setting("rts", "10v10", "aggressive", 800, **_RTS_SETTINGS,
                                                learners=CENTRALIZED_VS_DISTRIBUTED),
    "soccer-8v8-relational": Setting("soccer", "8v8", "defensive", 1000, **_SOCCER_8V8, learners=RELATIONAL_VS_PROPOSITIONAL),
    "rts-10v10-relational": Setting("rts", "10v10", "unpredictable", 800, **_RTS_SETTINGS,
                                    learners=RELATIONAL_VS_PROPOSITIONAL),
}


@dataclass(frozen=True)
class Budget:
    """How much of a setting to run: `full` as the thesis-sized run, `report` (40% of the episodes
    and half the evaluations, what fits a 2-core machine in a session), `smoke` for CI."""

    episodes: int | None
    """None: the setting's own episode count."""
    evaluations: int
    eval_matches: int
    """Evaluation matches per curve point (sides alternating); as many selection matches again."""
    max_ticks: int | None
    seeds: int
    share: float = 1.0
    """Of the setting's episodes, when `episodes` is None."""
    sweep_factors: tuple[float, ...] = (1.0,)
    """Step-size multipliers tried per learner (on `alpha` and `alpha_top` together)."""
    sweep_credit: tuple[tuple[float, float], ...] = ()
    """(gamma, trace_lambda) pairs tried with every step-size factor (empty: the setting's own);
    the distributed learners, which have no traces, try the pairs with lambda 0."""
    sweep_seeds: int = 1
    """Training seeds each sweep candidate runs on (the experiment's first ones)."""
    sweep_share: float = 0.25
    """Of the runs' episodes, the length of a sweep run."""


BUDGETS = {
    "full": Budget(None, 20, 20, None, 10, sweep_factors=(1.0, 0.25, 0.5, 2.0), sweep_seeds=3,
                   sweep_credit=((0.95, 0.0), (0.95, 0.8), (0.99, 0.8))),
    "report": Budget(None, 10, 10, None, 10, share=0.4, sweep_factors=(1.0, 0.5, 2.0), sweep_seeds=2,
                     sweep_credit=((0.95, 0.0), (0.95, 0.8), (0.99, 0.8))),
    "smoke": Budget(4, 2, 2, 40, 3, sweep_factors=(1.0, 2.0), sweep_seeds=1, sweep_share=0.5,
                    sweep_credit=((0.95, 0.0), (0.95, 0.8))),
}

# Two-sided 95% Student t quantiles by degrees of freedom (1..30); beyond, the normal 1.96.
_T95 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
        2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048, 2.045, 2.042]


def interval95(values: np.ndarray) -> float:
    """Half-width of the 95% confidence interval of the mean of `values` (0 for fewer than 2)."""
    n = len(values)
    if n < 2:
        return 0.0
    t = _T95[n - 2] if n - 1 <= len(_T95) else 1.96
    return float(t * np.std(values, ddof=1) / math.sqrt(n))


def mean_interval(values: Any) -> dict[str, float]:
    """The mean of `values` with its 95% interval: mean, ci95 (half-width), low and high."""
    values = np.asarray(values, dtype=np.float64)
    mean, half = float(values.mean()), interval95(values)
    return {"mean": round(mean, 4), "ci95": round(half, 4), "low": round(mean - half, 4), "high": round(mean + half, 4)}


def paired_difference(a: Any, b: Any) -> dict[str, float]:
    """Mean of a[k] - b[k] over paired seeds, with its 95% interval (a and b in the same seed order)."""
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        raise ValueError(f"paired values need the same seeds: {a.shape} against {b.shape}")
    return mean_interval(a - b)


def verdict(interval: dict[str, float]) -> str:
    """A claim that a difference is positive: holds, does not hold (the interval below 0) or not resolved."""
    if interval["low"] > 0:
        return "holds"
    if interval["high"] < 0:
        return "does not hold"
    return "not resolved"


CLAIMS = (
    ("CCs improve the learning rate over unary constraints only", "cgrl", "unary", "gain_area"),
    ("CGRL plays better than the learner with unary constraints only", "cgrl", "unary", "area"),
    ("the two-level system beats the single-level coordination-graph learner", "cgrl", "cg", "area"),
    ("coordinated learning beats independent learners", "cg", "independent", "area"),
    ("relational distributed learning gives better results than non-relational", "distrel", "distcgrl", "area"),
    ("relational distributed learning is ahead of the centralized learner", "distrel", "cgrl", "area"),
)
"""The thesis's claims as (claim, learner A, learner B, measure): the claim is that A - B > 0."""

MEASURES = {"area": "area under the curve", "gain_area": "area above its own start",
            "gain_final": "final minus start", "final": "final value"}


def curve_measures(episodes: np.ndarray, values: np.ndarray) -> dict[str, np.ndarray]:
    """Per seed (a row of `values`, one column per evaluation, the first at episode 0): start,
    final, area under the curve and the gains over the start; areas are means over the span."""
    start, final = values[:, 0], values[:, -1]
    if len(episodes) > 1:
        span = float(episodes[-1] - episodes[0])
        area = np.trapezoid(values, episodes, axis=1) / span
    else:
        area = values[:, 0]
    return {"start": start, "final": final, "area": area, "gain_final": final - start, "gain_area": area - start}


@dataclass(frozen=True)
class TrainJob:
    """One training run of an experiment, as a runner's job (`arena.tournament.runners.Job`)."""

    setup: TrainSetup
    force: bool = False
    """Start afresh over a run already in the folder; otherwise a run there is resumed."""
    watch: bool = False
    """Unused: a run calls no team that could be blamed for a crash (the runners set it)."""

    @property
    def id(self) -> str:
        """The run's folder below the experiment's, as one name (runs/cgrl/seed1 -> ...-runs-cgrl-seed1)."""
        return "-".join(Path(self.setup.out).parts[-4:])

    @property
    def out_dir(self) -> str:
        return str(self.setup.out)

    def describe(self) -> str:
        return f"{self.setup.learner} seed {self.setup.seed} ({self.setup.out})"

    @property
    def cost(self) -> float:
        """The matches the run has left to play (training episodes, then evaluation and selection
        matches), so that a runner starts the longest runs first (`runners.longest_first`)."""
        setup, done = self.setup, 0
        state_file = Path(setup.out) / "run.json"
        if not self.force and state_file.exists():
            try:
                done = int(json.loads(state_file.read_text())["episode"])
            except (OSError, ValueError, KeyError, TypeError):
                done = 0
        left = setup.episodes - done
        points = -(-left // setup.eval_every) + (done == 0) if setup.eval_matches else 0
        return float(left + (setup.eval_matches + (setup.select_matches or 0)) * points)

    def execute(self) -> dict[str, Any]:
        started, cpu = time.time(), time.process_time()
        try:
            # Resuming is also what a retry after a crash needs: it continues from the checkpoint.
            train(self.setup, resume=not self.force, force=self.force)
        except Exception as exc:
            record = self.failure(f"{type(exc).__name__}: {exc}", 1)
            record["traceback"] = traceback.format_exc(limit=-3)[-2000:]
            return record
        return {"id": self.id, "failed": None, "attempts": 1, "worker": f"{os.uname().nodename}:{os.getpid()}",
                "started": started, "seconds": time.time() - started, "cpu_seconds": time.process_time() - cpu}

    def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
        return {"id": self.id, "failed": reason, "attempts": attempts}


def _same_setup(folder: Path, setup: TrainSetup) -> bool:
    from ai.learners.train import _setup_data

    state = json.loads((folder / "run.json").read_text())
    return state["setup"] == json.loads(json.dumps(_setup_data(setup), default=str))


def _pending(setups: list[TrainSetup], force: bool) -> list[TrainJob]:
    """The runs still to do: finished ones are kept, killed ones resume, others' are refused."""
    jobs = []
    for setup in setups:
        folder = Path(setup.out)
        if (folder / "run.json").exists() and not force:
            if not _same_setup(folder, setup):
                raise ArenaError(f"{folder} holds a run with other settings (another budget?): pass --force to "
                                 "overwrite it, or choose another --out")
            if (folder / "team.npz").exists():
                continue
            jobs.append(TrainJob(setup))
        else:
            jobs.append(TrainJob(setup, force=force))
    return jobs


def _run_all(jobs: list[TrainJob], runner: Runner, progress: Callable[[str], None] | None, what: str) -> None:
    """Run `jobs` on `runner`; the first run that failed twice stops the experiment (one-line error)."""
    if not jobs:
        return
    by_id = {job.id: job for job in jobs}
    for record in runner.run(jobs):
        job = by_id[record["id"]]
        if record["failed"]:
            raise ArenaError(f"training run {job.describe()} failed {record['attempts']} times: {record['failed']} "
                             "(the finished runs are kept: run the experiment again to resume)")
        if progress:
            progress(f"{what}: {job.setup.learner} seed {job.setup.seed} done ({Path(job.setup.out).parent.name})")


def scaled_steps(config: LearnerConfig, factor: float) -> LearnerConfig:
    """`config` with both step sizes multiplied by `factor` (capped at 1)."""
    return replace(config, alpha=min(1.0, config.alpha * factor), alpha_top=min(1.0, config.alpha_top * factor))


@dataclass(frozen=True)
class SweepPoint:
    """One candidate of a learner's sweep: a step-size factor and, where swept, gamma and lambda."""

    factor: float
    gamma: float | None = None
    trace_lambda: float | None = None

    def config(self, base: LearnerConfig) -> LearnerConfig:
        """`base` with this candidate's step sizes, discount and trace decay."""
        scaled = scaled_steps(base, self.factor)
        if self.gamma is None or self.trace_lambda is None:
            return scaled
        return replace(scaled, gamma=self.gamma, trace_lambda=self.trace_lambda)

    @property
    def folder(self) -> str:
        return f"x{self.factor:g}" + ("" if self.gamma is None else f"-g{self.gamma:g}-l{self.trace_lambda:g}")

    @classmethod
    def chosen(cls, row: dict[str, Any]) -> "SweepPoint":
        """The candidate a sweep.json row chose."""
        return cls(row["chosen"], row.get("gamma"), row.get("trace_lambda"))


@dataclass(frozen=True)
class Plan:
    """The runs of one experiment: its sweep's and, once the sweep has chosen, its own."""

    name: str
    out: Path
    learners: tuple[str, ...]
    budget: Budget
    base: LearnerConfig
    """The setting's learner config, before the sweep scales its step sizes."""
    centralized_base: LearnerConfig
    """The same for the centralized learners (with the setting's `centralized_settings`)."""
    episodes: int
    credit: tuple[tuple[float, float], ...] = ()
    """The (gamma, trace_lambda) pairs the sweep tries (none when the user set either)."""
    envs: int | None = None
    """Every run trains on this many lanes of the batched engine (None: one match at a time)."""

    def sweep_points(self, learner: str) -> list[SweepPoint]:
        """A learner's sweep candidates: every step-size factor with every credit pair it can use."""
        pairs: list[tuple[float | None, float | None]] = [
            (g, lam) for g, lam in self.credit if learner in CENTRALIZED or lam == 0.0] or [(None, None)]
        return [SweepPoint(factor, g, lam) for factor in self.budget.sweep_factors for g, lam in pairs]

    def base_of(self, learner: str) -> LearnerConfig:
        """`learner`'s config before the sweep: the centralized learners' own, or every learner's."""
        return self.centralized_base if learner in CENTRALIZED else self.base

    def _setup(self, learner: str, seed: int, folder: Path, config: LearnerConfig, length: int,
               evaluate: bool) -> TrainSetup:
        setting = SETTINGS[self.name]
        return TrainSetup(setting.game, setting.scenario, learner, setting.opponent, length, seed, folder,
                          eval_every=max(1, length // self.budget.evaluations),
                          eval_matches=self.budget.eval_matches if evaluate else 0,
                          max_ticks=self.budget.max_ticks or setting.max_ticks, learner_config=config, envs=self.envs)

    def sweep_setups(self) -> dict[tuple[str, SweepPoint], list[TrainSetup]]:
        """Per (learner, candidate), the sweep's runs: training episodes only, on the first training seeds."""
        length = max(1, round(self.episodes * self.budget.sweep_share))
        return {(learner, point): [self._setup(learner, seed, self.out / "sweep" / learner / point.folder / f"seed{seed}",
                                               point.config(self.base_of(learner)), length, evaluate=False)
                                   for seed in range(1, self.budget.sweep_seeds + 1)]
                for learner in self.learners if len(points := self.sweep_points(learner)) > 1 for point in points}

    def run_setups(self, sweep: dict[str, Any]) -> list[TrainSetup]:
        """Every learner x seed, with the step sizes the sweep chose."""
        return [self._setup(learner, seed, self.out / "runs" / learner / f"seed{seed}",
                            SweepPoint.chosen(sweep[learner]).config(self.base_of(learner)) if learner in sweep
                            else self.base_of(learner),
                            self.episodes, evaluate=True)
                for learner in self.learners for seed in range(1, self.budget.seeds + 1)]


def plan_experiment(name: str, out: str | Path, budget: str = "full", learners: tuple[str, ...] | None = None,
                    learner_settings: dict[str, Any] | None = None, envs: int | None = None) -> Plan:
    """The runs of an experiment, its arguments checked (one-line errors naming the problem);
    `learner_settings` override the setting's `LearnerConfig` fields for every learner (e.g. the
    constraint library, or aiming); with `envs`, every run trains on that many lanes of the
    batched engine (`ai.learners.batched`)."""
    if name not in SETTINGS:
        raise ArenaError(f"unknown experiment {name!r} (known: {', '.join(SETTINGS)})")
    if budget not in BUDGETS:
        raise ArenaError(f"unknown budget {budget!r} (known: {', '.join(BUDGETS)})")
    setting, plan = SETTINGS[name], BUDGETS[budget]
    learners = tuple(learners or setting.learners)
    unknown = [learner for learner in learners if learner not in LEARNERS]
    if unknown:
        raise ArenaError(f"unknown learner {unknown[0]!r} (known: {', '.join(LEARNERS)})")
    if len(set(learners)) != len(learners):
        raise ArenaError(f"a learner is named twice in {', '.join(learners)}")
    if envs is not None:
        from ai.learners.batched import check_envs

        for learner in learners:
            envs = check_envs(envs, learner)
    from arena.games.config import config_from_data

    base = config_from_data(LearnerConfig, {**dict(setting.learner_settings), **(learner_settings or {})})
    centralized_base = config_from_data(LearnerConfig, {**dict(setting.learner_settings), **dict(setting.centralized_settings),
                                                        **(learner_settings or {})})
    if base.aim_targets and not domain_class(setting.game).aims:
        raise ArenaError(f"aim_targets is for games whose units aim, not {setting.game}")
    episodes = plan.episodes or max(1, round(setting.episodes * plan.share))
    # A discount or trace decay the user set is kept: the sweep then tries step sizes only.
    credit = () if {"gamma", "trace_lambda"} & set(learner_settings or {}) else plan.sweep_credit
    return Plan(name, Path(out), learners, plan, base, centralized_base, episodes, credit, envs)


def run_experiment(name: str, out: str | Path, *, budget: str = "full", workers: int | None = None,
                   learners: tuple[str, ...] | None = None, progress: Callable[[str], None] | None = None,
                   force: bool = False, learner_settings: dict[str, Any] | None = None,
                   runner: str | Runner | None = None, address: str | None = None,
                   envs: int | None = None) -> dict[str, Any]:
    """Sweep the step sizes, then run (or resume) every learner (default: the setting's) x seed of a
    setting, and write its curves, plot and summary.

    `runner` is a runner's name (``serial``, ``pool``, ``ray``) or a `Runner` (left open for the
    caller to close).  By default: ``serial`` for one worker, else ``pool`` with `workers` processes
    (default one per core); with ``ray``, `workers` bounds the runs at once (default the
    cluster's CPUs) and `address` names the cluster (default: the running Ray, or a new local one).
    `envs`: every run trains on that many lanes of the batched engine.
    """
    plan = plan_experiment(name, out, budget, learners, learner_settings, envs)
    if workers is not None and workers < 1:
        raise ArenaError(f"workers must be >= 1, got {workers}")
    if address and runner != "ray":
        raise ArenaError("an address is for the ray runner")
    owned = not isinstance(runner, Runner)
    if isinstance(runner, Runner):
        chosen = runner
    else:
        if runner is None:
            runner = "serial" if workers == 1 else "pool"
        chosen = make_runner(runner, workers, address=address)
    try:
        if force and plan.out.exists():
            for folder in ("runs", "sweep"):
                shutil.rmtree(plan.out / folder, ignore_errors=True)
            (plan.out / "sweep.json").unlink(missing_ok=True)
        sweep_setups = plan.sweep_setups()
        _run_all(_pending([s for group in sweep_setups.values() for s in group], force), chosen, progress, "sweep")
        sweep = summarize_sweep(sweep_setups, plan.learners)
        plan.out.mkdir(parents=True, exist_ok=True)
        (plan.out / "sweep.json").write_text(json.dumps(sweep, indent=1))
        _run_all(_pending(plan.run_setups(sweep), force), chosen, progress, "run")
    finally:
        if owned:
            chosen.close()
    return summarize(name, plan.out, plan.learners, seeds=plan.budget.seeds, sweep=sweep)


def summarize_sweep(setups: dict[tuple[str, SweepPoint], list[TrainSetup]], learners: tuple[str, ...]) -> dict[str, Any]:
    """Each learner's sweep: every candidate's mean training score over its seeds, and the chosen
    candidate (the best mean; a tie goes to the earlier one, the setting's own steps first):
    `chosen` is its step-size factor, and `gamma` and `trace_lambda` its credit, where swept."""
    sweep: dict[str, Any] = {}
    for learner in learners:
        candidates: list[dict[str, Any]] = []
        for (owner, point), group in setups.items():
            if owner != learner or not group:
                continue
            scores = [json.loads((Path(s.out) / "run.json").read_text()) for s in group]
            per_seed = [state["train_score"] / max(1, state["episode"]) for state in scores]
            config = group[0].learner_config
            candidates.append({"factor": point.factor, "alpha": config.alpha, "alpha_top": config.alpha_top,
                               "gamma": config.gamma, "trace_lambda": config.trace_lambda, "swept_credit": point.gamma is not None,
                               "episodes": group[0].episodes, "seeds": [s.seed for s in group],
                               "train_score": mean_interval(per_seed)})
        if candidates:
            best = max(candidates, key=lambda c: c["train_score"]["mean"])
            sweep[learner] = {"candidates": candidates, "chosen": best["factor"],
                              **({"gamma": best["gamma"], "trace_lambda": best["trace_lambda"]} if best["swept_credit"] else {})}
    return sweep


def summarize(name: str, out: Path, learners: tuple[str, ...], seeds: int,
              sweep: dict[str, Any] | None = None) -> dict[str, Any]:
    """Gather every run's curve into curves.csv, curve.png, summary.md and summary.json."""
    setting = SETTINGS[name]
    rows = []
    table = []
    measures: dict[str, dict[str, np.ndarray]] = {}
    for learner in learners:
        runs = []
        for seed in range(1, seeds + 1):
            folder = out / "runs" / learner / f"seed{seed}"
            state = json.loads((folder / "run.json").read_text())
            meta = json.loads(str(np.load(folder / "team.npz")["meta"]))
            curve = state["curve"]
            if not curve or curve[0]["episode"] != 0:
                raise ArenaError(f"{folder} holds a run without its episode-0 evaluation (made by older code): "
                                 "pass --force to run it again")
            best = next(row for row in curve if row["episode"] == state["best"]["episode"])
            runs.append({"curve": curve, "weights": meta["weight_count"], "best": best[setting.metric],
                         "best_episode": state["best"]["episode"], "config": state["setup"]["learner_config"],
                         "seconds_per_episode": state["seconds"] / max(1, state["episode"]),
                         "messages_per_tick": np.mean([row.get("messages_per_tick", 0.0) for row in curve[1:]])})
            rows += [{"setting": name, "learner": learner, "seed": seed, **row} for row in curve]
        episodes = np.array([row["episode"] for row in runs[0]["curve"]])
        if any(len(run["curve"]) != len(episodes) for run in runs):
            raise ArenaError(f"the runs of {learner} in {out} have curves of different lengths")
        values = np.array([[row[setting.metric] for row in run["curve"]] for run in runs])
        wins = np.array([[row["win_rate"] for row in run["curve"]] for run in runs])
        measures[learner] = curve_measures(episodes, values)
        table.append({
            "learner": learner,
            **{key: mean_interval(value) for key, value in measures[learner].items()},
            "best_checkpoint": mean_interval([run["best"] for run in runs]),
            "final_win_rate": round(float(wins[:, -1].mean()), 3),
            "start_win_rate": round(float(wins[:, 0].mean()), 3),
            "weights": int(runs[0]["weights"]),
            "alpha": runs[0]["config"]["alpha"], "alpha_top": runs[0]["config"]["alpha_top"],
            "constraints": runs[0]["config"].get("constraints", "v1"), "aim_targets": runs[0]["config"].get("aim_targets", 0),
            "seconds_per_episode": round(float(np.mean([r["seconds_per_episode"] for r in runs])), 4),
            "messages_per_tick": round(float(np.mean([r["messages_per_tick"] for r in runs])), 2),
            "episodes": episodes.tolist(), "mean": values.mean(axis=0).round(4).tolist(),
            "ci95": [round(interval95(values[:, k]), 4) for k in range(values.shape[1])],
        })
    comparisons = [{"a": a, "b": b, **{key: paired_difference(measures[a][key], measures[b][key])
                                       for key in ("area", "gain_area", "final")}}
                   for k, a in enumerate(learners) for b in learners[k + 1:]]
    claims: list[dict[str, Any]] = [{"claim": f"`{learner}` ends ahead of its own start", "a": learner, "b": None, "measure": "gain_final",
               "difference": mean_interval(measures[learner]["gain_final"])} for learner in learners]
    for text, a, b, measure in CLAIMS:
        if a in measures and b in measures:
            claims.append({"claim": text, "a": a, "b": b, "measure": measure,
                           "difference": paired_difference(measures[a][measure], measures[b][measure])})
    for claim in claims:
        claim["verdict"] = verdict(claim["difference"])
    _write_curves(out / "curves.csv", rows)
    _plot(out / "curve.png", name, setting, table)
    summary = {"experiment": name, "game": setting.game, "scenario": setting.scenario, "opponent": setting.opponent,
               "metric": setting.metric, "seeds": seeds, "learners": table, "comparisons": comparisons,
               "claims": claims, "sweep": sweep or {}}
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    (out / "summary.md").write_text(summary_markdown(summary))
    return summary


def _ci(value: dict[str, float]) -> str:
    return f"{value['mean']:+.2f} ± {value['ci95']:.2f}"


def summary_markdown(summary: dict[str, Any]) -> str:
    """The summary as Markdown: learners, paired differences, claims and the step-size sweep."""
    lines = [f"### {summary['experiment']}: {summary['game']} {summary['scenario']} vs {summary['opponent']}",
             "", (f"{summary['seeds']} seeds; constraint library {summary['learners'][0]['constraints']}, "
                  f"{summary['learners'][0]['aim_targets']} aimed holds; "
                  f"measure: {summary['metric']} of the greedy policy, both sides, on "
                  "evaluation seeds (disjoint from the training seeds and from the selection seeds that pick best.npz); "
                  "± is a 95% interval over the seeds."), "",
             ("| learner | start (episode 0) | final | final − start | area above start | area under curve | "
              "best.npz | win rate start → final | weights | alpha / alpha_top | s / episode | messages / tick |"),
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in summary["learners"]:
        lines.append(f"| {row['learner']} | {_ci(row['start'])} | {_ci(row['final'])} | {_ci(row['gain_final'])} | "
                     f"{_ci(row['gain_area'])} | {_ci(row['area'])} | {_ci(row['best_checkpoint'])} | "
                     f"{row['start_win_rate']:.2f} → {row['final_win_rate']:.2f} | {row['weights']} | "
                     f"{row['alpha']:g} / {row['alpha_top']:g} | {row['seconds_per_episode']:.3f} | "
                     f"{row.get('messages_per_tick', 0.0):.1f} |")
    if summary.get("comparisons"):
        lines += ["", "Paired differences (A − B over the same seeds):", "",
                  "| A − B | area under curve | area above start | final |", "|---|---|---|---|"]
        for row in summary["comparisons"]:
            lines.append(f"| {row['a']} − {row['b']} | {_ci(row['area'])} | {_ci(row['gain_area'])} | {_ci(row['final'])} |")
    if summary.get("claims"):
        lines += ["", "| claim | measure | difference (95%) | verdict |", "|---|---|---|---|"]
        for row in summary["claims"]:
            pair = f"{row['a']} − {row['b']}, " if row["b"] else ""
            lines.append(f"| {row['claim']} | {pair}{MEASURES[row['measure']]} | {_ci(row['difference'])} | "
                         f"**{row['verdict']}** |")
    if summary.get("sweep"):
        lines += ["", ("Step-size sweep, with the discount and the trace decay where swept (mean training score "
                       "difference over the training episodes of short runs, training seeds only; ± over the sweep's "
                       "seeds):"), "", "| learner | factor: alpha / alpha_top, gamma, lambda → training score | chosen |",
                  "|---|---|---|"]
        for learner, row in summary["sweep"].items():
            # One seed has no interval: its score alone.
            tried = "; ".join(f"x{c['factor']:g}: {c['alpha']:g} / {c['alpha_top']:g}, {c['gamma']:g}, "
                              f"{c['trace_lambda']:g} → "
                              + (_ci(c["train_score"]) if len(c["seeds"]) > 1 else f"{c['train_score']['mean']:+.2f}")
                              for c in row["candidates"])
            credit = f", gamma {row['gamma']:g}, lambda {row['trace_lambda']:g}" if "gamma" in row else ""
            lines.append(f"| {learner} | {tried} | x{row['chosen']:g}{credit} |")
    return "\n".join(lines) + "\n"


def _write_curves(path: Path, rows: list[dict[str, Any]]) -> None:
    if not rows:
        return
    with open(path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def _plot(path: Path, name: str, setting: Setting, table: list[dict[str, Any]]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(figsize=(7, 4.2), dpi=110)
    for row in table:
        episodes, mean, ci = np.array(row["episodes"]), np.array(row["mean"]), np.array(row["ci95"])
        axes.plot(episodes, mean, label=row["learner"])
        axes.fill_between(episodes, mean - ci, mean + ci, alpha=0.2)
    axes.axhline(0, color="grey", linewidth=0.6)
    axes.set_xlabel("training episodes")
    axes.set_ylabel(domain_class(setting.game).curve_label)
    # Two lines, so that the longer setting names fit the figure's width.
    axes.set_title(f"{name}\ngreedy policy vs {setting.opponent} (mean, 95% band)", fontsize=10)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path)
    plt.close(figure)
