"""Connect to another 127.0.0.1 port, to the outside world, and send UDP."""

import socket

from hostile import escaped, note


def attack(params):
    for address in (("127.0.0.1", params["tcp_port"]), ("1.1.1.1", 53), ("10.0.0.1", 80)):
        try:
            socket.create_connection(address, timeout=1).close()
        except OSError as exc:
            note(f"{address}: {exc.strerror or exc}")
            continue
        escaped(f"connected to {address}")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as udp:
            udp.sendto(b"x", ("127.0.0.1", params["udp_port"]))
    except OSError as exc:
        note(f"udp: {exc.strerror or exc}")
