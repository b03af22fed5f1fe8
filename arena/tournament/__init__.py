"""Tournaments: round robin, gauntlet and Swiss; resumable after a kill; rated with uncertainty.

    plan = load_plan("examples/tournament.toml")          # or plan_from_data({...})
    summary = run_tournament(plan, "runs/tournaments/x", PoolRunner(workers=2))
    summary = run_tournament(plan, "runs/tournaments/x", resume=True)   # after a kill
    list_tournaments("runs/tournaments")                  # for the lobby

A tournament folder holds:

    plan.json        the plan and the schedule (round robin, gauntlet), written first
    results.jsonl    one line per finished match, fsynced as it finishes (see results.py)
    replays/         every match's replay, named <match id>_<team0>-vs-<team1>.mcap
    standings.json   the summary (standings, matrix, side ratings, statistics), at the end
    leaderboard.md, leaderboard.csv, matches.csv
    .lock            held (flock) by the process running the tournament

See docs/tournaments.md.
"""

from __future__ import annotations

import json
import os
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping

from arena.games.base import ArenaError
from arena.tournament.plan import (
    FORMATS,
    PLAN_FORMAT,
    Entrant,
    MatchEntry,
    Plan,
    load_plan,
    plan_from_data,
    schedule,
    swiss_round,
    validate_plan,
)
from arena.tournament.report import leaderboard_markdown, leaderboard_text, summarize, write_reports
from arena.tournament.results import RESULTS_NAME, ResultsFile, latest_by_id, read_results
from arena.tournament.runners import MatchJob, PoolRunner, RayRunner, Runner, SerialRunner, jobs_for, make_runner

PLAN_NAME = "plan.json"
LOCK_NAME = ".lock"


class TournamentBusy(ArenaError):
    """Another process is running this tournament."""


# -- the folder ------------------------------------------------------------------------------

def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(data, f, indent=2, sort_keys=True)
        f.write("\n")
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def read_plan(out_dir: str | Path) -> Plan:
    """The plan stored in a tournament folder."""
    path = Path(out_dir) / PLAN_NAME
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ArenaError(f"{out_dir} is not a tournament folder (no {PLAN_NAME})") from None
    except ValueError as exc:
        raise ArenaError(f"{path}: not valid JSON: {exc}") from None
    if data.get("format") != PLAN_FORMAT:
        raise ArenaError(f"{path}: not an {PLAN_FORMAT} plan")
    return plan_from_data(data["plan"], validate=False)


class _Lock:
    """An exclusive flock on the folder's .lock while a tournament runs (released by any exit, even kill -9)."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / LOCK_NAME
        self._file: Any = None

    def acquire(self) -> None:
        self._file = open(self.path, "a+")
        try:
            import fcntl
        except ImportError:  # pragma: no cover - Windows: no lock
            return
        try:
            fcntl.flock(self._file.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._file.seek(0)
            holder = self._file.read().strip()
            self._file.close()
            self._file = None
            raise TournamentBusy(f"the tournament in {self.path.parent} is running in another process"
                                 + (f" ({holder})" if holder else "")) from None
        self._file.seek(0)
        self._file.truncate()
        self._file.write(f"pid {os.getpid()}\n")
        self._file.flush()

    def release(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None


def is_running(out_dir: str | Path) -> bool:
    """True while some process holds the tournament folder's lock."""
    path = Path(out_dir) / LOCK_NAME
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        return False
    try:
        f = open(path, "r")
    except FileNotFoundError:
        return False
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            return True
        fcntl.flock(f.fileno(), fcntl.LOCK_UN)
    return False


# -- running ---------------------------------------------------------------------------------

def _batches(plan: Plan, done: Mapping[str, Mapping[str, Any]]) -> Iterator[list[MatchEntry]]:
    """The schedule in batches that can run at once: everything, or one Swiss round at a time.

    A Swiss round is paired only when every match of the rounds before it is recorded (`done` is
    updated by the caller as results come in), so a resumed run pairs the same rounds.
    """
    if plan.format != "swiss":
        yield schedule(plan)
        return
    for r in range(plan.swiss_rounds):
        yield swiss_round(plan, done.values(), r)


def _progress_bar(total: int, initial: int, enabled: bool, name: str) -> Any:
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency
        return None
    return tqdm(total=total, initial=initial, desc=name, unit="match", file=sys.stderr, dynamic_ncols=True,
                smoothing=0.1)


def prepare(plan: Plan, out_dir: str | Path, *, resume: bool = False) -> Path:
    """Create or check the tournament folder and store the plan (see `run_tournament`)."""
    out = Path(out_dir)
    plan_path = out / PLAN_NAME
    results_path = out / RESULTS_NAME
    has_results = bool(read_results(results_path))
    if plan_path.exists():
        stored = read_plan(out)
        differs = plan.differences(stored)
        if differs and (resume or has_results):
            raise ArenaError(f"the plan differs from the one in {plan_path} (in: {', '.join(differs)}); "
                             "resume with the same plan, or use another --out folder")
        if has_results and not resume:
            raise ArenaError(f"{out} already holds results: pass --resume to continue it, or use another --out")
    elif has_results:
        raise ArenaError(f"{out} holds results but no {PLAN_NAME}")
    out.mkdir(parents=True, exist_ok=True)
    data = {"format": PLAN_FORMAT, "plan": plan.to_data(), "matches_planned": plan.matches_planned,
            "created": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
    if plan.format != "swiss":
        data["schedule"] = [e.to_data() for e in schedule(plan)]
    if plan_path.exists():
        old = json.loads(plan_path.read_text(encoding="utf-8"))
        data["created"] = old.get("created", data["created"])
    _write_json(plan_path, data)
    return out


def run_tournament(plan: Plan, out_dir: str | Path, runner: Runner | None = None, resume: bool = False,
                   progress: bool = True, *, replays: bool = True,
                   on_record: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Play a tournament into `out_dir` and return its summary (also written there).

    With `resume`, the matches already in the results file are kept and only the others are
    played (a match that was interrupted is played again from its seed).  Without it, a folder
    that already holds results is refused.  `runner` defaults to a `PoolRunner` with one worker
    per core (and is closed at the end only when created here).  `progress` shows a tqdm bar on
    stderr.  The results file is written as matches finish, so a killed run loses only the
    matches that were being played.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    lock = _Lock(out)
    lock.acquire()
    own_runner = runner is None
    results = ResultsFile(out / RESULTS_NAME)
    bar = None
    try:
        prepare(plan, out, resume=resume)
        done = results.load()
        runner = runner or PoolRunner()
        bar = _progress_bar(plan.matches_planned, len(done), progress, plan.name)
        failed = sum(1 for r in done.values() if r.get("failed"))
        for batch in _batches(plan, done):
            todo = [e for e in batch if e.id not in done]
            if not todo:
                continue
            for record in runner.run(jobs_for(todo, plan, out, replays=replays)):
                if record["id"] in done:  # never record a match twice
                    continue
                results.append(record)
                done[record["id"]] = record
                if record.get("failed"):
                    failed += 1
                if on_record is not None:
                    on_record(record)
                if bar is not None:
                    bar.update(1)
                    if failed:
                        bar.set_postfix(failed=failed, refresh=False)
        if bar is not None:
            bar.close()
            bar = None
        records = list(done.values())
        summary = summarize(plan, records)
        summary["out"] = str(out)
        summary["runner"] = runner.describe()
        summary["files"] = write_reports(summary, records, out)
        return summary
    finally:
        if bar is not None:
            bar.close()
        results.close()
        if own_runner and runner is not None:
            runner.close()
        lock.release()


# -- the lobby -------------------------------------------------------------------------------

_CACHE: dict[str, tuple[tuple[int, int, int], dict[str, Any]]] = {}


def tournament_status(out_dir: str | Path) -> dict[str, Any]:
    """One tournament folder: name, path, status (running/finished/interrupted), counts, standings."""
    out = Path(out_dir)
    plan = read_plan(out)
    results_path = out / RESULTS_NAME
    try:
        st = results_path.stat()
        key = (st.st_size, st.st_mtime_ns, (out / PLAN_NAME).stat().st_mtime_ns)
    except FileNotFoundError:
        key = (0, 0, (out / PLAN_NAME).stat().st_mtime_ns)
    running = is_running(out)
    cached = _CACHE.get(str(out.resolve()))
    if cached is not None and cached[0] == key:
        summary = cached[1]
    else:
        records = list(latest_by_id(read_results(results_path)).values())
        summary = summarize(plan, records)
        _CACHE[str(out.resolve())] = (key, summary)
    recorded = summary["matches_recorded"]
    if running:
        status = "running"
    elif recorded >= plan.matches_planned:
        status = "finished"
    else:
        status = "interrupted"
    return {
        "name": plan.name,
        "path": str(out),
        "status": status,
        "game": plan.game,
        "scenario": plan.scenario,
        "format": plan.format,
        "teams": plan.names,
        "matches_planned": plan.matches_planned,
        "matches_recorded": summary["matches_recorded"],
        "matches_played": summary["matches_played"],
        "matches_failed": summary["matches_failed"],
        "standings": summary["standings"],
        "sides": summary["sides"],
        "updated": key[1] / 1e9 if key[1] else None,
    }


def list_tournaments(root_dir: str | Path) -> list[dict[str, Any]]:
    """Every tournament folder in `root_dir` (and `root_dir` itself if it is one), newest first.

    Each entry: name, path, status ("running", "finished" or "interrupted"), game, scenario,
    format, teams, matches_planned, matches_recorded, matches_played, matches_failed,
    standings (as in `summarize`), sides and updated (the results file's mtime, epoch
    seconds).  A damaged folder is listed with status "error" and an ``error`` message instead
    of raising.
    """
    root = Path(root_dir)
    folders = []
    if (root / PLAN_NAME).is_file():
        folders.append(root)
    try:
        folders += sorted(p for p in root.iterdir() if p.is_dir() and (p / PLAN_NAME).is_file())
    except (FileNotFoundError, NotADirectoryError):
        return []
    entries = []
    for folder in folders:
        try:
            entries.append(tournament_status(folder))
        except Exception as exc:  # one damaged folder must not hide the others
            entries.append({"name": folder.name, "path": str(folder), "status": "error",
                            "error": f"{type(exc).__name__}: {exc}", "matches_planned": None, "matches_played": None,
                            "standings": []})
    entries.sort(key=lambda e: (-(e.get("updated") or 0), e["name"]))
    return entries


__all__ = [
    "FORMATS", "Entrant", "MatchEntry", "MatchJob", "Plan", "PoolRunner", "RayRunner", "Runner", "SerialRunner",
    "TournamentBusy", "is_running", "jobs_for", "leaderboard_markdown", "leaderboard_text", "list_tournaments",
    "load_plan", "make_runner", "plan_from_data", "prepare", "read_plan", "run_tournament", "schedule",
    "summarize", "swiss_round", "tournament_status", "validate_plan",
]
