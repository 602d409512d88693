"""
The per-state work of `computed_torque_controller`: one state in, three messages filled.

Free of rclpy (message types only), so that the node and the benchmark run the same code.

A joint state arrives as its serialized bytes. The plant's own layout (our names in our
order, the bytes :class:`~biped_control.ros.serialized.SerializedMessage` writes) is recognised
and read in place (:class:`~biped_control.ros.serialized.SerializedLayout`); anything else is
deserialized and reordered or refused with a reason by
:func:`~biped_control.ros.messages.joint_state_arrays`. Then, in the order the node publishes:
:meth:`ControllerStep.command` samples the plan at the state's stamp and writes the applied
torque (one RNEA) into the `effort_commands` bytes, labelled with the stamp of the state it
answers (:func:`~biped_control.ros.messages.answer_label`: the plant applies it to that
state only), and :meth:`ControllerStep.complete`
splits it into the four torque terms of `torque_terms` and fills `desired_joint_states`, so
that the command leaves before the work that only the other two topics need. The controller
benchmark (bench/bench_controller.py) times exactly this.

Re-engagement. After a gap longer than ``reengage_gap`` between the stamps of the states it
answers (the plant ran on without us), on each state handled while the controller is
behind (the stamps lag its own wall clock by more than ``reengage_gap`` beyond the smallest
lag seen: it was starved and works through stale states) that reports a torque other than
one of our last commands (the plant was holding, not applying ours), after a restart (its
first state) or a plant reset (a stamp going back), the measured state may be far off the
plan, and the plant has
been applying a torque of its own (the realtime hold, the passive dynamics). Tracking the
plan at once would slam the legs with the saturated torque. Instead, as ros2_control's
JointTrajectoryController re-plans from the current state, the reference becomes a quintic
Hermite blend from the measured state (position and velocity, zero acceleration) to the plan
``reengage_duration`` later. The error starts at zero, so the first command is the model's
h(q, qd) + G(q): what the plant's realtime hold applies once it has the robot at rest, so
that re-engaging from the hold has no torque step. (Starting from the acceleration of the
torque the plant reports would make the step zero in every case, but on links this light a
stale saturated command means thousands of rad/s^2, and the quintic that starts there swings
the reference by radians.) The integrator starts afresh. A state already on the plan (the
start of a run, a reset onto the first knot) needs no blend and gets none: those runs stay
those of the in-process loop, bit for bit; nor does one close to it (within
:data:`REENGAGE_POSITION` and :data:`REENGAGE_VELOCITY`), which the servo takes back gently.

At 1 kHz the Python around one `rnea` is what costs, so nothing here is built per step: the
three messages are kept serialized (the bytes Fast DDS sends, padding zeroed), numpy views
on their float64 arrays receive the numbers, and the law writes straight into them.
Publishing bytes skips rclpy's field-by-field conversion of a message object, and reading
bytes in place skips its deserialization of a JointState (figures: bench/RESULTS.md,
benchmark 4).
"""

from __future__ import annotations

import math
from typing import Callable

import numpy as np
from sensor_msgs.msg import JointState

from biped_control.control import ComputedTorqueController, stack_state
from biped_control.contracts.topics import TERM_NAMES
from biped_control.ros.messages import (
    ANSWER_PREFIX, ANSWER_SUFFIX, JOINT_STATE_ARRAYS, MessageError, answer_label, answer_stamp,
    effort_command, joint_state_arrays, joint_state_template, torque_terms_message)
from biped_control.ros.serialized import SerializedLayout, SerializedMessage
from biped_control.trajectory import KnotTable

#: Commands remembered to recognise the plant applying ours (realtime: the latest to arrive).
_SENT_KEPT = 4
#: A re-engaging state further off the plan than this in position [rad] or velocity
#: [rad/s] blends back onto it; closer, the servo takes it back gently by itself.
REENGAGE_POSITION = 0.05
REENGAGE_VELOCITY = 0.5


def blend_onto(plan: KnotTable, t0: float, q0: np.ndarray, qd0: np.ndarray,
               qdd0: np.ndarray, duration: float) -> KnotTable:
    """
    Return the two-knot blend from (q0, qd0, qdd0) at `t0` onto `plan` at ``t0 + duration``.

    Arrays (n,) [rad, rad/s, rad/s^2], times [s]; the quintic Hermite between the knots
    matches position, velocity and acceleration at both ends.
    """
    t1 = t0 + duration
    q1, qd1, qdd1 = plan.sample(t1)
    return KnotTable([t0, t1], np.stack([q0, q1]), np.stack([qd0, qd1]),
                     np.stack([qdd0, qdd1]))


class ControllerStep:
    """The plan, the law, and the three per-step messages, serialized, with numpy views."""

    def __init__(self, law: ComputedTorqueController, names: tuple[str, ...],
                 deserialize: Callable[[bytes], JointState],
                 reengage: tuple[float, float] | None = None) -> None:
        """
        Prepare the messages for joints `names` (their order is the command's order).

        `deserialize` turns the bytes of a state in another writer's layout into a
        JointState (the node passes rclpy's ``deserialize_message``). `reengage` is
        (``reengage_gap``, ``reengage_duration``) [s] (see the module docstring); None
        never blends.
        """
        n = len(names)
        self.law = law
        self._deserialize = deserialize
        self._plan: KnotTable | None = None
        self._gap, self._blend_duration = reengage if reengage is not None else (math.inf, 0.0)
        self._blending = reengage is not None
        self._reengage = self._blending     # the next state re-engages (the first one does)
        self._blend: KnotTable | None = None    # the reference until the blend's end
        self._blend_start: tuple[float, np.ndarray, np.ndarray, np.ndarray] | None = None
        self._names = tuple(names)
        self._n = n
        self._previous_stamp: int | None = None
        self._least_lag = math.inf          # s, smallest wall time - stamp seen
        self._behind = False                # the state being handled is stale
        self._effort_in: np.ndarray | None = None      # N m, the torque the state reports
        self._sent = np.full((_SENT_KEPT, n), np.nan)  # N m, our last commands
        self._sent_next = 0

        desired = JointState()
        desired.name = list(names)
        desired.position = desired.velocity = [0.0] * n
        # The plant's joint states, recognised and read in place.
        self._layout = SerializedLayout(joint_state_template(names), JOINT_STATE_ARRAYS,
                                        stamp='header.stamp')
        self._stamp_ns = 0                  # of the state of the last command
        #: `effort_commands`, `torque_terms` and `desired_joint_states`, ready to publish.
        self.effort = SerializedMessage(effort_command(np.zeros(n), 0), ('data',))
        #: The stamp digits of the label naming the state the command answers.
        self._answer = self.effort.text_view(answer_label(0))[
            len(ANSWER_PREFIX):-len(ANSWER_SUFFIX)]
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

    @property
    def plan(self) -> KnotTable | None:
        """The plan; a new one replaces the end of a blend in progress (same start)."""
        return self._plan

    @plan.setter
    def plan(self, plan: KnotTable | None) -> None:
        self._plan = plan
        if self._blend is not None and plan is not None:
            self._blend = blend_onto(plan, *self._blend_start, self._blend_duration)

    def decode(self, data: bytes) -> tuple[int, np.ndarray, np.ndarray]:
        """
        Return (stamp [ns], q, qd) of a serialized JointState; raise MessageError if bad.

        The plant's layout is read in place (q and qd are read-only views of `data`), its
        values tested for finiteness; anything else is deserialized and reordered or refused
        with a reason by :func:`joint_state_arrays`.
        """
        plant_layout = self._layout.read(data)
        self._effort_in = None
        if plant_layout is not None:
            stamp_ns, arrays = plant_layout
            q, qd = arrays['position'], arrays['velocity']
            if np.isfinite(q).all() and np.isfinite(qd).all():
                self._effort_in = arrays['effort']
                return stamp_ns, q, qd
        try:
            msg = self._deserialize(data)
        except Exception as err:    # rclpy raises a bare RuntimeError on malformed bytes
            raise MessageError(f'not a JointState: {err}') from None
        return joint_state_arrays(msg, self._names)

    def elapsed(self, stamp_ns: int, wall: float | None = None) -> tuple[float, int | None]:
        """
        Return (dt [s] since the previous state, None), and remember this stamp.

        `wall` [s] is the (monotonic) time the state is handled (None: the controller is
        never behind, for callers without a clock such as the benchmark). The first state
        has dt 0. A stamp earlier than the previous one (the plant was reset) resets the
        law's integrator and returns (0, the previous stamp [ns]). Either, a gap longer
        than ``reengage_gap`` in the stamps, or a state handled behind (see the module
        docstring) makes the next :meth:`command` re-engage.
        """
        previous = self._previous_stamp
        self._previous_stamp = stamp_ns
        if previous is not None and stamp_ns < previous:
            self._least_lag = math.inf      # a new time line
        if wall is not None:
            lag = wall - stamp_ns / 1e9
            self._least_lag = min(lag, self._least_lag)
            self._behind = lag - self._least_lag > self._gap
        if previous is None:
            return 0.0, None
        if stamp_ns < previous:
            self.law.reset()
            self._reengage = self._blending
            return 0.0, previous
        dt = (stamp_ns - previous) / 1e9
        if dt > self._gap:
            self._reengage = True
        return dt, None

    def command(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray, dt: float) -> str | None:
        """
        Write the command for the state (q, qd) at `stamp_ns` into :attr:`effort`.

        Samples the plan (or a blend onto it) at the stamp; `dt` [s] integrates the error
        (see :meth:`elapsed`). The command names the state it answers by its stamp
        (:func:`~biped_control.ros.messages.answer_label`). Publish :attr:`effort` now, then
        call :meth:`complete` for the other two messages. Returns a line to log when this
        state starts a blend.
        """
        self._answer[:] = answer_stamp(stamp_ns)
        t = stamp_ns / 1e9
        held = self._behind and not self._applied_ours()
        line = self._start_blend(t, q, qd) if self._reengage or held else None
        if self._blend is not None and t >= self._blend.end_time:
            self._blend = self._blend_start = None
        reference = self._plan if self._blend is None else self._blend
        q_ref, qd_ref, qdd_ref = reference.sample(t)
        stack_state(q, qd, self._state)
        stack_state(q_ref, qd_ref, self._reference)
        self._stamp_ns = stamp_ns
        self.law.torque_into(self._state, self._reference, qdd_ref, dt, self._effort)
        self._sent[self._sent_next] = self._effort
        self._sent_next = (self._sent_next + 1) % _SENT_KEPT
        return line

    def _applied_ours(self) -> bool:
        """Tell whether the state reports one of our last commands as the torque applied."""
        effort = self._effort_in
        return effort is not None and bool((self._sent == effort).all(axis=1).any())

    def _start_blend(self, t: float, q: np.ndarray, qd: np.ndarray) -> str | None:
        """Re-engage at `t` [s]: blend from (q, qd) onto the plan if off it; say so."""
        self._reengage = False
        q_ref, qd_ref, _ = self._plan.sample(t)
        off_q, off_qd = np.abs(q - q_ref).max(), np.abs(qd - qd_ref).max()
        if off_q <= REENGAGE_POSITION and off_qd <= REENGAGE_VELOCITY:
            return None
        self._blend_start = (t, np.array(q), np.array(qd), np.zeros(self._n))
        self._blend = blend_onto(self._plan, *self._blend_start, self._blend_duration)
        self.law.reset()
        return (f're-engaging at t = {t:.3f} s, {off_q:.4f} rad and {off_qd:.4f} rad/s off the '
                f'plan: blending from the measured state onto the plan by t = '
                f'{t + self._blend_duration:.3f} s')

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
