"""
A URDF robot's meshes in its pictures: where Pinocchio puts its links, and nothing else changed.

UR5 and Talos's legs of example-robot-data (STL meshes; UR5's visuals are COLLADA, so its
collision STLs are drawn). Truths: the STL files read here with numpy (binary STL), placed
by Pinocchio's forward kinematics of the reduced URDF and the URDF's visual origins, against
MuJoCo's mesh vertices where its scene puts them (every vertex within 10 um of the file's,
both ways); the scene's bodies carry the plant model's masses and inertias exactly (the
meshes add none); and the rendered still shows the meshes' colour on a real share of it.
"""

from __future__ import annotations

import struct

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from scipy.spatial import cKDTree

from biped_control.any_robot.pinocchio_model import build_urdf_model
from biped_sim.any_robot_mjcf import urdf_spec
from biped_sim.any_robot_render import MESH_RGBA, RobotRenderer, scene_model
from biped_sim.render import RenderUnavailable
from helpers.example_robots import EXAMPLES
from helpers.scene_meshes import drawn_vertices
from helpers.view_pixels import hue_pixels

ROBOTS = [robot for robot in EXAMPLES if robot.name in ('ur5', 'talos_legs')]
PLACED = 1e-5               # m: MuJoCo keeps vertices in float32


def stl_vertices(path: str) -> np.ndarray:
    """Return the vertices (3 per triangle) of a binary STL file."""
    data = open(path, 'rb').read()
    count, = struct.unpack_from('<I', data, 80)
    assert len(data) == 84 + 50 * count, f'{path}: not a binary STL'
    rows = np.frombuffer(data, dtype=np.dtype([('normal', '<3f4'), ('v', '<3f4', (3,)),
                                               ('attr', '<u2')]), count=count, offset=84)
    return rows['v'].reshape(-1, 3).astype(float)


@pytest.fixture(scope='module', params=ROBOTS, ids=lambda robot: robot.name)
def robot(request):
    example = request.param
    from biped_control.any_robot import load_urdf
    loaded = load_urdf(example.path, joints=example.joints, hold=example.hold)
    assert loaded.meshes, loaded.notes
    return loaded


def test_each_mesh_is_where_pinocchio_puts_its_link(robot):
    rng = np.random.default_rng(3)
    q = np.array([rng.uniform(j.lower, j.upper) for j in robot.joints])
    scene = scene_model(robot, q[None])
    data = mujoco.MjData(scene)
    data.qpos[:] = q
    mujoco.mj_kinematics(scene, data)
    model = build_urdf_model(robot)
    pdata = model.createData()
    pin.framesForwardKinematics(model, pdata, q)
    for k, mesh in enumerate(robot.meshes):
        drawn = drawn_vertices(scene, data, k)
        link = pdata.oMf[model.getFrameId(mesh.link)]
        origin = pin.SE3(pin.rpy.rpyToMatrix(*mesh.rpy), np.array(mesh.xyz))
        placed = link * origin
        truth = stl_vertices(mesh.file) * np.array(mesh.scale) @ placed.rotation.T + \
            placed.translation
        assert cKDTree(truth).query(drawn)[0].max() < PLACED, mesh
        assert cKDTree(drawn).query(truth)[0].max() < PLACED, mesh


def test_the_meshes_add_no_mass_to_the_scene(robot):
    plain = urdf_spec(robot).compile()
    scene = scene_model(robot, np.zeros((1, len(robot.joints))))
    names = [plain.body(k).name for k in range(plain.nbody)]
    ids = [scene.body(name).id for name in names]
    np.testing.assert_array_equal(scene.body_mass[ids], plain.body_mass)
    np.testing.assert_array_equal(scene.body_inertia[ids], plain.body_inertia)


def test_the_still_shows_the_meshes(robot):
    q = np.array([0.5 * (j.lower + j.upper) for j in robot.joints])
    try:
        with RobotRenderer(robot, q[None], (480, 360)) as renderer:
            image = renderer.render(q)
    except RenderUnavailable as err:
        pytest.skip(str(err))
    assert hue_pixels(image, MESH_RGBA[:3]) > 0.02 * image.shape[0] * image.shape[1]
