r"""
The paper's DH workspace of each leg: toe positions over uniformly sampled joint limits.

Section II of the paper computes "the workspace of each leg" from the DH chain
``T_toe = A_1 A_2 A_3 A_4 A_5`` (Table 1). Here the joint vectors are drawn uniformly from the
box of joint limits and only the toe position is computed, in chunks, so 10^6 samples take a
fraction of a second and bounded memory. Per sample the toe position of DH frame 5 is pushed
down the chain, ``p_{i-1} = A_i p_i`` with ``p_5 = 0``, as 3-vectors:

    p_{i-1} = Rz(theta_i) (Rx(alpha_i) p_i + (a_i, 0, d_i)),   theta_i = s (q_i + offset_i),

using the same DH table, mirroring sign ``s`` and base transform as
:class:`biped_control.kinematics.LegKinematics` (read from it, not copied), with no 4x4 products.

:func:`plot_workspace` draws the point clouds of both legs in the torso frame's sagittal
(x-z), frontal (y-z) and transverse (x-y) planes with their bounding boxes. Nothing here imports
rclpy or Pinocchio; plots use matplotlib's Agg renderer (no display).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import Mapping

import numpy as np

from biped_control.config import N_LEG_JOINTS, RobotDescription
from biped_control.kinematics import LegKinematics, check_leg

#: Frames a workspace can be expressed in: the torso frame, or the leg's own DH frame 0.
FRAMES = ('torso', 'dh')

#: Default number of samples per chunk: ~20 MB of temporaries per chunk.
DEFAULT_CHUNK = 1 << 17

#: Plot colour of each leg.
LEG_COLOURS = {'right': '#d62728', 'left': '#1f77b4'}

_AXIS_LABELS = ('x (forward) [m]', 'y (left) [m]', 'z (up) [m]')
#: (title, horizontal axis, vertical axis) of each plot panel, torso-frame axis indices.
_VIEWS = (('sagittal plane x-z, from the right', 0, 2),
          ('frontal plane y-z, from the front', 1, 2),
          ('transverse plane x-y, from above', 0, 1))
#: A leg whose occupied bins overlap an already shaded leg's this much (intersection over
#: union) is drawn as an outline, so that it does not hide the other (the sagittal view).
_OUTLINE_OVERLAP = 0.5


@dataclass(frozen=True, eq=False)
class Workspace:
    """
    Toe positions of one leg over samples of its joint space.

    ``points`` (n, 3) [m] are the toe positions (origin of DH frame 5) in ``frame`` ('torso':
    x forward, y left, z up; 'dh': the leg's DH frame 0). ``joints`` (n, 5) [rad] are the
    samples that produced them, or None when they were not kept. ``hip`` (3,) [m] is the
    point that joints 1 and 2 turn about (origin of DH frame 1), fixed for every q.
    ``elapsed`` [s] is the wall time the sampling took. The arrays are made read-only, as
    the bounding box is computed once and cached.
    """

    leg: str
    frame: str
    points: np.ndarray
    hip: np.ndarray
    joints: np.ndarray | None = None
    elapsed: float = field(default=0.0, compare=False)

    def __post_init__(self) -> None:
        """Check shapes and freeze the arrays (the cached bounding box relies on them)."""
        check_leg(self.leg)
        for name in ('points', 'hip', 'joints'):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if self.frame not in FRAMES:
            raise ValueError(f"frame must be 'torso' or 'dh', got {self.frame!r}")
        if self.points.ndim != 2 or self.points.shape[1] != 3 or len(self.points) == 0:
            raise ValueError(f'points: expected shape (n, 3) with n >= 1, '
                             f'got {self.points.shape}')
        if self.hip.shape != (3,):
            raise ValueError(f'hip: expected shape (3,), got {self.hip.shape}')
        if self.joints is not None and self.joints.shape != (len(self.points), N_LEG_JOINTS):
            raise ValueError(f'joints: expected shape ({len(self.points)}, {N_LEG_JOINTS}), '
                             f'got {self.joints.shape}')
        for array in (self.points, self.hip, self.joints):
            if array is not None:
                array.flags.writeable = False

    @property
    def n_samples(self) -> int:
        """Number of sampled configurations."""
        return len(self.points)

    @cached_property
    def bounding_box(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned bounding box of all toe points: (min (3,), max (3,)) [m]."""
        return self.points.min(axis=0), self.points.max(axis=0)

    @property
    def extent(self) -> np.ndarray:
        """Side lengths (3,) [m] of the bounding box along x, y, z of ``frame``."""
        low, high = self.bounding_box
        return high - low


def _description(robot_or_description: object) -> RobotDescription:
    if isinstance(robot_or_description, RobotDescription):
        return robot_or_description
    description = getattr(robot_or_description, 'description', None)
    if not isinstance(description, RobotDescription):
        raise TypeError('expected a Robot or a RobotDescription, got '
                        f'{type(robot_or_description).__name__}')
    return description


def _positive_int(name: str, value: object) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f'{name}: expected an integer >= 1, got {value!r}')
    return int(value)


def toe_positions(kinematics: LegKinematics, q: np.ndarray, frame: str = 'torso',
                  out: np.ndarray | None = None) -> np.ndarray:
    """
    Return the toe positions (m, 3) [m] of joint samples q (m, 5) [rad] by DH recursion.

    Equal to ``kinematics.toe_position(q, frame)`` but about ten times faster for large m,
    since no 4x4 frame is formed. Writes into `out` (m, 3) when given.
    """
    q = np.asarray(q, dtype=float)
    if q.ndim != 2 or q.shape[1] != N_LEG_JOINTS:
        raise ValueError(f'q: expected shape (m, {N_LEG_JOINTS}), got {q.shape}')
    if frame not in FRAMES:
        raise ValueError(f"frame must be 'torso' or 'dh', got {frame!r}")
    x = np.zeros(len(q))
    y = np.zeros(len(q))
    z = np.zeros(len(q))
    for i in reversed(range(N_LEG_JOINTS)):
        alpha = kinematics.alpha[i]
        if alpha != 0.0:
            ca, sa = np.cos(alpha), np.sin(alpha)
            y, z = ca * y - sa * z, sa * y + ca * z
        x += kinematics.a[i]
        z += kinematics.d[i]
        theta = kinematics.sign * (q[:, i] + kinematics.theta_offset[i])
        ct, st = np.cos(theta), np.sin(theta)
        x, y = ct * x - st * y, st * x + ct * y
    if out is None:
        out = np.empty((len(q), 3))
    if frame == 'torso':
        rot, origin = kinematics.base[:3, :3], kinematics.base[:3, 3]
        for row in range(3):
            out[:, row] = rot[row, 0] * x + rot[row, 1] * y + rot[row, 2] * z + origin[row]
    else:
        out[:, 0], out[:, 1], out[:, 2] = x, y, z
    return out


def sample_workspace(robot_or_description: object, leg: str, n: int = 1_000_000,
                     frame: str = 'torso',
                     rng: np.random.Generator | int | None = None,
                     chunk: int = DEFAULT_CHUNK, keep_joints: bool = False) -> Workspace:
    """
    Sample `n` joint vectors of `leg` uniformly within its limits; return the toe cloud.

    `robot_or_description` is a :class:`biped_control.robot.Robot` or a
    :class:`biped_control.config.RobotDescription`. `rng` is a generator or a seed (None:
    fresh entropy). Samples are drawn and evaluated `chunk` at a time, so memory stays at
    O(chunk) besides the (n, 3) result, and the points do not depend on `chunk` for a given
    seed. With `keep_joints` the (n, 5) samples [rad] are returned too.
    """
    description = _description(robot_or_description)
    kinematics = LegKinematics(description, check_leg(leg))
    n = _positive_int('n', n)
    chunk = _positive_int('chunk', chunk)
    if frame not in FRAMES:
        raise ValueError(f"frame must be 'torso' or 'dh', got {frame!r}")
    rng = np.random.default_rng(rng)
    lower, upper = description.lower_limits, description.upper_limits
    start_time = time.perf_counter()
    points = np.empty((n, 3))
    joints = np.empty((n, N_LEG_JOINTS)) if keep_joints else None
    for start in range(0, n, chunk):
        stop = min(start + chunk, n)
        q = rng.uniform(lower, upper, size=(stop - start, N_LEG_JOINTS))
        toe_positions(kinematics, q, frame, out=points[start:stop])
        if joints is not None:
            joints[start:stop] = q
    elapsed = time.perf_counter() - start_time
    hip = kinematics.link_frames(np.zeros(N_LEG_JOINTS), frame)[1, :3, 3]
    return Workspace(leg=leg, frame=frame, points=points, hip=hip, joints=joints,
                     elapsed=elapsed)


def _density_image(u: np.ndarray, v: np.ndarray, limits: np.ndarray, shape: tuple[int, int],
                   colour: str, max_alpha: float) -> tuple[np.ndarray, np.ndarray]:
    """
    RGBA image (shape[1], shape[0], 4) of points (u, v): leg colour, opacity ~ density.

    `limits` (2, 2) are the [low, high] of u and v [m]; `shape` is (bins along u, along v).
    Empty bins are transparent; filled ones range from faint to `max_alpha` with the square
    root of their count, so both sparse fringes and dense cores stay visible. Also returns
    the occupancy mask (shape[1], shape[0]).
    """
    from matplotlib.colors import to_rgb

    nu, nv = shape
    iu = np.clip(((u - limits[0, 0]) * (nu / (limits[0, 1] - limits[0, 0]))).astype(int),
                 0, nu - 1)
    iv = np.clip(((v - limits[1, 0]) * (nv / (limits[1, 1] - limits[1, 0]))).astype(int),
                 0, nv - 1)
    counts = np.bincount(iv * nu + iu, minlength=nu * nv).reshape(nv, nu)
    image = np.zeros((nv, nu, 4))
    image[..., :3] = to_rgb(colour)
    density = np.sqrt(counts / counts.max())
    image[..., 3] = np.where(counts > 0, max_alpha * (0.15 + 0.85 * density), 0.0)
    return image, counts > 0


def _smooth(mask: np.ndarray, radius: int = 2) -> np.ndarray:
    """Box-filtered (2 radius + 1 square) occupancy, for an outline free of speckle."""
    padded = np.pad(mask.astype(float), radius)
    out = np.zeros(mask.shape)
    for du in range(2 * radius + 1):
        for dv in range(2 * radius + 1):
            out += padded[dv:dv + mask.shape[0], du:du + mask.shape[1]]
    return out / (2 * radius + 1) ** 2


def _panel_limits(workspaces: Mapping[str, Workspace], margin: float) -> np.ndarray:
    """Return (3, 2) axis limits [m] that hold every bounding box, hip and the torso origin."""
    low = np.minimum.reduce([np.minimum(w.bounding_box[0], w.hip) for w in workspaces.values()])
    high = np.maximum.reduce([np.maximum(w.bounding_box[1], w.hip)
                              for w in workspaces.values()])
    low, high = np.minimum(low, 0.0), np.maximum(high, 0.0)
    pad = margin * float(np.max(high - low))
    return np.stack([low - pad, high + pad], axis=1)


def plot_workspace(workspaces: Mapping[str, Workspace], path: str | Path, *,
                   title: str | None = None, bins: int = 320,
                   size_px: tuple[int, int] = (1600, 550), dpi: int = 100) -> Path:
    """
    Write a PNG of the toe clouds in the sagittal, frontal and transverse planes.

    `workspaces` maps a leg name to its torso-frame :class:`Workspace`. Each panel shades
    every sample (2-D histogram with `bins` bins along its longer axis, opacity ~ sqrt of the
    density) in the leg's colour — or outlines a leg that would hide one already shaded (the
    mirror-image legs coincide in the sagittal view) — and draws each leg's bounding box, its
    hip point and the torso origin, with equal axis scales in metres. The image is
    `size_px` (width, height) pixels at `dpi`. Returns the path written.
    """
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch, Rectangle

    if not workspaces:
        raise ValueError('plot_workspace: no workspace to plot')
    for leg, workspace in workspaces.items():
        if workspace.frame != 'torso':
            raise ValueError(f"plot_workspace: the {leg} workspace is in frame "
                             f"{workspace.frame!r}; the planes are those of the torso frame")
    bins = _positive_int('bins', bins)
    path = Path(path)
    limits = _panel_limits(workspaces, margin=0.05)
    if title is None:
        counts = sorted({w.n_samples for w in workspaces.values()})
        title = ('Toe workspace of the DH chain (Table 1), joints sampled uniformly within '
                 f"their limits: {' / '.join(f'{c:,}' for c in counts)} samples per leg, "
                 'torso frame')
    spans = limits[:, 1] - limits[:, 0]
    # Panel widths follow their data aspect, so that every equal-aspect panel fills the height.
    ratios = [spans[iu] / spans[iv] for _, iu, iv in _VIEWS]
    # A bare Figure renders with Agg and leaves pyplot's global state and backend alone.
    fig = Figure(figsize=(size_px[0] / dpi, size_px[1] / dpi), dpi=dpi, layout='constrained')
    axes = fig.subplots(1, 3, gridspec_kw={'width_ratios': ratios})
    fig.suptitle(title, fontsize=13)
    styles = {leg: ('--' if i else '-') for i, leg in enumerate(workspaces)}
    colours = {leg: LEG_COLOURS.get(leg, f'C{i + 2}') for i, leg in enumerate(workspaces)}
    for ax, (panel_title, iu, iv) in zip(axes, _VIEWS):
        panel = limits[[iu, iv]]
        scale = bins / max(spans[iu], spans[iv])
        shape = (max(1, round(spans[iu] * scale)), max(1, round(spans[iv] * scale)))
        shaded: list[np.ndarray] = []
        for leg, workspace in workspaces.items():
            image, mask = _density_image(workspace.points[:, iu], workspace.points[:, iv],
                                         panel, shape, colours[leg], max_alpha=0.75)
            overlap = max((np.sum(mask & other) / np.sum(mask | other) for other in shaded),
                          default=0.0)
            if overlap > _OUTLINE_OVERLAP:
                ax.contour(_smooth(mask), levels=[0.25], colors=[colours[leg]],
                           linewidths=1.6, linestyles=styles[leg],
                           extent=tuple(panel.ravel()), origin='lower')
                ax.text(0.98, 0.9, f'{leg} leg (outline) coincides:\nmirror image in y',
                        transform=ax.transAxes, ha='right', va='top', fontsize=9,
                        color=colours[leg])
            else:
                ax.imshow(image, origin='lower', extent=tuple(panel.ravel()),
                          interpolation='nearest')
                shaded.append(mask)
            low, high = workspace.bounding_box
            ax.add_patch(Rectangle((low[iu], low[iv]), high[iu] - low[iu], high[iv] - low[iv],
                                   fill=False, edgecolor=colours[leg], linewidth=1.3,
                                   linestyle=styles[leg]))
            ax.plot(workspace.hip[iu], workspace.hip[iv], marker='x', color='k', markersize=7,
                    linestyle='')
        ax.plot(0.0, 0.0, marker='+', color='k', markersize=12, markeredgewidth=1.5,
                linestyle='')
        ax.set_xlim(*panel[0])
        ax.set_ylim(*panel[1])
        ax.set_aspect('equal')
        ax.set_title(panel_title, fontsize=12)
        ax.set_xlabel(_AXIS_LABELS[iu], fontsize=11)
        ax.set_ylabel(_AXIS_LABELS[iv], fontsize=11)
        ax.grid(True, color='0.88', linewidth=0.6)
        ax.set_axisbelow(True)
    handles = []
    for leg, workspace in workspaces.items():
        extent_mm = ' x '.join(f'{1e3 * e:.1f}' for e in workspace.extent)
        handles.append(Patch(facecolor=colours[leg], alpha=0.6, edgecolor=colours[leg],
                             linestyle=styles[leg], linewidth=1.3,
                             label=f'{leg} leg: toe samples, bounding box (x, y, z extent '
                                   f'{extent_mm} mm)'))
    handles.append(Line2D([], [], marker='x', color='k', linestyle='',
                          label='hip: origin of DH frame 1'))
    handles.append(Line2D([], [], marker='+', color='k', linestyle='', markersize=10,
                          label='torso origin: DH frame 0'))
    fig.legend(handles=handles, loc='outside lower center', ncol=len(handles), fontsize=9,
               frameon=False)
    fig.savefig(path, dpi=dpi, format='png')
    return path
