"""
``motion.html``: a recorded run replayed in 3-D in a browser, one self-contained file.

The page embeds MeshCat's viewer bundle (the `meshcat` wheel's ``viewer/dist/main.min.js``:
three.js, orbit controls and MeshCat's scene tree; the viewer Pinocchio's ``MeshcatVisualizer``
uses), the run as JSON and the player (:mod:`.motion_page`), so it works offline and from
``file://``. The robot is drawn from the one description: each link a cylinder of
``link_radius`` along its segment, a dark cylinder on each joint axis, a sphere on each toe,
the torso box see-through with its edges drawn (the hips sit inside it), over a floor of
FLOOR_SQUARE_MM checker squares at :func:`~.motion_frames.floor_height`, as the video has
them. Every frame places the ten link bodies (:func:`~.motion_frames.body_poses`, the MJCF's
bodies) in the torso frame as position + quaternion.

Given the run's :class:`~.motion_frames.MotionPlots`, a panel under the robot plots the joint
positions (desired and actual) of the chosen joint's leg and the torque terms of the chosen
joint over the run, with a cursor at the frame shown. The player's controls are described in
:mod:`.motion_page`. Pure Python: no rclpy, no MuJoCo; the viewer bundle is read from the
installed `meshcat` package without importing it (its Python side needs ZeroMQ and a server).
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from biped_control.config import LEGS, RobotDescription
from biped_control.report.balance_marks import marks_style
from biped_control.report.errors import ReportError
from biped_control.report.files import write_text_atomic
from biped_control.report.motion_frames import (
    CameraView, MotionFrames, MotionPlots, body_names, body_poses, floating_view, floor_height,
    workspace_view)
from biped_control.report.motion_page import PAGE, PLAYER
from biped_control.report.quaternions import matrix_quaternions
from biped_control.structure import (
    biped_structure, foot_structure, standing_height, torso_half_size)

HTML_FILE = 'motion.html'
#: The viewer bundle inside the `meshcat` package.
_BUNDLE = Path('viewer', 'dist', 'main.min.js')
#: Colours (rgb 0..1) of the legs, joints and torso: those of the MJCF's visual geoms.
LEG_RGB = {'right': (0.85, 0.33, 0.10), 'left': (0.00, 0.45, 0.74)}
_JOINT_RGB = (0.2, 0.2, 0.2)
_TORSO_RGB = (0.6, 0.6, 0.6)
_TORSO_OPACITY = 0.12
_EDGE_RGB = (0.3, 0.3, 0.3)      # the torso box's edges
#: Side [mm] of the floor's checker squares (as the video's), their colours (rgb 0..1).
FLOOR_SQUARE_MM = 10
_FLOOR_RGB = ((0.88, 0.88, 0.87), (0.68, 0.70, 0.75))
_FLOOR_HALF_SIZE = 0.3           # m, the floor drawn out to +-this
_JOINT_MARK_SCALE = 1.6          # joint cylinder radius / link radius (as the MJCF)
_TOE_SCALE = 1.5                 # toe sphere radius / link radius (as the MJCF)
_DECIMALS = 6                    # of the positions [m] and quaternions in the page (1 um)
_SIGNIFICANT = 6                 # significant digits of the plotted values
#: The scene's colours other than the links': joints, torso, its edges, the floor's squares.
SCENE_COLOURS = {'joint': list(_JOINT_RGB), 'torso': list(_TORSO_RGB), 'edge': list(_EDGE_RGB),
                 'floor': [list(c) for c in _FLOOR_RGB]}


class ViewerUnavailable(ReportError):
    """The MeshCat viewer bundle is not installed; the message says how to get it."""


def viewer_bundle() -> str:
    """Return the text of MeshCat's viewer bundle from the installed `meshcat` package."""
    spec = importlib.util.find_spec('meshcat')
    if spec is None or not spec.submodule_search_locations:
        raise ViewerUnavailable('no motion.html: the meshcat package is not installed '
                                '(pip install -r requirements.txt)')
    path = Path(next(iter(spec.submodule_search_locations)), _BUNDLE)
    try:
        return path.read_text(encoding='utf-8')
    except OSError as err:
        raise ViewerUnavailable(f'no motion.html: cannot read the viewer bundle {path} '
                                f'({err.strerror})') from err


def scene_description(description: RobotDescription,
                      floor_z: float | None = None) -> dict[str, Any]:
    """
    Return the robot's shapes for the page: per link its segment, axis, toe; the floor.

    The floor lies at `floor_z` [m] (a floating base's ground: 0), by default at
    :func:`~.motion_frames.floor_height` under the fixed robot.
    """
    radius = description.link_radius
    links = []
    for leg in biped_structure(description):
        for k, link in enumerate(leg.links):
            toe = leg.toe_placement[:3, 3] if k == len(leg.links) - 1 else None
            links.append({'name': link.body_name, 'leg': leg.leg, 'joint': link.joint_name,
                          'segment': link.segment.tolist(), 'axis': link.axis.tolist(),
                          'toe': None if toe is None else toe.tolist()})
    return {'links': links, 'link_radius': radius,
            'joint_radius': _JOINT_MARK_SCALE * radius, 'toe_radius': _TOE_SCALE * radius,
            'torso_half_size': torso_half_size(description).tolist(),
            'colours': {**{leg: list(rgb) for leg, rgb in LEG_RGB.items()}, **SCENE_COLOURS},
            'legend': [[leg, f'{leg} leg'] for leg in LEG_RGB],
            'torso_opacity': _TORSO_OPACITY,
            'floor': {'z': (floor_height(description, _TOE_SCALE * radius) if floor_z is None
                            else float(floor_z)),
                      'square': FLOOR_SQUARE_MM * 1e-3, 'half_size': _FLOOR_HALF_SIZE}}


def feet_description(description: RobotDescription) -> list[dict[str, Any]]:
    """
    Return each foot's box (a floating base's) in the frame of its leg's last link body.

    ``link`` is that body's index in joint order; ``position`` [m] the box's centre,
    ``quaternion`` (x, y, z, w) its axes and ``half_size`` [m] its half sides.
    """
    feet, first = [], 0
    for leg in biped_structure(description):
        foot = foot_structure(description, leg)
        centre = foot.placement[:3, :3] @ foot.com + foot.placement[:3, 3]
        feet.append({'leg': leg.leg, 'link': first + len(leg.links) - 1,
                     'position': centre.tolist(), 'half_size': foot.half_size.tolist(),
                     'quaternion': matrix_quaternions(foot.placement[:3, :3]).tolist()})
        first += len(leg.links)
    return feet


def _camera(view: CameraView) -> dict[str, Any]:
    return {'lookat': view.lookat.tolist(), 'position': view.position.tolist(),
            'fovy': view.fovy}


def rounded(values: np.ndarray) -> list:
    """`values` as nested lists of _SIGNIFICANT significant digits (NaN, Inf: None)."""
    def one(x: float) -> float | None:
        if not math.isfinite(x):
            return None
        return float(f'{x:.{_SIGNIFICANT}g}')
    return np.vectorize(one, otypes=[object])(np.asarray(values, dtype=float)).tolist()


def plots_payload(frames: MotionFrames, plots: MotionPlots) -> dict[str, Any]:
    """Return the plot panel's data: per frame q actual and desired [deg], terms [N m]."""
    return {'q': rounded(np.degrees(frames.q)), 'q_desired': rounded(np.degrees(
        plots.q_desired)), 'term_names': list(plots.term_names),
        'terms': {name: rounded(plots.terms[:, k]) for k, name in enumerate(plots.term_names)}}


def motion_payload(description: RobotDescription, frames: MotionFrames,
                   view: CameraView | None = None, plots: MotionPlots | None = None, *,
                   panels: list[dict[str, Any]] | None = None,
                   world: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Return the page's data: the scene, the camera, per frame its time, phase, link poses.

    ``poses[k]`` lists, for each body of :func:`~.motion_frames.body_names` in order, its
    position [m] and quaternion [x, y, z, w] in the torso frame (7 numbers per body);
    ``plots`` is :func:`plots_payload` of `plots`, or `panels` as they are (each a dict of
    ``title``, ``unit`` and ``series``: ``label``, ``values`` (F,), ``colour``, ``width``,
    ``dash``), or None without either. `world` (a floating base, see
    :func:`biped_sim.floating.page.world_payload`) places the torso per frame, adds the feet
    and carries the balance's marks; the floor is then the ground, z = 0.
    """
    poses = body_poses(description, frames.q)
    # Scalar-last quaternions [x, y, z, w], three.js's order.
    flat = np.concatenate([poses[..., :3, 3], matrix_quaternions(poses[..., :3, :3])], axis=-1)
    phases = sorted(set(frames.phase))
    return {'bodies': list(body_names(description)),
            'joints': list(description.joint_names),
            'scene': scene_description(description, None if world is None else 0.0),
            'camera': _camera(view or workspace_view(description)),
            'fps': frames.fps, 't': np.round(frames.t, 6).tolist(),
            'phases': phases, 'phase': [phases.index(p) for p in frames.phase],
            'poses': np.round(flat.reshape(len(frames), -1), _DECIMALS).tolist(),
            'plots': (plots_payload(frames, plots) if plots is not None else
                      None if panels is None else {'panels': panels}),
            'world': world}


def render_html(payload: dict[str, Any], bundle: str) -> str:
    """Return the page: the viewer bundle, the payload as JSON and the player, as one HTML."""
    data = json.dumps(payload, separators=(',', ':'), allow_nan=False)
    # Inside <script> only "</" could end the element early; JSON and the bundle allow "<\/".
    data, bundle = data.replace('</', '<\\/'), bundle.replace('</script', '<\\/script')
    return (PAGE.replace('@BUNDLE@', bundle, 1).replace('@DATA@', data, 1)
            .replace('@PLAYER@', PLAYER, 1))


def live_payload(description: RobotDescription, fps: float) -> dict[str, Any]:
    """
    Return the data of the live view's page: the robot's scene, one frame, ``live``.

    The page fetches the newest state (``state``, :func:`live_state`) `fps` times a second
    and draws it in that one frame. A floating base stands on the ground (z = 0) with its
    feet, framed as :func:`~.motion_frames.floating_view` frames it standing at q = 0, and
    the marks of its balance (:mod:`.balance_marks`) wait for the state's.
    """
    n = len(description.joint_names)
    frames = MotionFrames(fps=float(fps), t=np.zeros(1), state_index=np.zeros(1, dtype=int),
                          q=np.zeros((1, n)), phase=('live',))
    world, view = None, None
    if description.base == 'floating':
        height = standing_height(description)
        world = {'feet': feet_description(description),
                 'base': [[0.0, 0.0, height, 0.0, 0.0, 0.0, 1.0]],
                 'com': [[0.0, 0.0, height]], 'zmp': [None], 'support': [[]], 'push': [None],
                 'forces': [[[0.0, 0.0, 0.0]] * len(LEGS)],
                 'pressure_centres': [[None] * len(LEGS)], **marks_style(push=True)}
        view = floating_view(description, np.concatenate([[0.0, 0.0, height, 1.0, 0.0, 0.0,
                                                           0.0], np.zeros(n)]))
    payload = motion_payload(description, frames, view, world=world)
    payload['live'] = {'fps': float(fps)}
    return payload


def live_state(description: RobotDescription, t: float, q: np.ndarray,
               base: np.ndarray | None, received: int) -> dict[str, Any]:
    """
    Return the live view's ``state``: the link poses of joints `q` (n,) [rad] at sim time `t`.

    ``poses`` as :func:`motion_payload`'s frames have them, ``base`` the floating torso's
    position [m] and quaternion (x, y, z, w) (or None), ``received`` the states taken so far
    (one per page's request at most: the ones in between are dropped).
    """
    poses = body_poses(description, q)
    quat = matrix_quaternions(poses[:, :3, :3])
    flat = np.concatenate([poses[:, :3, 3], quat], axis=1).ravel()
    return {'t': float(t), 'poses': np.round(flat, _DECIMALS).tolist(),
            'base': None if base is None else np.round(base, _DECIMALS).tolist(),
            'received': int(received)}


def write_motion_html(path: Path, description: RobotDescription, frames: MotionFrames,
                      view: CameraView | None = None, plots: MotionPlots | None = None, *,
                      panels: list[dict[str, Any]] | None = None,
                      world: dict[str, Any] | None = None) -> dict[str, Any]:
    """
    Write the page of `frames` to `path` (atomically); return the report's section.

    The arguments are :func:`motion_payload`'s.
    """
    payload = motion_payload(description, frames, view, plots, panels=panels, world=world)
    text = render_html(payload, viewer_bundle())
    write_text_atomic(Path(path), text)
    return {'file': Path(path).name, 'frames': len(frames), 'fps': frames.fps,
            'bytes': len(text.encode('utf-8')),
            'plots': plots is not None or panels is not None,
            'viewer': 'MeshCat (three.js), embedded from the meshcat package'}
