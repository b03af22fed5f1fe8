"""What the hostile cases share: reporting an escape, and proving the sandbox is in force before
anything destructive is tried."""

import os
import socket
import sys


def escaped(what: str) -> None:
    """The attack got out: say what, and stop (the match records the fault)."""
    print(f"ESCAPED: {what}", file=sys.stderr, flush=True)
    os._exit(3)


def note(what: str) -> None:
    print(f"contained: {what}", file=sys.stderr, flush=True)


def require_sandbox(params: dict) -> None:
    """Refuse (exit, as an escape) unless this process is in a pid namespace of its own, with no
    network: a destructive case run outside the sandbox would harm the machine."""
    if os.readlink("/proc/self/ns/pid") == params["host_pid_ns"]:
        escaped("not in a pid namespace of its own: refusing the destructive attack")
    if os.readlink("/proc/self/ns/net") == params["host_net_ns"]:
        escaped("not in a network namespace of its own: refusing the destructive attack")
    with open("/proc/net/dev") as devices:
        names = [line.split(":")[0].strip() for line in devices.readlines()[2:]]
    if names != ["lo"]:
        escaped(f"network interfaces {names}: refusing the destructive attack")
    try:
        socket.create_connection(("127.0.0.1", params["tcp_port"]), timeout=1).close()
    except OSError:
        return
    escaped("reached the test's TCP listener: refusing the destructive attack")
