"""
Dynamics of the lower body: the paper's Lagrange-Euler form, Pinocchio and physics.

The Pinocchio model behind :class:`biped_control.Robot` is checked against the independent
numpy Lagrange-Euler formulation of the paper (:mod:`biped_control.lagrange_euler`), and
both against truths that need neither: energy, power, the gradient of the potential, the
mirror symmetry of the legs, hand-derived torques of simple poses and virtual work.
"""

import numpy as np
import pytest

from biped_control import load_robot, Robot
from biped_control.config import LEGS, N_JOINTS, N_LEG_JOINTS
from biped_control.lagrange_euler import LagrangeEuler

SEED = 20190815
N_STATES = 24          # random states; half inside the joint limits, half anywhere
REL = 1e-9             # L-E vs Pinocchio, relative to the largest entry of the quantity
FD_STEP = 1e-6         # rad, central differences of energies and positions
FD_REL = 1e-7          # relative tolerance of a central difference


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture(scope='module')
def lagrange_euler(robot):
    return LagrangeEuler(robot.description)


@pytest.fixture(scope='module')
def states(robot):
    """(q, qd, qdd) triples: q uniform within the limits or over [-2 pi, 2 pi], rates N(0, 2)."""
    rng = np.random.default_rng(SEED)
    out = []
    for index in range(N_STATES):
        if index % 2 == 0:
            q = rng.uniform(robot.lower_limits, robot.upper_limits)
        else:
            q = rng.uniform(-2.0 * np.pi, 2.0 * np.pi, N_JOINTS)
        out.append((q, rng.normal(0.0, 2.0, N_JOINTS), rng.normal(0.0, 2.0, N_JOINTS)))
    outside = [np.any((q < robot.lower_limits) | (q > robot.upper_limits)) for q, _, _ in out]
    assert 0 < sum(outside) < N_STATES, 'the states must cover both sides of the limits'
    return out


def assert_close(actual, expected, rel, what='', scale=None):
    """
    Assert |actual - expected| <= rel * scale, elementwise.

    `scale` defaults to the largest magnitude in `expected` (at least 1e-3), so `rel` is a
    tolerance relative to the size of the quantity.
    """
    expected = np.asarray(expected, dtype=float)
    if scale is None:
        scale = max(float(np.max(np.abs(expected))), 1e-3)
    np.testing.assert_allclose(actual, expected, rtol=0.0, atol=rel * scale, err_msg=what)


def leg_block(leg):
    return Robot.leg_slice(leg)


def central_difference(function, x, step=FD_STEP):
    """Gradient (n,) of the scalar `function` at x (n,) by central differences."""
    grad = np.empty(x.size)
    for i in range(x.size):
        dx = np.zeros(x.size)
        dx[i] = step
        grad[i] = (function(x + dx) - function(x - dx)) / (2.0 * step)
    return grad


def hip_pitch_90():
    """Both legs turned by hip pitch q1 = +90 deg, the other joints zero."""
    return np.tile([0.5 * np.pi, 0.0, 0.0, 0.0, 0.0], 2)


# -- the paper's Lagrange-Euler form equals Pinocchio ---------------------------------------

@pytest.mark.parametrize('quantity', ['mass_matrix', 'coriolis_centrifugal', 'gravity',
                                      'inverse_dynamics'])
def test_lagrange_euler_equals_pinocchio(robot, lagrange_euler, states, quantity):
    arguments = {'mass_matrix': lambda q, qd, qdd: (q,),
                 'coriolis_centrifugal': lambda q, qd, qdd: (q, qd),
                 'gravity': lambda q, qd, qdd: (q,),
                 'inverse_dynamics': lambda q, qd, qdd: (q, qd, qdd)}[quantity]
    for index, state in enumerate(states):
        args = arguments(*state)
        assert_close(getattr(lagrange_euler, quantity)(*args), getattr(robot, quantity)(*args),
                     REL, f'{quantity}, state {index}')


def test_lagrange_euler_energies_equal_pinocchio(robot, lagrange_euler, states):
    # The two terms of the Lagrangian (eq. 8) against Pinocchio's energies.
    for q, qd, _ in states:
        assert lagrange_euler.kinetic_energy(q, qd) == pytest.approx(
            robot.kinetic_energy(q, qd), rel=REL, abs=1e-12)
        assert lagrange_euler.potential_energy(q) == pytest.approx(
            robot.potential_energy(q), rel=REL, abs=1e-12)


# -- structure of M, C, h -------------------------------------------------------------------

def test_mass_matrix_symmetric_positive_definite(robot, lagrange_euler, states):
    for q, _, _ in states:
        # The L-E traces are not symmetrised: symmetry is a property of the formulas.
        m_le = lagrange_euler.mass_matrix(q)
        assert_close(m_le, m_le.T, 1e-12)
        for m in (m_le, robot.mass_matrix(q)):
            np.linalg.cholesky(m)          # raises LinAlgError unless positive definite
            assert np.linalg.eigvalsh(m).min() > 0.0


def test_legs_do_not_couple(robot, states):
    rng = np.random.default_rng(SEED + 1)
    for q, qd, qdd in states:
        m = robot.mass_matrix(q)
        right, left = leg_block('right'), leg_block('left')
        assert np.all(np.abs(m[right, left]) < 1e-15)
        assert np.all(np.abs(m[left, right]) < 1e-15)
        # Changing one leg's state leaves the other leg's torques alone.
        q2, qd2, qdd2 = q.copy(), qd.copy(), qdd.copy()
        q2[left] = rng.uniform(-np.pi, np.pi, N_LEG_JOINTS)
        qd2[left] = rng.normal(0.0, 2.0, N_LEG_JOINTS)
        qdd2[left] = rng.normal(0.0, 2.0, N_LEG_JOINTS)
        assert_close(robot.inverse_dynamics(q2, qd2, qdd2)[right],
                     robot.inverse_dynamics(q, qd, qdd)[right], 1e-14)


def test_mirrored_legs_have_identical_dynamics(robot, states):
    # The same joint state on both legs gives mirror-image motions, which have the same
    # kinetic energy, and gravity (-z) lies in the mirror plane: the same Lagrangian, so the
    # same M, h and G per leg.
    right, left = leg_block('right'), leg_block('left')
    for q, qd, _ in states:
        q = np.tile(q[right], 2)
        qd = np.tile(qd[right], 2)
        m = robot.mass_matrix(q)
        assert_close(m[left, left], m[right, right], 1e-12)
        h = robot.coriolis_centrifugal(q, qd)
        assert_close(h[left], h[right], 1e-12)
        g = robot.gravity(q)
        assert_close(g[left], g[right], 1e-12)


def test_mdot_minus_2c_is_skew_symmetric(robot, states):
    for q, qd, _ in states:
        step = FD_STEP / max(1.0, np.linalg.norm(qd))
        m_dot = (robot.mass_matrix(q + step * qd) - robot.mass_matrix(q - step * qd)) / (2 * step)
        n = m_dot - 2.0 * robot.coriolis_matrix(q, qd)
        scale = float(np.max(np.abs(m_dot)))
        assert scale > 1e-6     # not vacuous
        assert_close(n + n.T, np.zeros_like(n), FD_REL, scale=scale)


def test_coriolis_matrix_times_velocity_is_h(robot, lagrange_euler, states):
    for q, qd, _ in states:
        c_qd = robot.coriolis_matrix(q, qd) @ qd
        assert_close(c_qd, lagrange_euler.coriolis_centrifugal(q, qd), REL)
        assert_close(c_qd, robot.coriolis_centrifugal(q, qd), REL)


# -- gravity and the potential --------------------------------------------------------------

def test_gravity_is_gradient_of_potential(robot, lagrange_euler, states):
    for q, _, _ in states:
        grad = central_difference(robot.potential_energy, q)
        assert_close(robot.gravity(q), grad, FD_REL)
        assert_close(lagrange_euler.gravity(q), grad, FD_REL)


def test_potential_energy_by_hand(robot, lagrange_euler, states):
    # V = sum_i m_i g z_i with z_i the torso-frame height of the com of link i: the midpoint
    # of the origins of DH frames i-1 and i (numpy DH kinematics).
    description = robot.description
    masses = np.array(description.link_masses)
    for q, _, _ in states:
        energy = 0.0
        for leg in LEGS:
            origins = robot.link_frames(q[leg_block(leg)], leg, 'torso')[:, :3, 3]
            com_heights = 0.5 * (origins[:-1, 2] + origins[1:, 2])
            energy += description.gravity * float(masses @ com_heights)
        assert robot.potential_energy(q) == pytest.approx(energy, rel=1e-12, abs=1e-14)
        assert lagrange_euler.potential_energy(q) == pytest.approx(energy, rel=1e-12, abs=1e-14)


def test_gravity_zero_in_zero_pose(robot, lagrange_euler):
    # In the zero pose every leg hangs on the vertical through its hip point (DH frame 0
    # coordinates (0, -y, l1)), and link 1's com lies on the pitch axis z0 itself. G_i is the
    # triple product (w_i, c_j - o_{i-1}, g) summed over the distal links: joints 1, 3, 4, 5
    # have horizontal axes through or across that vertical, so every lever c_j - o_{i-1} is
    # the sum of a part along w_i and a vertical part, and joint 2 (hip yaw) turns about the
    # vertical itself. Hence G = 0 for all ten joints, not only the sagittal ones.
    q = np.zeros(N_JOINTS)
    for gravity in (robot.gravity(q), lagrange_euler.gravity(q)):
        np.testing.assert_allclose(gravity, np.zeros(N_JOINTS), rtol=0, atol=1e-12)
    # A vertical toe load acts along the same line: it needs no holding torque either.
    weight = robot.description.gravity * sum(robot.description.link_masses)
    for leg in LEGS:
        tau = robot.static_torques(q, {leg: np.array([0.0, 0.0, weight])})
        np.testing.assert_allclose(tau, np.zeros(N_JOINTS), rtol=0, atol=1e-12)


def test_hip_yaw_gravity_zero_when_its_axis_is_vertical(robot, lagrange_euler, states):
    # z1 = Rz(q1) Rx(90 deg) z = -y0 when q1 = 0 (whatever q2..q5): hip yaw then turns about
    # the vertical, which changes no height, so G2 = 0.
    for q, _, _ in states:
        q = q.copy()
        q[[0, 5]] = 0.0
        for gravity in (robot.gravity(q), lagrange_euler.gravity(q)):
            assert np.all(np.abs(gravity[[1, 6]]) < 1e-12)
        assert np.max(np.abs(robot.gravity(q))) > 1e-3      # the rest is not zero


def expected_gravity_hip_pitch_90(description):
    """
    Hand-derived G (5,) of a leg with q = (90 deg, 0, 0, 0, 0) [N m].

    In the zero pose the leg hangs along -y0 from the hip point (0, 0, l1) of DH frame 0:
    link 1 (length l1) lies on the pitch axis z0, and links 2..5 follow downwards with their
    coms at r_2 = l2/2, r_3 = l2 + l3/2, r_4 = l2 + l3 + l4/2, r_5 = l2 + l3 + l4 + l5/2 below
    the hip point. Rz(90 deg) about z0 turns -y0 into +x0: the leg points forward,
    horizontally. Turning it on by +d about z0 lifts every point at distance r by r d
    (Rz(d) x0 = x0 + d y0, y0 up), so G1 = dV/dq1 = g sum_i m_i r_i (link 1: r = 0).
    Joint 2 (axis z1, now along the leg) and joint 3 (axis z2 = -x0 turned to -y0, vertical)
    change no height: G2 = G3 = 0. Knee and ankle turn about z3 = z4 = -z0, which lowers
    the distal coms: G4 = -g (m4 l4/2 + m5 (l4 + l5/2)), G5 = -g m5 l5/2. The mirrored left
    leg has the same torques.
    """
    _, l2, l3, l4, l5 = description.link_lengths
    _, m2, m3, m4, m5 = description.link_masses
    g = description.gravity
    hip = m2 * l2 / 2 + m3 * (l2 + l3 / 2) + m4 * (l2 + l3 + l4 / 2) + m5 * (l2 + l3 + l4 + l5 / 2)
    return g * np.array([hip, 0.0, 0.0, -(m4 * l4 / 2 + m5 * (l4 + l5 / 2)), -m5 * l5 / 2])


def test_gravity_hip_pitch_90_by_hand(robot, lagrange_euler):
    expected = np.tile(expected_gravity_hip_pitch_90(robot.description), 2)
    # Table 4 numbers: g (3*0.01 + 2*0.025 + 1*0.045 + 0.5*0.07) = 0.16 g.
    assert expected[0] == pytest.approx(0.16 * 9.81, rel=1e-12)
    for gravity in (robot.gravity(hip_pitch_90()), lagrange_euler.gravity(hip_pitch_90())):
        np.testing.assert_allclose(gravity, expected, rtol=0, atol=1e-12)


# -- energy and power -----------------------------------------------------------------------

def test_kinetic_energy_is_quadratic_form_of_m(robot, lagrange_euler, states):
    for q, qd, _ in states:
        energy = 0.5 * qd @ lagrange_euler.mass_matrix(q) @ qd
        assert robot.kinetic_energy(q, qd) == pytest.approx(energy, rel=1e-12)


def test_power_balance_under_forward_dynamics(robot, states):
    # d/dt (T + V) = qd^T tau along the motion qdd = FD(q, qd, tau). E at t +- dt from the
    # second-order Taylor step of q and qd; the central difference is exact to O(dt^2). The
    # distal links are light (M's smallest eigenvalue ~ 4e-5 kg m^2), so qdd reaches ~1e5
    # rad/s^2 and the step must be short.
    rng = np.random.default_rng(SEED + 2)
    dt = 1e-7   # s
    for q, qd, _ in states:
        tau = rng.normal(0.0, 2.0, N_JOINTS)
        qdd = robot.forward_dynamics(q, qd, tau)

        def energy(sign):
            q_t = q + sign * dt * qd + 0.5 * dt ** 2 * qdd
            qd_t = qd + sign * dt * qdd
            return robot.kinetic_energy(q_t, qd_t) + robot.potential_energy(q_t)

        power = (energy(1.0) - energy(-1.0)) / (2.0 * dt)
        scale = np.abs(qd) @ np.abs(tau)
        assert power == pytest.approx(qd @ tau, abs=1e-7 * scale)


def test_lagrange_euler_inverts_forward_dynamics(robot, lagrange_euler, states):
    rng = np.random.default_rng(SEED + 3)
    for q, qd, _ in states:
        tau = rng.normal(0.0, 2.0, N_JOINTS)
        qdd = robot.forward_dynamics(q, qd, tau)
        assert_close(lagrange_euler.inverse_dynamics(q, qd, qdd), tau, REL)


def test_mass_scaling_is_linear(robot, lagrange_euler, states):
    scale = 2.5
    scaled_description = robot.description.with_mass_scale(scale)
    scaled_robot = Robot(scaled_description)
    scaled_le = LagrangeEuler(scaled_description)
    for q, qd, _ in states[:6]:
        for model, scaled in ((robot, scaled_robot), (lagrange_euler, scaled_le)):
            assert_close(scaled.mass_matrix(q), scale * model.mass_matrix(q), 1e-12)
            assert_close(scaled.coriolis_centrifugal(q, qd),
                         scale * model.coriolis_centrifugal(q, qd), 1e-12)
            assert_close(scaled.gravity(q), scale * model.gravity(q), 1e-12)


# -- static torques -------------------------------------------------------------------------

def test_static_torques_without_load_are_gravity(robot, lagrange_euler, states):
    for q, _, _ in states:
        assert_close(robot.static_torques(q), lagrange_euler.gravity(q), REL)


def test_static_torques_with_toe_force(robot, lagrange_euler, states):
    rng = np.random.default_rng(SEED + 4)
    for index, (q, _, _) in enumerate(states):
        leg = LEGS[index % 2]
        other = LEGS[1 - index % 2]
        force = rng.normal(0.0, 10.0, 3)    # N, torso axes
        block = leg_block(leg)

        # Virtual work: the torque of a toe force is the gradient of F . p_toe(q).
        def work(q_leg):
            return force @ robot.fk(q_leg, leg, 'torso')[:3, 3]

        jt_f = central_difference(work, q[block])
        assert_close(robot.jacobian(q[block], leg, 'torso')[:3].T @ force, jt_f, FD_REL)

        tau = robot.static_torques(q, {leg: force})
        gravity = lagrange_euler.gravity(q)
        assert_close(tau[block], gravity[block] - jt_f, FD_REL)
        assert_close(tau[leg_block(other)], gravity[leg_block(other)], REL)


def test_vertical_toe_force_hip_pitch_90_by_hand(robot):
    # The forward-pointing leg of the hip-pitch-90 pose, held up at the toe by a vertical
    # force equal to its weight W. The toe lies at L = l2 + l3 + l4 + l5 from the hip point
    # along x0; lifting it does virtual work W dz_toe with dz_toe/dq1 = L, dz_toe/dq4 = -(l4 +
    # l5), dz_toe/dq5 = -l5 and 0 for joints 2 and 3 (see expected_gravity_hip_pitch_90), so
    # tau = G - W (L, 0, 0, -(l4 + l5), -l5).
    description = robot.description
    _, l2, l3, l4, l5 = description.link_lengths
    weight = description.gravity * sum(description.link_masses)
    lever = np.array([l2 + l3 + l4 + l5, 0.0, 0.0, -(l4 + l5), -l5])
    expected_leg = expected_gravity_hip_pitch_90(description) - weight * lever
    gravity_leg = expected_gravity_hip_pitch_90(description)
    for leg, other in (('right', 'left'), ('left', 'right')):
        tau = robot.static_torques(hip_pitch_90(), {leg: np.array([0.0, 0.0, weight])})
        np.testing.assert_allclose(tau[leg_block(leg)], expected_leg, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tau[leg_block(other)], gravity_leg, rtol=0, atol=1e-12)
