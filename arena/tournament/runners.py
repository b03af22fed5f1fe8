"""Runners: where a tournament's matches (or an experiment's training runs) are played, behind one interface.

    runner.run(jobs) -> an iterator of records, yielded as the jobs finish (in any order)

A job is any picklable `Job`: a tournament's `MatchJob`, or an experiment's training run
(`ai.learners.experiment.TrainJob`).  It runs itself (`execute`, which never raises: an error is
a failed record) and says what its failed record is (`failure`); the runners below only schedule,
retry and isolate, so every kind of job gets the same crash handling on every runner.

* `SerialRunner`: one match after the other in this process (no crash isolation: a team that
  kills its process kills the tournament; for debugging and tiny tournaments).
* `PoolRunner`: local worker processes (default: one per core), started with forkserver (spawn
  where there is none).  Each worker is its own single-process `ProcessPoolExecutor`, so that a
  worker that dies (a segfault, `os._exit`, the OOM killer) breaks only its own executor: the
  `BrokenProcessPool` names exactly the match it was playing, and no other match is lost.
* `RayRunner`: Ray tasks on a local or remote Ray cluster (the optional ``ray`` extra).

The pool and Ray runners start the jobs that declare a `cost` longest first (`longest_first`):
with runs of unequal length, the longest started last would leave the other workers idle at the
end.  Every runner retries a failed match once (a crashed worker: in a fresh worker process), then
yields it as a failed record with its reason.  A team that raises, hangs or sends garbage does
not fail the match: the match loop makes it forfeit, and it loses that match.  A team that kills
its worker (pool and Ray) loses it too: each call into a team is counted in a memory-mapped file
of the match (`_CallCounter`), and when the worker dies while exactly one team's code was
running, that team forfeits the failed match (`failed_record`).  Workers ignore
SIGINT (the tournament's process stops them) and exit when the tournament's process dies, so a
`kill -9` of the tournament leaves no worker behind.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import concurrent.futures as cf
import dataclasses
import multiprocessing
import os
import signal
import socket
import threading
import time
import traceback
from collections import deque
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping, Protocol, Sequence

from arena.games.base import ArenaError
from arena.match.runner import TimeBudget

MAX_ATTEMPTS = 2
"""A failed match is played at most twice: once, and one retry."""

REPLAY_DIR = "replays"


class Job(Protocol):
    """What a runner can run: picklable, with an id, a folder and these two methods."""

    @property
    def id(self) -> str:
        """Unique among the jobs of one `run`."""
        ...

    @property
    def out_dir(self) -> str:
        """The job's folder, on a filesystem that every worker shares (the crash-blame file lives there)."""
        ...

    @property
    def watch(self) -> bool:
        """Set by the runners that isolate jobs in worker processes (a match then counts its team calls)."""
        ...

    def execute(self) -> dict[str, Any]:
        """Do the job in this process; return its record (``failed``: None, or the reason). Never raises."""
        ...

    def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
        """The record of this job when it could not be done (its worker died, or it was cancelled)."""
        ...


def longest_first(jobs: Iterable[Job]) -> list[Job]:
    """The order in which the pool and Ray runners start `jobs`: the jobs that say what they cost
    (a `cost` attribute, in any unit shared by the jobs of one `run`) longest first, so that a
    long job does not start last and leave the other workers idle at the end; jobs of equal cost,
    and jobs without one, keep their order (a job's result does not depend on it)."""
    return sorted(jobs, key=lambda job: -float(getattr(job, "cost", 0.0) or 0.0))


def execute_job(job: Job) -> dict[str, Any]:
    """The one function the workers run (module level, so that every runner can pickle it)."""
    return job.execute()


@dataclass(frozen=True)
class MatchJob:
    """Everything a worker needs to play one scheduled match (picklable plain data)."""

    id: str
    index: int
    round: int
    teams: tuple[str, str]
    """The entrants' names, side 0 then side 1."""
    specs: tuple[str, str]
    seed: int
    game: str
    scenario: str | None
    out_dir: str
    overrides: Mapping[str, Any] = field(default_factory=dict)
    budget: TimeBudget = field(default_factory=TimeBudget)
    modules: tuple[str, ...] = ()
    replays: bool = True
    watch: bool = False
    """Count calls into the teams in a file, so that a crash can be blamed (`read_blame`)."""

    @property
    def replay_stem(self) -> str:
        from replays.naming import slug

        return f"{self.id}_{slug(self.teams[0])}-vs-{slug(self.teams[1])}"

    def execute(self) -> dict[str, Any]:
        return play_job(self)

    def failure(self, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
        return failed_record(self, reason, attempts, blame)


def default_workers() -> int:
    """One worker per core this process may run on."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def base_record(job: MatchJob) -> dict[str, Any]:
    return {
        "id": job.id,
        "index": job.index,
        "round": job.round,
        "teams": list(job.teams),
        "specs": list(job.specs),
        "seed": job.seed,
    }


def failed_record(job: MatchJob, reason: str, attempts: int, blame: int | None = None) -> dict[str, Any]:
    """The record of a match that could not be played to its end, with its reason.

    `blame` is the side whose team's code was running when the worker died, if one was: that
    team forfeits (the other wins, ``end_reason`` "crash"); otherwise the match has no winner
    and is left out of the ratings.
    """
    record = {**base_record(job), "winner": None, "winner_side": None, "score": None, "ticks": None,
              "end_reason": "failed", "forfeit": None, "replay": None, "failed": reason, "attempts": attempts}
    if blame in (0, 1):
        record.update(winner=job.teams[1 - blame], winner_side=1 - blame, end_reason="crash",
                      forfeit={"team": blame, "reason": f"{job.teams[blame]} crashed its worker: {reason}"})
    return record


def _remove_stale_replays(directory: Path, stem: str) -> None:
    """A match that is played again (resumed, retried) replaces its unfinished or unrecorded replay."""
    for name in (f"{stem}.mcap", f"{stem}.mcap.part"):
        try:
            (directory / name).unlink()
        except FileNotFoundError:
            pass


INFLIGHT_DIR = ".inflight"


class _CallCounter:
    """Calls into each side's team still running, in a small memory-mapped file of the match.

    The pages of a shared mapping outlive the process that writes them, so after a worker dies
    the tournament reads the file (`read_blame`) to tell which team's code was running.  It is
    written only through memory, never with a system call, so counting costs nothing per tick.
    """

    def __init__(self, path: Path):
        import mmap

        path.parent.mkdir(parents=True, exist_ok=True)
        with open(path, "wb") as f:
            f.write(b"\0" * 8)
        self.path = path
        self._file = open(path, "r+b")
        self._map = mmap.mmap(self._file.fileno(), 8)
        self.counts = memoryview(self._map).cast("i")

    def __getitem__(self, side: int) -> int:
        return self.counts[side]

    def __setitem__(self, side: int, value: int) -> None:
        self.counts[side] = value

    def close(self) -> None:
        self.counts.release()
        self._map.close()
        self._file.close()
        try:
            self.path.unlink()
        except FileNotFoundError:
            pass


def _inflight_path(job: Job) -> Path:
    return Path(job.out_dir) / INFLIGHT_DIR / f"{job.id}.calls"


def _clear_inflight(job: Job) -> None:
    """Before a match is submitted: no counter file (so its appearance means the match started)."""
    try:
        _inflight_path(job).unlink()
    except OSError:
        pass


def _has_started(job: Job) -> bool:
    return _inflight_path(job).exists()


class _Clock:
    """When each running match started (its counter file appeared), for `match_timeout_s`."""

    def __init__(self, timeout_s: float | None):
        self.timeout_s = timeout_s
        self._began: dict[Any, float] = {}

    def overdue(self, key: Any, job: Job, now: float) -> bool:
        began = self._began.get(key)
        if began is None:
            if not _has_started(job):
                return False  # still waiting for a worker: not playing yet
            began = self._began[key] = now
        return self.timeout_s is not None and now - began > self.timeout_s

    def forget(self, key: Any) -> None:
        self._began.pop(key, None)


def read_blame(job: Job) -> int | None:
    """After a worker died playing `job`: the side whose team's code was running, if exactly one was."""
    path = _inflight_path(job)
    try:
        data = path.read_bytes()
    except OSError:
        return None
    try:
        path.unlink()
    except OSError:
        pass
    if len(data) < 8:
        return None
    import struct

    counts = struct.unpack("=ii", data[:8])
    running = [side for side in (0, 1) if counts[side] > 0]
    return running[0] if len(running) == 1 else None


class _Watched:
    """A team whose every call is counted in a `_CallCounter` (the proxy forwards everything else)."""

    def __init__(self, team: Any, side: int, counter: Any):
        self._team, self._side, self._counter = team, side, counter
        self.spec = getattr(team, "spec", "")
        self.learns = getattr(team, "learns", False)

    def _call(self, method: str, *args: Any) -> Any:
        counter, side = self._counter, self._side
        counter[side] += 1
        try:
            return getattr(self._team, method)(*args)
        finally:
            counter[side] -= 1

    def reset(self, info: Any, seed: int) -> None:
        return self._call("reset", info, seed)

    def act(self, observation: Any) -> Any:
        return self._call("act", observation)

    def reward(self, *args: Any) -> None:
        return self._call("reward", *args)

    def end(self, result: Any) -> None:
        return self._call("end", result)

    def close(self) -> None:
        return self._call("close")

    def __getattr__(self, name: str) -> Any:
        return getattr(self._team, name)


class _TeamBuildError(Exception):
    """A team could not be built in the worker: its side is to blame."""

    def __init__(self, side: int, exc: Exception):
        super().__init__(f"team {side} could not be built: {type(exc).__name__}: {exc}")
        self.side = side


def _make_teams(job: MatchJob, game: str, counter: _CallCounter | None) -> list[Any]:
    """The two teams, each call into them counted in `counter` (if any)."""
    from ai.registry import make_team

    teams: list[Any] = []
    try:
        for side, spec in enumerate(job.specs):
            if counter is not None:
                counter[side] += 1
            try:
                team = make_team(spec, game)
            except Exception as exc:
                raise _TeamBuildError(side, exc) from exc
            finally:
                if counter is not None:
                    counter[side] -= 1
            teams.append(_Watched(team, side, counter) if counter is not None else team)
    except _TeamBuildError:
        for team in teams:
            try:
                team.close()
            except Exception:
                pass
        raise
    return teams


def play_job(job: MatchJob) -> dict[str, Any]:
    """Play one match and return its record; an error becomes a failed record, never an exception."""
    counter: _CallCounter | None = None
    teams: list[Any] | None = None
    try:
        from arena.games import get_game
        from arena.match.loop import Match, MatchSetup
        from arena.tournament.plan import import_modules

        import_modules(job.modules)
        if job.watch:
            counter = _CallCounter(_inflight_path(job))
        teams = _make_teams(job, get_game(job.game).name, counter)
        sinks = []
        out_dir = Path(job.out_dir)
        if job.replays:
            from replays import ReplayWriter

            directory = out_dir / REPLAY_DIR
            directory.mkdir(parents=True, exist_ok=True)
            _remove_stale_replays(directory, job.replay_stem)
            sinks.append(ReplayWriter(directory, name=job.replay_stem))
        setup = MatchSetup(game=job.game, teams=(job.specs[0], job.specs[1]), scenario=job.scenario, seed=job.seed,
                           overrides=dict(job.overrides), budget=job.budget)
        match = Match(setup, sinks, teams=teams)
        teams = None  # from here on the match closes them
        result = match.run()
        if counter is not None:
            counter.close()
            counter = None
    except Exception as exc:
        for team in teams or ():
            try:
                team.close()
            except Exception:
                pass
        if counter is not None:
            counter.close()
        blame = exc.side if isinstance(exc, _TeamBuildError) else None
        reason = str(exc) if blame is not None else f"{type(exc).__name__}: {exc}"
        tb = traceback.format_exc(limit=-3)
        record = failed_record(job, reason, 1, blame)
        record["traceback"] = tb[-2000:]
        return record
    winner = result.get("winner")
    replay = result.get("replay")
    if replay is not None:
        try:
            replay = os.path.relpath(replay, job.out_dir)
        except ValueError:  # another drive (Windows)
            replay = str(replay)
    record = {
        **base_record(job),
        "winner": job.teams[winner] if winner is not None else None,
        "winner_side": winner,
        "score": result.get("score"),
        "ticks": result.get("ticks"),
        "end_reason": result.get("end_reason"),
        "forfeit": result.get("forfeit"),
        "replay": replay,
        "failed": None,
        "attempts": 1,
        "stats": result.get("stats"),
        "timing": result.get("timing"),
        "final_hash": result.get("final_hash"),
        "worker": f"{socket.gethostname()}:{os.getpid()}",
    }
    if result.get("sink_errors"):
        record["sink_errors"] = result["sink_errors"]
    return record


class Runner(ABC):
    """Runs jobs (matches, training runs); `run` yields their records as they finish."""

    name = "runner"
    workers = 1

    @abstractmethod
    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        """Play `jobs`, yielding each record as its match finishes (in any order)."""

    def describe(self) -> str:
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"

    def close(self) -> None:
        """Stop the workers."""

    def __enter__(self) -> "Runner":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class SerialRunner(Runner):
    """Every match in this process, one after the other."""

    name = "serial"

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        for job in jobs:
            for attempt in range(1, MAX_ATTEMPTS + 1):
                record = execute_job(job)
                record["attempts"] = attempt
                if not record["failed"]:
                    break
            yield record


# -- the local process pool ------------------------------------------------------------------

def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a killed process that nobody has reaped yet is a zombie: gone all the same
        with open(f"/proc/{pid}/stat", "rb") as f:
            return f.read().rsplit(b")", 1)[-1].split()[0] != b"Z"
    except (OSError, IndexError):
        return True


def _watch_tournament(pid: int) -> None:
    # With forkserver our parent is the fork server, which outlives a killed tournament while
    # any worker lives: watch the tournament's own process instead.
    while True:
        time.sleep(0.25)
        if not _alive(pid):
            os._exit(1)


def _worker_init(tournament_pid: int | None = None) -> None:
    """In each worker: ignore Ctrl-C (the tournament stops us) and exit when the tournament dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if tournament_pid is not None:
        threading.Thread(target=_watch_tournament, args=(tournament_pid,), name="tournament-watch", daemon=True).start()


def _warm_up() -> int:
    """Import what a match needs (run once in each new worker, off the clock of a match)."""
    import arena.match.loop  # noqa: F401
    import replays  # noqa: F401
    from ai.registry import list_teams

    list_teams()
    return os.getpid()


def _context(start_method: str | None) -> Any:
    methods = multiprocessing.get_all_start_methods()
    method = start_method or ("forkserver" if "forkserver" in methods else "spawn")
    if method not in methods:
        raise ArenaError(f"start method {method!r} is not available here (available: {', '.join(methods)})")
    context = multiprocessing.get_context(method)
    if method == "forkserver":
        context.set_forkserver_preload(["arena.tournament.runners", "arena.match.loop", "replays"])
    return context


def _describe_exit(code: int | None) -> str:
    if code is None:
        return "worker process died"
    if code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = str(-code)
        return f"worker process killed by signal {name}"
    return f"worker process exited with status {code}"


class _Lane:
    """One worker process: a single-process executor, so that its crash names its match."""

    def __init__(self, context: Any):
        self.executor = cf.ProcessPoolExecutor(max_workers=1, mp_context=context, initializer=_worker_init,
                                               initargs=(os.getpid(),))
        self.processes: list[Any] = []
        self.warm = self.executor.submit(_warm_up)
        self._snapshot()

    def _snapshot(self) -> None:
        procs = getattr(self.executor, "_processes", None) or {}
        if procs:
            self.processes = list(procs.values())

    def submit(self, job: Job) -> cf.Future:
        """Submit a job; a worker that is already dead gives a future failing with BrokenProcessPool."""
        try:
            future = self.executor.submit(execute_job, dataclasses.replace(job, watch=True))  # type: ignore[type-var]
        except BrokenProcessPool as exc:
            future = cf.Future()
            future.set_exception(exc)
        self._snapshot()
        return future

    def started(self) -> bool:
        """True once the worker has finished its warm-up (so it died in a match, not at start)."""
        return self.warm.done() and not self.warm.cancelled() and self.warm.exception() is None

    def exit_reason(self) -> str:
        for process in self.processes:
            process.join(timeout=1.0)
            if process.exitcode is not None:
                return _describe_exit(process.exitcode)
        return "worker process died"

    def kill(self) -> None:
        self._snapshot()
        for process in self.processes:
            try:
                process.kill()
            except Exception:
                pass
        try:
            self.executor.shutdown(wait=False, cancel_futures=True)
        except Exception:
            pass
        for process in self.processes:
            try:
                process.join(timeout=2.0)
            except Exception:
                pass

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)


class PoolRunner(Runner):
    """A pool of local worker processes (default: one per core).

    `match_timeout_s` (default none) bounds a match's wall-clock time from the moment it starts
    in its worker (not from when it was queued): a worker still playing then is killed and the
    match counts as crashed (retried once, then failed).  The time budgets inside the match
    normally end it long before.
    """

    name = "pool"

    MAX_START_FAILURES = 3
    """Workers in a row that die before they can play: the pool gives up (an environment problem)."""

    def __init__(self, workers: int | None = None, *, start_method: str | None = None,
                 match_timeout_s: float | None = None):
        self.workers = int(workers) if workers else default_workers()
        if self.workers < 1:
            raise ArenaError("--workers must be at least 1")
        self.match_timeout_s = match_timeout_s
        self._start_failures = 0
        self._context = _context(start_method)
        self._lanes: list[_Lane | None] = [None] * self.workers

    def _lane(self, k: int) -> _Lane:
        lane = self._lanes[k]
        if lane is None:
            lane = self._lanes[k] = _Lane(self._context)
        return lane

    def start(self) -> None:
        """Start every worker now (they start on first use otherwise)."""
        for k in range(self.workers):
            self._lane(k)
        for lane in self._lanes:
            try:
                lane.warm.result()
            except Exception:
                pass

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        pending: deque[tuple[Job, int]] = deque((job, 1) for job in longest_first(jobs))
        reserved: dict[int, tuple[Job, int]] = {}
        """A crashed match's retry, kept for the fresh worker that replaced the crashed one."""
        running: dict[cf.Future, tuple[int, Job, int, float]] = {}
        busy: set[int] = set()
        timed_out: set[cf.Future] = set()
        clock = _Clock(self.match_timeout_s)
        try:
            while pending or reserved or running:
                for k in range(self.workers):
                    if k in busy:
                        continue
                    if k in reserved:
                        job, attempt = reserved.pop(k)
                    elif pending:
                        job, attempt = pending.popleft()
                    else:
                        continue
                    _clear_inflight(job)
                    future = self._lane(k).submit(job)
                    running[future] = (k, job, attempt, time.monotonic())
                    busy.add(k)
                if not running:
                    continue
                timeout = 0.5 if self.match_timeout_s else None
                done, _ = cf.wait(list(running), timeout=timeout, return_when=cf.FIRST_COMPLETED)
                for future in done:
                    k, job, attempt, _started = running.pop(future)
                    clock.forget(future)
                    busy.discard(k)
                    record: dict[str, Any] | None = None
                    crashed = False
                    blame: int | None = None
                    try:
                        record = future.result()
                        record["attempts"] = attempt
                        reason = record["failed"]
                    except (BrokenProcessPool, cf.CancelledError):
                        crashed = True
                        lane = self._lanes[k]
                        if future in timed_out:
                            reason = f"timed out after {self.match_timeout_s:g} s (worker killed)"
                        else:
                            reason = lane.exit_reason() if lane is not None else "worker process died"
                        started = lane is not None and lane.started()
                        if lane is not None:
                            lane.kill()
                        blame = read_blame(job)
                        self._lanes[k] = None
                        if not started and future not in timed_out:
                            # The worker died before it could play: not the match's fault.
                            self._start_failures += 1
                            if self._start_failures >= self.MAX_START_FAILURES:
                                raise ArenaError(
                                    f"worker processes die before they can play a match ({reason}); a script "
                                    "that runs a PoolRunner needs the `if __name__ == \"__main__\":` guard") from None
                            reserved[k] = (job, attempt)
                            continue
                        self._start_failures = 0
                    except Exception as exc:  # e.g. a job that cannot be pickled
                        reason = f"{type(exc).__name__}: {exc}"
                    if record is not None and not reason:
                        yield record
                        continue
                    if attempt < MAX_ATTEMPTS:
                        if crashed:
                            reserved[k] = (job, attempt + 1)  # in the fresh worker of lane k
                        else:
                            pending.appendleft((job, attempt + 1))
                        continue
                    yield record if record is not None else job.failure(reason, attempt, blame)
                if self.match_timeout_s:
                    now = time.monotonic()
                    for future, (k, job, _attempt, _submitted) in list(running.items()):
                        if future not in timed_out and clock.overdue(future, job, now):
                            timed_out.add(future)
                            lane = self._lanes[k]
                            if lane is not None:
                                lane.kill()
        finally:
            if running:  # interrupted: stop the matches still being played
                for k, *_ in list(running.values()):
                    lane = self._lanes[k]
                    if lane is not None:
                        lane.kill()
                        self._lanes[k] = None

    def close(self) -> None:
        for k, lane in enumerate(self._lanes):
            if lane is not None:
                try:
                    lane.close()
                except Exception:
                    lane.kill()
                self._lanes[k] = None


# -- Ray -------------------------------------------------------------------------------------

class RayRunner(Runner):
    """Matches as Ray tasks: ``ray.init(address)`` (or the running Ray), one CPU a match.

    Workers must be able to import arena (the same version): install it on every node, or start
    the cluster from this checkout.  The tournament folder must be on a filesystem that the
    nodes share, since each worker writes its match's replay there.  A crashed Ray worker is
    retried once (as a new task), then recorded as failed.

    `worker_niceness` is the nice value of the workers that play the jobs; None (the default)
    keeps Ray's own, 15, at which its workers yield the CPU to its daemons and to everything else
    at nice 0.  On an idle machine that is the faster choice; on a busy one a CPU-bound job at 15
    loses the CPU to other work, and 0 (a plain process pool's) keeps its share (bench/README.md,
    "Experiments on Ray", session 10).  A value reaches the workers as Ray's own setting
    (``RAY_worker_niceness`` in the tasks' runtime environment, merged with the job's), so Ray
    starts workers of their own for these tasks.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int | None = None, *,
                 match_timeout_s: float | None = None, worker_niceness: int | None = None, **init_options: Any):
        if worker_niceness is not None and (type(worker_niceness) is not int or not 0 <= worker_niceness <= 19):
            raise ArenaError(f"worker_niceness must be None or a nice value from 0 to 19, got {worker_niceness!r}")
        self.match_timeout_s = match_timeout_s
        self.worker_niceness = worker_niceness
        try:
            import ray
        except ImportError:
            raise ArenaError("the Ray runner needs Ray: pip install 'arena[ray]'") from None
        self._ray = ray
        self._owner = False
        if not ray.is_initialized():
            import logging

            options = {"include_dashboard": False, "logging_level": logging.WARNING, **init_options}
            if address:
                options["address"] = address
            ray.init(**options)
            self._owner = True
        task_options: dict[str, Any] = {"num_cpus": 1, "max_retries": 0}
        if worker_niceness is not None:
            task_options["runtime_env"] = {"env_vars": {"RAY_worker_niceness": str(worker_niceness)}}
        self._task = ray.remote(**task_options)(execute_job)
        self.workers = int(workers) if workers else max(1, int(ray.cluster_resources().get("CPU", 1)))

    def run(self, jobs: Sequence[Job]) -> Iterator[dict[str, Any]]:
        ray = self._ray
        pending: deque[tuple[Job, int]] = deque((job, 1) for job in longest_first(jobs))
        running: dict[Any, tuple[Job, int, float]] = {}
        timed_out: set[Any] = set()
        clock = _Clock(self.match_timeout_s)
        try:
            while pending or running:
                while pending and len(running) < self.workers:
                    job, attempt = pending.popleft()
                    _clear_inflight(job)
                    ref = self._task.remote(dataclasses.replace(job, watch=True))  # type: ignore[type-var]
                    running[ref] = (job, attempt, time.monotonic())
                timeout = 0.5 if self.match_timeout_s else None
                ready, _ = ray.wait(list(running), num_returns=1, timeout=timeout)
                for ref in ready:
                    job, attempt, _started = running.pop(ref)
                    clock.forget(ref)
                    record: dict[str, Any] | None = None
                    blame: int | None = None
                    try:
                        record = ray.get(ref)
                        record["attempts"] = attempt
                        reason = record["failed"]
                    except ray.exceptions.RayError as exc:
                        text = str(exc).strip()
                        reason = f"ray: {type(exc).__name__}: {text.splitlines()[0] if text else ''}"
                        if ref in timed_out:
                            reason = f"timed out after {self.match_timeout_s:g} s (task cancelled)"
                        blame = read_blame(job)
                    if record is not None and not reason:
                        yield record
                    elif attempt < MAX_ATTEMPTS:
                        pending.appendleft((job, attempt + 1))
                    else:
                        yield record if record is not None else job.failure(reason, attempt, blame)
                if self.match_timeout_s:
                    now = time.monotonic()
                    for ref, (job, _attempt, _submitted) in list(running.items()):
                        if ref not in timed_out and clock.overdue(ref, job, now):
                            timed_out.add(ref)
                            ray.cancel(ref, force=True)
        finally:
            for ref in running:
                try:
                    ray.cancel(ref, force=True)
                except Exception:
                    pass

    def close(self) -> None:
        if self._owner and self._ray.is_initialized():
            self._ray.shutdown()
            self._owner = False


RUNNERS = ("serial", "pool", "ray")


def make_runner(name: str = "pool", workers: int | None = None, *, address: str | None = None,
                match_timeout_s: float | None = None) -> Runner:
    """A runner by name: ``serial``, ``pool`` (default) or ``ray``."""
    if name == "serial":
        return SerialRunner()
    if name == "pool":
        return PoolRunner(workers, match_timeout_s=match_timeout_s)
    if name == "ray":
        return RayRunner(address, workers, match_timeout_s=match_timeout_s)
    raise ArenaError(f"unknown runner {name!r} (known: {', '.join(RUNNERS)})")


def jobs_for(entries: Iterable[Any], plan: Any, out_dir: str | Path, replays: bool = True) -> list[MatchJob]:
    """Match jobs for schedule entries of `plan`."""
    out = str(Path(out_dir).resolve())
    return [MatchJob(id=e.id, index=e.index, round=e.round, teams=e.teams,
                     specs=(plan.spec_of(e.teams[0]), plan.spec_of(e.teams[1])), seed=e.seed, game=plan.game,
                     scenario=plan.scenario, out_dir=out, overrides=dict(plan.overrides), budget=plan.budget,
                     modules=plan.modules, replays=replays) for e in entries]
