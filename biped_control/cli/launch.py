"""
`biped_launch`: start the pipeline's nodes as separate processes, optionally record, stop.

The Python launch script for machines without `ros2 launch` (the PyPI ROS 2 wheels have no
`launch` package). It starts the node set of :mod:`biped_control.params.node_set` — the same
nodes with the same arguments as ``launch/biped.launch.py`` — as their own processes
(``bag_recorder`` first with ``--record``), prefixes and forwards their output, and stops them
all cleanly. It takes the launch file's arguments (``mode:=realtime end_time:=2.0``, any node
parameter by its name) and:

- ``--params-file F`` (the ``params_file`` argument), ``-p NAME:=VALUE`` for every node;
- ``--duration S``: the plant stops stepping at sim time S (``end_time``) and says so; the
  launcher then stops the nodes, the recorder last so that it has every message;
- ``--record DIR``: record every pipeline topic into the bag DIR;
- ``--robot FILE.urdf`` (the ``robot`` argument): every node runs that robot, fixed base,
  instead of the paper's biped (``robot_description_file``; ``robot_hold:=`` and
  ``robot_joints:=`` select its joints);
- ``--view [PORT]``: also start `biped_view`, a live 3-D view of the run on
  http://127.0.0.1:PORT/ (:mod:`biped_control.cli.view`), before the nodes, of the robot
  they run (the biped, or the ``--robot`` one): they start once it serves (its address is
  printed, also with ``--quiet``).

Every node's parameters are resolved and checked before anything starts: a bad one is one
line and exit 2. Each child gets SIGTERM to stop (handled like Ctrl-C; a child still
importing just ends), SIGKILL after 5 s, and SIGHUP from the kernel if the launcher dies (a
stop request that the children honour however often it comes, so a killed launcher still
leaves a closed bag). Every child's exit status is checked: one that died or failed is named
in one line, the launcher exits non-zero, and a bag whose recorder failed is never reported
as written. Exit status: 0 done, 1 a child failed, 2 bad configuration, 130 interrupted before
the run began (the plant's t = 0).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import os
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from biped_control.cli.support import OneLineParser, UsageError
from biped_control.cli.view import DEFAULT_PORT as VIEW_PORT
from biped_control.contracts.exit_codes import (
    EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_OK, EXIT_USAGE)
from biped_control.process.graceful_stop import PARENT_DEATH_SIGNAL

#: Line the plant logs when its run begins at t = 0: an interruption before it is exit 130.
START_MARKER = 'starting at '
#: Line the plant logs when it reaches `end_time` (the launcher waits for it).
END_MARKER = 'end_time reached'
#: Line the recorder logs once its subscriptions are in place.
RECORDING_MARKER = 'recording'
#: Line biped_view logs once it serves (its address): the nodes start after it.
VIEW_MARKER = 'live view on '
_STOP_GRACE = 5.0      # s, SIGTERM -> SIGKILL, as ros2 launch
_DRAIN_TIME = 0.5      # s between stopping the nodes and stopping the recorder
_TAIL_LINES = 20
_PR_SET_PDEATHSIG = 1  # prctl option: signal to get when the parent dies
#: Lines that --quiet still forwards.
_QUIET_KEEP = ('[WARN]', '[ERROR]', '[FATAL]', 'real-time factor', 'Traceback', VIEW_MARKER)


@dataclass
class Child:
    """One started process, its output forwarded with a prefix and its last lines kept."""

    name: str
    proc: subprocess.Popen
    tail: collections.deque = field(default_factory=lambda: collections.deque(
        maxlen=_TAIL_LINES))
    seen: threading.Event = field(default_factory=threading.Event)
    marker: str = ''
    began: threading.Event = field(default_factory=threading.Event)
    start_marker: str = ''
    stopped: bool = False     # the launch asked it to stop

    def forward(self, quiet: bool) -> None:
        """
        Copy the child's output lines to stdout with a `[name]` prefix (thread body).

        Quiet: only warnings, errors and the real-time factor reports (the progress).
        """
        for raw in iter(self.proc.stdout.readline, b''):
            line = raw.decode(errors='replace').rstrip('\n')
            self.tail.append(line)
            if self.marker and self.marker in line:
                self.seen.set()
            if self.start_marker and self.start_marker in line:
                self.began.set()
            if not quiet or any(key in line for key in _QUIET_KEEP):
                print(f'[{self.name}] {line}', flush=True)


class Launch:
    """The set of processes of one run."""

    def __init__(self, quiet: bool = False) -> None:
        """Prepare to start processes, forwarding all their output or (`quiet`) the gist."""
        self.children: list[Child] = []
        self.quiet = quiet
        self._stopping = False

    def start(self, name: str, module: str, args: list[str], marker: str = '',
              start_marker: str = '') -> Child:
        """Start `python -m module args` in its own process group; watch for the markers."""
        proc = subprocess.Popen([sys.executable, '-u', '-m', module, *args],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=_die_with_parent)
        child = Child(name, proc, marker=marker, start_marker=start_marker)
        threading.Thread(target=child.forward, args=(self.quiet,), daemon=True).start()
        self.children.append(child)
        return child

    def dead(self) -> Child | None:
        """Return a child that has exited (any exit before the launch stops it is a death)."""
        return next((c for c in self.children if c.proc.poll() is not None), None)

    def stop(self, recorder: str) -> None:
        """Stop nodes first and the `recorder` last: SIGTERM, then SIGKILL after 5 s."""
        if self._stopping:
            return
        self._stopping = True
        nodes = [c for c in self.children if c.name != recorder]
        recorders = [c for c in self.children if c.name == recorder]
        for group in (list(reversed(nodes)), recorders):
            if group is recorders and recorders:
                time.sleep(_DRAIN_TIME)     # let the recorder take in-flight messages
            for child in group:
                if child.proc.poll() is None:
                    child.stopped = True
                    child.proc.send_signal(signal.SIGTERM)
            deadline = time.monotonic() + _STOP_GRACE
            for child in group:
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    print(f'[biped_launch] {child.name} did not stop within {_STOP_GRACE:g} s: '
                          'killing it', file=sys.stderr, flush=True)
                    child.proc.kill()
                    child.proc.wait()

    def failures(self, interrupted: bool) -> list[Child]:
        """
        Return the children that did not end cleanly, once all have ended.

        Clean is exit 0; after an interruption also the end of a child that was stopped while
        still starting (130, or SIGTERM before it took the signal).
        """
        clean = {EXIT_OK}
        if interrupted:
            clean |= {EXIT_INTERRUPTED, -signal.SIGTERM}
        return [c for c in self.children
                if c.proc.returncode not in clean or (c.proc.returncode != EXIT_OK
                                                      and not c.stopped)]


def _die_with_parent() -> None:
    """In the child before exec: get SIGHUP if the launcher dies (Linux), never orphans."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, PARENT_DEATH_SIGNAL)
    except (OSError, AttributeError):
        pass


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog='biped_launch', description='Start the biped pipeline: planner, computed-torque '
        'controller and MuJoCo plant as separate ROS 2 processes, as '
        '`ros2 launch biped_control biped.launch.py` does.',
        epilog='Exit status: 0 done, 1 a child failed, 2 bad configuration, 130 interrupted '
               'while starting.')
    parser.add_argument('arguments', nargs='*', metavar='NAME:=VALUE',
                        help='launch arguments of launch/biped.launch.py: params_file, every '
                             'node parameter by its name (mode, end_time, base, '
                             'natural_frequency_hz, ...), record, bag, robot_state_publisher')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter file laid over the installed config/biped.yaml')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='parameter override passed to every node (repeatable), e.g. '
                             '-p mode:=realtime')
    parser.add_argument('--record', type=Path, default=None, metavar='DIR',
                        help='record every pipeline topic into the rosbag2 bag DIR (MCAP)')
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help='stop everything after this much simulated time')
    parser.add_argument('--robot', type=Path, default=None, metavar='FILE.urdf',
                        help='run this robot from its URDF (fixed base) instead of the '
                             "paper's biped: the robot launch argument, robot_description_file "
                             'on every node; robot_hold:=PATTERNS holds joints (Panda\'s '
                             'fingers)')
    parser.add_argument('--quiet', action='store_true',
                        help="forward only the nodes' warnings, errors and progress")
    parser.add_argument('--view', nargs='?', const=VIEW_PORT, type=int, default=None,
                        metavar='PORT', help='serve a live 3-D view of the run on '
                        f'http://127.0.0.1:PORT/ (default port {VIEW_PORT}): biped_view')
    return parser


def _launch_arguments(args: argparse.Namespace) -> dict[str, str]:
    """Return the launch arguments' values: NAME:=VALUE texts, then the options' values."""
    from biped_control.params.node_set import parse_launch_arguments
    texts = list(args.arguments)
    if args.params_file is not None:
        texts.append(f'params_file:={args.params_file}')
    if args.robot is not None:
        texts.append(f'robot:={args.robot.resolve()}')
    if args.record is not None:
        texts += ['record:=true', f'bag:={args.record}']
    if args.duration is not None:
        if not args.duration > 0.0:
            raise UsageError(f'--duration must be > 0, got {args.duration}')
        texts.append(f'end_time:={args.duration!r}')
    values = parse_launch_arguments(texts)
    for override in args.param:
        if ':=' not in override:
            raise UsageError(f'-p {override}: expected NAME:=VALUE')
    return values


def main(argv: list[str] | None = None) -> int:
    """Run the pipeline until --duration, Ctrl-C, SIGTERM or a child's death; the exit code."""
    interrupted = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        interrupted.set()

    try:
        signal.signal(signal.SIGINT, on_signal)
        signal.signal(signal.SIGTERM, on_signal)
        return _run(_parser(), argv, interrupted)
    except (UsageError, ValueError) as err:   # ParameterError is a ValueError
        print(f'biped_launch: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED


def _run(parser: argparse.ArgumentParser, argv: list[str] | None,
         interrupted: threading.Event) -> int:
    """Check everything, start the set, wait for its end, stop it; return the exit code."""
    from biped_control.params.node_set import (
        NODES, RECORDER, check_node_set, is_true, node_ros_arguments, recorder_arguments,
        robot_rules)
    try:
        args = parser.parse_args(argv)
    except SystemExit as done:    # --help
        return int(done.code or 0)
    values = _launch_arguments(args)
    effective = check_node_set(values, args.param)
    if is_true(values['robot_state_publisher']):
        raise UsageError('robot_state_publisher:=true needs ros2 launch '
                         '(launch/biped.launch.py); biped_urdf writes the URDF')
    record = Path(values['bag']) if is_true(values['record']) else None
    if record is not None and record.exists():
        raise UsageError(f'--record {record}: already exists')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    launch = Launch(quiet=args.quiet)
    status = EXIT_OK
    plant = None
    try:
        if record is not None:
            recorder = launch.start(RECORDER.executable, RECORDER.module,
                                    recorder_arguments(
                                        values, effective['mujoco_plant']['base']),
                                    RECORDING_MARKER)
            while not (recorder.seen.wait(0.1) or interrupted.is_set() or launch.dead()):
                pass
        if args.view is not None:
            # Serving before the run begins: its start-up does not share the cores with the
            # loop's first steps, and a page follows the run from t = 0.
            view = launch.start('biped_view', 'biped_control.cli.view',
                                ['--port', str(args.view), '--ros-args',
                                 *node_ros_arguments('biped_view', values, args.param),
                                 '-p', f"base:={effective['mujoco_plant']['base']}",
                                 *robot_rules(values)],
                                VIEW_MARKER)
            while not (view.seen.wait(0.1) or interrupted.is_set() or launch.dead()):
                pass
        for spec in NODES:
            if interrupted.is_set() or launch.dead():
                break
            is_plant = spec.executable == 'mujoco_plant'
            child = launch.start(spec.executable, spec.module,
                                 ['--ros-args', *node_ros_arguments(spec.executable, values,
                                                                    args.param)],
                                 END_MARKER if is_plant else '', START_MARKER if is_plant else '')
            plant = child if is_plant else plant
        while not interrupted.is_set():
            dead = launch.dead()
            if dead is not None:
                status = EXIT_USAGE if dead.proc.returncode == EXIT_USAGE else EXIT_FAILURE
                print(f'[biped_launch] {dead.name} died (exit code {dead.proc.returncode}); '
                      'its last lines:', file=sys.stderr)
                for line in dead.tail:
                    print(f'[biped_launch]   {line}', file=sys.stderr)
                break
            if plant is not None and plant.seen.wait(0.1):
                break
    finally:
        launch.stop(RECORDER.executable)
    failed = launch.failures(interrupted.is_set())
    if failed and status == EXIT_OK:
        status = EXIT_FAILURE
        names = ', '.join(f'{c.name} (exit code {c.proc.returncode})' for c in failed)
        print(f'biped_launch: error: {names} did not end cleanly', file=sys.stderr, flush=True)
    if status == EXIT_OK and interrupted.is_set() and not (plant and plant.began.is_set()):
        status = EXIT_INTERRUPTED               # before the run began
    if record is not None:
        if status != EXIT_OK:
            print(f'[biped_launch] the recording in {record} is incomplete', file=sys.stderr,
                  flush=True)
        elif not _write_run_info(record, args, values, effective):
            status = EXIT_FAILURE
        else:
            print(f'[biped_launch] bag written to {record}', flush=True)
    return status


def _write_run_info(record: Path, args: argparse.Namespace, values: dict[str, str],
                    effective: dict) -> bool:
    """Write the run info into the bag (what a bag does not carry); False, said, on failure."""
    from biped_control.config import default_config_path
    from biped_control.report.run_info import write_run_info
    params_file = Path(values['params_file']) if values['params_file'] else \
        default_config_path()
    try:
        write_run_info(record, mode=effective['mujoco_plant']['mode'], duration=args.duration,
                       params_file=params_file, overrides=args.param)
    except OSError as err:
        print(f'biped_launch: error: cannot write the run info into {record}: '
              f'{err.strerror}', file=sys.stderr, flush=True)
        return False
    return True


if __name__ == '__main__':
    sys.exit(main())
