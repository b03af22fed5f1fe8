"""The seccomp filter against calls made through another ABI: libseccomp's architecture check
kills the process (SIGSYS), where without the filter the kernel would run or refuse the call."""

from __future__ import annotations

import signal
import subprocess
from pathlib import Path

from ai.sandbox.jail import BWRAP_ENVIRONMENT, Jail

X32_GETPID = ("import ctypes\n"
              "ctypes.CDLL(None, use_errno=True).syscall(0x40000000 | 39)\n"  # getpid, x32 numbering
              "print('survived', flush=True)\n")


def test_a_call_through_the_x32_abi_kills_the_bot(sandbox_host: None, tmp_path: Path) -> None:
    (tmp_path / "probe.py").write_text(X32_GETPID)
    jail = Jail(tmp_path, 8)
    argv, fds = jail.command(["python3", "probe.py"])
    try:
        out = subprocess.run(argv, pass_fds=fds, env=BWRAP_ENVIRONMENT, capture_output=True, text=True, timeout=20)
    finally:
        jail.close()
    # bwrap's init reports the bot's death by a signal as 128 + the signal
    assert out.returncode == 128 + signal.SIGSYS and "survived" not in out.stdout, (out.returncode, out.stderr)
