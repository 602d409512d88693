"""
Forward kinematics, Jacobians and inverse kinematics against independent truths.

Truths used here, none of them the code under test:
- an independent DH chain built from elementary matrices and Table 1 as typed in DESIGN.md
  (not ``dh_matrix`` nor ``RobotDescription.dh_table``), and the DESIGN.md base frame;
- Pinocchio's frame placements and frame Jacobians of the model built in code;
- closed-form geometry read off the DESIGN.md description (zero pose, planar leg, mirror);
- central finite differences of forward kinematics.
"""

from __future__ import annotations


import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_robot
from biped_control.config import LEGS
from biped_control.kinematics import LegKinematics

#: Reflection through the torso's x-z plane (DESIGN.md §1: the left leg is the mirror image).
S3 = np.diag([1.0, -1.0, 1.0])
S4 = np.diag([1.0, -1.0, 1.0, 1.0])

#: Table 1 of the paper as typed in DESIGN.md: theta offset [deg], alpha [deg]; d_i and a_i
#: are filled with (l1, l2, 0, 0, 0) and (0, 0, l3, l4, l5).
TABLE1_OFFSET_DEG = (0.0, 90.0, -90.0, 0.0, 0.0)
TABLE1_ALPHA_DEG = (90.0, -90.0, 90.0, 0.0, 0.0)

ATOL_FK = 1e-12     # m, rad: two exact formulations of the same products
ATOL_FD = 1e-8      # central differences with h = 1e-6 rad: error ~ h^2 * |d3 p| ~ 1e-13
FD_STEP = 1e-6      # rad
IK_TOL = 1e-6       # m for positions, residual; the solver stops at 1e-7 m / 1e-6 rad
IK_ROT_TOL = 1e-5   # rad


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture(scope='module')
def lengths(robot):
    return np.asarray(robot.description.link_lengths)


@pytest.fixture(scope='module')
def limits(robot):
    return robot.description.lower_limits, robot.description.upper_limits


def _samples(limits, n, seed, beyond=False):
    """Return n joint vectors (n, 5): uniform within the limits, or in [-pi, pi] if `beyond`."""
    rng = np.random.default_rng(seed)
    if beyond:
        return rng.uniform(-np.pi, np.pi, size=(n, 5))
    return rng.uniform(limits[0], limits[1], size=(n, 5))


# -- independent references ---------------------------------------------------------------------

def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def _translation(x, y, z):
    out = np.eye(4)
    out[:3, 3] = (x, y, z)
    return out


def _design_base(leg):
    """DH frame 0 in the torso frame per DESIGN.md: right x0 forward, y0 up, z0 right."""
    forward, up, right = np.array([1.0, 0, 0]), np.array([0, 0, 1.0]), np.array([0, -1.0, 0])
    base = np.eye(4)
    base[:3, :3] = np.column_stack([forward, up, right])
    return base if leg == 'right' else S4 @ base @ S4


def _reference_frames(lengths, q, leg):
    """DH frames 0..5 (6, 4, 4) in the torso frame: A_i = Rz(theta) Tz(d) Tx(a) Rx(alpha)."""
    l1, l2, l3, l4, l5 = lengths
    d = (l1, l2, 0.0, 0.0, 0.0)
    a = (0.0, 0.0, l3, l4, l5)
    frames = [_design_base('right')]
    for i in range(5):
        theta = q[i] + np.radians(TABLE1_OFFSET_DEG[i])
        step = (_rz(theta) @ _translation(0, 0, d[i]) @ _translation(a[i], 0, 0)
                @ _rx(np.radians(TABLE1_ALPHA_DEG[i])))
        frames.append(frames[-1] @ step)
    frames = np.array(frames)
    return frames if leg == 'right' else S4 @ frames @ S4


def _q10(q, leg, other=None):
    """Whole-body joint vector with `q` on `leg` and `other` (default zeros) on the other."""
    full = np.zeros(10) if other is None else np.tile(other, 2)
    start = LEGS.index(leg) * 5
    full[start:start + 5] = q
    return full


def _rotation_angle(r_a, r_b):
    """Angle [rad] of the rotation between two rotation matrices."""
    return float(np.arccos(np.clip(0.5 * (np.trace(r_a.T @ r_b) - 1.0), -1.0, 1.0)))


def _vee(skew):
    return np.array([skew[2, 1], skew[0, 2], skew[1, 0]])


# -- forward kinematics -------------------------------------------------------------------------

@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('beyond', [False, True], ids=['within', 'beyond'])
def test_fk_matches_independent_dh_chain(robot, lengths, limits, leg, beyond):
    for q in _samples(limits, 50, seed=1 + beyond, beyond=beyond):
        np.testing.assert_allclose(robot.link_frames(q, leg, 'torso'),
                                   _reference_frames(lengths, q, leg), atol=ATOL_FK)


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('beyond', [False, True], ids=['within', 'beyond'])
def test_fk_matches_pinocchio_frames(robot, limits, leg, beyond):
    model, data = robot.model, robot.data
    frame_ids = [model.getFrameId(f'{leg}_dh{i}') for i in range(6)]
    toe_id = model.getFrameId(f'{leg}_toe')
    rng = np.random.default_rng(7)
    for q in _samples(limits, 50, seed=3 + beyond, beyond=beyond):
        # The other leg's joints are random too: they must not move this leg.
        pin.framesForwardKinematics(model, data, _q10(q, leg, rng.uniform(-3, 3, 5)))
        frames = robot.link_frames(q, leg, 'torso')
        for i, frame_id in enumerate(frame_ids):
            np.testing.assert_allclose(frames[i], data.oMf[frame_id].homogeneous,
                                       atol=ATOL_FK, err_msg=f'{leg}_dh{i}')
        np.testing.assert_allclose(robot.fk(q, leg), data.oMf[toe_id].homogeneous,
                                   atol=ATOL_FK, err_msg=f'{leg}_toe')


@pytest.mark.parametrize('leg', LEGS)
def test_zero_pose_is_a_straight_leg_below_the_hip(robot, lengths, leg):
    # DESIGN: frame 0 at the torso middle, l1 lateral (right leg: -y torso), then l2..l5 hang
    # straight down along -z; a_5 lies along x_5, so the foot axis x_5 points down.
    l1, l2, l3, l4, l5 = lengths
    side = -1.0 if leg == 'right' else 1.0
    origins = robot.link_frames(np.zeros(5), leg)[:, :3, 3]
    expected = [[0, 0, 0], [0, side * l1, 0], [0, side * l1, -l2], [0, side * l1, -l2 - l3],
                [0, side * l1, -l2 - l3 - l4], [0, side * l1, -l2 - l3 - l4 - l5]]
    np.testing.assert_allclose(origins, expected, atol=ATOL_FK)
    toe = robot.fk(np.zeros(5), leg)
    np.testing.assert_allclose(toe[:3, 3], [0.0, side * l1, -(l2 + l3 + l4 + l5)], atol=ATOL_FK)
    np.testing.assert_allclose(toe[:3, 0], [0.0, 0.0, -1.0], atol=ATOL_FK)


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('beyond', [False, True], ids=['within', 'beyond'])
def test_planar_leg_is_a_two_link_arm_plus_foot(robot, lengths, limits, leg, beyond):
    # With q2 = q3 = 0 the leg lies in the plane y = -+l1. The hip pitch axis is z0 (-y torso
    # on the right leg), knee and ankle axes are +y: a positive q1 swings the leg forward, a
    # positive q4 or q5 bends back. The thigh l2 + l3 makes angle q1 with the downward
    # vertical, the shank l4 angle q1 - q4, the foot l5 angle psi = q1 - q4 - q5.
    l1, l2, l3, l4, l5 = lengths
    side = -1.0 if leg == 'right' else 1.0
    for q in _samples(limits, 50, seed=5 + beyond, beyond=beyond):
        q = q * np.array([1, 0, 0, 1, 1])
        q1, q4, q5 = q[0], q[3], q[4]
        psi = q1 - q4 - q5
        x = (l2 + l3) * np.sin(q1) + l4 * np.sin(q1 - q4) + l5 * np.sin(psi)
        z = -((l2 + l3) * np.cos(q1) + l4 * np.cos(q1 - q4) + l5 * np.cos(psi))
        toe = robot.fk(q, leg)
        np.testing.assert_allclose(toe[:3, 3], [x, side * l1, z], atol=ATOL_FK)
        np.testing.assert_allclose(toe[:3, 0], [np.sin(psi), 0.0, -np.cos(psi)], atol=ATOL_FK)


@pytest.mark.parametrize('beyond', [False, True], ids=['within', 'beyond'])
def test_left_leg_is_the_mirror_image(robot, limits, beyond):
    for q in _samples(limits, 50, seed=9 + beyond, beyond=beyond):
        right, left = robot.link_frames(q, 'right'), robot.link_frames(q, 'left')
        np.testing.assert_allclose(left[:, :3, 3], right[:, :3, 3] @ S3, atol=ATOL_FK)
        np.testing.assert_allclose(robot.fk(q, 'left')[:3, 3], S3 @ robot.fk(q, 'right')[:3, 3],
                                   atol=ATOL_FK)
        # A mirrored rotation about w by +q is a rotation about -S w by +q, so joint axes
        # mirror with a flip: angular columns -S w, linear columns S v.
        j_right, j_left = robot.jacobian(q, 'right'), robot.jacobian(q, 'left')
        np.testing.assert_allclose(j_left[:3], S3 @ j_right[:3], atol=ATOL_FK)
        np.testing.assert_allclose(j_left[3:], -S3 @ j_right[3:], atol=ATOL_FK)


def _pinocchio_axes(robot, q, leg):
    """Joint axes (5, 3) of `leg` in torso axes: angular columns of Pinocchio's Jacobian."""
    return robot.toe_jacobian(_q10(q, leg), leg)[3:, robot.leg_slice(leg)].T


@pytest.mark.parametrize('leg', LEGS)
def test_joint_axes_match_the_design(robot, limits, leg):
    x, y, z = np.eye(3)
    # Hip pitch, knee and ankle are parallel pitch axes (along torso y) whenever q2 = q3 = 0.
    for q in _samples(limits, 30, seed=11):
        q = q * np.array([1, 0, 0, 1, 1])
        axes = _pinocchio_axes(robot, q, leg)
        for j in (0, 3, 4):
            assert abs(axes[j] @ y) == pytest.approx(1.0, abs=ATOL_FK), f'joint {j + 1}'
        np.testing.assert_allclose(axes, robot.jacobian(q, leg)[3:].T, atol=ATOL_FK)
    # In the zero pose the hip yaw axis is vertical (along the leg), the hip roll axis along x.
    axes = _pinocchio_axes(robot, np.zeros(5), leg)
    assert abs(axes[1] @ z) == pytest.approx(1.0, abs=ATOL_FK)
    assert abs(axes[2] @ x) == pytest.approx(1.0, abs=ATOL_FK)
    # Hip pitch never changes direction (first joint), and the hip yaw axis is vertical for
    # any yaw and roll as long as the hip pitch is zero.
    for q in _samples(limits, 30, seed=12):
        assert abs(_pinocchio_axes(robot, q, leg)[0] @ y) == pytest.approx(1.0, abs=ATOL_FK)
        q[0] = 0.0
        assert abs(_pinocchio_axes(robot, q, leg)[1] @ z) == pytest.approx(1.0, abs=ATOL_FK)


@pytest.mark.parametrize('leg', LEGS)
def test_dh_and_torso_frames_differ_by_the_design_base(robot, limits, leg):
    base = _design_base(leg)
    assert np.linalg.det(base[:3, :3]) == pytest.approx(1.0)
    if leg == 'left':   # mirrored: x0 forward, y0 down, z0 left (a proper frame)
        np.testing.assert_allclose(base[:3, :3], np.column_stack([[1, 0, 0], [0, 0, -1],
                                                                  [0, 1, 0]]))
    for q in _samples(limits, 20, seed=13):
        np.testing.assert_allclose(robot.fk(q, leg, 'torso'), base @ robot.fk(q, leg, 'dh'),
                                   atol=ATOL_FK)
        np.testing.assert_allclose(robot.link_frames(q, leg, 'dh')[0], np.eye(4))


# -- Jacobian -----------------------------------------------------------------------------------

@pytest.mark.parametrize('leg', LEGS)
def test_jacobian_matches_pinocchio(robot, limits, leg):
    other = slice(5, 10) if leg == 'right' else slice(0, 5)
    for q in _samples(limits, 30, seed=17):
        jac = robot.toe_jacobian(_q10(q, leg, np.full(5, 0.3)), leg)
        np.testing.assert_allclose(robot.jacobian(q, leg, 'torso'), jac[:, robot.leg_slice(leg)],
                                   atol=ATOL_FK)
        np.testing.assert_array_equal(jac[:, other], 0.0)


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('frame', ['torso', 'dh'])
def test_jacobian_matches_finite_differences(robot, limits, leg, frame):
    for q in _samples(limits, 20, seed=19):
        jac = robot.jacobian(q, leg, frame)
        rot = robot.fk(q, leg, frame)[:3, :3]
        for i in range(5):
            dq = np.zeros(5)
            dq[i] = FD_STEP
            plus, minus = robot.fk(q + dq, leg, frame), robot.fk(q - dq, leg, frame)
            velocity = (plus[:3, 3] - minus[:3, 3]) / (2 * FD_STEP)
            rot_dot = (plus[:3, :3] - minus[:3, :3]) / (2 * FD_STEP)
            omega = _vee(rot_dot @ rot.T)
            np.testing.assert_allclose(jac[:3, i], velocity, atol=ATOL_FD)
            np.testing.assert_allclose(jac[3:, i], omega, atol=ATOL_FD)


@pytest.mark.parametrize('leg', LEGS)
def test_jacobian_in_dh_frame_is_the_rotated_torso_jacobian(robot, limits, leg):
    rot = _design_base(leg)[:3, :3]
    for q in _samples(limits, 20, seed=23):
        jac_torso, jac_dh = robot.jacobian(q, leg, 'torso'), robot.jacobian(q, leg, 'dh')
        np.testing.assert_allclose(jac_dh[:3], rot.T @ jac_torso[:3], atol=ATOL_FK)
        np.testing.assert_allclose(jac_dh[3:], rot.T @ jac_torso[3:], atol=ATOL_FK)


# -- inverse kinematics: the paper's path 1 ------------------------------------------------------

def _wrap(angle):
    return (angle + np.pi) % (2 * np.pi) - np.pi


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('frame', ['torso', 'dh'])
def test_path1_round_trips_with_both_knee_branches(robot, limits, leg, frame):
    for q in _samples(limits, 100, seed=29):
        q = q * np.array([1, 0, 0, 1, 1])
        target = robot.fk(q, leg, frame)
        solutions = robot.ik_path1(target, leg, frame)
        assert len(solutions) == 2
        for solution in solutions:
            np.testing.assert_allclose(robot.fk(solution, leg, frame), target, atol=1e-9)
            np.testing.assert_array_equal(solution[1:3], 0.0)
        knees = sorted(s[3] for s in solutions)
        np.testing.assert_allclose(knees, [-q[3], q[3]], atol=1e-9)
        assert min(np.max(np.abs(_wrap(s - q))) for s in solutions) < 1e-9


@pytest.mark.parametrize('leg', LEGS)
def test_path1_rejects_poses_off_the_sagittal_plane(robot, lengths, limits, leg):
    l1, l2, l3, l4, l5 = lengths
    for q in _samples(limits, 30, seed=31):
        rolled = q * np.array([1, 0, 1, 1, 1])          # hip roll: toe leaves y = -+l1
        rolled[2] = max(rolled[2], np.radians(5.0))
        assert robot.ik_path1(robot.fk(rolled, leg), leg) == []
        yawed = q * np.array([1, 1, 0, 1, 1])           # hip yaw: the foot axis turns
        yawed[1] = np.radians(30.0)
        assert robot.ik_path1(robot.fk(yawed, leg), leg) == []
        shifted = robot.fk(q * np.array([1, 0, 0, 1, 1]), leg)
        shifted[1, 3] += 0.01                            # 1 cm sideways
        assert robot.ik_path1(shifted, leg) == []
    too_far = robot.fk(np.zeros(5), leg)
    too_far[2, 3] -= 0.01                                # 1 cm below the straight leg
    assert robot.ik_path1(too_far, leg) == []


# -- inverse kinematics: the numeric solver --------------------------------------------------

@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('kind', ['position', 'pose'])
@pytest.mark.parametrize('frame', ['torso', 'dh'])
def test_numeric_ik_round_trips(robot, limits, leg, kind, frame):
    lower, upper = limits
    failures = []
    for k, q in enumerate(_samples(limits, 100, seed=37)):
        pose = robot.fk(q, leg, frame)
        target = pose[:3, 3] if kind == 'position' else pose
        result = robot.ik(target, leg, frame)
        if not result.success:
            failures.append((k, result.residual, result.message))
            continue
        assert result.residual < IK_TOL
        assert np.all(result.q >= lower) and np.all(result.q <= upper)
        reached = robot.fk(result.q, leg, frame)
        np.testing.assert_allclose(reached[:3, 3], pose[:3, 3], atol=IK_TOL)
        if kind == 'pose':
            assert _rotation_angle(reached[:3, :3], pose[:3, :3]) < IK_ROT_TOL
    assert not failures, f'{len(failures)} of 100 reachable targets failed: {failures[:3]}'


@pytest.mark.parametrize('leg', LEGS)
def test_ik_far_target_reports_the_distance_to_the_workspace(robot, lengths, leg):
    # Every toe lies within R = l2 + l3 + l4 + l5 of the hip (origin of DH frame 1), and the
    # straight zero pose reaches the point R straight below it. A target 1 m below the hip
    # is therefore exactly 1 m - R from the reachable set, nearest the zero pose.
    reach = float(np.sum(lengths[1:]))
    hip = robot.link_frames(np.zeros(5), leg)[1, :3, 3]
    result = robot.ik(hip - np.array([0.0, 0.0, 1.0]), leg)
    assert not result.success
    assert 'unreachable' in result.message
    assert np.isfinite(result.residual)
    assert result.residual >= 1.0 - reach - 1e-12        # no toe can be nearer
    assert result.residual == pytest.approx(1.0 - reach, abs=1e-6)
    np.testing.assert_allclose(robot.fk(result.q, leg)[:3, 3], hip - [0, 0, reach], atol=1e-6)


@pytest.mark.parametrize('leg', LEGS)
def test_ik_target_excluded_by_the_limits(robot, lengths, limits, leg):
    # 5 cm above the hip is within the reach sphere (R = 8 cm) but not reachable: the thigh
    # l2 points down within |q1| <= 45 deg, so toe_z <= hip_z - l2 cos(max |q1|) + l3 + l4 + l5.
    l1, l2, l3, l4, l5 = lengths
    hip = robot.link_frames(np.zeros(5), leg)[1, :3, 3]
    target = hip + np.array([0.0, 0.0, 0.05])
    max_pitch = max(abs(limits[0][0]), abs(limits[1][0]))
    z_max = -l2 * np.cos(max_pitch) + l3 + l4 + l5
    assert np.linalg.norm(target - hip) < np.sum(lengths[1:])
    result = robot.ik(target, leg)
    assert not result.success and result.message
    assert result.residual >= 0.05 - z_max - 1e-12
    # The solver's nearest miss is no worse than the nearest of 10^4 sampled toes (which
    # bounds the true distance to the reachable set from above).
    toes = LegKinematics(robot.description, leg).toe_position(
        _samples(limits, 10_000, seed=41), 'torso')
    assert result.residual <= np.min(np.linalg.norm(toes - target, axis=1)) + 1e-9
    np.testing.assert_allclose(np.linalg.norm(robot.fk(result.q, leg)[:3, 3] - target),
                               result.position_error, atol=1e-12)


_TARGET_Q = np.full(5, 0.2)
BAD_CALLS = {
    'fk short q': lambda r: r.fk(np.zeros(4)),
    'fk leg': lambda r: r.fk(np.zeros(5), 'middle'),
    'fk frame': lambda r: r.fk(np.zeros(5), 'right', 'world'),
    'jacobian frame': lambda r: r.jacobian(np.zeros(5), 'right', 'world'),
    'link_frames q': lambda r: r.link_frames(np.zeros((5, 1))),
    'ik 2-vector': lambda r: r.ik(np.zeros(2)),
    'ik 4x3': lambda r: r.ik(np.zeros((4, 3))),
    'ik NaN': lambda r: r.ik(np.array([0.0, np.nan, -0.05])),
    'ik Inf pose': lambda r: r.ik(np.where(np.eye(4) > 0, np.inf, r.fk(_TARGET_Q))),
    'ik leg': lambda r: r.ik(r.fk(_TARGET_Q), 'middle'),
    'ik frame': lambda r: r.ik(r.fk(_TARGET_Q), 'right', 'world'),
    'path1 leg': lambda r: r.ik_path1(r.fk(_TARGET_Q), 'middle'),
    'path1 frame': lambda r: r.ik_path1(r.fk(_TARGET_Q), 'right', 'world'),
    'toe_jacobian leg': lambda r: r.toe_jacobian(np.zeros(10), 'middle'),
}


@pytest.mark.parametrize('call', BAD_CALLS.values(), ids=BAD_CALLS.keys())
def test_bad_inputs_raise_value_error(robot, call):
    with pytest.raises(ValueError):
        call(robot)


def test_path1_bad_shape_raises_value_error(robot):
    with pytest.raises(ValueError):
        robot.ik_path1(np.zeros(3), 'right', 'dh')


def test_ik_bad_seed_raises_value_error(robot):
    target = robot.fk(np.full(5, 0.2))[:3, 3]
    with pytest.raises(ValueError):
        robot.ik(target, 'right', seed=np.array([0.1]))
