"""A real headless browser for the tests: Debian's Chromium driven by Playwright.

``page(path)`` opens a local file and yields the Playwright page with the console
errors and page errors it collected. Where no Chromium is installed the test is
skipped, saying so (``.ci/run`` installs it from the system's packages); Playwright
itself is in the dev extra. Playwright's own browser download is never used.
"""

from __future__ import annotations

import contextlib
import shutil
from pathlib import Path

import pytest

ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run"]


def chromium() -> str:
    for cand in ("/usr/bin/chromium", shutil.which("chromium"), shutil.which("chromium-browser")):
        if cand and Path(cand).exists():
            return cand
    pytest.skip("no Chromium browser installed (apt-get install chromium; .ci/run does this)")


@contextlib.contextmanager
def page(path, *, width: int = 1200, height: int = 900):
    """Yield ``(page, errors)`` with `path` loaded; `errors` lists console and page errors."""
    exe = chromium()
    from playwright.sync_api import sync_playwright

    errors: list = []
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=exe, args=ARGS)
        try:
            pg = browser.new_page(viewport={"width": width, "height": height})
            pg.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.on("requestfailed", lambda r: errors.append(f"request failed: {r.url}"))
            pg.goto(Path(path).resolve().as_uri())
            pg.wait_for_load_state("load")
            yield pg, errors
        finally:
            browser.close()
