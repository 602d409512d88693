"""
The `mujoco_plant` node as a real process over Fast DDS; the test process is its controller.

Truths: the in-process :class:`biped_sim.plant.MujocoPlant` built from the same description
and stepped with the same torques (the node must reproduce it bit for bit), Pinocchio's
forward dynamics for the first passive step, the lockstep protocol of DESIGN.md section 2
(one state per command, stamps k * timestep without gaps, effort = the torque applied) and
the wall clock for the real-time modes. No part of the plant is mocked.
"""

from __future__ import annotations

import math
import re
import signal
import subprocess
import sys
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass

import mujoco
import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers import REPO
from helpers.ros_harness import probe_node, processes, wait_until
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from biped_control import load_config
from biped_control.robot import Robot
from biped_control.ros.interface import (
    CLOCK, EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_QOS, PLAN_QOS,
    effort_command, ns_from_time, plan_message)
from biped_control.trajectory import quintic
from biped_control.urdf import build_urdf
from biped_sim.plant import MujocoPlant

PLANT = 'biped_sim.plant_node'
CONFIG = load_config()
DT = CONFIG.plant.timestep                          # s
DT_NS = int(round(DT * 1e9))
DAMPING = CONFIG.plant.timeout_damping              # N m s / rad
Q0 = np.tile(CONFIG.robot.lower_limits, 2)          # rad, first knot of the test plan
NAMES = list(CONFIG.robot.joint_names)

#: The probe's readers: deep enough that a hiccup of the test process (2 kHz in the
#: realtime x2 test) drops nothing; compatible with the plant's LOOP_QOS writers.
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

#: command_timeout [s, wall] of the tests that do not test the timeout: a stall of this
#: shared machine must not trigger the safe behaviour (an answer that comes after a safe step
#: answers an older state, and the loop would run one command late from then on).
PATIENT = 1.0
#: controller_wait [s, wall] of the tests that start a lone plant: discovery on a loaded
#: machine can take one Fast DDS announcement period (~3 s, seen) instead of ~0.1 s.
DISCOVERY = 5.0

pytestmark = pytest.mark.timeout(30)


def plant_args(**params: object) -> list[str]:
    """Return the plant's command line: the package's parameter file, `-p name:=value`."""
    args = ['--ros-args', '--params-file', 'config/biped.yaml']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    return args


def hold_command(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """
    Return a state-dependent test command [N m]: PD towards Q0 plus a slow wobble.

    The gains keep the explicit step stable for the light distal links (at 1 kHz).
    """
    return 2.0 * (Q0 - q) - 0.01 * qd + 0.2 * math.sin(0.01 * k)


def assert_stable(plant: MujocoPlant) -> None:
    """Check that MuJoCo met no unstable acceleration (it would have reset its data)."""
    assert plant.data.warning[mujoco.mjtWarning.mjWARN_BADQACC].number == 0


@dataclass(frozen=True)
class State:
    """One received joint_states message."""

    stamp: int              # ns
    q: np.ndarray           # rad
    qd: np.ndarray          # rad/s
    effort: np.ndarray      # N m
    names: tuple[str, ...]
    wall: float             # s, time.monotonic() at arrival


class Controller:
    """
    The test's controller on a probe node: records every state and answers with `policy`.

    `policy(k, state)` returns the command for state number k (an array, or a raw
    Float64MultiArray for malformed commands), or None to stay silent. Without a policy the
    probe only listens (no effort_commands publisher: the plant sees no controller).
    """

    def __init__(self, node, policy=None, plan_start: np.ndarray | None = Q0) -> None:
        self.states: list[State] = []
        self.sent: list[object] = []        # per state: what was published (None: nothing)
        self.policy = policy
        self._lock = threading.Lock()
        self._pub = (node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
                     if policy is not None else None)
        self._plan_pub = node.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        if plan_start is not None:
            goal = np.tile(CONFIG.robot.upper_limits, 2)
            self._plan_pub.publish(plan_message(quintic(plan_start, goal, 5.0).to_knots()))
        self._node = node
        self._sub = node.create_subscription(JointState, JOINT_STATES, self._on_state, PROBE_QOS)

    def _on_state(self, msg: JointState) -> None:
        state = State(ns_from_time(msg.header.stamp), np.array(msg.position),
                      np.array(msg.velocity), np.array(msg.effort), tuple(msg.name),
                      time.monotonic())
        with self._lock:
            k = len(self.states)
            self.states.append(state)
            command = self.policy(k, state) if self.policy is not None else None
            self.sent.append(command)
            if command is None:
                return
        self._pub.publish(command if isinstance(command, Float64MultiArray)
                          else effort_command(np.asarray(command, dtype=float)))

    def publish(self, command: np.ndarray) -> None:
        """Publish one command outside the state callback (a late answer)."""
        self._pub.publish(effort_command(np.asarray(command, dtype=float)))

    def leave(self) -> None:
        """Stop being a controller: destroy the publisher and the subscription."""
        if self._pub is not None:
            self._node.destroy_publisher(self._pub)
        self._node.destroy_subscription(self._sub)

    def count(self) -> int:
        with self._lock:
            return len(self.states)

    def snapshot(self) -> list[State]:
        with self._lock:
            return list(self.states)


def replay(states: list[State], mass_scale: float = 1.0) -> MujocoPlant:
    """Step an in-process plant with the efforts the node reported; assert identical states."""
    plant = MujocoPlant(CONFIG.robot.with_mass_scale(mass_scale), CONFIG.plant)
    plant.reset(states[0].q)
    for k, state in enumerate(states[1:], start=1):
        if state.stamp == 0:            # the node was reset
            plant.reset(state.q)
        else:
            plant.step(state.effort)
        np.testing.assert_array_equal(plant.q, state.q, err_msg=f'q of state {k}')
        np.testing.assert_array_equal(plant.qd, state.qd, err_msg=f'qd of state {k}')
    assert_stable(plant)
    return plant


def assert_consecutive(states: list[State], first_k: int = 0) -> None:
    """Stamps are (first_k + i) * timestep exactly, with no gap."""
    stamps = [s.stamp for s in states]
    expected = [(first_k + i) * DT_NS for i in range(len(states))]
    assert stamps == expected, next(
        f'state {i}: stamp {a} ns, expected {b} ns' for i, (a, b) in enumerate(
            zip(stamps, expected)) if a != b)


def call(node, srv_type, name: str, request, timeout: float = 5.0):
    """Call a service of the plant from the probe node and return the response."""
    client = node.create_client(srv_type, name)
    assert client.wait_for_service(timeout_sec=timeout), f'{name} not available'
    future = client.call_async(request)
    wait_until(future.done, timeout, f'the response of {name}')
    return future.result()


def run_summary(log: str) -> tuple[float, int]:
    """Return (real-time factor, steps) of the run summary the plant logs at shutdown."""
    match = re.search(r'run summary: real-time factor ([0-9.]+) \(sim ([0-9.]+) s in wall '
                      r'([0-9.]+) s, (\d+) steps\)', log)
    assert match, f'no run summary in the log:\n{log}'
    return float(match.group(1)), int(match.group(4))


def observed_rate(states: list[State]) -> float:
    """Sim seconds per wall second seen by the subscriber (least-squares slope)."""
    wall = np.array([s.wall for s in states])
    return float(np.polyfit(wall - wall[0], np.array([s.stamp for s in states]) * 1e-9, 1)[0])


def test_lone_plant_falls_like_mujoco_in_process(tmp_path):
    """No controller: /clock then joint_states at real time, the legs fall as MuJoCo says."""
    steps = 300
    with processes(tmp_path) as start, probe_node('plant_test_lone') as node:
        listener = Controller(node)                 # listens only: not a controller
        clocks: list[int] = []
        node.create_subscription(Clock, CLOCK, lambda m: clocks.append(ns_from_time(m.clock)),
                                 PROBE_QOS)
        plant = start(PLANT, *plant_args(controller_wait=DISCOVERY))
        wait_until(lambda: listener.count() > steps, 15, f'{steps} lone states')
        # /clock is published right after each state: it may be one behind at this moment.
        wait_until(lambda: len(clocks) > steps, 5, f'{steps} /clock messages')
        states = listener.snapshot()[:steps + 1]
        log = plant.log()
    assert "starting at the plan's first knot" in log
    assert 'no controller matched' in log
    assert states[0].names == tuple(NAMES)
    assert_consecutive(states)
    assert clocks[:steps + 1] == [s.stamp for s in states]
    # At rest on the plan's first knot at t = 0, zero torque reported.
    np.testing.assert_array_equal(states[0].q, Q0)
    np.testing.assert_array_equal(states[0].qd, np.zeros(10))
    np.testing.assert_array_equal(states[0].effort, np.zeros(10))
    # Safe behaviour: zero torque + damping, reported as applied: effort = -c * qd before.
    for prev, cur in zip(states, states[1:]):
        np.testing.assert_array_equal(cur.effort, -DAMPING * prev.qd)
    # Bit for bit the in-process plant stepped with the same torques from the same state.
    sim = MujocoPlant(CONFIG.robot, CONFIG.plant)
    sim.reset(Q0)
    for k, state in enumerate(states[1:], start=1):
        sim.step(-DAMPING * sim.qd)
        np.testing.assert_array_equal(sim.q, state.q, err_msg=f'state {k}')
        np.testing.assert_array_equal(sim.qd, state.qd, err_msg=f'state {k}')
    # Physics: the first (Euler) step from rest is qd1 = dt * M^-1 (-G), Pinocchio's ABA.
    qdd = Robot(CONFIG.robot).forward_dynamics(Q0, np.zeros(10), np.zeros(10))
    np.testing.assert_allclose(states[1].qd, DT * qdd, rtol=1e-9, atol=1e-12)
    assert np.max(np.abs(qdd)) > 1.0        # rad/s^2: it does fall
    falling = np.abs(qdd) > 0.01 * np.max(np.abs(qdd))
    assert np.all(np.sign(states[5].qd[falling]) == np.sign(qdd[falling]))
    assert np.all(np.abs(states[5].qd[falling]) > np.abs(states[1].qd[falling]))
    # Paced at real time (x 1), not raced: 300 steps take about 0.3 s of wall time.
    wall = states[-1].wall - states[0].wall
    assert 0.2 < wall < 2.0, f'{steps} lone steps took {wall:.3f} s'


def test_lockstep_one_state_per_command_matches_in_process(tmp_path):
    """The probe is the controller: exactly one state per command, bit-identical physics."""
    n = 1500
    with processes(tmp_path) as start, probe_node('plant_test_lockstep') as node:
        ctrl = Controller(node, lambda k, s: hold_command(k, s.q, s.qd) if k < n else None)
        plant = start(PLANT, *plant_args(command_timeout=PATIENT,
                                         controller_name='/plant_test_lockstep'))
        wait_until(lambda: ctrl.count() > n, 15, f'{n + 1} lockstep states')
        states = ctrl.snapshot()
        rate = n / (states[n].wall - states[0].wall)
        plant.wait_for_log('no command for', 5)     # silent probe: the plant holds
        time.sleep(PATIENT)
        after = ctrl.snapshot()
        log = plant.log()
    print(f'lockstep: {rate:.0f} steps/s with the probe answering')
    assert 'controller matched' in log
    assert_consecutive(after)
    np.testing.assert_array_equal(states[0].q, Q0)          # started at the plan's first knot
    np.testing.assert_array_equal(states[0].qd, np.zeros(10))
    for k in range(n):                                      # command k shows in state k + 1
        np.testing.assert_array_equal(after[k + 1].effort, ctrl.sent[k])
    # Nothing but the answer moves the plant: no state without an answer, a warning instead.
    assert len(after) == n + 1, f'{len(after) - n - 1} states published without an answer'
    assert 'holding at t = 1.500 s' in log
    # The in-process plant stepped with the same commands gives identical states.
    sim = MujocoPlant(CONFIG.robot, CONFIG.plant)
    sim.reset(Q0)
    for k in range(n):
        sim.step(np.asarray(ctrl.sent[k]))
        np.testing.assert_array_equal(sim.q, after[k + 1].q, err_msg=f'state {k + 1}')
        np.testing.assert_array_equal(sim.qd, after[k + 1].qd, err_msg=f'state {k + 1}')
    assert_stable(sim)


def test_lockstep_waits_for_the_controllers_own_reader(tmp_path):
    """
    Another reader of the states (a recorder) and a command writer are not yet a controller.

    The plant must not publish its first state before the node that sends commands reads the
    states: that reader is volatile, the state would never reach it and lockstep would stall
    at step 0 (seen with `biped_launch --record` when the recorder was matched first).
    """
    with (processes(tmp_path) as start, probe_node('plant_test_recorder') as recorder,
          probe_node('plant_test_late_reader') as node):
        Controller(recorder)                        # reads the states, publishes the plan
        node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
        plant = start(PLANT, *plant_args(command_timeout=PATIENT, controller_wait=30.0,
                                         controller_name='/plant_test_late_reader'))
        plant.wait_for_log('waiting up to', DISCOVERY)
        time.sleep(3.0)                             # discovery is done well within this
        assert 'starting at' not in plant.log()
        ctrl = Controller(node, lambda k, s: hold_command(k, s.q, s.qd), plan_start=None)
        wait_until(lambda: ctrl.count() > 100, 15, 'lockstep with the late reader')
        states = ctrl.snapshot()
    assert_consecutive(states)


def test_lone_plant_joins_lockstep_and_leaves_it(tmp_path):
    """A controller that appears gets lockstep (after a drain); when it leaves: lone again."""
    with processes(tmp_path) as start, probe_node('plant_test_join') as node:
        listener = Controller(node)                 # records every state, never answers
        plant = start(PLANT, *plant_args(controller_wait=0.5, command_timeout=PATIENT,
                                         controller_name='/plant_test_join',
                                         controller_loss='passive'))
        wait_until(lambda: listener.count() > 100, 15, 'lone states')
        ctrl = Controller(node, lambda k, s: hold_command(k, s.q, s.qd), plan_start=None)
        plant.wait_for_log('controller matched: lockstep', 15)
        joined = ctrl.count()
        wait_until(lambda: ctrl.count() > joined + 500, 10, 'lockstep states')
        ctrl.leave()
        wait_until(lambda: plant.log().count('no controller matched') == 2, 10,
                   'the plant to go lone again')
        lone_again = listener.count()
        wait_until(lambda: listener.count() > lone_again + 100, 10, 'lone states again')
        answered, sent = ctrl.snapshot(), list(ctrl.sent)
        states = listener.snapshot()
    assert_consecutive(states, states[0].stamp // DT_NS)
    # Lockstep from the first state after the drain on: each answer is the next effort.
    first = next(i for i in range(len(answered) - 1)
                 if np.array_equal(answered[i + 1].effort, sent[i]))
    assert len(answered) - first > 500, 'too few lockstep states'
    for i in range(first, len(answered) - 1):
        np.testing.assert_array_equal(answered[i + 1].effort, sent[i], err_msg=f'state {i}')
    for i in range(1, first + 1):                   # before: lone steps, answers dropped
        np.testing.assert_array_equal(answered[i].effort, -DAMPING * answered[i - 1].qd)
    for prev, cur in zip(states[-100:], states[-99:]):  # lone again: safe behaviour
        np.testing.assert_array_equal(cur.effort, -DAMPING * prev.qd)


def _bad_command(values: list[float]) -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.data = values
    return msg


def test_refused_commands_keep_the_last_valid_one(tmp_path):
    """Wrong length, NaN and Inf: refused with an error naming it, last valid one applied."""
    valid = {k: np.full(10, 0.1 * k) for k in range(5)}
    bad = {5: _bad_command([1.0, 2.0, 3.0]), 6: _bad_command([math.nan] * 10),
           7: _bad_command([0.0] * 9 + [math.inf])}

    def policy(k, state):
        if k >= 200:
            return None
        return bad.get(k, valid.get(k, np.full(10, -0.05)))

    with processes(tmp_path) as start, probe_node('plant_test_refused') as node:
        ctrl = Controller(node, policy)
        plant = start(PLANT, *plant_args(command_timeout=PATIENT,
                                         controller_name='/plant_test_refused'))
        wait_until(lambda: ctrl.count() > 200, 15, '201 states')
        log = plant.wait_for_log('contains NaN or Inf', 5)
        states = ctrl.snapshot()[:201]
        assert plant.proc.poll() is None, 'the plant died'
    assert 'refused effort command: expected 10 values, got 3' in log
    assert 'refused effort command: contains NaN or Inf' in log
    assert_consecutive(states)
    for k in (6, 7, 8):                 # answers to states 5, 6, 7: the command of state 4
        np.testing.assert_array_equal(states[k].effort, valid[4])
    np.testing.assert_array_equal(states[9].effort, np.full(10, -0.05))
    replay(states)


def test_silent_controller_holds_the_plant_then_lockstep_resumes(tmp_path):
    """
    A silent controller: the plant holds (no step, a warning) until the answer comes.

    Never stepping without the answer keeps exactly one command in flight, so a late answer
    cannot be applied to a newer state. The plant runs with plant_mass_scale 1.5 here: its
    physics equals the in-process plant of the scaled description, not the unscaled one.
    """
    silent = {'from': 20, 'until': math.inf}
    timeout, silence = 0.2, 1.0                         # s (wall)

    def policy(k, state):
        if silent['from'] <= k < silent['until']:
            return None
        return hold_command(k, state.q, state.qd)

    with processes(tmp_path) as start, probe_node('plant_test_timeout') as node:
        ctrl = Controller(node, policy)
        plant = start(PLANT, *plant_args(plant_mass_scale=1.5, command_timeout=timeout,
                                         controller_name='/plant_test_timeout'))
        wait_until(lambda: ctrl.count() >= 21, 15, 'the first 21 states')
        time.sleep(silence)                             # the probe stays silent
        held = ctrl.count()
        silent['until'] = 0
        late = hold_command(20, ctrl.states[20].q, ctrl.states[20].qd)
        ctrl.sent[20] = late
        ctrl.publish(late)                              # the late answer to state 20
        wait_until(lambda: ctrl.count() > 320, 10, 'lockstep after the silence')
        log = plant.log()
        states = ctrl.snapshot()[:320]
    assert held == 21, f'{held - 21} states published without an answer'
    assert 'no command for' in log and 'holding at t = 0.020 s' in log
    assert_consecutive(states)
    for k in range(len(states) - 1):                    # every answer applied, in order
        np.testing.assert_array_equal(states[k + 1].effort, ctrl.sent[k])
    replay(states, mass_scale=1.5)
    with pytest.raises(AssertionError):
        replay(states[:40], mass_scale=1.0)


def test_pause_and_reset_services(tmp_path):
    """~/pause true stops the states, false resumes; ~/reset returns to t = 0 at rest."""
    with processes(tmp_path) as start, probe_node('plant_test_services') as node:
        ctrl = Controller(node, lambda k, s: hold_command(k, s.q, s.qd))
        plant = start(PLANT, *plant_args(command_timeout=PATIENT,
                                         controller_name='/plant_test_services'))
        wait_until(lambda: ctrl.count() > 200, 15, '200 states')
        response = call(node, SetBool, '/mujoco_plant/pause', SetBool.Request(data=True))
        assert response.success, response.message
        time.sleep(0.1)
        paused = ctrl.count()
        time.sleep(0.5)
        assert ctrl.count() == paused, 'joint_states went on while paused'
        response = call(node, SetBool, '/mujoco_plant/pause', SetBool.Request(data=False))
        assert response.success and 'resumed' in response.message
        wait_until(lambda: ctrl.count() > paused + 200, 10, 'states after resuming')
        response = call(node, Trigger, '/mujoco_plant/reset', Trigger.Request())
        assert response.success and 'reset' in response.message
        wait_until(lambda: any(s.stamp == 0 for s in ctrl.snapshot()[1:]), 5, 'the reset')
        reset_at = next(i for i, s in enumerate(ctrl.snapshot()) if i and s.stamp == 0)
        wait_until(lambda: ctrl.count() > reset_at + 100, 10, 'states after the reset')
        states = ctrl.snapshot()
        log = plant.log()
    assert 'paused at t = ' in log and 'resumed at t = ' in log
    assert_consecutive(states[:reset_at])               # no gap across the pause
    assert_consecutive(states[reset_at:reset_at + 100])
    np.testing.assert_array_equal(states[reset_at].q, Q0)
    np.testing.assert_array_equal(states[reset_at].qd, np.zeros(10))
    np.testing.assert_array_equal(states[reset_at].effort, np.zeros(10))
    assert states[reset_at - 1].stamp > 0
    replay(states[:reset_at + 100])


def _realtime_run(tmp_path, rtf: float, seconds: float, command_for: float = 0.0,
                  sig: int = signal.SIGINT, **params: object):
    """
    Run the plant in realtime mode for `seconds`, stop it with `sig`.

    Return every state the probe received (also those it was late for), the plant's log,
    the command the probe sends every 10 ms until `command_for` seconds after the plant first
    applied it (on a loaded machine the plant's reader can match the probe's writer more than
    a second after the plant's first state; what the plant applies before is not what is
    tested), and the monotonic time of the last one sent.
    """
    with processes(tmp_path) as start, probe_node('plant_test_realtime') as node:
        command = np.full(10, 0.01)
        ctrl = Controller(node)
        applied: list[float] = []       # monotonic time a state first showed the command
        if command_for > 0.0:       # a controller that sends `command` every 10 ms
            publisher = node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)

            def send():
                states = ctrl.snapshot()
                if not applied and states and np.array_equal(states[-1].effort, command):
                    applied.append(time.monotonic())
                if not applied or time.monotonic() - applied[0] < command_for:
                    publisher.publish(effort_command(command))

            node.create_timer(0.01, send)
        plant = start(PLANT, *plant_args(mode='realtime', real_time_factor=rtf,
                                         controller_name='/plant_test_realtime', **params))
        wait_until(lambda: ctrl.count() > 0, 15, 'the first realtime state')
        if command_for > 0.0:
            wait_until(lambda: bool(applied), 15, 'the plant to apply the first command')
        time.sleep(seconds)
        stopping = time.monotonic()
        assert plant.stop(sig) == 0
        stopped = time.monotonic() - stopping
        log = plant.log_path.read_text()
        _, steps = run_summary(log)     # the last step may find the context gone: unsent
        wait_until(lambda: ctrl.snapshot()[-1].stamp >= (steps - 1) * DT_NS, 5,
                   'the probe to receive the last state')
        states = ctrl.snapshot()
    assert stopped < 5.0, f'the plant took {stopped:.1f} s to stop'
    last_sent = applied[0] + command_for if applied else None
    return states, log, command, last_sent


@pytest.mark.serial
@pytest.mark.parametrize('spin', [0.0005, 0.0], ids=['polling before deadlines', 'blocking'])
def test_realtime_factor_one(tmp_path, spin):
    """realtime, real_time_factor 1: ~1 kHz states, the latest command applied, RTF ~1."""
    # The probe is a controller: the plant starts as soon as it is matched (and has a plan).
    states, log, command, last_sent = _realtime_run(
        tmp_path, 1.0, 2.5, command_for=1.0, controller_wait=2 * DISCOVERY, command_timeout=0.5,
        command_age=0.5, deadline_spin=spin)
    assert_consecutive(states, states[0].stamp // DT_NS)    # every state, up to the last
    rate = observed_rate(states)
    # From the first state that applied the probe's command until the probe stopped sending
    # (1 s later), every state applies it: at least 0.5 s of states on a loaded machine.
    first = next((i for i, s in enumerate(states) if np.array_equal(s.effort, command)), None)
    assert first is not None, 'the command was never applied'
    window = [((s.stamp - states[first].stamp) * 1e-9, s) for s in states[first:]
              if s.wall <= last_sent]
    assert len(window) >= 500, f'{len(window)} states between the first and last command'
    missed = [f'{t:.3f} s: {s.effort[0]:.4g}' for t, s in window
              if not np.array_equal(s.effort, command)]
    assert not missed, f'{len(missed)} states without the latest command: {missed[:8]}'
    assert 'no command for' in log          # the matched probe went silent after 1 s
    # Then the plant holds the posture of the last state with the command, by
    # MujocoPlant.hold_torque, clamped (the same torque from an in-process plant).
    stale = next(i for i in range(first, len(states))
                 if not np.array_equal(states[i].effort, command))
    twin, q_hold = MujocoPlant(CONFIG.robot, CONFIG.plant), states[stale - 1].q
    limit = CONFIG.robot.joint_effort_limit
    for prev, cur in zip(states[stale - 1:], states[stale:]):
        twin.reset(prev.q, prev.qd)
        hold = np.clip(twin.hold_torque(q_hold, CONFIG.plant.hold_frequency_hz), -limit, limit)
        np.testing.assert_allclose(cur.effort, hold, rtol=0.0, atol=1e-9)
    rtf, _ = run_summary(log)
    print(f'realtime x1: achieved real-time factor {rtf:.3f}, observed {rate:.3f}')
    # A stall of the shared machine longer than 0.5 s is slipped (logged), not caught up.
    # Never faster than the wall clock; slower only as far as a CPU-starved process on a
    # shared machine falls behind (the exact factor is bench_realtime.py's: 1.00).
    assert rtf <= 1.1 and (rtf >= 0.75 or 'slipping' in log), log
    assert rate <= 1.2 and (rate >= 0.7 or 'slipping' in log), f'{1000 * rate:.0f} Hz'


@pytest.mark.serial
def test_realtime_factor_two(tmp_path):
    """realtime, real_time_factor 2: ~2 kHz states, RTF ~2; SIGTERM stops it cleanly."""
    states, log, _, _ = _realtime_run(tmp_path, 2.0, 1.0, sig=signal.SIGTERM,
                                      controller_wait=0.5)
    assert_consecutive(states, states[0].stamp // DT_NS)
    rate = observed_rate(states)
    rtf, _ = run_summary(log)
    print(f'realtime x2: achieved real-time factor {rtf:.3f}, observed {rate:.3f}')
    assert rtf <= 2.2 and (rtf >= 1.5 or 'slipping' in log), log
    assert rate <= 2.4 and (rate >= 1.4 or 'slipping' in log), f'{1000 * rate:.0f} Hz'


@pytest.mark.parametrize('rule, name', [('mode:=fast', 'mode'), ('timestep:=0.0', 'timestep')])
def test_bad_parameter_ends_the_node(rule, name):
    """A bad parameter ends the plant at start-up: exit code 2, one stderr line naming it."""
    proc = subprocess.run(
        [sys.executable, '-m', PLANT, '--ros-args', '--params-file', 'config/biped.yaml',
         '-p', rule], cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
        stderr=subprocess.PIPE, text=True, timeout=20)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f'[FATAL] parameter error: {name}:'), lines


def test_viewer_without_display_runs_headless(tmp_path):
    """viewer: true without a display: a warning, then the plant runs headless."""
    env = {'DISPLAY': '', 'WAYLAND_DISPLAY': ''}
    with processes(tmp_path) as start, probe_node('plant_test_viewer') as node:
        listener = Controller(node)
        plant = start(PLANT, *plant_args(viewer='true', controller_wait=0.0), env=env)
        wait_until(lambda: listener.count() > 50, 15, 'states from the headless plant')
        log = plant.log()
    assert '[WARN]' in log and 'running headless' in log


def test_robot_description_is_latched_for_late_readers(tmp_path):
    """
    The plant publishes the URDF on robot_description, reliable + transient-local.

    A reader that subscribes after the plant published it (as RViz or Foxglove started
    later do) still gets it, once: the URDF of the simulated robot, whose joints are the
    pipeline's, in its order, with the configured limits.
    """
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    received: list[str] = []
    with processes(tmp_path) as start, probe_node('plant_test_description') as node:
        plant = start(PLANT, *plant_args(plant_mass_scale=1.5, controller_wait=DISCOVERY))
        plant.wait_for_log('waiting up to', DISCOVERY)
        time.sleep(1.0)                     # published long before the reader exists
        node.create_subscription(String, 'robot_description',
                                 lambda msg: received.append(msg.data), latched)
        wait_until(lambda: bool(received), 10, 'robot_description')
        time.sleep(0.5)
    assert len(received) == 1
    assert received[0] == build_urdf(CONFIG.robot.with_mass_scale(1.5))
    joints = [joint for joint in ET.fromstring(received[0]).iter('joint')
              if joint.get('type') == 'revolute']
    assert [joint.get('name') for joint in joints] == NAMES
    limits = [(float(j.find('limit').get('lower')), float(j.find('limit').get('upper')))
              for j in joints]
    np.testing.assert_allclose(limits, np.column_stack([np.tile(CONFIG.robot.lower_limits, 2),
                                                        np.tile(CONFIG.robot.upper_limits, 2)]),
                               atol=1e-9)
