"""
``motion.html`` of a floating-base run: the robot on its feet in a browser, its balance drawn.

The page is :mod:`biped_control.report.motion_html`'s (the same player, offline, one file)
with a `world` payload (:func:`world_payload`): per frame the torso's pose in the world (the
link bodies stay in the torso frame, as for the fixed base), the feet's boxes, and the marks
of the video (:mod:`biped_sim.floating.overlays`): the CoM, its foot on the floor, the
measured ZMP, the support polygon of the soles on the floor, each foot's contact force from
its centre of pressure, the push with its force while it acts. Its plot panels
(:func:`balance_panels`) are the CoM planned and measured and the ZMP along the axes they
move on, and the normal force per foot and their sum, with the cursor at the frame shown.
The phases on the slider are the video's (:func:`~biped_sim.floating.overlays.phase_labels`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from biped_control.config import LEGS, BipedConfig
from biped_control.report.motion_frames import (
    DEFAULT_FPS, MotionFrames, floating_view, frame_times, states_shown)
from biped_control.report.balance_marks import (
    COM_RGB, ZMP_RGB, marks_style, point_rows, push_payload)
from biped_control.report.motion_html import (
    HTML_FILE, feet_description, rounded, write_motion_html)
from biped_sim.floating import overlays
from biped_sim.floating.loop import FloatingResult, Push
from biped_sim.floating.report import floating_config, still_axes

__all__ = ['HTML_FILE', 'balance_panels', 'world_payload', 'write_floating_page']

_DECIMALS = 6                   # of the positions [m] in the page (1 um)


def _hex(rgb: Sequence[float]) -> str:
    return '#' + ''.join(f'{round(255 * c):02x}' for c in rgb)


#: The measured CoM's colour per axis in the plots: y the marks' CoM colour (the sway's).
_COM_AXIS_COLOURS = ('#1f77b4', _hex(COM_RGB), '#8c564b')


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    """Quaternions (..., 4) from MuJoCo's (w, x, y, z) to three.js's (x, y, z, w)."""
    return np.concatenate([wxyz[..., 1:], wxyz[..., :1]], axis=-1)


def world_payload(result: FloatingResult, shown: np.ndarray, marks: Sequence[Any],
                  support: Sequence[np.ndarray], config: BipedConfig) -> dict[str, Any]:
    """
    Return the page's `world`: the torso's pose, the feet and the marks of each frame.

    `shown` (F,) are the rows of `result` the frames show, `marks` their
    :class:`~biped_sim.floating.overlays.FrameOverlay` and `support` their support
    polygons (k, 2) [m]. Positions [m], forces [N], quaternions (x, y, z, w).
    """
    base = np.concatenate([result.qpos[shown, :3], _xyzw(result.qpos[shown, 3:7])], axis=1)
    pushes = [None if mark.push is None else push_payload(mark.push, mark.torso)
              for mark in marks]
    return {
        'base': np.round(base, _DECIMALS).tolist(), 'feet': feet_description(config.robot),
        'com': point_rows([m.com for m in marks]), 'zmp': point_rows([m.zmp for m in marks]),
        'forces': [np.round(m.forces, 3).tolist() for m in marks],
        'pressure_centres': [point_rows(m.pressure_centres) for m in marks],
        'support': [np.round(polygon, _DECIMALS).tolist() for polygon in support],
        'push': pushes, **marks_style(any(p is not None for p in pushes))}


def balance_panels(result: FloatingResult, shown: np.ndarray) -> list[dict[str, Any]]:
    """
    Return the page's plot panels: the CoM and ZMP [mm], the normal forces [N], per frame.

    The CoM (planned dashed, measured) less the planned start and the measured ZMP along
    the axes where they move (:func:`~biped_sim.floating.report.still_axes`: the sway's y,
    the squat's z), and each foot's normal force with their sum.
    """
    origin = result.com_ref[0]
    offsets = np.stack([result.com_ref - origin, result.com - origin], axis=1)
    zmp = np.stack([result.zmp, np.zeros_like(result.zmp)], axis=1)
    zmp[..., 2] = 0.0
    moving = [k for k in range(3) if k not in still_axes(offsets)]
    stepping = [k for k in range(2) if k not in still_axes(zmp)]
    dashes = {'planned': [4, 3], 'measured': []}
    series = []
    for k in moving or [1]:
        axis = 'xyz'[k]
        for row, kind in enumerate(('planned', 'measured')):
            series.append({'label': f'CoM {axis} {kind}', 'width': 1.2 if row == 0 else 2.2,
                           'colour': '#222222' if row == 0 else _COM_AXIS_COLOURS[k],
                           'dash': dashes[kind], 'values': rounded(1e3 * offsets[shown, row, k])})
    for k in stepping:
        series.append({'label': f'ZMP {"xy"[k]} measured', 'width': 1.6, 'dash': [],
                       'colour': _hex(ZMP_RGB),
                       'values': rounded(1e3 * result.zmp[shown, k])})
    normal = result.wrenches[shown, :, 2]
    forces = [{'label': f'{leg} foot', 'width': 1.6, 'dash': [], 'colour': colour,
               'values': rounded(normal[:, k])}
              for k, (leg, colour) in enumerate(zip(LEGS, ('#d9541a', '#0072bd')))]
    forces.append({'label': 'sum', 'width': 2.2, 'dash': [], 'colour': '#222222',
                   'values': rounded(normal.sum(axis=1))})
    return [{'title': 'CoM (from its planned start) and ZMP', 'unit': 'mm', 'series': series},
            {'title': 'normal contact force', 'unit': 'N', 'series': forces}]


def write_floating_page(path: Path, result: FloatingResult, config: BipedConfig, *,
                        push: Push | None = None,
                        fps: float = DEFAULT_FPS) -> dict[str, Any]:
    """Write `result`'s motion.html at `fps` to `path`; return the summary's section."""
    import mujoco

    from biped_control.floating.contact import support_polygon
    from biped_sim.render import scene_model

    config = floating_config(config)
    times = frame_times(float(result.t[0]), float(result.t[-1]), fps)
    shown = states_shown(result.t, times)
    model = scene_model(config)
    data = mujoco.MjData(model)
    sites = [model.site(f'{leg}_sole').id for leg in LEGS]
    soles, support = np.empty((len(shown), len(LEGS), 3)), []
    for k, row in enumerate(shown):
        data.qpos[:] = result.qpos[row]
        mujoco.mj_kinematics(model, data)
        soles[k] = data.site_xpos[sites]
        corners = overlays.sole_corners(model, data)
        touching = corners[corners[:, 2] < 1e-3]
        support.append(support_polygon(touching) if len(touching) >= 3 else np.zeros((0, 2)))
    marks = overlays.frame_overlays(result, shown, soles, push)
    frames = MotionFrames(fps=float(fps), t=times, state_index=shown,
                          q=result.qpos[shown, 7:],
                          phase=tuple(overlays.phase_labels(result, shown, push)))
    view = floating_view(config.robot, result.qpos[0])
    return write_motion_html(path, config.robot, frames, view,
                             panels=balance_panels(result, shown),
                             world=world_payload(result, shown, marks, support, config))
