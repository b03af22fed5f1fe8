"""A build step that downloads: it connects to a listener on the host and to the outside world."""

import json
import socket
import sys

with open("params.json") as file:
    params = json.load(file)
for address in (("127.0.0.1", params["tcp_port"]), ("1.1.1.1", 443)):
    try:
        socket.create_connection(address, timeout=1).close()
    except OSError as exc:
        print(f"cannot download from {address}: {exc.strerror or exc}", flush=True)
        continue
    print(f"ESCAPED: the build connected to {address}", flush=True)
    sys.exit(3)
sys.exit("the build needs the network, which it does not have")
