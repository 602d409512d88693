"""Tests of biped_control.trajectory against closed forms and the paper's printed numbers."""

import math
import re

from biped_control.config import load_config
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import (check_limits, KnotTable, quintic, Quintic, Trajectory,
                                      TrajectoryLimitError, via_points)
import numpy as np
import pytest

# The paper's sweep (Section IV, eqs. 11-15): start and goal [deg], duration [s].
SWEEP_START_DEG = np.array([-45.0, -15.0, 0.0, 0.0, -20.0])
SWEEP_GOAL_DEG = np.array([45.0, 100.0, 45.0, 120.0, 40.0])
SWEEP_DURATION = 5.0
# Printed coefficients [deg/s^k] of t^0 .. t^5, one column per joint (eqs. 11-15).
PAPER_COEFFICIENTS_DEG = np.array([
    [-45.0, -15.0, 0.0, 0.0, -20.0],
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 0.0],
    [7.2, 9.2, 3.6, 9.6, 4.8],
    [-2.16, -2.76, -1.08, -2.88, -1.44],
    [0.1728, 0.2208, 0.0864, 0.2304, 0.1152],
])


def closed_form(start, goal, duration, t0, t):
    """Independent closed form of the rest-to-rest quintic at scalar t, inside [t0, t0 + T]."""
    start, goal = np.asarray(start, float), np.asarray(goal, float)
    delta = goal - start
    s = (t - t0) / duration
    q = start + delta * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    qd = delta * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / duration
    qdd = delta * (60 * s - 180 * s ** 2 + 120 * s ** 3) / duration ** 2
    return q, qd, qdd


@pytest.fixture
def move():
    start = np.array([0.3, -1.2, 0.0, 2.0])
    goal = np.array([-0.5, 0.8, 1.5, 2.0])
    return quintic(start, goal, 2.5, t0=1.25)


@pytest.fixture
def random_table():
    rng = np.random.default_rng(7)
    t = np.cumsum(rng.uniform(0.3, 0.8, size=6)) - 0.4
    shape = (6, 3)
    return KnotTable(t, rng.normal(size=shape), rng.normal(size=shape), rng.normal(size=shape))


# --------------------------------------------------------------------------------------------
# Quintic


def test_quintic_boundary_conditions(move):
    for t, q_expected in ((move.t0, move.start), (move.t0 + move.duration, move.goal)):
        q, qd, qdd = move.sample(t)
        np.testing.assert_allclose(q, q_expected, rtol=0, atol=1e-12)
        np.testing.assert_allclose(qd, 0.0, atol=1e-12)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    assert move.start_time == 1.25 and move.end_time == 3.75 and move.n_joints == 4


def test_quintic_midpoint_symmetry(move):
    mid = move.t0 + move.duration / 2
    q, qd, qdd = move.sample(mid)
    np.testing.assert_allclose(q, (move.start + move.goal) / 2, atol=1e-12)
    np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    # Point symmetry about the midpoint: q(mid + x) - q_mid = -(q(mid - x) - q_mid).
    x = np.linspace(0.0, move.duration / 2, 17)
    q_plus = move.sample(mid + x)[0] - q
    q_minus = move.sample(mid - x)[0] - q
    np.testing.assert_allclose(q_plus, -q_minus, atol=1e-12)


def test_quintic_matches_closed_form(move):
    for t in np.linspace(move.t0, move.t0 + move.duration, 23):
        expected = closed_form(move.start, move.goal, move.duration, move.t0, t)
        for got, want in zip(move.sample(t), expected):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)


def test_quintic_derivatives_by_finite_differences(move):
    eps = 1e-5
    for t in np.linspace(move.t0 + 0.01, move.t0 + move.duration - 0.01, 13):
        q_hi, qd_hi, _ = move.sample(t + eps)
        q_lo, qd_lo, _ = move.sample(t - eps)
        _, qd, qdd = move.sample(t)
        np.testing.assert_allclose((q_hi - q_lo) / (2 * eps), qd, atol=1e-7)
        np.testing.assert_allclose((qd_hi - qd_lo) / (2 * eps), qdd, atol=1e-7)


def test_quintic_peak_velocity_and_acceleration(move):
    delta = np.abs(move.goal - move.start)
    tt = move.duration
    v_peak = 15 * delta / (8 * tt)
    a_peak = 10 * delta / (math.sqrt(3) * tt ** 2)
    # At the analytic arg-max points: s = 1/2 for speed, s = 1/2 - sqrt(3)/6 for acceleration.
    np.testing.assert_allclose(np.abs(move.sample(move.t0 + tt / 2)[1]), v_peak, rtol=1e-12)
    s_acc = 0.5 - math.sqrt(3) / 6
    np.testing.assert_allclose(np.abs(move.sample(move.t0 + s_acc * tt)[2]), a_peak,
                               rtol=1e-12, atol=1e-15)
    # And they are the maxima over a dense grid.
    _, qd, qdd = move.sample(np.linspace(move.t0, move.t0 + tt, 20001))
    assert np.all(np.abs(qd).max(axis=0) <= v_peak + 1e-12)
    assert np.all(np.abs(qdd).max(axis=0) <= a_peak + 1e-12)
    np.testing.assert_allclose(np.abs(qd).max(axis=0), v_peak, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(np.abs(qdd).max(axis=0), a_peak, rtol=1e-6, atol=1e-15)


def paper_quintic() -> Quintic:
    """Return the paper's sweep of one leg, built from the numbers typed in above."""
    return quintic(np.radians(SWEEP_START_DEG), np.radians(SWEEP_GOAL_DEG), SWEEP_DURATION)


def test_paper_sweep_coefficients_are_eqs_11_to_15():
    config = load_config()
    sweep = paper_sweep(config.robot, config.planner)
    assert sweep.duration == SWEEP_DURATION and sweep.t0 == 0.0
    coefficients = np.degrees(sweep.coefficients)
    assert coefficients.shape == (6, 10)
    np.testing.assert_array_equal(coefficients[1:3], 0.0)
    for leg in (slice(0, 5), slice(5, 10)):
        np.testing.assert_allclose(coefficients[:, leg], PAPER_COEFFICIENTS_DEG, rtol=1e-12,
                                   atol=0)


def test_coefficients_evaluate_to_the_samples(move):
    tau = np.linspace(0.0, move.duration, 31)
    q, qd, qdd = move.sample(move.t0 + tau)
    polynomial = np.polynomial.polynomial
    c = move.coefficients
    np.testing.assert_allclose(polynomial.polyval(tau, c).T, q, atol=1e-12)
    np.testing.assert_allclose(polynomial.polyval(tau, polynomial.polyder(c)).T, qd,
                               atol=1e-12)
    np.testing.assert_allclose(polynomial.polyval(tau, polynomial.polyder(c, 2)).T, qdd,
                               atol=1e-12)


def test_quintic_holds_before_and_after(move):
    zero = np.zeros(move.n_joints)
    for t in (move.t0 - 1.0, move.t0 - 1e-9, -np.inf):
        q, qd, qdd = move.sample(t)
        np.testing.assert_array_equal(q, move.start)
        np.testing.assert_array_equal(qd, zero)
        np.testing.assert_array_equal(qdd, zero)
    for t in (move.end_time + 1e-9, move.end_time + 100.0, np.inf):
        q, qd, qdd = move.sample(t)
        np.testing.assert_array_equal(q, move.goal)
        np.testing.assert_array_equal(qd, zero)
        np.testing.assert_array_equal(qdd, zero)


def test_vectorised_sampling_equals_scalar(move, random_table):
    for trajectory in (move, random_table):
        times = np.linspace(trajectory.start_time - 1, trajectory.end_time + 1, 101)
        q, qd, qdd = trajectory.sample(times)
        assert q.shape == qd.shape == qdd.shape == (101, trajectory.n_joints)
        for i, t in enumerate(times):
            for vector, scalar in zip((q[i], qd[i], qdd[i]), trajectory.sample(t)):
                assert scalar.shape == (trajectory.n_joints,)
                np.testing.assert_allclose(vector, scalar, rtol=1e-14, atol=1e-14)
        # Any shape of t, lists, numpy scalars and 0-d arrays.
        grid = trajectory.sample(times[:100].reshape(10, 10))
        assert grid[0].shape == (10, 10, trajectory.n_joints)
        np.testing.assert_array_equal(grid[1].reshape(100, -1), qd[:100])
        np.testing.assert_array_equal(trajectory.sample(list(times[:3]))[0], q[:3])
        np.testing.assert_array_equal(trajectory.sample(np.float32(2))[0],
                                      trajectory.sample(2.0)[0])
        np.testing.assert_array_equal(trajectory.sample(np.array(2.0))[0],
                                      trajectory.sample(2)[0])
        assert trajectory.sample(np.array([]))[0].shape == (0, trajectory.n_joints)


def test_sample_rejects_nan(move, random_table):
    for trajectory in (move, random_table):
        with pytest.raises(ValueError, match='NaN'):
            trajectory.sample(float('nan'))
        with pytest.raises(ValueError, match='NaN'):
            trajectory.sample([0.0, float('nan')])


def test_sampled_arrays_are_independent(move):
    q, _, _ = move.sample(2.0)
    q[:] = 99.0
    assert not np.any(move.sample(2.0)[0] == 99.0)
    with pytest.raises(ValueError):
        move.start[0] = 1.0  # read-only
    with pytest.raises(ValueError):
        move.coefficients[0, 0] = 1.0


@pytest.mark.parametrize('kwargs, message', [
    ({'duration': 0.0}, 'duration must be > 0'),
    ({'duration': -1.0}, 'duration must be > 0'),
    ({'duration': float('inf')}, 'duration must be finite'),
    ({'duration': float('nan')}, 'duration must be finite'),
    ({'t0': float('nan')}, 't0 must be finite'),
    ({'q_goal': [1.0, 2.0, 3.0]}, 'same shape'),
    ({'q_start': [0.0, float('nan')]}, r'q_start\[1\] is nan'),
    ({'q_goal': [0.0, float('inf')]}, r'q_goal\[1\] is inf'),
    ({'q_start': [[0.0, 1.0]]}, 'q_start: expected a 1-D array'),
    ({'q_start': []}, 'q_start: expected a 1-D array'),
    ({'q_start': ['a', 'b']}, 'expected an array of numbers'),
])
def test_quintic_validates_inputs(kwargs, message):
    arguments = {'q_start': [0.0, 1.0], 'q_goal': [1.0, 0.0], 'duration': 1.0, 't0': 0.0}
    arguments.update(kwargs)
    with pytest.raises(ValueError, match=message):
        quintic(**arguments)


def test_trajectory_protocol(move, random_table):
    assert isinstance(move, Trajectory) and isinstance(move, Quintic)
    assert isinstance(random_table, Trajectory)
    assert isinstance(via_points([[0.0], [1.0]], [1.0]), Trajectory)
    assert not isinstance(object(), Trajectory)


# --------------------------------------------------------------------------------------------
# KnotTable


def test_two_knot_table_reproduces_the_quintic(move):
    zeros = np.zeros((2, move.n_joints))
    tables = (move.to_knots(),
              KnotTable([move.t0, move.end_time], [move.start, move.goal], zeros, zeros),
              KnotTable.from_rows(move.to_knots().to_rows(), move.n_joints))
    for table in tables:
        assert table.n_knots == 2
        for t in np.linspace(move.t0, move.end_time, 41):
            expected = closed_form(move.start, move.goal, move.duration, move.t0, t)
            for got, want in zip(table.sample(t), expected):
                np.testing.assert_allclose(got, want, rtol=0, atol=1e-12)


def test_paper_sweep_two_knot_table_is_exact():
    sweep = paper_quintic()
    table = sweep.to_knots()
    np.testing.assert_array_equal(table.t, [0.0, 5.0])
    tau = np.linspace(0.0, 5.0, 501)
    expected = np.radians(np.polynomial.polynomial.polyval(tau, PAPER_COEFFICIENTS_DEG).T)
    np.testing.assert_allclose(table.sample(tau)[0], expected, rtol=0, atol=1e-12)


def test_knot_table_reproduces_any_quintic_polynomial():
    # A global degree-5 polynomial is its own quintic Hermite interpolant on any knots.
    rng = np.random.default_rng(3)
    c = rng.normal(size=(6, 2))
    polynomial = np.polynomial.polynomial
    derivatives = [c, polynomial.polyder(c), polynomial.polyder(c, 2)]
    t = np.sort(rng.uniform(-1.0, 1.0, size=7))
    table = KnotTable(t, *(polynomial.polyval(t, d).T for d in derivatives))
    dense = np.linspace(t[0], t[-1], 999)
    for got, d in zip(table.sample(dense), derivatives):
        np.testing.assert_allclose(got, polynomial.polyval(dense, d).T, rtol=0, atol=1e-10)


def test_knot_table_matches_knots_and_is_continuous(random_table):
    table = random_table
    for k, t in enumerate(table.t):
        q, qd, qdd = table.sample(t)
        np.testing.assert_allclose(q, table.q[k], atol=1e-12)
        np.testing.assert_allclose(qd, table.qd[k], atol=1e-10)
        np.testing.assert_allclose(qdd, table.qdd[k], atol=1e-9)
    # Across interior knots: left and right limits agree (a jump would be of order 1).
    eps = 1e-8
    for t in table.t[1:-1]:
        left, right = table.sample(t - eps), table.sample(t + eps)
        for got_left, got_right, tol in zip(left, right, (1e-6, 1e-5, 1e-3)):
            np.testing.assert_allclose(got_left, got_right, rtol=0, atol=tol)


def test_knot_table_holds_before_and_after(random_table):
    table = random_table
    zero = np.zeros(table.n_joints)
    for t, k in ((table.start_time - 1e-9, 0), (-1e6, 0), (table.end_time + 1e-9, -1),
                 (1e6, -1)):
        q, qd, qdd = table.sample(t)
        np.testing.assert_array_equal(q, table.q[k])
        np.testing.assert_array_equal(qd, zero)
        np.testing.assert_array_equal(qdd, zero)


def test_single_knot_table_holds_its_knot():
    table = KnotTable([2.0], [[0.5, -0.5]], [[1.0, 2.0]], [[3.0, 4.0]])
    assert table.start_time == table.end_time == 2.0
    np.testing.assert_array_equal(table.sample(2.0)[1], [1.0, 2.0])  # the knot itself
    for t in (0.0, 3.0):
        q, qd, qdd = table.sample(t)
        np.testing.assert_array_equal(q, [0.5, -0.5])
        np.testing.assert_array_equal(qd, [0.0, 0.0])
        np.testing.assert_array_equal(qdd, [0.0, 0.0])
    q, qd, _ = table.sample([0.0, 2.0, 3.0])
    np.testing.assert_array_equal(qd, [[0.0, 0.0], [1.0, 2.0], [0.0, 0.0]])


def _dense_sine_error(spacing):
    """Max errors of q, qd, qdd of a knot table of sin(2t + 0.3) with the given spacing."""
    omega, phase = 2.0, 0.3
    t = np.arange(0.0, 2.0 + spacing / 2, spacing)
    table = KnotTable(t, np.sin(omega * t + phase)[:, None],
                      (omega * np.cos(omega * t + phase))[:, None],
                      (-omega ** 2 * np.sin(omega * t + phase))[:, None])
    dense = np.linspace(0.0, 2.0, 40001)
    q, qd, qdd = table.sample(dense)
    truth = (np.sin(omega * dense + phase), omega * np.cos(omega * dense + phase),
             -omega ** 2 * np.sin(omega * dense + phase))
    return [np.abs(got[:, 0] - want).max() for got, want in zip((q, qd, qdd), truth)]


def test_dense_knots_converge_at_sixth_order():
    coarse, fine, finer = (_dense_sine_error(h) for h in (0.2, 0.1, 0.05))
    for a, b in ((coarse, fine), (fine, finer)):
        assert 45.0 < a[0] / b[0] < 80.0  # q: O(h^6), 2^6 = 64
        assert 24.0 < a[1] / b[1] < 40.0  # qd: O(h^5)
        assert 12.0 < a[2] / b[2] < 20.0  # qdd: O(h^4)
    assert finer[0] < 1e-10


def test_from_trajectory_samples_the_trajectory(move):
    times = np.linspace(move.t0, move.end_time, 9)
    table = KnotTable.from_trajectory(move, times)
    np.testing.assert_array_equal(table.t, times)
    for k, t in enumerate(times):
        expected = move.sample(t)
        np.testing.assert_array_equal(table.q[k], expected[0])
        np.testing.assert_array_equal(table.qd[k], expected[1])
        np.testing.assert_array_equal(table.qdd[k], expected[2])
    # Dense knots of a quintic (a quintic within each interval) reproduce it everywhere.
    dense = np.linspace(move.t0, move.end_time, 77)
    np.testing.assert_allclose(table.sample(dense)[0], move.sample(dense)[0], atol=1e-12)


def test_rows_round_trip(random_table):
    rows = random_table.to_rows()
    n = random_table.n_joints
    assert rows.shape == (random_table.n_knots, 1 + 3 * n)
    np.testing.assert_array_equal(rows[:, 0], random_table.t)
    np.testing.assert_array_equal(rows[:, 1:1 + n], random_table.q)
    np.testing.assert_array_equal(rows[:, 1 + n:1 + 2 * n], random_table.qd)
    np.testing.assert_array_equal(rows[:, 1 + 2 * n:], random_table.qdd)
    for data in (rows, rows.ravel(), rows.tolist()):
        back = KnotTable.from_rows(data, n)
        np.testing.assert_array_equal(back.to_rows(), rows)
    times = np.linspace(0, 4, 50)
    np.testing.assert_array_equal(back.sample(times)[2], random_table.sample(times)[2])


def _rows(n_knots=3, n=10):
    rows = np.zeros((n_knots, 1 + 3 * n))
    rows[:, 0] = np.arange(n_knots)
    return rows


@pytest.mark.parametrize('rows, message', [
    (_rows()[:, :-1], r'expected 31 columns \(t \+ q, qd, qdd of 10 joints\), got 30'),
    (np.zeros((2, 3, 31)), r'expected a 2-D array of shape \(K, 31\)'),
    (np.zeros(45), 'flat data of length 45 is not a multiple of 31'),
    (np.zeros((0, 31)), 'no knots'),
    (np.array([[0.0] * 31, [1.0] * 31, [1.0] * 31]),
     r'strictly increasing: t\[2\] = 1.0 s is not after t\[1\] = 1.0 s'),
    (np.array([[0.0] * 31, [-1.0] * 31]), r't\[1\] = -1.0 s is not after t\[0\]'),
])
def test_from_rows_rejects_bad_shapes_and_times(rows, message):
    with pytest.raises(ValueError, match=message):
        KnotTable.from_rows(rows, 10)


@pytest.mark.parametrize('row, column, value, meaning', [
    (1, 0, np.nan, 't'),
    (0, 3, np.inf, 'q of joint 2'),
    (1, 12, np.nan, 'qd of joint 1'),
    (2, 30, -np.inf, 'qdd of joint 9'),
])
def test_from_rows_names_non_finite_entries(row, column, value, meaning):
    rows = _rows()
    rows[row, column] = value
    with pytest.raises(ValueError, match=re.escape(f'rows[{row}, {column}] ({meaning}) is')):
        KnotTable.from_rows(rows, 10)


@pytest.mark.parametrize('n_joints', [0, -1, 2.5, True])
def test_from_rows_rejects_bad_joint_count(n_joints):
    with pytest.raises(ValueError, match='n_joints'):
        KnotTable.from_rows(np.zeros((2, 4)), n_joints)


def test_knot_table_constructor_validates():
    zeros = np.zeros((3, 2))
    with pytest.raises(ValueError, match=r'qd: expected shape \(3, 2\)'):
        KnotTable([0.0, 1.0, 2.0], zeros, np.zeros((3, 3)), zeros)
    with pytest.raises(ValueError, match=r'q: expected shape \(3, n\)'):
        KnotTable([0.0, 1.0, 2.0], np.zeros((2, 2)), zeros, zeros)
    with pytest.raises(ValueError, match=r'qdd\[1, 0\] is nan'):
        KnotTable([0.0, 1.0, 2.0], zeros, zeros, [[0, 0], [np.nan, 0], [0, 0]])
    with pytest.raises(ValueError, match=r't\[2\] = 0.5 s is not after t\[1\] = 1.0 s'):
        KnotTable([0.0, 1.0, 0.5], zeros, zeros, zeros)
    with pytest.raises(ValueError, match='knot times'):
        KnotTable([], np.zeros((0, 2)), np.zeros((0, 2)), np.zeros((0, 2)))


# --------------------------------------------------------------------------------------------
# Via points


def test_via_points_stop_at_every_waypoint():
    waypoints = np.array([[0.0, 1.0], [0.5, -1.0], [0.5, 0.0], [-0.2, 0.3]])
    durations = np.array([1.0, 0.5, 2.0])
    plan = via_points(waypoints, durations, t0=3.0)
    arrival = 3.0 + np.array([0.0, 1.0, 1.5, 3.5])
    assert plan.start_time == 3.0 and plan.end_time == 6.5 and plan.n_joints == 2
    for t, point in zip(arrival, waypoints):
        q, qd, qdd = plan.sample(t)
        np.testing.assert_allclose(q, point, atol=1e-12)
        np.testing.assert_allclose(qd, 0.0, atol=1e-12)
        np.testing.assert_allclose(qdd, 0.0, atol=1e-12)
    # Each segment is the rest-to-rest quintic between its two waypoints.
    for i in range(len(durations)):
        for t in np.linspace(arrival[i], arrival[i + 1], 11):
            expected = closed_form(waypoints[i], waypoints[i + 1], durations[i], arrival[i], t)
            for got, want in zip(plan.sample(t), expected):
                np.testing.assert_allclose(got, want, atol=1e-12)
    np.testing.assert_array_equal(plan.sample(2.0)[0], waypoints[0])
    np.testing.assert_array_equal(plan.sample(7.0)[0], waypoints[-1])


@pytest.mark.parametrize('waypoints, durations, message', [
    ([[0.0]], [], 'need at least 2'),
    ([0.0, 1.0], [1.0], r'waypoints: expected shape \(K, n\)'),
    ([[0.0], [1.0], [2.0]], [1.0], 'durations: expected 2'),
    ([[0.0], [1.0], [2.0]], [1.0, 0.0], r'durations\[1\] must be > 0'),
    ([[0.0], [np.nan]], [1.0], r'waypoints\[1, 0\] is nan'),
    ([[0.0], [1.0]], [np.inf], r'durations\[0\] is inf'),
])
def test_via_points_validate(waypoints, durations, message):
    with pytest.raises(ValueError, match=message):
        via_points(waypoints, durations)


# --------------------------------------------------------------------------------------------
# Limits


def test_paper_sweep_exactly_on_its_limits_passes():
    lower, upper = np.radians(SWEEP_START_DEG), np.radians(SWEEP_GOAL_DEG)
    sweep = paper_quintic()
    check_limits(sweep, lower, upper)
    check_limits(sweep.to_knots(), lower, upper)
    names = ['hip_pitch', 'hip_yaw', 'hip_roll', 'knee', 'ankle']
    with pytest.raises(TrajectoryLimitError, match=r'^hip_roll at t=4\.\d{3} s: position '):
        check_limits(sweep, lower, upper - 1e-6, joint_names=names)
    with pytest.raises(TrajectoryLimitError, match=r'^joint\[4\] at t=0\.\d{3} s: position '
                                                   r'-0\.3491 rad below lower limit'):
        check_limits(sweep, lower + np.array([0, 0, 0, 0, 1e-6]), upper)


def test_limit_message_names_joint_time_value_and_limit():
    plan = via_points([[0.0], [2.2], [0.0]], [2.5, 2.5])
    with pytest.raises(TrajectoryLimitError) as caught:
        check_limits(plan, [-1.0], [2.0944], joint_names=['right_knee'], dt=2.5)
    assert str(caught.value).startswith(
        'right_knee at t=2.500 s: position 2.2000 rad above upper limit 2.0944 rad')
    error = caught.value
    assert isinstance(error, ValueError)
    assert (error.joint, error.joint_name, error.time, error.quantity) == (
        0, 'right_knee', 2.5, 'position')
    assert (error.value, error.limit) == (2.2, 2.0944)


def test_limit_violation_is_reported_at_its_first_sample():
    upper = 2.0944
    move = quintic([0.0, 0.0], [0.1, 2.2], 5.0)
    dt = 1e-3
    # Independent crossing time of the closed form, by bisection.
    lo, hi = 0.0, 5.0
    for _ in range(100):
        mid = (lo + hi) / 2
        if closed_form([0.0], [2.2], 5.0, 0.0, mid)[0][0] > upper + 1e-9:
            hi = mid
        else:
            lo = mid
    with pytest.raises(TrajectoryLimitError) as caught:
        check_limits(move, [-1.0, -1.0], [1.0, upper], dt=dt)
    match = re.fullmatch(r'joint\[1\] at t=(\d\.\d{3}) s: position (\d\.\d{4}) rad above '
                         r'upper limit 2\.0944 rad \(by \S+ rad\)', str(caught.value))
    assert match, str(caught.value)
    assert hi <= caught.value.time < hi + dt
    assert float(match.group(1)) == pytest.approx(caught.value.time, abs=5e-4)
    assert caught.value.value > upper


def test_velocity_and_acceleration_limits():
    move = quintic([0.0, 0.0], [1.0, -2.0], 2.0)
    v_peak = 15 * 2.0 / (8 * 2.0)  # joint 1
    a_peak = 10 * 2.0 / (math.sqrt(3) * 2.0 ** 2)
    check_limits(move, [-5, -5], [5, 5], velocity_limit=v_peak * (1 + 1e-6),
                 acceleration_limit=[a_peak, a_peak * (1 + 1e-6)], dt=1e-4)
    with pytest.raises(TrajectoryLimitError,
                       match=r'^knee at t=0\.8\d\d s: velocity -1\.80\d\d rad/s exceeds '
                             r'limit 1\.8000 rad/s in magnitude \(by') as caught:
        check_limits(move, [-5, -5], [5, 5], velocity_limit=[5.0, 1.8],
                     joint_names=['hip', 'knee'])
    # |qd| = 30 s^2 (1 - s)^2 rad/s (peak 1.875) first exceeds 1.8 at s = 0.429 (t = 0.858 s).
    assert caught.value.time == pytest.approx(0.858, abs=2e-3)
    assert -1.81 < caught.value.value < -1.8
    with pytest.raises(TrajectoryLimitError, match=r'acceleration .* rad/s\^2 exceeds limit') \
            as caught:
        check_limits(move, [-5, -5], [5, 5], acceleration_limit=0.99 * a_peak)
    assert caught.value.quantity == 'acceleration' and caught.value.joint == 1
    # The earliest violation wins: acceleration peaks (t = 0.42 s) before velocity (1 s).
    with pytest.raises(TrajectoryLimitError) as caught:
        check_limits(move, [-5, -5], [5, 5], velocity_limit=1.0, acceleration_limit=1.0)
    assert caught.value.quantity == 'acceleration' and caught.value.time < 0.5


@pytest.mark.parametrize('kwargs, message', [
    ({'lower': [0.0]}, r'lower: expected shape \(2,\)'),
    ({'upper': [np.nan, 1.0]}, r'upper\[0\] is NaN'),
    ({'lower': [0.0, 2.0]}, r'lower\[1\] = 2.0 is above upper\[1\] = 1.0'),
    ({'velocity_limit': 0.0}, r'velocity_limit\[0\] must be > 0'),
    ({'acceleration_limit': [1.0, np.nan]}, r'acceleration_limit\[1\] must be > 0'),
    ({'velocity_limit': [1.0, 2.0, 3.0]}, 'velocity_limit: expected a scalar or shape'),
    ({'joint_names': ['a']}, 'joint_names: expected 2 names, got 1'),
    ({'dt': 0.0}, 'dt must be > 0'),
])
def test_check_limits_validates_arguments(kwargs, message):
    arguments = {'lower': [-1.0, -1.0], 'upper': [1.0, 1.0]}
    arguments.update(kwargs)
    lower, upper = arguments.pop('lower'), arguments.pop('upper')
    with pytest.raises(ValueError, match=message):
        check_limits(quintic([0.0, 0.0], [0.5, 0.5], 1.0), lower, upper, **arguments)


def test_check_limits_samples_the_knots():
    # A spike that only the knot (t = 0.25 s) reaches, between grid samples of step 0.1 s.
    table = KnotTable([0.0, 0.25, 1.0], [[0.0], [1.0], [0.0]], np.zeros((3, 1)),
                      np.zeros((3, 1)))
    with pytest.raises(TrajectoryLimitError, match=r'at t=0\.2\d\d s'):
        check_limits(table, [-1.0], [0.999], dt=0.1)
    check_limits(table, [-1.0], [1.0], dt=0.1)
