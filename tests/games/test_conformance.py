"""Every registered game and scenario passes the shipped conformance suite, and the goldens hold."""

import os
import subprocess
import sys
from pathlib import Path

import pytest

from arena.games import get_game, list_games
from arena.testing import check_game
from arena.testing.playthrough import CASES, case_name, playthrough

GOLDENS = Path(__file__).parent / "goldens"
ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize("rules", [g.rules_id for g in list_games()])
def test_every_game_and_scenario_passes_the_conformance_suite(rules):
    report = check_game(rules, seeds=(0, 1), max_ticks=200, check_every=5)
    assert set(report["scenarios"]) == set(get_game(rules).scenarios())


def test_rts_conformance_with_fighting_squads():
    from arena.testing.playthrough import CLOSE_SQUADS

    report = check_game("rts", ["10v10"], overrides=CLOSE_SQUADS, seeds=(3,), max_ticks=300)
    assert report["scenarios"]["10v10"]["ticks"] > 10


@pytest.mark.parametrize("case", CASES, ids=[case_name(*c) for c in CASES])
def test_golden_playthroughs(case):
    path = GOLDENS / f"{case_name(*case)}.txt"
    assert path.exists(), "regenerate with: python -m arena.testing.playthrough --write tests/games/goldens"
    assert playthrough(*case) == path.read_text(), (
        f"{path.name} changed: if the rules change was intended, bump the rules version and regenerate with "
        "python -m arena.testing.playthrough --write tests/games/goldens")


def test_the_family_name_means_the_newest_rules():
    assert get_game("rts").rules_id == "rts_v1" and get_game("rts_v1") is get_game("rts")
    assert get_game("soccer").rules_id == "soccer_v1"


PROBE = """
import json, sys
from arena.testing.playthrough import playthrough
print(json.dumps([playthrough(g, s, {}, seed=5, ticks=60).splitlines()[-1] for g, s in (("rts", "10v13"), ("soccer", "8v8"))]))
"""


def test_hashes_do_not_depend_on_the_hash_seed():
    outputs = set()
    for hash_seed in ("0", "1", "random"):
        env = {**os.environ, "PYTHONHASHSEED": hash_seed, "PYTHONPATH": str(ROOT)}
        out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True, check=True)
        outputs.add(out.stdout)
    assert len(outputs) == 1

