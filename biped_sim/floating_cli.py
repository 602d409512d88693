"""
`biped_floating`: run a motion of the floating biped in process and write what it did.

Usage::

    biped_floating MOTION -o DIR [--duration S] [--push-forward N] [--push-sideways N]
                   [--push-at T] [--video] [--find-push [--push-resolution N]]
                   [--params-file biped.yaml]

MOTION is one of :data:`biped_control.motions.MOTION_NAMES`. DIR receives ``summary.json``,
``floating.md`` and the figures of :mod:`biped_sim.floating_report`; ``--video`` adds
``motion.mp4`` (offscreen MuJoCo, ``MUJOCO_GL=egl`` unless set; without an OpenGL context
one line says so and the rest is written). ``--find-push`` bisects the largest push the
standing robot survives forward and sideways (:mod:`biped_sim.push_recovery`), with its
table, ``push_recovery.png`` and, with ``--video``, a video of each largest survived push.

A fall is a result, not an error: it is written in ``summary.json`` and in the one line
printed at the end, and the exit code is 0. Exit codes: 0 done (upright or fallen); 1 a
file cannot be written; 2 bad arguments or parameter file; 130 interrupted.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from biped_control.cli.support import EXIT_OK, OneLineParser, UsageError, finite_float, run_tool
from biped_control.config import BipedConfig, RobotDescription, load_config
from biped_control.motions import MOTION_NAMES, MotionError, make_motion
from biped_sim import floating_report as report
from biped_sim.floating_loop import FloatingResult, Push, run_floating
from biped_sim.push_recovery import (
    DIRECTIONS, PUSH_DURATION, PUSH_START, RESOLUTION, PushBound, largest_survivable_push)
from biped_sim.render import RenderUnavailable, gl_backend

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


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def find_pushes(description: RobotDescription, config: BipedConfig, resolution: float,
                mass: float) -> tuple[dict[str, PushBound], dict[str, Any]]:
    """Bisect each direction with a progress bar; return the bounds and their summaries."""
    bounds, rows = {}, {}
    _log(f'bisecting the largest push survived while standing ({PUSH_DURATION:g} s at '
         f'the torso from t = {PUSH_START:g} s), forward and sideways, to {resolution:g} N')
    bar = tqdm(unit='run', desc='push bisection', file=sys.stderr,
               disable=not sys.stderr.isatty())
    try:
        for label, direction in DIRECTIONS.items():
            def on_run(force: float, run: FloatingResult, label: str = label) -> None:
                bar.set_postfix_str(f'{label} {force:.0f} N: '
                                    f"{'upright' if run.fall is None else 'fell'}")
                bar.update()
            bounds[label] = largest_survivable_push(description, direction,
                                                    resolution=resolution, config=config,
                                                    on_run=on_run)
            rows[label] = report.summarise_push(bounds[label], mass)
    finally:
        bar.close()
    return bounds, rows


def write_videos(out: Path, result: FloatingResult, config: BipedConfig, push: Push | None,
                 bounds: dict[str, PushBound]) -> dict[str, Any]:
    """Render the run's video (and each largest survived push's); say why if none."""
    files = []
    try:
        _log(f'rendering {report.VIDEO_FILE} offscreen (MUJOCO_GL={gl_backend()})')
        frames = report.write_floating_video(out / report.VIDEO_FILE, result, config,
                                             push=push, progress=True)
        files.append(report.VIDEO_FILE)
        for label, bound in bounds.items():
            name = report.PUSH_VIDEO_FILE.format(label)
            report.write_floating_video(out / name, bound.survived_run, config,
                                        push=_bound_push(bound), progress=True)
            files.append(name)
    except RenderUnavailable as err:
        _log(f'no video: {err}')
        return {'unavailable': str(err)}
    return {'files': files, 'frames': frames, 'fps': report.DEFAULT_FPS,
            'size_px': list(report.VIDEO_SIZE)}


def _bound_push(bound: PushBound) -> Push:
    return Push(force=bound.survived * bound.direction, start=PUSH_START,
                duration=PUSH_DURATION)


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
    report.write_summary(out / report.SUMMARY_FILE, summary)
    report.write_markdown(out / report.REPORT_FILE, summary)
    print(outcome_line(summary, out / report.REPORT_FILE))
    return EXIT_OK


def outcome_line(summary: dict[str, Any], path: Path) -> str:
    """Return the one line printed at the end: outcome and headline figures."""
    outcome = 'upright' if summary['upright'] else f"FELL ({summary['fall']})"
    margin = summary['min_zmp_margin_mm']
    line = (f"{summary['motion']}: {outcome}; CoM error rms {summary['com_error_mm']['rms']:.3f}"
            f" mm, min ZMP margin {'n/a' if margin is None else f'{margin:.2f}'} mm, max tilt "
            f"{summary['max_tilt_deg']:.2f} deg")
    for label, row in summary.get('push_recovery', {}).items():
        line += f"; largest {label} push {row['largest_survived_N']:.0f} N"
    return f'{line} -> {path}'


def main(argv: list[str] | None = None) -> int:
    """Run `biped_floating` and return its exit code."""
    return run_tool(PROG, build_parser(), _run, argv)


if __name__ == '__main__':
    sys.exit(main())
