"""Centre of pressure, ZMP, support polygon (:mod:`biped_control.floating.contact`): analytic."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from biped_control import load_config
from biped_control.floating.contact import (
    centre_of_pressure, support_margin, support_polygon, total_wrench, zero_moment_point)
from biped_control.structure import biped_structure, foot_structure


def _shoelace(polygon: np.ndarray) -> float:
    x, y = polygon[:, 0], polygon[:, 1]
    return 0.5 * float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y))


def test_a_force_through_a_ground_point_has_its_cop_there():
    """A force applied at c (no moment about c), stated about any point p, has its CoP at c."""
    rng = np.random.default_rng(30)
    for _ in range(50):
        cop = np.append(rng.uniform(-0.5, 0.5, 2), 0.2)
        force = np.append(rng.normal(0.0, 20.0, 2), rng.uniform(1.0, 500.0))
        point = rng.uniform(-1.0, 1.0, 3)
        moment = np.cross(cop - point, force)          # the moment about `point`
        np.testing.assert_allclose(centre_of_pressure(force, moment, point, 0.2), cop,
                                   rtol=0.0, atol=1e-12)


def test_cop_of_a_vertical_force_and_a_moment():
    """Force (0, 0, F) at the origin, moment (mx, my, mz): CoP = (-my / F, mx / F, 0)."""
    cop = centre_of_pressure([0.0, 0.0, 200.0], [3.0, -4.0, 7.0], [0.0, 0.0, 0.0])
    np.testing.assert_allclose(cop, [0.02, 0.015, 0.0], rtol=0.0, atol=1e-15)


def test_no_cop_without_a_push_on_the_ground():
    with pytest.raises(ValueError, match='does not push on the ground'):
        centre_of_pressure([1.0, 0.0, 0.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='does not push on the ground'):
        centre_of_pressure([0.0, 0.0, -10.0], np.zeros(3), np.zeros(3))
    with pytest.raises(ValueError, match='force: expected 3 values'):
        centre_of_pressure([0.0, 10.0], np.zeros(3), np.zeros(3))


def test_zmp_of_two_feet_is_the_force_weighted_mean():
    """Vertical forces F1 at c1, F2 at c2: ZMP = (F1 c1 + F2 c2) / (F1 + F2)."""
    c1, c2 = np.array([0.01, -0.05, 0.0]), np.array([-0.02, 0.05, 0.0])
    f1, f2 = np.array([0.0, 0.0, 100.0]), np.array([0.0, 0.0, 300.0])
    zmp = zero_moment_point([(f1, np.zeros(3), c1), (f2, np.zeros(3), c2)])
    np.testing.assert_allclose(zmp, (100.0 * c1 + 300.0 * c2) / 400.0, rtol=0.0, atol=1e-15)


def test_total_wrench_moves_moments_to_the_reference_point():
    """Sum about p of (f at a) = (f, (a - p) x f); the ZMP does not depend on p."""
    rng = np.random.default_rng(31)
    wrenches = [(np.append(rng.normal(size=2), rng.uniform(5.0, 50.0)), rng.normal(size=3),
                 rng.uniform(-0.1, 0.1, 3)) for _ in range(6)]
    force, moment = total_wrench(wrenches, np.zeros(3))
    expected = sum(m + np.cross(a, f) for f, m, a in wrenches)
    np.testing.assert_allclose(force, sum(f for f, _, _ in wrenches), rtol=1e-15)
    np.testing.assert_allclose(moment, expected, rtol=1e-13)
    other = np.array([0.3, -0.2, 0.5])
    force_p, moment_p = total_wrench(wrenches, other)
    np.testing.assert_allclose(centre_of_pressure(force_p, moment_p, other),
                               zero_moment_point(wrenches), rtol=0.0, atol=1e-14)


def test_support_polygon_of_a_square_drops_inner_and_edge_points():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    extra = np.array([[0.5, 0.5], [0.5, 0.0], [1.0, 0.25], [0.2, 0.7], [0.0, 0.0]])
    hull = support_polygon(np.vstack((extra, square[::-1])))
    np.testing.assert_array_equal(hull, square)
    assert _shoelace(hull) == 1.0                      # counter-clockwise, area 1


def test_support_polygon_of_two_feet():
    """Both soles' corners: aligned feet give one rectangle, a foot ahead a hexagon."""
    description = dataclasses.replace(load_config().robot, base='floating')
    hx, hy = np.array(description.foot_size[:2]) / 2.0
    half_width = description.link_lengths[0] + hy
    corners = {}
    for leg in biped_structure(description):
        foot = foot_structure(description, leg)
        y = -description.link_lengths[0] if leg.leg == 'right' else description.link_lengths[0]
        corners[leg.leg] = foot.sole_corners + [0.0, y, 0.0]
    both = np.vstack(list(corners.values()))
    hull = support_polygon(both)
    np.testing.assert_allclose(hull, [[-hx, -half_width], [hx, -half_width], [hx, half_width],
                                      [-hx, half_width]], rtol=0.0, atol=1e-15)
    assert _shoelace(hull) == pytest.approx(2.0 * hx * 2.0 * half_width, rel=1e-14)
    ahead = np.vstack((corners['right'], corners['left'] + [0.02, 0.0, 0.0]))
    hull = support_polygon(ahead)
    reference = ConvexHull(ahead[:, :2])
    assert len(hull) == 6
    assert _shoelace(hull) == pytest.approx(reference.volume, rel=1e-12)


def test_support_polygon_equals_scipy_hull_of_random_points():
    """The same corners as Qhull (scipy), counter-clockwise, for random point clouds."""
    rng = np.random.default_rng(32)
    for n in (3, 4, 8, 30, 200):
        points = rng.normal(size=(n, 2))
        hull = support_polygon(points)
        reference = points[ConvexHull(points).vertices]
        assert sorted(map(tuple, hull)) == sorted(map(tuple, reference))
        assert _shoelace(hull) == pytest.approx(ConvexHull(points).volume, rel=1e-12)


def test_support_polygon_degenerate_inputs():
    np.testing.assert_array_equal(support_polygon([[1.0, 2.0, 0.0]] * 3), [[1.0, 2.0]])
    np.testing.assert_array_equal(support_polygon([[0.0, 0.0], [1.0, 1.0]]),
                                  [[0.0, 0.0], [1.0, 1.0]])
    with pytest.raises(ValueError, match='expected'):
        support_polygon(np.zeros((0, 2)))


def test_support_margin_inside_on_and_outside():
    """Rectangle 2a x 2b: centre a (the nearer edge), edge 0, outside minus the distance."""
    a, b = 0.025, 0.065
    rectangle = support_polygon([[-a, -b], [a, -b], [a, b], [-a, b]])
    assert support_margin([0.0, 0.0], rectangle) == pytest.approx(a, rel=1e-15)
    assert support_margin([0.01, 0.06, 0.3], rectangle) == pytest.approx(0.005, rel=1e-12)
    assert support_margin([a, 0.0], rectangle) == 0.0
    assert support_margin([a + 0.01, 0.0], rectangle) == pytest.approx(-0.01, rel=1e-12)
    with pytest.raises(ValueError, match='at least three corners'):
        support_margin([0.0, 0.0], rectangle[:2])
