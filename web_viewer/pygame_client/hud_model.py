"""What the HUD's win-probability bar and end-of-match summary show, as plain data (no pygame):
the HUD draws these, and tests read them.

The summary is the match result's ``summary`` (arena/match/summary.py): ``stats`` holds tables,
each a list of rows (``{"team": 0, ...}`` per team, ``{"unit": 3, "team": 0, ...}`` per unit), and
``turning_points`` the largest swings of the win probability.  The tables are rendered from the
rows' keys, not from a game's name, so a game with its own statistics module shows them too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from arena.games.kit import describe_events, score_text, winner_text
from web_viewer.pygame_client.look import TEAM_NAMES
from web_viewer.pygame_client.model import Model, Scene

TABLE_ORDER = ("teams", "units")
"""The tables shown first, in this order; any other table of the stats follows."""
ROW_KEYS = ("unit", "team")
"""The keys naming a row (its label), not columns."""


def probability(value: Any) -> float | None:
    """A win probability from a frame or header, or None for an absent or damaged one."""
    if isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and 0.0 <= value <= 1.0:
        return float(value)
    return None


def win_probability(scene: Scene) -> float | None:
    """Team 0's win probability now: the current frame's ``win_prob``, before the first frame the
    header's ``initial.win_prob``; None when the match has none (an old replay, a scenario
    without a shipped model), and the bar is hidden."""
    if scene.cur is not None:
        return probability(scene.cur.get("win_prob"))
    if scene.model is None:
        return None
    initial = scene.model.header.get("initial")
    return probability(initial.get("win_prob")) if isinstance(initial, dict) else None


def percent(p: float) -> str:
    """``62%``: a probability as the bar labels it."""
    return f"{round(100 * p)}%"


@dataclass
class Table:
    """One table of the summary: a title, column headings, and rows of cells with the row's team
    (for its colour; None when the row has none)."""

    title: str
    columns: list[str]
    rows: list[tuple[int | None, list[str]]] = field(default_factory=list)


@dataclass
class SummaryView:
    """The end-of-match summary: the result line, the statistics tables, the turning points."""

    title: str
    tables: list[Table]
    turning_points: list[str]
    """One line each, biggest swing first; empty when the match had none."""
    has_win_prob: bool
    """Whether the match had a win probability (else there are no turning points to list)."""


def cell(key: str, value: Any) -> str:
    """A statistic as text: rates (``hit_rate``, 0..1) and percentages (``..._pct``) with ``%``,
    flags as yes / no, an absent value (a rate without a shot) as a dash."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        if key.endswith("_rate"):
            return f"{round(100 * value)}%"
        if key.endswith("_pct"):
            return f"{value:.1f}%"
        return f"{value:g}" if isinstance(value, float) else str(value)
    return str(value).replace("_", " ")


def heading(key: str) -> str:
    """A column's heading: the statistic's name in words (``damage_dealt`` -> ``damage dealt``)."""
    return key.replace("_pct", " %").replace("_", " ")


def _team(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value in (0, 1) else None


def _label(model: Model, row: dict[str, Any]) -> str:
    uid = row.get("unit")
    if isinstance(uid, int) and not isinstance(uid, bool) and 0 <= uid < len(model.units):
        return model.unit_name(uid)
    team = _team(row.get("team"))
    if "unit" not in row and team is not None:
        spec = model.teams[team] if team < len(model.teams) else ""
        return f"{TEAM_NAMES[team]} ({spec})" if spec else TEAM_NAMES[team]
    return str(uid if uid is not None else row.get("team", ""))


def table(model: Model, title: str, rows: list[Any]) -> Table | None:
    """A table from a list of row dicts (None if it holds none): columns in the order the keys
    first appear."""
    dicts = [r for r in rows if isinstance(r, dict)]
    if not dicts:
        return None
    keys: list[str] = []
    for row in dicts:
        keys += [k for k in row if k not in ROW_KEYS and k not in keys]
    out = Table(title, ["", *(heading(k) for k in keys)])
    for row in dicts:
        out.rows.append((_team(row.get("team")), [_label(model, row), *(cell(k, row.get(k)) for k in keys)]))
    return out


def turning_point_line(model: Model, point: dict[str, Any]) -> str:
    """``tick 120–130: blue 45% → 71% (+26) · marine 3 (red) dies``."""
    before, after = probability(point.get("before")), probability(point.get("after"))
    if before is None or after is None:
        return ""
    swing = round(100 * after) - round(100 * before)
    words = f"tick {point.get('from_tick')}–{point.get('tick')}: {TEAM_NAMES[0]} {percent(before)} → {percent(after)} ({swing:+d})"
    events = [e for e in point.get("events") or [] if isinstance(e, dict)]
    lines = []
    for event in events:
        tick = event.get("tick")
        lines += [line.text for line in describe_events(model.kit, tick if isinstance(tick, int) else 0, [event])]
    return " · ".join([words, *lines])


def summary_view(model: Model, result: dict[str, Any] | None) -> SummaryView | None:
    """The summary of a finished match, or None when its result carries none (a match stopped
    before its first tick, an older server)."""
    summary = result.get("summary") if isinstance(result, dict) else None
    if not isinstance(summary, dict):
        return None
    assert isinstance(result, dict)
    words = [winner_text(result.get("winner")), score_text(result.get("score"))]
    if result.get("end_reason"):
        words.append("· " + str(result["end_reason"]).replace("_", " "))
    raw = summary.get("stats")
    stats: dict[str, Any] = raw if isinstance(raw, dict) else {}
    names = [n for n in TABLE_ORDER if n in stats] + sorted(n for n in stats if n not in TABLE_ORDER)
    tables = [t for n in names if isinstance(stats[n], list) and (t := table(model, n, stats[n])) is not None]
    points = summary.get("turning_points")
    lines = [line for p in points if isinstance(p, dict) and (line := turning_point_line(model, p))] \
        if isinstance(points, list) else []
    return SummaryView(" ".join(w for w in words if w) or "match over", tables, lines, isinstance(points, list))
