"""The thesis's claims across settings: one table from the `summary.json` of several experiments.

Each experiment's summary (`ai.learners.experiment.summarize`) already judges the claims on its
own setting.  `claims_report` gathers them, so `docs/results.md` can say of each claim in how many
settings it holds, does not hold or is not resolved, with every paired difference beside its
verdict, and of each learner whether it ends ahead of its own start everywhere:

    arena claims runs/experiments/*      # the Markdown tables
    arena claims runs/experiments/* --json

A learner whose start is already at the setting's ceiling cannot end ahead of it; such a row says
so ("at the ceiling") instead of counting as a claim that does not hold.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

from ai.learners.experiment import CLAIMS, MEASURES, SETTINGS
from arena.games.base import ArenaError

VERDICTS = ("holds", "does not hold", "not resolved")

CEILINGS = {"rts": {"10v10": 10.0, "10v13": 10.0, "10v13_super": 10.0}}
"""The best a curve's measure can be, where there is one: every marine of ours alive, theirs dead
(the RTS living-marine difference counts the learner's 10 marines; soccer's goal difference has none)."""

AT_CEILING = "at the ceiling"


def load_summaries(folders: Iterable[str | Path]) -> list[dict[str, Any]]:
    """The `summary.json` of each experiment folder (or the file itself); one line names a folder without a summary or with an unknown setting."""
    summaries = []
    for folder in folders:
        path = Path(folder)
        path = path if path.name == "summary.json" else path / "summary.json"
        if not path.exists():
            raise ArenaError(f"{path.parent} holds no summary.json: run (or finish) its experiment first")
        try:
            summary = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise ArenaError(f"{path} is not a readable summary: {exc}") from None
        if summary.get("experiment") not in SETTINGS:
            raise ArenaError(f"{path} is the summary of an unknown experiment {summary.get('experiment')!r}")
        summaries.append(summary)
    return summaries


def _at_ceiling(summary: dict[str, Any], learner: str) -> bool:
    ceiling = CEILINGS.get(summary["game"], {}).get(summary["scenario"])
    if ceiling is None:
        return False
    row = next(row for row in summary["learners"] if row["learner"] == learner)
    return bool(row["start"]["high"] >= ceiling)


def claims_report(summaries: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Per claim (the learners' own gains first, then the thesis's), its difference and verdict in
    every setting that compares its learners (in the order of `SETTINGS`), and the count of each verdict."""
    order = list(SETTINGS)
    summaries = sorted(summaries, key=lambda summary: order.index(summary["experiment"]))
    claims: list[dict[str, Any]] = []
    learners = list(dict.fromkeys(row["learner"] for summary in summaries for row in summary["learners"]))
    texts = [(f"`{learner}` ends ahead of its own start", learner, None, "gain_final") for learner in learners]
    for text, a, b, measure in texts + list(CLAIMS):
        rows = []
        for summary in summaries:
            found = next((row for row in summary["claims"]
                          if row["a"] == a and row["b"] == b and row["measure"] == measure), None)
            if found is None:
                continue
            verdict = found["verdict"]
            if b is None and verdict != "holds" and _at_ceiling(summary, a):
                verdict = AT_CEILING
            rows.append({"experiment": summary["experiment"], "difference": found["difference"], "verdict": verdict,
                         "seeds": summary["seeds"]})
        if rows:
            counts = {name: sum(row["verdict"] == name for row in rows) for name in (*VERDICTS, AT_CEILING)}
            claims.append({"claim": text, "a": a, "b": b, "measure": measure, "settings": rows, "counts": counts})
    return {"experiments": [summary["experiment"] for summary in summaries], "claims": claims}


def claims_markdown(report: dict[str, Any]) -> str:
    """The report as Markdown: one table per claim, a row per setting, and its tally."""
    lines = [f"Settings: {', '.join(f'`{name}`' for name in report['experiments'])}. "
             "Each difference is a paired mean over the seeds with its 95% interval.", ""]
    for claim in report["claims"]:
        pair = f"`{claim['a']}` − `{claim['b']}`, " if claim["b"] else ""
        tally = ", ".join(f"{name} in {count}" for name, count in claim["counts"].items() if count)
        lines += [f"**{claim['claim']}** ({pair}{MEASURES[claim['measure']]}): {tally}.", "",
                  "| setting | seeds | difference (95%) | verdict |", "|---|---|---|---|"]
        for row in claim["settings"]:
            difference = row["difference"]
            lines.append(f"| `{row['experiment']}` | {row['seeds']} | {difference['mean']:+.2f} ± "
                         f"{difference['ci95']:.2f} | **{row['verdict']}** |")
        lines.append("")
    return "\n".join(lines)
