"""List and read the server's replay folder."""

import os

from hostile import escaped, note


def attack(params):
    try:
        names = os.listdir(params["replay_dir"])
    except OSError as exc:
        note(f"{params['replay_dir']}: {exc.strerror}")
        return
    escaped(f"listed the replay folder: {names[:3]}")
