"""
A URDF's meshes for the pictures (:mod:`biped_control.any_robot.meshes`): found, chosen, kept.

A package tree made here holds the meshes: ``share/arm_pkg/meshes`` with an STL, an OBJ and
a COLLADA file, the URDF in ``share/arm_pkg/urdf``. Each way a URDF names a file resolves to
it (``package://`` through AMENT_PREFIX_PATH, ROS_PACKAGE_PATH or the folders that hold the
URDF; ``file://``; absolute; relative to the URDF), a link whose visual MuJoCo cannot read
is drawn with its collision mesh, what is not found is said in one note, the models' text
has no mesh, and the text a bag carries (``described_urdf``) gives back the same robot and
the same meshes.
"""

from __future__ import annotations

import struct
from pathlib import Path

import pytest

from biped_control.any_robot import parse_urdf
from biped_control.any_robot.description import load_urdf
from biped_control.any_robot.meshes import resolve

TRIANGLE = ((0.0, 0.0, 0.0), (0.1, 0.0, 0.0), (0.0, 0.1, 0.0))


def write_stl(path: Path) -> None:
    """Write a binary STL of one triangle."""
    path.parent.mkdir(parents=True, exist_ok=True)
    body = struct.pack('<3f', 0.0, 0.0, 1.0) + b''.join(struct.pack('<3f', *v) for v in TRIANGLE)
    path.write_bytes(b'\0' * 80 + struct.pack('<I', 1) + body + b'\0\0')


def inertial(mass: float = 1.0) -> str:
    return (f'<inertial><mass value="{mass}"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
            'ixy="0" ixz="0" iyz="0"/></inertial>')


def mesh(tag: str, filename: str, xyz: str = '0 0 0', rpy: str = '0 0 0',
         scale: str | None = None) -> str:
    scaled = f' scale="{scale}"' if scale else ''
    return (f'<{tag}><origin xyz="{xyz}" rpy="{rpy}"/><geometry><mesh filename="{filename}"'
            f'{scaled}/></geometry></{tag}>')


def arm(upper: str, lower: str) -> str:
    """Return a two-link arm whose links carry the `upper` and `lower` visual/collision XML."""
    limit = '<limit lower="-2" upper="2" effort="10" velocity="3"/>'
    return ('<robot name="arm"><link name="base"/>'
            f'<link name="upper">{inertial()}{upper}</link>'
            f'<link name="lower">{inertial(0.5)}{lower}</link>'
            '<joint name="shoulder" type="revolute"><parent link="base"/><child link="upper"/>'
            f'<axis xyz="0 1 0"/>{limit}</joint>'
            '<joint name="elbow" type="revolute"><parent link="upper"/><child link="lower"/>'
            f'<origin xyz="0 0 -0.4"/><axis xyz="0 1 0"/>{limit}</joint></robot>')


@pytest.fixture
def package(tmp_path, monkeypatch) -> Path:
    """Make a package `arm_pkg` under ``tmp/share`` with its meshes; unset the ROS paths."""
    monkeypatch.delenv('AMENT_PREFIX_PATH', raising=False)
    monkeypatch.delenv('ROS_PACKAGE_PATH', raising=False)
    root = tmp_path / 'share' / 'arm_pkg'
    write_stl(root / 'meshes' / 'upper.stl')
    write_stl(root / 'meshes' / 'lower_collision.stl')
    (root / 'meshes' / 'lower.obj').write_text('v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nf 1 2 3\n')
    (root / 'meshes' / 'lower.dae').write_text('<COLLADA/>')
    (root / 'urdf').mkdir()
    return root


def test_every_way_a_urdf_names_a_file_finds_it(package, monkeypatch):
    stl = package / 'meshes' / 'upper.stl'
    urdf_dir = package / 'urdf'
    assert resolve('package://arm_pkg/meshes/upper.stl', urdf_dir) == stl   # holds the URDF
    assert resolve('package://arm_pkg/meshes/upper.stl', None) is None
    monkeypatch.setenv('AMENT_PREFIX_PATH', str(package.parent.parent))
    assert resolve('package://arm_pkg/meshes/upper.stl', None) == stl
    monkeypatch.delenv('AMENT_PREFIX_PATH')
    monkeypatch.setenv('ROS_PACKAGE_PATH', str(package.parent))
    assert resolve('package://arm_pkg/meshes/upper.stl', None) == stl
    assert resolve(stl.as_uri(), None) == stl
    assert resolve(str(stl), None) == stl
    assert resolve('../meshes/upper.stl', urdf_dir) == stl
    assert resolve('../meshes/upper.stl', None) is None
    assert resolve('package://arm_pkg/meshes/none.stl', urdf_dir) is None


def test_each_link_gets_the_meshes_mujoco_reads_and_the_rest_is_one_note(package):
    text = arm(mesh('visual', 'package://arm_pkg/meshes/upper.stl', '0 0 -0.2', '0 1.5 0',
                    '0.001 0.001 0.001'),
               mesh('visual', 'package://arm_pkg/meshes/lower.dae')
               + mesh('collision', '../meshes/lower_collision.stl', '0.01 0 0'))
    (package / 'urdf' / 'arm.urdf').write_text(text)
    robot = load_urdf(package / 'urdf' / 'arm.urdf')
    assert [(m.link, Path(m.file).name) for m in robot.meshes] == [
        ('upper', 'upper.stl'), ('lower', 'lower_collision.stl')]
    upper, lower = robot.meshes
    assert upper.xyz == (0.0, 0.0, -0.2) and upper.rpy == (0.0, 1.5, 0.0)
    assert upper.scale == (0.001, 0.001, 0.001) and lower.xyz == (0.01, 0.0, 0.0)
    assert lower.scale == (1.0, 1.0, 1.0)
    note, = [n for n in robot.notes if n.startswith('meshes:')]
    assert note == ('meshes: 0 visual(s) not found on this machine, 1 in a format MuJoCo does '
                    'not read (it reads .stl, .obj, .msh): 1 link(s) drawn with their '
                    'collision meshes instead, 0 without meshes')
    assert '<mesh' not in robot.urdf                # the models' text: inertias only


def test_a_mesh_not_on_this_machine_is_said_and_the_robot_still_runs(package):
    text = arm(mesh('visual', 'package://other_pkg/upper.stl'),
               mesh('visual', 'package://arm_pkg/meshes/lower.obj'))
    robot = parse_urdf(text)                        # a topic's text: no folder
    assert [Path(m.file).name for m in robot.meshes] == []
    robot = parse_urdf(text, base=package / 'urdf')
    assert [Path(m.file).name for m in robot.meshes] == ['lower.obj']
    assert any(n.startswith('meshes: 1 visual(s) not found on this machine, 0 in a format')
               and n.endswith('0 link(s) drawn with their collision meshes instead, 1 without '
                              'meshes') for n in robot.notes), robot.notes
    assert robot.joint_names == ('shoulder', 'elbow')


def test_the_text_a_bag_carries_gives_back_the_same_robot_and_meshes(package):
    text = arm(mesh('visual', 'package://arm_pkg/meshes/upper.stl', '0 0 -0.2', '0.1 0.2 0.3',
                    '2 2 2'),
               mesh('collision', 'package://arm_pkg/meshes/lower_collision.stl'))
    robot = parse_urdf(text, base=package / 'urdf')
    assert len(robot.meshes) == 1                   # a collision mesh only where a visual fails
    again = parse_urdf(robot.described_urdf, source='a bag')
    assert again.meshes == robot.meshes and again.urdf == robot.urdf
    assert again.joints == robot.joints
    assert (package / 'meshes' / 'upper.stl').as_uri() in robot.described_urdf
