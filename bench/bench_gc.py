"""
Benchmark 15: the garbage collector's full pass in a node process, before and after the freeze.

    python bench/bench_gc.py [--quick] [--repeats N]

This process loads what the floating pipeline's nodes load at start-up (rclpy with a node, the
messages, Pinocchio, MuJoCo, the whole-body controller, the floating plant and both nodes'
modules) and then times a full collection (``gc.collect()``, generation 2) N times (7; 3 with
``--quick``): what a node's loop meets once every few seconds. Then
:func:`biped_control.process.collector.freeze_start_up_objects` (what every node does before
it spins), 300 closed-loop whole-body steps (the loop's own garbage), and the same timing.
Wall clock (a pause is wall time). Goal: a full pass after the freeze < 1 ms, a 1 kHz step.
"""

from __future__ import annotations

import dataclasses
import gc
import sys
import time

import common
import numpy as np
from bench_pipeline import isolate_dds

GOAL_PAUSE = 1e-3       # s


def _full_passes(repeats: int) -> list[float]:
    """Time `repeats` full collections [s, wall]."""
    pauses = []
    for _ in range(repeats):
        start = time.perf_counter()
        gc.collect()
        pauses.append(time.perf_counter() - start)
    return pauses


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 15 and print its figures."""
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), None, argv)
    isolate_dds()
    common.print_header('Benchmark 15: full collection pauses in a node process', args)
    repeats = args.repeats or (3 if args.quick else 7)
    import rclpy
    import biped_control.ros.floating.controller_node  # noqa: F401  (what the nodes load)
    import biped_sim.floating.plant_node  # noqa: F401
    from biped_control import load_config
    from biped_control.floating.motions import make_motion
    from biped_control.floating.wholebody import WholeBodyController
    from biped_control.process.collector import freeze_start_up_objects
    from biped_sim.floating.plant import FloatingPlant
    rclpy.init()
    node = rclpy.create_node('bench_gc')
    config = load_config()
    description = dataclasses.replace(config.robot, base='floating')
    motion = make_motion('sway', description)
    controller = WholeBodyController(description)
    plant = FloatingPlant(description, config.plant)
    plant.reset_floating(motion.start.q)
    tracked = len(gc.get_objects())
    before = _full_passes(repeats)
    frozen = freeze_start_up_objects()
    for _ in range(300):
        q, v = plant.pinocchio_state()
        plant.step(controller.step(plant.time, q, v, motion.reference(plant.time)).tau)
    after = _full_passes(repeats)
    rows = [('start-up objects tracked', f'{tracked}', ''),
            ('full pass before the freeze', f'{1e3 * float(np.median(before)):.2f}',
             common.spread([1e3 * p for p in before], '.2f')),
            (f'full pass after the freeze ({frozen} objects frozen) and 300 steps',
             f'{1e3 * float(np.median(after)):.3f}',
             common.spread([1e3 * p for p in after], '.3f'))]
    common.print_table(['', 'median [ms]', 'spread [ms]'], rows)
    common.ratio_line('full pass before / after the freeze',
                      float(np.median(before)) / float(np.median(after)),
                      detail=f'{repeats} passes each, wall clock')
    common.goal_line('full collection pause after the freeze', 1e3 * float(np.median(after)),
                     1e3 * GOAL_PAUSE, 'ms')
    node.destroy_node()
    rclpy.shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
