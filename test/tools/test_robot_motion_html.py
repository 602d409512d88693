"""
motion.html of a robot from its URDF: its run in 3-D from its own joint frames.

Truths: the page's joint poses (Pinocchio's forward kinematics of the reduced URDF) are
MuJoCo's body poses of the plant's model compiled from the same text, at every frame of a
UR5 run of the in-process closed loop; each joint carries its own axis (Pinocchio's motion
subspace against the URDF's `<axis>`, which MuJoCo compiles into `jnt_axis`); the page fetches
nothing; each of its meshes (from the URDF's STL files, merged to the page's grid) is where
MuJoCo's scene places the same file (every page vertex within 0.1 mm of one of MuJoCo's,
the page's poses being rounded to 1e-5) at every tenth frame; in a real headless Chromium
it draws the robot's meshes, names the robot in its legend, and the robot moves between two
moments of the page's clock.
"""

import base64
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from biped_control import load_config
from biped_control.any_robot import load_urdf
from biped_control.any_robot.motions import sweep
from biped_control.report.motion_frames import frame_times, states_shown
from biped_control.report.motion_frames import MotionFrames
from biped_control.report.motion_html import HTML_FILE, viewer_bundle
from biped_control.report.robot_page import MESH_RGB, write_robot_html
from biped_sim import run_closed_loop
from biped_sim.any_robot_mjcf import urdf_spec
from biped_sim.any_robot_render import scene_model
from helpers.browser import browse, page_data
from helpers.example_robots import EXAMPLES
from helpers.scene_meshes import drawn_vertices
from helpers.view_pixels import hue_pixels

FPS = 30.0
RUN_S = 2.0
WINDOW = (800, 600)


@pytest.fixture(scope='module')
def robot():
    return load_urdf(EXAMPLES[0].path)


@pytest.fixture(scope='module')
def frames(robot):
    result = run_closed_loop(sweep(robot, RUN_S), RUN_S, config=load_config(), robot=robot,
                             terms=False)
    times = frame_times(float(result.t[0]), float(result.t[-1]), FPS)
    index = states_shown(result.t, times)
    return MotionFrames(fps=FPS, t=times, state_index=index, q=result.q[index],
                        phase=('move',) * len(times))


@pytest.fixture(scope='module')
def page(robot, frames, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('robot_page') / HTML_FILE
    section = write_robot_html(path, robot, frames)
    assert section['frames'] == len(frames) and section['bytes'] == path.stat().st_size
    return path


def test_the_pages_joint_poses_are_mujocos_body_poses(robot, frames, page):
    payload = page_data(page)
    assert payload['joints'] == list(robot.joint_names)
    model = urdf_spec(robot).compile()
    data = mujoco.MjData(model)
    bodies = [model.jnt_bodyid[model.joint(name).id] for name in robot.joint_names]
    poses = np.asarray(payload['poses']).reshape(len(frames), len(bodies), 7)
    for k, q in enumerate(frames.q):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(poses[k, :, :3], data.xpos[bodies], atol=2e-5)
        rotations = Rotation.from_quat(poses[k, :, 3:]).as_matrix()
        np.testing.assert_allclose(rotations, data.xmat[bodies].reshape(-1, 3, 3), atol=2e-5)
    axes = np.array([link['axis'] for link in payload['scene']['links']])
    np.testing.assert_allclose(axes, model.jnt_axis[[model.joint(n).id
                                                     for n in robot.joint_names]], atol=1e-12)


def _decoded(text: str, kind: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(text), dtype=kind)


def test_the_pages_meshes_are_where_mujoco_draws_them(robot, frames, page):
    payload = page_data(page)
    meshes = payload['scene']['meshes']
    assert len(meshes) == len(robot.meshes) == 7
    scene = scene_model(robot, frames.q)
    data = mujoco.MjData(scene)
    poses = np.asarray(payload['poses']).reshape(len(frames), -1, 7)
    for k in range(0, len(frames), 10):
        data.qpos[:] = frames.q[k]
        mujoco.mj_kinematics(scene, data)
        for index, mesh in enumerate(meshes):
            drawn = drawn_vertices(scene, data, index)
            vertices = _decoded(mesh['vertices'], '<f4').reshape(-1, 3).astype(float)
            faces = _decoded(mesh['faces'], '<u4').reshape(-1, 3)
            assert faces.max() < len(vertices) and 0 < len(vertices) <= len(drawn)
            local = Rotation.from_quat(mesh['quaternion']).apply(vertices) + mesh['position']
            body = poses[k, mesh['body']] if mesh['body'] is not None else [0, 0, 0, 0, 0, 0, 1]
            world = Rotation.from_quat(body[3:]).apply(local) + body[:3]
            assert cKDTree(drawn).query(world)[0].max() < 1e-4, (k, index)


def test_the_page_fetches_nothing_and_names_the_robot(page, robot):
    text = page.read_text(encoding='utf-8')
    assert '<script src' not in text and '<link' not in text
    assert viewer_bundle() in text.replace('<\\/script', '</script')
    scene = page_data(page)['scene']
    assert scene['legend'][0] == ['robot', f'{robot.name}: links']
    assert scene['torso_half_size'] is None and scene['base_segments']


def test_chromium_draws_the_robot_and_it_moves(page, tmp_path):
    shots = []
    for budget in (300, 1500):
        shot = tmp_path / f'shot_{budget}.png'
        browse(page.as_uri(), tmp_path / f'profile_{budget}', budget, WINDOW, screenshot=shot)
        with Image.open(shot) as image:
            shots.append(np.asarray(image.convert('RGB')))
    assert 'ur5: links' in browse(page.as_uri(), tmp_path / 'profile_dom', 300, WINDOW)
    for shot in shots:
        assert hue_pixels(shot, MESH_RGB) > 2000, 'the robot is not drawn'
    view = slice(0, WINDOW[1] - 60)
    moved = np.abs(shots[0][view].astype(float) - shots[1][view]).sum(axis=-1) > 60.0
    assert moved.sum() > 500, 'the robot did not move between the screenshots'
