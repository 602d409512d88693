"""
Benchmark 4: the controller's cost per step (plan sampling + law + messages), in microseconds.

    python bench/bench_controller.py [--quick] [--repeats N]

Measured in process, without DDS, on the node's own code: the per-state work of the
`computed_torque_controller` callback is
:class:`biped_control.ros.controller_step.ControllerStep` (read the state in place from its
bytes, the step's dt, sample the plan at the stamp, the command into the serialized
`effort_commands`, then its split into the four torque terms of the serialized
`torque_terms` and the serialized `desired_joint_states`), timed on the bytes of joint
states as the plant sends them. The second line adds taking the three messages' bytes, which
is all the node hands to ``publish``; the "compare" lines show, for comparison, what rclpy's
conversion and serialisation of the same three messages as objects would cost
(``serialize_message``) and its deserialization of one state (``deserialize_message``).
A last table times the same work on states handed over every millisecond, the process
sleeping or spinning in between: what one state costs the node in realtime mode.
The limit is one Pinocchio ``rnea`` on the same states, interleaved with them; the ratio is
the median of the per-repeat ratios. Goal: <= 25 us with the four torque terms published.
"""

from __future__ import annotations

import functools
import time

import common
import numpy as np
import pinocchio as pin
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.control import ComputedTorqueController
from biped_control.ros.controller_step import ControllerStep
from biped_control.ros.messages import JOINT_STATE_ARRAYS, joint_state_template
from biped_control.robot import Robot
from biped_control.ros.interface import joint_state, plan_message, plan_table
from biped_control.scenarios import paper_sweep
from biped_control.ros.serialized import SerializedMessage

GOAL_US = 25.0           # us per step, the callback's work with the four torque terms
STATES = 1000            # distinct states cycled through (1 s of the sweep at 1 kHz)
PACE = 0.001             # s between states in the paced measurement (realtime mode, 1 kHz)


def answer(step: ControllerStep, data: bytes, take_bytes: bool = False) -> None:
    """
    Do the callback's work for one state, as ``ComputedTorqueControllerNode._answer``.

    With `take_bytes`, also take each message's bytes where the node publishes it.
    """
    stamp_ns, q, qd = step.decode(data)
    dt, _ = step.elapsed(stamp_ns)
    step.command(stamp_ns, q, qd, dt)
    if take_bytes:
        step.effort.data
    step.complete().any()
    if take_bytes:
        step.desired.data
        step.terms.data


def _plant_bytes(names: tuple[str, ...], msg: JointState) -> bytes:
    """Return the bytes the plant publishes for `msg` (its serialized layout)."""
    state = SerializedMessage(joint_state_template(names), JOINT_STATE_ARRAYS,
                              stamp='header.stamp')
    state.set_stamp(msg.header.stamp)
    for field in JOINT_STATE_ARRAYS:
        state.arrays[field][:] = getattr(msg, field)
    return state.data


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


def paced(step: ControllerStep, states: list[bytes], waiting: str) -> np.ndarray:
    """
    Return the wall time [s] of each state's callback work when states come every PACE.

    Between two states the process either sleeps (`waiting` 'sleep', as a node blocked on
    its subscription does) or spins on the clock ('spin'). On a virtual machine a process
    that sleeps finds its caches cold at the next state.
    """
    times = []
    clock = time.perf_counter
    for data in states:
        if waiting == 'sleep':
            time.sleep(PACE)
        else:
            end = clock() + PACE
            while clock() < end:
                pass
        start = clock()
        answer(step, data, take_bytes=True)
        times.append(clock() - start)
    return np.array(times)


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
    sweep = paper_sweep(config.robot, config.planner)
    plan = plan_table(plan_message(sweep.to_knots()), len(names))
    robot = Robot(config.robot)
    messages = _states(config, sweep, count)

    def step() -> ControllerStep:
        controller_step = ControllerStep(
            ComputedTorqueController.from_config(robot, config.controller), names,
            functools.partial(deserialize_message, message_type=JointState))
        controller_step.plan = plan
        return controller_step

    model, data = robot.model, robot.model.createData()
    arrays = [(np.frombuffer(m.position), np.frombuffer(m.velocity)) for m in messages]
    accel = sweep.sample(0.5 * sweep.end_time)[2]
    stamps = [m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in messages]
    law = ComputedTorqueController.from_config(robot, config.controller)
    refs = [plan.sample(t) for t in stamps]
    terms = np.zeros((4, len(names)))
    filled = step()
    objects = [deserialize_message(m.data, kind) for m, kind in (
        (filled.effort, Float64MultiArray), (filled.desired, JointState),
        (filled.terms, Float64MultiArray))]
    node_step, published = step(), step()
    each_state = [(_plant_bytes(names, msg),) for msg in messages]
    cases = {
        'callback (ControllerStep)': lambda: _each(
            lambda data: answer(node_step, data), each_state),
        'callback + bytes of 3 messages': lambda: _each(
            lambda data: answer(published, data, True), each_state),
        'limit: one rnea': lambda: _each(
            pin.rnea, [(model, data, q, qd, accel) for q, qd in arrays]),
        'part: decode (in place)': lambda: _each(filled.decode, each_state),
        'part: KnotTable.sample': lambda: _each(plan.sample, [(t,) for t in stamps]),
        'part: law.compute_into': lambda: _each(law.compute_into, [
            (np.concatenate([q, qd]), np.concatenate(ref[:2]), ref[2], 1e-3, terms)
            for (q, qd), ref in zip(arrays, refs)]),
        'compare: rclpy serialise 3 objects': lambda: 3 * _each(
            serialize_message, [(m,) for m in objects] * (count // 3)),
        'compare: rclpy deserialise a state': lambda: _each(
            deserialize_message, [(data, JointState) for (data,) in each_state]),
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
    common.ratio_line('callback / one rnea',
                      common.median(common.paired_ratios(figures['callback (ControllerStep)'],
                                                         rnea)),
                      detail="the callback's work in units of the one-rnea limit")
    common.ratio_line('callback + bytes / one rnea',
                      common.median(common.paired_ratios(
                          figures['callback + bytes of 3 messages'], rnea)))
    common.goal_line('callback + bytes, four torque terms published',
                     common.median(figures['callback + bytes of 3 messages']), GOAL_US, 'us')
    paced_count = min(count, 300 if args.quick else STATES)
    print(f'\npaced at {1 / PACE:g} Hz (wall time per state, {paced_count} states; the node '
          'blocks between states in realtime mode):')
    rows = []
    for waiting, label in (('sleep', 'sleeping'), ('spin', 'spinning')):
        values = 1e6 * paced(step(), [data for (data,) in each_state[:paced_count]], waiting)
        rows.append([f'callback + bytes, {label} between states',
                     f'{np.median(values):.1f}', f'{np.percentile(values, 90):.1f}',
                     f'{np.percentile(values, 99):.1f}'])
    common.print_table(['per state', 'p50 [us]', 'p90 [us]', 'p99 [us]'], rows)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
