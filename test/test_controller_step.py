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


def _plant_bytes(stamp: int, q: np.ndarray, qd: np.ndarray) -> bytes:
    """Return the bytes the plant publishes for this state (its SerializedMessage layout)."""
    state = SerializedMessage(joint_state_template(NAMES), JOINT_STATE_ARRAYS,
                              stamp='header.stamp')
    state.set_stamp_ns(stamp)
    state.arrays['position'][:] = q
    state.arrays['velocity'][:] = qd
    state.arrays['effort'][:] = 0.3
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
