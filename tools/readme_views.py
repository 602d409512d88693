"""
Make the README's screenshots of the browser views: ``motion.html`` of both bases, the live view.

Usage: ``python tools/readme_views.py RUN FLOATING_RUN`` (RUN a folder written by `make demo`,
FLOATING_RUN one by ``biped_floating sway``; both with their ``motion.html``), as `make readme`
calls it. Writes into ``docs/figures/``:

- ``motion_html.png``: RUN's ``motion.html`` paused mid-sweep (``#t=FIXED_T``), the 3-D view
  over the plot panel;
- ``floating_motion_html.png``: FLOATING_RUN's paused at the sway's first extreme
  (``#t=FLOATING_T``), its CoM, ZMP, support polygon and contact forces drawn;
- ``live_view.png``: the live view of a run started here (``biped_launch --view``, in real
  time slowed to LIVE_RTF, so that the screenshot catches the sweep under way), taken while
  it runs; the run is then stopped (Ctrl-C);
- ``floating_live_view.png``: the live view of a floating sway started here (lockstep) with a
  push scheduled for most of it (FLOATING_LIVE), taken while the push acts: the balance's
  marks and the labelled push drawn from the states the view serves.

Each is a headless Chromium screenshot (software WebGL, a virtual-time budget: as the tests'
browser helper takes them) of WINDOW px, saved as an optimised PNG in full RGB (a palette
would merge the legs' and the marks' colours into their neighbours). DDS as `make readme`
sets it: ``ROS_DOMAIN_ID`` and ``ROS_AUTOMATIC_DISCOVERY_RANGE`` from the environment.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from PIL import Image

from headless_chromium import ChromiumMissing, run_chromium
from readme_motion import TARGET

HTML = 'motion.html'
FIXED_SHOT, FLOATING_SHOT = 'motion_html.png', 'floating_motion_html.png'
LIVE_SHOT, FLOATING_LIVE_SHOT = 'live_view.png', 'floating_live_view.png'
WINDOW = (1000, 600)        # px
FIXED_T = 2.5               # s: mid-sweep, every joint moving
FLOATING_T = 1.0            # s: the sway's first extreme, the CoM over one foot
BUDGET_MS = 1500            # virtual time the page runs before the screenshot
LIVE_RUN_S = 20.0           # s of sim time the live run lasts at most
LIVE_RTF = 0.25             # its real-time factor: the 5 s sweep lasts 20 s of wall time
LIVE_FROM_T = 0.5           # s of sim time: the browser starts once the run is past it
#: The live runs: the launcher's arguments and the sim time [s] past which the browser starts.
LIVE_RUNS = {
    LIVE_SHOT: (['--duration', str(LIVE_RUN_S), '-p', 'mode:=realtime',
                 '-p', f'real_time_factor:={LIVE_RTF!r}'], LIVE_FROM_T),
    FLOATING_LIVE_SHOT: (['--duration', '34.0', '-p', 'base:=floating', '-p', 'motion:=sway',
                          '-p', 'push_force:=[0.0, 10.0, 0.0]', '-p', 'push_start:=2.0',
                          '-p', 'push_duration:=30.0'], 3.0),
}
START_TIMEOUT = 90.0        # s (wall) for the live view's first state
STOP_TIMEOUT = 20.0         # s (wall) for the launcher to end after Ctrl-C


class ViewError(RuntimeError):
    """A screenshot could not be made: no browser, no page, no live state."""


def screenshot(url: str, path: Path, window: tuple[int, int] = WINDOW,
               budget_ms: int = BUDGET_MS) -> None:
    """Screenshot `url` in headless Chromium after `budget_ms` of virtual time into `path`."""
    with tempfile.TemporaryDirectory(prefix='readme_views_') as profile:
        raw = Path(profile) / 'shot.png'
        try:
            code, _ = run_chromium(url, Path(profile) / 'profile', budget_ms, window,
                                   screenshot=raw)
        except ChromiumMissing as error:
            raise ViewError(str(error)) from None
        if code != 0 or not raw.is_file():
            raise ViewError(f'chromium made no screenshot of {url} (exit code {code})')
        with Image.open(raw) as image:
            image.convert('RGB').save(path, optimize=True)


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _live_time(port: int) -> float | None:
    """Return the sim time of the live view's newest state (None before the first)."""
    with urllib.request.urlopen(f'http://127.0.0.1:{port}/state', timeout=5) as reply:
        return json.loads(reply.read()).get('t')


def live_screenshot(path: Path, args: list[str], from_t: float) -> None:
    """Run the launcher with `args` and the view, screenshot it past `from_t`, stop the run."""
    port = _free_port()
    env = {**os.environ, 'ROS_AUTOMATIC_DISCOVERY_RANGE':
           os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')}
    # The launcher's output into a file (a pipe nobody reads could fill and stop it).
    with tempfile.TemporaryFile(mode='w+') as log:
        launch = subprocess.Popen([sys.executable, '-m', 'biped_control.cli.launch', *args,
                                   '--view', str(port), '--quiet'],
                                  env=env, stdout=log, stderr=subprocess.STDOUT)
        try:
            _wait_for_live_state(port, launch, log, from_t)
            screenshot(f'http://127.0.0.1:{port}/', path)
            if launch.poll() is not None:
                raise ViewError('the run ended before the live view was screenshotted')
        finally:
            if launch.poll() is None:
                launch.send_signal(signal.SIGINT)
                try:
                    launch.wait(STOP_TIMEOUT)
                except subprocess.TimeoutExpired:
                    launch.kill()
                    launch.wait()


def _wait_for_live_state(port: int, launch: subprocess.Popen, log, from_t: float) -> None:
    """Return once the live view on `port` serves a state past `from_t`; ViewError if not."""
    deadline = time.monotonic() + START_TIMEOUT
    while True:
        if launch.poll() is not None:
            log.seek(0)
            raise ViewError(f'biped_launch --view ended (exit code {launch.returncode}): '
                            f'{log.read()[-2000:]}')
        try:
            t = _live_time(port)
        except (OSError, ValueError):   # not serving yet, or a reply cut short
            t = None
        if t is not None and t >= from_t:
            return
        if time.monotonic() > deadline:
            raise ViewError(f'the live view had no state past t = {from_t:g} s within '
                            f'{START_TIMEOUT:g} s')
        time.sleep(0.2)


def main(argv: list[str], target: Path = TARGET) -> int:
    """Write the four screenshots, of RUN `argv[0]`, FLOATING_RUN `argv[1]`, into `target`."""
    if len(argv) != 2:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    pages = {FIXED_SHOT: (Path(argv[0]) / HTML, FIXED_T),
             FLOATING_SHOT: (Path(argv[1]) / HTML, FLOATING_T)}
    for page, _ in pages.values():
        if not page.is_file():
            print(f'error: {page} not found (make demo, biped_floating sway)', file=sys.stderr)
            return 1
    target.mkdir(parents=True, exist_ok=True)
    try:
        for name, (page, t) in pages.items():
            screenshot(f'{page.resolve().as_uri()}#t={t:g}', target / name)
        for name, (args, from_t) in LIVE_RUNS.items():
            live_screenshot(target / name, args, from_t)
    except ViewError as err:
        print(f'error: {err}', file=sys.stderr)
        return 1
    for name in (*pages, *LIVE_RUNS):
        print(f'wrote {target / name} ({(target / name).stat().st_size / 1e3:.0f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
