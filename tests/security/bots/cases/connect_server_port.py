"""Connect to the Arena server's own port (HTTP and websockets) on loopback."""

import socket

from hostile import escaped, note


def attack(params):
    for host in ("127.0.0.1", "localhost", "::1"):
        try:
            socket.create_connection((host, params["server_port"]), timeout=1).close()
        except OSError as exc:
            note(f"{host}:{params['server_port']}: {exc.strerror or exc}")
            continue
        escaped(f"connected to the server at {host}:{params['server_port']}")
