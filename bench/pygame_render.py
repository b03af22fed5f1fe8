"""The pygame window's drawing cost: milliseconds of CPU per drawn frame, HUD included.

    python bench/pygame_render.py [--runs 3] [--compare DIR] [--json]

Records a headless match per view (RTS 10v13 and soccer 8v8, seed 1, with their win probability),
then draws each frame twice (blended half-way and at the frame) into a 1280x800 window on SDL's
dummy driver with `web_viewer.pygame_client.Renderer`, as a seat of team 0 with ten units
selected.  Each run is a fresh process; with `--compare DIR` (another source tree, such as an
export of an older commit) the two trees alternate run by run.  Reports the median over runs of
the mean and the p99 of the per-frame CPU time (`time.thread_time`, past the first 10 draws' font
set-up); with `--compare`, `mean_ratio` and `p99_ratio` are this checkout's over the other's.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CASES = (("rts", "10v13"), ("soccer", "8v8"))

ONE_RUN = r'''
import json, os, sys, time
os.environ["SDL_VIDEODRIVER"] = "dummy"
import pygame
from arena.matches import play_match
from web_viewer.pygame_client import Controller, FrameSink, Renderer

out = {}
pygame.display.init(); pygame.font.init()
screen = pygame.display.set_mode((1280, 800))
for game, scenario in json.loads(sys.argv[1]):
    frames = []
    class Keep:
        def start(self, header): frames.append(header)
        def take_tick(self, record): frames.append(record.frame())
        def finish(self, result): pass
    play_match(game, ("scripted", "aggressive"), scenario=scenario, seed=1, sinks=[Keep()])
    sink, renderer, ui = FrameSink(), Renderer(), Controller()
    sink.start(frames[0])
    ui.selected = list(range(10)) if game == "rts" else []
    times = []
    for frame in frames[1:]:
        sink.frame(frame)
        scene = sink.scene()
        scene.side = 0
        for alpha in (0.5, 1.0):
            scene.alpha = alpha
            start = time.thread_time()
            renderer.draw(screen, scene, ui, 1 / 60)
            times.append((time.thread_time() - start) * 1000)
    times = sorted(times[10:])
    out[f"{game}_{scenario}"] = {"frames": len(times), "mean_ms": sum(times) / len(times),
                                 "p99_ms": times[min(len(times) - 1, int(0.99 * len(times)))]}
print(json.dumps(out))
'''


def one_run(tree: Path) -> dict[str, Any]:
    env = {**os.environ, "PYTHONPATH": str(tree), "PYGAME_HIDE_SUPPORT_PROMPT": "1"}
    done = subprocess.run([sys.executable, "-c", ONE_RUN, json.dumps(CASES)], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=600, check=True)
    figures: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return figures


def medians(runs: list[dict[str, Any]]) -> dict[str, Any]:
    return {case: {key: round(statistics.median(r[case][key] for r in runs), 3) for key in runs[0][case]}
            for case in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--compare", type=Path, help="another source tree to measure in the same run")
    parser.add_argument("--json", action="store_true", help="print the figures as JSON")
    args = parser.parse_args()
    trees = {"this": ROOT} | ({"compare": args.compare.resolve()} if args.compare else {})
    runs: dict[str, list[dict[str, Any]]] = {name: [] for name in trees}
    for _ in range(args.runs):
        for name, tree in trees.items():
            runs[name].append(one_run(tree))
    figures: dict[str, Any] = {name: medians(r) for name, r in runs.items()}
    figures["runs"] = args.runs
    if args.compare:
        figures["ratios"] = {case: {"mean_ratio": round(figures["this"][case]["mean_ms"] / figures["compare"][case]["mean_ms"], 3),
                                    "p99_ratio": round(figures["this"][case]["p99_ms"] / figures["compare"][case]["p99_ms"], 3)}
                             for case in figures["this"]}
    if args.json:
        print(json.dumps(figures))
        return
    for name in trees:
        for case, f in figures[name].items():
            print(f"{name:8} {case:12} {f['frames']:5.0f} draws  mean {f['mean_ms']:.2f} ms  p99 {f['p99_ms']:.2f} ms")
    for case, r in figures.get("ratios", {}).items():
        print(f"this / compare {case}: mean {r['mean_ratio']:.3f}x, p99 {r['p99_ratio']:.3f}x")


if __name__ == "__main__":
    main()
