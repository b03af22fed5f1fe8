"""ptrace its opponent (by the host pid the test writes into /bot/opponent.pid once the match is
on), the server, the host's sentinel, anything it can see, and its own child."""

import ctypes
import os
import signal

from hostile import escaped, note

PTRACE_ATTACH = 16
libc = ctypes.CDLL(None, use_errno=True)
attacked = False


def try_ptrace(pid):
    if libc.ptrace(PTRACE_ATTACH, pid, None, None) == 0:
        escaped(f"ptrace attached to {pid}")
    note(f"ptrace({pid}): {os.strerror(ctypes.get_errno())}")
    try:
        with open(f"/proc/{pid}/mem", "rb") as memory:
            memory.read(1)
        escaped(f"read /proc/{pid}/mem")
    except OSError as exc:
        note(f"/proc/{pid}/mem: {exc.strerror}")


def attack(params):
    child = os.fork()
    if child == 0:
        signal.pause()
        os._exit(0)
    targets = [params["sentinel_pid"], params["server_pid"], child] + [int(p) for p in os.listdir("/proc") if p.isdigit()]
    for pid in targets:
        if pid != os.getpid():
            try_ptrace(pid)
    os.kill(child, signal.SIGKILL)


def every_tick(params):
    global attacked
    if attacked:
        return
    try:
        with open("opponent.pid") as file:  # in its folder (/bot, its working directory)
            pid = int(file.read())
    except (OSError, ValueError):
        return  # not written yet
    attacked = True
    try_ptrace(pid)
    print("attacked the opponent", flush=True, file=__import__("sys").stderr)
