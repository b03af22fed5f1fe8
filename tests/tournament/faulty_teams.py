"""Teams that misbehave, for the tournament tests (loaded through a plan's `modules`)."""

import os

from ai.registry import register_team
from ai.team import Team


@register_team("worker_killer", games=("rts", "soccer"))
class WorkerKiller(Team):
    """Kills the process it runs in as soon as a match starts (a segfault, the OOM killer)."""

    def reset(self, info, seed):
        os._exit(13)

    def act(self, observation):
        return []


@register_team("raiser", games=("rts", "soccer"))
class Raiser(Team):
    """Raises on every tick: the match loop makes it forfeit."""

    def act(self, observation):
        raise RuntimeError("this team always crashes")


@register_team("sleeper", games=("rts", "soccer"))
class Sleeper(Team):
    """Never returns from reset (with an unenforced budget it hangs its worker)."""

    def reset(self, info, seed):
        import time

        time.sleep(600)

    def act(self, observation):
        return []


@register_team("unbuildable", games=("rts", "soccer"))
class Unbuildable(Team):
    """Cannot be built (a missing weights file, say)."""

    def __init__(self):
        raise FileNotFoundError("no weights at runs/missing.npz")

    def act(self, observation):
        return []
