"""
The robot and its DH frames (the paper's Fig. 4), drawn from the one robot description.

``frames.png`` shows both legs in the torso frame at the zero pose and at the middle of the
paper's sweep, with every DH frame 0..5 of each leg as x, y, z arrows, the joint axes
J1..J5 (joint i turns about z_{i-1}) and the link lengths l1..l5 on the segments they
span. Every point comes from :class:`biped_control.kinematics.LegKinematics` built from the
same :class:`~biped_control.config.RobotDescription` as the Pinocchio model, the MJCF and
the URDF, so the figure shows the conventions of the design contract as the code has them.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import numpy as np

from biped_control.config import LEGS, RobotDescription
from biped_control.kinematics import LegKinematics

if TYPE_CHECKING:
    from matplotlib.figure import Figure

FRAMES_FIGURE = 'frames.png'
#: (width, height) [px] of ``frames.png``.
FRAMES_SIZE_PX = (1600, 820)
_DPI = 100
#: Colours of the x, y, z arrows of a frame (the usual RGB convention of rviz and Foxglove).
_AXIS_COLOURS = ('#d62728', '#2ca02c', '#1f77b4')
_LEG_COLOURS = {'right': '0.15', 'left': '0.55'}


def sweep_middle(description: RobotDescription) -> np.ndarray:
    """Joints (5,) [rad] at half the sweep: a rest-to-rest quintic is then at its middle."""
    return 0.5 * (description.lower_limits + description.upper_limits)


def _draw_pose(ax: Any, description: RobotDescription, q: np.ndarray, title: str) -> None:
    """Both legs at joint vector `q` (5,), their frames, joint axes and link lengths, in mm."""
    arrow = 0.16 * 1e3 * max(description.link_lengths)          # mm
    axis_half = 0.9 * arrow
    points = []
    for leg in LEGS:
        frames = LegKinematics(description, leg).link_frames(q, 'torso')
        origins = 1e3 * frames[:, :3, 3]
        points.append(origins)
        labelled = leg == 'right'
        ax.plot(*np.vstack([[0.0, 0.0, 0.0], origins]).T, color=_LEG_COLOURS[leg],
                linewidth=4.0 if labelled else 3.0, solid_capstyle='round',
                label=f'{leg} leg')
        for i, frame in enumerate(frames):
            for k in range(3):
                ax.quiver(*origins[i], *(arrow * frame[:3, k]), color=_AXIS_COLOURS[k],
                          linewidth=1.6, arrow_length_ratio=0.25)
            if labelled:
                ax.text(*(origins[i] + 0.25 * arrow * np.array([1.0, 0.0, 1.0])), f'{i}',
                        fontsize=9, color='0.3')
        for i in range(5):
            # Joint i+1 turns about z_i (the left leg's about -z_i: the same line).
            axis = frames[i, :3, 2]
            ends = np.array([origins[i] - axis_half * axis, origins[i] + axis_half * axis])
            ax.plot(*ends.T, color='#9467bd', linewidth=1.2, linestyle=(0, (3, 2)))
            if labelled:
                ax.text(*(origins[i] + 1.15 * axis_half * axis), f'J{i + 1}', fontsize=11,
                        color='#6a3d9a', fontweight='bold')
                middle = 0.5 * (origins[i] + origins[i + 1])
                ax.text(*middle, f'  l{i + 1}', fontsize=11, color='k')
    cloud = np.vstack([[0.0, 0.0, 0.0], *points])
    centre = 0.5 * (cloud.min(axis=0) + cloud.max(axis=0))
    half = 0.5 * float(np.max(cloud.max(axis=0) - cloud.min(axis=0))) + arrow
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0), zoom=1.2)
    ax.scatter([0.0], [0.0], [0.0], color='k', s=40, marker='s')
    ax.text(0.0, 0.0, 0.25 * arrow, 'torso middle', fontsize=10)
    ax.set_xlabel('x forward [mm]')
    ax.set_ylabel('y left [mm]')
    ax.set_zlabel('z up [mm]')
    ax.view_init(elev=18.0, azim=-58.0)
    ax.set_title(title, fontsize=13)


def frames_figure(description: RobotDescription) -> Figure:
    """Return the figure of both legs and their DH frames at the zero and mid-sweep poses."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(FRAMES_SIZE_PX[0] / _DPI, FRAMES_SIZE_PX[1] / _DPI), dpi=_DPI)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.16, top=0.92, wspace=0.0)
    fig.suptitle('The robot and its DH frames (paper Fig. 4): standard DH A_i = '
                 'Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i); joint Ji turns about z_(i−1)', fontsize=14)
    middle = sweep_middle(description)
    poses: Sequence[tuple[np.ndarray, str]] = (
        (np.zeros(5), 'zero pose q = 0: the leg hangs along −y0'),
        (middle, 'mid-sweep q = (' + ', '.join(f'{v:.1f}' for v in np.degrees(middle))
         + ')°'))
    for k, (q, title) in enumerate(poses):
        _draw_pose(fig.add_subplot(1, 2, k + 1, projection='3d'), description, q, title)
    lengths = ', '.join(f'l{i + 1} = {1e3 * v:g}' for i, v in enumerate(description.link_lengths))
    handles = [Line2D([], [], color=c, linewidth=2.5, label=f'{name} axis')
               for c, name in zip(_AXIS_COLOURS, 'xyz')]
    handles += [Line2D([], [], color='#9467bd', linestyle=(0, (3, 2)), label='joint axis Ji'),
                Line2D([], [], color=_LEG_COLOURS['right'], linewidth=4, label='right leg'),
                Line2D([], [], color=_LEG_COLOURS['left'], linewidth=3,
                       label='left leg (mirror image)')]
    fig.legend(handles=handles, loc='lower center', ncols=6, fontsize=11, frameon=False)
    fig.text(0.5, 0.05, 'Torso frame: x forward, y left, z up. Right leg DH frame 0: x0 '
             'forward, y0 up, z0 right; the left leg is its mirror image through the x–z '
             'plane (θ and α negated).\n'
             f'Link lengths [mm]: {lengths}. Frame numbers 0..5 at their origins (right leg).',
             ha='center', fontsize=11)
    return fig


def save_frames_figure(description: RobotDescription, path: Path) -> None:
    """Render :func:`frames_figure` of `description` to the PNG `path`."""
    frames_figure(description).savefig(path, dpi=_DPI, format='png')
