"""
The `trajectory_planner` node as a real process over DDS.

The test process plays the plant, the controller and the user with a probe node: it publishes
stamped `joint_states`, receives the plans on `joint_reference` and sends goals on
`joint_goal` and trajectories on `joint_trajectory`.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
from rclpy.qos import QoSProfile
from builtin_interfaces.msg import Duration
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.config import load_config
from biped_control.ros.interface import (
    CLOCK_QOS, JOINT_GOAL, JOINT_REFERENCE, JOINT_STATES, JOINT_TRAJECTORY,
    LOOP_PUB_QOS, PLAN_QOS, joint_state, plan_table, seconds_to_ns, time_from_ns)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable, TrajectoryLimitError, check_limits
from helpers import REPO
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = pytest.mark.timeout(20)

MODULE = 'biped_control.ros.planner_node'
CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
N = len(NAMES)
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
LOWER = np.tile(CONFIG.robot.lower_limits, 2)
UPPER = np.tile(CONFIG.robot.upper_limits, 2)
MOVE = CONFIG.planner.move_duration

# The paper's printed sweep, eqs. 11-15, in degrees and seconds: (a0, a3, a4, a5) per joint.
PRINTED = [(-45.0, 7.2, -2.16, 0.1728), (-15.0, 9.2, -2.76, 0.2208), (0.0, 3.6, -1.08, 0.0864),
           (0.0, 9.6, -2.88, 0.2304), (-20.0, 4.8, -1.44, 0.1152)]


def args(**parameters):
    """Return the node's command line: the package's parameter file, then `-p` overrides."""
    out = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
    for name, value in parameters.items():
        out += ['-p', f'{name}:={value}']
    return out


class ProbeUser:
    """Receives plans; publishes states, /clock and goals (`ros2 topic pub`'s QoS)."""

    def __init__(self, node, namespace=''):
        """Use `node`'s topics under `namespace` ('' or '/robotN')."""
        self.node = node
        self.namespace = namespace
        self.lock = threading.Lock()
        self.plans = []
        self.goal_pub = node.create_publisher(JointState, self._topic(JOINT_GOAL),
                                              QoSProfile(depth=1))
        self.trajectory_pub = node.create_publisher(
            JointTrajectory, self._topic(JOINT_TRAJECTORY), QoSProfile(depth=1))
        self.state_pub = node.create_publisher(JointState, self._topic(JOINT_STATES),
                                               LOOP_PUB_QOS)
        self.clock_pub = node.create_publisher(Clock, '/clock', CLOCK_QOS)

    def _topic(self, name):
        return f'{self.namespace}/{name}' if self.namespace else name

    def subscribe_plans(self):
        self.sub = self.node.create_subscription(
            Float64MultiArray, self._topic(JOINT_REFERENCE), self._on_plan, PLAN_QOS)

    def _on_plan(self, msg):
        with self.lock:
            self.plans.append(plan_table(msg, N))

    def count(self):
        with self.lock:
            return len(self.plans)

    def wait_plans(self, count, timeout=10.0):
        wait_until(lambda: self.count() >= count, timeout, f'{count} plan(s)')
        with self.lock:
            return list(self.plans)

    def set_sim_time(self, seconds):
        """Publish plant states stamped `seconds` until the planner surely has the newest."""
        wait_until(lambda: self.state_pub.get_subscription_count() >= 1, 10.0,
                   "the planner's joint_states subscription")
        state = joint_state(list(NAMES), seconds_to_ns(seconds), np.zeros(N), np.zeros(N))
        for _ in range(30):
            self.state_pub.publish(state)
            time.sleep(0.01)

    def set_clock(self, seconds):
        """Publish /clock at `seconds` for a while (a clock that is not the plant's stamps)."""
        for _ in range(30):
            self.clock_pub.publish(Clock(clock=time_from_ns(seconds_to_ns(seconds))))
            time.sleep(0.01)

    def send_goal(self, names, positions):
        wait_until(lambda: self.goal_pub.get_subscription_count() >= 1, 10.0,
                   "the planner's joint_goal subscription")
        msg = JointState()
        msg.name = list(names)
        msg.position = [float(p) for p in positions]
        self.goal_pub.publish(msg)

    def send_trajectory(self, msg):
        wait_until(lambda: self.trajectory_pub.get_subscription_count() >= 1, 10.0,
                   "the planner's joint_trajectory subscription")
        self.trajectory_pub.publish(msg)


def test_publishes_the_paper_sweep_to_late_subscribers(tmp_path):
    """The plan is the sweep of eqs. 11-15, and a subscriber that comes late still gets it."""
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        planner = start(MODULE, *args())
        planner.wait_for_log('published the sweep')
        user = ProbeUser(node)
        user.subscribe_plans()             # after the publication: transient-local
        plan, = user.wait_plans(1)
        np.testing.assert_array_equal(plan.to_rows(), SWEEP.to_rows())
        times = np.array([0.0, 0.3, 1.0, 1.7, 2.5, 3.2, 4.4, 4.99, 5.0])
        q, qd, qdd = plan.sample(times)
        q_ref, qd_ref, qdd_ref = paper_sweep(CONFIG.robot, CONFIG.planner).sample(times)
        np.testing.assert_array_equal(q, q_ref)
        np.testing.assert_array_equal(qd, qd_ref)
        np.testing.assert_array_equal(qdd, qdd_ref)
        for j, (a0, a3, a4, a5) in enumerate(PRINTED):
            printed = a0 + a3 * times ** 3 + a4 * times ** 4 + a5 * times ** 5
            for leg in (0, 5):
                np.testing.assert_allclose(np.degrees(q[:, leg + j]), printed, rtol=0.0,
                                           atol=1e-10)
        # After the last knot the plan holds the goal at rest.
        q_end, qd_end, qdd_end = plan.sample(7.0)
        np.testing.assert_allclose(np.degrees(q_end[:5]), [45, 100, 45, 120, 40], atol=1e-12)
        assert not qd_end.any() and not qdd_end.any()


def test_goal_replans_from_the_current_reference(tmp_path):
    """A joint_goal at sim time t gives the two-knot plan t: (q, qd, qdd) -> t + T: goal."""
    t_goal = 1.25
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args())
        user.wait_plans(1)
        user.set_sim_time(t_goal)
        user.send_goal(['right_knee', 'left_hip_yaw'], [1.0, 0.5])
        planner.wait_for_log('accepted joint_goal: right_knee 1.0000 rad (57.30 deg), '
                             'left_hip_yaw 0.5000 rad')
        plans = user.wait_plans(2)
        assert len(plans) == 2
        new = plans[1]
        q, qd, qdd = SWEEP.sample(t_goal)
        assert qd.any() and qdd.any()      # mid-motion: the new plan starts moving
        goal = q.copy()
        goal[NAMES.index('right_knee')] = 1.0
        goal[NAMES.index('left_hip_yaw')] = 0.5
        np.testing.assert_array_equal(new.t, [t_goal, t_goal + MOVE])
        np.testing.assert_array_equal(new.q, [q, goal])
        np.testing.assert_array_equal(new.qd, [qd, np.zeros(N)])
        np.testing.assert_array_equal(new.qdd, [qdd, np.zeros(N)])
        # Unnamed joints end where the old reference was at t; the goal joints on the goal.
        q_end, _, _ = new.sample(t_goal + MOVE + 1.0)
        np.testing.assert_array_equal(q_end, goal)


def test_bad_goals_are_refused_with_the_reason(tmp_path):
    """Malformed goals or goals that leave the limits are refused; no new plan is sent."""
    t_late = 4.5           # right/left hip pitch still creep up towards their 45 deg limit
    hip = NAMES.index('right_hip_pitch')
    q, qd, qdd = SWEEP.sample(t_late)
    goal = q.copy()
    goal[NAMES.index('right_knee')] = 1.0
    motion = KnotTable([t_late, t_late + MOVE], [q, goal], [qd, np.zeros(N)],
                       [qdd, np.zeros(N)])
    with pytest.raises(TrajectoryLimitError) as overshoot:
        check_limits(motion, LOWER, UPPER, joint_names=NAMES)
    assert overshoot.value.joint == hip
    cases = [
        (['right_knee', 'nose'], [1.0, 0.0], "unknown joint 'nose'"),
        (['right_knee', 'right_knee'], [1.0, 1.1], "joint 'right_knee' is named twice"),
        (['right_knee', 'left_knee'], [1.0], '2 names but 1 positions'),
        (['left_ankle'], [math.nan], 'left_ankle: goal nan is not finite'),
        (['left_ankle'], [math.inf], 'left_ankle: goal inf is not finite'),
        (['right_knee'], [2.5], 'right_knee: goal 2.5000 rad (143.24 deg) is above the upper '
                                'limit 2.0944 rad (120.00 deg)'),
        (['right_hip_roll'], [-0.1], 'right_hip_roll: goal -0.1000 rad (-5.73 deg) is below '
                                     'the lower limit 0.0000 rad (0.00 deg)'),
        (['right_knee'], [1.0], 'the planned motion leaves the joint limits: '
                                'right_hip_pitch at t='),
    ]
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args())
        user.wait_plans(1)
        user.set_sim_time(t_late)
        for names, positions, reason in cases:
            user.send_goal(names, positions)
            planner.wait_for_log(reason, timeout=5.0)
        out = planner.log()
        assert out.count('refused joint_goal') == len(cases)
        assert out.count('keeping the current motion') == len(cases)
        assert 'accepted' not in out
        time.sleep(0.3)
        assert user.count() == 1, 'a refused goal produced a plan'


def test_the_sweep_runs_between_the_joint_limits(tmp_path):
    """The sweep's start and goal are the joint limits: a changed knee limit moves its goal."""
    upper = [45.0, 100.0, 45.0, 130.0, 40.0]
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args(joint_upper_limits_deg=str(upper).replace(' ', '')))
        log = planner.wait_for_log('published the sweep')
        plan, = user.wait_plans(1)
    np.testing.assert_array_equal(plan.q[0], LOWER)
    np.testing.assert_array_equal(plan.q[-1], np.tile(np.radians(upper), 2))
    assert '(-45, -15, 0, 0, -20) deg to (45, 100, 45, 130, 40) deg' in log


@pytest.mark.parametrize('use_sim_time', ['true', 'false'])
def test_a_plan_is_timed_by_the_plant_stamps(tmp_path, use_sim_time):
    """Whatever use_sim_time says, "now" is the newest joint_states stamp: not /clock, not wall."""
    t_state = SWEEP.end_time + 1.0
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args(use_sim_time=use_sim_time))
        user.wait_plans(1)
        user.set_clock(100.0)              # a global clock that is not this plant's
        user.set_sim_time(t_state)
        user.send_goal(['right_knee'], [1.0])
        planner.wait_for_log('accepted joint_goal')
        new = user.wait_plans(2)[1]
    np.testing.assert_array_equal(new.t, [t_state, t_state + MOVE])


def test_a_goal_before_any_state_is_refused(tmp_path):
    """Without a plant's state there is no time to plan from: one line says so."""
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args())
        user.wait_plans(1)
        user.send_goal(['right_knee'], [1.0])
        planner.wait_for_log('refused joint_goal: no state on /joint_states yet')
        time.sleep(0.3)
        assert user.count() == 1


def _trajectory_message(names, points):
    msg = JointTrajectory(joint_names=names)
    for seconds, positions, velocities in points:
        msg.points.append(JointTrajectoryPoint(
            positions=positions, velocities=velocities,
            time_from_start=Duration(sec=int(seconds), nanosec=round(seconds % 1 * 1e9))))
    return msg


def test_joint_trajectory_becomes_the_plan(tmp_path):
    """A JointTrajectory (subset, any order, stamp 0) is planned from now through its points."""
    now = SWEEP.end_time + 1.0
    rest, _, _ = SWEEP.sample(now)             # the sweep's end: every joint on its upper limit
    msg = _trajectory_message(['left_knee', 'right_knee'], [
        (0.5, [1.5, 1.8], [-0.5, -0.2]), (1.5, [1.0, 1.2], [])])
    bad = _trajectory_message(['right_knee'], [(1.0, [2.5], [])])
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        user = ProbeUser(node)
        user.subscribe_plans()
        planner = start(MODULE, *args())
        user.wait_plans(1)
        user.set_sim_time(now)
        user.send_trajectory(msg)
        planner.wait_for_log('accepted joint_trajectory: left_knee, right_knee: 2 points from '
                             't = 6.000 s to 7.500 s')
        new = user.wait_plans(2)[1]
        user.send_trajectory(bad)
        planner.wait_for_log('refused joint_trajectory: right_knee: point 0 position 2.5000 '
                             'rad (143.24 deg) is above the upper limit 2.0944 rad (120.00 '
                             'deg); keeping the current motion')
        time.sleep(0.3)
        assert user.count() == 2
    right, left = NAMES.index('right_knee'), NAMES.index('left_knee')
    np.testing.assert_array_equal(new.t, [now, now + 0.5, now + 1.5])
    expected = np.stack([rest, rest, rest])
    expected[1, [left, right]] = [1.5, 1.8]
    expected[2, [left, right]] = [1.0, 1.2]
    np.testing.assert_array_equal(new.q, expected)
    velocity = np.zeros((3, N))
    velocity[1, [left, right]] = [-0.5, -0.2]
    np.testing.assert_array_equal(new.qd, velocity)
    assert not new.qdd.any()


def test_a_namespaced_planner_times_its_plan_by_its_own_plant(tmp_path):
    """Two robots in one domain: /robot2's planner plans from /robot2's states, not /robot1's."""
    with processes(tmp_path) as start, probe_node('probe_user') as node:
        robot1, robot2 = (ProbeUser(node, f'/{robot}') for robot in ('robot1', 'robot2'))
        robot2.subscribe_plans()
        planner = start(MODULE, *args(), '-r', '__ns:=/robot2')
        robot2.wait_plans(1)
        # Two readers of the states: the planner's "now" and its action's feedback.
        wait_until(lambda: robot1.state_pub.get_subscription_count() == 0
                   and robot2.state_pub.get_subscription_count() == 2, 10.0,
                   "the planner's state readers on /robot2/joint_states only")
        robot1.set_clock(100.0)
        robot1.state_pub.publish(joint_state(list(NAMES), seconds_to_ns(50.0), np.zeros(N),
                                             np.zeros(N)))
        robot2.set_sim_time(SWEEP.end_time + 1.0)
        robot2.send_goal(['right_knee'], [1.0])
        planner.wait_for_log('accepted joint_goal')
        new = robot2.wait_plans(2)[1]
    assert new.t[0] == SWEEP.end_time + 1.0
