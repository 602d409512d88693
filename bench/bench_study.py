"""
Benchmark 9: parameter studies on Ray (biped_study), trials per second against a plain loop.

    python bench/bench_study.py [--quick] [--repeats N] [--trials N] [--sample N]
                                [--baseline SRC] [--ten-thousand]

The candidate is the study engine (:func:`biped_sim.study.engine.run_trials`) on a local Ray
with 2 CPUs, running N trials of the paper's grid (model mass error x disturbance x PD/PID,
the sweep and a 2 s hold, ``terms=False``; a seeded random sample, so that PD and PID trials
are both in it: the grid alternates them), batched as biped_study batches them. The limit is
one core running the very same trials in a plain loop in this process
(:func:`biped_sim.study.trials.run_trial`, one after another). The two alternate in every
repeat, timed on the wall clock (parallel work is what is measured); the ratio is the median
of the per-repeat ratios of trials per second. Goal: >= 1.8 on this machine's two cores.

Wall time on a shared machine also counts the time other processes hold the cores, so the
CPU time per trial in a worker (two running at once) and in the plain loop is measured too:
two workers on two idle cores would run 2 x plain / worker times the plain loop's rate.

Also measured: Ray's start-up and shutdown (``ray.init`` of a local 2-CPU Ray, quietly, and
``ray.shutdown``), the engine's overhead per trial (trials that do nothing, batched and one
task each) against the study's size (500 to 10,000 trials: a cost that grows with the study
shows as a slope), the cost of one trial's set-up (plant and controller models) and of its
loop, and the time a 10,000-trial study takes here: projected from the measured rate, from
``--sample N`` trials of that very study (drawn at random, against every 10th trial, which
are all PD), or run in full with ``--ten-thousand`` (about ten minutes of both cores).

``--baseline SRC`` compares the trials themselves with another revision of the code: SRC is
its source tree (e.g. ``git archive REV | tar -x -C SRC``); the same trials of the 10,000-trial
study run in a plain loop in a process of each tree, interleaved, CPU time per trial.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import common

GOAL = 1.8                   # Ray on 2 CPUs over one core's plain loop, trials/s
WORKERS = 2
BIG_STUDY = 10_000           # trials of the study that must finish within 10 minutes
BIG_STUDY_LIMIT = 600.0      # s
EMPTY_TRIALS = 2000          # trials that do nothing, for the per-trial overhead
#: Study sizes [trials] of the overhead against size (each a spec holding that many trials).
SIZES = (500, 2000, 4000, 10_000)
QUICK_SIZES = (500, 2000)
SPEC = Path(common.REPO) / 'config' / 'studies' / 'paper_grid.yaml'
#: The 10,000-trial study: paper_grid with 50 mass scales x 100 disturbances x PD/PID.
BIG_AXES = {'model_mass_scale': {'low': 0.7, 'high': 1.3, 'num': 50},
            'disturbance_amplitude': {'low': 0.0, 'high': 0.1, 'num': 100},
            'integral_gain': [0.0, 1.0e5]}
BASELINE_TRIALS = 40         # trials of the big study per side and repeat of --baseline
#: A process of one source tree: CPU time per trial [s] of the given trials of the big study
#: in a plain loop, after one trial that loads the modules and fills their caches.
_PLAIN_LOOP = """
import json, sys, time
from biped_sim.study.spec import load_spec
from biped_sim.study.trials import EngineOptions, run_trial
spec = load_spec(sys.argv[1], {'axes': json.loads(sys.argv[2])})
trials = [spec.trials[int(k)] for k in sys.argv[3].split(',')]
run_trial(spec, trials[0], EngineOptions())
start = time.process_time()
for trial in trials:
    run_trial(spec, trial, EngineOptions())
print((time.process_time() - start) / len(trials))
"""


def _add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument('--trials', type=int, default=None,
                        help='trials per timed study (default 24 quick, 120 full)')
    parser.add_argument('--sample', type=int, default=0, metavar='N',
                        help='also run N trials of the 10,000-trial study on Ray, drawn at '
                             'random and every 10th, and project the study from them')
    parser.add_argument('--baseline', type=Path, default=None, metavar='SRC',
                        help="also time the big study's trials in a plain loop in the source "
                             'tree SRC against this one (CPU time, interleaved)')
    parser.add_argument('--ten-thousand', action='store_true',
                        help='also run a 10,000-trial study in full and time it')


def random_sample(trials, count: int, seed: int = 0) -> list:
    """Return `count` of `trials` drawn without replacement (seeded), in trial order."""
    import numpy as np
    if count >= len(trials):
        return list(trials)
    picked = np.random.default_rng(seed).choice(len(trials), size=count, replace=False)
    return [trials[k] for k in sorted(picked)]


def _plain_loop_in(source: Path, trials) -> float:
    """CPU time per trial [s] of `trials` of the big study in a process of tree `source`."""
    env = dict(os.environ, PYTHONPATH=str(source))
    done = subprocess.run(
        [sys.executable, '-c', _PLAIN_LOOP, str(SPEC), json.dumps(BIG_AXES),
         ','.join(str(trial.index) for trial in trials)],
        cwd=source, env=env, capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


def _cpu_per_trial(spec, trials) -> float:
    """Run `trials` one after another; return this process's CPU time per trial [s]."""
    from biped_sim.study.trials import EngineOptions, run_trial
    start = time.process_time()
    for trial in trials:
        run_trial(spec, trial, EngineOptions())
    return (time.process_time() - start) / len(trials)


def _no_work(_spec, _trial, _options) -> dict:
    """Do nothing, as a trial: what is left of it is the engine's own cost."""
    return {}


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 9 and print its figures and ratio."""
    args = common.parse_args(__doc__.strip().splitlines()[0], _add_arguments, argv)
    common.set_clock('wall')       # the candidate works on two cores: elapsed time is the figure
    common.print_header('Benchmark 9: parameter studies on Ray (biped_study)', args)
    os.environ['RAY_USAGE_STATS_ENABLED'] = '0'
    from biped_control.scenarios import paper_sweep
    from biped_sim.closed_loop import run_closed_loop
    from biped_sim.study.engine import batch_size, ray_session, run_trials
    from biped_sim.study.spec import Trial, load_spec
    from biped_sim.study.trials import EngineOptions, run_trial, trial_config

    repeats = args.repeats or (1 if args.quick else 3)
    count = args.trials or (24 if args.quick else 120)
    spec = load_spec(SPEC)
    big_spec = load_spec(SPEC, {'axes': BIG_AXES})
    assert len(big_spec.trials) == BIG_STUDY
    # At random: every k-th trial of an even k would be PD only (the grid alternates PD, PID).
    trials = random_sample(spec.trials, count)
    options = EngineOptions()
    scratch = Path(tempfile.mkdtemp(prefix='bench_study'))
    print(f'trials: {len(trials)} of {SPEC.name} ({spec.duration:g} s of sim time each, '
          f'batches of {batch_size(spec, len(trials), WORKERS)}); {repeats} interleaved '
          'repeats, medians')
    try:
        start = time.perf_counter()
        with ray_session(scratch / 'ray_start', workers=WORKERS):
            started = time.perf_counter() - start
            stop = time.perf_counter()
        stopped = time.perf_counter() - stop
        with ray_session(scratch / 'study', workers=WORKERS) as session:
            runs = [0]

            def fresh() -> Path:
                runs[0] += 1
                out = scratch / f'run{runs[0]}'
                out.mkdir()
                return out

            def candidate() -> float:
                out = fresh()
                return len(trials) / common.time_once(lambda: run_trials(
                    spec, out, trials, session, options, workers=WORKERS, progress=False))

            def plain_loop() -> float:
                return len(trials) / common.time_once(
                    lambda: [run_trial(spec, trial, options) for trial in trials])

            figures = common.interleave({'Ray, 2 CPUs': candidate,
                                         'plain loop, 1 core': plain_loop}, repeats)
            empty_trials = [Trial(k, spec.trials[0].values, 0) for k in range(EMPTY_TRIALS)]
            empty = dataclasses.replace(spec, trials=tuple(empty_trials), batch_size=1)
            out = fresh()
            one_task = common.time_once(lambda: run_trials(
                empty, out, empty_trials, session, options, workers=WORKERS,
                metrics=_no_work, progress=False)) / EMPTY_TRIALS

            def overhead_at(size: int):
                # A study of `size` trials (its spec holds them all) that do nothing.
                sized = dataclasses.replace(big_spec, trials=big_spec.trials[:size],
                                            batch_size=32)

                def measure() -> float:
                    out = fresh()
                    return common.time_once(lambda: run_trials(
                        sized, out, sized.trials, session, options, workers=WORKERS,
                        metrics=_no_work, progress=False)) / size
                return measure

            by_size = common.interleave(
                {size: overhead_at(size) for size in (QUICK_SIZES if args.quick else SIZES)},
                repeats)
            # CPU time per trial in a worker (two at once) and in this process: the engine's
            # cost where wall time also counts other processes holding the cores.
            import ray
            measure = ray.remote(num_cpus=1)(_cpu_per_trial)
            half = len(trials) // 2
            cpu = common.interleave({
                'worker': lambda: common.median(ray.get(
                    [measure.remote(spec, trials[:half]), measure.remote(spec, trials[half:])])),
                'plain': lambda: _cpu_per_trial(spec, trials[:half])}, repeats, warmup=0)
            samples = {}
            if args.sample:
                # The same count of the big study's trials: at random, and every 10th (PD).
                chosen = {'at random': random_sample(big_spec.trials, args.sample),
                          'every 10th (all PD)': list(big_spec.trials[::10][:args.sample])}

                def rate_of(picked):
                    def measure() -> float:
                        out = fresh()
                        return len(picked) / common.time_once(lambda: run_trials(
                            big_spec, out, picked, session, options, workers=WORKERS,
                            progress=False))
                    return measure

                samples = common.interleave(
                    {label: rate_of(picked) for label, picked in chosen.items()}, repeats,
                    warmup=0)
            big = None
            if args.ten_thousand:
                out = fresh()
                big = common.time_once(lambda: run_trials(
                    big_spec, out, big_spec.trials, session, options, workers=WORKERS,
                    progress=False))
        baseline = {}
        if args.baseline is not None:
            picked = random_sample(big_spec.trials, BASELINE_TRIALS, seed=1)
            baseline = common.interleave(
                {'baseline': lambda: _plain_loop_in(args.baseline.resolve(), picked),
                 'this tree': lambda: _plain_loop_in(Path(common.REPO), picked)}, repeats,
                warmup=0)
        config = trial_config(spec.config, trials[0])
        sweep = paper_sweep(config.robot, config.planner)
        setup = common.median(common.time_once(
            lambda: run_closed_loop(sweep, config.plant.timestep, config=config, terms=False))
            for _ in range(5))
    finally:
        shutil.rmtree(scratch, ignore_errors=True)

    ray_rate = common.median(figures['Ray, 2 CPUs'])
    loop_rate = common.median(figures['plain loop, 1 core'])
    projected = started + BIG_STUDY / ray_rate
    worker_cpu, plain_cpu = common.median(cpu['worker']), common.median(cpu['plain'])
    # On two idle cores: two workers, each at its CPU time per trial.
    idle_rate = WORKERS / worker_cpu
    common.print_table(
        ['figure', 'median', 'range over repeats'],
        [['Ray, 2 CPUs [trials/s]', f'{ray_rate:.2f}',
          common.spread(figures['Ray, 2 CPUs'], '.2f')],
         ['limit: plain loop, one core [trials/s]', f'{loop_rate:.2f}',
          common.spread(figures['plain loop, 1 core'], '.2f')],
         ['one trial in the plain loop [ms]', f'{1e3 / loop_rate:.1f}', ''],
         ['  of which set-up: plant + controller models (one-step run) [ms]',
          f'{1e3 * setup:.1f}', ''],
         ['CPU time per trial in a Ray worker, two at once [ms]', f'{1e3 * worker_cpu:.1f}',
          common.spread([1e3 * x for x in cpu['worker']], '.1f')],
         ['CPU time per trial in the plain loop [ms]', f'{1e3 * plain_cpu:.1f}',
          common.spread([1e3 * x for x in cpu['plain']], '.1f')],
         ['Ray start-up, local 2 CPUs, quiet (ray.init) [s]', f'{started:.2f}', ''],
         ['Ray shutdown [s]', f'{stopped:.2f}', ''],
         ['engine overhead per trial, one task per trial [ms]', f'{1e3 * one_task:.3f}', ''],
         *[[f'engine overhead per trial, 32 per task, a {size:,}-trial study [ms]',
            f'{1e3 * common.median(values):.3f}', common.spread([1e3 * x for x in values], '.3f')]
           for size, values in by_size.items()],
         *[[f'{BIG_STUDY:,}-trial study, {args.sample} of its trials {label} on Ray, 2 CPUs '
            '[trials/s]', f'{common.median(values):.2f}', common.spread(values, '.2f')]
           for label, values in samples.items()],
         *[[f'{BIG_STUDY:,}-trial study projected from {args.sample} trials {label} [s]',
            f'{started + BIG_STUDY / common.median(values):.0f}', '']
           for label, values in samples.items()],
         *[[f'plain loop, CPU time per trial of the big study, {label} [ms]',
            f'{1e3 * common.median(values):.1f}', common.spread([1e3 * x for x in values], '.1f')]
           for label, values in baseline.items()],
         [f'{BIG_STUDY:,}-trial study, projected: start-up + trials / rate [s]',
          f'{projected:.0f}', ''],
         [f'{BIG_STUDY:,}-trial study on two idle cores: start-up + trials x CPU per trial / 2 '
          '[s]', f'{started + BIG_STUDY / idle_rate:.0f}', ''],
         *([[f'{BIG_STUDY:,}-trial study, run in full [s]', f'{big:.0f}', '']]
           if big is not None else [])])
    common.ratio_line('Ray 2 CPUs / plain loop 1 core (trials/s)',
                      common.median(common.paired_ratios(figures['Ray, 2 CPUs'],
                                                         figures['plain loop, 1 core'])),
                      goal=GOAL, detail=f'wall clock, load average {os.getloadavg()[0]:.2f}')
    common.ratio_line('Ray 2 CPUs / plain loop 1 core on idle cores (trials/s)',
                      WORKERS * common.median(common.paired_ratios(cpu['plain'], cpu['worker'])),
                      goal=GOAL, detail='2 x plain CPU time / worker CPU time per trial')
    if baseline:
        common.ratio_line('plain loop, this tree / baseline (trials per CPU second)',
                          common.median(common.paired_ratios(baseline['baseline'],
                                                             baseline['this tree'])),
                          detail=f'{BASELINE_TRIALS} trials of the big study, {args.baseline}')
    sizes = list(by_size)
    common.ratio_line(f'engine overhead per trial, {sizes[-1]:,} / {sizes[0]:,} trials',
                      common.median(common.paired_ratios(by_size[sizes[-1]], by_size[sizes[0]])),
                      detail='1.0: no cost that grows with the study')
    if big is not None:
        common.goal_line(f'{BIG_STUDY:,}-trial study (run)', big, BIG_STUDY_LIMIT, 's')
    elif samples:
        common.goal_line(f'{BIG_STUDY:,}-trial study (projected from {args.sample} of its '
                         'trials at random)',
                         started + BIG_STUDY / common.median(samples['at random']),
                         BIG_STUDY_LIMIT, 's')
    else:
        common.goal_line(f'{BIG_STUDY:,}-trial study (projected)', projected, BIG_STUDY_LIMIT,
                         's')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
