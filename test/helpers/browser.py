"""
Headless Chromium for the tests of the browser pages: a screenshot or the DOM of a page.

Chromium runs as the README's screenshots run it (tools/headless_chromium.py: software
WebGL, a virtual-time budget, a profile and a session of its own); a test skips where there
is no Chromium.
"""

from __future__ import annotations

import json
import re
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


def page_data(page: Path) -> dict:
    """Return the data a motion.html page embeds (its ``motion-data`` JSON), as written."""
    text = page.read_text(encoding='utf-8')
    match = re.search(r'<script id="motion-data" type="application/json">(.*?)</script>',
                      text, re.S)
    assert match, f'{page}: no motion-data in the page'
    return json.loads(match.group(1).replace('<\\/', '</'))
