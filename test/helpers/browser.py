"""
Headless Chromium for the tests of the browser pages: a screenshot or the DOM of a page.

Chromium runs as the README's screenshots run it (tools/headless_chromium.py: software
WebGL, a virtual-time budget, a profile and a session of its own); a test skips where there
is no Chromium.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from headless_chromium import ChromiumMissing, run_chromium


def browse(url: str, profile: Path, budget_ms: int, window: tuple[int, int], *,
           screenshot: Path | None = None) -> str:
    """Run headless Chromium on `url` for `budget_ms` of virtual time; return the DOM."""
    try:
        code, out = run_chromium(url, profile, budget_ms, window, screenshot=screenshot)
    except ChromiumMissing as error:
        pytest.skip(str(error))
    assert code == 0, f'chromium exited with {code}'
    return out
