"""
Benchmark 4: the controller's cost per step (plan sampling + law + messages), in microseconds.

    python bench/bench_controller.py [--quick] [--repeats N]

Measured in process, without DDS: the per-state work of the `computed_torque_controller`
node's callback (``ComputedTorqueControllerNode._on_state``) on JointState messages built by
:func:`biped_control.ros_interface.joint_state` — decode the state, the step's dt, sample the
plan (:meth:`KnotTable.sample`) at the stamp, compute the law with its four torque terms
(:meth:`ComputedTorqueController.compute`) and fill the `effort_commands`,
`desired_joint_states` and `torque_terms` messages exactly as the callback does (publishing
itself, the take-message loop and the logging are left out). :class:`NodeStep` is a copy of
that callback's work; keep it in step with the node.

Two variants are timed: the callback as it is, and :class:`ProposedStep`, the same messages
with the law written straight into the `torque_terms` message's buffer
(:meth:`ComputedTorqueController.compute_into`) and every array field updated in place (no
TorqueTerms, no array.array built per step). Both are checked to produce the same numbers.
The limit is one Pinocchio ``rnea`` on the same states, interleaved with them; the ratio is
the median of the per-repeat ratios. Goal: the callback's work <= 25 us with the four torque
terms published.
"""

from __future__ import annotations

import array
import math

import common
import numpy as np
import pinocchio as pin
from sensor_msgs.msg import JointState

from biped_control import load_config
from biped_control.control import TERM_NAMES, ComputedTorqueController
from biped_control.robot import Robot
from biped_control.ros_interface import (
    MessageError, effort_command, joint_state, joint_state_arrays, plan_message, plan_table,
    torque_terms_message)
from biped_control.scenarios import paper_sweep

GOAL_US = 25.0           # us per step, the callback's work with the four torque terms
STATES = 1000            # distinct states cycled through (1 s of the sweep at 1 kHz)


class NodeStep:
    """The per-state work of ``ComputedTorqueControllerNode._on_state``, without DDS."""

    def __init__(self, law: ComputedTorqueController, names: tuple[str, ...],
                 plan_msg) -> None:
        self._law = law
        self._names = names
        self._name_list = list(names)
        self._n = len(names)
        self._plan = plan_table(plan_msg, self._n)
        self._previous_stamp: int | None = None
        self._effort_msg = effort_command(np.zeros(self._n))
        self._terms_msg = torque_terms_message(np.zeros((len(TERM_NAMES), self._n)))
        self._terms_buffer = np.zeros((len(TERM_NAMES), self._n))
        self._desired_msg = JointState()
        self._desired_msg.name = list(names)
        self.saturations = 0

    def _decode(self, msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
        if msg.name == self._name_list:
            position, velocity = msg.position, msg.velocity
            if len(position) == self._n and len(velocity) == self._n:
                q = np.frombuffer(position, dtype=float)
                qd = np.frombuffer(velocity, dtype=float)
                if np.isfinite(q).all() and np.isfinite(qd).all():
                    stamp = msg.header.stamp
                    return stamp.sec * 1_000_000_000 + stamp.nanosec, q, qd
        return joint_state_arrays(msg, self._names)

    def _dt(self, stamp_ns: int) -> float:
        previous = self._previous_stamp
        if previous is None:
            dt = 0.0
        elif stamp_ns < previous:
            self._law.reset()
            dt = 0.0
        else:
            dt = (stamp_ns - previous) / 1e9
        self._previous_stamp = stamp_ns
        return dt

    def __call__(self, msg: JointState) -> None:
        """Answer one state: the three messages are filled (not published)."""
        try:
            stamp_ns, q, qd = self._decode(msg)
        except MessageError:
            return
        dt = self._dt(stamp_ns)
        q_ref, qd_ref, qdd_ref = self._plan.sample(stamp_ns / 1e9)
        terms = self._law.compute(q, qd, q_ref, qd_ref, qdd_ref, dt)
        self.fill(msg, q_ref, qd_ref, terms)

    def fill(self, msg: JointState, q_ref: np.ndarray, qd_ref: np.ndarray, terms) -> None:
        """Fill the three messages from the law's terms, as the callback does."""
        effort = self._effort_msg
        effort.data = array.array('d', terms.total.tobytes())
        desired = self._desired_msg
        desired.header.stamp = msg.header.stamp
        desired.position = array.array('d', q_ref.tobytes())
        desired.velocity = array.array('d', qd_ref.tobytes())
        buffer = self._terms_buffer
        buffer[0] = terms.inertial
        buffer[1] = terms.coriolis_centrifugal
        buffer[2] = terms.gravity
        buffer[3] = terms.total
        self._terms_msg.data = array.array('d', buffer.tobytes())
        if terms.saturated.any():
            self.saturations += 1

    def outputs(self) -> tuple[np.ndarray, ...]:
        """Effort, desired position and velocity, and the (4, n) terms last filled in."""
        return (np.array(self._effort_msg.data), np.array(self._desired_msg.position),
                np.array(self._desired_msg.velocity),
                np.array(self._terms_msg.data).reshape(len(TERM_NAMES), self._n))


class ProposedStep(NodeStep):
    """
    The same messages, written in place: the node-level fix recommended in RESULTS.md.

    Each message keeps one array.array per field for its whole life; numpy views of those
    buffers receive the numbers (rclpy's publish copies a message synchronously, so the
    buffers may be rewritten after it returns). The law writes its four rows straight into
    the `torque_terms` buffer. The state's finiteness is checked on its array.array fields
    with :func:`math.isfinite` (the same test, fewer numpy calls).
    """

    def __init__(self, law: ComputedTorqueController, names: tuple[str, ...],
                 plan_msg) -> None:
        super().__init__(law, names, plan_msg)
        n = self._n
        self._effort_msg.data = array.array('d', bytes(8 * n))
        self._terms_msg.data = array.array('d', bytes(8 * len(TERM_NAMES) * n))
        self._desired_msg.position = array.array('d', bytes(8 * n))
        self._desired_msg.velocity = array.array('d', bytes(8 * n))
        self._effort = np.frombuffer(self._effort_msg.data, dtype=float)
        self._terms = np.frombuffer(self._terms_msg.data, dtype=float).reshape(
            len(TERM_NAMES), n)
        self._position = np.frombuffer(self._desired_msg.position, dtype=float)
        self._velocity = np.frombuffer(self._desired_msg.velocity, dtype=float)

    def _decode(self, msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
        # The finiteness check on the array.array fields: exact, and half the numpy calls.
        if msg.name == self._name_list:
            position, velocity = msg.position, msg.velocity
            if (len(position) == self._n and len(velocity) == self._n
                    and all(map(math.isfinite, position))
                    and all(map(math.isfinite, velocity))):
                stamp = msg.header.stamp
                return (stamp.sec * 1_000_000_000 + stamp.nanosec,
                        np.frombuffer(position, dtype=float),
                        np.frombuffer(velocity, dtype=float))
        return joint_state_arrays(msg, self._names)

    def __call__(self, msg: JointState) -> None:
        """Answer one state: the three messages are filled (not published)."""
        try:
            stamp_ns, q, qd = self._decode(msg)
        except MessageError:
            return
        dt = self._dt(stamp_ns)
        q_ref, qd_ref, qdd_ref = self._plan.sample(stamp_ns / 1e9)
        terms = self._terms
        saturated = self._law.compute_into(q, qd, q_ref, qd_ref, qdd_ref, dt, terms)
        self._effort[:] = terms[3]
        self._desired_msg.header.stamp = msg.header.stamp
        self._position[:] = q_ref
        self._velocity[:] = qd_ref
        if saturated.any():
            self.saturations += 1


def _states(config, plan, count: int) -> list[JointState]:
    """Build joint states along the sweep's reference, slightly off it, at 1 kHz."""
    names = list(config.robot.joint_names)
    dt_ns = int(round(config.plant.timestep * 1e9))
    start_ns = int(round(1e9 * 0.5 * plan.end_time))     # mid-sweep: every term is nonzero
    rng = np.random.default_rng(0)
    messages = []
    for k in range(count):
        stamp = start_ns + k * dt_ns
        q, qd, _ = plan.sample(stamp / 1e9)
        offset = 1e-4 * rng.standard_normal((2, q.size))
        messages.append(joint_state(names, stamp, q + offset[0], qd + offset[1],
                                    effort=np.zeros(q.size)))
    return messages


def _each(function, arguments: list[tuple]) -> float:
    """Call `function(*args)` for every tuple of `arguments`; return the mean time [s]."""
    def run() -> None:
        for args in arguments:
            function(*args)
    return common.time_once(run) / len(arguments)


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 4 and print its figures and ratio."""
    args = common.parse_args(__doc__.strip().splitlines()[0], argv=argv)
    common.print_header('Benchmark 4: controller cost per step (node callback, no DDS)', args)
    repeats = args.repeats or (3 if args.quick else 15)
    count = 200 if args.quick else STATES
    config = load_config()
    names = config.robot.joint_names
    sweep = paper_sweep(config.planner)
    plan_msg = plan_message(sweep.to_knots())
    robot = Robot(config.robot)
    messages = _states(config, sweep, count)

    def law() -> ComputedTorqueController:
        return ComputedTorqueController.from_config(robot, config.controller)

    node, proposed = NodeStep(law(), names, plan_msg), ProposedStep(law(), names, plan_msg)
    # The two variants answer the same state with the same numbers, bit for bit.
    for msg in messages[:50]:
        node(msg)
        proposed(msg)
        for a, b in zip(node.outputs(), proposed.outputs()):
            if not np.array_equal(a, b):
                raise SystemExit('ProposedStep differs from NodeStep')

    model, data = robot.model, robot.model.createData()
    arrays = [(np.frombuffer(m.position), np.frombuffer(m.velocity)) for m in messages]
    accel = sweep.sample(0.5 * sweep.end_time)[2]
    plan = plan_table(plan_msg, len(names))
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
    part_law = law()
    refs = [plan.sample(t) for t in stamps]
    all_terms = [part_law.compute(q, qd, *ref, 1e-3) for (q, qd), ref in zip(arrays, refs)]
    each_msg = [(msg,) for msg in messages]
    cases = {
        'node callback as it is': lambda: _each(node, each_msg),
        'proposed: in place, compute_into': lambda: _each(proposed, each_msg),
        'limit: one rnea': lambda: _each(
            pin.rnea, [(model, data, q, qd, accel) for q, qd in arrays]),
        'part: decode': lambda: _each(node._decode, each_msg),
        'part: KnotTable.sample': lambda: _each(plan.sample, [(t,) for t in stamps]),
        'part: law.compute (TorqueTerms)': lambda: _each(
            part_law.compute, [(q, qd, *ref, 1e-3) for (q, qd), ref in zip(arrays, refs)]),
        'part: fill the three messages': lambda: _each(
            node.fill, [(msg, ref[0], ref[1], terms)
                        for msg, ref, terms in zip(messages, refs, all_terms)]),
    }
    print(f'{count} distinct states along the paper sweep; {repeats} interleaved repeats, '
          'medians of the mean per state')
    figures = {name: [1e6 * x for x in values]
               for name, values in common.interleave(cases, repeats).items()}
    rnea = figures['limit: one rnea']
    common.print_table(
        ['per step', 'median [us]', 'range [us]', 'x one rnea'],
        [[name, f'{common.median(values):.2f}', common.spread(values, '.2f'),
          f'{common.median(common.paired_ratios(values, rnea)):.1f}']
         for name, values in figures.items()])
    as_is = common.median(figures['node callback as it is'])
    better = common.median(figures['proposed: in place, compute_into'])
    common.ratio_line('node callback / one rnea',
                      common.median(common.paired_ratios(figures['node callback as it is'],
                                                         rnea)),
                      detail='the callback\'s work in units of the one-rnea limit')
    common.ratio_line('proposed / one rnea',
                      common.median(common.paired_ratios(
                          figures['proposed: in place, compute_into'], rnea)))
    common.goal_line('node callback, four torque terms filled', as_is, GOAL_US, 'us')
    common.goal_line('proposed callback, four torque terms filled', better, GOAL_US, 'us')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
