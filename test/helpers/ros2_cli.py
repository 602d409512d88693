"""
The real ROS 2 command-line tools over a colcon install space of this package, for tests.

`make test` installs ros2cli, launch and launch_ros from their Jazzy sources into .venv where
those sources sit beside the checkout (Makefile, ``ROS2_TOOLS``). :func:`colcon_build`
builds this package with colcon into a temporary workspace and returns the environment of
its sourced ``install/setup.sh``, in which ``ros2 run biped_control ...``, ``ros2 topic``,
``ros2 param`` and ``ros2 launch biped_control biped.launch.py`` behave as in a full ROS
install. Without the tools the tests that need them skip, saying why.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from helpers import REPO

PACKAGE = 'biped_control'
BUILD_TIMEOUT = 300  # s

# Not part of the package source: never copied into the workspace.
_IGNORE = shutil.ignore_patterns(
    '.git', '.venv', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
    '.pytest_cache', '*.pyc')


def ros2_executable() -> Path | None:
    """Return this environment's `ros2` script, or None where the tools are not installed."""
    script = Path(sys.executable).parent / 'ros2'
    return script if script.is_file() and os.access(script, os.X_OK) else None


def require_ros2() -> Path:
    """Return the `ros2` script, or skip the test with the reason."""
    script = ros2_executable()
    if script is None:
        pytest.skip('the real ROS 2 command-line tools are not installed in this environment '
                    '(make test installs them from ../shared/ros2-jazzy-tools where present)')
    return script


def colcon_build(workspace: Path) -> Path:
    """Copy the package into `workspace`/src, build it with colcon; return the install base."""
    src = workspace / 'src' / PACKAGE
    shutil.copytree(REPO, src, ignore=_IGNORE, symlinks=True)
    env = dict(os.environ, COLCON_HOME=str(workspace / 'colcon_home'))
    for var in ('COLCON_DEFAULTS_FILE', 'COLCON_LOG_PATH'):
        env.pop(var, None)
    colcon = Path(sys.executable).parent / 'colcon'
    cmd = [str(colcon), '--log-base', str(workspace / 'log'), 'build', '--paths', str(src),
           '--build-base', str(workspace / 'build'), '--install-base',
           str(workspace / 'install')]
    proc = subprocess.run(cmd, cwd=workspace, env=env, stdin=subprocess.DEVNULL,
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                          timeout=BUILD_TIMEOUT)
    assert proc.returncode == 0, f'colcon build failed:\n{proc.stdout}'
    return workspace / 'install'


def sourced_environment(install: Path) -> dict[str, str]:
    """Return the environment after ``. install/setup.sh``, this venv's bin first on PATH."""
    env = dict(os.environ, PATH=f'{Path(sys.executable).parent}{os.pathsep}'
               f'{os.environ.get("PATH", "")}')
    out = subprocess.run(['sh', '-c', f'. "{install}/setup.sh" && env -0'], env=env,
                         capture_output=True, check=True, timeout=60).stdout
    return dict(item.split('=', 1) for item in out.decode().split('\0') if '=' in item)
