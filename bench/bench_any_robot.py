"""
Benchmark 12: any robot from its URDF, in process: the loop's rate against its joints.

    python bench/bench_any_robot.py [--quick] [--repeats N] [--clock cpu|wall]

For each robot — the paper's biped (its DH path), and through the URDF path the biped's own
URDF, UR5, Panda (fingers held), Solo12 (base fixed), Talos's legs and the whole of Talos
(32 joints) from example-robot-data — in interleaved repeats:

- the in-process closed loop (:func:`biped_sim.closed_loop.run_closed_loop`, torque only:
  one RNEA per step, the form of studies) tracking the robot's sweep (the paper's for the
  biped; :func:`biped_control.any_robot.motions.sweep` otherwise), steps/s;
- the limit: a bare loop of one ``mj_step`` and one ``rnea`` per step on the same robot's
  MuJoCo and Pinocchio models (benchmark 1's ``BareLoop``), steps/s;
- the law's own step (``ComputedTorqueController.torque_into``) per step and per joint, on
  the loop's recorded states.

The ratio loop / bare is per robot, the median of the per-repeat ratios; the max tracking
error of the last run is printed beside it (the exact model's bound is 1 mrad).
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import common
import numpy as np
from bench_closed_loop import BareLoop

from biped_control import load_config
from biped_control.any_robot import UrdfRobot, load_urdf, parse_urdf
from biped_control.any_robot.motions import sweep
from biped_control.any_robot.pinocchio_model import UrdfDynamics
from biped_control.control import ComputedTorqueController
from biped_control.robot import Robot
from biped_control.scenarios import paper_sweep
from biped_control.urdf import build_urdf
from biped_sim.closed_loop import run_closed_loop
from biped_sim.plant import MujocoPlant

SWEEP_S = 3.0           # s, the URDF robots' sweep
QUICK_S = 0.3           # s of sim time per run in --quick
#: example-robot-data's URDFs: name -> (path in its robots/ folder, joints, hold).
EXAMPLES = {
    'ur5': ('ur_description/urdf/ur5_robot.urdf', None, ()),
    'panda': ('panda_description/urdf/panda.urdf', None, ('panda_finger_joint*',)),
    'solo12': ('solo_description/robots/solo12.urdf', None, ()),
    'talos_legs': ('talos_data/robots/talos_reduced.urdf', ('leg_*',), ()),
    'talos': ('talos_data/robots/talos_reduced.urdf', None, ()),
}


@dataclass
class Case:
    """One robot: its loop, its bare limit and its law, ready to time."""

    name: str
    dof: int
    loop: Callable[[float], object]        # runs the closed loop for a duration
    bare: BareLoop
    law: ComputedTorqueController


def _robots_dir() -> Path:
    wheel = importlib.metadata.distribution('example-robot-data')
    return Path(wheel.locate_file('cmeel.prefix/share/example-robot-data/robots'))


def _urdf_case(name: str, robot: UrdfRobot, config) -> Case:
    plan = sweep(robot, SWEEP_S)
    return Case(name, len(robot.joints),
                lambda duration: run_closed_loop(plan, duration, config=config, robot=robot,
                                                 terms=False),
                BareLoop(MujocoPlant.of_urdf(robot, config.plant), UrdfDynamics.of(robot).model,
                         plan.sample(0.0)[0]),
                ComputedTorqueController.of_urdf(UrdfDynamics.of(robot), config.controller))


def cases(config) -> list[Case]:
    """Return the robots of the benchmark, the paper's biped first."""
    plan = paper_sweep(config.robot, config.planner)
    biped = Robot(config.robot)
    out = [Case('biped (DH)', 10,
                lambda duration: run_closed_loop(plan, duration, config=config, terms=False),
                BareLoop(MujocoPlant(config.robot, config.plant), biped.model,
                         plan.sample(0.0)[0]),
                ComputedTorqueController.from_config(biped, config.controller))]
    out.append(_urdf_case('biped (URDF)', parse_urdf(build_urdf(config.robot)), config))
    root = _robots_dir()
    for name, (relative, joints, hold) in EXAMPLES.items():
        out.append(_urdf_case(name, load_urdf(root / relative, joints=joints, hold=hold),
                              config))
    return out


def law_cost(case: Case, result, repeats: int) -> float:
    """Return the law's median cost [us] per step on the run's recorded states."""
    states = np.concatenate([result.q, result.qd], axis=1)
    references = np.concatenate([result.q_ref, result.qd_ref], axis=1)
    out = np.empty(case.dof)
    rows = range(len(result.t))

    def run() -> None:
        for k in rows:
            case.law.torque_into(states[k], references[k], result.qdd_ref[k], 1e-3, out)
    return 1e6 * common.median(common.time_once(run) / len(rows) for _ in range(repeats))


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 12 and print its table."""
    args = common.parse_args(__doc__.strip().splitlines()[0], argv=argv)
    common.print_header('Benchmark 12: any robot from its URDF, in process', args)
    repeats = args.repeats or (2 if args.quick else 5)
    config = load_config()
    duration = QUICK_S if args.quick else SWEEP_S
    steps = int(round(duration / config.plant.timestep))
    rows = []
    for case in cases(config):
        last = []

        def loop(case=case, last=last) -> float:
            def run() -> None:
                last[:] = [case.loop(duration)]
            return (steps + 1) / common.time_once(run)
        figures = common.interleave({
            'loop': loop,
            'bare': lambda case=case: steps / common.time_once(lambda: case.bare.run(steps)),
        }, repeats)
        ratio = common.median(common.paired_ratios(figures['loop'], figures['bare']))
        law = law_cost(case, last[0], repeats)
        rows.append((case.name, case.dof, f"{common.median(figures['loop']):,.0f}",
                     f"{common.median(figures['bare']):,.0f}", f'{ratio:.3f}',
                     f'{law:.2f}', f'{law / case.dof:.3f}',
                     f'{1e3 * np.abs(last[0].error).max():.3f}'))
    print(f'{duration:g} s of sim time per run ({steps + 1} steps), {repeats} interleaved '
          'repeats, medians')
    common.print_table(('robot', 'DoF', 'loop [steps/s]', 'bare mj_step + rnea [steps/s]',
                        'ratio', 'law [us/step]', 'law [us/DoF]', 'max error [mrad]'), rows)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
