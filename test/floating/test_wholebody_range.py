"""
The contact rows' range projection: a full-rank shortcut that is the SVD's projection.

The whole-body step keeps, of the soles' acceleration targets, the part their Jacobian can
reach (the projection on its range, by SVD); a Jacobian certified of full row rank skips
the SVD, whose projection is then the whole space. Here both agree with numpy's SVD, and the
certificate never claims full rank for a Jacobian that lacks it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from biped_control.config import load_config
from biped_control.floating.motions import make_motion
from biped_control.floating.wholebody import (
    _RANK_TOLERANCE, WholeBodyController, _full_row_rank, _in_range)

FLOATING = dataclasses.replace(load_config().robot, base='floating')


def _svd_projection(jacobian, target):
    u, singular, _ = np.linalg.svd(jacobian, full_matrices=False)
    basis = u[:, singular > _RANK_TOLERANCE * singular[0]]
    return basis @ (basis.T @ target)


def _soles_jacobian(motion):
    """Return the contact Jacobian (12, 16) of both soles at a motion's start posture."""
    controller = WholeBodyController(FLOATING)
    start = make_motion(motion, FLOATING).start
    controller.step(0.0, start.q, np.zeros(16), make_motion(motion, FLOATING).reference(0.0))
    return next(iter(controller._qps.values())).problem.sole_jacobian.copy(order='F')


def test_full_rank_and_rank_deficient_jacobians_project_as_the_svd_does():
    rng = np.random.default_rng(8)
    sway, squat = _soles_jacobian('sway'), _soles_jacobian('squat')
    assert np.linalg.matrix_rank(sway) == 12 and np.linalg.matrix_rank(squat) == 11
    assert _full_row_rank(sway) and not _full_row_rank(squat)
    for jacobian, rank in ((sway, 12), (squat, 11)):
        for _ in range(20):
            target = rng.normal(size=12)
            projected, basis = _in_range(jacobian, target)
            np.testing.assert_allclose(projected, _svd_projection(jacobian, target), rtol=0.0,
                                       atol=1e-12 * np.abs(target).max())
            if rank == 12:
                assert basis is None
            else:           # an orthonormal basis of the range: the rows the KKT solve keeps
                assert basis.shape == (12, rank)
                np.testing.assert_allclose(basis.T @ basis, np.eye(rank), atol=1e-12)
                np.testing.assert_allclose(basis @ (basis.T @ jacobian), jacobian, atol=1e-9)


def test_the_certificate_never_claims_a_rank_the_svd_would_not_keep():
    """Random Jacobians with a smallest singular value from 1 down to 1e-13 of the largest."""
    rng = np.random.default_rng(9)
    claimed = 0
    for ratio in np.logspace(0, -13, 60):
        u, _ = np.linalg.qr(rng.normal(size=(12, 12)))
        v, _ = np.linalg.qr(rng.normal(size=(16, 12)))
        singular = np.geomspace(1.0, ratio, 12)
        jacobian = np.asfortranarray(u @ np.diag(singular) @ v.T)
        if _full_row_rank(jacobian):
            claimed += 1
            assert ratio > _RANK_TOLERANCE
            target = rng.normal(size=12)
            projected, basis = _in_range(jacobian, target)
            assert basis is None
            np.testing.assert_allclose(projected, _svd_projection(jacobian, target), rtol=0.0,
                                       atol=1e-9)
    assert claimed > 10      # well-conditioned ones take the shortcut
