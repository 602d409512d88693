"""
The pipeline benchmarks run: each script's ``--quick`` mode exits 0 and prints its figures.

Benchmarks are scripts, not timed tests: nothing here asserts a speed. Each script starts the
pipeline's nodes as processes of its own and ends them; it inherits the test run's
`ROS_DOMAIN_ID` and `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (conftest.py).
"""

import re
import subprocess
import sys

import pytest

from helpers import REPO

BENCH = REPO / 'bench'


def _run(script: str, *args: str, timeout: float = 120.0) -> str:
    proc = subprocess.run([sys.executable, str(BENCH / script), *args], cwd=REPO,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert proc.stdout.startswith('# '), proc.stdout[:500]
    for header in ('machine: ', 'date: ', 'command: '):
        assert f'\n{header}' in proc.stdout
    return proc.stdout


@pytest.mark.slow
def test_pingpong_prints_its_round_trips():
    proc = subprocess.run([sys.executable, str(BENCH / 'pingpong.py'), '--round-trips', '200',
                           '--warmup', '20'], cwd=REPO, capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert re.search(r'ping-pong \(executor\): \d+ round trips/s, rtt median \d+ us',
                     proc.stdout), proc.stdout


@pytest.mark.slow
def test_bench_pipeline_quick_prints_benchmarks_2_and_7():
    out = _run('bench_pipeline.py', '--quick')
    assert '## 2. Lockstep pipeline' in out and '## 7. Growth' in out
    assert re.search(r'\| pipeline +\| +\d+ \|', out), out
    assert re.search(r'\| pipeline \+ bag_recorder +\| +\d+ \|', out), out
    assert re.search(r'goal lockstep rate: [\d.e+]+ steps/s \(goal >= 3000 steps/s\): '
                     r'(met|MISSED)', out), out
    assert re.search(r'ratio pipeline / ping-pong \(executor\): \d+\.\d+', out), out
    assert re.search(r'recorded: nothing dropped: (met|MISSED)', out), out
    assert re.search(r'loop wall = [\d.-]+ s \+ [\d.-]+ s per sim s', out), out
    assert 'CPU per step [us]' in out


@pytest.mark.serial
@pytest.mark.slow
def test_bench_realtime_quick_prints_benchmark_3():
    out = _run('bench_realtime.py', '--quick')
    assert re.search(r'goal real-time factor \(without recorder\): [\d.e+]+ .*(met|MISSED)',
                     out), out
    assert re.search(r'goal fresh commands \(without recorder\): [\d.e+]+ %', out), out
    assert re.search(r'latency state -> command \(without recorder\): p50 \d+ us', out), out
    assert re.search(r'goal latency p99 \(without recorder\): [\d.e+]+ us', out), out
    # The plant's own count of its realtime steps (the run summary's line) tells the share
    # of fresh commands the probe measures from outside.
    probe = re.search(r'goal fresh commands \(without recorder\): ([\d.]+) %', out)
    own = re.search(r"the plant's own count: ([\d.]+) % of (\d+) steps with a fresh command "
                    r'\(the answer to the state just before\), (\d+) with an older answer, '
                    r'(\d+) held without a command', out)
    assert probe and own, out
    assert abs(float(own.group(1)) - float(probe.group(1))) <= 3.0, out
    fresh = round(float(own.group(1)) / 100 * int(own.group(2)))
    assert abs(fresh + int(own.group(3)) + int(own.group(4)) - int(own.group(2))) <= 1, out
    # --quick also runs the floating base once: its answers by age, and the goal lines.
    assert '### realtime, floating base (sway), 1 s of sim time, 1 runs' in out, out
    row = re.search(r'^\| 1 +\| +([\d.]+) \| +(\d+) \|((?: +[\d.]+ \|){8})', out, re.MULTILINE)
    assert row, out
    ages = [float(value) for value in row.group(3).split('|')[:-1]]
    # Age 0, 1, 2, 3+ and held add up to every step (each printed to 0.1 % / 0.01 %).
    assert abs(sum(ages[:5]) - 100.0) <= 0.3, ages
    assert ages[6] == pytest.approx(ages[0] + ages[1] + ages[2], abs=0.15), ages
    assert re.search(r'goal floating real-time factor \(worst run\): [\d.e+]+ .*(met|MISSED)',
                     out), out
    assert re.search(r'goal floating steps with an answer at most two steps old \(500 Hz, '
                     r'worst run\): [\d.e+]+ %', out), out


@pytest.mark.slow
def test_bench_memory_quick_prints_benchmark_6():
    out = _run('bench_memory.py', '--quick')
    assert '## 6a. Peak RSS' in out and '## 6b. bag_recorder RSS' in out
    for process in ('trajectory_planner', 'computed_torque_controller', 'mujoco_plant',
                    'bag_recorder'):
        assert re.search(rf'\| {process} +\| +\d+\.\d \|', out), out
    assert re.search(r'goal recorder RSS growth: [\d.e+-]+ MB \(goal <= 20 MB\): (met|MISSED)',
                     out), out
