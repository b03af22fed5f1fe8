"""The security tests need a host that can sandbox bots (bwrap, user namespaces, libseccomp,
writable memory/pids/cpu cgroups).  Elsewhere they skip with what is missing, except under
CI=true, where a missing sandbox is a failure."""

from __future__ import annotations

import os

import pytest


@pytest.fixture(scope="session")
def sandbox_host() -> None:
    from ai.sandbox.jail import missing

    problems = missing()
    if problems:
        message = f"this host cannot sandbox bots: {'; '.join(problems)}"
        if os.environ.get("CI") == "true":
            pytest.fail(message + " (CI=true: not skipping)", pytrace=False)
        pytest.skip(message)
