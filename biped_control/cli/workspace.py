"""
`biped_workspace`: sample both legs' toe workspaces, print their bounding boxes, plot them.

Usage::

    biped_workspace [--params-file biped.yaml] [--samples 1e6] [--output workspace.png]
                    [--seed 0]

Also runnable as ``python -m biped_control.cli.workspace``. Bad arguments or a bad parameter
file end the program with a one-line message and exit code 2.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from biped_control.cli.support import OneLineParser, UsageError, run_tool, sample_count
from biped_control.config import LEGS, default_config_path, load_config
from biped_control.workspace import Workspace, plot_workspace, sample_workspace

PROG = 'biped_workspace'


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of `biped_workspace`."""
    parser = OneLineParser(
        prog=PROG,
        description="Compute each leg's toe workspace (the paper's DH workspace: joints sampled "
                    'uniformly within their limits), print the bounding boxes in the torso '
                    'frame and plot the point clouds in the sagittal, frontal and transverse '
                    'planes.')
    parser.add_argument('--params-file', type=Path, default=None, metavar='PATH',
                        help=f'ROS parameter file of the robot (default: {default_config_path()})')
    parser.add_argument('--samples', type=sample_count, default=1_000_000, metavar='N',
                        help='joint samples per leg, e.g. 100000 or 1e6 (default: 1e6)')
    parser.add_argument('--output', type=Path, default=Path('workspace.png'),
                        metavar='PATH.png', help='PNG to write (default: workspace.png)')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the random joint samples (default: 0)')
    return parser


def format_bounding_boxes(workspaces: dict[str, Workspace]) -> str:
    """Table of each leg's bounding box and extent in millimetres, one row per leg."""
    header = (f"{'leg':<6}" + ''.join(f'{f"{a}_min":>9}{f"{a}_max":>9}' for a in 'xyz')
              + ''.join(f'{f"d{a}":>8}' for a in 'xyz'))
    lines = [header + '   [mm]']
    for leg, workspace in workspaces.items():
        low, high = workspace.bounding_box
        row = f'{leg:<6}' + ''.join(f'{1e3 * lo:9.2f}{1e3 * hi:9.2f}' for lo, hi in zip(low, high))
        lines.append(row + ''.join(f'{1e3 * e:8.2f}' for e in workspace.extent))
    return '\n'.join(lines)


def run(params_file: Path | None, samples: int, output: Path, seed: int) -> int:
    """Sample, print and plot; raises UsageError or ConfigError for bad inputs."""
    if output.suffix.lower() != '.png':
        raise UsageError(f'--output: expected a .png path, got {str(output)!r}')
    if not output.parent.is_dir():
        raise UsageError(f'--output: directory {str(output.parent)!r} does not exist')
    description = load_config(params_file).robot
    start = time.perf_counter()
    # The same joint samples for both legs: their clouds are exact mirror images (DESIGN §1).
    workspaces = {leg: sample_workspace(description, leg, samples, rng=seed) for leg in LEGS}
    elapsed = time.perf_counter() - start
    print(f'Toe workspace bounding boxes, torso frame (x forward, y left, z up): '
          f'{samples:,} samples per leg, seed {seed}, sampled in {elapsed:.2f} s')
    print(format_bounding_boxes(workspaces))
    path = plot_workspace(workspaces, output)
    print(f'wrote {path}')
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `biped_workspace`; returns the exit code (0, 1 on I/O errors, 2 usage)."""
    return run_tool(PROG, build_parser(), lambda args: run(
        args.params_file, args.samples, args.output, args.seed), argv)


if __name__ == '__main__':
    sys.exit(main())
