"""
`biped_launch`: start the pipeline's nodes as separate processes, optionally record, stop.

The Python launch script for machines without `ros2 launch` (the PyPI ROS 2 wheels have no
`launch` package). It starts `trajectory_planner`, `computed_torque_controller` and
`mujoco_plant` (and `bag_recorder` with ``--record``) as their own processes with the same
parameter file and overrides, prefixes and forwards their output, and stops them all cleanly:

- ``--duration S``: the plant stops stepping at sim time S (parameter ``end_time``) and says
  so; the launcher then stops the nodes, the recorder last so that it has every message;
- Ctrl-C or SIGTERM: stops everything the same way;
- a node that dies: the launch stops the rest and exits with status 1, printing the dead
  node's last log lines.

Each node gets SIGINT first and SIGKILL after 5 s, like ``ros2 launch``. ``launch/biped.launch.py``
is the equivalent standard launch file for full ROS 2 installs.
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

from biped_control.config import ConfigError, default_config_path, load_config
from biped_control.report.run_info import write_run_info

#: Node executables in start order: (name, module).
NODES = (
    ('trajectory_planner', 'biped_control.ros.planner_node'),
    ('computed_torque_controller', 'biped_control.ros.controller_node'),
    ('mujoco_plant', 'biped_sim.plant_node'),
)
RECORDER = ('bag_recorder', 'biped_control.cli.bag_recorder')

#: Line the plant logs when it reaches `end_time` (the launcher waits for it).
END_MARKER = 'end_time reached'
#: Line the recorder logs once its subscriptions are in place.
RECORDING_MARKER = 'recording'
_STOP_GRACE = 5.0      # s, SIGINT -> SIGKILL, as ros2 launch
_DRAIN_TIME = 0.5      # s between stopping the nodes and stopping the recorder
_TAIL_LINES = 20
_PR_SET_PDEATHSIG = 1  # prctl option: signal to get when the parent dies
#: Lines that --quiet still forwards.
_QUIET_KEEP = ('[WARN]', '[ERROR]', '[FATAL]', 'real-time factor', 'Traceback')


@dataclass
class Child:
    """One started process, its output forwarded with a prefix and its last lines kept."""

    name: str
    proc: subprocess.Popen
    tail: collections.deque = field(default_factory=lambda: collections.deque(
        maxlen=_TAIL_LINES))
    seen: threading.Event = field(default_factory=threading.Event)
    marker: str = ''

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
            if not quiet or any(key in line for key in _QUIET_KEEP):
                print(f'[{self.name}] {line}', flush=True)


class Launch:
    """The set of processes of one run."""

    def __init__(self, ros_args: list[str], quiet: bool = False) -> None:
        """Prepare to start nodes with `ros_args` (``--ros-args ...``)."""
        self.ros_args = ros_args
        self.children: list[Child] = []
        self.quiet = quiet
        self._stopping = False

    def start(self, name: str, module: str, args: list[str], marker: str = '') -> Child:
        """Start `python -m module args` in its own process group."""
        proc = subprocess.Popen([sys.executable, '-u', '-m', module, *args],
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True, preexec_fn=_die_with_parent)
        child = Child(name, proc, marker=marker)
        threading.Thread(target=child.forward, args=(self.quiet,), daemon=True).start()
        self.children.append(child)
        return child

    def dead(self) -> Child | None:
        """Return a child that has exited (any exit before the launch stops it is a death)."""
        return next((c for c in self.children if c.proc.poll() is not None), None)

    def stop(self) -> None:
        """Stop nodes first and the recorder last: SIGINT, then SIGKILL after 5 s."""
        if self._stopping:
            return
        self._stopping = True
        nodes = [c for c in self.children if c.name != RECORDER[0]]
        recorders = [c for c in self.children if c.name == RECORDER[0]]
        for group in (list(reversed(nodes)), recorders):
            if group is recorders and recorders:
                time.sleep(_DRAIN_TIME)     # let the recorder take in-flight messages
            for child in group:
                if child.proc.poll() is None:
                    child.proc.send_signal(signal.SIGINT)
            deadline = time.monotonic() + _STOP_GRACE
            for child in group:
                try:
                    child.proc.wait(max(0.0, deadline - time.monotonic()))
                except subprocess.TimeoutExpired:
                    print(f'[biped_launch] {child.name} did not stop within {_STOP_GRACE:g} s: '
                          'killing it', file=sys.stderr, flush=True)
                    child.proc.kill()
                    child.proc.wait()


def _die_with_parent() -> None:
    """In the child before exec: get SIGTERM if the launcher dies (Linux), never orphans."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except (OSError, AttributeError):
        pass


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog='biped_launch', description='Start the biped pipeline: planner, computed-torque '
        'controller and MuJoCo plant as separate ROS 2 processes.')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter file (default: the package config/biped.yaml)')
    parser.add_argument('-p', '--param', action='append', default=[], metavar='NAME:=VALUE',
                        help='parameter override passed to every node (repeatable), e.g. '
                             '-p mode:=realtime')
    parser.add_argument('--record', type=Path, default=None, metavar='DIR',
                        help='record every pipeline topic into the rosbag2 bag DIR (MCAP)')
    parser.add_argument('--duration', type=float, default=None, metavar='SECONDS',
                        help='stop everything after this much simulated time')
    parser.add_argument('--quiet', action='store_true',
                        help="forward only the nodes' warnings, errors and progress")
    return parser


def _ros_args(params_file: Path, overrides: list[str], duration: float | None) -> list[str]:
    args = ['--ros-args', '--params-file', str(params_file)]
    for override in overrides:
        args += ['-p', override]
    if duration is not None:
        args += ['-p', f'end_time:={duration!r}']
    return args


def main(argv: list[str] | None = None) -> int:
    """Run the pipeline until --duration, Ctrl-C, SIGTERM or a node's death."""
    parser = _parser()
    args = parser.parse_args(argv)
    params_file = args.params_file or default_config_path()
    try:
        load_config(params_file)
    except ConfigError as err:
        parser.exit(2, f'biped_launch: error: {err}\n')
    for override in args.param:
        if ':=' not in override:
            parser.exit(2, f'biped_launch: error: -p {override}: expected NAME:=VALUE\n')
    if args.duration is not None and not args.duration > 0.0:
        parser.exit(2, f'biped_launch: error: --duration must be > 0, got {args.duration}\n')
    if args.record is not None and args.record.exists():
        parser.exit(2, f'biped_launch: error: --record {args.record}: already exists\n')
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

    launch = Launch(_ros_args(params_file, args.param, args.duration), quiet=args.quiet)
    interrupted = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        interrupted.set()

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    status = 0
    try:
        if args.record is not None:
            recorder = launch.start(*RECORDER, ['-o', str(args.record)], RECORDING_MARKER)
            while not (recorder.seen.wait(0.1) or interrupted.is_set()
                       or launch.dead()):
                pass
        plant = None
        for name, module in NODES:
            if interrupted.is_set() or launch.dead():
                break
            child = launch.start(name, module, launch.ros_args,
                                 END_MARKER if name == 'mujoco_plant' else '')
            plant = child if name == 'mujoco_plant' else plant
        while not interrupted.is_set():
            dead = launch.dead()
            if dead is not None:
                status = 1
                print(f'[biped_launch] {dead.name} died (exit code {dead.proc.returncode}); '
                      'its last lines:', file=sys.stderr)
                for line in dead.tail:
                    print(f'[biped_launch]   {line}', file=sys.stderr)
                break
            if plant is not None and plant.seen.wait(0.1):
                break
    finally:
        launch.stop()
    if args.record is not None and status == 0:
        _write_run_info(args, params_file)
        print(f'[biped_launch] bag written to {args.record}', flush=True)
    return status


def _write_run_info(args: argparse.Namespace, params_file: Path) -> None:
    """Write the run info into the bag: what a bag does not carry (parameter file, overrides)."""
    config = load_config(params_file)
    mode = config.plant.mode
    for override in args.param:
        name, value = override.split(':=', 1)
        if name.rsplit(':', 1)[-1] == 'mode':
            mode = value
    write_run_info(args.record, mode=mode, duration=args.duration, params_file=params_file,
                   overrides=args.param)


if __name__ == '__main__':
    sys.exit(main())
