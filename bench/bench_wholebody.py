"""
Benchmark 8: the floating biped's whole-body controller: cost, push recovery, one-foot reach.

    python bench/bench_wholebody.py [--quick] [--repeats N] [--only 0|1|2|3|4]

0. Every motion in MuJoCo (1 kHz): CoM tracking error (RMS, max), the measured ZMP's minimum
   margin inside the support polygon, the measured contact forces (from t = 10 ms, once the
   contacts carry the weight), torques, tilt, outcome.
1. Controller cost per step, QP included: :meth:`WholeBodyController.step` replayed on the
   states of a closed-loop sway (in their order, so warm starts are as in the loop), against
   the fixed-base computed-torque step (``ComputedTorqueController.torque_into``) on states
   along the paper's sweep, interleaved; the ratio is the median of the per-repeat ratios.
2. Push recovery while standing: the largest force [N] at the torso for 0.1 s, forward (+x)
   and sideways (+y), that the robot survives (no fall reported within 1.5 s), by bisection;
   with the CoM velocity change it causes: impulse / mass (a free body's), the change
   measured at the push's end (the feet's friction acts during the push too), and the
   largest change after it began. Goal: a push that changes the CoM velocity by >= 0.3 m/s
   (checked on the change measured at the push's end).
3. Why the robot does not stand on one foot: the largest margin of the CoM inside one sole
   while both soles lie flat on the ground, the torso tilted < 10 deg and every joint inside
   its limits (SLSQP from random starts). Negative: the CoM cannot be brought over a foot
   before the other one lifts.
4. Which rate the floating controller holds. (a) The floating pipeline in lockstep over DDS:
   the three nodes in processes of their own (``base:=floating``, ``motion:=sway``, as
   `biped_launch` starts them, :func:`bench_pipeline.run_pipeline`: this machine only, a
   ``ROS_DOMAIN_ID`` of the run's own), alternating in every repeat with the fixed-base
   pipeline on the paper's sweep: steps/s, real-time factor, each process's CPU per step
   (the pumps' polling while they wait included) and the controller's own report of its
   answers (wall, from a state's arrival to its last message sent); the ratio is the median
   of the per-repeat ratios of the two rates. (b) The nodes' per-state work in process, on the
   messages of a closed-loop sway as the nodes exchange them (CDR bytes): the controller's
   decoding and pairing of the four messages of a stamp, its QP step
   (:meth:`WholeBodyController.step`), the rest of its answer (torque terms, ZMP, support
   polygon) and the serialization of what it publishes; the plant's floating messages and
   its step (the command decoded, clamped, stepped). Per state, p50 / p99 / mean. (c) From
   these, the rates a realtime 1 kHz plant could be served at: a controller answering every
   n-th state has n steps to answer in; it holds that rate if its answer's p99 (in process,
   plus the DDS part measured in (a): the node's mean less the in-process mean) fits in them.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import re
from typing import Any, Callable

import bench_pipeline
import common
import mujoco
import numpy as np
import pinocchio as pin
from rclpy.serialization import deserialize_message
from scipy.optimize import minimize
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.control import ComputedTorqueController, stack_state
from biped_control.floating.free_joint import mujoco_to_pinocchio, pinocchio_to_mujoco
from biped_control.model import build_model
from biped_control.floating.motions import MOTION_NAMES, make_motion
from biped_control.robot import Robot
from biped_control.ros.floating.state_layouts import FloatingStateBytes
from biped_control.ros.messages import JOINT_STATE_ARRAYS, effort_values, joint_state_template
from biped_control.ros.serialized import SerializedMessage
from biped_control.ros.floating.controller_step import SIDE_TOPICS, StampMatcher, WholeBodyStep
from biped_control.scenarios import paper_sweep
from biped_control.floating.wholebody import WholeBodyController
from biped_sim.floating.loop import run_floating
from biped_sim.floating.plant import FloatingPlant
from biped_sim.mjcf import load_model
from biped_sim.floating.push_recovery import (
    DIRECTIONS, PUSH_DURATION, PUSH_START, PUSH_WATCH, largest_survivable_push,
    velocity_change)

QUICK_PUSH_WATCH = 0.5  # s, the same in --quick mode
GOAL_DV = 0.3           # m/s, CoM velocity change of the survivable push
TILT_LIMIT_DEG = 10.0
#: s; the robot starts touching the ground unloaded: MuJoCo's soft contacts take the weight
#: within 3 ms, sliding meanwhile (tangential / normal force at the friction limit).
LOADED = 0.01
QUICK_MOTION = 1.0       # s of each motion in --quick mode
LOCKSTEP_MOTION = 'sway'  # the floating pipeline's motion in section 4
LOCKSTEP_SIM = 2.0        # s of sim time per lockstep run in section 4
QUICK_LOCKSTEP_SIM = 0.5  # s, the same in --quick mode
SERVED_DIVIDERS = (1, 2, 3, 4, 5)   # a controller answering every n-th state of the plant
_ANSWERED = re.compile(r'answered (\d+) joint_states: mean (\d+) us, max (\d+) us')


def _sway_states(description, config, steps: int) -> list:
    """(t, q, v, reference) of the first `steps` steps of a closed-loop sway in MuJoCo."""
    motion = make_motion('sway', description)
    controller = WholeBodyController(description)
    model = load_model(description, timestep=config.plant.timestep,
                       hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
    data = mujoco.MjData(model)
    data.qpos[:], data.qvel[:] = pinocchio_to_mujoco(motion.start.q, np.zeros(model.nv))
    states = []
    for k in range(steps):
        t = k * model.opt.timestep
        q, v = mujoco_to_pinocchio(data.qpos, data.qvel)
        reference = motion.reference(t)
        states.append((t, q, v, reference))
        data.ctrl[:] = controller.step(t, q, v, reference).tau
        mujoco.mj_step(model, data)
    return states


def motions(description, args) -> None:
    """Section 0: each motion's figures (quick: its first QUICK_MOTION seconds)."""
    rows = []
    for name in MOTION_NAMES:
        run = run_floating(make_motion(name, description),
                           duration=QUICK_MOTION if args.quick else None)
        error = run.com_error
        loaded = np.searchsorted(run.t, LOADED)
        normal = run.wrenches[loaded:, :, 2]
        tangential = np.linalg.norm(run.wrenches[loaded:, :, :2], axis=2)
        rows.append((name, f'{run.t[-1] + 0.001:.1f}', f'{np.sqrt(np.mean(error ** 2)) * 1e3:.3f}',
                     f'{error.max() * 1e3:.3f}', f'{np.nanmin(run.margin[1:]) * 1e3:.2f}',
                     f'{normal.min():.1f} .. {normal.max():.1f}',
                     f'{(tangential / normal).max():.3f}', f'{np.abs(run.tau).max():.2f}',
                     f'{np.degrees(run.tilt).max():.2f}', run.fall or 'upright'))
    common.print_table(['motion', 'T [s]', 'CoM rms [mm]', 'CoM max [mm]',
                        'min ZMP margin [mm]', 'foot normal force [N]', 'max f_t / f_n',
                        'max abs tau [N m]', 'max tilt [deg]', 'outcome'], rows)


def cost(description, config, args) -> None:
    """Section 1: the whole-body step against the fixed-base step, interleaved."""
    steps = 300 if args.quick else 2000
    repeats = args.repeats or (3 if args.quick else 9)
    states = _sway_states(description, config, steps)
    law = ComputedTorqueController.from_config(Robot(config.robot), config.controller)
    plan = paper_sweep(config.robot, config.planner)
    times = np.linspace(0.0, plan.end_time, steps)
    q_ref, qd_ref, qdd_ref = plan.sample(times)
    rng = np.random.default_rng(0)
    fixed_states = [stack_state(q + rng.normal(0, 1e-3, 10), qd, np.empty(20))
                    for q, qd in zip(q_ref, qd_ref)]
    references = [stack_state(q, qd, np.empty(20)) for q, qd in zip(q_ref, qd_ref)]
    out = np.empty(10)

    def whole_body() -> float:
        controller = WholeBodyController(description)
        start = common.clock()
        for t, q, v, reference in states:
            controller.step(t, q, v, reference)
        return (common.clock() - start) / len(states)

    def fixed_base() -> float:
        law.reset()
        start = common.clock()
        for state, reference, acc in zip(fixed_states, references, qdd_ref):
            law.torque_into(state, reference, acc, 0.001, out)
        return (common.clock() - start) / len(fixed_states)

    figures = common.interleave({'whole-body QP step': whole_body,
                                 'fixed-base computed torque': fixed_base}, repeats)
    common.print_table(['step', 'median [us]', 'spread [us]'], [
        (name, f'{common.median(values) * 1e6:.1f}',
         common.spread([v * 1e6 for v in values], '.1f')) for name, values in figures.items()])
    ratios = common.paired_ratios(figures['whole-body QP step'],
                                  figures['fixed-base computed torque'])
    common.ratio_line('whole-body step / fixed-base step', common.median(ratios),
                      detail=f'{steps} states, {repeats} repeats')


def push_recovery(description, args) -> None:
    """Section 2: the largest survivable push forward and sideways, by bisection."""
    mass = pin.computeTotalMass(build_model(description))
    resolution = 40.0 if args.quick else 1.0        # N
    watch = QUICK_PUSH_WATCH if args.quick else PUSH_WATCH
    rows = []
    for label, axis in (('forward (+x)', 'forward'), ('sideways (+y)', 'sideways')):
        bound = largest_survivable_push(description, DIRECTIONS[axis], resolution=resolution,
                                        watch=watch)
        run, low = bound.survived_run, bound.survived
        before, after = np.searchsorted(run.t, (PUSH_START, PUSH_START + PUSH_DURATION))
        change = velocity_change(run)
        rows.append((label, f'{low:.0f}', f'{low * PUSH_DURATION / mass:.3f}',
                     f'{change[after]:.3f}', f'{change[before:].max():.3f}',
                     f'{np.nanmin(run.margin[1:]) * 1e3:.2f}',
                     f'{bound.fatal:.0f}: {bound.fall}'))
        common.goal_line(f'{label} survivable push, CoM velocity change at its end',
                         change[after], GOAL_DV, 'm/s', higher_is_better=True)
    common.print_table(['push, 0.1 s at the torso', 'largest survived [N]',
                        'impulse / mass [m/s]', 'CoM dv at its end [m/s]',
                        'max CoM dv after it [m/s]', 'min ZMP margin [mm]',
                        'smallest fall [N]: report'], rows)


def one_foot_reach(description, args) -> None:
    """Section 3: how far the CoM gets inside one sole with both soles flat on the ground."""
    model = build_model(description)
    data = model.createData()
    soles = [model.getFrameId(f'{leg}_sole') for leg in LEGS]
    half = 0.5 * np.array(description.foot_size[:2])
    lower = np.radians(np.tile(description.joint_lower_limits_deg, 2))
    upper = np.radians(np.tile(description.joint_upper_limits_deg, 2))

    def place(x: np.ndarray) -> np.ndarray:
        q = pin.neutral(model)
        q[:3] = x[:3]
        q[3:7] = pin.Quaternion(pin.rpy.rpyToMatrix(*x[3:6])).coeffs()
        q[7:] = x[6:]
        pin.framesForwardKinematics(model, data, q)
        return q

    def flat_soles(x: np.ndarray) -> np.ndarray:
        place(x)
        return np.concatenate([(data.oMf[f].translation[2], data.oMf[f].rotation[0, 2],
                                data.oMf[f].rotation[1, 2]) for f in soles])

    def upright(x: np.ndarray) -> float:
        return float(pin.rpy.rpyToMatrix(*x[3:6])[2, 2] - np.cos(np.radians(TILT_LIMIT_DEG)))

    def margin(x: np.ndarray) -> float:
        q = place(x)
        sole = data.oMf[soles[1]]
        local = sole.rotation.T @ (pin.centerOfMass(model, data, q) - sole.translation)
        return float(min(half[0] - abs(local[0]), half[1] - abs(local[1])))

    bounds = [(-0.2, 0.2)] * 2 + [(0.0, 0.2)] + [(-0.5, 0.5)] * 3 + list(zip(lower, upper))
    rng = np.random.default_rng(0)
    starts = 10 if args.quick else 80
    best, best_x, feasible = -np.inf, None, 0
    for _ in range(starts):
        x0 = np.concatenate(([0.0, 0.0, 0.085], rng.normal(0.0, 0.05, 3),
                             rng.uniform(lower, upper)))
        result = minimize(lambda x: -margin(x), x0, method='SLSQP', bounds=bounds,
                          constraints=[{'type': 'eq', 'fun': flat_soles},
                                       {'type': 'ineq', 'fun': upright}],
                          options={'maxiter': 300})
        if result.success and np.abs(flat_soles(result.x)).max() < 1e-6 \
                and upright(result.x) >= -1e-9:
            feasible += 1
            if -result.fun > best:
                best, best_x = -result.fun, result.x
    print(f'largest margin of the CoM inside the left sole, both soles flat, tilt < '
          f'{TILT_LIMIT_DEG:g} deg, joints in limits: {best * 1e3:.2f} mm '
          f'({feasible} of {starts} SLSQP starts converged)')
    if best_x is not None:
        print(f'  at joints [deg] {np.round(np.degrees(best_x[6:]), 1).tolist()}')


class _Stopwatch:
    """A callable timing each call of `function` with the benchmark's clock (last call: `last`)."""

    def __init__(self, function: Callable[..., Any]) -> None:
        self._function = function
        self.last = 0.0     # s

    def __call__(self, *args: Any) -> Any:
        start = common.clock()
        result = self._function(*args)
        self.last = common.clock() - start
        return result


#: The per-state phases of section 4 (b), controller's then plant's.
CONTROLLER_PHASES = ('decode + pairing', 'QP step', 'answer messages', 'serialize to publish')
PLANT_PHASES = ('floating messages', 'plant step')


def node_step_costs(description, config, steps: int) -> dict[str, np.ndarray]:
    """
    Section 4 (b): the nodes' per-state work on a closed-loop sway, timed per phase [s].

    The plant's side as :class:`FloatingPlantNode` does it (its four floating messages
    written in place, :class:`FloatingStateBytes`, and the joint state's bytes; then the
    command decoded and the plant stepped), the controller's as
    :class:`WholeBodyControllerNode` (the four messages' bytes read and paired by stamp,
    :meth:`WholeBodyStep.command`, whose QP step is timed apart, and
    :meth:`WholeBodyStep.complete`, then its four messages' bytes).
    """
    motion = make_motion(LOCKSTEP_MOTION, description)
    plant = FloatingPlant(description, config.plant)
    plant.reset(motion.start.q[7:])
    step = WholeBodyStep(description, deserialize=deserialize_message)
    step.reference = motion.reference
    qp = _Stopwatch(step.controller.step)
    step.controller.step = qp
    matcher = StampMatcher(SIDE_TOPICS)
    written = FloatingStateBytes(len(LEGS))
    state = SerializedMessage(joint_state_template(description.joint_names), JOINT_STATE_ARRAYS,
                              stamp='header.stamp')
    arrays = [state.arrays[name] for name in JOINT_STATE_ARRAYS]
    dt_ns = int(round(config.plant.timestep * 1e9))
    n = len(description.joint_names)
    read = common.clock
    costs = {name: np.empty(steps) for name in CONTROLLER_PHASES + PLANT_PHASES}
    for k in range(steps):
        stamp = k * dt_ns
        began = read()
        q_base, v_base = plant.base_state()
        written.write(stamp, q_base, v_base, plant.imu(), plant.foot_wrenches)
        side = [written.base_state, *written.wrenches]
        state.set_stamp_ns(stamp)
        for out, values in zip(arrays, (plant.q, plant.qd, plant.command)):
            out[:] = values
        data = state.data
        published = read()
        at, joints = step.read_state(data)
        for topic, message in zip(SIDE_TOPICS, side):
            matcher.add(topic, *step.read_side(topic, message))
        if matcher.missing(at):
            raise RuntimeError(f'state {k}: a side message lost its stamp')
        paired = read()
        step.command(joints, matcher.take(at))
        step.complete()
        answered = read()
        command, *_ = (step.effort.data, step.terms.data, step.zmp.data, step.polygon_data)
        serialized = read()
        plant.step(effort_values(deserialize_message(command, Float64MultiArray), n))
        stepped = read()
        for name, value in zip(CONTROLLER_PHASES + PLANT_PHASES, (
                paired - published, qp.last, answered - paired - qp.last,
                serialized - answered, published - began, stepped - serialized)):
            costs[name][k] = value
    return costs


def _answer_report(run: bench_pipeline.PipelineRun) -> tuple[float, float] | None:
    """(mean, max) [s] of the whole-body controller's answers from its log, if it reported."""
    match = _ANSWERED.search(run.logs.get('computed_torque_controller', ''))
    return (float(match.group(2)) * 1e-6, float(match.group(3)) * 1e-6) if match else None


def served_rate(description, config, args) -> None:
    """Section 4: the floating pipeline in lockstep over DDS, its nodes' costs, the rate held."""
    duration = QUICK_LOCKSTEP_SIM if args.quick else LOCKSTEP_SIM
    repeats = args.repeats or (1 if args.quick else 3)
    steps = 300 if args.quick else 2000
    bench_pipeline.isolate_dds()
    runs: dict[str, list[bench_pipeline.PipelineRun]] = {'floating': [], 'fixed': []}

    def floating() -> float:
        run = bench_pipeline.run_pipeline(
            duration, params=('base:=floating', f'motion:={LOCKSTEP_MOTION}'))
        runs['floating'].append(run)
        return run.rate

    def fixed() -> float:
        run = bench_pipeline.run_pipeline(duration)
        runs['fixed'].append(run)
        return run.rate

    print(f'(a) lockstep over DDS, {duration:g} s of sim time per run, {repeats} interleaved '
          f"repeats; ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, "
          f"ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    rates = common.interleave({'floating': floating, 'fixed': fixed}, repeats, warmup=0)
    rows = []
    for name, label in (('floating', f'floating base, whole-body QP ({LOCKSTEP_MOTION})'),
                        ('fixed', 'fixed base, computed torque (paper sweep)')):
        last = runs[name][-1]
        cpu = {node: 1e6 * figures.loop_cpu / last.steps for node, figures in last.nodes.items()}
        answers = [_answer_report(run) for run in runs[name]]
        if name == 'floating' and all(answers):
            answer = (f'{1e6 * common.median(a[0] for a in answers):.0f} / '
                      f'{1e6 * max(a[1] for a in answers):.0f}')
        else:
            answer = f'{last.callback_mean:.0f} (callback mean)' if last.callback_mean else '-'
        rows.append((label, f'{common.median(rates[name]):.0f}', common.spread(rates[name], '.0f'),
                     f"{common.median(run.rtf for run in runs[name]):.2f}",
                     f"{cpu['mujoco_plant']:.0f}", f"{cpu['computed_torque_controller']:.0f}",
                     answer))
    common.print_table(['pipeline', 'median [steps/s]', 'range', 'real-time factor',
                        'plant CPU per step [us]', 'controller CPU per step [us]',
                        'controller answer mean / max [us, wall]'], rows)
    common.ratio_line('floating / fixed-base lockstep rate (steps/s)', common.median(
        common.paired_ratios(rates['floating'], rates['fixed'])),
        detail=f'{duration:g} s sim, {repeats} repeats')

    print(f'\n(b) per state in process, {steps} states of a closed-loop {LOCKSTEP_MOTION} '
          f'({common.clock_name} clock)')
    costs = node_step_costs(description, config, steps)
    controller = sum(costs[name] for name in CONTROLLER_PHASES)
    plant = sum(costs[name] for name in PLANT_PHASES)
    table = [(f'controller: {name}', costs[name]) for name in CONTROLLER_PHASES]
    table += [('controller: answer in all', controller)]
    table += [(f'plant: {name}', costs[name]) for name in PLANT_PHASES]
    table += [('plant: step in all', plant)]
    common.print_table(['phase', 'p50 [us]', 'p99 [us]', 'mean [us]', 'max [us]'], [
        (label, *(f'{1e6 * value:.1f}' for value in (
            np.percentile(values, 50), np.percentile(values, 99), values.mean(), values.max())))
        for label, values in table])

    period = config.plant.timestep
    over_dds = [a[0] for a in map(_answer_report, runs['floating']) if a]
    dds_part = max(0.0, common.median(over_dds) - controller.mean()) if over_dds else 0.0
    p99 = float(np.percentile(controller, 99)) + dds_part
    print(f'\n(c) the rate a {1 / period:.0f} Hz realtime plant is served at: answer p99 '
          f'{1e6 * np.percentile(controller, 99):.0f} us in process + {1e6 * dds_part:.0f} us '
          f'of DDS (the node\'s mean over DDS less the in-process mean) = {1e6 * p99:.0f} us')
    held = None
    rows = []
    for divider in SERVED_DIVIDERS:
        budget = divider * period
        fits = p99 <= budget
        if fits and held is None:
            held = divider
        rows.append((f'{1 / budget:.0f} Hz, one answer per {divider} steps',
                     f'{1e6 * budget:.0f}',
                     f'{100 * np.mean(controller + dds_part <= budget):.1f}',
                     f'{100 * (controller.mean() + dds_part) / budget:.0f}',
                     'yes' if fits else 'no'))
    common.print_table(['controller rate', 'budget [us]', 'answers within it [%]',
                        'controller core busy [%]', 'p99 fits'], rows)
    print(f'plant: {1e6 * plant.mean():.0f} us per {1e3 * period:g} ms step in process '
          f'({100 * plant.mean() / period:.0f} % of a core at {1 / period:.0f} Hz)')
    if held is None:
        print(f'highest controller rate held: none of {", ".join(map(str, SERVED_DIVIDERS))} '
              'steps per answer')
    else:
        print(f'highest controller rate held: {1 / (held * period):.0f} Hz (one answer per '
              f'{held} plant steps of {1e3 * period:g} ms)')
    common.goal_line(f'controller answer p99 within one {1e3 * period:g} ms step', 1e6 * p99,
                     1e6 * period, 'us')


def main() -> None:
    """Run the five sections (or one of them)."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--only', choices=('0', '1', '2', '3', '4'), default=None,
                            help='run only this section')
    args = common.parse_args(__doc__.splitlines()[1], add)
    common.print_header('Whole-body controller of the floating base', args)
    config = load_config()
    description = dataclasses.replace(config.robot, base='floating')
    sections = (('Motions', lambda: motions(description, args)),
                ('Controller cost per step (QP included)',
                 lambda: cost(description, config, args)),
                ('Push recovery while standing', lambda: push_recovery(description, args)),
                ('The CoM over one foot with both feet down',
                 lambda: one_foot_reach(description, args)),
                ('Which rate the floating controller holds',
                 lambda: served_rate(description, config, args)))
    for number, (title, run) in enumerate(sections):
        if args.only in (None, str(number)):
            print(f'\n## {number}. {title}')
            run()


if __name__ == '__main__':
    main()
