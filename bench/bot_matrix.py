"""The misbehaving-bot matrix at size: lateness past the deadline, teardown, leaks, garbage.

Uses the cases and helpers of tests/fault/test_bot_matrix.py, so it measures what the suite
asserts, at a larger size and without asserting:

- every subprocess and in-process case, under both policies, `--repeat` times: late ticks, the
  worst late tick past its deadline (budget + bank; the floor is 20 ms), the worst teardown, and
  processes of the bot still running after it (must be 0);
- the garbage corpus read whole (`--corpus-items`, 10,000 by default) and sent through a real
  bot's pipe (`--pipe-items`): items per second and disagreements with the labels;
- `--crash-matches` crash matches after a warm-up: growth of the RSS, threads and fds.

`--sandbox on` plays the subprocess bots as sandboxed bot folders (`bot(path=DIR)`, the same
scripts), `--sandbox both` plays the matrix and the pipe both ways in the same run, and prints
the two side by side.  `--json` prints one JSON object.
"""

from __future__ import annotations

import argparse
import gc
import importlib.util
import json
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _load_matrix():
    spec = importlib.util.spec_from_file_location("fault_bot_matrix", ROOT / "tests" / "fault" / "test_bot_matrix.py")
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


m = _load_matrix()


def running_left(team) -> int:
    """Processes of the bot still running: its process group's, or for a sandboxed bot its
    bwrap's (whose pid namespace holds the rest: nothing in it outlives bwrap's init)."""
    folder = getattr(team, "manifest", None)
    if folder is None:
        return len([p for p in m.processes() if p["pgid"] == team.pid and p["state"] != "Z"])
    needle = str(folder.folder).encode()
    left = 0
    for entry in os.scandir("/proc"):
        try:
            with open(f"{entry.path}/cmdline", "rb") as cmdline:
                left += entry.name.isdigit() and needle in cmdline.read()
        except OSError:
            continue
    return left


_FOLDERS = Path(tempfile.mkdtemp(prefix="arena-bot-matrix-"))


def _bot_folder(scripts: list[str], run: str, **resources) -> str:
    """A sandboxed bot folder holding `scripts` of tests/fault/bots, run with `run`."""
    folder = Path(tempfile.mkdtemp(dir=_FOLDERS))
    for script in scripts:
        shutil.copy(m.BOTS / script, folder / script)
    limits = {"memory_mb": 512, "max_processes": 64, **resources}
    (folder / "bot.toml").write_text(f'name = "matrix"\nrun = "{run}"\n[resources]\n'
                                     + "".join(f"{k} = {v}\n" for k, v in limits.items()))
    return f"bot(path={folder})"


def sandboxed_bot(mode, from_tick, **args):
    return m.make_team(_bot_folder(["matrix_bot.py"], f"python3 matrix_bot.py {mode} {from_tick}", **args), "rts")


def sandboxed_garbage_bot(start, max_reply_kb=64):
    spec = _bot_folder(["garbage_bot.py", "garbage_corpus.py"], f"python3 garbage_bot.py {m.CORPUS_SEED} {start}")
    return m.make_team(spec[:-1] + f", max_reply_kb={max_reply_kb})", "rts")


def use_sandbox(on: bool) -> None:
    """Make the matrix's subprocess bots sandboxed bot folders (or plain processes again)."""
    m.bot = sandboxed_bot if on else _PLAIN_BOT
    m.garbage_bot = sandboxed_garbage_bot if on else _PLAIN_GARBAGE_BOT


_PLAIN_BOT, _PLAIN_GARBAGE_BOT = m.bot, m.garbage_bot


def cases():
    """(name, policy, make() -> (team, sinks)) of every case of the matrix."""
    for policy in ("forfeit", "noop"):
        for name, (mode, from_tick, *_rest) in m.SUBPROCESS_CASES.items():
            yield f"bot: {name}", policy, lambda mode=mode, from_tick=from_tick: (m.bot(mode, from_tick), [])
        yield "bot: killed at a random tick", policy, _killed_bot
        if m.enforcement() is not None:
            yield "bot: fork bomb (cap 24)", policy, lambda: (m.bot("forkbomb", 2, max_processes=24), [])
        for name, (make, *_rest) in m.IN_PROCESS_CASES.items():
            yield f"in process: {name}", policy, lambda make=make: (make(), [])
        yield "in process: worker killed at a random tick", policy, _killed_worker


def _killed_bot():
    team = m.bot("play", 0)
    return team, [m.AtTick(m.KILL_TICK, lambda: os.kill(team.pid, signal.SIGKILL))]


def _killed_worker():
    team = m.InKilled(m.IN_KILL_TICK)
    return team, [m.AtTick(m.IN_KILL_TICK, team.kill)]


def run_matrix(repeat: int) -> list[dict]:
    rows = []
    for name, policy, make in cases():
        overruns, teardowns, left, faults = [], [], 0, 0
        for _ in range(repeat):
            team, sinks = make()
            result, frames, match = m.play(team, policy, sinks=sinks)
            overruns += list(match.health().late_tick_overrun_ms)
            teardowns.append(result["timing"]["teardown_seconds"])
            faults += len(m.faults(frames))
            if isinstance(team, m.ProcessTeam):
                left += running_left(team)
        rows.append({
            "case": name, "policy": policy, "matches": repeat, "faults": faults,
            "late_ticks": len(overruns),
            "late_tick_over_deadline_ms_max": round(max(overruns), 2) if overruns else None,
            "teardown_ms_max": round(max(teardowns) * 1000, 1),
            "processes_left_running": left,
        })
    return rows


def run_corpus(count: int) -> dict:
    started = time.perf_counter()
    disagreements = 0
    for item in m.garbage_corpus.corpus(m.CORPUS_SEED, count):
        got = m.read_whole(item.line)
        if item.kind == "ok":
            disagreements += got != ("ok", item.actions, item.invalid)
        else:
            disagreements += not (got[0] == "fault" and item.reason in got[1])
    elapsed = time.perf_counter() - started
    return {"items": count, "items_per_s": round(count / elapsed), "disagreements": disagreements}


def run_pipe(count: int) -> dict:
    started = time.perf_counter()
    disagreements = played = matches = 0
    overruns, teardowns = [], []
    while played < count:
        team = m.garbage_bot(played)
        items = list(m.garbage_corpus.corpus(m.CORPUS_SEED, count - played, played))
        result, frames, match = m.play(team, "noop", max_ticks=count - played, tick_ms=5000, bank_s=0.0,
                                       max_faults=10**9)
        for frame, item in zip(frames, items):
            try:
                m.check_frames([frame], [item], lambda it: it.through_pipe())
            except AssertionError:
                disagreements += 1
        overruns += list(match.health().late_tick_overrun_ms)
        teardowns.append(result["timing"]["teardown_seconds"])
        played += len(frames)
        matches += 1
    elapsed = time.perf_counter() - started
    return {"items": count, "matches": matches, "items_per_s": round(count / elapsed),
            "disagreements": disagreements, "teardown_ms_max": round(max(teardowns) * 1000, 1)}


def run_leaks(crash_matches: int) -> dict:
    for k in range(8):
        m.crash_match(k)
    gc.collect()
    rss, threads, fds = m.rss_kib(), threading.active_count(), len(os.listdir("/proc/self/fd"))
    started = time.perf_counter()
    for k in range(crash_matches):
        m.crash_match(k)
    elapsed = time.perf_counter() - started
    gc.collect()
    return {
        "crash_matches": crash_matches,
        "seconds": round(elapsed, 1),
        "rss_mib_before": round(rss / 1024, 1),
        "rss_growth_mib": round((m.rss_kib() - rss) / 1024, 2),
        "thread_growth": threading.active_count() - threads,
        "fd_growth": len(os.listdir("/proc/self/fd")) - fds,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeat", type=int, default=5, help="matches per case and policy (default 5)")
    parser.add_argument("--corpus-items", type=int, default=m.garbage_corpus.SIZE, help="items read whole (default 10,000)")
    parser.add_argument("--pipe-items", type=int, default=10_000, help="items sent through a bot's pipe (default 10,000)")
    parser.add_argument("--crash-matches", type=int, default=200, help="crash matches for the leak figures (default 200)")
    parser.add_argument("--sandbox", choices=("off", "on", "both"), default="off",
                        help="subprocess bots unsandboxed, sandboxed (bot folders), or both in one run (default off)")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")  # process(cmd=...)'s unsandboxed warning, once per bot
    try:
        modes = {"off": [False], "on": [True], "both": [False, True]}[args.sandbox]
        runs = {}
        for on in modes:
            use_sandbox(on)
            runs["sandbox_on" if on else "sandbox_off"] = run_once(args)
    finally:
        shutil.rmtree(_FOLDERS, ignore_errors=True)
    if args.json:
        print(json.dumps(runs if len(runs) > 1 else next(iter(runs.values()))))
        return
    for name, figures in runs.items():
        print(f"== {name}")
        print_figures(figures)
    if len(runs) > 1:
        print("== sandbox off -> on")
        for key in runs["sandbox_off"]["summary"]:
            print(f"{key:34s} {runs['sandbox_off']['summary'][key]} -> {runs['sandbox_on']['summary'][key]}")
        print(f"{'pipe items_per_s':34s} {runs['sandbox_off']['pipe']['items_per_s']} -> "
              f"{runs['sandbox_on']['pipe']['items_per_s']}")


def run_once(args: argparse.Namespace) -> dict:
    """Every figure of the matrix, with the subprocess bots as `use_sandbox` made them."""
    figures = {
        "process_cap": m.enforcement(),
        "matrix": run_matrix(args.repeat),
        "corpus": run_corpus(args.corpus_items),
        "pipe": run_pipe(args.pipe_items),
        "leaks": run_leaks(args.crash_matches),
    }
    rows = figures["matrix"]
    overruns = [r["late_tick_over_deadline_ms_max"] for r in rows if r["late_tick_over_deadline_ms_max"] is not None]
    bot_overruns = [r["late_tick_over_deadline_ms_max"] for r in rows
                    if r["case"].startswith("bot:") and r["late_tick_over_deadline_ms_max"] is not None]
    figures["summary"] = {
        "late_tick_over_deadline_ms_max": max(overruns, default=None),
        "bots_late_tick_over_deadline_ms_max": max(bot_overruns, default=None),
        "teardown_ms_max": max(r["teardown_ms_max"] for r in rows),
        "bots_teardown_ms_max": max(r["teardown_ms_max"] for r in rows if r["case"].startswith("bot:")),
        "processes_left_running": sum(r["processes_left_running"] for r in rows),
    }
    return figures


def print_figures(figures: dict) -> None:
    rows = figures["matrix"]
    print(f"process cap enforced by: {figures['process_cap']}")
    print(f"{'case':48s} {'policy':8s} {'late':>5s} {'over deadline ms':>17s} {'teardown ms':>12s} {'left':>5s}")
    for r in rows:
        over = "-" if r["late_tick_over_deadline_ms_max"] is None else f"{r['late_tick_over_deadline_ms_max']:.1f}"
        print(f"{r['case']:48s} {r['policy']:8s} {r['late_ticks']:5d} {over:>17s} {r['teardown_ms_max']:12.1f} "
              f"{r['processes_left_running']:5d}")
    for key in ("summary", "corpus", "pipe", "leaks"):
        print(f"{key:8s} " + "  ".join(f"{k}={v}" for k, v in figures[key].items()))


if __name__ == "__main__":
    main()
