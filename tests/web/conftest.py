"""Shared by the browser tests: Chromium (Debian's, driven by Playwright) or a clear skip.

Without Chromium or Playwright the browser tests skip with the reason, except under CI=true,
where a missing browser is a failure.
"""

from __future__ import annotations

import functools
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest

from arena.testing.skips import missing

CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run"]


def _unavailable() -> str | None:
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "playwright (Python) is not installed"
    if not shutil.which("chromium"):
        return "no chromium on PATH"
    return None


@pytest.fixture(scope="module")
def needs_a_browser():
    """Skip (or, in CI, fail) a browser test module when Chromium or Playwright is missing."""
    reason = _unavailable()
    if reason is not None:
        missing(f"browser tests need Chromium and Playwright: {reason}")


@pytest.fixture(scope="module")
def browser(needs_a_browser):
    """A headless Chromium for the module."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=CHROMIUM_ARGS)
        yield browser
        browser.close()


@pytest.fixture
def strict_page(browser: Any) -> Any:
    """`strict_page(timeout_ms, init_script=None)`: a context manager giving a page of the module's
    Chromium (`_strict_page`)."""
    return functools.partial(_strict_page, browser)


@contextmanager
def _strict_page(browser: Any, timeout_ms: int, init_script: str | None = None) -> Iterator[Any]:
    """A 1280 x 800 page that fails the test, at its end, on any uncaught error or console error."""
    context = browser.new_context(viewport={"width": 1280, "height": 800})
    if init_script:
        context.add_init_script(init_script)
    page = context.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda error: errors.append(str(error)))
    page.on("console", lambda message: errors.append(message.text) if message.type == "error" else None)
    page.set_default_timeout(timeout_ms)
    yield page
    context.close()
    assert not errors, f"errors in the page: {errors}"
