"""
Unit quaternions of rotation matrices, scalar last (x, y, z, w): three.js's order.

The pages place bodies by quaternions; a live view asks for ten of them 30 times a second,
where scipy's ``Rotation.from_matrix`` cost about as much as the kinematics (90–120 µs a
call for ten matrices, nearly all of it per-call overhead; numpy's own per-operation cost
is as large for so few). This is the same method on Python floats, under 2 µs a matrix:
the largest of the diagonal and the trace (the first of equals, in that order, as scipy
takes it) picks the component computed first (Shepperd's choice, the best-conditioned, and
positive), the others follow from the sums and differences of the off-diagonal pairs, and
the result is normalised.
"""

from __future__ import annotations

import math

import numpy as np


def matrix_quaternions(rotations: np.ndarray) -> np.ndarray:
    """Return the quaternions (..., 4) = x, y, z, w of rotation matrices (..., 3, 3)."""
    m = np.asarray(rotations, dtype=float)
    quats = []
    for (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) in m.reshape(-1, 3, 3).tolist():
        trace = m00 + m11 + m22
        largest = max(m00, m11, m22, trace)
        if largest == m00:
            q = (1.0 - trace + 2.0 * m00, m10 + m01, m20 + m02, m21 - m12)
        elif largest == m11:
            q = (m01 + m10, 1.0 - trace + 2.0 * m11, m21 + m12, m02 - m20)
        elif largest == m22:
            q = (m02 + m20, m12 + m21, 1.0 - trace + 2.0 * m22, m10 - m01)
        else:
            q = (m21 - m12, m02 - m20, m10 - m01, 1.0 + trace)
        norm = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        quats.append((q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm))
    return np.array(quats, dtype=float).reshape(m.shape[:-2] + (4,))
