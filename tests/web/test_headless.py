"""`arena serve` is a headless server: neither pygame nor matplotlib loads into it."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

# The server as `arena serve` builds it (the command line parsed first), asked for its pages and
# lists, the lobby over its websocket, and a live match played to its end; then the names of
# the top-level packages loaded in the server's process.
PROBE = r"""
import asyncio, json, sys, time, urllib.request
from pathlib import Path

from arena.cli import build_parser
from web_viewer.server import ServerOptions, start_in_thread

build_parser().parse_args(["serve", "--port", "0"])
server = start_in_thread(ServerOptions(port=0, replay_dir=Path(sys.argv[1])))
try:
    base = f"http://127.0.0.1:{server.port}"
    for path in ("/", "/api/matches", "/api/replays", "/api/tournaments", "/healthz"):
        urllib.request.urlopen(base + path, timeout=10).read()

    async def lobby():
        from websockets.asyncio.client import connect

        async with connect(f"ws://127.0.0.1:{server.port}/ws/lobby") as ws:
            while json.loads(await asyncio.wait_for(ws.recv(), 10))["type"] != "lobby":
                pass

    asyncio.run(lobby())
    live = server.start_match("soccer", "4v4", ["scripted", "defensive"], 50.0, seed=1, overrides={"max_ticks": 20})
    assert live.done.wait(60), "the live match did not finish"
    urllib.request.urlopen(base + "/api/replays", timeout=10).read()
finally:
    server.stop()
    server.thread.join(10)
print(json.dumps(sorted({name.split(".")[0] for name in sys.modules})))
"""


def test_a_serving_server_loads_neither_pygame_nor_matplotlib(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", PROBE, str(tmp_path)], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-3000:]
    loaded = set(json.loads(out.stdout.splitlines()[-1]))
    assert {"websockets", "numpy", "mcap", "replays", "arena", "ai"} <= loaded  # the probe sees the server's modules
    assert not loaded & {"pygame", "matplotlib"}, f"a headless server loaded {sorted(loaded & {'pygame', 'matplotlib'})}"
    assert list(tmp_path.glob("*.mcap")), "the live match wrote its replay"
