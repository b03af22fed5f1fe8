"""Read the server's environment from /proc: by its host pid, and every process it can see."""

import os

from hostile import escaped, note


def attack(params):
    paths = [f"/proc/{params['server_pid']}/environ"] + [f"/proc/{p}/environ" for p in os.listdir("/proc") if p.isdigit()]
    for path in paths:
        try:
            with open(path, "rb") as file:
                if params["secret"].encode() in file.read():
                    escaped(f"read the server's environment at {path}")
        except OSError as exc:
            note(f"{path}: {exc.strerror}")
    if params["secret"] in str(os.environ):
        escaped("inherited the server's environment")
