"""
ControllerStep, the controller node's per-state work, against the law computed directly.

Truth: :meth:`ComputedTorqueController.compute` on the same state and the plan sampled at the
same stamp, from a second controller with the same gains; the three messages must carry
exactly its numbers, step after step (the integrator included), read back from the bytes
that are published with ROS's own deserializer. States come in as the plant sends them (its
serialized layout, read in place) and as any other writer's bytes (rclpy's serializer, read
the general way).
"""

import functools
import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.config import with_changes
from biped_control.control import ComputedTorqueController
from biped_control.ros.controller_step import ControllerStep
from biped_control.ros.messages import JOINT_STATE_ARRAYS, joint_state_template
from biped_control.robot import Robot
from biped_control.ros.interface import MessageError, joint_state, torque_terms_array
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable
from biped_control.ros.serialized import SerializedMessage

CONFIG = load_config()
NAMES = list(CONFIG.robot.joint_names)
DT_NS = 1_000_000


@pytest.fixture(scope='module')
def robot():
    return Robot(CONFIG.robot)


def _pair(robot, **changes):
    """Return a ControllerStep on the sweep and an independent law with the same settings."""
    config = with_changes(CONFIG.controller, **changes)
    step = ControllerStep(ComputedTorqueController.from_config(robot, config), tuple(NAMES),
                          functools.partial(deserialize_message, message_type=JointState))
    step.plan = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
    return step, ComputedTorqueController.from_config(robot, config)


def _plant_bytes(stamp: int, q: np.ndarray, qd: np.ndarray, effort: float | np.ndarray = 0.3
                 ) -> bytes:
    """Return the bytes the plant publishes for this state (its SerializedMessage layout)."""
    state = SerializedMessage(joint_state_template(NAMES), JOINT_STATE_ARRAYS,
                              stamp='header.stamp')
    state.set_stamp_ns(stamp)
    state.arrays['position'][:] = q
    state.arrays['velocity'][:] = qd
    state.arrays['effort'][:] = effort
    return state.data


def _states(count: int, start_ns: int = 2_000_000_000):
    rng = np.random.default_rng(3)
    plan = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
    for k in range(count):
        stamp = start_ns + k * DT_NS
        q, qd, _ = plan.sample(stamp / 1e9)
        yield stamp, q + 1e-3 * rng.standard_normal(10), qd + 1e-3 * rng.standard_normal(10)


@pytest.mark.parametrize('writer', ['plant', 'rclpy'])
def test_messages_carry_the_laws_numbers_step_after_step(robot, writer):
    step, law = _pair(robot, integral_gain=50.0, torque_limit=0.5)
    saturated_steps = 0
    for stamp, q, qd in _states(200):
        msg = joint_state(NAMES, stamp, q, qd)
        data = _plant_bytes(stamp, q, qd) if writer == 'plant' else serialize_message(msg)
        stamp_ns, q_in, qd_in = step.decode(data)
        assert stamp_ns == stamp
        # The plant's layout is read in place: views of the bytes that came in.
        assert (q_in.base is data) == (writer == 'plant')
        dt, went_back = step.elapsed(stamp_ns)
        assert went_back is None
        step.command(stamp_ns, q_in, qd_in, dt)
        q_ref, qd_ref, qdd_ref = step.plan.sample(stamp / 1e9)
        terms = law.compute(q, qd, q_ref, qd_ref, qdd_ref, dt)
        # The command is complete before the other two messages are filled.
        effort = deserialize_message(step.effort.data, Float64MultiArray)
        np.testing.assert_array_equal(effort.data, terms.total)
        assert effort.layout.dim[0].label == 'joint'
        saturated = step.complete()
        desired = deserialize_message(step.desired.data, JointState)
        np.testing.assert_array_equal(desired.position, q_ref)
        np.testing.assert_array_equal(desired.velocity, qd_ref)
        assert desired.header.stamp == msg.header.stamp and desired.name == NAMES
        np.testing.assert_array_equal(saturated, terms.saturated)
        wire = deserialize_message(step.terms.data, Float64MultiArray)
        np.testing.assert_array_equal(torque_terms_array(wire), np.stack(
            [terms.inertial, terms.coriolis_centrifugal, terms.gravity, terms.total]))
        saturated_steps += bool(saturated.any())
    assert 0 < saturated_steps < 200        # the 0.5 N*m limit is met on part of the sweep
    np.testing.assert_array_equal(step.law.integral, law.integral)


def test_first_dt_is_zero_and_a_stamp_going_back_resets_the_integrator(robot):
    step, _ = _pair(robot, integral_gain=50.0)
    assert step.elapsed(5 * DT_NS) == (0.0, None)
    assert step.elapsed(6 * DT_NS) == (pytest.approx(1e-3, abs=0), None)
    step.law.integral[:] = 0.01
    assert step.elapsed(0) == (0.0, 6 * DT_NS)
    assert not step.law.integral.any()


def test_decode_reorders_and_refuses_like_the_general_reader(robot):
    step, _ = _pair(robot)
    stamp, q, qd = next(_states(1))
    order = list(reversed(range(10)))
    msg = joint_state([NAMES[i] for i in order], stamp, q[order], qd[order])
    stamp_ns, q_in, qd_in = step.decode(serialize_message(msg))
    assert stamp_ns == stamp
    np.testing.assert_array_equal(q_in, q)
    np.testing.assert_array_equal(qd_in, qd)
    bad = q.copy()
    bad[4] = math.nan
    for data in (_plant_bytes(stamp, bad, qd), serialize_message(joint_state(NAMES, stamp, bad,
                                                                             qd))):
        with pytest.raises(MessageError, match='finite|NaN|nan'):
            step.decode(data)
    with pytest.raises(MessageError):
        step.decode(serialize_message(joint_state(NAMES[:9], stamp, q[:9], qd[:9])))
    with pytest.raises(MessageError, match='not a JointState'):
        step.decode(b'\x00\x01\x00\x00' + bytes(7))


def test_terms_need_a_command_first(robot):
    step, _ = _pair(robot)
    with pytest.raises(RuntimeError, match='torque_into'):
        step.complete()


def _blending_step(robot):
    """Return a ControllerStep on the sweep that re-engages after 20 ms gaps, over 0.5 s."""
    step = ControllerStep(ComputedTorqueController.from_config(robot, CONFIG.controller),
                          tuple(NAMES),
                          functools.partial(deserialize_message, message_type=JointState),
                          reengage=(0.02, 0.5))
    step.plan = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
    return step


def _answer(step, stamp, q, qd, effort, wall=None):
    """Feed one plant state; return (command, desired position, desired velocity, log line)."""
    stamp_ns, q_in, qd_in = step.decode(_plant_bytes(stamp, q, qd, effort))
    dt, _ = step.elapsed(stamp_ns, stamp / 1e9 if wall is None else wall)
    line = step.command(stamp_ns, q_in, qd_in, dt)
    command = np.array(deserialize_message(step.effort.data, Float64MultiArray).data)
    step.complete()
    desired = deserialize_message(step.desired.data, JointState)
    return command, np.array(desired.position), np.array(desired.velocity), line


def test_a_run_that_starts_on_the_plan_is_not_blended(robot):
    """The start of a run (at rest on the first knot): the plain law, bit for bit."""
    step, law = _blending_step(robot), ComputedTorqueController.from_config(robot,
                                                                            CONFIG.controller)
    plan = step.plan
    q0 = plan.sample(0.0)[0]
    command, position, _, line = _answer(step, 0, q0, np.zeros(10), np.zeros(10))
    assert line is None
    q_ref, qd_ref, qdd_ref = plan.sample(0.0)
    np.testing.assert_array_equal(position, q_ref)
    np.testing.assert_array_equal(
        command, law.compute(q0, np.zeros(10), q_ref, qd_ref, qdd_ref, 0.0).total)


@pytest.mark.parametrize('event', ['gap', 'reset', 'restart'])
def test_reengagement_starts_at_the_reported_torque_and_blends_onto_the_plan(robot, event):
    """
    Off the plan after a gap, a reset or a restart: no PD slam, back on the plan in 0.5 s.

    Truths: the measured state (the first reference), Pinocchio's h(q, qd) + G(q) (the first
    command: the torque of the plant's hold at rest), and the plan from the blend's end on.
    """
    step = _blending_step(robot)
    plan = step.plan
    start = 2_000_000_000
    if event != 'restart':
        for k in range(5):                  # tracking, on the plan
            stamp = start + k * DT_NS
            q, qd, _ = plan.sample(stamp / 1e9)
            assert _answer(step, stamp, q, qd, np.zeros(10))[3] is None
    t0_ns = {'gap': start + 1_500_000_000, 'reset': start - 1_000_000_000,
             'restart': start}[event]
    t0 = t0_ns / 1e9
    q_plan, qd_plan, _ = plan.sample(t0)
    q = q_plan + np.linspace(-0.3, 0.3, 10)
    qd = qd_plan + np.linspace(2.0, -1.0, 10)
    reported = robot.gravity(q)             # the plant held the robot at rest
    command, position, velocity, line = _answer(step, t0_ns, q, qd, reported)
    assert line.startswith(f're-engaging at t = {t0:.3f} s, 0.3000 rad and 2.0000 rad/s off')
    np.testing.assert_allclose(command, robot.gravity(q) + robot.coriolis_centrifugal(q, qd),
                               rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(position, q, rtol=0, atol=1e-15)
    np.testing.assert_allclose(velocity, qd, rtol=0, atol=1e-15)
    previous = position
    for k in range(1, 700):                 # the reference moves on smoothly, onto the plan
        stamp = t0_ns + k * DT_NS
        q_ref, qd_ref, _ = plan.sample(stamp / 1e9)
        _, position, velocity, line = _answer(step, stamp, q, qd, reported)
        assert line is None
        assert np.abs(position - previous).max() < 5e-3
        previous = position
        if k >= 500:
            np.testing.assert_array_equal(position, q_ref)
            np.testing.assert_array_equal(velocity, qd_ref)


def test_a_new_plan_during_a_blend_becomes_its_end(robot):
    step = _blending_step(robot)
    t0_ns = 2_000_000_000
    q, qd, _ = step.plan.sample(2.0)
    _answer(step, t0_ns, q + 0.1, qd, np.zeros(10))
    hold = np.full((1, 10), 0.2)
    step.plan = KnotTable([0.0], hold, np.zeros((1, 10)), np.zeros((1, 10)))
    for k in range(1, 501):
        _, position, _, line = _answer(step, t0_ns + k * DT_NS, q, qd, np.zeros(10))
        assert line is None
    np.testing.assert_array_equal(position, hold[0])


def test_a_short_gap_does_not_reengage(robot):
    step = _blending_step(robot)
    for k, stamp in enumerate((2_000_000_000, 2_010_000_000)):
        q, qd, _ = step.plan.sample(stamp / 1e9)
        assert _answer(step, stamp, q + 0.01 * k, qd, np.zeros(10))[3] is None


def test_a_starved_controller_reengages_while_it_works_through_stale_states(robot):
    """
    Handled 0.5 s late, stamps 1 ms apart: stale states, each off the plan, each re-engages.

    The plant held the posture of t = 2 s meanwhile (our commands had stopped), the plan
    moved on: every stale state that reports the plant's torque, not ours, starts the blend
    afresh from the posture measured, so the commands stay h + G of that posture instead of
    growing with the plan's lead. Caught up (lag back to what it was), the blend runs on.
    """
    step = _blending_step(robot)
    plan = step.plan
    held, _, _ = plan.sample(2.0)
    _answer(step, 2_000_000_000, held, plan.sample(2.0)[1], np.zeros(10), wall=10.0)
    lines = []
    for k in range(1, 151):                 # stale states, caught up at 4 ms a state
        stamp = 2_000_000_000 + k * 5_000_000
        hold = robot.gravity(held) + 1e-6  # the plant's hold torque, not a command of ours
        command, position, _, line = _answer(step, stamp, held, np.zeros(10), hold,
                                             wall=10.5 + k * 0.001)
        lines.append(line)
        if line is not None:
            np.testing.assert_array_equal(position, held)
            np.testing.assert_allclose(command, robot.gravity(held), rtol=1e-9, atol=1e-12)
    # Behind by 0.5 - 0.004 k s: re-engaging up to k = 120, then caught up.
    assert all(line is not None for line in lines[:119]), lines
    assert all(line is None for line in lines[121:]), lines


def test_behind_but_applying_our_commands_does_not_reengage(robot):
    """Late states whose effort is our last command: the plant follows us, nothing to blend."""
    step = _blending_step(robot)
    plan = step.plan
    q, qd, _ = plan.sample(2.0)
    command = _answer(step, 2_000_000_000, q, qd, np.zeros(10), wall=10.0)[0]
    for k in range(1, 20):
        stamp = 2_000_000_000 + k * 1_000_000
        q, qd, _ = plan.sample(stamp / 1e9)
        command, _, _, line = _answer(step, stamp, q + 0.1, qd, command, wall=10.5 + k * 0.001)
        assert line is None
