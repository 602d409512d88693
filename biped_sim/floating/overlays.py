"""
What the floating biped's video draws over the robot: its balance and the forces on it.

Per frame (:func:`frame_overlays`, from a :class:`~biped_sim.floating.loop.FloatingResult`):
the centre of mass (a sphere inside the see-through torso, a line down to the floor and a
ring where it projects), the measured ZMP on the floor, the support polygon of the soles
touching the floor, each foot's measured contact force as an arrow from its centre of
pressure, and, while a push acts, an arrow into the torso labelled "push" with its force.
:func:`overlay_marks` draws the points and the polygon into MuJoCo's scene
(:class:`biped_sim.render.SceneMarks`); :func:`annotate` draws the arrows over the picture
(projected: in the scene the shank would hide a force rising from under the ankle), writes
the push's label, the legend of the marks and the phase, and an inset seen from above,
magnified, of the CoM's and the ZMP's paths so far: the sway moves them by 2 mm, a few
pixels in the 3-D view. Phases (:func:`phase_labels`): what the
planned CoM does (hold, or its move along its main axis), the push while it acts and after.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from biped_control.config import LEGS
from biped_control.floating.contact import support_polygon
from biped_control.report.balance_marks import (
    ABOVE_FLOOR, COM_RADIUS, COM_RGB, FORCE_RGB, FORCE_SCALE, POLYGON_RGB, PUSH_RGB, ZMP_RADIUS,
    ZMP_RGB, push_arrow)
from biped_sim.floating.loop import FloatingResult, Push
from biped_sim.render import MotionRenderer, SceneMarks, draw_legend

_RING = 0.0045                  # m, radius of the CoM's ring on the floor
_ARROW_PX = 4                   # px, width of the arrows drawn over the picture
_TOUCHING = 1e-3                # m: a sole corner this close to the floor is in contact
_STILL_SPEED = 1e-6             # m/s: a planned CoM slower than this holds
_MOVES = {(0, 1): 'CoM forward', (0, -1): 'CoM back', (1, 1): 'CoM to the left',
          (1, -1): 'CoM to the right', (2, 1): 'CoM up', (2, -1): 'CoM down'}
_INSET = 0.34                   # inset side / image height
#: mm, the half sides the top view takes: the smallest that holds the paths.
_INSET_HALF_MM = (2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0)


@dataclass(frozen=True)
class FrameOverlay:
    """The marks of one frame: world points [m], forces [N], the push acting (or None)."""

    com: np.ndarray             # (3,)
    torso: np.ndarray           # (3,) the torso's centre, where a push acts
    zmp: np.ndarray             # (3,), NaN without contact force
    forces: np.ndarray          # (2, 3) per foot (LEGS order)
    pressure_centres: np.ndarray  # (2, 3) per foot, NaN without force
    push: np.ndarray | None     # (3,) the push force while it acts


def pressure_centre(sole: np.ndarray, wrench: np.ndarray) -> np.ndarray:
    """
    Return the centre of pressure (3,) [m] of a foot's `wrench` (6,) about its `sole` (3,).

    The wrench is the force (3,) [N] and moment (3,) [N m] about the sole point, world
    axes; on a level sole the moment of a force at (px, py) from the sole point is
    (py Fz, -px Fz). NaN where the foot carries no normal force.
    """
    force, moment = wrench[:3], wrench[3:]
    if force[2] <= 1e-9:
        return np.full(3, np.nan)
    return sole + np.array([-moment[1] / force[2], moment[0] / force[2], 0.0])


def frame_overlays(result: FloatingResult, shown: np.ndarray, soles: np.ndarray,
                   push: Push | None) -> list[FrameOverlay]:
    """
    Return the marks of the frames showing rows `shown` (F,) of `result`.

    `soles` (F, 2, 3) [m] are the sole sites of those rows (the wrenches' moment points).
    """
    overlays = []
    for k, i in enumerate(shown):
        wrenches = result.wrenches[i]
        acting = push is not None and push.active(float(result.t[i]))
        overlays.append(FrameOverlay(
            com=result.com[i].copy(), torso=result.base_position[i].copy(),
            zmp=result.zmp[i].copy(), forces=wrenches[:, :3].copy(),
            pressure_centres=np.array([pressure_centre(soles[k, f], wrenches[f])
                                       for f in range(len(LEGS))]),
            push=np.asarray(push.force, dtype=float) if acting else None))
    return overlays


def phase_labels(result: FloatingResult, shown: np.ndarray, push: Push | None) -> list[str]:
    """
    Return each frame's phase: the planned CoM's hold or move, and the push's part in it.

    A move is named by the main axis and sense of the planned CoM's velocity; the push adds
    "push F N" while it acts and "after the push" from its end on.
    """
    velocity = np.gradient(result.com_ref, result.t, axis=0) if len(result.t) > 1 else \
        np.zeros_like(result.com_ref)
    labels = []
    for i in shown:
        v = velocity[i]
        axis = int(np.argmax(np.abs(v)))
        phase = ('hold' if np.abs(v[axis]) < _STILL_SPEED
                 else _MOVES[(axis, 1 if v[axis] > 0 else -1)])
        t = float(result.t[i])
        if push is not None and push.active(t):
            phase += f', push {np.linalg.norm(push.force):.0f} N'
        elif push is not None and t >= push.start + push.duration:
            phase += ', after the push'
        labels.append(f'{result.motion}: {phase}')
    return labels


def sole_corners(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Return the bottom corners (8, 3) [m, world] of both feet's boxes at `data`."""
    corners = []
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
    for leg in LEGS:
        geom = model.geom(f'{leg}_foot_geom').id
        half = model.geom_size[geom]
        local = np.column_stack([signs * half[:2], np.full(4, -half[2])])
        corners.append(data.geom_xpos[geom] + local @ data.geom_xmat[geom].reshape(3, 3).T)
    return np.vstack(corners)


def overlay_marks(overlay: FrameOverlay, model: mujoco.MjModel) -> Any:
    """Return the `marks` callback of :meth:`MotionRenderer.render_qpos` drawing `overlay`."""
    def marks(scene: SceneMarks, data: mujoco.MjData) -> None:
        corners = sole_corners(model, data)
        touching = corners[corners[:, 2] < _TOUCHING]
        if len(touching) >= 3:
            hull = support_polygon(touching)
            ring = np.column_stack([hull, np.full(len(hull), ABOVE_FLOOR)])
            for a, b in zip(ring, np.roll(ring, -1, axis=0)):
                scene.line(a, b, (*POLYGON_RGB, 1.0), 3.0)
        com = overlay.com
        floor = np.array([com[0], com[1], ABOVE_FLOOR])
        scene.sphere(com, COM_RADIUS, (*COM_RGB, 1.0))
        scene.line(com, floor, (*COM_RGB, 1.0), 2.0)
        scene.disc(floor, _RING, (*COM_RGB, 1.0))
        if np.isfinite(overlay.zmp).all():
            scene.disc(np.array([*overlay.zmp[:2], 2 * ABOVE_FLOOR]), ZMP_RADIUS,
                       (*ZMP_RGB, 1.0))
    return marks


def _rgb255(rgb: Sequence[float]) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgb)


def legend_entries(push: bool) -> list[tuple[str, tuple[int, int, int]]]:
    """Return the legend of the marks, (label, rgb 0..255); the push's where there is one."""
    return [('CoM', _rgb255(COM_RGB)), ('ZMP', _rgb255(ZMP_RGB)),
            ('support', _rgb255(POLYGON_RGB)),
            (f'force ({FORCE_SCALE * 1e5:.0f} mm / 100 N)', _rgb255(FORCE_RGB)),
            *([('push', _rgb255(PUSH_RGB))] if push else [])]


def annotate(renderer: MotionRenderer, image: np.ndarray, text: str,
             overlays: Sequence[FrameOverlay], k: int, shift: np.ndarray) -> np.ndarray:
    """
    Return frame `k`'s `image` with its caption, legends, push label and top-view inset.

    `shift` (3,) [m] is the frame's camera shift. Frame k is drawn from the frames up to it
    only (the legend has the push from its start on, the top view the paths so far), so
    two runs alike until a push are drawn alike until then.
    """
    picture = Image.fromarray(renderer.caption(image, text))
    draw = ImageDraw.Draw(picture)
    height = renderer.size[1]
    font = ImageFont.load_default(size=max(9, round(0.035 * height)))
    margin = round(0.02 * height)
    pushed = any(o.push is not None for o in overlays[:k + 1])
    draw_legend(draw, legend_entries(pushed), font, (margin, height - 3 * margin - font.size))
    overlay = overlays[k]
    for force, centre in zip(overlay.forces, overlay.pressure_centres):
        if np.isfinite(centre).all():
            start = np.array([centre[0], centre[1], ABOVE_FLOOR])
            _arrow(draw, renderer.project(np.array([start, start + FORCE_SCALE * force]),
                                          shift), _rgb255(FORCE_RGB))
    if overlay.push is not None:
        ends = renderer.project(np.array(push_arrow(overlay.push, overlay.torso)), shift)
        _arrow(draw, ends, _rgb255(PUSH_RGB))
        label = f'push {np.linalg.norm(overlay.push):.0f} N'
        back = ends[0] - ends[1]
        back /= max(float(np.linalg.norm(back)), 1e-9)
        reach = 0.5 * draw.textlength(label, font=font) + 6.0
        spot = ends[0] + back * np.array([reach, 0.8 * font.size])   # beyond the arrow's tail
        draw.text(tuple(spot), label, fill=_rgb255(PUSH_RGB), font=font, anchor='mm',
                  stroke_width=2, stroke_fill=(255, 255, 255))
    _draw_inset(draw, overlays[:k + 1], inset_window(overlays[:k + 1]), renderer.size, font)
    return np.asarray(picture)


def _arrow(draw: ImageDraw.ImageDraw, ends: np.ndarray, rgb: tuple[int, int, int]) -> None:
    """Draw an arrow from pixel ends[0] to ends[1] (columns, rows), outlined in white."""
    tail, tip = ends
    along = tip - tail
    length = float(np.linalg.norm(along))
    if length < 1.0:
        return
    unit = along / length
    normal = np.array([-unit[1], unit[0]])
    head = min(4.0 * _ARROW_PX, 0.5 * length)
    base = tip - head * unit
    triangle = [tuple(tip), tuple(base + 0.5 * head * normal), tuple(base - 0.5 * head * normal)]
    for colour, grow in (((255, 255, 255), 2), (rgb, 0)):
        draw.line([tuple(tail), tuple(base)], fill=colour, width=_ARROW_PX + 2 * grow)
        draw.polygon(triangle, fill=colour, outline=colour, width=1 + grow)


def inset_window(overlays: Sequence[FrameOverlay]) -> tuple[np.ndarray, float]:
    """
    Return the top view's middle (2,) [m] and half side [m] for the frames `overlays`.

    The middle is the first CoM (over the feet): it stays put, so the paths move in the
    view. The half side is the first of _INSET_HALF_MM that holds every CoM and ZMP of the
    frames with a margin: it grows in a few steps when a push throws them far.
    """
    middle = overlays[0].com[:2].copy()
    points = np.vstack([[o.com[:2] for o in overlays], [o.zmp[:2] for o in overlays]])
    points = points[np.isfinite(points).all(axis=1)]
    reach = float(np.abs(points - middle).max()) * 1e3 if len(points) else 0.0
    half = next((h for h in _INSET_HALF_MM if h >= 1.25 * reach), _INSET_HALF_MM[-1])
    return middle, half * 1e-3


def _draw_inset(draw: ImageDraw.ImageDraw, overlays: Sequence[FrameOverlay],
                window: tuple[np.ndarray, float], size: tuple[int, int], font: Any) -> None:
    """Draw the top view (x up, y to the left) of the CoM's and ZMP's paths, 1 mm grid."""
    middle, half = window
    side = round(_INSET * size[1])
    margin = round(0.02 * size[1])
    left, top = size[0] - side - margin, margin
    draw.rectangle((left, top, left + side, top + side), fill=(255, 255, 255),
                   outline=(120, 120, 120))
    scale = side / (2.0 * half)                                  # px per m

    def pixel(xy: np.ndarray) -> tuple[float, float]:
        return (left + side / 2 - (xy[1] - middle[1]) * scale,
                top + side / 2 - (xy[0] - middle[0]) * scale)
    step = 1e-3 * max(1, int(np.ceil(2.0 * half * 1e3 / 8.0)))   # grid: <= 8 lines
    for axis in (0, 1):
        first = np.ceil((middle[axis] - half) / step) * step
        for value in np.arange(first, middle[axis] + half + 1e-12, step):
            point = middle.copy()
            point[axis] = value
            u, v = pixel(point)
            line = (left, v, left + side, v) if axis == 0 else (u, top, u, top + side)
            draw.line(line, fill=(205, 205, 205))
    # The ZMP's path and a dot where it is, then the CoM's and a ring (both seen where equal).
    for points, rgb, ring in (([o.zmp[:2] for o in overlays], ZMP_RGB, False),
                              ([o.com[:2] for o in overlays], COM_RGB, True)):
        path = [pixel(p) for p in points if np.isfinite(p).all()]
        if len(path) > 1:
            draw.line(path, fill=_rgb255(rgb), width=2)
        if path:
            u, v = path[-1]
            r = 6 if ring else 4
            draw.ellipse((u - r, v - r, u + r, v + r), outline=_rgb255(rgb) if ring else
                         (0, 0, 0), fill=None if ring else _rgb255(rgb), width=3 if ring else 1)
    small = ImageFont.load_default(size=max(8, round(0.028 * size[1])))
    draw.text((left + 4, top + 3), f'from above, grid {step * 1e3:g} mm', fill=(40, 40, 40),
              font=small)
    draw.text((left + side / 2, top + side - 3), 'x forward: up, y left: left',
              fill=(90, 90, 90), font=small, anchor='md')


def soles_at(renderer: MotionRenderer, qpos: np.ndarray) -> np.ndarray:
    """Return the sole sites (F, 2, 3) [m] of the MuJoCo positions `qpos` (F, nq)."""
    model, data = renderer.model, mujoco.MjData(renderer.model)
    sites = [model.site(f'{leg}_sole').id for leg in LEGS]
    out = np.empty((len(qpos), len(LEGS), 3))
    for k, row in enumerate(qpos):
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        out[k] = data.site_xpos[sites]
    return out
