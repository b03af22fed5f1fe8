"""Golden text playthroughs: a fixed seed of every scenario, played and rendered as text.

A playthrough steps a game with seeded random legal actions and writes, per tick, the joint
action and the events, and every `board_every` ticks the text board.  The files under
`tests/games/goldens/` are compared by a test; after an intended rules change, regenerate them
with one command and review the diff:

    python -m arena.testing.playthrough --write tests/games/goldens
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np

from arena.games import TickRng, get_game, list_games

# RTS squads start within firing range of each other, so that a short playthrough shows combat.
CLOSE_SQUADS = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 110, 10, 20]},
                           {"count": 10, "unit": "marine", "spawn": [114, 110, 10, 20]}]}
CASES: list[tuple[str, str, dict[str, Any]]] = [
    ("rts", "10v10", {}),
    ("rts", "10v13", {}),
    ("rts", "10v13_super", {}),
    ("rts", "10v10", CLOSE_SQUADS),
    ("soccer", "4v4", {}),
    ("soccer", "8v8", {}),
]
SEED = 1
TICKS = 120
BOARD_EVERY = 20


def case_name(game: str, scenario: str, overrides: dict[str, Any]) -> str:
    return f"{get_game(game).rules_id}_{scenario}" + ("_close" if overrides else "")


def playthrough(game_name: str, scenario: str, overrides: dict[str, Any] | None = None, seed: int = SEED,
                ticks: int = TICKS, board_every: int = BOARD_EVERY) -> str:
    """The text of one playthrough (deterministic for its arguments)."""
    game = get_game(game_name)
    config = game.make_config(scenario, overrides or {})
    state = game.initial_state(config, seed)
    tick_rng = TickRng(seed)
    policy = np.random.default_rng(seed)
    lines = [f"# {game.rules_id} {scenario} seed {seed} overrides {json.dumps(overrides or {}, sort_keys=True)}",
             game.render_text(state)]
    while not game.is_terminal(state) and game.tick(state) < ticks:
        mask = game.legal_actions(state)
        picks = (policy.random(mask.shape[0]) * mask.sum(axis=1)).astype(np.int64)
        joint = (mask.cumsum(axis=1) <= picks[:, None]).sum(axis=1)
        state, events = game.step(state, joint, tick_rng.for_tick(game.tick(state)))
        lines.append(f"tick {game.tick(state)} actions {''.join(str(int(a)) if a < 10 else f'[{int(a)}]' for a in joint)}")
        lines += [f"  {json.dumps(e, sort_keys=True)}" for e in events]
        if game.tick(state) % board_every == 0 or game.is_terminal(state):
            lines.append(game.render_text(state))
    lines.append(f"hash {game.state_hash(state)}")
    return "\n".join(lines) + "\n"


def write_all(folder: Path) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for game, scenario, overrides in CASES:
        path = folder / f"{case_name(game, scenario, overrides)}.txt"
        path.write_text(playthrough(game, scenario, overrides))
        written.append(path)
    return written


def main() -> None:
    parser = argparse.ArgumentParser(description="Regenerate the golden text playthroughs.")
    parser.add_argument("--write", type=Path, required=True, help="the folder of golden files")
    args = parser.parse_args()
    for path in write_all(args.write):
        print(f"wrote {path}")
    print(f"games: {', '.join(g.rules_id for g in list_games())}")


if __name__ == "__main__":
    main()
