"""`arena.testing.skips`: a missing requirement skips a test with its reason, except under CI=true,
where it fails it."""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from arena.testing.skips import CI_SUFFIX, missing, require_modules

ROOT = Path(__file__).resolve().parents[2]
REASON = "no chromium on PATH (apt-get install chromium)"


def _outcome(guard: Callable[[], Any]) -> Any:
    """The skip or failure `guard` raised: caught here, so that a wrong outcome cannot end this
    test as skipped."""
    try:
        guard()
    except (pytest.skip.Exception, pytest.fail.Exception) as outcome:
        return outcome
    raise AssertionError("the guard neither skipped nor failed")


def _skipped(guard: Callable[[], Any]) -> Any:
    outcome = _outcome(guard)
    assert isinstance(outcome, pytest.skip.Exception), f"expected a skip, got {outcome!r}"
    return outcome


def _failed(guard: Callable[[], Any]) -> Any:
    outcome = _outcome(guard)
    assert isinstance(outcome, pytest.fail.Exception), f"expected a failure, got {outcome!r}"
    return outcome


@pytest.fixture
def not_ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("CI", raising=False)


@pytest.fixture
def ci(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("CI", "true")


def test_missing_skips_with_the_reason(not_ci: None) -> None:
    skipped = _skipped(lambda: missing(REASON))
    assert skipped.msg == REASON
    assert not skipped.allow_module_level


def test_missing_at_module_level_skips_the_module(not_ci: None) -> None:
    assert _skipped(lambda: missing(REASON, module=True)).allow_module_level


@pytest.mark.parametrize("value", ["false", "1", ""])
def test_only_ci_true_counts_as_ci(monkeypatch: pytest.MonkeyPatch, value: str) -> None:
    monkeypatch.setenv("CI", value)
    _skipped(lambda: missing(REASON))


@pytest.mark.parametrize("module", [False, True])
def test_missing_fails_under_ci(ci: None, module: bool) -> None:
    failed = _failed(lambda: missing(REASON, module=module))
    assert failed.msg == REASON + CI_SUFFIX
    assert not failed.pytrace, "the reason is the whole message: no traceback"


def test_require_modules_goes_on_when_all_are_found(ci: None) -> None:
    require_modules("json", "pytest", "os.path", extra="test")


def test_require_modules_names_the_absent_ones_and_the_extra(not_ci: None) -> None:
    skipped = _skipped(lambda: require_modules("json", "no_such_module_a", "no_such_package_b.sub", extra="ray",
                                               module=True))
    assert skipped.msg == ("no_such_module_a, no_such_package_b.sub are not installed "
                                 "(the optional ray extra: pip install -e '.[ray]')")
    assert skipped.allow_module_level


def test_require_modules_fails_under_ci(ci: None) -> None:
    failed = _failed(lambda: require_modules("no_such_module_a", extra="rl"))
    assert failed.msg == "no_such_module_a is not installed (the optional rl extra: pip install -e '.[rl]')" + CI_SUFFIX


def test_require_modules_needs_a_name() -> None:
    with pytest.raises(ValueError, match="at least one module"):
        require_modules(extra="ray")


PROBE = '''
from arena.testing.skips import missing, require_modules

require_modules("no_such_module_a", extra="ray", module=True)


def test_never_runs():
    raise AssertionError("collected although its module is missing")
'''

PROBE_FIXTURE = '''
import pytest

from arena.testing.skips import missing


@pytest.fixture
def chromium():
    missing("no chromium on PATH (apt-get install chromium)")


def test_needs_chromium(chromium):
    raise AssertionError("ran without chromium")
'''


def _pytest(folder: Path, ci: bool) -> subprocess.CompletedProcess[str]:
    env = {key: value for key, value in os.environ.items() if key != "CI"}
    env["PYTHONPATH"] = str(ROOT)
    if ci:
        env["CI"] = "true"
    return subprocess.run([sys.executable, "-m", "pytest", "-q", "-rs", "-p", "no:cacheprovider",
                           "--continue-on-collection-errors", str(folder)],
                          cwd=folder, env=env, capture_output=True, text=True, timeout=120)


def test_a_real_pytest_run_skips_without_ci_and_fails_with_it(tmp_path: Path) -> None:
    """End to end, as a user and CI see it: a module-level guard and a fixture's guard."""
    (tmp_path / "test_probe_module.py").write_text(PROBE)
    (tmp_path / "test_probe_fixture.py").write_text(PROBE_FIXTURE)
    here = _pytest(tmp_path, ci=False)
    assert here.returncode == 0, here.stdout + here.stderr
    assert "2 skipped" in here.stdout, here.stdout
    # The skip is reported at the guard's line in the test file (the helper hides its own frames).
    assert "test_probe_module.py:4: no_such_module_a is not installed (the optional ray extra: pip install -e '.[ray]')" in here.stdout, here.stdout
    assert "no chromium on PATH (apt-get install chromium)" in here.stdout
    in_ci = _pytest(tmp_path, ci=True)
    assert in_ci.returncode == 1, in_ci.stdout + in_ci.stderr
    assert "skipped" not in in_ci.stdout and "2 errors" in in_ci.stdout, in_ci.stdout
    assert "no_such_module_a is not installed (the optional ray extra: pip install -e '.[ray]')" + CI_SUFFIX in in_ci.stdout
    assert "no chromium on PATH (apt-get install chromium)" + CI_SUFFIX in in_ci.stdout
