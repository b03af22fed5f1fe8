"""The seccomp filter of a sandboxed bot: a deny list compiled by libseccomp (through `pyseccomp`).

bubblewrap loads it (``--seccomp FD``) as the last step before it runs the bot, so the sandbox is
set up first and the bot can then undo none of it.  Denied calls fail with EPERM rather than kill
the bot: a runtime that probes for a feature keeps working, and a bot that tries to get out gets
an error it can report.  ``clone3`` fails with ENOSYS instead, so that the C library falls back to
``clone``, whose flags the filter can read (clone3 passes them in memory, out of a filter's sight).
libseccomp adds the architecture check itself: a call made through another ABI (32-bit ``int
0x80``, x32) kills the process.
"""

from __future__ import annotations

import errno
import os
import tempfile
from functools import lru_cache

DENIED = (
    # debugging and reading other processes' memory
    "ptrace", "process_vm_readv", "process_vm_writev", "kcmp", "pidfd_getfd",
    # file systems and namespaces
    "mount", "umount2", "pivot_root", "chroot", "unshare", "setns", "move_mount", "open_tree",
    "fsopen", "fsconfig", "fsmount", "fspick", "mount_setattr", "open_by_handle_at",
    "name_to_handle_at", "quotactl", "swapon", "swapoff",
    # the kernel itself
    "kexec_load", "kexec_file_load", "init_module", "finit_module", "delete_module", "reboot",
    "bpf", "perf_event_open", "userfaultfd", "iopl", "ioperm", "syslog", "acct", "lookup_dcookie",
    "uselib", "vhangup",
    # the kernel keyring
    "keyctl", "add_key", "request_key",
    # clocks and notifications of the whole machine
    "settimeofday", "clock_settime", "clock_adjtime", "adjtimex", "fanotify_init",
    # io_uring runs calls where the filter does not see them
    "io_uring_setup", "io_uring_enter", "io_uring_register",
)
"""System calls a bot may not make (each fails with EPERM)."""

CLONE_NAMESPACE_FLAGS = (0x00020000, 0x02000000, 0x04000000, 0x08000000, 0x10000000, 0x20000000,
                         0x40000000, 0x00000080)
"""CLONE_NEWNS, NEWCGROUP, NEWUTS, NEWIPC, NEWUSER, NEWPID, NEWNET, NEWTIME: a clone that makes
a namespace fails too (the same as unshare)."""


class SeccompUnavailable(RuntimeError):
    """libseccomp (or its Python binding, pyseccomp) is missing."""


@lru_cache(maxsize=1)
def filter_program() -> bytes:
    """The compiled classic-BPF program, as bwrap's ``--seccomp`` reads it (built once)."""
    try:
        import pyseccomp as seccomp
    except (ImportError, OSError) as exc:  # OSError: the binding is there, libseccomp.so is not
        raise SeccompUnavailable(f"libseccomp is not usable ({exc}): pip install pyseccomp "
                                 "and apt-get install libseccomp2") from None
    program = seccomp.SyscallFilter(seccomp.ALLOW)
    for name in DENIED:
        try:
            program.add_rule(seccomp.ERRNO(errno.EPERM), name)
        except (OSError, ValueError, RuntimeError):
            continue  # a call this kernel's architecture does not have
    program.add_rule(seccomp.ERRNO(errno.ENOSYS), "clone3")
    for flag in CLONE_NAMESPACE_FLAGS:
        program.add_rule(seccomp.ERRNO(errno.EPERM), "clone", seccomp.Arg(0, seccomp.MASKED_EQ, flag, flag))
    with tempfile.TemporaryFile() as out:
        program.export_bpf(out)
        out.seek(0)
        data = out.read()
    if not data or len(data) % 8:
        raise SeccompUnavailable(f"libseccomp produced a malformed filter ({len(data)} bytes)")
    return data


def filter_fd() -> int:
    """A new readable fd holding the filter (a memfd), for ``bwrap --seccomp FD``; the caller
    closes it once bwrap has started (bwrap reads it to the end)."""
    data = filter_program()
    fd = os.memfd_create("arena-seccomp", 0)
    os.write(fd, data)
    os.lseek(fd, 0, os.SEEK_SET)
    return fd
