"""
The paper's Lagrange-Euler dynamics (section III, eqs. 8-10), in numpy.

This is a second, independent formulation of the dynamics, written from the paper and the DH
table alone: no Pinocchio and nothing of :mod:`biped_control.structure` or
:mod:`biped_control.model`. It serves as the reference that the Pinocchio model behind
:class:`biped_control.robot.Robot` is tested against; it is slow (O(n^4) traces per state)
and is not meant for the control loop.

Each leg is a serial chain of n = 5 revolute joints. With the leg's sign s (+1 right, -1 for
the mirrored left leg, see :mod:`biped_control.kinematics`) the DH transforms are::

    A_j = Rz(theta_j) Tz(d_j) Tx(a_j) Rx(s alpha_j),   theta_j = s (q_j + offset_j)
    ^{j}T_i = A_{j+1} ... A_i   (identity for i = j),   ^0T_i = A_1 ... A_i

so that dA_j/dq_j = (s Q) A_j with the derivative generator of a revolute joint about z::

    Q = [[0, -1, 0, 0],
         [1,  0, 0, 0],
         [0,  0, 0, 0],
         [0,  0, 0, 0]]

The paper's ``d_ij`` (Fu, Gonzalez & Lee's ``U_ij``) are the first partial derivatives of the
link poses, and ``U_ijk`` the second ones::

    U_ij  = d(^0T_i)/dq_j = ^0T_{j-1} (s Q) ^{j-1}T_i                  for j <= i, else 0
    U_ijk = d(U_ij)/dq_k  = ^0T_{j-1} (s Q) ^{j-1}T_{k-1} (s Q) ^{k-1}T_i  for j <= k <= i
                          = ^0T_{k-1} (s Q) ^{k-1}T_{j-1} (s Q) ^{j-1}T_i  for k <= j <= i
                          = 0                                           for j > i or k > i

With J_i the 4x4 pseudo-inertia matrix of link i in its own DH frame i (the paper's I_i),
m_i its mass, r_i its centre of mass in frame i (homogeneous, last entry 1) and g the
gravity vector in the leg's DH frame 0 (homogeneous, last entry 0), the paper's equations
read, with the OCR corrected::

    L = 1/2 sum_{i=1}^{n} sum_{j=1}^{i} sum_{k=1}^{i} Tr(U_ij J_i U_ik^T) qd_j qd_k
        + sum_{i=1}^{n} m_i g^T ^0T_i r_i                                             (8)

    tau_i = d/dt (dL/dqd_i) - dL/dq_i                                                (9)

    tau_i = sum_{k=1}^{n} M_ik qdd_k + sum_{k=1}^{n} sum_{m=1}^{n} h_ikm qd_k qd_m + G_i  (10)

    M_ik  = sum_{j=max(i,k)}^{n}   Tr(U_jk  J_j U_ji^T)
    h_ikm = sum_{j=max(i,k,m)}^{n} Tr(U_jkm J_j U_ji^T)
    G_i   = -sum_{j=i}^{n} m_j g^T U_ji r_j

(The OCR prints the inner sums of eq. 8 as ``sum_{j=i}^{i}``, loses ``^0T_{j-1} Q_j
^{j-1}T_i`` from the definition of ``d_ij``, writes ``d_pj`` for ``d_pjk`` in h and drops the
dot of ``dL/dqd_i`` in eq. 9.) The potential energy is V = -sum_i m_i g^T ^0T_i r_i, zero at
the height of the torso middle where every leg's DH frame 0 sits, and G = dV/dq.

Pseudo-inertia. Link i is a uniform solid cylinder of mass m_i and radius ``link_radius``
along the segment from the origin of DH frame i-1 to that of DH frame i (DESIGN.md §1). The
link moves with frame i. In frame i the origin of frame i-1 is the translation of
inv(A_i) = Rx(-alpha) Tx(-a) Tz(-d) Rz(-theta), i.e. e_i = -(a_i, d_i sin alpha_i,
d_i cos alpha_i) with alpha_i the leg's (signed) twist, independent of theta_i. With the
segment's length l = |e_i| and direction u = e_i / l, the centre of mass is c = e_i / 2 and
the second moment about c is ``S = m (l^2/12 u u^T + radius^2/4 (1 - u u^T))``, so::

    J_i = integral of [x y z 1]^T [x y z 1] dm = [[S + m c c^T, m c],
                                                  [m c^T,       m  ]]

The legs do not couple (the torso is fixed): M is block diagonal, and h and G of one leg
depend on that leg's joints only. Whole-body vectors are (10,) in DESIGN.md order (right
leg j1..j5, then left leg).
"""

from __future__ import annotations

import numpy as np

from biped_control.config import LEGS, N_JOINTS, N_LEG_JOINTS, RobotDescription
from biped_control.kinematics import base_transform, dh_matrix, leg_sign

#: Derivative generator of a revolute joint about z: dRz(theta)/dtheta = Q Rz(theta).
Q = np.array([[0.0, -1.0, 0.0, 0.0],
              [1.0, 0.0, 0.0, 0.0],
              [0.0, 0.0, 0.0, 0.0],
              [0.0, 0.0, 0.0, 0.0]])


def pseudo_inertia(mass: float, start: np.ndarray, end: np.ndarray,
                   radius: float) -> np.ndarray:
    """
    Pseudo-inertia (4, 4) of a uniform solid cylinder along the segment start -> end.

    `start` and `end` (3,) [m] are in the frame the matrix is expressed in; `mass` [kg],
    `radius` [m]. Returns ``integral of r r^T dm`` over the body with r = [x, y, z, 1]
    [kg m^2 in the upper 3x3 block, kg m in the last column and row, kg in the corner].
    """
    start = np.asarray(start, dtype=float)
    end = np.asarray(end, dtype=float)
    com = 0.5 * (start + end)
    segment = end - start
    length = float(np.linalg.norm(segment))
    if not length > 0.0:
        raise ValueError('a link segment must have a nonzero length')
    along = np.outer(segment, segment) / length ** 2
    second_moment = mass * (length ** 2 / 12.0 * along + radius ** 2 / 4.0 * (np.eye(3) - along))
    pseudo = np.empty((4, 4))
    pseudo[:3, :3] = second_moment + mass * np.outer(com, com)
    pseudo[:3, 3] = pseudo[3, :3] = mass * com
    pseudo[3, 3] = mass
    return pseudo


class LegLagrangeEuler:
    """Lagrange-Euler terms of one leg (5 joints), in the leg's DH frame 0."""

    def __init__(self, description: RobotDescription, leg: str) -> None:
        """Take the DH table, masses, link radius and gravity of `description` for `leg`."""
        self.leg = leg
        self.sign = leg_sign(leg)
        table = description.dh_table
        self.theta_offset = table[:, 0].copy()
        self.d = table[:, 1].copy()
        self.a = table[:, 2].copy()
        self.alpha = self.sign * table[:, 3]
        self.masses = np.array(description.link_masses, dtype=float)
        # Origin of DH frame i-1 in frame i: translation of inv(A_i), independent of theta_i.
        starts = -np.stack([self.a, self.d * np.sin(self.alpha), self.d * np.cos(self.alpha)],
                           axis=1)
        #: (5, 4, 4) pseudo-inertia J_i of link i in DH frame i.
        self.pseudo_inertias = np.stack([
            pseudo_inertia(m, start, np.zeros(3), description.link_radius)
            for m, start in zip(self.masses, starts)])
        #: (5, 4) m_i * r_i: the last column of J_i [kg m, kg].
        self.mass_moments = self.pseudo_inertias[:, :, 3].copy()
        gravity_torso = np.array([0.0, 0.0, -description.gravity])
        #: (4,) homogeneous gravity in the leg's DH frame 0 [m/s^2], last entry 0.
        self.gravity_vector = np.append(base_transform(leg)[:3, :3].T @ gravity_torso, 0.0)
        self._sq = self.sign * Q

    def chain(self, q: np.ndarray) -> np.ndarray:
        """
        All partial products ^aT_b of the leg; q (5,) [rad] -> (6, 6, 4, 4).

        Entry [a, b] is the pose of DH frame b in DH frame a for a <= b (identity for
        a = b); entries with a > b are left zero.
        """
        theta = self.sign * (np.asarray(q, dtype=float) + self.theta_offset)
        steps = [dh_matrix(theta[i], self.d[i], self.a[i], self.alpha[i])
                 for i in range(N_LEG_JOINTS)]
        chain = np.zeros((N_LEG_JOINTS + 1, N_LEG_JOINTS + 1, 4, 4))
        for start in range(N_LEG_JOINTS + 1):
            chain[start, start] = np.eye(4)
            for end in range(start + 1, N_LEG_JOINTS + 1):
                chain[start, end] = chain[start, end - 1] @ steps[end - 1]
        return chain

    def derivatives(self, q: np.ndarray, second: bool = True
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """
        Link poses and their first and second partial derivatives; q (5,) [rad].

        Returns ``(T, U, U2)``: T (5, 4, 4) with T[i-1] = ^0T_i, U (5, 5, 4, 4) with
        U[i-1, j-1] = U_ij, and U2 (5, 5, 5, 4, 4) with U2[i-1, j-1, k-1] = U_ijk (None if
        not `second`). Indices are 0-based: row i-1 belongs to link/joint i.
        """
        n = N_LEG_JOINTS
        chain = self.chain(q)
        sq = self._sq
        u1 = np.zeros((n, n, 4, 4))
        u2 = np.zeros((n, n, n, 4, 4)) if second else None
        for i in range(1, n + 1):
            for j in range(1, i + 1):
                u1[i - 1, j - 1] = chain[0, j - 1] @ sq @ chain[j - 1, i]
                if not second:
                    continue
                for k in range(j, i + 1):
                    # j <= k <= i; U_ijk = U_ikj (mixed partials commute).
                    value = chain[0, j - 1] @ sq @ chain[j - 1, k - 1] @ sq @ chain[k - 1, i]
                    u2[i - 1, j - 1, k - 1] = value
                    u2[i - 1, k - 1, j - 1] = value
        return chain[0, 1:], u1, u2

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """M_ik = sum_{j>=max(i,k)} Tr(U_jk J_j U_ji^T); q (5,) [rad] -> (5, 5) [kg m^2]."""
        _, u1, _ = self.derivatives(q, second=False)
        return self._mass_matrix(u1)

    def coriolis_centrifugal(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """h_i = sum_km h_ikm qd_k qd_m; q (5,) [rad], qd (5,) [rad/s] -> (5,) [N m]."""
        _, u1, u2 = self.derivatives(q)
        return self._coriolis_centrifugal(u1, u2, qd)

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """G_i = -sum_{j>=i} m_j g^T U_ji r_j; q (5,) [rad] -> (5,) [N m]."""
        _, u1, _ = self.derivatives(q, second=False)
        return self._gravity(u1)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Eq. 10: tau = M qdd + h + G; (5,) each [rad, rad/s, rad/s^2] -> (5,) [N m]."""
        _, u1, u2 = self.derivatives(q)
        return (self._mass_matrix(u1) @ np.asarray(qdd, dtype=float)
                + self._coriolis_centrifugal(u1, u2, qd) + self._gravity(u1))

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """First term of eq. 8: 1/2 sum_i Tr(Td_i J_i Td_i^T), Td_i = sum_j U_ij qd_j [J]."""
        _, u1, _ = self.derivatives(q, second=False)
        velocities = np.einsum('ijab,j->iab', u1, np.asarray(qd, dtype=float))
        return 0.5 * float(np.einsum('iab,ibc,iac->', velocities, self.pseudo_inertias,
                                     velocities))

    def potential_energy(self, q: np.ndarray) -> float:
        """Minus the second term of eq. 8: V = -sum_i m_i g^T ^0T_i r_i [J]."""
        poses, _, _ = self.derivatives(q, second=False)
        return -float(np.einsum('a,iab,ib->', self.gravity_vector, poses, self.mass_moments))

    def _mass_matrix(self, u1: np.ndarray) -> np.ndarray:
        # Tr(A J B^T) = sum_abc A_ab J_bc B_ac; U_jk = 0 for k > j gives the lower bound.
        return np.einsum('jkab,jbc,jiac->ik', u1, self.pseudo_inertias, u1)

    def _coriolis_centrifugal(self, u1: np.ndarray, u2: np.ndarray,
                              qd: np.ndarray) -> np.ndarray:
        qd = np.asarray(qd, dtype=float)
        h_ikm = np.einsum('jkmab,jbc,jiac->ikm', u2, self.pseudo_inertias, u1)
        return np.einsum('ikm,k,m->i', h_ikm, qd, qd)

    def _gravity(self, u1: np.ndarray) -> np.ndarray:
        return -np.einsum('a,jiab,jb->i', self.gravity_vector, u1, self.mass_moments)


class LagrangeEuler:
    """
    Whole-body Lagrange-Euler dynamics of the 10-DOF lower body with a fixed torso.

    Joint vectors are (10,) in DESIGN.md order [rad, rad/s, rad/s^2]; torques [N m].
    """

    def __init__(self, description: RobotDescription) -> None:
        """Build the per-leg chains (right, then left) from `description`."""
        self.description = description
        self.legs = tuple(LegLagrangeEuler(description, leg) for leg in LEGS)

    @staticmethod
    def _split(name: str, value: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        array = np.asarray(value, dtype=float)
        if array.shape != (N_JOINTS,):
            raise ValueError(f'{name}: expected shape ({N_JOINTS},), got {array.shape}')
        return array[:N_LEG_JOINTS], array[N_LEG_JOINTS:]

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q), (10, 10) block diagonal [kg m^2]."""
        m = np.zeros((N_JOINTS, N_JOINTS))
        for index, (leg, q_leg) in enumerate(zip(self.legs, self._split('q', q))):
            block = slice(index * N_LEG_JOINTS, (index + 1) * N_LEG_JOINTS)
            m[block, block] = leg.mass_matrix(q_leg)
        return m

    def coriolis_centrifugal(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal torques h(q, qd), (10,) [N m]."""
        return np.concatenate([leg.coriolis_centrifugal(q_leg, qd_leg) for leg, q_leg, qd_leg
                               in zip(self.legs, self._split('q', q), self._split('qd', qd))])

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques G(q) = dV/dq, (10,) [N m]."""
        return np.concatenate([leg.gravity(q_leg)
                               for leg, q_leg in zip(self.legs, self._split('q', q))])

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques tau = M(q) qdd + h(q, qd) + G(q) (eq. 10), (10,) [N m]."""
        return np.concatenate([
            leg.inverse_dynamics(*args) for leg, *args in
            zip(self.legs, self._split('q', q), self._split('qd', qd), self._split('qdd', qdd))])

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic energy [J] from the first term of eq. 8."""
        return sum(leg.kinetic_energy(q_leg, qd_leg) for leg, q_leg, qd_leg
                   in zip(self.legs, self._split('q', q), self._split('qd', qd)))

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy [J], zero at the height of the torso middle."""
        return sum(leg.potential_energy(q_leg)
                   for leg, q_leg in zip(self.legs, self._split('q', q)))
