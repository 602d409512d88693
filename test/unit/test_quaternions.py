"""The pages' quaternions of rotation matrices: scipy's, and the rotations themselves."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from biped_control.report.quaternions import matrix_quaternions


def _rotate(quat: np.ndarray, vector: np.ndarray) -> np.ndarray:
    """Rotate `vector` by the unit quaternion (x, y, z, w): v + 2 u x (u x v + w v)."""
    u, w = quat[:3], quat[3]
    return vector + 2.0 * np.cross(u, np.cross(u, vector) + w * vector)


#: Rotations where the branches of the method meet: the identity, half turns about each
#: axis, quarter turns (the trace equals a diagonal entry), a turn of 2 pi / 3 about (1, 1, 1)
#: (every diagonal entry equal).
SPECIAL = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, 1.0, -1.0]),
           np.diag([-1.0, -1.0, 1.0]),
           *(Rotation.from_rotvec(axis * np.pi / 2).as_matrix() for axis in np.eye(3)),
           *(Rotation.from_rotvec(-axis * np.pi / 2).as_matrix() for axis in np.eye(3)),
           Rotation.from_rotvec(np.ones(3) / np.sqrt(3) * 2 * np.pi / 3).as_matrix(),
           Rotation.from_rotvec([0.0, 0.0, np.pi - 1e-9]).as_matrix()]


def test_the_quaternions_are_scipys_number_for_number():
    rotations = np.concatenate([Rotation.random(5000, random_state=7).as_matrix(), SPECIAL])
    np.testing.assert_allclose(matrix_quaternions(rotations),
                               Rotation.from_matrix(rotations).as_quat(), rtol=0, atol=1e-15)


@pytest.mark.parametrize('k', range(len(SPECIAL)))
def test_each_quaternion_is_a_unit_one_that_turns_vectors_as_its_matrix(k):
    rotation = SPECIAL[k]
    quat = matrix_quaternions(rotation)
    assert quat.shape == (4,)
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-15)
    for vector in (*np.eye(3), np.array([0.3, -1.2, 0.7])):
        np.testing.assert_allclose(_rotate(quat, vector), rotation @ vector, atol=1e-12)


def test_a_batch_keeps_its_shape():
    rotations = Rotation.random(12, random_state=3).as_matrix().reshape(3, 4, 3, 3)
    quats = matrix_quaternions(rotations)
    assert quats.shape == (3, 4, 4)
    for index in np.ndindex(3, 4):
        np.testing.assert_array_equal(quats[index], matrix_quaternions(rotations[index]))
