"""
Benchmark 14: any robot from its URDF over DDS, lockstep: tracking error and steps/s.

    python bench/bench_any_robot_dds.py [--quick] [--repeats N] [--duration S]

For the paper's biped and, through ``robot_description_file``, UR5, Panda (fingers held),
Solo12 (base fixed) and Talos's legs from example-robot-data, in interleaved repeats:

- the lockstep pipeline (planner, controller and plant in processes of their own, started
  as `biped_launch` starts them, unrecorded: :func:`bench_pipeline.run_pipeline`) on the
  robot's sweep (the paper's for the biped; a 2 s sweep from home otherwise), steps/s
  (the plant's own count and wall time);
- the limit: the bare loop of one ``mj_step`` and one ``rnea`` per step of the same robot,
  in this process (:class:`bench_closed_loop.BareLoop`), steps/s; the ratio is the median of
  the per-repeat ratios;
- once per robot, ``biped_launch --robot FILE --record`` (the documented command, the
  recorder on): the max tracking error of the bag (``biped_control.bag.analysis``) and that
  run's rate.

The README's table of robots quotes this script's output.
"""

from __future__ import annotations

import re
import subprocess
import sys
import tempfile
from pathlib import Path

import common
from bench_any_robot import EXAMPLES, _robots_dir, cases
from bench_pipeline import isolate_dds, run_pipeline

from biped_control import load_config
from biped_control.bag.analysis import read_run

SWEEP_S = 2.0           # s, the URDF robots' sweep (within UR5's velocity limits)
DURATION_S = 2.0        # s of sim time per run
QUICK_S = 1.0           # s of sim time per run in --quick (a recorder matches every stream)
ROBOTS = ('biped', 'ur5', 'panda', 'solo12', 'talos_legs')
_END = re.compile(r'end_time reached at t = [\d.]+ s: real-time factor [\d.]+ '
                  r'\(sim [\d.]+ s in wall ([\d.]+) s, (\d+) steps\)')


def robot_parameters(name: str) -> tuple[str, ...]:
    """Return the parameters (NAME:=VALUE) that run robot `name` (none: the biped)."""
    if name == 'biped':
        return ()
    relative, joints, hold = EXAMPLES[name]
    params = [f'robot_description_file:={_robots_dir() / relative}',
              f'sweep_duration:={SWEEP_S}']
    if joints:
        params.append(f"robot_joints:={','.join(joints)}")
    if hold:
        params.append(f"robot_hold:={','.join(hold)}")
    return tuple(params)


def launched(name: str, duration: float, bag: Path) -> tuple[float, float, int]:
    """Run `biped_launch` on robot `name`, recording; return (max error [rad], steps/s, DoF)."""
    params = robot_parameters(name)
    argv = [sys.executable, '-m', 'biped_control.cli.launch', '--quiet',
            '--duration', f'{duration!r}', '--record', str(bag)]
    for param in params:
        key, _, value = param.partition(':=')
        argv += ['--robot', value] if key == 'robot_description_file' else [param]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120 + 20 * duration,
                          stdin=subprocess.DEVNULL)
    match = _END.search(proc.stdout)
    if proc.returncode != 0 or match is None:
        raise RuntimeError(f'biped_launch on {name} failed ({proc.returncode}):\n'
                           f'{proc.stdout[-2000:]}{proc.stderr[-2000:]}')
    run = read_run(bag)
    error = max(peak for _, _, peak, _ in run.joint_errors())
    return error, int(match.group(2)) / float(match.group(1)), len(run.state.names)


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 14 and print its table."""
    def add(parser) -> None:
        parser.add_argument('--duration', type=float, default=None,
                            help=f'sim time per run [s] (default {DURATION_S:g}; --quick '
                                 f'{QUICK_S:g})')
    args = common.parse_args(__doc__.strip().splitlines()[0], add, argv)
    isolate_dds()
    common.print_header('Benchmark 14: any robot from its URDF over DDS, lockstep', args)
    repeats = args.repeats or (1 if args.quick else 3)
    duration = args.duration or (QUICK_S if args.quick else DURATION_S)
    config = load_config()
    steps = int(round(duration / config.plant.timestep))
    bare_cases = {case.name: case for case in cases(config)}
    rows = []
    with tempfile.TemporaryDirectory(prefix='bench_any_robot_dds_') as tmp:
        for name in ROBOTS:
            case = bare_cases['biped (DH)' if name == 'biped' else name]
            params = robot_parameters(name)
            figures = common.interleave({
                'pipeline': lambda params=params: run_pipeline(duration, params=params).rate,
                'bare': lambda case=case: steps / common.time_once(
                    lambda: case.bare.run(steps)),
            }, repeats)
            ratio = common.median(common.paired_ratios(figures['pipeline'], figures['bare']))
            error, recorded, dof = launched(name, duration, Path(tmp) / name)
            rows.append((name, dof, f'{1e3 * error:.4f}',
                         f"{common.median(figures['pipeline']):,.0f}",
                         f"{common.median(figures['bare']):,.0f}", f'{ratio:.3f}',
                         f'{recorded:,.0f}'))
    print(f'{duration:g} s of sim time per run ({steps} steps), {repeats} interleaved '
          'repeats, medians; tracking error and the recorded rate from one biped_launch '
          '--record run')
    common.print_table(('robot', 'DoF', 'max error [mrad]', 'lockstep [steps/s]',
                        'bare mj_step + rnea [steps/s]', 'ratio', 'recorded [steps/s]'),
                       rows)
    worst = max(float(row[2]) for row in rows)
    print(f'worst tracking error: {worst:.4f} mrad ({"within" if worst < 1.0 else "above"} '
          'the exact model\'s 1 mrad)')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
