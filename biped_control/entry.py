"""
The console scripts of the long-starting executables: Ctrl-C while they import ends quietly.

A node spends a second or more importing rclpy, Pinocchio and MuJoCo before its `main` can
take Ctrl-C as a request to stop; a Ctrl-C in that time would otherwise end it with a
KeyboardInterrupt traceback. Each entry here imports its module only when called, inside the
one handler, and returns 130 (interrupted) instead. This module imports nothing heavy, and
neither does the package's ``__init__``, so the window left is the interpreter's own start.
"""

from __future__ import annotations

import importlib

#: Exit status of a process interrupted by Ctrl-C (128 + SIGINT), as in cli.support.
_EXIT_INTERRUPTED = 130


def run_quietly(module: str) -> int:
    """Import `module` and return its ``main()``; Ctrl-C on the way is exit 130."""
    try:
        return importlib.import_module(module).main()
    except KeyboardInterrupt:
        return _EXIT_INTERRUPTED


def trajectory_planner() -> int:
    """Run `trajectory_planner`."""
    return run_quietly('biped_control.ros.planner_node')


def computed_torque_controller() -> int:
    """Run `computed_torque_controller`."""
    return run_quietly('biped_control.ros.controller_node')


def biped_launch() -> int:
    """Run `biped_launch`."""
    return run_quietly('biped_control.cli.launch')
