"""The sandbox's costs and its hostile suite, each beside the same bot unsandboxed (same run).

- ``start_ms_p50``: starting a sandboxed bot (examples/bots/nearest with the default caps), from
  nothing to its ``ready`` (cgroups, bwrap, the seccomp filter, Python's own start-up), against
  ``start_ms_p50_unsandboxed``: the same command run as `process(cmd=...)` runs it;
- ``tick_overhead_ms_p99``: the p99 of a round trip (an RTS observation out, the actions back)
  sandboxed, minus the p99 of the same bot unsandboxed, over the same observations;
- ``hostile_cases`` / ``hostile_cases_contained``: the cases of tests/security/test_hostile_bots.py
  run through pytest (each one asserts containment), and how many passed.

``--json`` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from ai.registry import make_team  # noqa: E402
from ai.sandbox.jail import search_path  # noqa: E402
from ai.team import MatchInfo  # noqa: E402
from arena.games import get_game  # noqa: E402

EXAMPLE = ROOT / "examples" / "bots" / "nearest"


def bench_folder() -> Path:
    """The example bot with the server's default caps: its own manifest asks for half a core,
    a quota that Python's start-up alone can run into, which would be the bot's choice measured,
    not the sandbox's cost."""
    folder = Path(tempfile.mkdtemp(prefix="arena-bench-sandbox-")) / "nearest"
    folder.mkdir()
    shutil.copy(EXAMPLE / "bot.py", folder / "bot.py")
    (folder / "bot.toml").write_text('name = "nearest"\nrun = "python3 bot.py"\n')
    return folder


FOLDER = bench_folder()


def match_info(game: Any, config: Any) -> MatchInfo:
    units = tuple(int(u) for u in game.team_units(config, 0))
    return MatchInfo(game=game.name, rules=game.rules_id, scenario="10v10", team=0, units=units,
                     num_actions=game.num_actions(config), action_names=tuple(game.action_names(config)),
                     config=config)


def observations(count: int) -> tuple[MatchInfo, list[dict[str, Any]]]:
    """`count` observations of team 0 from a real RTS match of random teams."""
    game = get_game("rts")
    config = game.make_config("10v10")
    rng = np.random.default_rng(5)
    state = game.initial_state(config, seed=5)
    seen: list[dict[str, Any]] = []
    while len(seen) < count:
        if game.is_terminal(state):
            state = game.initial_state(config, seed=len(seen))
        seen.append(game.observe(state, 0))
        joint = np.array([rng.choice(np.flatnonzero(row)) for row in game.legal_actions(state)], dtype=np.int64)
        state, _ = game.step(state, joint, rng)
    return match_info(game, config), seen


def spec(sandboxed: bool) -> str:
    """The example bot folder sandboxed, or its command unsandboxed with the same interpreter
    (the ``python3`` of the sandbox's PATH, `ai.sandbox.jail.search_path`)."""
    if sandboxed:
        return f"bot(path={FOLDER})"
    python = shutil.which("python3", path=search_path())
    return f"process(cmd='{python} bot.py', cwd={FOLDER})"


def measure_starts(sandboxed: bool, info: MatchInfo, count: int) -> list[float]:
    times = []
    for k in range(count):
        team = make_team(spec(sandboxed), "rts")
        begin = time.perf_counter()
        team.reset(info, seed=k)
        times.append((time.perf_counter() - begin) * 1000)
        team.close()
    return times


def measure_round_trips(sandboxed: bool, info: MatchInfo, seen: list[dict[str, Any]]) -> list[float]:
    team = make_team(spec(sandboxed), "rts")
    team.reset(info, seed=0)
    times = []
    try:
        for observation in seen:
            begin = time.perf_counter()
            team.act(observation)
            times.append((time.perf_counter() - begin) * 1000)
    finally:
        team.close()
    return times


def run_hostile_suite() -> tuple[int, int, float]:
    """(cases, cases that passed, seconds) of the hostile suite, run by pytest in a subprocess."""
    begin = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-p", "no:warnings",
                          str(ROOT / "tests" / "security" / "test_hostile_bots.py"), "-k", "not every_case"],
                         cwd=ROOT, capture_output=True, text=True)
    passed = int(next(iter(re.findall(r"(\d+) passed", out.stdout)), 0))
    failed = sum(int(n) for n in re.findall(r"(\d+) (?:failed|error)", out.stdout))
    skipped = int(next(iter(re.findall(r"(\d+) skipped", out.stdout)), 0))
    return passed + failed + skipped, passed, time.perf_counter() - begin


def percentile(values: list[float], q: float) -> float:
    return round(float(np.percentile(values, q)), 3)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--starts", type=int, default=30, help="bot starts measured each way (default 30)")
    parser.add_argument("--ticks", type=int, default=2000, help="round trips measured each way (default 2000)")
    parser.add_argument("--no-hostile", action="store_true", help="skip the hostile suite")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    import warnings

    warnings.simplefilter("ignore")  # process(cmd=...)'s unsandboxed warning: that is the reference here
    from ai.sandbox.jail import missing

    if missing():
        sys.exit(f"bench/sandbox.py: this host cannot sandbox bots: {'; '.join(missing())}")
    info, seen = observations(args.ticks)
    starts: dict[bool, list[float]] = {True: [], False: []}
    trips: dict[bool, list[float]] = {True: [], False: []}
    for _ in range(2):  # interleaved, so that a change in the machine's load hits both alike
        for sandboxed in (True, False):
            starts[sandboxed] += measure_starts(sandboxed, info, args.starts // 2)
            trips[sandboxed] += measure_round_trips(sandboxed, info, seen[: args.ticks // 2])
    figures: dict[str, Any] = {
        "start_ms_p50": percentile(starts[True], 50),
        "start_ms_p50_unsandboxed": percentile(starts[False], 50),
        "start_ms_p99": percentile(starts[True], 99),
        "start_overhead_ms_p50": round(percentile(starts[True], 50) - percentile(starts[False], 50), 3),
        "round_trip_ms_p50": percentile(trips[True], 50),
        "round_trip_ms_p50_unsandboxed": percentile(trips[False], 50),
        "round_trip_ms_p99": percentile(trips[True], 99),
        "round_trip_ms_p99_unsandboxed": percentile(trips[False], 99),
        "tick_overhead_ms_p99": round(percentile(trips[True], 99) - percentile(trips[False], 99), 3),
        "tick_overhead_ms_p50": round(percentile(trips[True], 50) - percentile(trips[False], 50), 3),
        "starts": len(starts[True]), "round_trips": len(trips[True]),
        "load_average_1m": round(os.getloadavg()[0], 2),
    }
    if not args.no_hostile:
        cases, contained, seconds = run_hostile_suite()
        figures.update(hostile_cases=cases, hostile_cases_contained=contained, hostile_suite_s=round(seconds, 1))
    shutil.rmtree(FOLDER.parent, ignore_errors=True)
    if args.json:
        print(json.dumps(figures))
        return
    for key, value in figures.items():
        print(f"{key:32s} {value}")


if __name__ == "__main__":
    main()
