"""Determinism: 50 recorded matches per game re-simulate to the same per-tick hashes in fresh
processes under PYTHONHASHSEED=0, 1 and random, also after snapshot -> restore -> continue at a
random tick, and recording them again there gives byte-identical replay files.

The matches (`catalog`) mix scenarios, seeds, lengths and teams (random, seeded random,
scripted, the other built-ins, a JSON-lines subprocess bot), with budgets enforced on worker
threads (generous, so that a loaded machine cannot make a team late and change a match) or
teams called inline.  One subprocess records them; three fresh ones, one per hash seed,
re-simulate every replay with `replays.verify`, snapshot the re-simulated state at a random tick
in each way a state can be kept (`arena.testing.SNAPSHOTS`: `state_to_data` through JSON, pickle,
deepcopy; and the state stored in the replay), restore it, continue with the recorded actions and compare every hash, then
play each match again and compare the new file with the first byte for byte.
"""

from __future__ import annotations

import importlib.util
import json
import os
import random
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
MATCHES_PER_GAME = 50
START = "2025-06-01T00:00:00+00:00"
BOT = f"process(cmd='{sys.executable} {ROOT / 'examples' / 'bots' / 'nearest_enemy_bot.py'}')"
TEAMS = {
    "rts": ["random", "random(seed=11)", "scripted", "aggressive", "defensive", "unpredictable", BOT],
    "soccer": ["random", "random(seed=11)", "scripted", "aggressive", "defensive", BOT],
}
SCENARIOS = {"rts": ["10v10", "10v13", "10v13_super"], "soccer": ["4v4", "8v8"]}
RTS_CLOSE = {"squads": [{"count": 10, "unit": "marine", "spawn": [100, 110, 10, 20]},
                        {"count": 10, "unit": "marine", "spawn": [114, 110, 10, 20]}]}


def catalog() -> list[dict[str, Any]]:
    """The matches: a seeded draw, the same in every process."""
    rng = random.Random(4242)
    matches = []
    for game in ("rts", "soccer"):
        for i in range(MATCHES_PER_GAME):
            teams = [rng.choice(TEAMS[game]) for _ in range(2)]
            if BOT in teams and sum(BOT in m["teams"] for m in matches if m["game"] == game) >= 4:
                teams = [t if t != BOT else "scripted" for t in teams]  # a few bot matches: each starts a process
            scenario = rng.choice(SCENARIOS[game])
            overrides: dict[str, Any] = {"max_ticks": rng.randrange(20, 61)}
            if game == "rts" and rng.random() < 0.5:
                scenario = "10v10"
                overrides.update(RTS_CLOSE)  # squads within range: fights, deaths, a winner
            matches.append({"name": f"{game}-{i:02d}", "game": game, "scenario": scenario, "teams": teams,
                            "seed": rng.randrange(2**31), "overrides": overrides, "enforce": rng.random() < 0.5})
    return matches


def setup_of(match: dict[str, Any]) -> Any:
    from arena.match import MatchSetup, TimeBudget

    budget = TimeBudget(tick_ms=1000.0, bank_s=60.0) if match["enforce"] else TimeBudget(enforce=False)
    return MatchSetup(game=match["game"], teams=tuple(match["teams"]), scenario=match["scenario"], seed=match["seed"],
                      overrides=match["overrides"], budget=budget, start_time=START)


def record_all(directory: Path) -> list[str]:
    """Play every match of the catalog into `directory`; the problems seen (none expected)."""
    from arena.matches import new_match
    from replays import ReplayWriter

    problems = []
    for match in catalog():
        result = new_match(setup_of(match), [ReplayWriter(directory, name=match["name"])]).run()
        if result.get("sink_errors") or result["stats"]["teams"][0]["faults"] or result["stats"]["teams"][1]["faults"]:
            problems.append(f"{match['name']}: faults or sink errors: {result.get('sink_errors')} {result['stats']['teams']}")
    return problems


def resimulate(path: Path, rng: random.Random) -> list[str]:
    """verify, then snapshot -> restore -> continue at a random tick; the problems seen."""
    import replays
    from arena.games import TickRng
    from arena.testing import SNAPSHOTS

    report = replays.verify(path)
    with replays.open(path) as replay:
        frames = list(replay.frames())
        if not report.ok or report.ticks_checked != len(frames) or len(frames) == 0:
            return [f"{path.name}: {report}"]
        game, config, seed = replay.game, replay.config, int(replay.header["seed"])
        at = rng.randrange(replay.first_tick, replay.ticks)
        state = replay.initial_state()
        for frame in frames[: at - replay.first_tick]:
            state, _ = game.step(state, frame["actions"], TickRng(seed).for_tick(game.tick(state)))
        restored = {name: snap(game, config, state) for name, snap in SNAPSHOTS.items()}
        restored["the replay's own state"] = replay.state_at(at)
    problems = []
    for name, start in restored.items():
        tick_rng = TickRng(seed)  # a fresh generator, as a restored process would have
        state = start
        for frame in frames[at - replay.first_tick:]:
            state, _ = game.step(state, frame["actions"], tick_rng.for_tick(game.tick(state)))
            if game.state_hash(state) != frame["hash"]:
                problems.append(f"{path.name}: restored ({name}) at tick {at}, diverged at tick {game.tick(state)}")
                break
    return problems


def child_main() -> None:
    """A fresh process: `record DIR`, or `check REFERENCE_DIR WORK_DIR` (re-simulate, re-record, compare)."""
    sys.path.insert(0, str(ROOT))
    mode, *dirs = sys.argv[1:]
    if mode == "record":
        print(json.dumps({"problems": record_all(Path(dirs[0]))}))
        return
    reference, work = Path(dirs[0]), Path(dirs[1])
    rng = random.Random(os.environ["PYTHONHASHSEED"])
    problems = []
    for path in sorted(reference.glob("*.mcap")):
        problems += resimulate(path, rng)
    problems += record_all(work)
    names = sorted(p.name for p in reference.glob("*.mcap"))
    if names != sorted(p.name for p in work.glob("*.mcap")):
        problems.append("the second recording named its files differently")
    for name in names:
        if (reference / name).read_bytes() != (work / name).read_bytes():
            problems.append(f"{name}: recorded again under PYTHONHASHSEED={os.environ['PYTHONHASHSEED']}, "
                            f"the file differs{first_difference(reference / name, work / name)}")
    print(json.dumps({"problems": problems, "checked": len(names)}))


def first_difference(a: Path, b: Path) -> str:
    """Where two replays first differ: the first tick whose hash differs, if any."""
    import replays

    try:
        with replays.open(a) as x, replays.open(b) as y:
            for f, g in zip(x.frames(), y.frames()):
                if f["hash"] != g["hash"]:
                    return f" (state hashes differ from tick {f['tick']})"
            return " (same frames: the difference is elsewhere)"
    except replays.ReplayError as exc:
        return f" ({exc})"


def run_children(jobs: list[tuple[str, list[str]]]) -> list[dict[str, Any]]:
    """Fresh interpreters, each with its PYTHONHASHSEED, two at a time (the machine has 2 cores)."""
    code = f"import sys; sys.path.insert(0, {str(HERE)!r}); import test_determinism as t; t.child_main()"
    results: list[dict[str, Any]] = []
    for batch in (jobs[i:i + 2] for i in range(0, len(jobs), 2)):
        procs = [subprocess.Popen([sys.executable, "-c", code, *args], cwd=ROOT, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True,
                                  env={**os.environ, "PYTHONPATH": str(ROOT), "PYTHONHASHSEED": hash_seed})
                 for hash_seed, args in batch]
        for proc in procs:
            out, err = proc.communicate(timeout=300)
            assert proc.returncode == 0, err[-3000:]
            results.append(json.loads(out.strip().splitlines()[-1]))
    return results


def test_the_catalog_is_varied():
    matches = catalog()
    for game in ("rts", "soccer"):
        mine = [m for m in matches if m["game"] == game]
        assert len(mine) == MATCHES_PER_GAME
        specs = {t for m in mine for t in m["teams"]}
        assert {"random", "scripted", BOT} <= specs and len(specs) >= 5
        assert {m["scenario"] for m in mine} == set(SCENARIOS[game])
        assert {m["enforce"] for m in mine} == {True, False}
        assert len({m["seed"] for m in mine}) == MATCHES_PER_GAME


@pytest.mark.slow
def test_replays_resimulate_and_rerecord_identically_under_every_hash_seed(tmp_path):
    reference = tmp_path / "reference"
    (recorded,) = run_children([("random", ["record", str(reference)])])
    assert recorded["problems"] == []
    assert len(list(reference.glob("*.mcap"))) == 2 * MATCHES_PER_GAME
    import replays

    ended = set()
    for path in reference.glob("*.mcap"):
        with replays.open(path) as replay:
            ended.add(replay.result["end_reason"])
    assert {"max_ticks", "elimination"} <= ended, ended  # fights that end, and matches that run out
    reports = run_children([(seed, ["check", str(reference), str(tmp_path / f"hashseed-{seed}")])
                            for seed in ("0", "1", "random")])
    for seed, report in zip(("0", "1", "random"), reports):
        assert report["problems"] == [], f"PYTHONHASHSEED={seed}:\n" + "\n".join(report["problems"][:20])
        assert report["checked"] == 2 * MATCHES_PER_GAME


def test_a_changed_action_is_caught_by_the_resimulation(tmp_path):
    """The check can fail: a replay whose recorded actions were changed re-simulates differently."""
    sys.path.insert(0, str(ROOT))
    from arena.matches import new_match
    from replays import ReplayWriter

    match = next(m for m in catalog() if m["game"] == "rts" and "max_ticks" in m["overrides"]
                 and "squads" in m["overrides"] and BOT not in m["teams"])
    result = new_match(setup_of(match), [ReplayWriter(tmp_path, name="x")]).run()
    source = Path(result["replay"])
    helpers = importlib.util.spec_from_file_location("replay_test_helpers", ROOT / "tests" / "replays" / "conftest.py")
    rewrite = importlib.util.module_from_spec(helpers)
    helpers.loader.exec_module(rewrite)  # the replay tests' rewriter (the stock mcap writer)

    def nudge(frame: dict[str, Any]) -> dict[str, Any]:
        if frame["tick"] == 5:
            frame["actions"] = [(a + 1) % 9 for a in frame["actions"]]
        return frame

    forged = rewrite.rewrite(source, tmp_path / "forged.mcap", frame=nudge)
    assert resimulate(source, random.Random(1)) == []
    problems = resimulate(forged, random.Random(1))
    assert problems and "DIVERGED" in problems[0] and "first divergent tick 5" in problems[0]
