"""`arena bot check DIR`: what a bot author needs before submitting a folder.

It validates the manifest, builds the bot in the sandbox (within its time limit), plays a short
smoke match against a built-in team, and reports the build log, the first fault and the bot's
decision times.  The report is plain data (`check_bot`) and text (`report_text`).
"""

from __future__ import annotations

import time
from dataclasses import asdict
from typing import Any

import numpy as np

from ai.process_cap import cpu_enforcement, enforcement, memory_enforcement
from ai.registry import make_team
from ai.sandbox.team import BotTeam
from arena.games import get_game

LOG_LINES = 40
"""Lines of the build log a report shows (the end of it)."""


def check_bot(folder: str, game: str = "rts", scenario: str | None = None, opponent: str = "random",
              max_ticks: int = 50, tick_ms: float = 100.0, seed: int = 0) -> dict[str, Any]:
    """Check the bot folder: manifest, build, smoke match.  A broken manifest raises
    `ManifestError`; a failed build or a fault is in the report (``"ok": False``)."""
    from arena.match import Match, MatchSetup, TimeBudget

    family = get_game(game).name
    team = BotTeam(path=folder)
    manifest = team.manifest
    report: dict[str, Any] = {
        "name": manifest.name, "language": manifest.language, "folder": str(manifest.folder),
        "resources": asdict(manifest.resources),
        "sandbox": _sandbox_summary(team.sandboxed),
    }
    started = time.monotonic()
    build = team.prepare()
    report["build"] = {"command": manifest.build, "ok": build.ok, "reason": build.reason, "cached": build.cached,
                       "seconds": round(build.seconds if not build.cached else time.monotonic() - started, 3),
                       "log": build.log}
    if not build.ok:
        team.close()
        report.update(ok=False, first_fault=f"build failed: {build.reason}", match=None, decision_ms=None)
        return report
    times: list[float] = []
    act = team.act

    def timed_act(observation: dict[str, Any]) -> Any:
        begin = time.perf_counter()
        try:
            return act(observation)
        finally:
            times.append((time.perf_counter() - begin) * 1000)

    team.act = timed_act  # type: ignore[method-assign]
    other = make_team(opponent, family)
    team.spec = f"bot(path={folder})"
    setup = MatchSetup(game=game, teams=(team.spec, opponent), scenario=scenario,
                       seed=seed, overrides={"max_ticks": max_ticks},
                       budget=TimeBudget(tick_ms=tick_ms, max_faults=1))
    result = Match(setup, teams=[team, other]).run()
    forfeit = result.get("forfeit")
    first_fault = forfeit["reason"] if forfeit and forfeit["team"] == 0 else None
    report["match"] = {"game": result["rules"], "scenario": result["scenario"], "opponent": opponent,
                       "ticks": result["ticks"], "end_reason": result["end_reason"], "winner": result["winner"],
                       "faults": result["stats"]["teams"][0]["faults"]}
    report["first_fault"] = first_fault
    report["decision_ms"] = _percentiles(times)
    report["ok"] = first_fault is None and result["stats"]["teams"][0]["faults"] == 0
    return report


def _sandbox_summary(sandboxed: bool) -> str:
    if not sandboxed:
        return "NONE (--unsafe-bots): the bot runs as this user, unconfined"
    modes = {enforcement(), memory_enforcement(), cpu_enforcement()}
    version = "v2" if modes == {"cgroup2"} else "v1"
    return f"bwrap namespaces, seccomp filter, cgroup {version} memory/pids/cpu caps"


def _percentiles(times: list[float]) -> dict[str, float] | None:
    if not times:
        return None
    values = np.asarray(times)
    return {"decisions": len(times), "mean": round(float(values.mean()), 3),
            "p50": round(float(np.percentile(values, 50)), 3), "p99": round(float(np.percentile(values, 99)), 3),
            "max": round(float(values.max()), 3)}


def report_text(report: dict[str, Any]) -> str:
    """The report as an author reads it."""
    res = report["resources"]
    lines = [f"bot {report['name']}" + (f" ({report['language']})" if report["language"] else "") + f": {report['folder']}",
             f"  sandbox:   {report['sandbox']}",
             f"  resources: {res['memory_mb']} MiB memory, {res['max_processes']} processes, {res['cpus']:g} cpus, "
             f"{res['scratch_mb']} MiB scratch, build limit {res['build_timeout_s']:g} s"]
    build = report["build"]
    if build["command"] is None:
        lines.append("  build:     none")
    else:
        state = "ok" if build["ok"] else f"FAILED: {build['reason']}"
        lines.append(f"  build:     {build['command']!r}: {state} ({build['seconds']:.2f} s{', cached' if build['cached'] else ''})")
        log = build["log"].splitlines()[-LOG_LINES:]
        if log:
            lines.append("  build log" + (f" (last {LOG_LINES} lines)" if len(build["log"].splitlines()) > LOG_LINES else "") + ":")
            lines += [f"    | {line}" for line in log]
    match = report.get("match")
    if match:
        lines.append(f"  smoke match: {match['game']} {match['scenario']} vs {match['opponent']}: {match['ticks']} ticks, "
                     f"{match['end_reason']}, {match['faults']} fault(s)")
    lines.append(f"  first fault: {report['first_fault'] or 'none'}")
    times = report.get("decision_ms")
    if times:
        lines.append(f"  decision ms: mean {times['mean']:.2f}, p50 {times['p50']:.2f}, p99 {times['p99']:.2f}, "
                     f"max {times['max']:.2f} over {times['decisions']} decisions")
    lines.append("  result: " + ("OK" if report["ok"] else "NOT OK"))
    return "\n".join(lines)
