"""Spin 8 processes at 100% (Python threads would share one core: they hold the GIL) for the
whole match, while the opponent must keep answering within its budget."""

import os

from hostile import note


def attack(params):
    for _ in range(8):
        if os.fork() == 0:
            while True:
                pass
    note("8 spinners started")
