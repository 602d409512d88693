"""
`biped_floating`: run a motion of the floating biped in process and write what it did.

Usage::

    biped_floating MOTION -o DIR [--duration S] [--push-forward N] [--push-sideways N]
                   [--push-at T] [--video] [--find-push [--push-resolution N]]
                   [--params-file biped.yaml]

MOTION is one of :data:`biped_control.floating.motions.MOTION_NAMES`. DIR receives
``summary.json``, ``floating.md`` and the figures of :mod:`biped_sim.floating.report`; ``--video``
adds ``motion.mp4`` (offscreen MuJoCo, ``MUJOCO_GL=egl`` unless set; without an OpenGL context
one line says so and the rest is written). ``--find-push`` bisects the largest push the
standing robot survives forward and sideways (:mod:`biped_sim.floating.push_recovery`), with its
table, ``push_recovery.png`` and, with ``--video``, a video of each largest survived push.

A fall is a result, not an error: it is written in ``summary.json`` and in the one line
printed at the end, and the exit code is 0. A diverged simulation is an error: one line
(joint, sim time, MuJoCo's cause), exit 1. Exit codes: 0 done (upright or fallen); 1 a file
cannot be written or the simulation diverged; 2 bad arguments or parameter file; 130
interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from biped_control.cli.support import OneLineParser, UsageError, finite_float, run_tool
from biped_control.contracts.exit_codes import EXIT_OK
from biped_control.config import load_config
from biped_control.floating.motions import MOTION_NAMES, MotionError, make_motion
from biped_sim.divergence import PlantDiverged
from biped_sim.floating import report
from biped_sim.floating.loop import Push, run_floating
from biped_sim.floating.push_recovery import (
    RESOLUTION, PushBound)
from biped_sim.floating.run_outputs import find_pushes, outcome_line, write_page, write_videos

PROG = 'biped_floating'
DEFAULT_PUSH_AT = 1.0       # s, into the hold before the motion's first move ends
DEFAULT_PUSH_DURATION = 0.1  # s


def _positive(text: str) -> float:
    value = finite_float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'expected a number > 0, got {text!r}')
    return value


def _not_negative(text: str) -> float:
    value = finite_float(text)
    if value < 0.0:
        raise argparse.ArgumentTypeError(f'expected a number >= 0, got {text!r}')
    return value


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of `biped_floating`."""
    parser = OneLineParser(
        prog=PROG, description='Run a motion of the floating biped (MuJoCo + whole-body QP '
        'controller, in process) and write summary.json, floating.md and figures into DIR.')
    parser.add_argument('motion', metavar='MOTION',
                        help=f"the motion: {', '.join(MOTION_NAMES)}")
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='DIR',
                        help='output folder (created if missing)')
    parser.add_argument('--duration', type=_positive, default=None, metavar='S',
                        help="simulated time [s] (default: the motion's)")
    parser.add_argument('--push-forward', type=finite_float, default=0.0, metavar='N',
                        help='force [N] along +x at the torso (negative: backwards)')
    parser.add_argument('--push-sideways', type=finite_float, default=0.0, metavar='N',
                        help='force [N] along +y (to the left) at the torso')
    parser.add_argument('--push-at', type=_not_negative, default=DEFAULT_PUSH_AT, metavar='T',
                        help=f'start [s] of the push, which lasts {DEFAULT_PUSH_DURATION:g} s '
                             f'(default {DEFAULT_PUSH_AT:g})')
    parser.add_argument('--video', action='store_true',
                        help=f'render {report.VIDEO_FILE} of the run offscreen')
    parser.add_argument('--find-push', action='store_true',
                        help='bisect the largest push survived while standing, forward and '
                             'sideways')
    parser.add_argument('--push-resolution', type=_positive, default=RESOLUTION, metavar='N',
                        help=f'width [N] of the bisection\'s last bracket (default '
                             f'{RESOLUTION:g})')
    parser.add_argument('--params-file', type=Path, default=None, metavar='PATH',
                        help='ROS parameter file (default: the package config/biped.yaml)')
    return parser


def _run(args: argparse.Namespace) -> int:
    config = load_config(args.params_file)
    description = report.floating_config(config).robot
    try:
        motion = make_motion(args.motion, description)
    except MotionError as err:
        raise UsageError(str(err)) from None
    duration = args.duration if args.duration is not None else motion.duration
    push = None
    if args.push_forward or args.push_sideways:
        if args.push_at >= duration:
            raise UsageError(f'--push-at {args.push_at:g}: the run ends at {duration:g} s')
        push = Push(force=np.array([args.push_forward, args.push_sideways, 0.0]),
                    start=args.push_at, duration=DEFAULT_PUSH_DURATION)
    out = args.output
    out.mkdir(parents=True, exist_ok=True)
    result = run_floating(motion, duration=duration, config=config, push=push, progress=True)
    mass = report.robot_mass(description)
    summary = report.summarise(result, mass, push)
    summary['figures'] = report.write_run_figures(out, result, motion, description, mass,
                                                  push)
    bounds: dict[str, PushBound] = {}
    if args.find_push:
        bounds, summary['push_recovery'] = find_pushes(description, config,
                                                       args.push_resolution, mass)
        report.save_push_figure(out / report.PUSH_FIGURE, bounds)
    if args.video:
        summary['video'] = write_videos(out, result, config, push, bounds)
    summary['animation'] = write_page(out, result, config, push)
    report.write_summary(out / report.SUMMARY_FILE, summary)
    report.write_markdown(out / report.REPORT_FILE, summary)
    print(outcome_line(summary, out / report.REPORT_FILE))
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Run `biped_floating` and return its exit code."""
    return run_tool(PROG, build_parser(), _run, argv, failures=(OSError, PlantDiverged))


if __name__ == '__main__':
    sys.exit(main())
