"""
`biped_launch --view`: a live 3-D view of the running pipeline, in a real headless Chromium.

The real pipeline runs (lockstep) with ``--view PORT``; while it runs, ``/state`` gives the
newest state, whose sim time advances, and a screenshot of the page shows both legs over the
checker floor, drawn from states it fetched during the run (the DOM says how many and the
sim time of the last). The launcher and the view end cleanly (exit 0) with the run. Then the
lockstep's rate is measured with and without the view, alternating runs: the view reads best
effort, takes a state only when a page asks, and must not slow the loop. The best run of each
is compared (the one the machine's other load disturbed least: on a shared machine single runs
spread far more than TOLERANCE), within TOLERANCE.
"""

import json
import re
import socket
import statistics
import subprocess
import sys
import time
import urllib.request

import numpy as np
import pytest
from PIL import Image

from biped_control.report.motion_html import LEG_RGB, _FLOOR_RGB
from helpers.browser import browse
from helpers.ros_harness import NodeProcess

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

WINDOW = (1000, 700)        # px
RUN_S = 60.0                # s of sim time: long enough to look at while it runs
RATE_RUN_S = 6.0            # s of sim time per run of the rate measurement
RATE_PAIRS = 4              # runs with and without the view, alternating
TOLERANCE = 0.05            # of the rate
RTF = re.compile(r'run summary: real-time factor ([0-9.]+)')


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _state(port: int) -> dict:
    with urllib.request.urlopen(f'http://127.0.0.1:{port}/state', timeout=5) as reply:
        return json.loads(reply.read())


def _wait_for_state(port: int, launch: NodeProcess, timeout: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert launch.proc.poll() is None, f'biped_launch ended:\n{launch.log()[-3000:]}'
        try:
            state = _state(port)
            if state.get('poses'):
                return state
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError(f'no state on port {port} within {timeout} s:\n{launch.log()[-3000:]}')


def _leg_pixels(image: np.ndarray, leg: str, tol: float = 0.12) -> int:
    rgb = image.astype(float)
    norm = np.linalg.norm(rgb, axis=-1, keepdims=True)
    target = np.asarray(LEG_RGB[leg]) / np.linalg.norm(LEG_RGB[leg])
    lit = norm[..., 0] > 60.0
    return int(np.sum(lit & (np.linalg.norm(rgb / np.maximum(norm, 1e-9) - target,
                                            axis=-1) < tol)))


def test_the_live_view_follows_the_running_pipeline(tmp_path):
    port = _free_port()
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(RUN_S), '--view', str(port), '--quiet'],
                         tmp_path / 'launch.log')
    try:
        first = _wait_for_state(port, launch)
        shot = tmp_path / 'live.png'
        browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile', 1500, WINDOW,
               screenshot=shot)
        dom = browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile2', 1500, WINDOW)
        later = _state(port)
        running = launch.proc.poll() is None
    finally:
        code = launch.stop()
    assert running, 'the run ended before the view was looked at: make RUN_S longer'
    assert later['t'] > first['t'], (first['t'], later['t'])
    assert len(later['poses']) == 7 * 10
    drawn = int(re.search(r'<body[^>]*data-drawn="(\d+)"', dom).group(1))
    stamp = float(re.search(r'<body[^>]*data-stamp="([0-9.]+)"', dom).group(1))
    assert drawn >= 10 and first['t'] < stamp, (drawn, stamp)
    with Image.open(shot) as image:
        pixels = np.asarray(image.convert('RGB'))
    view = pixels[60:-40]
    for leg in LEG_RGB:
        assert _leg_pixels(view, leg) > 300, f'the {leg} leg is not drawn'
    for rgb in _FLOOR_RGB:
        assert (np.linalg.norm(view.astype(float) - 255 * np.asarray(rgb), axis=-1)
                < 10.0).mean() > 0.02
    # Stopped by Ctrl-C (SIGINT) mid-run: the launcher and every child end cleanly.
    assert code == 0, launch.log()[-3000:]


def _rate(view: bool) -> float:
    """Return the real-time factor of a lockstep run of RATE_RUN_S (the plant's summary)."""
    args = ['--duration', str(RATE_RUN_S), '--quiet']
    if view:
        args += ['--view', str(_free_port())]
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.launch', *args],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return float(RTF.findall(done.stdout + done.stderr)[-1])


def test_the_view_does_not_slow_the_lockstep():
    rates: dict[bool, list[float]] = {False: [], True: []}
    for k in range(RATE_PAIRS):
        for view in (k % 2 == 0, k % 2 == 1):          # alternate which goes first
            rates[view].append(_rate(view))
    ratio = max(rates[True]) / max(rates[False])
    print(f'real-time factor without the view {rates[False]}, with it {rates[True]}: '
          f'best {max(rates[False]):.2f} and {max(rates[True]):.2f}, ratio {ratio:.3f}; '
          f'medians {statistics.median(rates[False]):.2f} and '
          f'{statistics.median(rates[True]):.2f}')
    assert ratio > 1.0 - TOLERANCE, rates
