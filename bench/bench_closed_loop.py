"""
Benchmark 1: the in-process closed loop (MuJoCo + control law + plan sampling), steps/s.

    python bench/bench_closed_loop.py [--quick] [--repeats N] [--profile]

The candidate is :func:`biped_sim.run_closed_loop` on the paper's sweep (5 s quintic and a
1 s hold, the default ``config/biped.yaml``), timed end to end: plant and model set-up, and
every step's plan sampling, control law (four torque terms), MuJoCo step and recording. The
limit is a bare loop in the same process: ``mj_step`` of the same model plus one Pinocchio
``rnea`` per step (``tau = rnea(q, qd, 0)`` written to ``ctrl``), nothing recorded. The two
alternate in every repeat; the ratio is the median of the per-repeat ratios of steps/s.
Goal: >= 0.5. The same run with ``terms=False`` (the applied torque from one RNEA, the same
motion bit for bit, no split into the four terms: what stability searches and long studies
use) is timed and compared too.

Also printed: the set-up cost (a one-step run), the loop rate without it, the cost of each
part of a step, and a check that no state value went subnormal (a state that settles to
exactly zero makes ``mj_step`` several times slower). With ``--profile``, or when the goal
is missed in the full mode, a cProfile of one run follows.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats

import common
import mujoco
import numpy as np
import pinocchio as pin

from biped_control import load_config
from biped_control.control import ComputedTorqueController
from biped_control.contracts.topics import TERM_NAMES
from biped_control.robot import Robot
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.plant import MujocoPlant

GOAL = 0.5                  # candidate steps/s over the bare loop's, at least
HOLD = 1.0                  # s held after the sweep (the demo's 6 s run)
QUICK_DURATION = 0.5        # s of sim time in --quick
PART_CALLS = 2000           # calls per timing of one part of a step


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--profile', action='store_true',
                        help='print a cProfile of one closed-loop run')


def _subnormal_count(*arrays: np.ndarray) -> int:
    """Count the subnormal entries (nonzero, below the smallest normal float)."""
    tiny = np.finfo(float).tiny
    return int(sum(np.count_nonzero((a != 0.0) & (np.abs(a) < tiny)) for a in arrays))


class BareLoop:
    """The limit: mj_step + one rnea per step on a plant and its robot's model, nothing kept."""

    def __init__(self, plant: MujocoPlant, pin_model: pin.Model, q0: np.ndarray) -> None:
        self.plant = plant
        self.pin_model = pin_model
        self.pin_data = pin_model.createData()
        self.q0 = q0
        self.subnormals = 0

    def run(self, steps: int) -> None:
        """Reset to q0 at rest and run `steps` steps."""
        plant = self.plant
        plant.reset(self.q0)
        model, data = plant.model, plant.data
        pin_model, pin_data = self.pin_model, self.pin_data
        qpos, qvel, ctrl = data.qpos, data.qvel, data.ctrl
        zeros = np.zeros(model.nv)
        rnea, step = pin.rnea, mujoco.mj_step
        for _ in range(steps):
            ctrl[:] = rnea(pin_model, pin_data, qpos, qvel, zeros)
            step(model, data)
        self.subnormals = _subnormal_count(qpos, qvel)


def _parts(config, plan, result, repeats: int) -> list[tuple[str, float]]:
    """
    Return the median cost [us] of each part of a step, replayed on a run's recorded rows.

    Each part runs on the states, references and torques the closed loop recorded (every
    third row), so it sees the same numbers as in the loop.
    """
    plant = MujocoPlant(config.robot, config.plant)
    law = ComputedTorqueController.from_config(Robot(config.robot), config.controller)
    model, data = law.robot.model, law.robot.model.createData()
    rows = range(0, len(result.t) - 1, 3)
    q, qd, total = result.q, result.qd, result.terms[:, TERM_NAMES.index('total')]
    q_ref, qd_ref, qdd_ref = result.q_ref, result.qd_ref, result.qdd_ref
    times = [float(t) for t in result.t]
    out = np.empty((len(TERM_NAMES), model.nv))
    qpos, qvel, ctrl = plant.data.qpos, plant.data.qvel, plant.data.ctrl
    m_model, m_data = plant.model, plant.data

    def restore() -> None:
        for k in rows:
            qpos[:] = q[k]
            qvel[:] = qd[k]
            ctrl[:] = total[k]

    def mj_step() -> None:
        for k in rows:
            qpos[:] = q[k]
            qvel[:] = qd[k]
            ctrl[:] = total[k]
            mujoco.mj_step(m_model, m_data)

    def rnea() -> None:
        for k in rows:
            pin.rnea(model, data, q[k], qd[k], qdd_ref[k])

    def sample() -> None:
        for k in rows:
            plan.sample(times[k])

    states = np.concatenate([q, qd], axis=1)
    references = np.concatenate([q_ref, qd_ref], axis=1)

    def compute_into() -> None:
        for k in rows:
            law.compute_into(states[k], references[k], qdd_ref[k], 1e-3, out)

    def torque_into() -> None:
        for k in rows:
            law.torque_into(states[k], references[k], qdd_ref[k], 1e-3, out[3])

    def compute() -> None:
        for k in rows:
            law.compute(q[k], qd[k], q_ref[k], qd_ref[k], qdd_ref[k], 1e-3)

    parts = {'mj_step': mj_step, 'restoring the recorded state (subtracted)': restore,
             'rnea': rnea, 'plan.sample (scalar t)': sample,
             'law.compute_into (4 terms into a row)': compute_into,
             'law.torque_into (the applied torque only)': torque_into,
             'law.compute (TorqueTerms, the node\'s call)': compute}
    figures = common.interleave(
        {name: (lambda f: lambda: common.time_once(f) / len(rows))(f)
         for name, f in parts.items()}, repeats)
    medians = {name: 1e6 * common.median(values) for name, values in figures.items()}
    medians['mj_step'] -= medians.pop('restoring the recorded state (subtracted)')
    return list(medians.items())


def _profile(plan, duration: float, config) -> str:
    profiler = cProfile.Profile()
    profiler.enable()
    run_closed_loop(plan, duration, config=config)
    profiler.disable()
    stream = io.StringIO()
    pstats.Stats(profiler, stream=stream).sort_stats('tottime').print_stats(12)
    lines = [line for line in stream.getvalue().splitlines() if line.strip()]
    start = next((i for i, line in enumerate(lines) if 'ncalls' in line), 0)
    return '\n'.join(lines[start:])


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 1 and print its figures and ratio."""
    args = common.parse_args(__doc__.strip().splitlines()[0], _add_arguments, argv)
    common.print_header('Benchmark 1: in-process closed loop (run_closed_loop)', args)
    repeats = args.repeats or (3 if args.quick else 9)
    config = load_config()
    plan = paper_sweep(config.robot, config.planner)
    duration = QUICK_DURATION if args.quick else plan.end_time + HOLD
    dt = config.plant.timestep
    steps = int(round(duration / dt))
    rows = steps + 1
    bare = BareLoop(MujocoPlant(config.robot, config.plant), Robot(config.robot).model,
                    plan.sample(0.0)[0])
    results = []     # the last run, for the subnormal check and the parts table

    def run() -> None:
        results[:] = [run_closed_loop(plan, duration, config=config)]

    def timed_candidate() -> float:
        return rows / common.time_once(run)

    cases = {
        'run_closed_loop': timed_candidate,
        'run_closed_loop, torque only': lambda: rows / common.time_once(
            lambda: run_closed_loop(plan, duration, config=config, terms=False)),
        'bare mj_step + rnea': lambda: steps / common.time_once(lambda: bare.run(steps)),
        'set-up (one-step run)': lambda: common.time_once(
            lambda: run_closed_loop(plan, dt, config=config)),
    }
    print(f'scenario: paper sweep, {duration:g} s of sim time at {1e3 * dt:g} ms = {rows} '
          f'control steps per run; {repeats} interleaved repeats, medians')
    figures = common.interleave(cases, repeats)
    loop_rates = figures['run_closed_loop']
    bare_rates = figures['bare mj_step + rnea']
    setup = common.median(figures['set-up (one-step run)'])
    candidate_rate = common.median(loop_rates)
    bare_rate = common.median(bare_rates)
    # The loop alone: the end-to-end time of a run minus the set-up of a one-step run.
    loop_only = rows / (rows / candidate_rate - setup)
    common.print_table(
        ['figure', 'median', 'range over repeats'],
        [['run_closed_loop, end to end [steps/s]', f'{candidate_rate:,.0f}',
          common.spread(loop_rates, ',.0f')],
         ['run_closed_loop, per step [us]', f'{1e6 / candidate_rate:.2f}', ''],
         ['set-up: plant + controller (one-step run) [ms]', f'{1e3 * setup:.2f}',
          common.spread([1e3 * x for x in figures['set-up (one-step run)']], '.2f')],
         ['run_closed_loop, loop without set-up [steps/s]', f'{loop_only:,.0f}', ''],
         ['run_closed_loop, torque only (terms=False) [steps/s]',
          f"{common.median(figures['run_closed_loop, torque only']):,.0f}",
          common.spread(figures['run_closed_loop, torque only'], ',.0f')],
         ['limit: bare mj_step + rnea [steps/s]', f'{bare_rate:,.0f}',
          common.spread(bare_rates, ',.0f')],
         ['limit, per step [us]', f'{1e6 / bare_rate:.2f}', '']])
    result = results[0]
    subnormals = _subnormal_count(result.q, result.qd, result.terms)
    print(f'subnormal values: {subnormals} in the closed loop\'s recorded state and torques, '
          f'{bare.subnormals} in the bare loop\'s final state')
    ratio = common.median(common.paired_ratios(loop_rates, bare_rates))
    met = common.ratio_line(
        'closed loop / bare loop (steps/s)', ratio, goal=GOAL,
        detail=f'end to end; {loop_only / bare_rate:.3f} without set-up')
    common.ratio_line(
        'closed loop, torque only / bare loop (steps/s)',
        common.median(common.paired_ratios(figures['run_closed_loop, torque only'],
                                           bare_rates)),
        goal=GOAL, detail='end to end, terms=False: one RNEA per step')

    print('\ncost of the parts of a step [us], replayed on the recorded run, '
          'interleaved medians:')
    common.print_table(['part', 'us per call'],
                       [[name, f'{value:.2f}'] for name, value in
                        _parts(config, plan, result, max(3, repeats // 2))])
    if args.profile or (not args.quick and not met):
        print('\ncProfile of one run (sorted by own time):')
        print(_profile(plan, duration, config))
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
