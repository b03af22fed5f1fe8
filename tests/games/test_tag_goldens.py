"""The third game's golden playthroughs: grid tag (examples/games/tag), loaded from its folder.

The golden files live beside the game, in examples/games/tag/goldens/, so the game stays one
folder; they are checked like the built-in games' (tests/games/test_conformance.py).  After an
intended rules change, bump the rules version and regenerate them with:

    python tests/games/test_tag_goldens.py --write
"""

from __future__ import annotations

import os
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:  # run as a script to regenerate
    sys.path.insert(0, str(ROOT))

from arena.games import get_game  # noqa: E402
from arena.testing.playthrough import playthrough  # noqa: E402

GAMES = ROOT / "examples" / "games"
GOLDENS = GAMES / "tag" / "goldens"
SCENARIOS = ("duel", "3v3")
REGENERATE = "python tests/games/test_tag_goldens.py --write"


def golden_path(scenario: str) -> Path:
    return GOLDENS / f"{get_game('tag').rules_id}_{scenario}.txt"


@pytest.fixture(scope="module", autouse=True)
def tag_on_the_game_path() -> Iterator[None]:
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("ARENA_GAME_PATH", str(GAMES))
        yield


def test_every_tag_scenario_has_a_golden() -> None:
    assert set(get_game("tag").scenarios()) == set(SCENARIOS), f"add the new scenario to SCENARIOS and run {REGENERATE}"


@pytest.mark.parametrize("scenario", SCENARIOS)
def test_tag_golden_playthroughs(scenario: str) -> None:
    path = golden_path(scenario)
    assert path.exists(), f"regenerate with: {REGENERATE}"
    text = playthrough("tag", scenario)
    assert "\n  {" in text, "the playthrough shows no event: the golden would not check the rules' events"
    assert text == path.read_text(), (
        f"{path.name} changed: if the rules change was intended, bump the rules version and regenerate with {REGENERATE}")


def main() -> None:
    if sys.argv[1:] != ["--write"]:
        raise SystemExit(f"usage: {REGENERATE}")
    os.environ["ARENA_GAME_PATH"] = str(GAMES)
    GOLDENS.mkdir(exist_ok=True)
    for scenario in SCENARIOS:
        path = golden_path(scenario)
        path.write_text(playthrough("tag", scenario))
        print(f"wrote {path.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
