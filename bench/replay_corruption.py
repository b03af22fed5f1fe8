"""Replay corruption sweeps at any size: every cut and N bit flips of the golden replays.

    python bench/replay_corruption.py [--json] [--summary-stride 1] [--flips 10000]

The sweeps of tests/fault/test_replay_corruption.py (which run them smaller): the golden RTS and
soccer replays are cut at every byte (salvaged at every cut up to the summary, and at every
`--summary-stride`-th byte of it) and bit-flipped `--flips` times, each case in a worker with an
address-space cap and a 1 s alarm.  Printed per sweep and file: the cases run, the outcomes
(refused, opened, salvaged), the slowest case, the worker's peak RSS, the findings (none
expected) and the wall time.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "fault"))

import test_replay_corruption as sweeps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--summary-stride", type=int, default=1, help="salvage every Nth cut of the summary (default 1: all)")
    parser.add_argument("--flips", type=int, default=10_000, help="bit flips per file (default 10,000)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    args = parser.parse_args()
    figures = []
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        files = sweeps.record_golden(work / "golden")
        for mode in ("truncations", "flips"):
            started = time.perf_counter()
            reports = sweeps.run_workers(sweeps.specs_for(files, work, mode, summary_stride=args.summary_stride,
                                                          flips=args.flips), timeout_s=3600)
            wall = round(time.perf_counter() - started, 1)
            for path, report in zip(files, reports):
                figures.append({"sweep": mode, "file": path.parent.name, "bytes": path.stat().st_size, "wall_s": wall,
                                **report})
    if args.json:
        print(json.dumps({"sweeps": figures}))
        return
    for f in figures:
        print(f"{f['sweep']:12s} {f['file']:7s} {f['bytes']:6d} bytes  {f['counts']}")
        print(f"{'':12s} slowest case {f['slowest_cpu_s'] * 1000:.1f} ms CPU ({f['slowest_case']}), "
              f"{f['slowest_wall_s'] * 1000:.1f} ms wall at most, peak RSS "
              f"{f['max_rss_mib']} MiB, wall {f['wall_s']} s, findings: {f['failures'] or 'none'}")


if __name__ == "__main__":
    main()
