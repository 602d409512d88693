"""
`biped_report`: the paper's figures and tables from a recorded run, the workspace, the study.

Usage::

    biped_report [BAG] -o OUT [--params-file biped.yaml] [--run-info run.json]
                 [--workspace [--samples N] [--seed S]] [--study] [--toe-force N]
                 [--animation] [--video] [--fps F]

Also runnable as ``python -m biped_sim.cli.report``. BAG is a bag directory written by
`bag_recorder`; at least one of BAG, ``--workspace`` and ``--study`` is needed. Output files
are listed in :mod:`biped_control.report.build`. Exit codes: 0 done; 1 the bag or another input
is unusable or a file cannot be written (one line ``biped_report: error: ...``, no
traceback, every file already in OUT intact); 2 bad arguments or a bad parameter file.
``--video`` renders offscreen with MuJoCo (``MUJOCO_GL=egl`` unless set); where no OpenGL
context can be made it says so in one line and writes everything else (exit 0).

A bag of a floating-base run (``base: floating`` in the run's parameters: its run info's
overrides or its parameter file) gets the floating report instead
(:mod:`biped_sim.floating.bag_report`): the ZMP path over the support polygon, CoM tracking,
contact forces, torso height and tilt, the fall or not, and with ``--video`` motion.mp4 of
the robot on its feet, with ``--animation`` motion.html with its balance drawn; ``--study``
there is the largest push the standing robot survives, bisected in process (forward and
sideways, with a video of each with ``--video``), and ``--workspace``, which applies to the
fixed base, is said to and skipped.

The tool lives in biped_sim, not with the report in biped_control, because ``--study`` runs
the simulator (:func:`biped_sim.study.discussion.run_discussion_study`) and ``--video`` renders the
MJCF (:mod:`biped_sim.render`): this module is where the two packages meet, so that
biped_control never imports biped_sim.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

from biped_control.cli.support import (
    OneLineParser, UsageError, finite_float, run_tool, sample_count)
from biped_control.config import BipedConfig, ConfigError, default_config_path
from biped_control.report.build import build_report, read_inputs, refuse_biped_only
from biped_control.report.errors import ReportError
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE
from biped_control.report.motion_frames import DEFAULT_FPS
from biped_control.report.outages import outage_console
from biped_control.report.parameters import load_parameters
from biped_control.report.run_info import RUN_INFO_FILE, read_run_info
from biped_control.report.static_torques import DEFAULT_TOE_FORCE
from biped_control.report.workspace_section import DEFAULT_WORKSPACE_SAMPLES

PROG = 'biped_report'


class _InputError(Exception):
    """An unusable bag or run info, or a file that cannot be written (exit code 1)."""


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of `biped_report`."""
    parser = OneLineParser(
        prog=PROG,
        description='Write the paper\'s result figures (figs. 8-12), tracking and torque '
                    f'tables, static holding torques, {SUMMARY_FILE} and {REPORT_FILE} into '
                    'OUT from a bag recorded by bag_recorder; optionally the legs\' '
                    'workspace and the disturbance / model-mismatch / PID study with the '
                    'gain limit. Sections not computed in a call are kept from OUT\'s '
                    f'previous {SUMMARY_FILE}.')
    parser.add_argument('bag', type=Path, nargs='?', default=None, metavar='BAG',
                        help='bag directory written by bag_recorder (rosbag2, MCAP)')
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='OUT',
                        help='output folder (created if missing)')
    parser.add_argument('--params-file', type=Path, default=None, metavar='PATH',
                        help='ROS parameter file the run used (default: the run info\'s '
                             f'params_file, else {default_config_path()})')
    parser.add_argument('--run-info', type=Path, default=None, metavar='PATH',
                        help=f'JSON facts about the run (mode, duration, '
                             f'params_file, overrides) (default: BAG/{RUN_INFO_FILE} or '
                             f'{RUN_INFO_FILE} beside BAG, if present)')
    parser.add_argument('--workspace', action='store_true',
                        help='also sample and plot the toe workspace of each leg')
    parser.add_argument('--samples', type=sample_count, default=DEFAULT_WORKSPACE_SAMPLES,
                        metavar='N', help='workspace joint samples per leg, e.g. 1e6 '
                                          f'(default: {DEFAULT_WORKSPACE_SAMPLES:,})')
    parser.add_argument('--seed', type=int, default=0,
                        help='seed of the workspace samples (default: 0)')
    parser.add_argument('--study', action='store_true',
                        help='also run the disturbance / mass-mismatch study with PD and PID, '
                             'find the gain limit and measure the paper\'s gain rule (error '
                             'against excitation / natural frequency; a few seconds); of a '
                             'floating-base bag: bisect the largest push survived while '
                             'standing, forward and sideways (in process, about a minute)')
    parser.add_argument('--toe-force', type=finite_float, default=DEFAULT_TOE_FORCE, metavar='N',
                        help='upward force on each toe [N] of the static-torque table '
                             f'(default: {DEFAULT_TOE_FORCE:g})')
    parser.add_argument('--animation', action='store_true',
                        help='also write motion.html: the run in 3-D in a browser, one '
                             'self-contained file (play, pause, scrub; works offline)')
    parser.add_argument('--video', action='store_true',
                        help='also render motion.mp4 (the run replayed at its pace, sim time '
                             'and phase in the corner) and robot.png (a still) with MuJoCo '
                             'offscreen (a few seconds per second of run)')
    parser.add_argument('--fps', type=_positive, default=DEFAULT_FPS, metavar='F',
                        help=f'frame rate of motion.mp4 and motion.html (default: '
                             f'{DEFAULT_FPS:g})')
    return parser


def _positive(text: str) -> float:
    value = finite_float(text)
    if not value > 0.0:
        raise argparse.ArgumentTypeError(f'expected a positive number, got {text!r}')
    return value


def run(args: argparse.Namespace) -> int:
    """Build the report of parsed arguments; raises on bad inputs (see main)."""
    if args.bag is None and not (args.workspace or args.study):
        raise UsageError('nothing to do: give a BAG, --workspace or --study (see --help)')
    if args.output.exists() and not args.output.is_dir():
        raise UsageError(f'-o {args.output}: exists and is not a directory')
    if args.bag is None and (args.animation or args.video):
        raise UsageError('--animation and --video replay a recorded run: give a BAG')
    if args.bag is not None:
        config, facts = _run_parameters(args)
        if config.robot.base == 'floating':
            return _floating_report(args, config, facts)
    video = _video_writer() if args.video else None
    bag_errors: tuple[type[BaseException], ...] = ()
    if args.bag is not None:
        try:
            from biped_control.bag.analysis import BagError
        except ImportError as err:   # reading a bag needs the rosbags reader
            raise _InputError(f'cannot read bags: {err}') from err
        bag_errors = (BagError,)
    try:
        inputs = read_inputs(bag=args.bag, params_file=args.params_file,
                             run_info=args.run_info, progress=True)
        try:
            refuse_biped_only(inputs, workspace=args.workspace, study=args.study)
        except ReportError as err:      # an option the bag's robot has not: usage, exit 2
            raise UsageError(str(err)) from None
        if args.study and inputs.config.controller.per_joint_gains:
            raise UsageError("--study: the paper's study and gain rule take one "
                             'natural_frequency_hz and damping_ratio for every joint; the '
                             "run's are per joint")
        study = _study(inputs.config) if args.study else None
        gain_rule = _gain_rule(inputs.config) if args.study else None
        summary = build_report(args.output, inputs, workspace=args.workspace, study=study,
                               gain_rule=gain_rule,
                               toe_force=args.toe_force, workspace_samples=args.samples,
                               seed=args.seed, animation=args.animation, video=video,
                               fps=args.fps)
    except ConfigError:
        raise
    except (*bag_errors, ReportError, OSError) as err:
        raise _InputError(str(err)) from err
    for name in sorted(summary['figures']):
        print(f'wrote {args.output / name}')
    for name in _motion_files(summary.get('motion', {})):
        print(f'wrote {args.output / name}')
    print(f'wrote {args.output / SUMMARY_FILE}')
    print(f'wrote {args.output / REPORT_FILE}')
    print(console_tables(summary))
    return 0


def _run_parameters(args: argparse.Namespace) -> tuple[BipedConfig, dict[str, Any]]:
    """Return the run's configuration (run info, parameter file, overrides) and those facts."""
    if not args.bag.exists():
        raise _InputError(f'{args.bag}: no such bag directory')
    try:
        info, info_path = read_run_info(args.bag, args.run_info)
        params_path, config, applied, ignored = load_parameters(args.params_file, info,
                                                                info_path)
    except ReportError as err:
        raise _InputError(str(err)) from err
    return config, {'run_info': info,
                    'run_info_file': None if info_path is None else str(info_path),
                    'params_file': str(params_path), 'overrides_applied': applied,
                    'overrides_ignored': ignored}


def _floating_report(args: argparse.Namespace, config: BipedConfig,
                     facts: dict[str, Any]) -> int:
    """Write the floating report of a floating-base bag (see the module's docstring)."""
    from biped_control.bag.analysis import BagError
    from biped_sim.floating.bag import read_floating_run
    from biped_sim.floating.bag_report import build_floating_report
    from biped_sim.floating.run_outputs import outcome_line
    from biped_sim.floating.report import PUSH_FIGURE

    skipped = tuple(flag for flag, asked in (('--workspace', args.workspace),
                                             ('--fps', args.fps != DEFAULT_FPS)) if asked)
    for flag in skipped:
        print(f'{flag}: applies to the fixed base; not made for a floating-base run',
              file=sys.stderr, flush=True)
    try:
        recording = read_floating_run(args.bag, config, progress=True)
        summary = build_floating_report(args.output, recording, config, run_facts=facts,
                                        find_push=args.study, video=args.video,
                                        animation=args.animation, skipped=skipped)
    except (BagError, ReportError, OSError) as err:
        raise _InputError(str(err)) from err
    written = [*summary['figures'], *([PUSH_FIGURE] if args.study else []),
               *summary.get('video', {}).get('files', []),
               *[page for page in [summary.get('animation', {}).get('file')] if page],
               SUMMARY_FILE, REPORT_FILE]
    for name in written:
        print(f'wrote {args.output / name}')
    print(outcome_line(summary, args.output / REPORT_FILE))
    return 0


def _video_writer() -> Callable[[Path, Any, Any], dict[str, Any]]:
    """
    Return the writer of motion.mp4 and robot.png, or one that says why there is none.

    It is called with the biped's configuration, or with the robot from its URDF that a bag
    holds (:func:`biped_sim.any_robot_render.write_robot_media`).
    """
    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    try:
        from biped_control.any_robot import UrdfRobot
        from biped_sim.any_robot_render import write_robot_media
        from biped_sim.render import write_motion_media
    except (ImportError, RuntimeError) as err:   # importing MuJoCo refuses a bad MUJOCO_GL
        reason = f'cannot render ({err})'
        log(f'no video or still: {reason}')
        return lambda out, frames, config: {'unavailable': reason}

    def write(out: Path, frames: Any, model: BipedConfig | UrdfRobot) -> dict[str, Any]:
        media = write_robot_media if isinstance(model, UrdfRobot) else write_motion_media
        return media(out, frames, model, progress=True, log=log)
    return write


def _motion_files(motion: dict[str, Any]) -> list[str]:
    """Return the files the motion section says were written."""
    video, animation = motion.get('video', {}), motion.get('animation', {})
    return [name for name in (video.get('video'), video.get('still'), animation.get('file'))
            if name]


def _study(config: BipedConfig) -> dict[str, Any]:
    """Run the study for `config` and return its section of the report."""
    # Imported here: MuJoCo and Pinocchio load only when a study runs, not for --help.
    from biped_sim.study.discussion import run_discussion_study
    print('running the disturbance / mismatch / PID study and the gain search',
          file=sys.stderr, flush=True)
    return run_discussion_study(config)


def _gain_rule(config: BipedConfig) -> dict[str, Any]:
    """Measure the paper's gain rule for `config` and return its section of the report."""
    from biped_sim.study.gain_rule import run_gain_rule
    print('measuring the gain rule (sinusoids from 0.05 to 3 f_n)', file=sys.stderr,
          flush=True)
    return run_gain_rule(config)


def console_tables(summary: dict) -> str:
    """Return the tracking table and the study table of a summary, for the terminal."""
    lines = []
    run = summary.get('run')
    if run:
        rtf = run['real_time_factor']['value']
        lines += ['', f"Tracking ({run['matched_samples']} steps, real-time factor {rtf:.2f}), "
                      'error q_desired - q [mrad]:',
                  f"{'joint':<17} {'rms':>10} {'max':>10} {'final':>10}"]
        for joint in run['tracking_error']['joints']:
            lines.append(f"{joint['name']:<17} {1e3 * joint['rms_rad']:>10.5f} "
                         f"{1e3 * joint['max_rad']:>10.5f} {1e3 * joint['final_rad']:>10.5f}")
        if run.get('tracking_scope'):
            lines.append(f"Tracking {run['tracking_scope']}.")
        if 'outages' in run:
            lines.append(outage_console(run['outages']))
    study = summary.get('study')
    if study:
        threshold = study['miss_threshold_rad']
        hold = study['hold_after_sweep_s']
        lines += ['', f'Disturbance / model-mismatch study (sweep + {hold:g} s hold), '
                      '|error| over all joints [mrad]:',
                  f"{'scenario':<22} {'worst final':>12} {'worst max':>10} "
                  f"{'joints > ' + f'{1e3 * threshold:g} mrad at the end':>30}"]
        for scenario in study['scenarios']:
            final, peak = scenario['final_rad'], scenario['max_rad']
            misses = sum(value > threshold for value in final)
            lines.append(f"{scenario['name']:<22} {1e3 * max(final):>12.4g} "
                         f"{1e3 * max(peak):>10.4g} {misses:>30d}")
        limit = study['gain_limit']
        lines += [f"Gain limit at {1e3 * limit['timestep_s']:g} ms, zeta "
                  f"{limit['damping_ratio']:g}: f_n = {limit['analytic_hz']:.2f} Hz analytic, "
                  f"{limit['simulated_hz']:.2f} Hz simulated (configured "
                  f"{limit['configured_hz']:g} Hz)"]
    return '\n'.join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `biped_report`; returns the exit code (0, 1 bad input, 2 usage)."""
    return run_tool(PROG, build_parser(), run, argv, failures=(_InputError,))


if __name__ == '__main__':
    sys.exit(main())
