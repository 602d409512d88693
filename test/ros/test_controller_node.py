"""
The `computed_torque_controller` node as a real process over DDS.

The test process plays the plant (and the user) with a probe node: it publishes the plan and
joint states, and checks every answer against :class:`ComputedTorqueController` run here on
the same states with the plan sampled at the same stamps.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import threading
import time

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from biped_control.config import load_config, with_changes
from biped_control.control import ComputedTorqueController, Gains
from biped_control.robot import Robot
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_QOS, PLAN_QOS,
    TORQUE_TERMS, effort_values, joint_state, ns_from_time, plan_message, torque_terms_array)
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable, quintic
from helpers import REPO
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = pytest.mark.timeout(20)

MODULE = 'biped_control.ros.controller_node'
NODE = 'computed_torque_controller'
CONFIG = load_config()
NAMES = CONFIG.robot.joint_names
N = len(NAMES)
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
ROBOT = Robot(CONFIG.robot)


def args(**parameters):
    """Return the node's command line: the package's parameter file, then `-p` overrides."""
    out = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
    # The probe's states jump in sim time as no plant does: these tests test the law, so
    # no gap re-engages (re-engagement: test_controller_step, test_faults_control).
    parameters = {'reengage_gap': 60.0, **parameters}
    for name, value in parameters.items():
        out += ['-p', f'{name}:={value}']
    return out


def law(**changes):
    """Return the control law of the node's configuration (with `changes`), as the node does."""
    return ComputedTorqueController.from_config(ROBOT, with_changes(CONFIG.controller,
                                                                    **changes))


class ProbePlant:
    """Plays the plant: publishes plans and states, records every answer of the controller."""

    def __init__(self, node):
        self.node = node
        self.plan_pub = node.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self.state_pub = node.create_publisher(JointState, JOINT_STATES, LOOP_QOS)
        self.lock = threading.Lock()
        self.received = {EFFORT_COMMANDS: [], DESIRED_JOINT_STATES: [], TORQUE_TERMS: []}
        self.subs = [
            node.create_subscription(kind, topic, self._recorder(topic), LOOP_QOS)
            for topic, kind in ((EFFORT_COMMANDS, Float64MultiArray),
                                (DESIRED_JOINT_STATES, JointState),
                                (TORQUE_TERMS, Float64MultiArray))]

    def _recorder(self, topic):
        def record(msg, info):
            with self.lock:
                self.received[topic].append((msg, info['source_timestamp']))
        return record

    def count(self, topic=EFFORT_COMMANDS):
        with self.lock:
            return len(self.received[topic])

    def controller_subscribed(self):
        """Return True once the controller's plan subscription has matched our publisher."""
        return self.plan_pub.get_subscription_count() >= 1

    def controller_ready(self):
        """Return True once the controller subscribes joint_states and publishes its topics."""
        return (self.state_pub.get_subscription_count() >= 1
                and all(sub.get_publisher_count() >= 1 for sub in self.subs))

    def wait_ready(self, timeout=15.0):
        wait_until(self.controller_ready, timeout, 'the controller to become ready')

    def send_plan(self, table):
        self.plan_pub.publish(plan_message(table))

    def step(self, stamp_ns, q, qd, timeout=5.0):
        """Publish one state; return (tau, desired msg, terms (4, 10), source stamps)."""
        before = {topic: self.count(topic) for topic in self.received}
        self.state_pub.publish(joint_state(list(NAMES), stamp_ns, q, qd))
        wait_until(lambda: all(self.count(t) > before[t] for t in self.received), timeout,
                   'the answer to a joint state')
        with self.lock:
            (effort, t_effort), = self.received[EFFORT_COMMANDS][before[EFFORT_COMMANDS]:]
            (desired, t_desired), = self.received[DESIRED_JOINT_STATES][
                before[DESIRED_JOINT_STATES]:]
            (terms, t_terms), = self.received[TORQUE_TERMS][before[TORQUE_TERMS]:]
        return (effort_values(effort, N), desired, torque_terms_array(terms),
                (t_effort, t_desired, t_terms))


def states(count, t0=1.0, seed=0):
    """`count` states around the sweep, 1 ms apart from sim time t0: (stamp_ns, q, qd)."""
    rng = np.random.default_rng(seed)
    out = []
    for k in range(count):
        stamp = round(t0 * 1e9) + k * 1_000_000
        q, qd, _ = SWEEP.sample(stamp / 1e9)
        out.append((stamp, q + rng.normal(0.0, 0.01, N), qd + rng.normal(0.0, 0.05, N)))
    return out


def check_step(answer, expected, stamp_ns, plan):
    """Check the node's answer against the law run here for the same state and plan sample."""
    tau, desired, terms, (t_effort, t_desired, t_terms) = answer
    np.testing.assert_allclose(tau, expected.total, rtol=0.0, atol=1e-12)
    np.testing.assert_allclose(terms, expected.as_array(), rtol=0.0, atol=1e-12)
    np.testing.assert_array_equal(terms[3], tau)
    if not expected.saturated.any():
        np.testing.assert_allclose(terms[:3].sum(axis=0), tau, rtol=0.0, atol=1e-9)
    q_ref, qd_ref, _ = plan.sample(stamp_ns / 1e9)
    assert ns_from_time(desired.header.stamp) == stamp_ns
    assert tuple(desired.name) == NAMES
    np.testing.assert_array_equal(desired.position, q_ref)
    np.testing.assert_array_equal(desired.velocity, qd_ref)
    # Published in this order: effort_commands first, then desired_joint_states, torque_terms.
    assert t_effort <= t_desired <= t_terms
    return bool(np.array_equal(tau, expected.total))


class LawSteps:
    """
    Send states to the node one by one; check each answer against `reference` run here.

    The reference law is sampled on SWEEP at each state's stamp, with the time since the
    state before; a call returns whether the answer is the law's bit for bit.
    """

    def __init__(self, plant: ProbePlant, reference: ComputedTorqueController) -> None:
        self._plant, self._reference = plant, reference
        self._previous: int | None = None

    def __call__(self, stamp: int, q: np.ndarray, qd: np.ndarray) -> bool:
        dt = 0.0 if self._previous is None else (stamp - self._previous) / 1e9
        self._previous = stamp
        q_ref, qd_ref, qdd_ref = SWEEP.sample(stamp / 1e9)
        expected = self._reference.compute(q, qd, q_ref, qd_ref, qdd_ref, dt)
        return check_step(self._plant.step(stamp, q, qd), expected, stamp, SWEEP)


def test_commands_follow_the_law_and_the_plan(tmp_path):
    """Not ready before the plan; then every state is answered exactly by the law."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        controller = start(MODULE, *args(integral_gain=200.0))
        wait_until(plant.controller_subscribed, 15.0, 'the plan subscription')
        controller.wait_for_log(f'waiting up to {CONFIG.controller.plan_timeout:g} s for a plan')
        time.sleep(0.5)
        # Not ready: no joint_states subscription, none of the per-step publishers.
        assert plant.state_pub.get_subscription_count() == 0
        assert all(sub.get_publisher_count() == 0 for sub in plant.subs)
        assert node.count_publishers(EFFORT_COMMANDS) == 0

        plant.send_plan(SWEEP)
        plant.wait_ready()
        controller.wait_for_log('ready (plan received)')
        reference = law(integral_gain=200.0)
        previous = None
        exact = []
        for stamp, q, qd in states(40):
            dt = 0.0 if previous is None else (stamp - previous) / 1e9
            previous = stamp
            q_ref, qd_ref, qdd_ref = SWEEP.sample(stamp / 1e9)
            expected = reference.compute(q, qd, q_ref, qd_ref, qdd_ref, dt)
            exact.append(check_step(plant.step(stamp, q, qd), expected, stamp, SWEEP))
        assert np.any(reference.integral != 0.0)   # the integral path was exercised
        assert all(exact), 'commands are not bit-identical to the law'


def test_plan_timeout_holds_the_first_posture(tmp_path):
    """Without a plan the controller becomes ready after plan_timeout and holds q of state 0."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        controller = start(MODULE, *args(plan_timeout=1.5))
        wait_until(plant.controller_subscribed, 15.0, 'the plan subscription')
        assert plant.state_pub.get_subscription_count() == 0
        plant.wait_ready()
        controller.wait_for_log('no plan within plan_timeout')
        reference = law()
        rng = np.random.default_rng(1)
        q0 = np.radians([10.0, 20.0, 10.0, 30.0, 5.0, -10.0, 40.0, 20.0, 60.0, -5.0])
        hold = KnotTable([0.0], q0[None, :], np.zeros((1, N)), np.zeros((1, N)))
        stamp = 0
        for k in range(5):
            q = q0 + (0.0 if k == 0 else rng.normal(0.0, 0.02, N))
            qd = rng.normal(0.0, 0.1, N)
            expected = reference.compute(q, qd, q0, np.zeros(N), np.zeros(N), 0.0)
            check_step(plant.step(stamp, q, qd), expected, stamp, hold)
            stamp += 1_000_000
        controller.wait_for_log('no plan: holding the first joint state posture')
        # Gravity compensation + PD: at rest on q0 the command is the gravity torque.
        tau, _, terms, _ = plant.step(stamp, q0, np.zeros(N))
        np.testing.assert_allclose(tau, terms[2], rtol=0.0, atol=1e-9)
        # A plan arriving later replaces the hold.
        plant.send_plan(SWEEP)
        controller.wait_for_log('plan received')
        stamp, q, qd = states(1, t0=2.0)[0]
        q_ref, qd_ref, qdd_ref = SWEEP.sample(2.0)
        expected = reference.compute(q, qd, q_ref, qd_ref, qdd_ref, 0.0)
        check_step(plant.step(stamp, q, qd), expected, stamp, SWEEP)


def test_malformed_plan_is_refused_and_the_old_one_kept(tmp_path):
    """Wrong dims, NaN and non-increasing times are refused with a reason; plans replace."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)       # before the controller starts: transient-local
        controller = start(MODULE, *args())
        plant.wait_ready()
        controller.wait_for_log('plan received')
        rows = SWEEP.to_rows()
        wrong_dims = plan_message(SWEEP)
        wrong_dims.layout.dim[1].size = rows.shape[1] - 1
        wrong_dims.data = rows[:, :-1].ravel().tolist()
        with_nan = plan_message(SWEEP)
        with_nan.data[5] = math.nan
        backwards = Float64MultiArray()
        backwards.layout.dim = [MultiArrayDimension(label='knot', size=2, stride=2 * 31),
                                MultiArrayDimension(label='t_q_qd_qdd', size=31, stride=31)]
        backwards.data = rows[::-1].ravel().tolist()
        for message, reason in ((wrong_dims, 'expected 2 rows of 31 values'),
                                (with_nan, 'must be finite'),
                                (backwards, 'strictly increasing')):
            plant.plan_pub.publish(message)
            controller.wait_for_log(reason, timeout=5.0)
        assert controller.log().count('refused plan') == 3
        reference = law()
        for stamp, q, qd in states(3, t0=0.5):
            q_ref, qd_ref, qdd_ref = SWEEP.sample(stamp / 1e9)
            expected = reference.compute(q, qd, q_ref, qd_ref, qdd_ref, 0.0)
            check_step(plant.step(stamp, q, qd), expected, stamp, SWEEP)
        # A valid new plan replaces the old one at once.
        other = quintic(SWEEP.sample(0.5)[0], np.zeros(N), 1.0, t0=0.4).to_knots()
        plant.send_plan(other)
        controller.wait_for_log('new plan received')
        stamp, q, qd = states(1, t0=0.6)[0]
        q_ref, qd_ref, qdd_ref = other.sample(stamp / 1e9)
        expected = reference.compute(q, qd, q_ref, qd_ref, qdd_ref, 0.0)
        check_step(plant.step(stamp, q, qd), expected, stamp, other)


def test_bad_states_are_refused_without_a_command(tmp_path):
    """Wrong length, NaN and unknown names: an error per reason, no command; good ones go on."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        controller = start(MODULE, *args())
        plant.wait_ready()
        (stamp, q, qd), = states(1)
        plant.step(stamp, q, qd)
        short = joint_state(list(NAMES), stamp, q, qd)
        short.position = q[:-1].tolist()
        nan = joint_state(list(NAMES), stamp, q, qd)
        nan.velocity[3] = math.nan
        unknown = joint_state([f'joint_{i}' for i in range(N)], stamp, q, qd)
        for message, reason in ((short, 'position: expected 10 values, got 9'),
                                (nan, 'velocity: contains NaN or Inf'),
                                (unknown, "joint state lacks joint 'right_hip_pitch'")):
            plant.state_pub.publish(message)
            controller.wait_for_log(reason, timeout=5.0)
        time.sleep(0.3)
        assert plant.count() == 1, 'a command was sent for a refused state'
        assert controller.log().count('(no command sent)') == 3
        plant.step(stamp + 1_000_000, q, qd)
        assert plant.count() == 2


def test_state_timeout_warns_and_recovers(tmp_path):
    """Silence longer than state_timeout is reported; the next state is answered again."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        controller = start(MODULE, *args(state_timeout=0.2))
        plant.wait_ready()
        run = states(4)
        for stamp, q, qd in run[:3]:
            plant.step(stamp, q, qd)
        out = controller.wait_for_log('no joint_states for', timeout=5.0)
        assert 'resumed' not in out
        stamp, q, qd = run[3]
        plant.step(stamp, q, qd)
        controller.wait_for_log('joint_states resumed after', timeout=5.0)


def _set_parameters(node, client, **values):
    """Call set_parameters; return the list of (successful, reason)."""
    request = SetParameters.Request()
    for name, value in values.items():
        if isinstance(value, str):
            typed = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
        elif isinstance(value, tuple):
            typed = ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                                   double_array_value=list(value))
        else:
            typed = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
        request.parameters.append(ParameterMsg(name=name, value=typed))
    future = client.call_async(request)
    wait_until(future.done, 5.0, 'the set_parameters response')
    return [(r.successful, r.reason) for r in future.result().results]


def test_gains_change_at_run_time(tmp_path):
    """Valid gain changes apply at once (integrator kept); invalid ones are refused."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        controller = start(MODULE, *args(integral_gain=200.0))
        client = node.create_client(SetParameters, f'/{NODE}/set_parameters')
        plant.wait_ready()
        assert client.wait_for_service(timeout_sec=5.0)
        reference = law(integral_gain=200.0)
        run = states(8)
        step = LawSteps(plant, reference)

        for state in run[:3]:
            step(*state)
        results = _set_parameters(node, client, natural_frequency_hz=4.0, integral_gain=300.0,
                                  torque_limit=15.0)
        assert results == [(True, '')] * 3
        controller.wait_for_log('new gains: f_n 4 Hz')
        reference.gains = Gains.from_natural_frequency(4.0, 1.0, 300.0, N)
        reference.torque_limit = 15.0
        for state in run[3:6]:
            step(*state)
        results = _set_parameters(node, client, natural_frequency_hz=0.0, damping_ratio=-1.0,
                                  model_mass_scale=2.0, torque_limit='strong')
        assert [ok for ok, _ in results] == [False] * 4
        assert 'natural_frequency_hz: must be > 0' in results[0][1]
        assert 'read-only' in results[2][1]
        assert 'torque_limit: expected a number' in results[3][1]
        for state in run[6:]:
            step(*state)


def test_gains_per_joint_drive_each_joint_and_change_at_run_time(tmp_path):
    """
    A list of f_n, one per joint, is each joint's gain: every answer is the law's with them.

    At run time another list applies at once, by ``ros2 param set`` as by a service call;
    a list of another length, or one joint past its own stability limit, is refused naming
    the joint, and the gains in force stay.
    """
    first = (4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0, 11.0, 12.0, 13.0)
    second = tuple(reversed(first))
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        controller = start(MODULE, *args(natural_frequency_hz='[' + ', '.join(map(str, first))
                                         + ']', integral_gain=0.0))
        client = node.create_client(SetParameters, f'/{NODE}/set_parameters')
        plant.wait_ready()
        assert client.wait_for_service(timeout_sec=5.0)
        controller.wait_for_log('f_n [4, 5, 6, 7, 8, 9, 10, 11, 12, 13] Hz')
        reference = law(natural_frequency_hz=first, integral_gain=0.0)
        assert not np.allclose(reference.gains.kp, reference.gains.kp[0])
        step = LawSteps(plant, reference)
        run = states(6)
        for state in run[:2]:
            assert step(*state)
        assert _set_parameters(node, client, natural_frequency_hz=second) == [(True, '')]
        controller.wait_for_log('new gains: f_n [13, 12, 11')
        reference.gains = law(natural_frequency_hz=second, integral_gain=0.0).gains
        for state in run[2:4]:
            assert step(*state)
        (ok, why), = _set_parameters(node, client, natural_frequency_hz=(10.0, 10.0))
        assert not ok and 'natural_frequency_hz: 2 values for the 10 joints' in why, why
        unstable = second[:3] + (80.0,) + second[4:]
        (ok, why), = _set_parameters(node, client, natural_frequency_hz=unstable)
        assert not ok and 'natural_frequency_hz[3] (right_knee): 80 Hz is not below' in why, why
        for state in run[4:]:
            assert step(*state)


def test_saturation_is_warned_and_visible(tmp_path):
    """A tiny torque limit saturates: warning naming the joints, total row = saturated tau."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        controller = start(MODULE, *args(torque_limit=1e-4))
        plant.wait_ready()
        (stamp, q, qd), = states(1)
        tau, _, terms, _ = plant.step(stamp, q, qd)
        law_sum = terms[:3].sum(axis=0)
        np.testing.assert_allclose(terms[3], np.clip(law_sum, -1e-4, 1e-4), atol=1e-15)
        saturated = np.abs(law_sum) > 1e-4
        assert saturated.sum() >= 5
        np.testing.assert_array_equal(np.abs(tau[saturated]), 1e-4)
        names = ', '.join(name for name, hit in zip(NAMES, saturated) if hit)
        controller.wait_for_log(f'torque saturated at +-0.0001 N*m on: {names}', timeout=5.0)


def test_restart_resumes_tracking(tmp_path):
    """A controller killed mid-run is replaced by a new one that gets the plan again."""
    with processes(tmp_path) as start, probe_node('probe_plant') as node:
        plant = ProbePlant(node)
        plant.send_plan(SWEEP)
        # Fast DDS may take 3-5 s to deliver the transient-local plan to a reader that
        # joins while a killed one is still matched: a long plan_timeout keeps this test
        # about the restart, not about the timeout.
        first = start(MODULE, *args(plan_timeout=15.0))
        plant.wait_ready()
        run = states(6)
        for stamp, q, qd in run[:3]:
            plant.step(stamp, q, qd)
        first.stop(signal.SIGKILL)
        second = start(MODULE, *args(plan_timeout=15.0))
        second.wait_for_log('ready (plan received)')
        stamp, q, qd = run[3]
        deadline = time.monotonic() + 10.0
        answer = None
        while answer is None:        # states sent before the new one matched are lost
            try:
                answer = plant.step(stamp, q, qd, timeout=0.3)
            except AssertionError:
                if time.monotonic() > deadline:
                    raise
        q_ref, qd_ref, qdd_ref = SWEEP.sample(stamp / 1e9)
        check_step(answer, law().compute(q, qd, q_ref, qd_ref, qdd_ref, 0.0), stamp, SWEEP)


def test_bad_parameter_exits_2_naming_it():
    """An invalid damping ratio ends the node at start-up: exit 2, one line on stderr."""
    proc = subprocess.run([sys.executable, '-m', MODULE, *args(damping_ratio=-1)], cwd=REPO,
                          capture_output=True, text=True, timeout=15)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith('[FATAL] parameter error: damping_ratio')
