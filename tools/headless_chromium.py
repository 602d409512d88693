"""
Headless Chromium as the README's screenshots (readme_views.py) and the view tests run it.

The browser runs with software WebGL (SwiftShader) and a virtual-time budget, every
compositor stage run before each frame is drawn: virtual time then advances as the page's
timers ask, also on a loaded machine. Each run has its own profile and its own session, so
that its helper processes end with it, also on a timeout.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
from pathlib import Path

BROWSER_TIMEOUT = 90.0      # s (wall) per Chromium run


class ChromiumMissing(RuntimeError):
    """There is no Chromium on PATH."""


def find_chromium() -> str:
    """Return Chromium's path; ChromiumMissing where there is none."""
    for name in ('chromium', 'chromium-browser'):
        found = shutil.which(name)
        if found:
            return found
    raise ChromiumMissing('no chromium on PATH (Debian: apt-get install -y chromium)')


def run_chromium(url: str, profile: Path, budget_ms: int, window: tuple[int, int], *,
                 screenshot: Path | None = None,
                 timeout: float = BROWSER_TIMEOUT) -> tuple[int, str]:
    """
    Run headless Chromium on `url` for `budget_ms` of virtual time in a `window` (px).

    Writes a PNG to `screenshot` where one is given, else dumps the DOM. Returns Chromium's
    exit code and its standard output (the DOM); a run that outlasts `timeout` is killed, with
    its helpers, and returns the kill's code.
    """
    args = [find_chromium(), '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic',
            '--run-all-compositor-stages-before-draw', '--no-first-run',
            '--disable-background-networking', '--disable-component-update', '--disable-sync',
            f'--user-data-dir={profile}', '--use-gl=angle', '--use-angle=swiftshader',
            '--enable-unsafe-swiftshader', f'--window-size={window[0]},{window[1]}',
            '--hide-scrollbars', f'--virtual-time-budget={budget_ms}',
            f'--screenshot={screenshot}' if screenshot else '--dump-dom', url]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    out = ''
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.wait()
    return proc.returncode, out
