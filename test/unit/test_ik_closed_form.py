"""
The closed-form IK of a general toe pose (`Robot.ik_closed_form`) against independent truths.

Truths, none of them the code under test:
- a DH chain multiplied out from elementary matrices and Table 1 as typed in DESIGN.md, with
  the DESIGN.md base frame and the mirror image for the left leg (FK of every solution);
- the joint vector the pose was made from (it must be among the solutions);
- the numeric Levenberg-Marquardt solver (`Robot.ik`), and a search from hundreds of random
  starts over the whole circle (no solution may exist that the closed form misses);
- the path-1 closed form (`Robot.ik_path1`) on its own family, where two knee branches exist.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biped_control import load_robot
from biped_control.config import LEGS
from biped_control.ik import LegIK

POSES = 2000            # random poses per leg and frame
ATOL = 1e-9             # m and rotation-matrix entries: FK of every solution
S4 = np.diag([1.0, -1.0, 1.0, 1.0])
#: Torso <- right DH frame 0 (DESIGN.md: x0 forward, y0 up, z0 right).
BASE = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0],
                 [0.0, 0.0, 0.0, 1.0]])


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1.0, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1]])


def _shift(x=0.0, z=0.0):
    out = np.eye(4)
    out[0, 3], out[2, 3] = x, z
    return out


def _table1_fk(q, lengths, leg, frame):
    """Toe pose from Table 1 of DESIGN.md, multiplied out factor by factor."""
    l1, l2, l3, l4, l5 = lengths
    h = np.pi / 2
    pose = (_rz(q[0]) @ _shift(z=l1) @ _rx(h) @ _rz(q[1] + h) @ _shift(z=l2) @ _rx(-h)
            @ _rz(q[2] - h) @ _shift(x=l3) @ _rx(h) @ _rz(q[3]) @ _shift(x=l4)
            @ _rz(q[4]) @ _shift(x=l5))
    if frame == 'torso':
        pose = BASE @ pose
    return S4 @ pose @ S4 if leg == 'left' else pose


def _wrap(angles):
    return np.pi - (np.pi - np.asarray(angles)) % (2.0 * np.pi)


@pytest.fixture(scope='module')
def robot():
    return load_robot()


@pytest.fixture(scope='module')
def lengths(robot):
    return np.asarray(robot.description.link_lengths)


def _samples(robot, n, seed):
    rng = np.random.default_rng(seed)
    return rng.uniform(robot.description.lower_limits, robot.description.upper_limits,
                       size=(n, 5))


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('frame', ['torso', 'dh'])
def test_every_solution_reproduces_the_pose(robot, lengths, leg, frame):
    missing = []
    for k, q in enumerate(_samples(robot, POSES, seed=41)):
        pose = _table1_fk(q, lengths, leg, frame)
        solutions = robot.ik_closed_form(pose, leg, frame)
        for solution in solutions:
            np.testing.assert_allclose(_table1_fk(solution, lengths, leg, frame), pose,
                                       rtol=0, atol=ATOL)
        if not any(np.max(np.abs(_wrap(s - q))) < 1e-8 for s in solutions):
            missing.append(k)
    assert missing == []


@pytest.mark.parametrize('leg', LEGS)
def test_numeric_solver_lands_on_a_closed_form_solution(robot, leg):
    for q in _samples(robot, 100, seed=43):
        pose = robot.fk(q, leg)
        result = robot.ik(pose, leg)
        assert result.success
        solutions = robot.ik_closed_form(pose, leg)
        # The solver stops at 1e-7 m / 1e-6 rad: ~1e-5 rad of joint on links of 10-50 mm.
        assert min(np.max(np.abs(_wrap(s - result.q))) for s in solutions) < 1e-4


def test_no_solution_is_missed_anywhere_on_the_circle(robot):
    """Search from 300 random starts with the limits opened to the whole circle."""
    wide = dataclasses.replace(robot.description, joint_lower_limits_deg=(-180.0,) * 5,
                               joint_upper_limits_deg=(180.0,) * 5)
    search = LegIK(wide, 'right', seeds=300, rng_seed=7)
    for k, q in enumerate(_samples(robot, 6, seed=47)):
        if k >= 4:
            q[1:3] = 0.0                       # path 1: two knee branches
        pose = robot.fk(q, 'right', 'dh')
        solutions = robot.ik_closed_form(pose, 'right', 'dh')
        for start in search._random_seeds:
            found, e_pos, e_rot, _ = search._solve_from(start, pose[:3, 3], pose[:3, :3])
            if e_pos < 1e-9 and e_rot < 1e-8:
                assert min(np.max(np.abs(_wrap(s - found))) for s in solutions) < 1e-5
        assert len(solutions) == 1 if k < 4 else len(solutions) >= 2


@pytest.mark.parametrize('leg', LEGS)
def test_path1_poses_give_both_knee_branches_of_the_path1_form(robot, leg):
    for q in _samples(robot, 100, seed=53):
        q[1:3] = 0.0
        pose = robot.fk(q, leg)
        solutions = robot.ik_closed_form(pose, leg)
        expected = robot.ik_path1(pose, leg)
        planar = [s for s in solutions if np.allclose(s[1:3], 0.0)]
        assert len(planar) == len(expected) == 2
        for solution in expected:
            assert min(np.max(np.abs(_wrap(s - solution))) for s in planar) < 1e-9
        # Any other solution folds the thigh back (q2 = q3 = pi: l2 - l3 instead of l2 + l3).
        for solution in solutions:
            if not np.allclose(solution[1:3], 0.0):
                np.testing.assert_allclose(np.abs(solution[1:3]), np.pi, atol=1e-12)


@pytest.mark.parametrize('tiny', [1e-5, 1e-8, 1e-11, 1e-14])
def test_poses_next_to_the_path1_family_stay_exact(robot, lengths, tiny):
    """Close to a = -z0 the orientation fixes q1 badly; the answer must still be exact."""
    for q in _samples(robot, 50, seed=59):
        q[1], q[2] = tiny, 0.5 * tiny
        pose = _table1_fk(q, lengths, 'right', 'torso')
        solutions = robot.ik_closed_form(pose, 'right')
        assert solutions
        for solution in solutions:
            np.testing.assert_allclose(_table1_fk(solution, lengths, 'right', 'torso'), pose,
                                       rtol=0, atol=ATOL)
        assert min(np.max(np.abs(_wrap(s - q))) for s in solutions) < 1e-6


def test_unreachable_poses_have_no_solution(robot):
    for q in _samples(robot, 30, seed=61):
        pose = robot.fk(q)
        shifted = pose.copy()
        shifted[:3, 3] += 0.003 * pose[:3, 2]    # 3 mm along the joint axes: off the plane
        assert robot.ik_closed_form(shifted) == []
        turned = pose.copy()
        turned[:3, :3] = turned[:3, :3] @ _rx(0.2)[:3, :3]   # foot rolled about x5
        assert robot.ik_closed_form(turned) == []
    far = np.eye(4)
    far[2, 3] = -1.0
    assert robot.ik_closed_form(far) == []


@pytest.mark.parametrize('call', [
    lambda r: r.ik_closed_form(np.zeros(3)),
    lambda r: r.ik_closed_form(np.full((4, 4), np.nan)),
    lambda r: r.ik_closed_form(np.eye(4), 'middle'),
    lambda r: r.ik_closed_form(np.eye(4), 'right', 'world'),
], ids=['3-vector', 'NaN', 'leg', 'frame'])
def test_bad_inputs_raise_value_error(robot, call):
    with pytest.raises(ValueError):
        call(robot)


def test_another_dh_table_is_refused_with_one_line(robot):
    other = dataclasses.replace(robot.description, dh_alpha_deg=(90.0, 90.0, 90.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="paper's DH table"):
        LegIK(other, 'right').closed_form(np.eye(4))
