"""Live fan-out under load: N websocket spectators of one real-time RTS match.

    python bench/spectators.py [--clients 500] [--seconds 60] [--client-processes 1] [--json]

Starts `arena serve` in its own process, starts an RTS 10 v 10 match at 20 ticks/s through the
lobby, connects N spectators on loopback from `--client-processes` processes (one asyncio loop
each), and after S seconds prints the server's `tick_lateness_ms_p99`, the share of frames that
reached the spectators (`frames_received_pct`, against the ticks the match played while each was
connected; `frames_received_pct_min` of the worst client), the server's CPU use and RSS, and
`sleep_lateness_ms_p99`: how late a plain 50 ms sleep wakes in a process of its own during the
run, which is the machine's own timer noise (a shared machine takes the CPU away by whole
milliseconds).  `--json` prints one JSON object.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

from websockets.asyncio.client import connect

ROOT = Path(__file__).resolve().parent.parent


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def process_figures(pid: int) -> tuple[float, float]:
    """CPU seconds used and RSS in MiB of a process, from /proc."""
    with open(f"/proc/{pid}/stat") as stat:
        fields = stat.read().rsplit(")", 1)[1].split()
    cpu = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
    with open(f"/proc/{pid}/status") as status:
        rss = next(int(line.split()[1]) for line in status if line.startswith("VmRSS:")) / 1024
    return cpu, rss


def health(port: int) -> dict:
    with urllib.request.urlopen(f"http://127.0.0.1:{port}/healthz", timeout=5) as response:
        return json.loads(response.read())


async def start_match(port: int, rate: float, ticks: int) -> str:
    async with connect(f"ws://127.0.0.1:{port}/ws/lobby") as lobby:
        await lobby.send(json.dumps({"type": "start_match", "game": "rts", "scenario": "10v10",
                                     "teams": ["random", "random"], "ticks_per_second": rate, "max_ticks": ticks}))
        while True:
            message = json.loads(await lobby.recv())
            if message["type"] == "match_started":
                return message["id"]
            if message["type"] == "error":
                raise SystemExit(f"could not start a match: {message['message']}")


async def spectate(port: int, match_id: str, stop_at: float, counts: list) -> None:
    frames = 0
    first_tick = last_tick = None
    async with connect(f"ws://127.0.0.1:{port}/ws/watch/{match_id}", max_queue=64) as ws:
        while time.monotonic() < stop_at:
            try:
                text = await asyncio.wait_for(ws.recv(), max(0.01, stop_at - time.monotonic()))
            except TimeoutError:
                break
            if text.startswith('{"type":"frame"'):
                frames += 1
                tick = int(text[text.index('"tick":') + 7:].split(",", 1)[0])
                first_tick = tick if first_tick is None else first_tick
                last_tick = tick
    if first_tick is not None:
        counts.append((frames, last_tick - first_tick + 1))


async def spectators(clients: int, port: int, match_id: str, stop_at: float) -> list:
    """(frames received, ticks played while connected) of each of `clients` spectators."""
    counts: list = []
    tasks = []
    for k in range(clients):
        tasks.append(asyncio.create_task(spectate(port, match_id, stop_at, counts)))
        if k % 50 == 49:
            await asyncio.sleep(0.05)
    await asyncio.gather(*tasks, return_exceptions=True)
    return counts


def client_process(clients: int, port: int, match_id: str, stop_at_wall: float) -> subprocess.Popen:
    """A process of `clients` spectators until the wall-clock time `stop_at_wall`; it prints their counts."""
    return subprocess.Popen([sys.executable, __file__, "--role", "clients", "--clients", str(clients), "--port", str(port),
                             "--match", match_id, "--stop-at", repr(stop_at_wall)], stdout=subprocess.PIPE, cwd=ROOT)


def sleep_canary(seconds: float) -> subprocess.Popen:
    """A process that sleeps 50 ms at a time for `seconds` and prints how late each wake-up was (ms)."""
    code = ("import time,json,sys\nlate=[]\nend=time.monotonic()+float(sys.argv[1])\n"
            "while time.monotonic()<end:\n a=time.monotonic(); time.sleep(0.05); late.append((time.monotonic()-a-0.05)*1000)\n"
            "print(json.dumps(late))")
    return subprocess.Popen([sys.executable, "-c", code, str(seconds)], stdout=subprocess.PIPE)


def p99(values: list[float]) -> float:
    values = sorted(values)
    return round(values[min(len(values) - 1, int(0.99 * len(values)))], 1) if values else 0.0


async def run(clients: int, seconds: float, port: int, rate: float, processes: int) -> tuple[dict, dict]:
    match_id = await start_match(port, rate, int(seconds * rate) + 1000)
    await asyncio.sleep(0.5)
    stop_at_wall = time.time() + seconds
    canary = sleep_canary(seconds)
    shares = [clients // processes + (k < clients % processes) for k in range(processes)]
    children = [client_process(n, port, match_id, stop_at_wall) for n in shares if n]
    await asyncio.sleep(max(0.0, stop_at_wall - time.time() - 1.0))
    state = await asyncio.to_thread(health, port)  # while the match still runs
    if not state["matches"]:
        raise SystemExit("the match ended before the measurement: raise its max_ticks")
    counts = []
    for child in children:
        out, _ = await asyncio.to_thread(child.communicate)
        counts += json.loads(out)
    late = json.loads((await asyncio.to_thread(canary.communicate))[0])
    received = sum(c[0] for c in counts)
    expected = sum(c[1] for c in counts)
    return {"connected": len(counts), "client_processes": len(children),
            "frames_received_pct": round(100 * received / max(1, expected), 2),
            "frames_received_pct_min": round(min((100 * c[0] / max(1, c[1]) for c in counts), default=0.0), 2),
            "sleep_lateness_ms_p99": p99(late), "sleep_lateness_ms_max": round(max(late, default=0.0), 1)}, state


def clients_main(args: argparse.Namespace) -> None:
    stop_at = time.monotonic() + (args.stop_at - time.time())
    print(json.dumps(asyncio.run(spectators(args.clients, args.port, args.match, stop_at))))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--clients", type=int, default=500)
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--rate", type=float, default=20.0, help="ticks per second of the match (default 20)")
    parser.add_argument("--client-processes", type=int, default=1,
                        help="processes the spectators are spread over (default 1)")
    parser.add_argument("--realtime", action=argparse.BooleanOptionalAction, default=True,
                        help="the server's --realtime (default on)")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--role", choices=["bench", "clients"], default="bench", help=argparse.SUPPRESS)
    parser.add_argument("--port", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--match", help=argparse.SUPPRESS)
    parser.add_argument("--stop-at", type=float, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role == "clients":
        clients_main(args)
        return
    port = free_port()
    server = subprocess.Popen(
        [sys.executable, "-m", "arena.cli", "serve", "--port", str(port), "--no-replay", "--max-matches", "4",
         "--realtime" if args.realtime else "--no-realtime"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(100):
            try:
                health(port)
                break
            except OSError:
                time.sleep(0.1)
        cpu_before, _ = process_figures(server.pid)
        started = time.monotonic()
        figures, state = asyncio.run(run(args.clients, args.seconds, port, args.rate, max(1, args.client_processes)))
        elapsed = time.monotonic() - started
        cpu_after, rss = process_figures(server.pid)
        figures.update({
            "clients": args.clients,
            "seconds": args.seconds,
            "ticks_per_second": args.rate,
            "tick_lateness_ms_p99": state["tick_lateness_ms_p99"],
            "realtime_matches": state["realtime_matches"],
            "dropped_spectators": state["dropped_spectators"],
            "server_cpu_pct": round(100 * (cpu_after - cpu_before) / elapsed, 1),
            "server_rss_mib": round(rss, 1),
        })
    finally:
        server.terminate()
        server.wait(10)
    if args.json:
        print(json.dumps(figures))
    else:
        for key, value in figures.items():
            print(f"{key:24s} {value}")


if __name__ == "__main__":
    main()
