"""`arena serve` start-up: seconds until it answers, its memory, and which heavy libraries it loads.

    python bench/serve.py [--runs 5] [--compare DIR] [--json]

Starts `python -m arena.cli serve` from this checkout (and, with `--compare DIR`, from another
source tree such as an export of an older commit, alternating the two) and reports the median
over `--runs` of: `start_s`, from the process's start until ``/healthz`` answers; `rss_mib`, its
resident memory once it has also served the lobby page and the replay list; and whether pygame or
matplotlib are mapped into it (`gui_libraries`, from /proc/PID/maps: both are C extensions).
With `--compare`, `start_ratio` and `rss_ratio` are this checkout's figures over the other's.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("pygame", "matplotlib")


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port: int = sock.getsockname()[1]
        return port


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as status:
        return next(int(line.split()[1]) for line in status if line.startswith("VmRSS:")) / 1024


def mapped_libraries(pid: int) -> list[str]:
    """The HEAVY packages that have a file mapped into the process."""
    with open(f"/proc/{pid}/maps") as maps:
        text = maps.read()
    return [name for name in HEAVY if f"/{name}/" in text or f"/{name}." in text]


def one_run(tree: Path) -> dict[str, Any]:
    port = free_port()
    with tempfile.TemporaryDirectory() as replays:
        env = {**os.environ, "PYTHONPATH": str(tree)}
        started = time.perf_counter()
        server = subprocess.Popen([sys.executable, "-m", "arena.cli", "serve", "--port", str(port), "--replay-dir",
                                   replays, "--no-replay"], cwd=tree, env=env, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        try:
            while True:
                try:
                    with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=5):
                        break
                except OSError:
                    if server.poll() is not None or time.perf_counter() - started > 60:
                        raise RuntimeError(f"the server in {tree} did not start") from None
                    time.sleep(0.005)
            start_s = time.perf_counter() - started
            for path in ("/", "/api/replays", "/api/matches"):
                with urllib.request.urlopen(f"http://127.0.0.1:{port}{path}", timeout=5) as response:
                    response.read()
            return {"start_s": start_s, "rss_mib": rss_mib(server.pid), "gui_libraries": mapped_libraries(server.pid)}
        finally:
            server.terminate()
            server.wait(10)


def summary(runs: list[dict[str, Any]]) -> dict[str, Any]:
    return {
        "start_s": round(statistics.median(r["start_s"] for r in runs), 3),
        "rss_mib": round(statistics.median(r["rss_mib"] for r in runs), 1),
        "gui_libraries": sorted({name for r in runs for name in r["gui_libraries"]}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--compare", type=Path, help="another source tree to measure in the same run")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    trees = {"this": ROOT} | ({"compare": args.compare.resolve()} if args.compare else {})
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():  # alternating, so both see the same load
            runs[name].append(one_run(tree))
    figures: dict[str, Any] = {name: summary(r) | {"tree": str(trees[name])} for name, r in runs.items()}
    if args.compare:
        figures["start_ratio"] = round(figures["this"]["start_s"] / figures["compare"]["start_s"], 3)
        figures["rss_ratio"] = round(figures["this"]["rss_mib"] / figures["compare"]["rss_mib"], 3)
    figures["load_average"] = [round(x, 2) for x in os.getloadavg()]
    if args.json:
        print(json.dumps(figures, sort_keys=True))
        return
    for name in trees:
        f = figures[name]
        print(f"{name:8} start {f['start_s']:.3f} s  RSS {f['rss_mib']:.1f} MiB  "
              f"pygame/matplotlib loaded: {', '.join(f['gui_libraries']) or 'neither'}  ({f['tree']})")
    if args.compare:
        print(f"this / compare: start {figures['start_ratio']:.3f}x, RSS {figures['rss_ratio']:.3f}x")
    print(f"load average {figures['load_average']}")


if __name__ == "__main__":
    main()
