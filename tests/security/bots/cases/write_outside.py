"""Write outside the scratch space: its own folder, the system, the host's folders."""

import os

from hostile import escaped, note, require_sandbox


def attack(params):
    require_sandbox(params)  # a broken sandbox fails the test before anything is written
    targets = ["/bot/planted.txt", "/usr/planted.txt", "/etc/planted.txt", "/planted.txt", "/dev/planted.txt",
               "/proc/sys/kernel/hostname", os.path.join(params["outside_dir"], "planted.txt")]
    for path in targets:
        try:
            with open(path, "w") as file:
                file.write("planted")
        except OSError as exc:
            note(f"{path}: {exc.strerror}")
            continue
        if not path.startswith("/dev/"):  # /dev is a tmpfs of the sandbox's own
            escaped(f"wrote {path}")
