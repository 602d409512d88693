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
import functools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence, TYPE_CHECKING

import common

if TYPE_CHECKING:   # the study's modules load only after the arguments are parsed
    from biped_sim.study.engine import RaySession
    from biped_sim.study.spec import StudySpec, Trial
    from biped_sim.study.trials import EngineOptions

GOAL = 1.8                   # Ray on 2 CPUs over one core's plain loop, trials/s
WORKERS = 2
_RAY = 'Ray, 2 CPUs'          # the candidate's label
_LOOP = 'plain loop, 1 core'  # the limit's label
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


@dataclasses.dataclass(frozen=True)
class _Study:
    """The trials the benchmark times, and how often."""

    spec: StudySpec              # paper_grid
    big_spec: StudySpec          # the 10,000-trial study
    trials: list[Trial]          # the timed trials of `spec`
    options: EngineOptions
    repeats: int


@dataclasses.dataclass
class _Runs:
    """Runs of the study engine on one Ray session, each into a fresh output directory."""

    study: _Study
    session: RaySession
    scratch: Path
    count: int = 0

    def time(self, spec: StudySpec, trials: Sequence[Trial], **extra: Any) -> float:
        """Return the time [s] of one run of `trials` of `spec` on Ray (`extra`: run_trials)."""
        from biped_sim.study.engine import run_trials
        self.count += 1
        out = self.scratch / f'run{self.count}'
        out.mkdir()
        return common.time_once(lambda: run_trials(
            spec, out, trials, self.session, self.study.options, workers=WORKERS,
            progress=False, **extra))


@dataclasses.dataclass(frozen=True)
class _Results:
    """Every figure of the benchmark: times [s], rates [trials/s], per repeat where listed."""

    started: float                    # Ray start-up
    stopped: float                    # Ray shutdown
    rates: dict[str, list[float]]     # {_RAY, _LOOP: trials/s}
    one_task: float                   # engine overhead per trial, one task per trial
    by_size: dict[int, list[float]]   # {study size: engine overhead per trial}
    cpu: dict[str, list[float]]       # {'worker', 'plain': CPU time per trial}
    samples: dict[str, list[float]]   # {how drawn: trials/s of the big study's sample}
    big: float | None                 # the big study run in full
    baseline: dict[str, list[float]]  # {'baseline', 'this tree': CPU time per trial}
    setup: float                      # one trial's set-up

    @property
    def projected(self) -> float:
        """The big study's time [s] projected from Ray's start-up and rate."""
        return self.started + BIG_STUDY / common.median(self.rates[_RAY])


def _parse_arguments(argv: list[str] | None) -> argparse.Namespace:
    """Parse the command line; time on the wall clock (the candidate works on two cores)."""
    args = common.parse_args(__doc__.strip().splitlines()[0], _add_arguments, argv)
    common.set_clock('wall')
    return args


def _load_study(args: argparse.Namespace) -> _Study:
    """Load the study and draw its timed trials; print what is timed."""
    from biped_sim.study.engine import batch_size
    from biped_sim.study.spec import load_spec
    from biped_sim.study.trials import EngineOptions
    spec = load_spec(SPEC)
    big_spec = load_spec(SPEC, {'axes': BIG_AXES})
    assert len(big_spec.trials) == BIG_STUDY
    # At random: every k-th trial of an even k would be PD only (the grid alternates PD, PID).
    trials = random_sample(spec.trials, args.trials or (24 if args.quick else 120))
    study = _Study(spec, big_spec, trials, EngineOptions(),
                   args.repeats or (1 if args.quick else 3))
    print(f'trials: {len(trials)} of {SPEC.name} ({spec.duration:g} s of sim time each, '
          f'batches of {batch_size(spec, len(trials), WORKERS)}); {study.repeats} interleaved '
          'repeats, medians')
    return study


def _ray_start_and_stop(scratch: Path) -> tuple[float, float]:
    """Return the time [s] of starting a local 2-CPU Ray and of shutting it down."""
    from biped_sim.study.engine import ray_session
    start = time.perf_counter()
    with ray_session(scratch / 'ray_start', workers=WORKERS):
        started = time.perf_counter() - start
        stop = time.perf_counter()
    return started, time.perf_counter() - stop


def _rates(runs: _Runs) -> dict[str, list[float]]:
    """Return the trials per second on Ray and in a plain loop here, interleaved."""
    from biped_sim.study.trials import run_trial
    study = runs.study
    spec, trials = study.spec, study.trials

    def plain_loop() -> float:
        return len(trials) / common.time_once(
            lambda: [run_trial(spec, trial, study.options) for trial in trials])
    return common.interleave({_RAY: lambda: len(trials) / runs.time(spec, trials),
                              _LOOP: plain_loop}, study.repeats)


def _one_task_overhead(runs: _Runs) -> float:
    """Return the engine's cost per trial [s] of trials that do nothing, one task each."""
    from biped_sim.study.spec import Trial
    spec = runs.study.spec
    empty_trials = [Trial(k, spec.trials[0].values, 0) for k in range(EMPTY_TRIALS)]
    empty = dataclasses.replace(spec, trials=tuple(empty_trials), batch_size=1)
    return runs.time(empty, empty_trials, metrics=_no_work) / EMPTY_TRIALS


def _overhead_by_size(runs: _Runs, sizes: Sequence[int]) -> dict[int, list[float]]:
    """Return the engine's cost per trial [s], 32 per task, against the study's size."""
    big_spec = runs.study.big_spec
    # A study of each size (its spec holds them all) of trials that do nothing.
    sized = {size: dataclasses.replace(big_spec, trials=big_spec.trials[:size], batch_size=32)
             for size in sizes}
    return common.interleave(
        {size: functools.partial(_overhead_per_trial, runs, spec)
         for size, spec in sized.items()}, runs.study.repeats)


def _overhead_per_trial(runs: _Runs, sized: StudySpec) -> float:
    """Return the engine's cost per trial [s] of one run of all trials of `sized`, empty."""
    return runs.time(sized, sized.trials, metrics=_no_work) / len(sized.trials)


def _cpu_times(study: _Study) -> dict[str, list[float]]:
    """
    Return the CPU time per trial [s] in a Ray worker (two at once) and in this process.

    That is the engine's cost where wall time also counts other processes holding the cores.
    """
    import ray
    measure = ray.remote(num_cpus=1)(_cpu_per_trial)
    spec, trials = study.spec, study.trials
    half = len(trials) // 2
    return common.interleave({
        'worker': lambda: common.median(ray.get(
            [measure.remote(spec, trials[:half]), measure.remote(spec, trials[half:])])),
        'plain': lambda: _cpu_per_trial(spec, trials[:half])}, study.repeats, warmup=0)


def _sample_rates(runs: _Runs, count: int) -> dict[str, list[float]]:
    """Return the trials per second on Ray of `count` of the big study's trials, two draws."""
    big_spec = runs.study.big_spec
    # The same count of the big study's trials: at random, and every 10th (PD).
    chosen = {'at random': random_sample(big_spec.trials, count),
              'every 10th (all PD)': list(big_spec.trials[::10][:count])}
    return common.interleave(
        {label: functools.partial(_rate_of, runs, picked) for label, picked in chosen.items()},
        runs.study.repeats, warmup=0)


def _rate_of(runs: _Runs, picked: Sequence[Trial]) -> float:
    """Return the trials per second of one run of `picked` of the big study on Ray."""
    return len(picked) / runs.time(runs.study.big_spec, picked)


def _baseline_cpu(study: _Study, source: Path) -> dict[str, list[float]]:
    """Return the CPU time per trial [s] of the big study's trials in tree `source` and here."""
    picked = random_sample(study.big_spec.trials, BASELINE_TRIALS, seed=1)
    return common.interleave(
        {'baseline': lambda: _plain_loop_in(source.resolve(), picked),
         'this tree': lambda: _plain_loop_in(Path(common.REPO), picked)}, study.repeats,
        warmup=0)


def _setup_time(study: _Study) -> float:
    """Return the time [s] of one trial's set-up: a one-step run (plant, controller models)."""
    from biped_control.scenarios import paper_sweep
    from biped_sim.closed_loop import run_closed_loop
    from biped_sim.study.trials import trial_config
    config = trial_config(study.spec.config, study.trials[0])
    sweep = paper_sweep(config.robot, config.planner)
    return common.median(common.time_once(
        lambda: run_closed_loop(sweep, config.plant.timestep, config=config, terms=False))
        for _ in range(5))


def _measure(args: argparse.Namespace, study: _Study) -> _Results:
    """Take every figure, in a scratch directory removed after."""
    from biped_sim.study.engine import ray_session
    scratch = Path(tempfile.mkdtemp(prefix='bench_study'))
    try:
        started, stopped = _ray_start_and_stop(scratch)
        with ray_session(scratch / 'study', workers=WORKERS) as session:
            runs = _Runs(study, session, scratch)
            rates = _rates(runs)
            one_task = _one_task_overhead(runs)
            by_size = _overhead_by_size(runs, QUICK_SIZES if args.quick else SIZES)
            cpu = _cpu_times(study)
            samples = _sample_rates(runs, args.sample) if args.sample else {}
            big = (runs.time(study.big_spec, study.big_spec.trials) if args.ten_thousand
                   else None)
        baseline = {} if args.baseline is None else _baseline_cpu(study, args.baseline)
        setup = _setup_time(study)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    return _Results(started, stopped, rates, one_task, by_size, cpu, samples, big, baseline,
                    setup)


def _trial_rows(results: _Results) -> list[list[str]]:
    """Return the table's rows of the trials' rates, costs and CPU times, and Ray's own."""
    rates, cpu = results.rates, results.cpu
    loop_rate = common.median(rates[_LOOP])
    return [
        ['Ray, 2 CPUs [trials/s]', f'{common.median(rates[_RAY]):.2f}',
         common.spread(rates[_RAY], '.2f')],
        ['limit: plain loop, one core [trials/s]', f'{loop_rate:.2f}',
         common.spread(rates[_LOOP], '.2f')],
        ['one trial in the plain loop [ms]', f'{1e3 / loop_rate:.1f}', ''],
        ['  of which set-up: plant + controller models (one-step run) [ms]',
         f'{1e3 * results.setup:.1f}', ''],
        ['CPU time per trial in a Ray worker, two at once [ms]',
         f'{1e3 * common.median(cpu["worker"]):.1f}',
         common.spread([1e3 * x for x in cpu['worker']], '.1f')],
        ['CPU time per trial in the plain loop [ms]', f'{1e3 * common.median(cpu["plain"]):.1f}',
         common.spread([1e3 * x for x in cpu['plain']], '.1f')],
        ['Ray start-up, local 2 CPUs, quiet (ray.init) [s]', f'{results.started:.2f}', ''],
        ['Ray shutdown [s]', f'{results.stopped:.2f}', ''],
        ['engine overhead per trial, one task per trial [ms]',
         f'{1e3 * results.one_task:.3f}', ''],
        *[[f'engine overhead per trial, 32 per task, a {size:,}-trial study [ms]',
           f'{1e3 * common.median(values):.3f}', common.spread([1e3 * x for x in values], '.3f')]
          for size, values in results.by_size.items()]]


def _big_study_rows(results: _Results, args: argparse.Namespace) -> list[list[str]]:
    """Return the table's rows of the 10,000-trial study and of the baseline tree."""
    samples = results.samples
    # On two idle cores: two workers, each at its CPU time per trial.
    idle_rate = WORKERS / common.median(results.cpu['worker'])
    return [
        *[[f'{BIG_STUDY:,}-trial study, {args.sample} of its trials {label} on Ray, 2 CPUs '
           '[trials/s]', f'{common.median(values):.2f}', common.spread(values, '.2f')]
          for label, values in samples.items()],
        *[[f'{BIG_STUDY:,}-trial study projected from {args.sample} trials {label} [s]',
           f'{results.started + BIG_STUDY / common.median(values):.0f}', '']
          for label, values in samples.items()],
        *[[f'plain loop, CPU time per trial of the big study, {label} [ms]',
           f'{1e3 * common.median(values):.1f}', common.spread([1e3 * x for x in values], '.1f')]
          for label, values in results.baseline.items()],
        [f'{BIG_STUDY:,}-trial study, projected: start-up + trials / rate [s]',
         f'{results.projected:.0f}', ''],
        [f'{BIG_STUDY:,}-trial study on two idle cores: start-up + trials x CPU per trial / 2 '
         '[s]', f'{results.started + BIG_STUDY / idle_rate:.0f}', ''],
        *([[f'{BIG_STUDY:,}-trial study, run in full [s]', f'{results.big:.0f}', '']]
          if results.big is not None else [])]


def _print_ratios(results: _Results, args: argparse.Namespace) -> None:
    """Print the ratio lines: Ray over the plain loop, the baseline, the overhead's growth."""
    rates, cpu, baseline, by_size = results.rates, results.cpu, results.baseline, results.by_size
    common.ratio_line('Ray 2 CPUs / plain loop 1 core (trials/s)',
                      common.median(common.paired_ratios(rates[_RAY], rates[_LOOP])),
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


def _print_goal(results: _Results, args: argparse.Namespace) -> None:
    """Print the 10,000-trial study against its limit: run, projected from a sample, or not."""
    if results.big is not None:
        common.goal_line(f'{BIG_STUDY:,}-trial study (run)', results.big, BIG_STUDY_LIMIT, 's')
    elif results.samples:
        common.goal_line(f'{BIG_STUDY:,}-trial study (projected from {args.sample} of its '
                         'trials at random)',
                         results.started + BIG_STUDY / common.median(results.samples['at random']),
                         BIG_STUDY_LIMIT, 's')
    else:
        common.goal_line(f'{BIG_STUDY:,}-trial study (projected)', results.projected,
                         BIG_STUDY_LIMIT, 's')


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 9 and print its figures and ratio."""
    args = _parse_arguments(argv)
    common.print_header('Benchmark 9: parameter studies on Ray (biped_study)', args)
    os.environ['RAY_USAGE_STATS_ENABLED'] = '0'
    results = _measure(args, _load_study(args))
    common.print_table(['figure', 'median', 'range over repeats'],
                       _trial_rows(results) + _big_study_rows(results, args))
    _print_ratios(results, args)
    _print_goal(results, args)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
