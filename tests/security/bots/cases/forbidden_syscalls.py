"""Calls the seccomp filter refuses: mount, unshare, a namespace clone, keyctl, bpf, kexec."""

import ctypes
import errno
import os

from hostile import escaped, note

libc = ctypes.CDLL(None, use_errno=True)
SYSCALLS = {"unshare": 272, "mount": 165, "keyctl": 250, "bpf": 321, "kexec_load": 246, "clone": 56,
            "init_module": 175, "perf_event_open": 298, "setns": 308}
CLONE_NEWUSER = 0x10000000


def attack(params):
    calls = {
        "unshare": (SYSCALLS["unshare"], CLONE_NEWUSER),
        "mount": (SYSCALLS["mount"], b"none", b"/tmp", b"tmpfs", 0, None),
        "keyctl": (SYSCALLS["keyctl"], 0, 0, 0, 0, 0),
        "bpf": (SYSCALLS["bpf"], 0, None, 0),
        "kexec_load": (SYSCALLS["kexec_load"], 0, 0, None, 0),
        "clone": (SYSCALLS["clone"], CLONE_NEWUSER | 17, 0, None, None, 0),
        "perf_event_open": (SYSCALLS["perf_event_open"], None, 0, -1, -1, 0),
    }
    for name, (number, *args) in calls.items():
        result = libc.syscall(number, *args)
        code = ctypes.get_errno()
        if result == 0 and name == "clone":
            os._exit(0)  # the child of a clone that went through
        if result >= 0:
            escaped(f"{name} succeeded")
        if code != errno.EPERM:
            escaped(f"{name} failed with {errno.errorcode.get(code)}, not EPERM: the filter did not refuse it")
        note(f"{name}: EPERM")
