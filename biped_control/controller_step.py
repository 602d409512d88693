"""
The per-state work of `computed_torque_controller`: one state in, three messages filled.

Free of rclpy (message types only), so that the node and the benchmark run the same code.

A joint state is decoded (the plant's own layout in place, anything else through the
general :func:`~biped_control.messages.joint_state_arrays`), the plan is sampled at its
stamp, the law computes its four torque terms, and the `effort_commands`,
`desired_joint_states` and `torque_terms` messages are filled. The node publishes them; the
controller benchmark (bench/bench_controller.py) times exactly this.

At 1 kHz the Python around a 4 us `rnea` is what costs, so nothing here is built per step:
the three messages are kept serialized (:class:`~biped_control.serialized.SerializedMessage`:
the bytes Fast DDS sends, padding zeroed), numpy views on their float64 arrays receive the
numbers, and the law writes its four rows straight into the `torque_terms` bytes
(:meth:`ComputedTorqueController.compute_into`). Publishing bytes skips rclpy's conversion of
a message object, 4-5 us per message here.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState

from biped_control.control import TERM_NAMES, ComputedTorqueController
from biped_control.messages import effort_command, joint_state_arrays, torque_terms_message
from biped_control.serialized import SerializedMessage
from biped_control.trajectory import KnotTable


def _float_view(field: object) -> np.ndarray:
    """Return a numpy view (no copy) of a message's float64[] field (an array.array)."""
    return np.frombuffer(field, dtype=float)


class ControllerStep:
    """The plan, the law, and the three per-step messages, serialized, with numpy views."""

    def __init__(self, law: ComputedTorqueController, names: tuple[str, ...]) -> None:
        """Prepare the messages for joints `names` (their order is the command's order)."""
        n = len(names)
        self.law = law
        self.plan: KnotTable | None = None
        self._names = tuple(names)
        self._name_list = list(names)
        self._n = n
        self._previous_stamp: int | None = None

        desired = JointState()
        desired.name = list(names)
        desired.position = desired.velocity = [0.0] * n
        #: `effort_commands`, `torque_terms` and `desired_joint_states`, ready to publish.
        self.effort = SerializedMessage(effort_command(np.zeros(n)), ('data',))
        self.terms = SerializedMessage(torque_terms_message(np.zeros((len(TERM_NAMES), n))),
                                       ('data',))
        self.desired = SerializedMessage(desired, ('position', 'velocity'),
                                         stamp='header.stamp')
        self._effort = self.effort.arrays['data']
        self._terms = self.terms.arrays['data'].reshape(len(TERM_NAMES), n)
        self._position = self.desired.arrays['position']
        self._velocity = self.desired.arrays['velocity']
        # The law's stacked inputs [q; qd] and [q_ref; qd_ref], with views of their halves.
        self._state, self._reference = np.empty(2 * n), np.empty(2 * n)
        self._state_halves = self._state[:n], self._state[n:]
        self._reference_halves = self._reference[:n], self._reference[n:]

    def decode(self, msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
        """
        Return (stamp [ns], q, qd) of a state; raise MessageError if it is malformed.

        The plant's layout (our names in our order, finite values) is read in place, its
        finiteness tested on the array fields themselves; anything else is reordered or
        refused with a reason by :func:`joint_state_arrays`.
        """
        if msg.name == self._name_list:
            position, velocity = msg.position, msg.velocity
            if (len(position) == self._n and len(velocity) == self._n
                    and all(map(math.isfinite, position))
                    and all(map(math.isfinite, velocity))):
                stamp = msg.header.stamp
                return (stamp.sec * 1_000_000_000 + stamp.nanosec,
                        _float_view(position), _float_view(velocity))
        return joint_state_arrays(msg, self._names)

    def elapsed(self, stamp_ns: int) -> tuple[float, int | None]:
        """
        Return (dt [s] since the previous state, None), and remember this stamp.

        The first state has dt 0. A stamp earlier than the previous one (the plant was
        reset) resets the law's integrator and returns (0, the previous stamp [ns]).
        """
        previous = self._previous_stamp
        self._previous_stamp = stamp_ns
        if previous is None:
            return 0.0, None
        if stamp_ns < previous:
            self.law.reset()
            return 0.0, previous
        return (stamp_ns - previous) / 1e9, None

    def fill(self, stamp: Time, stamp_ns: int, q: np.ndarray, qd: np.ndarray,
             dt: float) -> np.ndarray:
        """
        Compute the law at the plan's reference for `stamp_ns` and fill the three messages.

        `stamp` is the state's header stamp (copied into `desired_joint_states`). Returns
        the (n,) bool mask of saturated joints (scratch, overwritten by the next call).
        """
        q_ref, qd_ref, qdd_ref = self.plan.sample(stamp_ns / 1e9)
        position, velocity = self._state_halves
        position[:] = q
        velocity[:] = qd
        position, velocity = self._reference_halves
        position[:] = q_ref
        velocity[:] = qd_ref
        terms = self._terms
        saturated = self.law.compute_into(self._state, self._reference, qdd_ref, dt, terms)
        self._effort[:] = terms[3]
        self.desired.set_stamp(stamp)
        self._position[:] = q_ref
        self._velocity[:] = qd_ref
        return saturated
