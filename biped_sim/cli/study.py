"""
`biped_study`: a parameter study of the closed loop, run on Ray (local, or a cluster).

Examples::

    biped_study config/studies/paper_grid.yaml -o runs/paper_grid
    biped_study config/studies/gain_mass_map.yaml -o runs/map --workers 2
    biped_study SPEC.yaml -o DIR --resume              # only the trials missing from DIR
    biped_study SPEC.yaml -o DIR --address auto        # the Ray cluster of `ray start`

Writes into DIR: results.csv (one row per trial, appended as trials finish) and
results.parquet, study.md (best and worst trials, what each axis did, the stability
boundary, PD against PID), the figures, spec.yaml and study.json (the spec's digest and every
run of it). Exit status: 0 done (failed trials are rows, not errors), 1 a failure at run
time, 2 a bad spec or option (one line naming it), 130 interrupted (the rows so far are kept:
--resume continues).
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
from pathlib import Path
from typing import Any

from biped_control.cli.support import OneLineParser, UsageError, run_tool
from biped_control.contracts.exit_codes import EXIT_OK

PROG = 'biped_study'
STUDY_JSON = 'study.json'


def _parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog=PROG, description=__doc__.strip().split('\n')[0],
                           epilog=__doc__.split('\n\n', 1)[1],
                           formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('spec', type=Path, metavar='SPEC.yaml',
                        help='the study: axes, samples, seeds, engine, duration')
    parser.add_argument('-o', '--output', type=Path, required=True, metavar='DIR',
                        help='directory of the results (created)')
    parser.add_argument('--address', default=None, metavar='ADDR',
                        help='join this Ray cluster (auto, ray://host:10001, host:6379); '
                             "default: start Ray on this machine's cores")
    parser.add_argument('--workers', type=int, default=None, metavar='N',
                        help='CPUs of the local Ray, or tasks in flight on a cluster '
                             '(default: every core)')
    parser.add_argument('--engine', choices=('closed_loop', 'pipeline'), default=None,
                        help="run on this engine instead of the spec's (e.g. the same "
                             'trials on the ROS pipeline, to compare the tables)')
    parser.add_argument('--resume', action='store_true',
                        help='run only the trials missing from DIR/results.csv')
    parser.add_argument('--domain-base', type=int, default=102, metavar='ID',
                        help='engine pipeline: first ROS_DOMAIN_ID of the trials (default '
                             '102, above the 1..101 of make test and make demo)')
    parser.add_argument('--domain-count', type=int, default=20, metavar='N',
                        help='engine pipeline: domains per machine from --domain-base '
                             '(default 20)')
    parser.add_argument('--no-progress', action='store_true', help='no progress bar')
    return parser


def _check_options(args: argparse.Namespace) -> None:
    if args.workers is not None and args.workers < 1:
        raise UsageError(f'--workers: must be >= 1, got {args.workers}')
    if not 0 <= args.domain_base or args.domain_count < 1 \
            or args.domain_base + args.domain_count - 1 > 232:
        raise UsageError(f'--domain-base/--domain-count: domains {args.domain_base}..'
                         f'{args.domain_base + args.domain_count - 1} are not within 0..232')


def _prepare(args: argparse.Namespace, spec: Any) -> dict[str, Any]:
    """Create DIR or check it for --resume; return study.json's content."""
    from biped_sim.study.results import RESULTS_CSV
    out = args.output
    record = out / STUDY_JSON
    results = out / RESULTS_CSV
    if args.resume:
        if not record.exists():
            raise UsageError(f'--resume: {record} does not exist (no study to continue)')
        info = json.loads(record.read_text())
        if info.get('spec_digest') != spec.digest():
            raise UsageError(f'--resume: {out} holds the results of another spec '
                             f"({info.get('name')!r}, {info.get('trials')} trials)")
        return info
    if results.exists() or record.exists():
        raise UsageError(f'-o {out}: already holds a study (--resume continues it)')
    out.mkdir(parents=True, exist_ok=True)
    (out / 'spec.yaml').write_text(args.spec.read_text())
    info = {'name': spec.name, 'spec_digest': spec.digest(), 'trials': len(spec.trials),
            'runs': []}
    record.write_text(json.dumps(info, indent=2) + '\n')     # a killed study can resume
    return info


def run(args: argparse.Namespace) -> int:
    """Run the study of `args` and write its results; return the exit code."""
    from biped_sim.study.engine import pending_trials, ray_session, run_trials
    from biped_sim.study.figures import draw_figures
    from biped_sim.study.results import RESULTS_CSV, columns, finish_table
    from biped_sim.study.spec import load_spec
    from biped_sim.study.summary import write_summary
    from biped_sim.study.trials import EngineOptions
    _check_options(args)
    spec = load_spec(args.spec, {'engine': args.engine} if args.engine else None)
    info = _prepare(args, spec)
    out = args.output
    pending = pending_trials(spec, out / RESULTS_CSV)
    options = EngineOptions(domain_base=args.domain_base, domain_count=args.domain_count)
    started = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec='seconds')
    run_line = f'{len(spec.trials) - len(pending)} trials were already in results.csv'
    if pending:
        with ray_session(out, args.address, args.workers) as session:
            where = f'Ray {session.address}, {session.cpus} CPUs'
            print(f'{PROG}: {len(pending)} of {len(spec.trials)} trials on {where} '
                  f'(started in {session.start_s:.1f} s; logs in {session.log_dir})',
                  file=sys.stderr, flush=True)
            counts = run_trials(spec, out, pending, session, options, workers=args.workers,
                                progress=not args.no_progress)
        info['runs'].append({'started': started, 'address': session.address,
                             'cpus': session.cpus, 'trials_run': counts.done,
                             'failed': counts.failed, 'wall_s': round(counts.wall_s, 3),
                             'ray_start_s': round(session.start_s, 3),
                             'logs': str(session.log_dir)})
        run_line = (f'last run: {counts.done} trials on {where} in {counts.wall_s:.1f} s '
                    f'({counts.done / max(counts.wall_s, 1e-9):.1f} trials/s; Ray started in '
                    f'{session.start_s:.1f} s, logs in `{session.log_dir}`)')
    (out / STUDY_JSON).write_text(json.dumps(info, indent=2) + '\n')
    start = time.perf_counter()
    rows = finish_table(out / RESULTS_CSV, columns(spec))
    grid = [axis.name for axis in spec.axes if axis.is_grid]
    figures = draw_figures(rows, spec.axis_names, grid, spec.config.plant.timestep,
                           spec.config.controller.damping_ratio, out)
    summary = write_summary(spec, rows, figures, out, [run_line, f'{len(info["runs"])} run(s) '
                                                       'of this spec into this directory'])
    failed = sum(row['status'] != 'ok' for row in rows)
    print(f'{PROG}: {len(rows)} trials ({failed} failed); {out / RESULTS_CSV}, {summary} and '
          f'{len(figures)} figures written in {time.perf_counter() - start:.1f} s',
          file=sys.stderr, flush=True)
    return EXIT_OK


def main(argv: list[str] | None = None) -> int:
    """Parse the command line and run the study; the exit code."""
    return run_tool(PROG, _parser(), run, argv)


if __name__ == '__main__':
    sys.exit(main())
