"""Layers above the rules ask the game's kit; they never branch on a game's name.

The scan covers every Python and JavaScript file of the project outside the games themselves
(`arena/games/`), the tests, the examples and the benchmarks.  `ALLOWED` lists the files not yet
moved onto the kits, with their exact count of branches: a new branch fails, and so does a file
that lost some without lowering its entry, so the list only shrinks.
"""

from __future__ import annotations

import re
from pathlib import Path

from arena.games import list_games

ROOT = Path(__file__).resolve().parents[1]
EXEMPT = ("arena/games/", "tests/", "examples/", "bench/")

ALLOWED: dict[str, int] = {}
"""Files allowed some game-name branches, with their exact counts (none are left)."""


def _pattern() -> re.Pattern[str]:
    names = sorted({g.name for g in list_games()} | {g.rules_id for g in list_games()})
    name = "|".join(re.escape(n) for n in names)
    quoted = rf"""['"](?:{name})['"]"""
    # x == "rts", "rts" === x, x != 'soccer', x in ("rts", ...), case "rts": (Python's match, JS's switch).
    return re.compile(rf"""(?:[=!]==?\s*{quoted})|(?:{quoted}\s*[=!]==?)|(?:\bin\s*[(\[{{][^)\]}}]*{quoted})"""
                      rf"""|(?:\bcase\s+{quoted})""")


def _sources() -> list[Path]:
    files = []
    for path in sorted([*ROOT.rglob("*.py"), *ROOT.rglob("*.js")]):
        rel = path.relative_to(ROOT).as_posix()
        if rel.startswith(EXEMPT) or any(part.startswith(".") or part in ("node_modules", "__pycache__")
                                         for part in path.relative_to(ROOT).parts):
            continue
        files.append(path)
    return files


def branches() -> dict[str, list[str]]:
    """Each scanned file's lines that compare with a game's name."""
    pattern = _pattern()
    found: dict[str, list[str]] = {}
    for path in _sources():
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if pattern.search(line):
                found.setdefault(path.relative_to(ROOT).as_posix(), []).append(f"{number}: {line.strip()}")
    return found


def test_the_scan_sees_the_project_and_catches_a_branch():
    scanned = {p.relative_to(ROOT).as_posix() for p in _sources()}
    assert {"ai/human.py", "web_viewer/pygame_client/controller.py", "web_viewer/static/view.js", "replays/foxglove.py"} <= scanned
    pattern = _pattern()
    for line in ('if game == "rts":', "x = model.game === 'soccer' ? a : b", 'if "soccer" != g:',
                 'if family in ("rts", "soccer"):', "if game == 'rts_v1':", 'case "soccer":', "case 'rts':"):
        assert pattern.search(line), line
    for line in ('register_team("human", games=("rts", "soccer"))', 'get_game("rts")', 'kind == "order"'):
        assert not pattern.search(line), line


def test_no_layer_above_the_rules_branches_on_a_game_name():
    found = branches()
    problems = []
    for path, lines in sorted(found.items()):
        allowed = ALLOWED.get(path, 0)
        if len(lines) > allowed:
            problems.append(f"{path}: {len(lines)} game-name branches (allowed {allowed}); ask the game's kit:\n  "
                            + "\n  ".join(lines))
    for path, allowed in sorted(ALLOWED.items()):
        if len(found.get(path, [])) < allowed:
            problems.append(f"{path}: {len(found.get(path, []))} game-name branches now; lower ALLOWED to match")
    assert not problems, "\n".join(problems)
