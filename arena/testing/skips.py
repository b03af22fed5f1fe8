"""Skip a test for what this machine lacks, but never under CI.

A test that needs something a user's machine may not have (Chromium, Ray, bubblewrap, an optional
extra) skips there with a reason that says what is missing and how to install it.  The CI machine
installs everything, so there the same gap is a failure: a test skipped under CI would be counted
as passing without having run.  CI is recognised by the environment variable ``CI=true``.

    from arena.testing.skips import missing, require_modules

    require_modules("ray", extra="ray", module=True)   # at the top of a test module
    if shutil.which("chromium") is None:               # in a test or a fixture
        missing("no chromium on PATH (apt-get install chromium)")

This module imports pytest, which only the ``test`` extra installs: `arena.testing` does not
import it, so the conformance checks stay usable without pytest.
"""

from __future__ import annotations

import importlib.util
import os
from typing import NoReturn

import pytest

CI_SUFFIX = " (CI=true: not skipping)"
"""Appended to the reason of a test failed under CI rather than skipped."""


def under_ci() -> bool:
    """Whether this run is CI's, where every test must run (``CI=true``)."""
    return os.environ.get("CI") == "true"


def missing(reason: str, *, module: bool = False) -> NoReturn:
    """Skip the current test for `reason` (what is missing, and how to install it); under
    ``CI=true`` fail it instead, with the same reason and no traceback.

    `module=True` skips the whole test module when called at its top level (pytest's
    ``allow_module_level``); from a test or a fixture leave it False.
    """
    __tracebackhide__ = True  # pytest then reports the caller's line, not this one
    if under_ci():
        pytest.fail(reason + CI_SUFFIX, pytrace=False)
    pytest.skip(reason, allow_module_level=module)


def require_modules(*names: str, extra: str, module: bool = False) -> None:
    """Go on if every module of `names` can be found; otherwise `missing(...)`, naming the absent
    ones and the project's optional `extra` that installs them.

    The modules are looked up, not imported (a dotted name imports its parents only), so that
    collecting a test file stays cheap: Ray takes seconds to import.  A test that needs the import
    itself to work catches its ImportError and calls `missing`.
    """
    __tracebackhide__ = True
    if not names:
        raise ValueError("require_modules needs at least one module name")
    absent = [name for name in names if not _findable(name)]
    if absent:
        verb = "is" if len(absent) == 1 else "are"
        missing(f"{', '.join(absent)} {verb} not installed (the optional {extra} extra: pip install -e '.[{extra}]')",
                module=module)


def _findable(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:  # a dotted name whose parent package is absent
        return False
