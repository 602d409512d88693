"""
The per-state work of `computed_torque_controller`: one state in, three messages filled.

Free of rclpy (message types only), so that the node and the benchmark run the same code.

A joint state arrives as its serialized bytes. The plant's own layout (our names in our
order, the bytes :class:`~biped_control.ros.serialized.SerializedMessage` writes) is recognised
and read in place (:class:`~biped_control.ros.serialized.SerializedLayout`); anything else is
deserialized and reordered or refused with a reason by
:func:`~biped_control.ros.messages.joint_state_arrays`. Then, in the order the node publishes:
:meth:`ControllerStep.command` samples the plan at the state's stamp and writes the applied
torque (one RNEA) into the `effort_commands` bytes, and :meth:`ControllerStep.complete`
splits it into the four torque terms of `torque_terms` and fills `desired_joint_states`, so
that the command leaves before the work that only the other two topics need. The controller
benchmark (bench/bench_controller.py) times exactly this.

At 1 kHz the Python around one `rnea` is what costs, so nothing here is built per step: the
three messages are kept serialized (the bytes Fast DDS sends, padding zeroed), numpy views
on their float64 arrays receive the numbers, and the law writes straight into them.
Publishing bytes skips rclpy's field-by-field conversion of a message object, and reading
bytes in place skips its deserialization of a JointState (figures: bench/RESULTS.md,
benchmark 4).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from sensor_msgs.msg import JointState

from biped_control.control import ComputedTorqueController, stack_state
from biped_control.ros.topics import TERM_NAMES
from biped_control.ros.messages import (
    JOINT_STATE_ARRAYS, MessageError, effort_command, joint_state_arrays, joint_state_template,
    torque_terms_message)
from biped_control.ros.serialized import SerializedLayout, SerializedMessage
from biped_control.trajectory import KnotTable


class ControllerStep:
    """The plan, the law, and the three per-step messages, serialized, with numpy views."""

    def __init__(self, law: ComputedTorqueController, names: tuple[str, ...],
                 deserialize: Callable[[bytes], JointState]) -> None:
        """
        Prepare the messages for joints `names` (their order is the command's order).

        `deserialize` turns the bytes of a state in another writer's layout into a
        JointState (the node passes rclpy's ``deserialize_message``).
        """
        n = len(names)
        self.law = law
        self._deserialize = deserialize
        self.plan: KnotTable | None = None
        self._names = tuple(names)
        self._n = n
        self._previous_stamp: int | None = None

        desired = JointState()
        desired.name = list(names)
        desired.position = desired.velocity = [0.0] * n
        # The plant's joint states, recognised and read in place.
        self._layout = SerializedLayout(joint_state_template(names), JOINT_STATE_ARRAYS,
                                        stamp='header.stamp')
        self._stamp_ns = 0                  # of the state of the last command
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
        # The law's stacked inputs [q; qd] and [q_ref; qd_ref].
        self._state, self._reference = np.empty(2 * n), np.empty(2 * n)

    def decode(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
        """
        Return (stamp [ns], q, qd) of a serialized JointState; raise MessageError if bad.

        The plant's layout is read in place (q and qd are read-only views of `data`), its
        values tested for finiteness; anything else is deserialized and reordered or refused
        with a reason by :func:`joint_state_arrays`.
        """
        plant_layout = self._layout.read(data)
        if plant_layout is not None:
            stamp_ns, arrays = plant_layout
            q, qd = arrays['position'], arrays['velocity']
            if np.isfinite(q).all() and np.isfinite(qd).all():
                return stamp_ns, q, qd
        try:
            msg = self._deserialize(data)
        except Exception as err:    # rclpy raises a bare RuntimeError on malformed bytes
            raise MessageError(f'not a JointState: {err}') from None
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

    def command(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, dt: float) -> None:
        """
        Write the command for the state (q, qd) at `stamp_ns` into :attr:`effort`.

        Samples the plan at the stamp; `dt` [s] integrates the error (see :meth:`elapsed`).
        Publish :attr:`effort` now, then call :meth:`complete` for the other two messages.
        """
        q_ref, qd_ref, qdd_ref = self.plan.sample(stamp_ns / 1e9)
        stack_state(q, qd, self._state)
        stack_state(q_ref, qd_ref, self._reference)
        self._stamp_ns = stamp_ns
        self.law.torque_into(self._state, self._reference, qdd_ref, dt, self._effort)

    def complete(self) -> np.ndarray:
        """
        Fill :attr:`terms` and :attr:`desired` for the state of the last :meth:`command`.

        Returns the (n,) bool mask of saturated joints (scratch, overwritten by the next
        call).
        """
        saturated = self.law.terms_into(self._state, self._terms)
        self.desired.set_stamp_ns(self._stamp_ns)
        n = self._n
        self._position[:] = self._reference[:n]
        self._velocity[:] = self._reference[n:]
        return saturated
