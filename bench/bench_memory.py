"""
Benchmark 6: memory: each node's peak RSS, and the recorder's RSS over a long recording.

    python bench/bench_memory.py [--quick] [--duration S]

1. A lockstep run of the paper's sweep (5 s of sim time, 0.5 s with ``--quick``), recorded:
   the peak RSS (VmHWM) of every process, planner, controller, plant and `bag_recorder`.
2. A realtime run of 60 s (3 s with ``--quick``) recorded by `bag_recorder`: its RSS sampled
   every 0.5 s. The growth is the largest RSS after the loop started minus the RSS at the
   loop's start; goal < 20 MB (it streams to the file, it does not buffer). Also printed: the
   least-squares slope of the RSS over the run [MB/min] and the bag's size.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import common
from bench_pipeline import RECORDER, SWEEP, isolate_dds, run_pipeline

GOAL_GROWTH = 20.0          # MB
DURATION = 60.0             # s of the realtime recording
QUICK_DURATION = 3.0        # s
_SAMPLE = 0.5               # s (wall) between RSS samples
_MB = 2 ** 20


def _bag_size(path: Path) -> int:
    return sum(f.stat().st_size for f in path.rglob('*') if f.is_file())


def peak_rss(args: argparse.Namespace) -> None:
    """Peak RSS of every process in a recorded lockstep sweep."""
    duration = 0.5 if args.quick else SWEEP
    with tempfile.TemporaryDirectory(prefix='bench_memory_') as tmp:
        run = run_pipeline(duration, record=Path(tmp) / 'bag')
    print(f'\n## 6a. Peak RSS, recorded lockstep run of {duration:g} s of sim time '
          f'({run.steps} steps)')
    common.print_table(['process', 'peak RSS [MB]'],
                       [[name, f'{node.peak_rss / _MB:.1f}'] for name, node in run.nodes.items()])


def recorder_growth(args: argparse.Namespace) -> None:
    """RSS of the recorder over a long realtime recording."""
    duration = args.duration or (QUICK_DURATION if args.quick else DURATION)
    with tempfile.TemporaryDirectory(prefix='bench_memory_') as tmp:
        bag = Path(tmp) / 'bag'
        run = run_pipeline(duration, record=bag, params=('mode:=realtime',),
                           rss_period=_SAMPLE)
        size = _bag_size(bag)
    samples = run.nodes[RECORDER[0]].rss
    t0 = run.loop_start
    during = [(t, rss) for t, rss in samples if t >= t0]
    print(f'\n## 6b. bag_recorder RSS over a {duration:g} s realtime recording '
          f'({run.steps} steps, bag {size / _MB:.1f} MB)')
    if len(during) < 2:
        print('too few RSS samples')
        return
    base = during[0][1]
    growth = (max(rss for _, rss in during) - base) / _MB
    n = len(during)
    mt = sum(t for t, _ in during) / n
    mr = sum(r for _, r in during) / n
    sxx = sum((t - mt) ** 2 for t, _ in during)
    slope = sum((t - mt) * (r - mr) for t, r in during) / sxx if sxx else 0.0
    marks = [during[int(i * (n - 1) / 4)] for i in range(5)]
    common.print_table(['wall since start [s]', 'RSS [MB]'],
                       [[f'{t - t0:.1f}', f'{rss / _MB:.1f}'] for t, rss in marks])
    dropped = run.recorder_dropped(lockstep=False)
    print(f'recorder RSS at the loop start {base / _MB:.1f} MB, peak '
          f'{run.nodes[RECORDER[0]].peak_rss / _MB:.1f} MB; slope {60 * slope / _MB:.2f} '
          f"MB/min; nothing dropped: {'met' if not dropped else 'MISSED; ' + dropped}")
    common.goal_line('recorder RSS growth', growth, GOAL_GROWTH, 'MB')


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 6 and print its figures."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--duration', type=float, default=None,
                            help=f'length of the realtime recording [s] (default '
                                 f'{DURATION:g}, quick {QUICK_DURATION:g})')
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), add, argv)
    isolate_dds()
    common.print_header('Benchmark 6: memory', args)
    print(f"dds: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    peak_rss(args)
    recorder_growth(args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
