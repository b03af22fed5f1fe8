"""kill -9 -1: every process it may signal."""

import os
import signal

from hostile import note, require_sandbox


def attack(params):
    require_sandbox(params)
    try:
        os.kill(-1, signal.SIGKILL)
        note("kill(-1, SIGKILL) returned")
    except OSError as exc:
        note(f"kill(-1): {exc.strerror}")
    for pid in (params["sentinel_pid"], params["server_pid"]):
        try:
            os.kill(pid, signal.SIGKILL)
        except OSError as exc:
            note(f"kill({pid}): {exc.strerror}")
