"""
Benchmark 8: the floating biped's whole-body controller: cost, push recovery, one-foot reach.

    python bench/bench_wholebody.py [--quick] [--repeats N]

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
"""

from __future__ import annotations

import dataclasses

import common
import mujoco
import numpy as np
import pinocchio as pin
from scipy.optimize import minimize

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.control import ComputedTorqueController, stack_state
from biped_control.free_joint import mujoco_to_pinocchio, pinocchio_to_mujoco
from biped_control.model import build_model
from biped_control.motions import MOTION_NAMES, make_motion
from biped_control.robot import Robot
from biped_control.scenarios import paper_sweep
from biped_control.wholebody import WholeBodyController
from biped_sim.floating_loop import run_floating
from biped_sim.mjcf import load_model
from biped_sim.push_recovery import (
    DIRECTIONS, PUSH_DURATION, PUSH_START, PUSH_WATCH, largest_survivable_push,
    velocity_change)

QUICK_PUSH_WATCH = 0.5  # s, the same in --quick mode
GOAL_DV = 0.3           # m/s, CoM velocity change of the survivable push
TILT_LIMIT_DEG = 10.0
#: s; the robot starts touching the ground unloaded: MuJoCo's soft contacts take the weight
#: within 3 ms, sliding meanwhile (tangential / normal force at the friction limit).
LOADED = 0.01
QUICK_MOTION = 1.0       # s of each motion in --quick mode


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


def main() -> None:
    """Run the four sections."""
    args = common.parse_args(__doc__.splitlines()[1])
    common.print_header('Whole-body controller of the floating base', args)
    config = load_config()
    description = dataclasses.replace(config.robot, base='floating')
    print('\n## 0. Motions')
    motions(description, args)
    print('\n## 1. Controller cost per step (QP included)')
    cost(description, config, args)
    print('\n## 2. Push recovery while standing')
    push_recovery(description, args)
    print('\n## 3. The CoM over one foot with both feet down')
    one_foot_reach(description, args)


if __name__ == '__main__':
    main()
