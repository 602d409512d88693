"""
`colcon build` installs the package in the layout that `ros2 run` and launch rely on.

The package is copied into a fresh workspace (tmp/src/biped_control) and built with the colcon
of this interpreter's environment. The checks follow setup.py: every console_scripts entry the
build declares must be an executable under install/biped_control/lib/biped_control/. The
modules the scripts point at are not imported here.
"""

from importlib import metadata
import os
from pathlib import Path
import shutil
import subprocess
import sys

from ament_index_python.packages import get_package_prefix, get_package_share_directory
import pytest

from helpers import REPO

PACKAGE = 'biped_control'
BUILD_TIMEOUT = 300  # s

# Not part of the package source: never copied into the workspace.
_IGNORE = shutil.ignore_patterns(
    '.git', '.venv', 'build', 'install', 'log', 'runs', '__pycache__', '*.egg-info',
    '.pytest_cache', '*.pyc')


def _colcon_command():
    """Return the argv prefix that runs the colcon of this interpreter's environment."""
    script = Path(sys.executable).parent / 'colcon'
    if script.is_file() and os.access(script, os.X_OK):
        return [str(script)]
    return [sys.executable, '-c', 'import sys; from colcon_core.command import main; '
            'sys.exit(main())']


@pytest.fixture(scope='module')
def install_prefix(tmp_path_factory):
    """Build the package with colcon in a temporary workspace; return its install prefix."""
    ws = tmp_path_factory.mktemp('colcon_ws')
    src = ws / 'src' / PACKAGE
    shutil.copytree(REPO, src, ignore=_IGNORE, symlinks=True)
    env = dict(os.environ)
    env['COLCON_HOME'] = str(ws / 'colcon_home')  # no user-wide colcon defaults
    for var in ('COLCON_DEFAULTS_FILE', 'COLCON_LOG_PATH'):
        env.pop(var, None)
    cmd = _colcon_command() + [
        '--log-base', str(ws / 'log'),
        'build',
        '--paths', str(src),
        '--build-base', str(ws / 'build'),
        '--install-base', str(ws / 'install'),
        '--event-handlers', 'console_direct+', 'console_start_end+',
    ]
    proc = subprocess.run(
        cmd, cwd=ws, env=env, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True, timeout=BUILD_TIMEOUT)
    assert proc.returncode == 0, (
        f'colcon build failed (exit {proc.returncode}):\n$ {" ".join(cmd)}\n{proc.stdout}')
    prefix = ws / 'install' / PACKAGE
    assert prefix.is_dir(), f'colcon build did not create {prefix}:\n{proc.stdout}'
    return prefix


def _installed_console_scripts(prefix):
    """Return {name: 'module:function'} from the installed package metadata."""
    site_dirs = list(prefix.glob('lib/python*/site-packages'))
    assert site_dirs, f'no lib/python*/site-packages under {prefix}'
    dists = [d for d in metadata.distributions(path=[str(p) for p in site_dirs])
             if d.metadata['Name'].replace('-', '_') == PACKAGE]
    assert len(dists) == 1, f'expected one installed {PACKAGE} distribution, got {len(dists)}'
    return {ep.name: ep.value for ep in dists[0].entry_points
            if ep.group == 'console_scripts'}


@pytest.mark.slow
def test_ament_index_marker(install_prefix):
    marker = install_prefix / 'share' / 'ament_index' / 'resource_index' / 'packages' / PACKAGE
    assert marker.is_file(), f'missing ament index marker {marker}'


@pytest.mark.slow
def test_share_files(install_prefix):
    share = install_prefix / 'share' / PACKAGE
    for relative in ('package.xml', 'config/biped.yaml', 'config/fastdds.xml'):
        assert (share / relative).is_file(), f'missing {share / relative}'
    for launch_file in sorted((REPO / 'launch').glob('*.py')):
        assert (share / 'launch' / launch_file.name).is_file(), f'{launch_file.name} not installed'


@pytest.mark.slow
def test_python_packages_installed(install_prefix):
    site_dirs = list(install_prefix.glob('lib/python*/site-packages'))
    for init in sorted(REPO.glob('*/__init__.py')):
        name = init.parent.name
        if name in ('test', 'bench', 'launch', 'tools'):
            continue
        assert any((site / name / '__init__.py').is_file() for site in site_dirs), (
            f'package {name} not installed under {install_prefix}')


@pytest.mark.slow
def test_console_scripts_installed(install_prefix):
    scripts = _installed_console_scripts(install_prefix)
    assert scripts, 'setup.py declares no console_scripts'
    lib = install_prefix / 'lib' / PACKAGE
    for name in sorted(scripts):
        path = lib / name
        assert path.is_file(), f'console script {name} not installed as {path}'
        assert os.access(path, os.X_OK), f'{path} is not executable'
        shebang = path.read_text().splitlines()[0]
        assert shebang.startswith('#!'), f'{path} has no shebang line'
        interpreter = shebang[2:].strip().split()[0]
        assert os.access(interpreter, os.X_OK), f'{path}: interpreter {interpreter} not found'


@pytest.mark.slow
def test_ros2_run_lookup(install_prefix, monkeypatch):
    # `ros2 run PKG EXE` runs <get_package_prefix(PKG)>/lib/PKG/EXE; launch's
    # FindPackageShare resolves get_package_share_directory(PKG).
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(install_prefix))
    assert Path(get_package_prefix(PACKAGE)) == install_prefix
    assert Path(get_package_share_directory(PACKAGE)) == install_prefix / 'share' / PACKAGE
    executables = sorted(p.name for p in (install_prefix / 'lib' / PACKAGE).iterdir()
                         if p.is_file() and os.access(p, os.X_OK))
    assert executables == sorted(_installed_console_scripts(install_prefix))


#: The executables of DESIGN.md section 2.
PIPELINE_EXECUTABLES = ('trajectory_planner', 'computed_torque_controller', 'mujoco_plant',
                        'bag_recorder', 'topic_echo', 'biped_launch')


@pytest.mark.slow
def test_pipeline_executables_installed(install_prefix):
    scripts = _installed_console_scripts(install_prefix)
    for name in PIPELINE_EXECUTABLES:
        assert name in scripts, f'{name} is not a console script'
        assert (install_prefix / 'lib' / PACKAGE / name).is_file()


@pytest.mark.slow
def test_installed_node_runs_from_the_install(install_prefix, tmp_path):
    """`ros2 run biped_control mujoco_plant` with a bad -p: it finds its installed share."""
    site = next(install_prefix.glob('lib/python*/site-packages'))
    env = dict(os.environ, AMENT_PREFIX_PATH=str(install_prefix), PYTHONPATH=str(site))
    proc = subprocess.run(
        [str(install_prefix / 'lib' / PACKAGE / 'mujoco_plant'), '--ros-args', '-p',
         'mode:=fast'], cwd=tmp_path, env=env, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "mode: must be one of lockstep, realtime, got 'fast'" in proc.stderr
