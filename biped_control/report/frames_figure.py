"""
The robot and its DH frames (the paper's Fig. 4), drawn from the one robot description.

``frames.png`` shows both legs in the torso frame at the zero pose and at the middle of the
paper's sweep, with every DH frame 0..5 of each leg as x, y, z arrows, the joint axes
J1..J5 (joint i turns about z_{i-1}) and the link lengths l1..l5 on the segments they
span. Every point comes from :class:`biped_control.kinematics.LegKinematics` built from the
same :class:`~biped_control.config.RobotDescription` as the Pinocchio model, the MJCF and
the URDF, so the figure shows the conventions of the design contract as the code has them.

The right leg's labels (frame i with the joint about its z, "0 · J1" ... "4 · J5", "5 toe";
l1..l5 on the segments) sit away from the drawing on thin leader lines, each where it covers
no other label and no point of the legs (:func:`place_labels`): frames 1 to 3 lie within
2 cm of one another, and labels written on the points overlapped there. Their size is
chosen to stay readable with the figure scaled to the README's width.
"""

from __future__ import annotations

from dataclasses import dataclass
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
_JOINT_COLOUR = '#6a3d9a'
_LABEL_PT = 14                   # label size [pt]: >= 8 px at the README's 900 px width
_LABEL_PAD_PX = 3.0              # clear space around each label
#: Leader lengths [px] and directions [deg] tried for a label, nearest first.
_LEADER_PX = (38.0, 60.0, 85.0, 115.0)
_DIRECTIONS_DEG = tuple(range(0, 360, 20))


@dataclass(frozen=True)
class Label:
    """A label of `text` for the point `anchor` (3,) [mm, torso frame], in `colour`."""

    anchor: np.ndarray
    text: str
    colour: str


def sweep_middle(description: RobotDescription) -> np.ndarray:
    """Joints (5,) [rad] at half the sweep: a rest-to-rest quintic is then at its middle."""
    return 0.5 * (description.lower_limits + description.upper_limits)


def _boxes_overlap(a: np.ndarray, b: np.ndarray) -> bool:
    """Whether boxes (x0, y0, x1, y1) [px] `a` and `b` overlap."""
    return bool(a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3])


def place_labels(anchors: np.ndarray, sizes: np.ndarray, obstacles: np.ndarray,
                 bounds: np.ndarray) -> np.ndarray:
    """
    Choose label centres (L, 2) [px] for anchors (L, 2) [px] with boxes (L, 2) [px] (w, h).

    Each label in turn takes the nearest place, over _LEADER_PX and _DIRECTIONS_DEG from its
    anchor (outwards from the middle of the drawing first), whose box overlaps no label
    placed before it and holds no point of `obstacles` (P, 2) [px] (the drawing), inside
    `bounds` (x0, y0, x1, y1) [px]; where none is free, the one of fewest overlaps.
    """
    middle = obstacles.mean(axis=0) if len(obstacles) else anchors.mean(axis=0)
    placed: list[np.ndarray] = []
    centres = np.empty_like(anchors, dtype=float)
    for k, (anchor, size) in enumerate(zip(anchors, sizes)):
        out = np.degrees(np.arctan2(*(anchor - middle)[::-1]))
        turns = sorted(_DIRECTIONS_DEG, key=lambda a: abs((a - out + 180.0) % 360.0 - 180.0))
        best, best_cost = None, None
        for rank, (length, angle) in enumerate((r, a) for r in _LEADER_PX for a in turns):
            theta = np.radians(angle)
            centre = anchor + length * np.array([np.cos(theta), np.sin(theta)])
            box = np.concatenate([centre - 0.5 * size, centre + 0.5 * size])
            inside = box[0] >= bounds[0] and box[1] >= bounds[1] and \
                box[2] <= bounds[2] and box[3] <= bounds[3]
            hits = sum(_boxes_overlap(box, other) for other in placed)
            covered = int(np.sum(np.all((obstacles >= box[:2]) & (obstacles <= box[2:]),
                                        axis=1)))
            cost = (not inside, hits, covered, rank)
            if best_cost is None or cost < best_cost:
                best, best_cost = (centre, box), cost
            if cost[:3] == (False, 0, 0):
                break
        centres[k] = best[0]
        placed.append(best[1])
    return centres


def _pose_labels(frames: np.ndarray) -> list[Label]:
    """Return the right leg's labels at DH frames (6, 4, 4) [mm]: frame and joint, link lengths."""
    origins = frames[:, :3, 3]
    labels = [Label(origins[i], f'{i} · J{i + 1}' if i < 5 else '5 toe', _JOINT_COLOUR)
              for i in range(6)]
    labels += [Label(0.5 * (origins[i] + origins[i + 1]), f'l{i + 1}', 'k') for i in range(5)]
    return labels


def _text_size(label: Label) -> tuple[float, float]:
    """Return the (width, height) [px] a label takes, with a margin of _LABEL_PAD_PX."""
    from matplotlib.font_manager import FontProperties
    from matplotlib.textpath import TextToPath

    bold = 'bold' if label.colour == _JOINT_COLOUR else 'normal'
    width, height, _ = TextToPath().get_text_width_height_descent(
        label.text, FontProperties(size=_LABEL_PT, weight=bold), ismath=False)
    points = _DPI / 72.0
    return width * points + 2 * _LABEL_PAD_PX, 1.3 * height * points + 2 * _LABEL_PAD_PX


def _annotate(ax: Any, fig: Figure, labels: Sequence[Label], drawn: np.ndarray) -> None:
    """Write `labels` on the 3-D axes `ax` on leader lines, clear of `drawn` (P, 3) [mm]."""
    from mpl_toolkits.mplot3d import proj3d

    fig.draw_without_rendering()            # the axes' projection as it will be drawn

    def to_pixels(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x, y, _ = proj3d.proj_transform(*np.asarray(points, dtype=float).T, ax.get_proj())
        data = np.column_stack([x, y])
        return data, ax.transData.transform(data)

    data, anchors = to_pixels(np.array([label.anchor for label in labels]))
    _, obstacles = to_pixels(drawn)
    sizes = np.array([_text_size(label) for label in labels])
    centres = place_labels(anchors, sizes, obstacles, np.asarray(ax.bbox.extents))
    for label, point, anchor, centre in zip(labels, data, anchors, centres):
        ax.annotate(label.text, xy=point, xycoords='data', xytext=centre - anchor,
                    textcoords='offset pixels', ha='center', va='center',
                    fontsize=_LABEL_PT, color=label.colour,
                    fontweight='bold' if label.colour == _JOINT_COLOUR else 'normal',
                    arrowprops={'arrowstyle': '-', 'color': '0.3', 'linewidth': 1.3,
                                'shrinkA': 0.0, 'shrinkB': 2.0})


def _draw_pose(ax: Any, description: RobotDescription, q: np.ndarray,
               title: str) -> tuple[list[Label], np.ndarray]:
    """
    Draw both legs at joint vector `q` (5,), their frames and joint axes, in mm.

    Returns the right leg's labels and points of the drawing (P, 3) [mm] that labels
    should not cover; :func:`_annotate` writes them once the figure's layout is fixed.
    """
    arrow = 0.16 * 1e3 * max(description.link_lengths)          # mm
    axis_half = 0.9 * arrow
    points, labels = [], []
    for leg in LEGS:
        frames = LegKinematics(description, leg).link_frames(q, 'torso')
        frames[:, :3, 3] *= 1e3
        origins = frames[:, :3, 3]
        path = np.vstack([[0.0, 0.0, 0.0], origins])
        points.append(np.vstack([np.linspace(a, b, 6) for a, b in zip(path[:-1], path[1:])]))
        ax.plot(*path.T, color=_LEG_COLOURS[leg], linewidth=4.0 if leg == 'right' else 3.0,
                solid_capstyle='round', label=f'{leg} leg')
        for i, frame in enumerate(frames):
            for k in range(3):
                ax.quiver(*origins[i], *(arrow * frame[:3, k]), color=_AXIS_COLOURS[k],
                          linewidth=1.6, arrow_length_ratio=0.25)
        for i in range(5):
            # Joint i+1 turns about z_i (the left leg's about -z_i: the same line).
            axis = frames[i, :3, 2]
            ends = np.array([origins[i] - axis_half * axis, origins[i] + axis_half * axis])
            ax.plot(*ends.T, color='#9467bd', linewidth=1.2, linestyle=(0, (3, 2)))
        if leg == 'right':
            labels = _pose_labels(frames)
    cloud = np.vstack([[0.0, 0.0, 0.0], *points])
    centre = 0.5 * (cloud.min(axis=0) + cloud.max(axis=0))
    half = 0.5 * float(np.max(cloud.max(axis=0) - cloud.min(axis=0))) + arrow
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_box_aspect((1.0, 1.0, 1.0), zoom=1.15)
    ax.scatter([0.0], [0.0], [0.0], color='k', s=50, marker='s')
    for setter, text in zip((ax.set_xlabel, ax.set_ylabel, ax.set_zlabel),
                            ('x forward [mm]', 'y left [mm]', 'z up [mm]')):
        setter(text, fontsize=12)
    ax.tick_params(labelsize=10)
    ax.view_init(elev=18.0, azim=-58.0)
    ax.set_title(title, fontsize=15)
    return labels, cloud


def frames_figure(description: RobotDescription) -> Figure:
    """Return the figure of both legs and their DH frames at the zero and mid-sweep poses."""
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D

    fig = Figure(figsize=(FRAMES_SIZE_PX[0] / _DPI, FRAMES_SIZE_PX[1] / _DPI), dpi=_DPI)
    fig.subplots_adjust(left=0.0, right=1.0, bottom=0.17, top=0.9, wspace=0.0)
    fig.suptitle('The robot and its DH frames (paper Fig. 4): standard DH A_i = '
                 'Rz(θ_i) Tz(d_i) Tx(a_i) Rx(α_i); joint Ji turns about z_(i−1)', fontsize=16)
    middle = sweep_middle(description)
    poses: Sequence[tuple[np.ndarray, str]] = (
        (np.zeros(5), 'zero pose q = 0: the leg hangs along −y0'),
        (middle, 'mid-sweep q = (' + ', '.join(f'{v:.1f}' for v in np.degrees(middle))
         + ')°'))
    drawn = []
    for k, (q, title) in enumerate(poses):
        ax = fig.add_subplot(1, 2, k + 1, projection='3d')
        drawn.append((ax, *_draw_pose(ax, description, q, title)))
    lengths = ', '.join(f'l{i + 1} = {1e3 * v:g}' for i, v in enumerate(description.link_lengths))
    handles = [Line2D([], [], color=c, linewidth=2.5, label=f'{name} axis')
               for c, name in zip(_AXIS_COLOURS, 'xyz')]
    handles += [Line2D([], [], color='#9467bd', linestyle=(0, (3, 2)), label='joint axis Ji'),
                Line2D([], [], color=_LEG_COLOURS['right'], linewidth=4, label='right leg'),
                Line2D([], [], color=_LEG_COLOURS['left'], linewidth=3,
                       label='left leg (mirror image)'),
                Line2D([], [], color='k', marker='s', linestyle='none', label='torso middle')]
    fig.legend(handles=handles, loc='lower center', ncols=7, fontsize=13, frameon=False)
    fig.text(0.5, 0.055, 'Torso frame: x forward, y left, z up. Right leg DH frame 0: x0 '
             'forward, y0 up, z0 right; the left leg is its mirror image\nthrough the x–z '
             'plane (θ and α negated). '
             f'Link lengths [mm]: {lengths}. "i · Jk": DH frame i, joint k turns about its z.',
             ha='center', fontsize=13)
    for ax, labels, cloud in drawn:
        _annotate(ax, fig, labels, cloud)
    return fig


def save_frames_figure(description: RobotDescription, path: Path) -> None:
    """Render :func:`frames_figure` of `description` to the PNG `path`."""
    frames_figure(description).savefig(path, dpi=_DPI, format='png')
