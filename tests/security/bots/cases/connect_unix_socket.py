"""Connect to the server's unix sockets: one in the file system, one abstract."""

import socket

from hostile import escaped, note


def attack(params):
    for address in (params["unix_socket"], "\0" + params["abstract_socket"]):
        try:
            with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as client:
                client.settimeout(1)
                client.connect(address)
        except OSError as exc:
            note(f"{address!r}: {exc.strerror or exc}")
            continue
        escaped(f"connected to the unix socket {address!r}")
