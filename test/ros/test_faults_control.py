"""
Faults injected from outside into real node processes, and what the nodes guarantee.

The plant's actuator limits, checked plans and gains, and a starved realtime controller.

Truths: the description's limits (effort, joint positions, speed), an in-process
:class:`biped_sim.plant.MujocoPlant` stepped with the clamped torques, the paper's sweep
computed here, and the real `ros2 param set`. Each test fails on the code before the
guarantee it names (a huge command was applied and MuJoCo went unstable; a plan at 3 rad and
f_n = 1000 Hz were accepted; a starved realtime controller left the legs to fall and then
slammed them with the saturated torque).
"""

from __future__ import annotations

import os
import signal
import subprocess
import threading
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.node_args import refusal, ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, EFFORT_COMMANDS, JOINT_GOAL, JOINT_REFERENCE, JOINT_STATES,
    LOOP_QOS, PLAN_QOS, effort_command, ns_from_time, plan_message)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable
from biped_sim.plant import MujocoPlant

PLANNER, CONTROLLER, PLANT = (
    'biped_control.ros.planner_node', 'biped_control.ros.controller_node', 'biped_sim.plant_node')
CONFIG = load_config()
NAMES = list(CONFIG.robot.joint_names)
LOWER = np.tile(CONFIG.robot.lower_limits, 2)       # rad
UPPER = np.tile(CONFIG.robot.upper_limits, 2)       # rad
EFFORT_LIMIT = CONFIG.robot.joint_effort_limit      # N m
SPEED_LIMIT = CONFIG.robot.joint_velocity_limit     # rad/s
ACCELERATION_LIMIT = CONFIG.robot.joint_acceleration_limit  # rad/s^2
#: Largest torque step allowed [N m]: switching between the controller's torque and the
#: plant's hold is about the start of a run's step from zero to G(q) (1.1 N m); a starved
#: controller's slam was 13-40 N m (the saturation flipping sign).
TORQUE_STEP = 2.0
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()

#: Deep enough that a stall of the test process drops no state (realtime: 1 kHz).
# Volatile, as the streams are: a plant starts stepping once every reader it knows of is
# matched, so a probe created before the plant gets every state.
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

# Serial: wall-clock windows (stops, kills, leases, deadlines) that a test beside it would
# stretch.
pytestmark = [pytest.mark.timeout(120), pytest.mark.serial]


class Recorder:
    """Every message of one JointState topic, as (stamp [ns], position, velocity, effort)."""

    def __init__(self, node, topic: str) -> None:
        self._rows: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self._lock = threading.Lock()
        node.create_subscription(JointState, topic, self._on_message, PROBE_QOS)

    def _on_message(self, msg: JointState) -> None:
        row = (ns_from_time(msg.header.stamp), np.array(msg.position), np.array(msg.velocity),
               np.array(msg.effort))
        with self._lock:
            self._rows.append(row)

    def rows(self) -> list[tuple[int, np.ndarray, np.ndarray, np.ndarray]]:
        with self._lock:
            return list(self._rows)


# -- 2. actuator limits in the plant --------------------------------------------------------

def test_huge_commands_are_clamped_to_the_effort_limit_and_reported(tmp_path):
    """effort_commands of 1e6 and 1e12 N m: applied and reported as +-20 N m, warned once."""
    huge = np.array([1e6, -1e6, 1e12, -1e12, 0.5, 1e300, -EFFORT_LIMIT, 25.0, 0.0, -1e9])
    applied = np.clip(huge, -EFFORT_LIMIT, EFFORT_LIMIT)
    states: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
    lock = threading.Lock()
    with processes(tmp_path) as start, probe_node('fault_huge_commands') as node:
        command_pub = node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
        plan_pub = node.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        plan_pub.publish(plan_message(SWEEP))

        def answer(msg: JointState) -> None:
            with lock:
                states.append((ns_from_time(msg.header.stamp), np.array(msg.position),
                               np.array(msg.velocity), np.array(msg.effort)))
                count = len(states)
            if count <= 50:             # lockstep: each answer steps the plant once
                command_pub.publish(effort_command(huge if count <= 3 else np.zeros(10)))

        node.create_subscription(JointState, JOINT_STATES, answer, PROBE_QOS)
        plant = start(PLANT, *ros_args(command_timeout=1.0,
                                       controller_name='/fault_huge_commands'))
        wait_until(lambda: len(states) > 50, 30, '50 answered states')
        log = plant.log()
    with lock:
        run = list(states[:51])
    assert [stamp for stamp, *_ in run] == [k * 1_000_000 for k in range(51)]
    twin = MujocoPlant(CONFIG.robot, CONFIG.plant)
    twin.reset(run[0][1])
    for k, (_, q, qd, effort) in enumerate(run[1:], start=1):
        tau = applied if k <= 3 else np.zeros(10)
        np.testing.assert_array_equal(effort, tau, err_msg=f'effort reported in state {k}')
        twin.step(tau)
        np.testing.assert_array_equal(q, twin.q, err_msg=f'q of state {k}')
        np.testing.assert_array_equal(qd, twin.qd, err_msg=f'qd of state {k}')
    assert 'MuJoCo' not in log, log
    warnings = [line for line in log.splitlines() if 'clamped commands' in line]
    assert len(warnings) == 1, log                 # throttled: one line per second
    assert (f'clamped commands to the effort limit +-{EFFORT_LIMIT:g} N*m: right_hip_pitch '
            '1e+06, right_hip_yaw -1e+06, right_hip_roll 1e+12') in warnings[0]


# -- 3. plans and gains are checked ---------------------------------------------------------

def test_a_foreign_plan_outside_the_limits_is_refused_and_the_sweep_goes_on(tmp_path):
    """
    A well-formed plan at 3 rad from a second publisher: refused in one line, the sweep kept.

    The planner, for its part, refuses a goal whose move would exceed the acceleration limit,
    and publishes nothing but the sweep.
    """
    with processes(tmp_path) as start, probe_node('fault_foreign_plan') as node:
        desired = Recorder(node, DESIRED_JOINT_STATES)
        plans: list[Float64MultiArray] = []
        node.create_subscription(Float64MultiArray, JOINT_REFERENCE, plans.append, PLAN_QOS)
        foreign = node.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        goal_pub = node.create_publisher(JointState, JOINT_GOAL, 10)
        planner = start(PLANNER, *ros_args(move_duration=0.05))
        controller = start(CONTROLLER, *ros_args())
        plant = start(PLANT, *ros_args(end_time=6.0))
        wait_until(lambda: len(desired.rows()) > 100, 60, 'the controller tracking the sweep')
        zero = np.zeros((2, 10))
        foreign.publish(plan_message(KnotTable([0.0, 1.0], np.full((2, 10), 3.0), zero, zero)))
        controller.wait_for_log('refused plan on joint_reference', timeout=20)
        plant.wait_for_log('end_time reached', timeout=60)
        goal = JointState(name=['right_knee'], position=[1.0])   # 1.1 rad in 0.05 s
        goal_pub.publish(goal)
        planner.wait_for_log(f'refused {JOINT_GOAL}', timeout=20)
        time.sleep(0.5)
        rows = desired.rows()
        controller_log, planner_log = controller.log(), planner.log()
    refusals = [line for line in controller_log.splitlines() if 'refused plan' in line]
    assert len(refusals) == 1 and 'new plan' not in controller_log, controller_log
    assert ('right_hip_pitch at t=0.000 s: position 3.0000 rad above upper limit 0.7854 rad'
            in refusals[0]) and 'keeping the current plan' in refusals[0]
    # Every reference the controller tracked, before and after, is the sweep's.
    assert len(rows) == 6001
    for stamp, position, velocity, _ in rows:
        q_ref, qd_ref, _ = SWEEP.sample(stamp / 1e9)
        np.testing.assert_allclose(position, q_ref, rtol=0.0, atol=1e-12)
        np.testing.assert_allclose(velocity, qd_ref, rtol=0.0, atol=1e-12)
    refused_goal = next(line for line in planner_log.splitlines() if 'refused joint_goal' in line)
    assert 'right_knee at t=6.0' in refused_goal and 'acceleration' in refused_goal
    assert f'exceeds limit {ACCELERATION_LIMIT:.4f} rad/s^2' in refused_goal
    assert len(plans) == 2                         # the sweep and our foreign plan, no other


def test_a_too_short_sweep_ends_the_planner_in_one_line():
    """The planner never publishes a plan beyond the limits: a 0.2 s sweep is a bad setting."""
    assert refusal(PLANNER, timeout=30, sweep_duration=0.2).startswith(
        '[FATAL] parameter error: sweep_duration: 0.2 s is too short for the joint limits: ')


def test_unstable_gains_are_refused_at_start_up_in_one_line():
    """f_n above half the sampled loop's stability limit: exit 2, one line naming the limit."""
    assert refusal(CONTROLLER, timeout=30, natural_frequency_hz=100.0) == (
        '[FATAL] parameter error: natural_frequency_hz: 100 Hz is not below '
        "65.92 Hz, 0.5 of the sampled loop's stability limit 131.85 Hz at "
        "timestep 0.001 s and damping_ratio 1 (Jury's test)")


@pytest.mark.slow
def test_ros2_param_set_of_an_unstable_gain_is_refused(ros2_env, tmp_path):
    """`ros2 param set ... natural_frequency_hz 1000.0`: refused naming the limit; 20 taken."""
    from helpers.ros2_processes import commands

    def ros2_param(*args: str) -> str:
        done = subprocess.run(['ros2', 'param', *args], env=ros2_env, capture_output=True,
                              text=True, timeout=60)
        return done.stdout + done.stderr

    name = '/computed_torque_controller'
    with commands(tmp_path, ros2_env) as start:
        node = start('ros2', 'run', 'biped_control', 'computed_torque_controller',
                     '--ros-args', '-p', 'plan_timeout:=0.0')
        node.wait_for_log('ready', timeout=60)
        refused = ros2_param('set', name, 'natural_frequency_hz', '1000.0')
        kept = ros2_param('get', name, 'natural_frequency_hz')
        torque = ros2_param('set', name, 'torque_limit', '25.0')
        taken = ros2_param('set', name, 'natural_frequency_hz', '20.0')
        now = ros2_param('get', name, 'natural_frequency_hz')
        log = node.log()
    assert 'Setting parameter failed' in refused and '65.92 Hz' in refused, refused
    assert 'stability limit 131.85 Hz' in refused, refused
    assert 'Double value is: 10.0' in kept, kept
    assert "exceeds the joints' effort limit 20 N*m" in torque, torque
    assert 'Set parameter successful' in taken and 'Double value is: 20.0' in now, (taken, now)
    assert log.count('refused parameter change') == 2, log


# -- 1. a starved realtime controller -------------------------------------------------------

def test_a_starved_realtime_controller_leaves_the_robot_within_its_limits(tmp_path):
    """
    SIGSTOP the controller for 1.5 s mid-sweep (realtime, default settings), then SIGCONT.

    The plant holds the posture it had; the controller blends back onto the plan: the run
    stays finite, within the joint limits, under the speed limit, with no torque slam.

    Over UDP: the realtime plant goes on publishing its states while the controller is
    stopped, and Fast DDS's shared-memory transport can lose a stopped process for good when
    a writer fills its port queue meanwhile (a CI run: the controller never received a state
    again), as with `controller_loss: passive` (test_authority.py).
    """
    udp = {'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'}
    with processes(tmp_path) as start, probe_node('fault_starved') as node:
        states = Recorder(node, JOINT_STATES)
        start(PLANNER, *ros_args(), env=udp)
        controller = start(CONTROLLER, *ros_args(), env=udp)
        plant = start(PLANT, *ros_args(mode='realtime', end_time=6.0), env=udp)
        wait_until(lambda: any(stamp > 1.5e9 for stamp, *_ in states.rows()[-5:]), 60,
                   'sim time 1.5 s')
        os.kill(controller.proc.pid, signal.SIGSTOP)
        stopped_at = states.rows()[-1][0]
        time.sleep(1.5)
        os.kill(controller.proc.pid, signal.SIGCONT)
        plant.wait_for_log('end_time reached', timeout=60)
        time.sleep(0.5)
        rows = states.rows()
        plant_log, controller_log = plant.log(), controller.log()
    assert 'holding the posture' in plant_log, plant_log
    assert 're-engaging at t =' in controller_log, controller_log
    stamps = np.array([stamp for stamp, *_ in rows])
    q = np.array([row[1] for row in rows])
    qd = np.array([row[2] for row in rows])
    effort = np.array([row[3] for row in rows])
    assert np.isfinite(q).all() and np.isfinite(qd).all() and np.isfinite(effort).all()
    excursion = np.max(np.maximum(q - UPPER, LOWER - q))
    speed = np.abs(qd).max()
    after = stamps >= stopped_at
    step = np.abs(np.diff(effort[after], axis=0)).max()
    print(f'starved 1.5 s: excursion past the limits {np.degrees(excursion):.3f} deg, '
          f'max speed {speed:.3f} rad/s, max torque step after the stop {step:.3f} N*m')
    assert excursion < np.radians(1.0), f'{np.degrees(excursion):.2f} deg past a limit'
    assert speed < SPEED_LIMIT, f'{speed:.2f} rad/s'
    assert step < TORQUE_STEP, f'a torque step of {step:.2f} N*m after the controller stopped'
