"""
A robot from its URDF rendered offscreen by MuJoCo: the replay video of its run and a still.

The picture is the plant's model (:func:`biped_sim.any_robot_mjcf.urdf_spec` of the reduced
URDF the bag holds) drawn from its own geometry: the URDF's primitive shapes where it has
them, each link's meshes where their files are on this machine in a format MuJoCo reads
(:attr:`~biped_control.any_robot.description.UrdfRobot.meshes`, in green), every other link
drawn as a stick, a capsule from its origin to each child link's origin, and a sphere at
each joint that moves. A checker floor
of FLOOR_SQUARE_MM squares lies under the lowest link origin of the whole run and a camera
from above frames every link origin of the run, so each frame is drawn at one scale; the sim
time and the robot's name are written in the top-left corner. The added geoms neither
collide nor have mass: the plant's model, and every run, is unchanged.
:func:`write_robot_media` writes ``motion.mp4`` and ``robot.png`` for a report, and says in
one line when there is no OpenGL context to render with (as
:func:`biped_sim.render.write_motion_media` does for the paper's biped).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import mujoco
import numpy as np
from PIL import Image
from scipy.spatial.transform import Rotation

from biped_control.any_robot.description import UrdfRobot
from biped_control.report.files import write_atomic
from biped_control.report.motion_frames import MotionFrames, framing
from biped_control.report.robot_page import MESH_RGB
from biped_sim.any_robot_mjcf import urdf_spec
from biped_sim.render import (
    FLOOR_RGB, STILL_FILE, STILL_SIZE, VIDEO_FILE, VIDEO_SIZE, OffscreenRenderer,
    RenderUnavailable, gl_backend, write_video)

#: Side [mm] of the floor's checker squares: the pictures' scale (robots of about a metre).
FLOOR_SQUARE_MM = 100
LINK_RGBA = (0.93, 0.55, 0.2, 1.0)       # the sticks
MESH_RGBA = (*MESH_RGB, 1.0)             # the links' meshes, as motion.html draws them
JOINT_RGBA = (0.2, 0.45, 0.8, 1.0)       # the spheres at the moving joints
_STICK_RADIUS = 0.025            # stick radius / the robot's size (its origins' box diagonal)
_SHORTEST_STICK = 1e-4           # m: a child at its parent's origin gets no stick
_FRAMING_SAMPLES = 60            # frames of the run whose link origins the camera frames
_BACKDROP = ((1.0, 1.0, 1.0), (0.82, 0.85, 0.9))
_LEGEND_SIZE = 0.045             # legend text height / image height (the caption's)
_MAX_GEOMS = 2000


def _origins(model: mujoco.MjModel, qs: np.ndarray) -> np.ndarray:
    """Return every body origin (B, 3) [m, world] at each joint vector of `qs` (F, n)."""
    data = mujoco.MjData(model)
    points = []
    for q in qs:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        points.append(data.xpos[1:].copy())
    return np.vstack(points)


def _add_meshes(spec: mujoco.MjSpec, robot: UrdfRobot) -> set[str]:
    """Add the robot's meshes (:attr:`UrdfRobot.meshes`) to `spec`; return the links drawn so."""
    for k, mesh in enumerate(robot.meshes):
        spec.add_mesh(name=f'link_mesh_{k}', file=mesh.file, scale=list(mesh.scale),
                      inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
        w_last = Rotation.from_euler('xyz', mesh.rpy).as_quat()       # fixed axes: URDF's rpy
        spec.body(mesh.link).add_geom(
            type=mujoco.mjtGeom.mjGEOM_MESH, meshname=f'link_mesh_{k}', pos=list(mesh.xyz),
            quat=[w_last[3], *w_last[:3]], rgba=MESH_RGBA, contype=0, conaffinity=0,
            group=0, mass=0.0)
    return {mesh.link for mesh in robot.meshes}


def scene_model(robot: UrdfRobot, qs: np.ndarray) -> mujoco.MjModel:
    """
    Return the robot's model with its sticks, joint spheres, a floor and a backdrop added.

    `qs` (F, n): joint vectors of the run, whose lowest link origin the floor lies under.
    """
    plain = urdf_spec(robot).compile()
    origins = _origins(plain, qs)
    low, high = origins.min(axis=0), origins.max(axis=0)
    size = max(float(np.linalg.norm(high - low)), 0.05)
    radius = _STICK_RADIUS * size
    spec = urdf_spec(robot)
    meshed = _add_meshes(spec, robot)
    bodies = {plain.body(k).name: k for k in range(plain.nbody)}
    for name, k in bodies.items():
        if k == 0:
            continue
        parent = plain.body_parentid[k]
        offset = plain.body_pos[k]
        holder = spec.worldbody if parent == 0 else spec.body(plain.body(parent).name)
        if np.linalg.norm(offset) > _SHORTEST_STICK and plain.body(parent).name not in meshed:
            holder.add_geom(type=mujoco.mjtGeom.mjGEOM_CAPSULE, size=[radius, 0.0, 0.0],
                            fromto=[0.0, 0.0, 0.0, *offset], rgba=LINK_RGBA,
                            contype=0, conaffinity=0, group=0, mass=0.0)
        if plain.body_jntnum[k] > 0:
            spec.body(name).add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE,
                                     size=[1.6 * radius, 0.0, 0.0], rgba=JOINT_RGBA,
                                     contype=0, conaffinity=0, group=0, mass=0.0)
    spec.add_texture(name='backdrop', type=mujoco.mjtTexture.mjTEXTURE_SKYBOX,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT, rgb1=_BACKDROP[0],
                     rgb2=_BACKDROP[1], width=64, height=64)
    spec.add_texture(name='floor_checker', type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, rgb1=FLOOR_RGB[0],
                     rgb2=FLOOR_RGB[1], width=64, height=64)
    # A 2-D checker texture holds 2 x 2 squares, repeated every 2 / texrepeat m.
    material = spec.add_material(name='floor_checker', texuniform=True,
                                 texrepeat=[1000.0 / FLOOR_SQUARE_MM] * 2,
                                 reflectance=0.0, specular=0.0, rgba=[1.0, 1.0, 1.0, 1.0])
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = 'floor_checker'
    middle = 0.5 * (low + high)
    half = max(1.5 * size, 0.5)
    spec.worldbody.add_geom(name='floor', type=mujoco.mjtGeom.mjGEOM_PLANE,
                            size=[half, half, 0.01],
                            pos=[middle[0], middle[1], low[2] - 2.0 * radius],
                            material='floor_checker', contype=0, conaffinity=0, group=1,
                            mass=0.0)
    spec.worldbody.add_light(pos=[middle[0], middle[1], high[2] + 2.0 * size],
                             dir=[0.0, 0.0, -1.0], diffuse=[0.45] * 3, castshadow=True)
    return spec.compile()


class RobotRenderer(OffscreenRenderer):
    """
    Draws the robot at joint positions q (n,) into RGB images (height, width, 3) uint8.

    The scene of :func:`scene_model`, framed by the run's link origins; one GL context per
    renderer (:class:`biped_sim.render.OffscreenRenderer`).
    """

    def __init__(self, robot: UrdfRobot, qs: np.ndarray,
                 size: tuple[int, int] = VIDEO_SIZE) -> None:
        """Build the scene of `robot` framing the joint vectors `qs` (F, n) of its run."""
        model = scene_model(robot, qs)
        picks = qs[np.linspace(0, len(qs) - 1, min(len(qs), _FRAMING_SAMPLES)).astype(int)]
        self.name = robot.name or 'robot'
        legend = [(f'{self.name}: links', tuple(round(255 * c) for c in LINK_RGBA[:3])),
                  *([('meshes', tuple(round(255 * c) for c in MESH_RGBA[:3]))]
                    if robot.meshes else []),
                  ('joints', tuple(round(255 * c) for c in JOINT_RGBA[:3])),
                  (f'floor: {FLOOR_SQUARE_MM} mm squares',
                   tuple(round(255 * c) for c in FLOOR_RGB[1]))]
        super().__init__(model, size, framing(_origins(model, picks), margin=1.0), legend,
                         legend_size=_LEGEND_SIZE, max_geoms=_MAX_GEOMS)

    def render(self, q: np.ndarray) -> np.ndarray:
        """Return the image of the robot at `q` (n,) on the backdrop."""
        self.data.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        return self._read()

    def frame(self, frames: MotionFrames, k: int) -> np.ndarray:
        """Frame `k` of the replay: the state it shows and its sim time written on it."""
        return self.caption(self.render(frames.q[k]),
                            f't = {frames.t[k]:6.3f} s   {self.name}   {frames.phase[k]}')


def write_robot_media(out: Path, frames: MotionFrames, robot: UrdfRobot, *,
                      progress: bool = False,
                      log: Callable[[str], None] | None = None) -> dict[str, Any]:
    """
    Write VIDEO_FILE and STILL_FILE (the middle frame) into `out`; return their section.

    Without an OpenGL context nothing is written and the section says why in
    ``unavailable`` (also logged in one line).
    """
    out = Path(out)
    middle = len(frames) // 2
    try:
        with RobotRenderer(robot, frames.q, VIDEO_SIZE) as renderer:
            if log is not None:
                log(f'rendering {VIDEO_FILE} ({len(frames)} frames) and {STILL_FILE} of '
                    f'{renderer.name} offscreen (MUJOCO_GL={gl_backend()})')
            write_video(out / VIDEO_FILE, len(frames), frames.fps, renderer.size,
                        lambda k: renderer.frame(frames, k), progress=progress)
        with RobotRenderer(robot, frames.q, STILL_SIZE) as renderer:
            image = renderer.frame(frames, middle)
        write_atomic(out / STILL_FILE, lambda tmp: Image.fromarray(image).save(tmp, format='PNG'))
    except RenderUnavailable as err:
        if log is not None:
            log(f'no video or still: {err}')
        return {'unavailable': str(err)}
    return {'video': VIDEO_FILE, 'still': STILL_FILE, 'fps': frames.fps,
            'frames': len(frames), 'video_size_px': list(VIDEO_SIZE),
            'still_size_px': list(STILL_SIZE), 'still_time_s': float(frames.t[middle]),
            'floor_square_mm': FLOOR_SQUARE_MM,
            'sim_time_s': {'start': float(frames.t[0]), 'end': float(frames.t[-1])}}
