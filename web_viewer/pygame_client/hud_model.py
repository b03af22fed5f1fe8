"""What the HUD's win-probability bar and end-of-match summary show, as plain data (no pygame):
the HUD draws these, and tests read them.

The summary is the match result's ``summary`` (arena/match/summary.py): ``stats`` holds tables,
each a list of rows (``{"team": 0, ...}`` per team, ``{"unit": 3, "team": 0, ...}`` per unit), and
``turning_points`` the largest swings of the win probability.  The tables are rendered from the
rows' keys, not from a game's name, so a game with its own statistics module shows them too.
The words and figures are the browser's (web_viewer/static/panels.js): the teams side by side,
then each other list as a table; the turning points in tick order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from decimal import ROUND_HALF_UP, Decimal
from typing import Any

from arena.games.kit import describe_events
from web_viewer.pygame_client.look import TEAM_NAMES
from web_viewer.pygame_client.model import Model, Scene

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
    without a shipped model), and the bar is hidden.  A player sees it only once the match is
    over: it is the spectators' information (as it is for bots, unless a match allows it them)."""
    if scene.side is not None and scene.result is None:
        return None
    if scene.cur is not None:
        return probability(scene.cur.get("win_prob"))
    if scene.model is None:
        return None
    initial = scene.model.header.get("initial")
    return probability(initial.get("win_prob")) if isinstance(initial, dict) else None


def percent(p: float) -> str:
    """``62%``: a probability as the bar labels it (halves round up, as the browser's do)."""
    return f"{math.floor(100 * p + 0.5)}%"


@dataclass
class Table:
    """One table of the summary: a title, column headings, and rows of cells with the row's team
    (for its colour; None when the row has none)."""

    title: str
    columns: list[str]
    rows: list[tuple[int | None, list[str]]] = field(default_factory=list)


@dataclass
class TurningPoint:
    """One turning point as the panel lists it: its tick (where the swing ends), the side it
    favoured, and its words."""

    tick: int
    side: int
    text: str


@dataclass
class SummaryView:
    """The end-of-match summary: the statistics tables, or a note that the game reports none; the
    turning points (None: the match had no win probability)."""

    tables: list[Table]
    turning_points: list[TurningPoint] | None
    no_stats: bool = False


def _js_number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else str(value)


def cell(key: str, value: Any) -> str:
    """A statistic as text; its name says its unit: ``*_rate`` a share (0..1) shown as ``62%``,
    ``*_pct`` a percentage; flags as yes / no, an absent value (a rate without a shot) as a dash."""
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        if key.endswith("_rate"):
            return percent(value)
        if key.endswith("_pct"):
            return f"{_js_number(value)}%"
        if float(value).is_integer():
            return _js_number(value)
        # Two decimals with halves rounded up, as JavaScript's toFixed(2) rounds the same double.
        return str(Decimal(value).quantize(Decimal("0.01"), ROUND_HALF_UP))
    return str(value).replace("_", " ")


def heading(key: str) -> str:
    """A column's heading: the statistic's name in words (``damage_dealt`` -> ``damage dealt``,
    ``possession_pct`` -> ``possession %``)."""
    if key.endswith("_pct"):
        key = key[:-4] + " %"
    return key.replace("_", " ")


def _team(value: Any) -> int | None:
    return value if isinstance(value, int) and not isinstance(value, bool) and value in (0, 1) else None


def _keys(rows: list[dict[str, Any]], skip: tuple[str, ...]) -> list[str]:
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in skip and k not in keys]
    return keys


def teams_table(rows: list[Any]) -> Table | None:
    """The teams' figures with the teams as columns (they fit beside each other)."""
    teams = [r for r in rows if isinstance(r, dict)]
    if not teams:
        return None
    names = [TEAM_NAMES[t] if (t := _team(row.get("team"))) is not None else f"team {row.get('team')}" for row in teams]
    out = Table("teams", ["", *names])
    for key in _keys(teams, ("team",)):
        out.rows.append((None, [heading(key), *(cell(key, row.get(key)) for row in teams)]))
    return out


def _label(model: Model, title: str, row: dict[str, Any]) -> str:
    uid = row.get("unit")
    if title == "units" and isinstance(uid, int) and not isinstance(uid, bool) and 0 <= uid < len(model.units):
        return model.unit_name(uid)
    for key in ("name", "unit", "team"):
        if row.get(key) is not None:
            return str(row[key])
    return ""


def table(model: Model, title: str, rows: list[Any]) -> Table | None:
    """A table from a list of row dicts (None if it holds none): one row each, labelled by its
    unit's name (``units``) or its ``name``, columns in the order the keys first appear."""
    dicts = [r for r in rows if isinstance(r, dict)]
    if not dicts:
        return None
    keys = _keys(dicts, ROW_KEYS)
    out = Table(heading(title), ["", *(heading(k) for k in keys)])
    for row in dicts:
        out.rows.append((_team(row.get("team")), [_label(model, title, row), *(cell(k, row.get(k)) for k in keys)]))
    return out


def turning_point(model: Model, point: dict[str, Any]) -> TurningPoint | None:
    """``tick 130 blue 45% → 71% · marine 3 (red) died``: where the swing ends, team 0's
    probability before and after it, what happened in it."""
    before, after, tick = probability(point.get("before")), probability(point.get("after")), point.get("tick")
    if before is None or after is None or not isinstance(tick, int):
        return None
    events = [e for e in point.get("events") or [] if isinstance(e, dict)]
    what = "; ".join(line.text for line in describe_events(model.kit, tick, events))
    text = f"tick {tick} {TEAM_NAMES[0]} {percent(before)} → {percent(after)}" + (f" · {what}" if what else "")
    return TurningPoint(tick, 0 if after >= before else 1, text)


def summary_view(model: Model, result: dict[str, Any] | None) -> SummaryView | None:
    """The summary of a finished match, or None when its result carries none (a match stopped
    before its first tick, an older server) or it holds neither statistics nor turning points."""
    summary = result.get("summary") if isinstance(result, dict) else None
    if not isinstance(summary, dict):
        return None
    raw, points = summary.get("stats"), summary.get("turning_points")
    if not raw and not isinstance(points, list):
        return None
    stats: dict[str, Any] = raw if isinstance(raw, dict) else {}
    tables = []
    if isinstance(stats.get("teams"), list) and (teams := teams_table(stats["teams"])) is not None:
        tables.append(teams)
    for name, rows in stats.items():
        if name != "teams" and isinstance(rows, list) and (t := table(model, str(name), rows)) is not None:
            tables.append(t)
    listed = None
    if isinstance(points, list):
        found = [tp for p in points if isinstance(p, dict) and (tp := turning_point(model, p)) is not None]
        listed = sorted(found, key=lambda tp: tp.tick)
    return SummaryView(tables, listed, no_stats=not stats)
