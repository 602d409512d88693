"""
Lockstep under load: short runs of the pipeline beside busy loops, counting false peer losses.

    python bench/stress_lockstep.py [--quick] [--runs N] [--busy K] [--duration S]

Issue 19, item 9: on a loaded machine (load 5-7 on 2 cores) lockstep declared its peer lost
while it ran ("plant ... lost", "no controller matched"). This starts K busy loops (a
``python -c 'while True: pass'`` each, always killed at the end, also on failure or Ctrl-C),
then N runs of ``biped_launch --duration S`` one after the other, each with a DDS domain of
its own, and reads every node's log of each run (:data:`LOSS`): a clean lockstep run has
none of these lines, since planner, controller and plant live from its first step to its
last. Also counted per run: whether it finished (exit 0 and the plant's "end_time reached"),
its wall time, its real-time factor and the holds of a late controller (sim time frozen,
degraded but no loss) that the plant's summary counts. Lines of
the controller after the plant's last step (the plant ended, which is no loss) are not
counted.

``--quick`` (``make bench``): 2 runs of 1 s beside one busy loop. The figure that matters is
the full one, ``--runs 20 --busy 2``: no false loss, every run finished.
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import common

#: Lines that say a peer was lost or never matched; none belongs in a clean lockstep run.
LOSS = {
    'lost': re.compile(r'\b(controller|plant) \S+ lost: '),
    'no controller matched': re.compile(r'no controller matched|controller not matched'),
    'no controller: holding': re.compile(r'no controller: holding'),
    'lockstep again': re.compile(r'lockstep again'),
    're-engaging': re.compile(r're-engaging at t'),
    'ignored / nowhere': re.compile(r'does not take this node|commands go nowhere'),
    'standby / busy': re.compile(r'standby: plant|answers another plant'),
}
#: The holds of a silent controller the plant's summary counts: degraded, not lost.
_HOLDS = re.compile(r'run outages: holds (\d+)')
#: The plant's last step, after which its peers' silence is no loss.
_END = re.compile(r'\[mujoco_plant\]: end_time reached at t = [\d.]+ s: real-time factor '
                  r'([\d.]+)')
_OUTAGES = re.compile(r'run outages: (.*)$', re.MULTILINE)
_KILL_GRACE = 10.0          # s, SIGINT -> SIGKILL of a launch that overran
#: Consecutive runs use this many DDS domains in turn (a run's endpoints leave with it).
_DOMAINS = 5


@dataclass
class Run:
    """What one short lockstep run said and did."""

    exit_code: int | None       # None: it overran its timeout and was stopped
    wall: float                 # s, from start to exit
    finished: bool              # exit 0 and the plant reached end_time
    rtf: float | None
    losses: dict[str, int] = field(default_factory=dict)
    holds: int = 0
    outages: str = ''
    lines: list[str] = field(default_factory=list)     # the loss lines, for the report


def classify(log: str) -> tuple[dict[str, int], int, list[str]]:
    """
    Return (loss kind: count, holds, the loss lines) of a launch's merged output.

    The holds are those the plant's summary counts (its hold lines are throttled).

    Only the lines before the plant's "end_time reached" count: once the plant stops, the
    controller's "no joint_states" and its plant's departure are the run's end.
    """
    end = _END.search(log)
    body = log if end is None else log[:end.start()]
    losses = {kind: 0 for kind in LOSS}
    lines = []
    for line in body.splitlines():
        for kind, pattern in LOSS.items():
            if pattern.search(line):
                losses[kind] += 1
                lines.append(line.strip())
                break
    holds = _HOLDS.search(log)
    return losses, 0 if holds is None else int(holds.group(1)), lines


def start_busy_loops(count: int) -> list[subprocess.Popen]:
    """Start `count` busy loops (one core each while they run)."""
    return [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                             stdin=subprocess.DEVNULL) for _ in range(count)]


def stop_busy_loops(loops: list[subprocess.Popen]) -> None:
    """Kill the busy loops this script started (by their own process ids)."""
    for loop in loops:
        if loop.poll() is None:
            loop.kill()
        loop.wait()


def run_once(duration: float, domain: int, timeout: float, log_path: Path | None) -> Run:
    """Run ``biped_launch --duration`` in DDS domain `domain`; return what it did (log it)."""
    env = dict(os.environ, ROS_DOMAIN_ID=str(domain))
    started = time.monotonic()
    proc = subprocess.Popen([sys.executable, '-m', 'biped_control.cli.launch', '--duration',
                             f'{duration:g}'], cwd=common.REPO, env=env, text=True,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    try:
        log, _ = proc.communicate(timeout=timeout)
        exit_code: int | None = proc.returncode
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        try:
            log, _ = proc.communicate(timeout=_KILL_GRACE)
        except subprocess.TimeoutExpired:
            proc.kill()
            log, _ = proc.communicate()
        exit_code = None
    wall = time.monotonic() - started
    if log_path is not None:
        log_path.write_text(log)
    end = _END.search(log)
    losses, holds, lines = classify(log)
    outages = _OUTAGES.search(log)
    return Run(exit_code, wall, exit_code == 0 and end is not None,
               None if end is None else float(end.group(1)), losses, holds,
               '' if outages is None else outages.group(1).strip(), lines)


def _row(index: int, run: Run) -> list[object]:
    losses = sum(run.losses.values())
    return [index, 'yes' if run.finished else f'no (exit {run.exit_code})', f'{run.wall:.1f}',
            '-' if run.rtf is None else f'{run.rtf:.2f}', losses,
            ', '.join(f'{kind} {n}' for kind, n in run.losses.items() if n) or '-', run.holds]


def main(argv: list[str] | None = None) -> int:
    """Run the loaded lockstep runs and print a row per run and the totals."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--runs', type=int, default=None,
                            help='lockstep runs (default 20; --quick 2)')
        parser.add_argument('--busy', type=int, default=None,
                            help='busy loops beside them (default 2; --quick 1)')
        parser.add_argument('--duration', type=float, default=None,
                            help='sim time of a run [s] (default 3; --quick 1)')
        parser.add_argument('--timeout', type=float, default=180.0,
                            help='wall time allowed per run [s] before it is stopped')
        parser.add_argument('--logs', type=Path, default=None, metavar='DIR',
                            help='also write each run\'s output to DIR/run-N.log')
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), add, argv)
    runs = args.runs if args.runs is not None else (2 if args.quick else 20)
    busy = args.busy if args.busy is not None else (1 if args.quick else 2)
    duration = args.duration if args.duration is not None else (1.0 if args.quick else 3.0)
    if runs < 1 or busy < 0 or not duration > 0.0:
        raise SystemExit('--runs must be >= 1, --busy >= 0 and --duration > 0')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    base = int(os.environ.get('ROS_DOMAIN_ID', os.getpid() % 90 + 1))
    common.print_header('Lockstep under load: false peer losses', args)
    print(f'{runs} runs of {duration:g} s sim beside {busy} busy loops; DDS domains '
          f'{base}.. (one per run, cycling through {_DOMAINS}), ROS_AUTOMATIC_DISCOVERY_RANGE='
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    if args.logs is not None:
        args.logs.mkdir(parents=True, exist_ok=True)
    loops = start_busy_loops(busy)
    done: list[Run] = []
    try:
        for index in range(runs):
            log_path = None if args.logs is None else args.logs / f'run-{index + 1}.log'
            done.append(run_once(duration, base + index % _DOMAINS, args.timeout, log_path))
            print(f'run {index + 1}/{runs}: finished {done[-1].finished}, '
                  f'{sum(done[-1].losses.values())} loss lines', flush=True)
    finally:
        stop_busy_loops(loops)
    common.print_table(['run', 'finished', 'wall s', 'RTF', 'loss lines', 'kinds', 'holds'],
                       [_row(index + 1, run) for index, run in enumerate(done)])
    for index, run in enumerate(done):
        for line in run.lines[:5]:
            print(f'run {index + 1}: {line}')
        if re.search(r'[1-9]', run.outages):
            print(f'run {index + 1} outages: {run.outages}')
    false = sum(sum(run.losses.values()) for run in done)
    unfinished = sum(not run.finished for run in done)
    print(f'runs with a false peer loss: {sum(bool(sum(r.losses.values())) for r in done)} of '
          f'{len(done)} ({false} lines); runs not finished: {unfinished}; holds: '
          f'{sum(run.holds for run in done)}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
