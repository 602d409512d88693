"""
Recording a real floating-base pipeline run for the tests that read its bag.

`biped_launch -p base:=floating --record` starts the planner, the whole-body controller, the
MuJoCo plant and the recorder as processes over Fast DDS, in the test run's own domain
(conftest.py), and stops them when the run's sim time is up.
"""

from __future__ import annotations

import dataclasses
import signal
import subprocess
from pathlib import Path

import pytest

from biped_control.config import RobotDescription, load_config
from helpers.ros_harness import NodeProcess

LAUNCH_TIMEOUT = 120.0    # s (wall) for a recorded run to finish


def floating_description() -> RobotDescription:
    """Return the installed configuration's robot on the floating base."""
    return dataclasses.replace(load_config().robot, base='floating')


def record_floating_run(root: Path, duration: float, overrides: list[str]) -> Path:
    """
    Record the floating pipeline for `duration` s of sim time into ``root / 'bag'``.

    `overrides`: the launcher's ``-p`` rules besides ``base:=floating`` (``'motion:=sway'``).
    Fails the test, with the launcher's output, when the run does not finish within
    LAUNCH_TIMEOUT or ends without a closed bag. Returns the bag directory.
    """
    bag = root / 'bag'
    rules = ['base:=floating', *overrides]
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(duration), '--record', str(bag),
                          *[arg for rule in rules for arg in ('-p', rule)]],
                         root / 'launch.log')
    try:
        launch.proc.wait(LAUNCH_TIMEOUT)
    except subprocess.TimeoutExpired:
        launch.stop(signal.SIGINT, grace=15.0)   # the launcher stops its nodes cleanly
        pytest.fail(f'the floating pipeline did not finish {duration} s within '
                    f'{LAUNCH_TIMEOUT:g} s; its output:\n{launch.log()[-6000:]}')
    code = launch.stop()
    if code != 0 or not (bag / 'metadata.yaml').is_file():
        pytest.fail(f'biped_launch --record of the floating base failed (exit code {code}); '
                    f'its output:\n{launch.log()[-6000:]}')
    return bag
