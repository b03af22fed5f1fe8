"""`arena experiment --runner ray` killed with -9 mid-run: the local Ray cluster it started goes
with it, and the command run again resumes and ends with the curves of an uninterrupted serial
run (the optional ``ray`` extra; required when CI=true)."""

from __future__ import annotations

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from arena.testing.skips import require_modules

require_modules("ray", extra="ray", module=True)

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}
TIMING = {"seconds_per_episode", "ticks_per_second"}


def _descendants(pid: int) -> set[int]:
    children: dict[int, list[int]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry.name))
    found, stack = set(), [pid]
    while stack:
        for child in children.get(stack.pop(), []):
            if child not in found:
                found.add(child)
                stack.append(child)
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return False
    return state != "Z"


def _curves(out: Path) -> list[dict[str, str]]:
    with open(out / "curves.csv") as handle:
        return [{k: v for k, v in row.items() if k not in TIMING} for row in csv.DictReader(handle)]


@pytest.mark.skipif(not Path("/proc").exists(), reason="reads the process tree from /proc (Linux)")
def test_a_killed_ray_experiment_leaves_no_ray_behind_and_resumes_to_the_serial_curves(tmp_path):
    command = [sys.executable, "-m", "arena.cli", "experiment", "soccer-4v4-random", "--budget", "smoke",
               "--learners", "cgrl", "--json"]
    ray_out = tmp_path / "ray"
    process = subprocess.Popen([*command, "--out", str(ray_out), "--runner", "ray"], cwd=ROOT, env=ENV,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 240
        # Killed once the sweep is done and the first real run has a checkpoint: mid-experiment.
        while not list(ray_out.glob("runs/cgrl/seed*/checkpoint.npz")):
            assert process.poll() is None, "the experiment ended before it could be killed"
            assert time.monotonic() < deadline, "no run started within 240 s"
            time.sleep(0.2)
        ray_processes = _descendants(process.pid)
        assert ray_processes, "the Ray cluster runs in child processes of the command"
        process.send_signal(signal.SIGKILL)
        process.wait()
    finally:
        if process.poll() is None:
            process.kill()
    assert not (ray_out / "summary.json").exists()
    # Ray's GCS, raylet and workers go at once; its dashboard and runtime-env agents notice the
    # raylet is gone only at their next check, which a loaded machine can delay by a minute.
    deadline = time.monotonic() + 180
    while any(_alive(pid) for pid in ray_processes) and time.monotonic() < deadline:
        time.sleep(0.5)
    left = {pid: Path(f"/proc/{pid}/comm").read_text().strip() for pid in ray_processes if _alive(pid)}
    assert not left, f"Ray processes outlived the killed experiment by 180 s: {left}"
    subprocess.run([*command, "--out", str(ray_out), "--runner", "ray"], cwd=ROOT, env=ENV, check=True,
                   stdout=subprocess.DEVNULL, timeout=300)
    subprocess.run([*command, "--out", str(tmp_path / "serial"), "--runner", "serial"], cwd=ROOT, env=ENV,
                   check=True, stdout=subprocess.DEVNULL, timeout=300)
    assert _curves(ray_out) == _curves(tmp_path / "serial") and len(_curves(ray_out)) == 3 * 3
