"""
Centre of pressure, zero-moment point and support polygon from contact wrenches.

On flat ground (the plane z = ``ground_height`` of the world, z up) the centre of pressure
(CoP) of a contact wrench is the point of that plane about which the wrench has no
horizontal moment; the CoP of the sum of every ground contact's wrench is the zero-moment
point (ZMP). A robot standing still has its ZMP under its centre of mass, and can keep its
feet flat only while the ZMP lies inside the support polygon, the convex hull of the contact
points. A wrench here is a force f (3,) [N] and a moment m (3,) [N m] about a stated point,
all in world axes. Pure numpy: no rclpy, no simulator.
"""

from __future__ import annotations

from typing import Iterable, Sequence

import numpy as np

#: Below this vertical force [N] a contact carries no weight and has no centre of pressure.
MIN_NORMAL_FORCE = 1e-9


def _vector3(name: str, value: np.ndarray) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (3,):
        raise ValueError(f'{name}: expected 3 values, got shape {array.shape}')
    return array


def centre_of_pressure(force: np.ndarray, moment: np.ndarray, point: np.ndarray,
                       ground_height: float = 0.0) -> np.ndarray:
    """
    Return the CoP (3,) [m] on the ground of the wrench (force, moment about `point`).

    The moment about c is ``m + (point - c) x f``; its x and y parts vanish at
    ``c = point - r`` with ``r_z = point_z - ground_height``,
    ``r_x = (m_y + r_z f_x) / f_z``, ``r_y = (r_z f_y - m_x) / f_z``. Raises ValueError
    when the force does not push on the ground (``f_z <= MIN_NORMAL_FORCE``).
    """
    f, m, p = _vector3('force', force), _vector3('moment', moment), _vector3('point', point)
    if not f[2] > MIN_NORMAL_FORCE:
        raise ValueError(f'centre of pressure: the vertical force {f[2]} N does not push '
                         'on the ground')
    height = p[2] - ground_height
    return np.array([p[0] - (m[1] + height * f[0]) / f[2],
                     p[1] - (height * f[1] - m[0]) / f[2],
                     ground_height])


def total_wrench(wrenches: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]],
                 point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Sum of wrenches (force, moment about its point, point), as (force, moment about `point`)."""
    reference = _vector3('point', point)
    total_force, total_moment = np.zeros(3), np.zeros(3)
    for force, moment, at in wrenches:
        f = _vector3('force', force)
        total_force += f
        total_moment += _vector3('moment', moment) + np.cross(_vector3('point', at) - reference,
                                                              f)
    return total_force, total_moment


def zero_moment_point(wrenches: Sequence[tuple[np.ndarray, np.ndarray, np.ndarray]],
                      ground_height: float = 0.0) -> np.ndarray:
    """
    Return the ZMP (3,) [m]: the CoP of the sum of the ground contacts' wrenches.

    `wrenches` holds (force, moment about its point, point) per contact, world axes.
    """
    reference = np.array([0.0, 0.0, ground_height])
    force, moment = total_wrench(wrenches, reference)
    return centre_of_pressure(force, moment, reference, ground_height)


def measured_zmp(wrenches: np.ndarray) -> np.ndarray:
    """
    Return the ZMP (3,) [m] on z = 0 of foot wrenches (n, 6): force, moment about the origin.

    The CoP of their sum, ``(-M_y, M_x, 0) / F_z`` (world axes); NaN where they carry no
    weight.
    """
    total = np.asarray(wrenches, dtype=float).sum(axis=0)
    if not total[2] > MIN_NORMAL_FORCE:
        return np.full(3, np.nan)
    return centre_of_pressure(total[:3], total[3:], np.zeros(3))


def _cross2(o: tuple[float, float], a: tuple[float, float], b: tuple[float, float]) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def support_polygon(points: np.ndarray) -> np.ndarray:
    """
    Return the convex hull (k, 2) [m] of the contact points' x, y, counter-clockwise.

    `points` is (n, 2) or (n, 3) (z ignored). Andrew's monotone chain: points on an edge
    are dropped, so a rectangle of contact corners gives its four corners, lowest x first.
    Fewer than three distinct points give a degenerate polygon (a point or a segment).
    The chain runs on Python floats: for a handful of points numpy's per-call cost
    (its row-wise unique above all) was most of the time.
    """
    xy = np.asarray(points, dtype=float)
    if xy.ndim != 2 or xy.shape[1] not in (2, 3) or len(xy) == 0:
        raise ValueError(f'support polygon: expected (n, 2) or (n, 3) points, got {xy.shape}')
    unique = sorted(set(map(tuple, xy[:, :2].tolist())))      # by x, then y
    if len(unique) < 3:
        return np.array(unique).reshape(-1, 2)
    lower: list[tuple[float, float]] = []
    upper: list[tuple[float, float]] = []
    for chain, ordered in ((lower, unique), (upper, unique[::-1])):
        for p in ordered:
            while len(chain) >= 2 and _cross2(chain[-2], chain[-1], p) <= 0.0:
                chain.pop()
            chain.append(p)
    return np.array(lower[:-1] + upper[:-1])


def support_margin(point: np.ndarray, polygon: np.ndarray) -> float:
    """
    Return the signed distance [m] of `point`'s x, y to the polygon's edges.

    Positive inside a counter-clockwise convex polygon (:func:`support_polygon`): the
    distance to the nearest edge, how far the ZMP may move before a foot tips; negative
    outside (then the distance to the nearest edge's line, a lower bound of the distance).
    """
    p = np.asarray(point, dtype=float)[:2]
    corners = np.asarray(polygon, dtype=float)
    if corners.ndim != 2 or corners.shape[1] != 2 or len(corners) < 3:
        raise ValueError('support margin: the polygon needs at least three corners')
    edges = np.roll(corners, -1, axis=0) - corners
    lengths = np.linalg.norm(edges, axis=1)
    # Inward normal of a counter-clockwise edge (dx, dy) is (-dy, dx).
    inside = (edges[:, 0] * (p[1] - corners[:, 1]) - edges[:, 1] * (p[0] - corners[:, 0]))
    return float(np.min(inside / lengths))
