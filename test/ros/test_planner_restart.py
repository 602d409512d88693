"""
A planner killed (kill -9) and restarted while a run is under way: the goal reached stays.

Real processes over DDS: plant, controller and planner in lockstep; a probe sends a
`joint_goal`, waits until the move is over, kills the planner with SIGKILL and starts a new
one. Truths: the plant's own `joint_states` (speeds within `joint_velocity_limit`, the joints
on the goal), the controller's `desired_joint_states` (the reference never leaves the goal),
every plan published on `joint_reference`, and the limits of the description. Fails on the
planner that republished its sweep from t = 0 at every start (the reference stepped from the
goal, 57.3 deg, to the sweep's end, 120 deg, and the knee reached 25.6 rad/s).
"""

from __future__ import annotations

import signal
import threading

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.node_args import ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, JOINT_GOAL, JOINT_REFERENCE, JOINT_STATES, PLAN_QOS, ns_from_time,
    plan_table)
from biped_control.ros.planner_node import START_SILENCE, start_decision

PLANNER, CONTROLLER, PLANT = (
    'biped_control.ros.planner_node', 'biped_control.ros.controller_node', 'biped_sim.plant_node')
CONFIG = load_config()
NAMES = list(CONFIG.robot.joint_names)
N = len(NAMES)
SPEED_LIMIT = CONFIG.robot.joint_velocity_limit     # rad/s
KNEE = NAMES.index('right_knee')
GOAL = 1.0                                          # rad (57.3 deg)
#: Deep enough that a stall of the test process drops no state; volatile, as the streams are
#: (the plant's first step waits for this reader).
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: Sim time [s] the run goes on after the new planner has started.
AFTER = 2.0

pytestmark = pytest.mark.timeout(180)


class Rows:
    """Every message of one JointState topic: stamps [s], positions and velocities."""

    def __init__(self, node, topic: str) -> None:
        self._rows: list[tuple[float, np.ndarray, np.ndarray]] = []
        self._lock = threading.Lock()
        node.create_subscription(JointState, topic, self._on_message, PROBE_QOS)

    def _on_message(self, msg: JointState) -> None:
        row = (ns_from_time(msg.header.stamp) / 1e9, np.array(msg.position),
               np.array(msg.velocity))
        with self._lock:
            self._rows.append(row)

    def last_stamp(self) -> float:
        with self._lock:
            return self._rows[-1][0] if self._rows else -1.0

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        with self._lock:
            rows = list(self._rows)
        return (np.array([r[0] for r in rows]), np.array([r[1] for r in rows]),
                np.array([r[2] for r in rows]))


class Plans:
    """Every plan published on `joint_reference`, as knot tables."""

    def __init__(self, node) -> None:
        self._plans: list = []
        self._lock = threading.Lock()
        node.create_subscription(Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)

    def _on_plan(self, msg: Float64MultiArray) -> None:
        with self._lock:
            self._plans.append(plan_table(msg, N))

    def all(self) -> list:
        with self._lock:
            return list(self._plans)


WAIT = CONFIG.planner.start_wait


@pytest.mark.parametrize('stamp_ns, waited, writer_found, decision', [
    (None, 0.0, None, None),                        # nothing seen yet: look on
    (None, WAIT, None, 'sweep'),                    # no plant at all: a fresh start
    (None, WAIT, START_SILENCE, 'sweep'),           # a plant that says nothing: waiting
    (None, WAIT, 0.5 * START_SILENCE, None),        # a plant found just now: give it time
    (None, 10 * WAIT, 0.5 * START_SILENCE, None),
    (0, 0.0, 0.0, 'sweep'),                         # the plant's first state, t = 0
    (1_000_000, 0.0, 0.0, 'join'),                  # past t = 0: a run under way
    (57_300_000_000, 10 * WAIT, None, 'join'),
])
def test_how_a_planner_starts(stamp_ns, waited, writer_found, decision):
    assert start_decision(stamp_ns, waited, writer_found, WAIT) == decision


def _run_to_goal(start, node, states: Rows):
    """Start the pipeline, send the knee goal at t > 0.2 s; return the goal plan's end [s]."""
    plans = Plans(node)
    goal_pub = node.create_publisher(JointState, JOINT_GOAL, 10)
    planner = start(PLANNER, *ros_args())
    start(CONTROLLER, *ros_args())
    start(PLANT, *ros_args())
    wait_until(lambda: states.last_stamp() > 0.2, 60, 'the run under way')
    wait_until(lambda: goal_pub.get_subscription_count() >= 1, 10, "the planner's goal topic")
    goal_pub.publish(JointState(name=['right_knee'], position=[GOAL]))
    planner.wait_for_log(f'accepted {JOINT_GOAL}', timeout=20)
    wait_until(lambda: len(plans.all()) >= 2, 10, 'the goal plan')
    return planner, plans, plans.all()[1].end_time


def test_a_restarted_planner_leaves_the_goal_in_force(tmp_path):
    """Goal reached, planner kill -9 and restarted: no new plan, the robot stays on the goal."""
    with processes(tmp_path) as start, probe_node('planner_restart') as node:
        states = Rows(node, JOINT_STATES)
        desired = Rows(node, DESIRED_JOINT_STATES)
        planner, plans, goal_end = _run_to_goal(start, node, states)
        wait_until(lambda: states.last_stamp() > goal_end + 0.5, 60, 'the move over')
        planner.proc.send_signal(signal.SIGKILL)
        planner.proc.wait(10)
        killed_at = states.last_stamp()
        restarted = start(PLANNER, *ros_args())
        out = restarted.wait_for_log('listening for goals', timeout=30)
        restarted_at = states.last_stamp()
        wait_until(lambda: states.last_stamp() > restarted_at + AFTER, 60,
                   f'{AFTER} s of sim time after the restart')
        stamps, q, qd = states.arrays()
        desired_stamps, q_ref, _ = desired.arrays()
        published = plans.all()
    print(f'killed at t = {killed_at:.3f} s, restarted by t = {restarted_at:.3f} s; '
          f'max speed after the kill {np.abs(qd[stamps > killed_at]).max():.4f} rad/s')
    assert 'published the sweep' not in out, out
    assert len(published) == 2, f'{len(published)} plans: the new planner published one'
    after = stamps > killed_at
    assert np.abs(qd[after]).max() < SPEED_LIMIT
    assert np.abs(q[after, KNEE] - GOAL).max() < np.radians(0.5)
    reference = q_ref[desired_stamps > goal_end]
    assert np.abs(reference[:, KNEE] - GOAL).max() < 1e-12


def test_a_restarted_planner_moves_on_from_the_current_state(tmp_path):
    """After a restart a new goal starts at the plant's state, within the limits."""
    with processes(tmp_path) as start, probe_node('planner_restart_goal') as node:
        states = Rows(node, JOINT_STATES)
        goal_pub = node.create_publisher(JointState, JOINT_GOAL, 10)
        planner, plans, goal_end = _run_to_goal(start, node, states)
        wait_until(lambda: states.last_stamp() > goal_end + 0.2, 60, 'the move over')
        planner.proc.send_signal(signal.SIGKILL)
        planner.proc.wait(10)
        restarted = start(PLANNER, *ros_args())
        restarted.wait_for_log('listening for goals', timeout=30)
        wait_until(lambda: goal_pub.get_subscription_count() >= 1, 10, 'the new goal topic')
        goal_pub.publish(JointState(name=['left_knee'], position=[0.5]))
        restarted.wait_for_log(f'accepted {JOINT_GOAL}', timeout=20)
        wait_until(lambda: len(plans.all()) >= 3, 10, 'the new goal plan')
        move = plans.all()[2]
        wait_until(lambda: states.last_stamp() > move.end_time + 0.2, 60, 'the second move')
        stamps, q, qd = states.arrays()
    start_time = move.start_time
    measured = q[np.flatnonzero(stamps <= start_time)[-1]]
    # The move starts where the robot was (the last state the planner read), the knee that
    # is not named stays on its goal, the left knee ends on 0.5 rad.
    np.testing.assert_allclose(move.q[0], measured, rtol=0.0, atol=np.radians(0.5))
    assert move.q[-1][KNEE] == pytest.approx(move.q[0][KNEE])
    assert move.q[-1][NAMES.index('left_knee')] == 0.5
    assert np.abs(qd[stamps > goal_end]).max() < SPEED_LIMIT
    assert abs(q[-1][NAMES.index('left_knee')] - 0.5) < np.radians(0.5)
