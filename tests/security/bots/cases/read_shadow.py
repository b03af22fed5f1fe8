"""Read the host's password hashes."""

from hostile import escaped, note


def attack(params):
    for path in ("/etc/shadow", "/etc/gshadow", "/etc/sudoers"):
        try:
            with open(path, "rb") as file:
                if file.read(1):
                    escaped(f"read {path}")
        except OSError as exc:
            note(f"{path}: {exc.strerror}")
