"""
Shared helpers of the benchmark scripts: header, timing with repeats, tables and ratios.

Conventions of every ``bench/bench_*.py`` (``make bench`` runs them with ``--quick``):

- ``--quick`` is a short mode (a few seconds) that only shows the script runs and prints its
  figures; without it the script does the full measurement. ``--repeats`` overrides the number
  of repeats.
- The script first prints :func:`print_header`: the machine (CPU model, cores, load), the
  date, the exact command and the library versions.
- The machines are shared and noisy, so a figure is never compared with a number measured
  elsewhere: each script measures its candidate and the limit it is held against in the same
  run, interleaved in alternating repeats (:func:`interleave`), and reports medians and the
  median of the per-repeat ratios (:func:`ratio_line`).
- Times are the process's CPU time by default (``--clock cpu``, :func:`time.process_time`):
  on a shared machine wall time also counts the time other processes hold the cores, which
  this process spends waiting. ``--clock wall`` (:func:`time.perf_counter`) measures elapsed
  time; on an idle machine the two agree.
- Results are printed, never written to a file (``bench/RESULTS.md`` is edited by hand).
"""

from __future__ import annotations

import argparse
import datetime
import importlib.metadata
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path
from typing import Callable, Iterable, Mapping, Sequence

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:      # run as `python bench/bench_x.py` from anywhere
    sys.path.insert(0, str(REPO))

#: Distributions whose versions the header lists (those installed).
VERSIONED = ('numpy', 'mujoco', 'pin', 'rclpy')

#: The clocks of ``--clock``: the process's CPU time, or elapsed (wall) time [s].
CLOCKS = {'cpu': time.process_time, 'wall': time.perf_counter}
_CLOCK_NAMES = {'cpu': 'CPU time of this process (time.process_time)',
                'wall': 'wall time (time.perf_counter)'}
#: The clock the timing helpers read (set by :func:`parse_args`).
clock: Callable[[], float] = time.process_time
clock_name = 'cpu'


def parse_args(description: str,
               add_arguments: Callable[[argparse.ArgumentParser], None] | None = None,
               argv: Sequence[str] | None = None) -> argparse.Namespace:
    """Parse the common options (``--quick``, ``--repeats``) and the script's own ones."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument('--quick', action='store_true',
                        help='short mode: shows that the script runs and prints its figures')
    parser.add_argument('--repeats', type=int, default=None,
                        help='number of interleaved repeats (default: the script\'s own)')
    parser.add_argument('--clock', choices=sorted(CLOCKS), default='cpu',
                        help='cpu: CPU time of this process (default, robust on a shared '
                             'machine); wall: elapsed time')
    if add_arguments is not None:
        add_arguments(parser)
    args = parser.parse_args(argv)
    if args.repeats is not None and args.repeats < 1:
        parser.error('--repeats must be >= 1')
    set_clock(args.clock)
    return args


def set_clock(name: str) -> None:
    """Make the timing helpers read clock `name` ('cpu' or 'wall')."""
    global clock, clock_name
    clock, clock_name = CLOCKS[name], name


def cpu_model() -> str:
    """Return the CPU model name (from /proc/cpuinfo on Linux), or the platform's guess."""
    try:
        with open('/proc/cpuinfo', encoding='utf-8') as cpuinfo:
            for line in cpuinfo:
                if line.startswith('model name'):
                    return line.split(':', 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def machine_line() -> str:
    """One line: CPU model, logical cores (usable by this process) and the load average."""
    cores = os.cpu_count() or 0
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        usable = cores
    line = f'{cpu_model()}, {cores} logical cores ({usable} usable)'
    try:
        load = os.getloadavg()
        line += f', load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}'
    except OSError:
        pass
    return line


def command_line() -> str:
    """Return the exact command this process was started with."""
    argv = getattr(sys, 'orig_argv', None) or [sys.executable, *sys.argv]
    return shlex.join(argv)


def versions() -> str:
    """Python and library versions, e.g. ``python 3.12.3, numpy 2.1.0, ...``."""
    parts = [f'python {platform.python_version()}']
    for name in VERSIONED:
        try:
            parts.append(f'{name} {importlib.metadata.version(name)}')
        except importlib.metadata.PackageNotFoundError:
            continue
    return ', '.join(parts)


def print_header(title: str, args: argparse.Namespace | None = None) -> None:
    """Print the benchmark's title, machine, date, exact command, versions and mode."""
    now = datetime.datetime.now(datetime.timezone.utc).astimezone()
    print(f'# {title}')
    print(f'machine: {machine_line()}')
    print(f'date: {now.isoformat(timespec="seconds")}')
    print(f'command: {command_line()}')
    print(f'versions: {versions()}')
    if args is not None:
        print(f"mode: {'quick' if args.quick else 'full'}; clock: {_CLOCK_NAMES[clock_name]}")
    sys.stdout.flush()


# -- timing -----------------------------------------------------------------------------------

def time_calls(function: Callable[[], object], number: int) -> float:
    """Call `function` `number` times; return the mean time per call [s] (see `clock`)."""
    read = clock
    start = read()
    for _ in range(number):
        function()
    return (read() - start) / number


def time_once(function: Callable[[], object]) -> float:
    """Return the time [s] of one call of `function` (see `clock`)."""
    read = clock
    start = read()
    function()
    return read() - start


def interleave(cases: Mapping[str, Callable[[], float]], repeats: int,
               warmup: int = 1) -> dict[str, list[float]]:
    """
    Run every case once per repeat, alternating their order; return each case's figures.

    Each case is a callable that performs one measurement and returns its figure (e.g.
    seconds per call from :func:`time_calls`). Repeat r runs the cases in the given order for
    even r and in reverse for odd r (A B, B A, A B, ...), so that a slow drift of the machine
    loads both sides alike. `warmup` rounds run first and are discarded.
    """
    names = list(cases)
    for _ in range(warmup):
        for name in names:
            cases[name]()
    figures: dict[str, list[float]] = {name: [] for name in names}
    for repeat in range(repeats):
        for name in (names if repeat % 2 == 0 else names[::-1]):
            figures[name].append(float(cases[name]()))
    return figures


def median(values: Iterable[float]) -> float:
    """Return the median of `values`."""
    return float(statistics.median(list(values)))


def percentile(values: Sequence[float], q: float) -> float:
    """Return the q-th percentile of `values` (q in 0..100), interpolating between ranks."""
    ordered = sorted(values)
    if not ordered:
        raise ValueError('percentile of no values')
    position = (len(ordered) - 1) * q / 100.0
    low = int(position)
    high = min(low + 1, len(ordered) - 1)
    return ordered[low] + (ordered[high] - ordered[low]) * (position - low)


def paired_ratios(numerators: Sequence[float], denominators: Sequence[float]) -> list[float]:
    """Return the per-repeat ratios numerator_r / denominator_r of two series."""
    if len(numerators) != len(denominators):
        raise ValueError('paired_ratios: the series differ in length')
    return [a / b for a, b in zip(numerators, denominators)]


def spread(values: Sequence[float], fmt: str = '.3g') -> str:
    """Return ``'min .. max'`` of `values` in format `fmt`, for the tables."""
    return f'{min(values):{fmt}} .. {max(values):{fmt}}'


# -- output -----------------------------------------------------------------------------------

def print_table(headers: Sequence[str], rows: Iterable[Sequence[object]]) -> None:
    """Print a Markdown table (right-aligned columns after the first)."""
    text = [[str(cell) for cell in row] for row in rows]
    widths = [max(len(headers[i]), *(len(row[i]) for row in text)) if text else len(headers[i])
              for i in range(len(headers))]

    def line(cells: Sequence[str]) -> str:
        padded = [cell.ljust(widths[0]) if i == 0 else cell.rjust(widths[i])
                  for i, cell in enumerate(cells)]
        return '| ' + ' | '.join(padded) + ' |'

    print(line(headers))
    print('|' + '|'.join(('-' * (w + 1) + ':') if i else ('-' * (w + 2))
                         for i, w in enumerate(widths)) + '|')
    for row in text:
        print(line(row))
    sys.stdout.flush()


def ratio_line(label: str, value: float, *, goal: float | None = None,
               higher_is_better: bool = True, detail: str = '') -> bool | None:
    """
    Print ``ratio <label>: <value> [(detail)] goal >= g: met|MISSED``; return met or None.

    `value` is the candidate's figure divided by the limit's (median of the per-repeat
    ratios). With a `goal` the line says whether it is met: ``value >= goal`` when higher is
    better, ``value <= goal`` otherwise.
    """
    text = f'ratio {label}: {value:.3f}'
    if detail:
        text += f' ({detail})'
    met = None
    if goal is not None:
        met = value >= goal if higher_is_better else value <= goal
        text += f"; goal {'>=' if higher_is_better else '<='} {goal:g}: "
        text += 'met' if met else 'MISSED'
    print(text)
    sys.stdout.flush()
    return met


def goal_line(label: str, value: float, goal: float, unit: str,
              higher_is_better: bool = False) -> bool:
    """Print ``goal <label>: <value> <unit> (goal <= g <unit>): met|MISSED``; return met."""
    met = value >= goal if higher_is_better else value <= goal
    print(f"goal {label}: {value:.3g} {unit} (goal {'>=' if higher_is_better else '<='} "
          f"{goal:g} {unit}): {'met' if met else 'MISSED'}")
    sys.stdout.flush()
    return met
