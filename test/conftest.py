"""
Shared pytest setup for the biped_control tests.

The tests sit in one folder per kind, and each test gets its folder's marker (FOLDER_MARKERS),
so that ``pytest -m unit`` runs exactly test/unit.
"""

import os
import subprocess
from pathlib import Path

import pytest

# --- DDS isolation (keep at the top; runs before any test module imports rclpy) -------------
# DDS never leaves this machine, and each pytest run gets a domain of its own (1..101) so that
# runs side by side do not hear each other. `make test` sets these already; this covers a plain
# `pytest` run. Values set by the caller win.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
os.environ.setdefault('ROS_DOMAIN_ID', str(os.getpid() % 101 + 1))
# Under pytest-xdist (`make test` runs most tests on two workers) each worker's processes get
# a domain of their own, so that two pipelines with the same node names never meet.
if os.environ.get('PYTEST_XDIST_WORKER', '').startswith('gw'):
    _worker = int(os.environ['PYTEST_XDIST_WORKER'][2:])
    os.environ['ROS_DOMAIN_ID'] = str(
        (int(os.environ['ROS_DOMAIN_ID']) + 101 * (_worker + 1) - 1) % 232 + 1)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
# The probes of the tests use the pipeline's Fast DDS settings (as its nodes do, see
# biped_control.process.dds_profile.use_package_dds_profile).
os.environ.setdefault('FASTRTPS_DEFAULT_PROFILES_FILE', os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config', 'fastdds.xml'))


TEST_DIR = Path(__file__).resolve().parent
#: The folders of test/, each its tests' marker, and what belongs there.
FOLDER_MARKERS = {
    'unit': 'pure computation: no DDS, no process of the pipeline (test/unit)',
    'ros': 'real rclpy nodes and processes over DDS, launch, the ros2 CLI, faults (test/ros)',
    'floating': 'the floating base, pure or over DDS (test/floating)',
    'tools': 'the command-line tools, reports, figures, bench, lint, colcon install '
             '(test/tools)',
}


def pytest_configure(config):
    """Register the markers used by this test suite."""
    config.addinivalue_line('markers', 'slow: takes more than a few seconds (builds, long runs)')
    config.addinivalue_line('markers', 'linter: a static check of the sources (flake8, pep257)')
    config.addinivalue_line('markers', 'serial: holds wall-clock deadlines or rates that a test '
                            'running beside it on two cores would break: `make test` runs it '
                            'alone, after the others')
    for name, text in FOLDER_MARKERS.items():
        config.addinivalue_line('markers', f'{name}: {text}')


def pytest_collection_modifyitems(items):
    """Mark every test with the marker of its folder of test/ (test/unit/...: `unit`)."""
    for item in items:
        path = Path(item.path).resolve()
        if not path.is_relative_to(TEST_DIR):
            continue
        folder = path.relative_to(TEST_DIR).parts[0]
        if folder in FOLDER_MARKERS:
            item.add_marker(folder)


@pytest.fixture(scope='session')
def ros2_env(tmp_path_factory):
    """
    Give the environment of a sourced colcon install space of this package (the real `ros2`).

    Skips where the ROS 2 command-line tools are not installed. The ROS 2 daemon, which
    `ros2` starts on demand, is stopped when the session ends.
    """
    from helpers.ros2_cli import colcon_build, require_ros2, sourced_environment
    ros2 = require_ros2()
    env = sourced_environment(colcon_build(tmp_path_factory.mktemp('ros2_ws')))
    yield env
    subprocess.run([str(ros2), 'daemon', 'stop'], env=env, capture_output=True, timeout=30)
