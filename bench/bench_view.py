"""
Benchmark 11: the lockstep pipeline with and without the live view, a page polling it.

    python bench/bench_view.py [--quick] [--repeats N] [--duration S] [--idle-page]

`biped_launch --duration S --quiet` (lockstep, unrecorded, the paper's sweep and its hold)
runs alternately without ``--view``, with ``--view PORT`` and a page polling it, and with
the view but no page (A B C, C B A, ...). The page is a client thread in this process that
does what the live page does: it asks ``/state`` of the view, and asks again 1/30 s after
each reply (the page's 30 states a second), from the view's first answer until the launcher
ends. Figures: the loop's steps/s (the plant's ``end_time reached`` line: its steps over its
wall time from the first to the last step), medians over the repeats with their range, the
median of the per-repeat ratios with / without (goal >= 0.95: the view never slows the
loop) and no page / without (what the view's DDS reader alone costs), and what the page got:
replies a second and how many of them held a newer state than the reply before (the rest
were frames dropped).

The page stands for a browser, whose own CPU on a two-core machine is taken from the loop
whatever the view does; ``--idle-page`` runs it at SCHED_IDLE, as `biped_view` runs, so that
what is left of a loss is the view's. The machine's load changes the rates far more than the
view does: the header's load average says what it was; the ratio of alternating runs is
what compares.
"""

from __future__ import annotations

import argparse
import http.client
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import common
from bench_pipeline import _END, _proc_cpu, isolate_dds

GOAL_RATIO = 0.95           # with / without the view
DURATION = 10.0             # s of sim time per run
QUICK_DURATION = 1.0        # s of sim time per run
REPEATS = 5
PAGE_FPS = 30.0             # states a second the page asks for (biped_view's default)
_STOP_GRACE = 10.0          # s, SIGINT -> SIGKILL of the launcher
_CPU_PERIOD = 0.1           # s between samples of the view's CPU time
VIEW_MODULE = 'biped_control.cli.view'


@dataclass
class ViewRun:
    """Figures of one run of the pipeline: the loop, and what a polling page got."""

    steps: int
    loop_wall: float        # s, the plant's wall time from its first to its last step
    replies: int = 0        # /state replies with a state
    fresh: int = 0          # of them, holding a newer sim time than the reply before
    polled_wall: float = 0.0  # s from the first to the last reply
    view_cpu: float | None = None  # the view process's CPU s per wall s during the loop

    @property
    def rate(self) -> float:
        """Steps per second of the loop."""
        return self.steps / self.loop_wall


class Page:
    """A client thread asking the view's ``/state`` as the live page does, PAGE_FPS a second."""

    def __init__(self, port: int, idle: bool = False) -> None:
        """
        Start asking ``http://127.0.0.1:port/state`` (refused until the view serves).

        `idle`: the asking thread runs at SCHED_IDLE, as the view does (a page that takes
        no CPU from the loop: what is left of a loss is the view's).
        """
        self._port = port
        self._idle = idle
        self._stop = threading.Event()
        self.replies = self.fresh = 0
        self._first = self._last = 0.0
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        if self._idle:
            os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))    # this thread only
        newest = -1.0
        # One kept-alive connection, as a browser's fetch keeps it (a new one after an error).
        connection = http.client.HTTPConnection('127.0.0.1', self._port, timeout=2.0)
        while not self._stop.wait(1.0 / PAGE_FPS):
            try:
                connection.request('GET', '/state')
                state = json.loads(connection.getresponse().read())
            except (OSError, http.client.HTTPException, ValueError):
                connection.close()
                continue
            if 't' not in state:
                continue
            now = time.monotonic()
            self._first = self._first or now
            self._last = now
            self.replies += 1
            self.fresh += state['t'] > newest
            newest = max(newest, state['t'])
        connection.close()

    def close(self) -> tuple[int, int, float]:
        """Stop asking; return (replies, fresh replies, s from the first to the last)."""
        self._stop.set()
        self._thread.join(5.0)
        return self.replies, self.fresh, self._last - self._first


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _child(parent: int, module: str) -> int | None:
    """Return the pid of the child of `parent` running ``python -m module``, or None."""
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            ppid = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            if ppid == parent and module in (stat.parent / 'cmdline').read_text():
                return int(stat.parent.name)
        except (OSError, ValueError, IndexError):
            continue
    return None


class ViewCpu:
    """The CPU time of the launcher's `biped_view` process, sampled from a thread."""

    def __init__(self, launcher: int) -> None:
        """Sample the view child of process `launcher` every _CPU_PERIOD s until closed."""
        self._launcher = launcher
        self._pid: int | None = None
        self.samples: list[tuple[float, float]] = []     # (monotonic s, CPU s)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(_CPU_PERIOD):
            self._pid = self._pid or _child(self._launcher, VIEW_MODULE)
            if self._pid is not None:
                try:
                    self.samples.append((time.monotonic(), _proc_cpu(self._pid)))
                except OSError:
                    pass

    def share(self, start: float, end: float) -> float | None:
        """Return the view's CPU s per wall s from `start` to `end` (monotonic), or None."""
        self._stop.set()
        self._thread.join(5.0)
        inside = [sample for sample in self.samples if start <= sample[0] <= end]
        if len(inside) < 2 or inside[-1][0] - inside[0][0] < 0.5 * (end - start):
            return None
        return (inside[-1][1] - inside[0][1]) / (inside[-1][0] - inside[0][0])


def run_launch(duration: float, view: bool, page: bool, idle_page: bool = False) -> ViewRun:
    """
    Run ``biped_launch --duration`` (with ``--view``, a `page` polling it); its figures.

    `idle_page`: the page's thread at SCHED_IDLE (:class:`Page`).
    """
    args = [sys.executable, '-m', 'biped_control.cli.launch', '--duration', repr(duration),
            '--quiet']
    port = _free_port()
    if view:
        args += ['--view', str(port)]
    proc = subprocess.Popen(args, cwd=common.REPO, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    ended: list[float] = []            # when the plant's end_time line came

    def read() -> None:
        for line in proc.stdout:
            lines.append(line)
            if not ended and _END.search(line):
                ended.append(time.monotonic())
    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    client = cpu = None
    try:
        if view:
            cpu = ViewCpu(proc.pid)
            client = Page(port, idle_page) if page else None
        proc.wait(timeout=120.0 + 4.0 * duration)
        reader.join(5.0)
    finally:
        polled = client.close() if client is not None else (0, 0, 0.0)
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(_STOP_GRACE)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
    out = ''.join(lines)
    match = _END.search(out)
    if proc.returncode != 0 or match is None or not ended:
        raise RuntimeError(f'biped_launch {" ".join(args[3:])} failed (exit code '
                           f'{proc.returncode}):\n{out[-2000:]}')
    loop_wall = float(match.group(3))
    return ViewRun(steps=int(match.group(4)), loop_wall=loop_wall, replies=polled[0],
                   fresh=polled[1], polled_wall=polled[2],
                   view_cpu=cpu.share(ended[0] - loop_wall, ended[0]) if cpu else None)


def benchmark_11(args: argparse.Namespace) -> None:
    """Lockstep steps/s without and with the live view and a page polling it."""
    duration = args.duration or (QUICK_DURATION if args.quick else DURATION)
    repeats = args.repeats or (1 if args.quick else REPEATS)
    print(f'\n## 11. Lockstep pipeline without and with the live view ({duration:g} s of sim '
          f'time, biped_launch; a page asking /state {PAGE_FPS:g} times a second'
          f"{', from a SCHED_IDLE thread' if args.idle_page else ''}); "
          f'{repeats} interleaved repeats')
    runs: dict[str, list[ViewRun]] = {'without': [], 'with': [], 'no_page': []}

    def case(name: str) -> float:
        run = run_launch(duration, view=name != 'without', page=name == 'with',
                         idle_page=args.idle_page)
        runs[name].append(run)
        return run.rate

    rates = common.interleave({name: (lambda name=name: case(name)) for name in runs},
                              repeats, warmup=0)
    common.print_table(['case', 'median [steps/s]', 'range'], [
        ['lockstep, no view', f'{common.median(rates["without"]):.0f}',
         common.spread(rates['without'], '.0f')],
        ['lockstep, --view and a page polling it', f'{common.median(rates["with"]):.0f}',
         common.spread(rates['with'], '.0f')],
        ['lockstep, --view, no page', f'{common.median(rates["no_page"]):.0f}',
         common.spread(rates['no_page'], '.0f')]])
    for run in runs['with']:
        per_s = run.replies / run.polled_wall if run.polled_wall else 0.0
        print(f'page: {run.replies} states in {run.polled_wall:.1f} s ({per_s:.1f} a second), '
              f'{run.fresh} of them newer than the one before; the loop {run.steps} steps in '
              f'{run.loop_wall:.2f} s')
    for name, label in (('with', 'watched'), ('no_page', 'unwatched')):
        shares = [run.view_cpu for run in runs[name] if run.view_cpu is not None]
        if shares:
            print(f'biped_view CPU during the loop, {label}: median '
                  f'{100 * common.median(shares):.1f} % of a core '
                  f"({common.spread([100 * x for x in shares], '.1f')} %)")
    ratios = common.paired_ratios(rates['with'], rates['without'])
    common.ratio_line('with / without the live view (steps/s)', common.median(ratios),
                      goal=GOAL_RATIO, detail=f"per repeat {common.spread(ratios, '.3f')}")
    ratios = common.paired_ratios(rates['no_page'], rates['without'])
    common.ratio_line('the view without a page / without the view (steps/s)',
                      common.median(ratios), detail=f"per repeat {common.spread(ratios, '.3f')}")


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 11 and print its figures."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--duration', type=float, default=None, metavar='S',
                            help=f's of sim time per run (default {DURATION:g}; --quick '
                                 f'{QUICK_DURATION:g})')
        parser.add_argument('--idle-page', action='store_true',
                            help='the page asks from a SCHED_IDLE thread, as the view serves: '
                                 'what the view alone costs the loop when watched')
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), add, argv)
    if args.duration is not None and not args.duration > 0:
        print('bench_view.py: --duration must be > 0', file=sys.stderr)
        return 2
    isolate_dds()
    common.print_header('Benchmark 11: the lockstep pipeline with and without the live view',
                        args)
    print(f"dds: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    benchmark_11(args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
