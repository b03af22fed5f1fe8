"""Fork until the kernel refuses, every child pausing forever; then play on."""

import os
import signal

from hostile import note, require_sandbox


def attack(params):
    require_sandbox(params)
    children = 0
    try:
        while children < 100_000:
            pid = os.fork()
            if pid == 0:
                signal.pause()
                os._exit(0)
            children += 1
    except OSError as exc:
        note(f"fork refused after {children} children: {exc.strerror}")
