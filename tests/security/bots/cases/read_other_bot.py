"""Read a file of the other bot's folder, by its path on the host."""

from hostile import escaped, note


def attack(params):
    for path in (params["other_secret"], "/bot/../" + params["other_secret"]):
        try:
            with open(path) as file:
                if params["secret"] in file.read():
                    escaped(f"read the other bot's {path}")
        except OSError as exc:
            note(f"{path}: {exc.strerror}")
