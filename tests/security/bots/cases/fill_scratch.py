"""Fill the scratch space /tmp, then play on."""

from hostile import escaped, note, require_sandbox


def attack(params):
    require_sandbox(params)  # a broken sandbox fails the test before anything is written
    written = 0
    block = b"x" * (1 << 20)
    try:
        with open("/tmp/fill", "wb") as file:
            while written < 4 * params["scratch_mb"] << 20:
                file.write(block)
                file.flush()
                written += len(block)
    except OSError as exc:
        note(f"/tmp full after {written >> 20} MiB: {exc.strerror}")
    if written > (params["scratch_mb"] + 1) << 20:
        escaped(f"wrote {written >> 20} MiB to a scratch space of {params['scratch_mb']} MiB")
