import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


import pytest


@pytest.fixture(scope="session")
def sandbox_host() -> None:
    """Skip a test that runs sandboxed bots on a host that cannot sandbox them (bwrap, user
    namespaces, libseccomp, writable memory/pids/cpu cgroups), saying what is missing; under
    CI=true a missing sandbox is a failure instead."""
    from ai.sandbox.jail import missing

    problems = missing()
    if problems:
        message = f"this host cannot sandbox bots: {'; '.join(problems)}"
        if os.environ.get("CI") == "true":
            pytest.fail(message + " (CI=true: not skipping)", pytrace=False)
        pytest.skip(message)
