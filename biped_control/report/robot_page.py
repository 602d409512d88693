"""
``motion.html`` of a robot from its URDF: its recorded run in 3-D, drawn from its joint frames.

The page and its player are the biped's (:mod:`.motion_page`, :func:`.motion_html.render_html`);
this gives them the robot's scene. One body per moving joint, in joint order, placed per
frame by Pinocchio's forward kinematics of the reduced URDF the bag holds (the plant's and the
controller's model); on each, the joint's axis as a short bar, a stick from its origin to each
child joint's origin (a joint without a child: to its link's centre of mass), or instead the
meshes of the links it moves (the URDF's files found on this machine, STL or OBJ, merged to
MESH_GRID, in the page), and the sticks from the fixed root to the first joints. A checker
floor lies under the run's lowest joint origin and the camera frames every joint origin of
the run, as the robot's video does (:mod:`biped_sim.any_robot_render`). The plots are each joint's
position (actual and desired) and its torque terms. Pure: Pinocchio, no MuJoCo.
"""

from __future__ import annotations

import base64
from pathlib import Path
from typing import Any

import numpy as np
import pinocchio as pin

from biped_control.any_robot.description import UrdfRobot
from biped_control.any_robot.meshes import read_mesh
from biped_control.any_robot.pinocchio_model import build_urdf_model
from biped_control.report.files import write_text_atomic
from biped_control.report.motion_frames import MotionFrames, MotionPlots, framing
from biped_control.report.motion_html import (
    SCENE_COLOURS, plots_payload, render_html, viewer_bundle)
from biped_control.report.quaternions import matrix_quaternions

#: The sticks' colour (rgb 0..1), as the robot's video draws them.
ROBOT_RGB = (0.93, 0.55, 0.2)
#: The meshes' colour (rgb 0..1), as the robot's video draws them.
MESH_RGB = (0.3, 0.7, 0.55)
#: m: a page's meshes merge vertices closer than this (their level of detail).
MESH_GRID = 1e-3
#: Side [mm] of the floor's checker squares: the robot's video's (robots of about a metre).
FLOOR_SQUARE_MM = 100
_STICK_RADIUS = 0.02        # stick radius / the robot's size (its joint origins' box diagonal)
_JOINT_SCALE = 1.6          # joint bar radius / stick radius
_SHORTEST = 1e-4            # m: a stick shorter than this is not drawn
_FRAMING_SAMPLES = 60       # frames of the run whose joint origins the camera frames
_DECIMALS = 5               # of the poses (m, quaternion components)


def _axes(model: pin.Model) -> list[np.ndarray]:
    """Each joint's axis (3,) in its own frame: the motion it allows, rotation or slide."""
    data = model.createData()
    q = pin.neutral(model)
    pin.computeJointJacobians(model, data, q)
    axes = []
    for j in range(1, model.njoints):
        column = pin.getJointJacobian(model, data, j, pin.LOCAL)[:, model.joints[j].idx_v]
        linear, angular = column[:3], column[3:]
        axes.append(angular if np.linalg.norm(angular) > 0.5 else linear)
    return axes


def _placements(model: pin.Model, qs: np.ndarray) -> np.ndarray:
    """Each frame's joint placements (F, n, 4, 4) in the world (the fixed root's frame)."""
    data = model.createData()
    out = np.empty((len(qs), model.njoints - 1, 4, 4))
    for k, q in enumerate(qs):
        pin.forwardKinematics(model, data, q)
        for j in range(1, model.njoints):
            out[k, j - 1] = data.oMi[j].homogeneous
    return out


def _page_meshes(robot: UrdfRobot, model: pin.Model) -> list[dict[str, Any]]:
    """
    Return the robot's meshes for the page: each on the body of the joint that moves it.

    ``body`` is the index of that joint's body (None: the fixed root), ``position`` and
    ``quaternion`` (x, y, z, w) the mesh's pose in that joint's frame, ``vertices`` [m] and
    ``faces`` little-endian float32 and uint32 in base64, merged to MESH_GRID. A file that
    cannot be read is left out (the video draws what MuJoCo reads).
    """
    meshes = []
    for mesh in robot.meshes:
        frame = model.frames[model.getFrameId(mesh.link)]
        scale = np.asarray(mesh.scale, dtype=float)
        try:
            vertices, faces = read_mesh(mesh.file, grid=MESH_GRID / float(np.abs(scale).min()))
        except (OSError, ValueError):
            continue
        placed = frame.placement * pin.SE3(pin.rpy.rpyToMatrix(*mesh.rpy), np.array(mesh.xyz))
        meshes.append({
            'body': int(frame.parentJoint) - 1 if frame.parentJoint > 0 else None,
            'position': np.round(placed.translation, 6).tolist(),
            'quaternion': np.round(matrix_quaternions(placed.rotation), 6).tolist(),
            'vertices': base64.b64encode((vertices * scale).astype('<f4').tobytes()).decode(),
            'faces': base64.b64encode(faces.astype('<u4').tobytes()).decode()})
    return meshes


def robot_scene(robot: UrdfRobot, qs: np.ndarray, *, reach: bool = False
                ) -> tuple[dict[str, Any], np.ndarray, Any]:
    """
    Return the page's scene of `robot`, its joint placements per frame and its camera.

    `qs` (F, n): the frames' joint positions; the floor and the camera take in every joint
    origin of the run, and with `reach` the box of the robot's reach around its root (the
    farthest joint origin's distance, above the floor: where a live run may take it).
    """
    model = build_urdf_model(robot)
    placements = _placements(model, qs)
    origins = placements[:, :, :3, 3].reshape(-1, 3)
    low, high = origins.min(axis=0), origins.max(axis=0)
    size = max(float(np.linalg.norm(high - low)), 0.05)
    radius = _STICK_RADIUS * size
    meshes = _page_meshes(robot, model)
    meshed = {mesh['body'] for mesh in meshes}
    links = []
    for j, axis in zip(range(1, model.njoints), _axes(model)):
        children = [c for c in range(1, model.njoints) if model.parents[c] == j]
        ends = [model.jointPlacements[c].translation for c in children]
        if not ends:
            ends = [model.inertias[j].lever]
        ends = [end.tolist() for end in ends if np.linalg.norm(end) > _SHORTEST]
        links.append({'name': f'joint_{j}', 'leg': 'robot', 'joint': model.names[j],
                      'segment': ends[0] if ends else None, 'extra': ends[1:],
                      'axis': axis.tolist(), 'toe': None, 'meshed': j - 1 in meshed})
    base = [[[0.0, 0.0, 0.0], model.jointPlacements[c].translation.tolist()]
            for c in range(1, model.njoints) if model.parents[c] == 0
            and np.linalg.norm(model.jointPlacements[c].translation) > _SHORTEST]
    picks = np.linspace(0, len(qs) - 1, min(len(qs), _FRAMING_SAMPLES)).astype(int)
    framed = [placements[picks, :, :3, 3].reshape(-1, 3), [[0.0, 0.0, 0.0]]]
    if reach:
        extent = float(np.linalg.norm(origins, axis=1).max())
        framed.append(np.array(np.meshgrid([-extent, extent], [-extent, extent],
                                           [min(low[2], 0.0), extent])).reshape(3, -1).T)
    view = framing(np.vstack(framed), margin=1.0)
    scene = {'links': links, 'meshes': meshes,
             'link_radius': radius, 'joint_radius': _JOINT_SCALE * radius,
             'toe_radius': radius, 'torso_half_size': None, 'base_segments': base,
             'colours': {**SCENE_COLOURS, 'robot': list(ROBOT_RGB), 'mesh': list(MESH_RGB)},
             'legend': [['robot', f'{robot.name or "robot"}: links'],
                        *([['mesh', 'meshes']] if robot.meshes else []), ['joint', 'joints']],
             'torso_opacity': 1.0,
             'floor': {'z': float(min(low[2], 0.0) - 2.0 * radius),
                       'square': FLOOR_SQUARE_MM * 1e-3,
                       'half_size': float(max(1.5 * size, 0.5))}}
    return scene, placements, view


def _pose_rows(placements: np.ndarray) -> np.ndarray:
    """Joint placements (F, n, 4, 4) as the page's poses (F, 7 n): position, quaternion."""
    flat = np.concatenate([placements[..., :3, 3], matrix_quaternions(placements[..., :3, :3])],
                          axis=-1)
    return np.round(flat.reshape(len(placements), -1), _DECIMALS)


def robot_payload(robot: UrdfRobot, frames: MotionFrames, plots: MotionPlots | None = None,
                  reach: bool = False) -> dict[str, Any]:
    """
    Return the page's data of `robot`'s run: the scene, the camera, the frames' poses.

    With `reach`, the camera also frames the robot's reach (:func:`robot_scene`).
    """
    scene, placements, view = robot_scene(robot, frames.q, reach=reach)
    phases = sorted(set(frames.phase))
    return {'bodies': [link['name'] for link in scene['links']],
            'joints': list(robot.joint_names), 'scene': scene,
            'camera': {'lookat': view.lookat.tolist(), 'position': view.position.tolist(),
                       'fovy': view.fovy},
            'fps': frames.fps, 't': np.round(frames.t, 6).tolist(),
            'phases': phases, 'phase': [phases.index(p) for p in frames.phase],
            'poses': _pose_rows(placements).tolist(),
            'plots': None if plots is None else plots_payload(frames, plots),
            'world': None}


class LiveRobot:
    """The live view of a robot from its URDF: its page, and each state's joint poses."""

    def __init__(self, robot: UrdfRobot) -> None:
        """Build `robot`'s Pinocchio model (the page's and the plant's)."""
        self.robot = robot
        self._model = build_urdf_model(robot)

    def payload(self, fps: float) -> dict[str, Any]:
        """
        Return the live page's data: the scene, one frame, ``live``.

        The robot is first drawn at the middle of its joints' ranges; the camera frames it
        there and its reach, where a run may take it.
        """
        middle = np.array([0.5 * (j.lower + j.upper) for j in self.robot.joints])
        frames = MotionFrames(fps=float(fps), t=np.zeros(1), state_index=np.zeros(1, dtype=int),
                              q=middle[None], phase=('live',))
        payload = robot_payload(self.robot, frames, reach=True)
        payload['live'] = {'fps': float(fps)}
        return payload

    def state(self, t: float, q: np.ndarray, received: int) -> dict[str, Any]:
        """Return the ``state`` of joints `q` (n,) [rad or m] at sim time `t`, with `q`."""
        return {'t': float(t), 'poses': _pose_rows(_placements(self._model, q[None]))[0].tolist(),
                'q': np.round(q, 6).tolist(), 'base': None, 'received': int(received)}


def write_robot_html(path: Path, robot: UrdfRobot, frames: MotionFrames,
                     plots: MotionPlots | None = None) -> dict[str, Any]:
    """Write the page of `robot`'s `frames` to `path` (atomically); return its section."""
    text = render_html(robot_payload(robot, frames, plots), viewer_bundle())
    write_text_atomic(Path(path), text)
    return {'file': Path(path).name, 'frames': len(frames), 'fps': frames.fps,
            'bytes': len(text.encode('utf-8')), 'plots': plots is not None,
            'viewer': 'MeshCat (three.js), embedded from the meshcat package'}
