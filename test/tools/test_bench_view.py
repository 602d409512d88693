"""
bench/bench_view.py runs: its ``--quick`` mode exits 0 and prints its rates, the page, ratios.

A benchmark, not a timed test: nothing here asserts a speed (RESULTS.md quotes the full
mode). The script starts `biped_launch` with and without ``--view`` and ends it; it inherits
the test run's `ROS_DOMAIN_ID` and `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (conftest.py).
"""

import re
import subprocess
import sys

import pytest

from helpers import REPO


@pytest.mark.slow
def test_bench_view_quick_prints_both_rates_and_their_ratio():
    proc = subprocess.run([sys.executable, str(REPO / 'bench' / 'bench_view.py'), '--quick'],
                          cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=180)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = proc.stdout
    for header in ('machine: ', 'date: ', 'command: ', 'mode: quick'):
        assert f'\n{header}' in out, out[:1000]
    assert re.search(r'^\| lockstep, no view +\| +\d+ \|', out, re.MULTILINE), out
    assert re.search(r'^\| lockstep, --view and a page polling it +\| +\d+ \|', out,
                     re.MULTILINE), out
    assert re.search(r'^\| lockstep, --view, no page +\| +\d+ \|', out, re.MULTILINE), out
    # The page got states while the run went on, newer ones among them.
    page = re.search(r'^page: (\d+) states in [\d.]+ s \([\d.]+ a second\), (\d+) of them', out,
                     re.MULTILINE)
    assert page and int(page.group(1)) >= 1 and int(page.group(2)) >= 1, out
    assert re.search(r'^ratio with / without the live view \(steps/s\): \d+\.\d+ .*goal >= '
                     r'0\.95: (met|MISSED)$', out, re.MULTILINE), out
    assert re.search(r'^ratio the view without a page / without the view \(steps/s\): \d+\.\d+',
                     out, re.MULTILINE), out
