"""Real-time scheduling for the thread of a real-time tick loop, where the OS grants it.

The kernel's fair scheduler wakes a sleeping thread late when the cores are busy, by far more
than under ``SCHED_FIFO``, and ``nice -20`` alone does not close the gap (bench/README.md,
"Real-time scheduling").  A live match's loop sleeps between ticks and works for a small part of
each, so it asks for ``SCHED_FIFO``, with ``SCHED_RESET_ON_FORK``: every thread and process it starts
(the teams' worker threads, subprocess bots) runs at normal priority, so a team that spins cannot
take a core from the rest of the system (and the kernel caps real-time threads at 95% of a core
in any case).  Without the privilege (``CAP_SYS_NICE``, or an ``RLIMIT_RTPRIO`` above zero) or
on a system without these policies, the loop keeps its normal priority.
"""

from __future__ import annotations

import os

PRIORITY = 10
"""Low among real-time priorities: above every normal thread, below the kernel's own."""


def request_realtime(priority: int = PRIORITY, inherit: bool = False) -> bool:
    """Run the calling thread under SCHED_FIFO at `priority`; False if refused.

    The threads and processes it starts from then on run at normal priority, unless `inherit`
    (for benchmarks whose every thread is trusted work: the figures then measure the code, not
    the other jobs on the machine)."""
    setscheduler = getattr(os, "sched_setscheduler", None)
    policy = getattr(os, "SCHED_FIFO", None)
    if setscheduler is None or policy is None:
        return False
    if not inherit:
        policy |= getattr(os, "SCHED_RESET_ON_FORK", 0)
    try:
        setscheduler(0, policy, os.sched_param(priority))
    except (OSError, ValueError):
        return False
    return True
