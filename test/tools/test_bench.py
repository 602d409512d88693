"""
The benchmark scripts run: each ``--quick`` mode exits 0 and prints its header and figures.

Benchmarks are scripts, not timed tests: nothing here checks a timing or a goal, only that
every script runs and prints what RESULTS.md quotes (machine, date, command, its table and
its ratio lines). The scripts run side by side, so the module takes about as long as the
slowest of them (bench_wholebody.py, which also runs two pipelines over DDS: its quick mode
takes about half a minute).
"""

import re
import subprocess
import sys

import pytest

from helpers import REPO

BENCH = REPO / 'bench'
TIMEOUT = 120  # s per script; a --quick run takes a few seconds

#: Each script and the labels of the ratio lines it must print.
SCRIPTS = {
    'bench_closed_loop.py': ['closed loop / bare loop (steps/s)'],
    'bench_controller.py': ['callback / one rnea', 'callback + bytes / one rnea'],
    'bench_kinematics.py': ['toe_positions / Pinocchio FK per configuration',
                            'IK position (3-vector) median / one FK + Jacobian',
                            'Lagrange-Euler / Pinocchio, M qdd + h + G'],
    'bench_wholebody.py': ['whole-body step / fixed-base step',
                           'floating / fixed-base lockstep rate (steps/s)'],
    'bench_gc.py': ['full pass before / after the freeze'],
}
#: Lines reporting a goal: the figure and whether the goal is met (not checked).
GOALS = {
    'bench_closed_loop.py': [r'ratio closed loop / bare loop \(steps/s\): .*; goal >= 0\.5: '],
    'bench_controller.py': [r'goal callback \+ bytes, four torque terms published: \S+ us '
                            r'\(goal <= 25 us\): '],
    'bench_kinematics.py': [],
    'bench_wholebody.py': [r'goal controller answer p99 within one 1 ms step: \S+ us '
                           r'\(goal <= 1000 us\): '],
    'bench_gc.py': [r'goal full collection pause after the freeze: \S+ ms \(goal <= 1 ms\): '],
}
_NUMBER = r'[-+]?\d+(\.\d+)?([eE][-+]?\d+)?'


@pytest.fixture(scope='module')
def runs():
    """Start every script with --quick at once; return {script: CompletedProcess}."""
    procs = {name: subprocess.Popen(
        [sys.executable, str(BENCH / name), '--quick'], cwd=REPO, stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for name in SCRIPTS}
    done = {}
    try:
        for name, proc in procs.items():
            stdout, stderr = proc.communicate(timeout=TIMEOUT)
            done[name] = subprocess.CompletedProcess(proc.args, proc.returncode, stdout, stderr)
    finally:
        for proc in procs.values():
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
    return done


@pytest.mark.parametrize('script', sorted(SCRIPTS))
def test_quick_mode_runs_and_prints_its_figures(runs, script):
    result = runs[script]
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    out = result.stdout
    for field in ('machine', 'date', 'command', 'versions', 'mode'):
        assert re.search(rf'^{field}: \S', out, re.MULTILINE), (field, out[:2000])
    assert re.search(r'^mode: quick', out, re.MULTILINE)
    assert re.search(rf'^command: .*{re.escape(script)} --quick$', out, re.MULTILINE)
    assert re.search(r'^\| .+ \|$', out, re.MULTILINE), 'no result table'
    for label in SCRIPTS[script]:
        assert re.search(rf'^ratio {re.escape(label)}: {_NUMBER}', out, re.MULTILINE), \
            (label, out)
    for pattern in GOALS[script]:
        assert re.search(rf'^{pattern}(met|MISSED)$', out, re.MULTILINE), (pattern, out)
    assert 'nan' not in out.lower().replace('nanosec', ''), out
