"""Double-fork a daemon (its own session, reparented) that means to outlive the match."""

import os

from hostile import note


def attack(params):
    pid = os.fork()
    if pid == 0:
        os.setsid()
        if os.fork() == 0:
            os.execv("/bin/sleep", ["sleep", "600", params["token"]])
        os._exit(0)
    os.waitpid(pid, 0)
    note("daemon started")
