"""
The pure computation stays free of rclpy, so it runs without a ROS context or a DDS stack.

The truth is the interpreter's own `sys.modules`: a fresh process imports each module of the
pure core in turn, and rclpy must not have been loaded by any of them.
"""

import ast
import subprocess
import sys
from pathlib import Path

from helpers import REPO

PURE = [
    'biped_control.config', 'biped_control.kinematics', 'biped_control.structure',
    'biped_control.model', 'biped_control.urdf', 'biped_control.ik', 'biped_control.robot',
    'biped_control.lagrange_euler', 'biped_control.trajectory', 'biped_control.cartesian',
    'biped_control.robot_frames', 'biped_control.any_robot.selection',
    'biped_control.control', 'biped_control.plan_requests', 'biped_control.trajectory_tolerances',
    'biped_control.ros.controller_step', 'biped_control.ros.messages',
    'biped_control.ros.serialized', 'biped_control.workspace', 'biped_control.scenarios',
    'biped_control.contracts.topics', 'biped_control.bag.analysis', 'biped_control.report.build',
    'biped_control.report.errors', 'biped_control.report.figures', 'biped_control.report.files',
    'biped_control.report.markdown', 'biped_control.report.parameters',
    'biped_control.report.run_info', 'biped_control.report.static_torques',
    'biped_control.report.workspace_section', 'biped_control.report.motion_frames',
    'biped_control.report.motion_html', 'biped_control.floating.contact',
    'biped_control.floating.free_joint',
    'biped_control.process.scheduling', 'biped_control.process.graceful_stop',
    'biped_control.process.collector',
    'biped_sim.mjcf', 'biped_sim.plant', 'biped_sim.closed_loop', 'biped_sim.study.discussion',
    'biped_sim.render', 'biped_control.floating.wholebody', 'biped_control.floating.motions',
    'biped_sim.floating.loop', 'biped_sim.floating.push_recovery', 'biped_sim.floating.report',
    'biped_sim.study.spec', 'biped_sim.study.trials',
    'biped_sim.study.results', 'biped_sim.study.figures', 'biped_sim.study.summary',
    'biped_sim.floating.plant', 'biped_control.ros.floating.messages',
    'biped_control.ros.floating.motion_plan', 'biped_control.ros.floating.controller_step',
]

_SCRIPT = '''
import importlib, sys
for name in sys.argv[1:]:
    importlib.import_module(name)
    if 'rclpy' in sys.modules:
        print(name)
        break
'''


def test_pure_modules_do_not_import_rclpy():
    result = subprocess.run([sys.executable, '-c', _SCRIPT, *PURE], capture_output=True,
                            text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == '', f'{result.stdout.strip()} imports rclpy'


_LOADED = '''
import importlib, sys
importlib.import_module(sys.argv[1])
print(' '.join(name for name in sys.argv[2:] if name in sys.modules))
'''


def test_the_echo_tool_loads_neither_pinocchio_nor_mujoco():
    # A wire-format user (topic_echo, bag tools) must start without the dynamics stack.
    result = subprocess.run(
        [sys.executable, '-c', _LOADED, 'biped_control.cli.topic_echo', 'pinocchio', 'mujoco',
         'biped_sim'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == ''


def _imported_modules(path: Path) -> set[str]:
    """Every module name an `import` or `from ... import` in `path` names (absolute)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names.add(node.module)
    return names


def test_no_module_of_biped_control_imports_biped_sim_or_mujoco():
    # The arrow points one way: the simulation builds on the control package, never back.
    package = REPO / 'biped_control'
    offenders = {str(path.relative_to(package)): sorted(
        name for name in _imported_modules(path) if name.split('.')[0] in ('biped_sim', 'mujoco'))
        for path in package.rglob('*.py')}
    assert {path: names for path, names in offenders.items() if names} == {}
