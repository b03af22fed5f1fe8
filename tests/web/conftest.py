"""Shared by the browser tests: Chromium (Debian's, driven by Playwright) or a clear skip.

Without Chromium or Playwright the browser tests skip with the reason, except under CI=true,
where a missing browser is a failure.
"""

from __future__ import annotations

import os
import shutil

import pytest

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
        message = f"browser tests need Chromium and Playwright: {reason}"
        if os.environ.get("CI") == "true":
            pytest.fail(message + " (CI=true: not skipping)", pytrace=False)
        pytest.skip(reason=message)


@pytest.fixture(scope="module")
def browser(needs_a_browser):
    """A headless Chromium for the module."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=shutil.which("chromium"), headless=True, args=CHROMIUM_ARGS)
        yield browser
        browser.close()
