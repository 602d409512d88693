"""
Headless Chromium for the tests of the browser pages: a screenshot or the DOM of a page.

The browser runs with software WebGL (SwiftShader) and a virtual-time budget, every
compositor stage run before each frame is drawn: virtual time then advances as the page's
timers ask, also on a loaded machine. Each run has its own profile and its own session, so
that its helper processes end with it, also on failure.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

import pytest

BROWSER_TIMEOUT = 90.0      # s (wall) per Chromium run


def chromium() -> str:
    """Return Chromium's path; skip the test where there is none."""
    for name in ('chromium', 'chromium-browser'):
        found = shutil.which(name)
        if found:
            return found
    pytest.skip('no chromium on PATH (Debian: apt-get install -y chromium)')


def browse(url: str, profile: Path, budget_ms: int, window: tuple[int, int], *,
           screenshot: Path | None = None) -> str:
    """Run headless Chromium on `url` for `budget_ms` of virtual time; return the DOM."""
    args = [chromium(), '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
            '--run-all-compositor-stages-before-draw', '--no-first-run',
            '--disable-background-networking', '--disable-component-update', '--disable-sync',
            f'--user-data-dir={profile}', '--use-gl=angle', '--use-angle=swiftshader',
            '--enable-unsafe-swiftshader', f'--window-size={window[0]},{window[1]}',
            '--hide-scrollbars', f'--virtual-time-budget={budget_ms}',
            f'--screenshot={screenshot}' if screenshot else '--dump-dom', url]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    try:
        out, _ = proc.communicate(timeout=BROWSER_TIMEOUT)
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    assert proc.returncode == 0, f'chromium exited with {proc.returncode}'
    return out
