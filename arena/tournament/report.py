"""Standings, the win/draw/loss matrix and per-team statistics, as text, Markdown, CSV and JSON.

`summarize(plan, records)` is a pure function of the plan and the results, so it gives the same
standings after a resume as after an uninterrupted run.  Wall-clock figures (mean decision
time, overruns: answers later than the tick budget but within the bank, which change nothing
in the match) are kept apart under ``team_timing``.  Timeouts and faults are in the standings:
they changed what was played.
"""

from __future__ import annotations

import csv
import io
import json
import os
from pathlib import Path
from typing import Any, Iterable, Mapping

from arena.tournament.plan import Plan
from arena.tournament.ratings import LIBRARY, MODEL, in_schedule_order, rate

OUTCOMES = ("wins", "draws", "losses")


def _number(value: Any) -> float | None:
    return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def summarize(plan: Plan, records: Iterable[Mapping[str, Any]], *, status: str | None = None) -> dict[str, Any]:
    """The tournament's summary: standings (by conservative rating), matrix, side ratings, stats.

    ``matches_recorded`` counts the results file's records of the plan, ``matches_played`` those
    with a result (rated), ``matches_failed`` those that could not be played to their end (a
    failed match whose crash was a team's fault is also played: that team lost it).
    """
    names = plan.names
    known = set(names)
    records = [r for r in in_schedule_order(records)
               if len(r.get("teams") or ()) == 2 and set(r["teams"]) <= known
               and int(r.get("index", 0)) < plan.matches_planned]
    ratings, sides = rate(names, records, plan.side_handicap)
    blank = lambda: {"matches": 0, "wins": 0, "draws": 0, "losses": 0, "failed": 0, "points": 0.0,  # noqa: E731
                     "score_for": 0, "score_against": 0, "forfeits": 0, "faults": 0, "timeouts": 0,
                     "as_side": [[0, 0, 0], [0, 0, 0]], "stats": {}}
    teams = {n: blank() for n in names}
    matrix = {a: {b: [0, 0, 0] for b in names if b != a} for a in names}
    timing = {n: [0.0, 0] for n in names}  # sum of decision ms * ticks, ticks
    overruns = {n: 0 for n in names}  # answers late but within the bank: wall-clock, not a result
    failures = []
    played = failed = 0
    for record in records:
        pair = record["teams"]
        if record.get("failed"):
            failed += 1
            failures.append({"id": record["id"], "teams": list(pair), "reason": record["failed"],
                             "attempts": record.get("attempts"), "winner": record.get("winner")})
            for name in pair:
                teams[name]["failed"] += 1
            if record.get("winner") is None:
                continue  # no result; a crash blamed on a team counts below as its loss
        played += 1
        winner = record.get("winner")
        score = record.get("score") or [0, 0]
        stats = record.get("stats") or {}
        team_counts = stats.get("teams") or [{}, {}]
        game_stats = stats.get("game") or {}
        team_timing = (record.get("timing") or {}).get("teams") or [{}, {}]
        forfeit = record.get("forfeit")
        for side, name in enumerate(pair):
            other = pair[1 - side]
            entry = teams[name]
            outcome = 1 if winner is None else (0 if winner == name else 2)
            entry["matches"] += 1
            entry[OUTCOMES[outcome]] += 1
            entry["points"] += (1.0, 0.5, 0.0)[outcome]
            entry["as_side"][side][outcome] += 1
            matrix[name][other][outcome] += 1
            if len(score) == 2:
                entry["score_for"] += int(score[side])
                entry["score_against"] += int(score[1 - side])
            if forfeit and forfeit.get("team") == side:
                entry["forfeits"] += 1
            counts = team_counts[side] if side < len(team_counts) else {}
            for key in ("faults", "timeouts"):
                entry[key] += int(counts.get(key, 0) or 0)
            overruns[name] += int(counts.get("overruns", 0) or 0)
            for key, value in game_stats.items():
                if isinstance(value, list) and len(value) == 2 and _number(value[side]) is not None:
                    entry["stats"][key] = entry["stats"].get(key, 0) + value[side]
            t = team_timing[side] if side < len(team_timing) else {}
            ticks = int(record.get("ticks") or 0)
            if _number(t.get("decision_ms_mean")) is not None and ticks:
                timing[name][0] += t["decision_ms_mean"] * ticks
                timing[name][1] += ticks
    if plan.format == "swiss":
        from arena.tournament.plan import swiss_table

        rounds_done = _swiss_rounds_done(plan, records)
        table = swiss_table(plan, records, rounds_done)
        for name in names:
            teams[name]["points"] = table.points[name]
            teams[name]["byes"] = table.byes[name]
            teams[name]["buchholz"] = table.buchholz(name)
    order = sorted(names, key=lambda n: (-round(ratings[n].conservative, 9), -round(ratings[n].mu, 9), n))
    standings = []
    for rank, name in enumerate(order, 1):
        entry = teams[name]
        r = ratings[name]
        row = {
            "rank": rank,
            "team": name,
            "spec": plan.spec_of(name),
            "rating": round(r.mu, 4),
            "uncertainty": round(r.sigma, 4),
            "conservative": round(r.conservative, 4),
            **{k: v for k, v in entry.items()},
            "win_rate": round(entry["wins"] / entry["matches"], 4) if entry["matches"] else None,
        }
        standings.append(row)
    return {
        "name": plan.name,
        "game": plan.game,
        "scenario": plan.scenario,
        "format": plan.format,
        "status": status or ("finished" if len(records) >= plan.matches_planned else "incomplete"),
        "matches_planned": plan.matches_planned,
        "matches_recorded": len(records),
        "matches_played": played,
        "matches_failed": failed,
        "standings": standings,
        "sides": ([{"side": k, "rating": round(s.mu, 4), "uncertainty": round(s.sigma, 4)} for k, s in enumerate(sides)]
                  if sides is not None else None),
        "matrix": matrix,
        "failures": failures,
        "rating_system": {"library": LIBRARY, "model": MODEL, "side_handicap": plan.side_handicap,
                          "order": "conservative = rating - 3 * uncertainty"},
        "team_timing": {n: {"decision_ms_mean": round(s / t, 4) if t else None, "overruns": overruns[n]}
                        for n, (s, t) in timing.items()},
    }


def _swiss_rounds_done(plan: Plan, records: list[Mapping[str, Any]]) -> int:
    per_round = plan.matches_per_round
    counts: dict[int, int] = {}
    for record in records:
        counts[int(record.get("round", 0))] = counts.get(int(record.get("round", 0)), 0) + 1
    done = 0
    while done < plan.swiss_rounds and counts.get(done, 0) >= per_round:
        done += 1
    return done


# -- formatting ------------------------------------------------------------------------------

def _wdl(cell: list[int]) -> str:
    return "-".join(str(v) for v in cell)


def _columns(summary: Mapping[str, Any]) -> list[tuple[str, str]]:
    cols = [("rank", "#"), ("team", "team"), ("rating", "rating"), ("uncertainty", "±"), ("matches", "played"),
            ("wins", "W"), ("draws", "D"), ("losses", "L")]
    if summary["matches_failed"]:
        cols.append(("failed", "failed"))
    if summary["format"] == "swiss":
        cols.append(("points", "points"))
    cols += [("score_for", "for"), ("score_against", "against")]
    if any(row["forfeits"] for row in summary["standings"]):
        cols.append(("forfeits", "forfeits"))
    return cols


def _cell(key: str, row: Mapping[str, Any]) -> str:
    value = row[key]
    if key in ("rating", "uncertainty"):
        return f"{value:.2f}"
    if key == "points":
        return f"{value:g}"
    return str(value)


def _headline(summary: Mapping[str, Any]) -> str:
    scenario = f" {summary['scenario']}" if summary.get("scenario") else ""
    line = (f"{summary['name']}: {summary['game']}{scenario} {summary['format'].replace('_', ' ')}, "
            f"{summary['matches_recorded']}/{summary['matches_planned']} matches")
    if summary["matches_failed"]:
        forfeited = sum(1 for f in summary.get("failures", []) if f.get("winner"))
        line += f", {summary['matches_failed']} failed"
        if forfeited:
            line += f" ({forfeited} lost by the team that crashed)"
    return line + f" ({summary['status']})"


def leaderboard_text(summary: Mapping[str, Any]) -> str:
    """The leaderboard as an aligned table for the terminal."""
    cols = _columns(summary)
    rows = [[label for _, label in cols]] + [[_cell(k, row) for k, _ in cols] for row in summary["standings"]]
    widths = [max(len(r[i]) for r in rows) for i in range(len(cols))]
    lines = [_headline(summary)]
    for r in rows:
        lines.append("  ".join(v.ljust(w) if i == 1 else v.rjust(w) for i, (v, w) in enumerate(zip(r, widths))))
    if summary.get("sides"):
        sides = ", ".join(f"side {s['side']} {s['rating']:.2f} ± {s['uncertainty']:.2f}" for s in summary["sides"])
        lines.append(f"side handicap: {sides}")
    for failure in summary.get("failures", [])[:5]:
        lines.append(f"failed {failure['id']} ({' vs '.join(failure['teams'])}): {failure['reason']}")
    if len(summary.get("failures", [])) > 5:
        lines.append(f"... and {len(summary['failures']) - 5} more failed matches")
    return "\n".join(lines)


def _md_table(header: list[str], rows: list[list[str]]) -> list[str]:
    esc = lambda s: str(s).replace("|", "\\|")  # noqa: E731
    out = ["| " + " | ".join(esc(h) for h in header) + " |", "|" + "|".join("---" for _ in header) + "|"]
    out += ["| " + " | ".join(esc(c) for c in row) + " |" for row in rows]
    return out


def leaderboard_markdown(summary: Mapping[str, Any]) -> str:
    """The leaderboard, the W-D-L matrix, side ratings, per-team stats and failures in Markdown."""
    cols = _columns(summary)
    lines = [f"# {summary['name']}", "", _headline(summary), ""]
    rs = summary["rating_system"]
    lines.append(f"Ratings: {rs['library']} {rs['model']} (rating = mu, ± = sigma), ordered by "
                 f"{rs['order']}; side handicap {'modelled' if rs['side_handicap'] else 'not modelled'}.")
    lines.append("")
    lines += _md_table([label for _, label in cols], [[_cell(k, row) for k, _ in cols] for row in summary["standings"]])
    if summary.get("sides"):
        lines += ["", "## Sides", ""]
        lines += _md_table(["side", "rating", "±"], [[s["side"], f"{s['rating']:.2f}", f"{s['uncertainty']:.2f}"]
                                                     for s in summary["sides"]])
    order = [row["team"] for row in summary["standings"]]
    lines += ["", "## Win-draw-loss matrix (row team's results against the column team)", ""]
    lines += _md_table([""] + order, [[a] + ["—" if a == b else _wdl(summary["matrix"][a][b]) for b in order]
                                       for a in order])
    stat_keys = sorted({k for row in summary["standings"] for k in row["stats"]})
    lines += ["", "## Per-team statistics", ""]
    header = ["team", "as side 0 (W-D-L)", "as side 1 (W-D-L)", "faults", "timeouts", "decision ms"] + \
             [k.replace("_", " ") for k in stat_keys]
    rows = []
    for row in summary["standings"]:
        ms = summary.get("team_timing", {}).get(row["team"], {}).get("decision_ms_mean")
        rows.append([row["team"], _wdl(row["as_side"][0]), _wdl(row["as_side"][1]), row["faults"], row["timeouts"],
                     f"{ms:.3f}" if ms is not None else ""] + [f"{row['stats'].get(k, 0):g}" for k in stat_keys])
    lines += _md_table(header, rows)
    if summary.get("failures"):
        lines += ["", "## Failed matches", ""]
        lines += _md_table(["match", "teams", "attempts", "reason"],
                           [[f["id"], " vs ".join(f["teams"]), f.get("attempts") or "", f["reason"]]
                            for f in summary["failures"]])
    return "\n".join(lines) + "\n"


CSV_FIELDS = ("rank", "team", "spec", "rating", "uncertainty", "conservative", "matches", "wins", "draws", "losses",
              "failed", "points", "win_rate", "score_for", "score_against", "forfeits", "faults", "timeouts")


def leaderboard_csv(summary: Mapping[str, Any]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_FIELDS)
    for row in summary["standings"]:
        writer.writerow(["" if row.get(k) is None else row.get(k) for k in CSV_FIELDS])
    return out.getvalue()


MATCH_FIELDS = ("id", "round", "team0", "team1", "seed", "winner", "score0", "score1", "ticks", "end_reason",
                "replay", "failed", "attempts")


def matches_csv(records: Iterable[Mapping[str, Any]]) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(MATCH_FIELDS)
    for r in in_schedule_order(records):
        score = r.get("score") or ["", ""]
        writer.writerow([r["id"], r.get("round", 0), r["teams"][0], r["teams"][1], r["seed"], r.get("winner") or "",
                         score[0], score[1], "" if r.get("ticks") is None else r["ticks"], r.get("end_reason") or "",
                         r.get("replay") or "", r.get("failed") or "", r.get("attempts") or ""])
    return out.getvalue()


def _write(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def write_reports(summary: Mapping[str, Any], records: Iterable[Mapping[str, Any]],
                  out_dir: str | Path) -> dict[str, str]:
    """Write standings.json, leaderboard.md, leaderboard.csv and matches.csv; their paths by kind."""
    out = Path(out_dir)
    files = {
        "json": out / "standings.json",
        "markdown": out / "leaderboard.md",
        "csv": out / "leaderboard.csv",
        "matches": out / "matches.csv",
    }
    _write(files["json"], json.dumps(summary, indent=2, sort_keys=True) + "\n")
    _write(files["markdown"], leaderboard_markdown(summary))
    _write(files["csv"], leaderboard_csv(summary))
    _write(files["matches"], matches_csv(records))
    return {k: str(v) for k, v in files.items()}
