"""
`biped_view`: a live 3-D view of the running robot, in any browser, at http://127.0.0.1:PORT/.

Usage: ``biped_view [--port PORT] [--fps F] [--priority idle|normal] [--ros-args ...]``
(``ros2 run biped_control biped_view``), or ``biped_launch --view [PORT]``, which starts it
with the pipeline. The page follows the plant's copies of `joint_states` (and of a floating
base's torso, foot wrenches and push) as the run goes, drawn as ``motion.html`` draws a
recorded run; it needs no network (MeshCat's viewer is in the page) and listens on this
machine only. The robot is the one of the ROS arguments, as the recorder's
(:func:`biped_control.cli.bag_recorder.recorded_robot`: the last ``--params-file``, then the
``-p`` rules of the robot description): the paper's biped, or a robot from its URDF (file,
text or ``robot_description_topic``), drawn by its meshes.

The view runs at Linux's SCHED_IDLE scheduling policy unless ``--priority normal``: it gets a
core only when no other task of the machine wants it, and a waking node of the run preempts
it at once, so that a page's requests never delay the run's steps (the view drops frames,
not steps). Setting it needs no privilege; where the system has no SCHED_IDLE, the view says
so and runs at the lowest nice level instead.
"""

from __future__ import annotations

import argparse
import os
import sys

#: The port the view listens on unless told (biped_launch --view without a port too). This
#: module imports nothing heavy at its top, so that the launcher can read it.
DEFAULT_PORT = 8765
DEFAULT_FPS = 30.0        # states a second the page asks for


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line without its ROS arguments (argv[0] is the program name)."""
    from rclpy.utilities import remove_ros_args

    parser = argparse.ArgumentParser(
        prog='biped_view', description='Serve a live 3-D view of the running robot on '
        'http://127.0.0.1:PORT/ (this machine only), following joint_states.')
    parser.add_argument('--port', type=int, default=DEFAULT_PORT,
                        help=f'TCP port on 127.0.0.1 (default {DEFAULT_PORT}; 0: any free one)')
    parser.add_argument('--fps', type=float, default=DEFAULT_FPS,
                        help=f'states a second the page draws (default {DEFAULT_FPS:g}); the '
                             'run\'s states in between are dropped')
    parser.add_argument('--priority', choices=('idle', 'normal'), default='idle',
                        help="idle (default): run only on a core the run's nodes leave idle "
                             '(SCHED_IDLE); normal: compete with them')
    args = parser.parse_args(remove_ros_args(argv)[1:])
    if not 0 <= args.port <= 65535:
        parser.error(f'--port {args.port}: not a TCP port')
    if not args.fps > 0:
        parser.error(f'--fps {args.fps:g}: must be > 0')
    return args


def yield_the_cpu() -> str:
    """
    Put every thread of this process at SCHED_IDLE (else nice 19); return what it runs at.

    Threads started later inherit it from the thread that starts them: called before the
    node, the threads of rclpy and DDS are idle too, as are those already there (a math
    library's pool, started when numpy is imported).
    """
    try:
        for task in os.listdir('/proc/self/task'):
            os.sched_setscheduler(int(task), os.SCHED_IDLE, os.sched_param(0))
        return 'SCHED_IDLE: it runs on a core the run leaves idle'
    except (AttributeError, OSError) as err:
        os.nice(19 - os.nice(0))
        return f'nice 19 (no SCHED_IDLE here: {err})'


def main(args: list[str] | None = None) -> int:
    """Serve the view until Ctrl-C or SIGTERM; exit 1 when the port or the viewer is not there."""
    from biped_control.cli.bag_recorder import recorded_robot
    from biped_control.config import ConfigError
    from biped_control.report.motion_html import ViewerUnavailable
    from biped_control.ros.runner import run_node
    from biped_control.ros.view_node import NODE_NAME, ViewNode

    argv = sys.argv if args is None else args
    options = parse_arguments(argv)
    try:
        robot = recorded_robot(argv)
    except (ConfigError, OSError) as err:
        print(f'[FATAL] parameter error: {err}', file=sys.stderr, flush=True)
        return 2
    priority = yield_the_cpu() if options.priority == 'idle' else 'normal priority'
    try:
        return run_node(lambda: ViewNode(robot, options.port, options.fps, priority),
                        NODE_NAME, argv)
    except (OSError, ViewerUnavailable) as err:
        print(f'[ERROR] {NODE_NAME}: cannot serve on port {options.port}: {err}',
              file=sys.stderr, flush=True)
        return 1


if __name__ == '__main__':
    sys.exit(main())
