"""
`biped_closed_loop`: run the paper's sweep in the in-process closed loop, print the table.

Examples::

    biped_closed_loop                          # exact model, partitioned PD
    biped_closed_loop --mass-scale 1.2         # controller model masses x1.2
    biped_closed_loop --disturbance 0.01 --integral-gain 50000

A diverged simulation ends it in one line (joint, sim time, MuJoCo's cause), exit 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

from biped_control.config import ConfigError, load_config, per_joint_text, with_changes
from biped_control.contracts.exit_codes import EXIT_FAILURE
from biped_control.scenarios import paper_sweep
from biped_sim.closed_loop import run_closed_loop
from biped_sim.divergence import PlantDiverged


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog='biped_closed_loop',
                                     description=__doc__.strip().split('\n')[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--params-file', help='ROS parameter file (default: the package '
                                              'config/biped.yaml)')
    parser.add_argument('--duration', type=float, default=None,
                        help='simulated time [s] (default: the sweep plus 1 s of hold)')
    parser.add_argument('--mass-scale', type=float, default=None,
                        help="factor on the controller model's masses (model mismatch)")
    parser.add_argument('--disturbance', type=float, default=None, metavar='N_M',
                        help='amplitude of the nonlinear disturbance torque on every joint')
    parser.add_argument('--integral-gain', type=float, default=None, metavar='K_I',
                        help='integral gain [1/s^3] (0 = partitioned PD)')
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the closed loop on the configured sweep and print per-joint tracking errors."""
    parser = _parser()
    args = parser.parse_args(argv)
    try:
        config = load_config(args.params_file)
        controller, plant = config.controller, config.plant
        if args.mass_scale is not None:
            controller = with_changes(controller, model_mass_scale=args.mass_scale)
        if args.integral_gain is not None:
            controller = with_changes(controller, integral_gain=args.integral_gain)
        if args.disturbance is not None:
            plant = with_changes(plant, disturbance_amplitude=(args.disturbance,) * 10)
        config = dataclasses.replace(config, controller=controller, plant=plant)
        sweep = paper_sweep(config.robot, config.planner)
        duration = args.duration or (sweep.t0 + sweep.duration + 1.0)
        if not duration > 0.0:
            raise ConfigError(f'--duration: must be > 0, got {duration}')
    except ConfigError as err:
        parser.exit(2, f'biped_closed_loop: error: {err}\n')
    start = time.perf_counter()
    try:
        result = run_closed_loop(sweep, duration, config=config, progress=True)
    except PlantDiverged as err:
        print(f'biped_closed_loop: error: {err}', file=sys.stderr)
        return EXIT_FAILURE
    wall = time.perf_counter() - start
    steps = len(result.t) - 1
    print(f'Closed loop (MuJoCo + computed torque, in process): {duration:g} s simulated, '
          f'{steps} steps in {wall:.2f} s wall ({steps / wall:,.0f} steps/s)')
    print(f'controller: f_n = {per_joint_text(controller.natural_frequency_hz)} Hz, '
          f'zeta = {per_joint_text(controller.damping_ratio)}, '
          f'K_i = {controller.integral_gain:g}, '
          f'model mass scale = {controller.model_mass_scale:g}; disturbance amplitude = '
          f'{max(map(abs, plant.disturbance_amplitude)):g} N m')
    print(result.format_table())
    return 0


if __name__ == '__main__':
    sys.exit(main())
