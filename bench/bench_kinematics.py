"""
Benchmark 5: kinematics and dynamics — batched FK, IK, Lagrange-Euler against Pinocchio.

    python bench/bench_kinematics.py [--quick] [--repeats N]

1. Batched forward kinematics of 10^6 right-leg configurations drawn uniformly within the
   joint limits (10^5 in ``--quick``), torso frame: the workspace's DH recursion
   (:func:`biped_control.workspace.toe_positions`, in chunks of
   :data:`~biped_control.workspace.DEFAULT_CHUNK`), the general 4x4 chain
   (:meth:`LegKinematics.toe_pose`, on a subsample) and :func:`sample_workspace` end to end
   (sampling included). Limits, interleaved with them: Pinocchio's
   ``framesForwardKinematics`` per configuration from Python (on a subsample), and the
   floor of the numpy formulation — the sines and cosines of the same joint arrays.
2. IK over 1,000 reachable targets (50 in ``--quick``): toe positions and full toe poses of
   random configurations within the limits, solved by :meth:`Robot.ik` with its default
   seeds; median, p99, success rate, iterations. The unit it is held against, timed in
   between the batches of solves: one FK + Jacobian evaluation (a solver iteration's
   minimum). The closed form of every joint (:meth:`Robot.ik_closed_form`, all solutions)
   on the same poses, interleaved batch by batch with the numeric pose solves, and its ratio
   to them; its largest FK round-trip error. Also the paper's path-1 closed form on path-1
   poses.
3. The paper's Lagrange-Euler dynamics (:mod:`biped_control.lagrange_euler`) against
   Pinocchio: M(q), G(q) and the inverse dynamics M qdd + h + G on random states, time per
   call of the :class:`Robot` methods (Pinocchio plus their numpy glue) and of the bare
   Pinocchio calls (``crba``, ``computeGeneralizedGravity``, ``rnea``), and the largest
   difference.

No goal is set for these; each ratio is the median of the per-repeat ratios.
"""

from __future__ import annotations

import common
import numpy as np
import pinocchio as pin

from biped_control import load_robot
from biped_control.kinematics import LegKinematics
from biped_control.lagrange_euler import LagrangeEuler
from biped_control.workspace import DEFAULT_CHUNK, sample_workspace, toe_positions

LEG = 'right'
FRAME = 'torso'


def _uniform(description, count: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform(description.lower_limits, description.upper_limits, size=(count, 5))


def _chunked(function, q: np.ndarray) -> None:
    for start in range(0, len(q), DEFAULT_CHUNK):
        function(q[start:start + DEFAULT_CHUNK])


def bench_fk(robot, kinematics: LegKinematics, count: int, repeats: int) -> None:
    """Part 1: batched FK against Pinocchio per configuration and the trig floor."""
    description = robot.description
    q = _uniform(description, count, seed=1)
    sub = q[:max(1000, count // 50)]
    model, data = robot.model, robot.model.createData()
    toe = model.getFrameId(f'{LEG}_toe')
    q10 = np.zeros(model.nq)

    def pinocchio_loop() -> None:
        for row in sub:
            q10[:5] = row
            pin.framesForwardKinematics(model, data, q10)
            data.oMf[toe].translation

    def trig_floor(chunk: np.ndarray) -> None:
        theta = chunk + kinematics.theta_offset
        np.cos(theta)
        np.sin(theta)

    small = sub[:min(len(sub), 20000)]
    cases = {
        'toe_positions (DH recursion)': lambda: common.time_once(
            lambda: _chunked(lambda c: toe_positions(kinematics, c, FRAME), q)) / len(q),
        'sample_workspace (incl. sampling)': lambda: common.time_once(
            lambda: sample_workspace(robot, LEG, count, frame=FRAME, rng=2)) / count,
        'LegKinematics.toe_pose (4x4 chain)': lambda: common.time_once(
            lambda: kinematics.toe_pose(small, FRAME)) / len(small),
        'limit: Pinocchio FK per configuration': lambda: common.time_once(
            pinocchio_loop) / len(sub),
        'floor: sin + cos of the joint arrays': lambda: common.time_once(
            lambda: _chunked(trig_floor, q)) / len(q),
    }
    figures = {name: [1e9 * x for x in values]
               for name, values in common.interleave(cases, repeats).items()}
    # The two formulations agree (a check, not a figure).
    points = toe_positions(kinematics, sub, FRAME)
    worst = 0.0
    for row, point in zip(sub[:1000], points):
        q10[:5] = row
        pin.framesForwardKinematics(model, data, q10)
        worst = max(worst, float(np.max(np.abs(data.oMf[toe].translation - point))))
    print(f'\n## 1. batched FK: {count:,} configurations of the {LEG} leg, {FRAME} frame '
          f'(toe_pose on {len(small):,}, Pinocchio on {len(sub):,}); {repeats} repeats')
    common.print_table(
        ['figure', 'median [ns / config]', 'range', 'configs / s'],
        [[name, f'{common.median(values):.1f}', common.spread(values, '.1f'),
          f'{1e9 / common.median(values):,.0f}'] for name, values in figures.items()])
    print(f'toe_positions: {count:,} configurations in '
          f'{1e-9 * count * common.median(figures["toe_positions (DH recursion)"]):.3f} s; '
          f'largest difference to Pinocchio {worst:.1e} m')
    candidate = figures['toe_positions (DH recursion)']
    common.ratio_line('toe_positions / Pinocchio FK per configuration', common.median(
        common.paired_ratios(candidate, figures['limit: Pinocchio FK per configuration'])))
    common.ratio_line('toe_positions / sin + cos floor', common.median(
        common.paired_ratios(candidate, figures['floor: sin + cos of the joint arrays'])))


def bench_ik(robot, kinematics: LegKinematics, count: int, repeats: int) -> None:
    """Part 2: IK solve times and success over reachable targets."""
    q = _uniform(robot.description, count, seed=3)
    poses = kinematics.toe_pose(q, FRAME)
    targets = {'position (3-vector)': [pose[:3, 3].copy() for pose in poses],
               'pose (4x4)': list(poses)}
    unit_q = q[:200]

    def unit() -> float:
        return common.time_calls(lambda: [(kinematics.toe_pose(x), kinematics.jacobian(x))
                                          for x in unit_q], 1) / len(unit_q)

    times = {kind: [] for kind in targets}
    results = {kind: [] for kind in targets}
    closed_times, closed_batches, numeric_batches, closed_solutions = [], [], [], []
    units = []
    batches = np.array_split(np.arange(count), repeats)
    for number, batch in enumerate(batches):
        kinds = list(targets) if number % 2 == 0 else list(targets)[::-1]
        units.append(unit())
        for kind in kinds:
            for i in batch:
                start = common.clock()
                result = robot.ik(targets[kind][i], LEG, FRAME)
                times[kind].append(common.clock() - start)
                results[kind].append(result)
        batch_start = common.clock()
        for i in batch:
            start = common.clock()
            closed_solutions.append(robot.ik_closed_form(poses[i], LEG, FRAME))
            closed_times.append(common.clock() - start)
        closed_batches.append(common.clock() - batch_start)
        numeric_batches.append(sum(times['pose (4x4)'][-len(batch):]))
        units.append(unit())
    closed_error = max(float(np.max(np.abs(kinematics.toe_pose(s, FRAME) - poses[i])))
                       for i, found in enumerate(closed_solutions) for s in found)
    closed_found = sum(any(np.max(np.abs(s - q[i])) < 1e-8 for s in found)
                       for i, found in enumerate(closed_solutions))
    # Path-1 closed form: poses with q2 = q3 = 0.
    path1_q = q.copy()
    path1_q[:, 1:3] = 0.0
    path1_poses = kinematics.toe_pose(path1_q, FRAME)
    path1_times, path1_found = [], 0
    for pose in path1_poses:
        start = common.clock()
        solutions = robot.ik_path1(pose, LEG, FRAME)
        path1_times.append(common.clock() - start)
        path1_found += bool(solutions)
    unit_us = 1e6 * common.median(units)
    print(f'\n## 2. IK: {count:,} reachable targets of the {LEG} leg ({FRAME} frame), '
          f'default seeds; FK + Jacobian timed between {repeats} batches')
    rows = []
    for kind in targets:
        us = [1e6 * x for x in times[kind]]
        done = results[kind]
        success = sum(r.success for r in done) / len(done)
        rows.append([f'Robot.ik, {kind}', f'{common.median(us):.0f}',
                     f'{common.percentile(us, 99):.0f}', f'{100 * success:.1f} %',
                     f'{np.mean([r.iterations for r in done]):.1f}',
                     f'{np.mean([r.seeds_tried for r in done]):.2f}'])
    us = [1e6 * x for x in closed_times]
    rows.append(['closed form, every joint (all solutions)', f'{common.median(us):.0f}',
                 f'{common.percentile(us, 99):.0f}', f'{100 * closed_found / count:.1f} %',
                 '', ''])
    us = [1e6 * x for x in path1_times]
    rows.append(['closed form, path 1 (both knee branches)', f'{common.median(us):.0f}',
                 f'{common.percentile(us, 99):.0f}', f'{100 * path1_found / count:.1f} %',
                 '', ''])
    rows.append(['unit: one FK + Jacobian', f'{unit_us:.1f}', '', '', '', ''])
    common.print_table(['solve', 'median [us]', 'p99 [us]', 'success', 'iterations',
                        'seeds tried'], rows)
    print(f'closed form: the source configuration among the solutions for '
          f'{closed_found:,} of {count:,} poses; largest FK round-trip error '
          f'{closed_error:.1e}')
    common.ratio_line('numeric pose IK / closed form, per batch', common.median(
        common.paired_ratios(numeric_batches, closed_batches)), goal=10.0,
        detail='time of the same poses, batch by batch')
    for kind in targets:
        common.ratio_line(f'IK {kind} median / one FK + Jacobian',
                          1e6 * common.median(times[kind]) / unit_us,
                          detail='solver time in FK + Jacobian evaluations')


def bench_dynamics(robot, count: int, repeats: int) -> None:
    """Part 3: Lagrange-Euler against Pinocchio, time per call and agreement."""
    rng = np.random.default_rng(4)
    description = robot.description
    q = np.hstack([_uniform(description, count, 5), _uniform(description, count, 6)])
    qd = rng.uniform(-3.0, 3.0, size=(count, 10))
    qdd = rng.uniform(-30.0, 30.0, size=(count, 10))
    le = LagrangeEuler(description)
    model, data = robot.model, robot.model.createData()
    # (Lagrange-Euler, the Robot method on Pinocchio, the bare Pinocchio call) per quantity.
    pairs = {
        'M(q)': (lambda i: le.mass_matrix(q[i]), lambda i: robot.mass_matrix(q[i]),
                 lambda i: pin.crba(model, data, q[i])),
        'G(q)': (lambda i: le.gravity(q[i]), lambda i: robot.gravity(q[i]),
                 lambda i: pin.computeGeneralizedGravity(model, data, q[i])),
        'M qdd + h + G': (lambda i: le.inverse_dynamics(q[i], qd[i], qdd[i]),
                          lambda i: robot.inverse_dynamics(q[i], qd[i], qdd[i]),
                          lambda i: pin.rnea(model, data, q[i], qd[i], qdd[i])),
    }

    def timer(function):
        def run() -> None:
            for i in range(count):
                function(i)
        return lambda: common.time_once(run) / count

    cases = {}
    for name, (slow, fast, bare) in pairs.items():
        cases[f'LE {name}'] = timer(slow)
        cases[f'Pinocchio {name}'] = timer(fast)
        cases[f'pin {name}'] = timer(bare)
    figures = {name: [1e6 * x for x in values]
               for name, values in common.interleave(cases, repeats).items()}
    print(f'\n## 3. Lagrange-Euler (eqs. 8-10, numpy) against Pinocchio: {count} random '
          f'states, {repeats} repeats')
    rows = []
    for name, (slow, fast, _) in pairs.items():
        worst = max(float(np.max(np.abs(slow(i) - fast(i)))) for i in range(count))
        le_us, pin_us = figures[f'LE {name}'], figures[f'Pinocchio {name}']
        bare_us = figures[f'pin {name}']
        rows.append([name, f'{common.median(le_us):.1f}', f'{common.median(pin_us):.2f}',
                     f'{common.median(bare_us):.2f}',
                     f'{common.median(common.paired_ratios(le_us, pin_us)):.0f}',
                     f'{common.median(common.paired_ratios(le_us, bare_us)):.0f}',
                     f'{worst:.1e}'])
    common.print_table(['quantity', 'LE [us]', 'Robot (Pinocchio) [us]', 'bare pin call [us]',
                        'LE / Robot', 'LE / bare pin', 'largest difference LE - Robot'],
                       rows)
    for name in pairs:
        common.ratio_line(f'Lagrange-Euler / Pinocchio, {name}', common.median(
            common.paired_ratios(figures[f'LE {name}'], figures[f'Pinocchio {name}'])),
            detail='against the Robot method')


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 5 and print its figures and ratios."""
    args = common.parse_args(__doc__.strip().splitlines()[0], argv=argv)
    common.print_header('Benchmark 5: kinematics and dynamics', args)
    repeats = args.repeats or (2 if args.quick else 5)
    robot = load_robot()
    kinematics = LegKinematics(robot.description, LEG)
    bench_fk(robot, kinematics, 100_000 if args.quick else 1_000_000, repeats)
    bench_ik(robot, kinematics, 50 if args.quick else 1000, repeats)
    bench_dynamics(robot, 10 if args.quick else 100, repeats)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
