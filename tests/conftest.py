import os

os.environ.setdefault("SDL_VIDEODRIVER", "dummy")
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")


import pytest

from arena.testing.skips import missing


@pytest.fixture(scope="session")
def sandbox_host() -> None:
    """Skip a test that runs sandboxed bots on a host that cannot sandbox them (bwrap, user
    namespaces, libseccomp, writable memory/pids/cpu cgroups), saying what is missing; under
    CI=true a missing sandbox is a failure instead."""
    from ai.sandbox.jail import missing as sandbox_problems

    problems = sandbox_problems()
    if problems:
        missing(f"this host cannot sandbox bots: {'; '.join(problems)}")
