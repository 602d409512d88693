"""
One trial of a study, run to one row of results: on the in-process loop or on the ROS pipeline.

Both engines reduce a run to the same figures (:func:`tracking_metrics`) from the same arrays:
the measured q, the reference q_ref the controller tracked at each state, and the torques that
were applied. The in-process engine is :func:`biped_sim.closed_loop.run_closed_loop` with
``terms=False`` (the motion without the four-term split, the same bit for bit). The pipeline
engine runs the real node set — planner, controller and plant as three processes in lockstep,
with a recorder — through ``biped_launch --record``, with a ``ROS_DOMAIN_ID`` of the trial's
own, and reads the bag back (:func:`biped_control.bag.analysis.read_run`), so a study can
check that the pipeline agrees with the in-process loop.

:func:`run_trial` adds what a study needs around one run: the wall time, a timeout and the
retries, and a failure recorded in the row instead of raised. A simulation that diverges
(:class:`biped_sim.divergence.PlantDiverged`, in process or the pipeline's plant) is a result,
not a failure: an unstable run, recorded once (not retried: it would diverge again) as a row
of status ``diverged``, ``stable`` false, with the plant's one line as its error.
"""

from __future__ import annotations

import contextlib
import fcntl
import functools
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
import traceback
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np
import yaml
from numpy.typing import ArrayLike

from biped_control.config import PlannerConfig, RobotDescription, read_parameter_file
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import Quintic
from biped_sim.divergence import DIVERGED, PlantDiverged
from biped_sim.study.spec import AXIS_SECTIONS, StudySpec, Trial, initial_error, trial_config

#: Section of the parameter file of each config section an axis sets.
_FILE_SECTIONS = {'controller': 'computed_torque_controller', 'plant': 'mujoco_plant'}
_LAUNCH_STOP = 15.0      # s for biped_launch to stop its nodes after a Ctrl-C
#: Time grids whose samples a sweep keeps (a study has one per timestep it runs).
_KEPT_GRIDS = 4


class TrialTimeout(Exception):
    """A trial ran longer than the study's timeout."""


@dataclass(frozen=True)
class EngineOptions:
    """How trials run here: the pipeline's domains, and where a trial may write files."""

    domain_base: int = 102       # first ROS_DOMAIN_ID of the pipeline trials
    domain_count: int = 20       # how many domains from domain_base they may use
    work_dir: str = ''           # scratch for the pipeline's bags ('' : the temp dir)


def tracking_metrics(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray, applied: np.ndarray,
                     joint_names: tuple[str, ...], settle_window: float,
                     settle_tolerance: float) -> dict[str, Any]:
    """
    Reduce one run to the figures of a row.

    `t` (N,) [s], `q`, `q_ref` (N, n) [rad] per state, `applied` (M, n) [N m] the torques
    applied during the run. Errors e = q_ref - q in mrad: worst over the joints of the final
    |e| and of the max |e|, the RMS of each joint; the peak |torque|. The run is stable when
    every value is finite and every joint has settled: its error varies by at most
    `settle_tolerance` [rad] peak to peak over the last `settle_window` [s].
    """
    err = q_ref - q
    finite = bool(np.all(np.isfinite(err)) and np.all(np.isfinite(applied)))
    with np.errstate(all='ignore'):
        final = np.abs(err[-1])
        peak = np.max(np.abs(err), axis=0)
        rms = np.sqrt(np.mean(err ** 2, axis=0))
        window = err[t >= t[-1] - settle_window - 1e-12]
        settled = np.ptp(window, axis=0) <= settle_tolerance
    row: dict[str, Any] = {
        'stable': finite and bool(np.all(settled)),
        'worst_final_mrad': 1e3 * float(np.max(final)),
        'worst_max_mrad': 1e3 * float(np.max(peak)),
    }
    row.update({f'rms_mrad_{name}': 1e3 * float(value) for name, value in zip(joint_names, rms)})
    row['peak_torque_Nm'] = float(np.max(np.abs(applied)))
    return {key: (value if not isinstance(value, float) or math.isfinite(value) else math.nan)
            for key, value in row.items()}


class SampledSweep:
    """
    The paper's sweep, its samples on a time grid kept: evaluated once per worker and grid.

    Every closed-loop trial of a study tracks the same sweep on the same grid (one per
    timestep): the first trial of a worker samples it, the later ones read the same arrays
    instead of evaluating the quintics at every step's time again. The kept arrays are
    read-only, as every run of the worker shares them.
    """

    def __init__(self, plan: Quintic) -> None:
        """Keep the samples of `plan` on each time grid it is sampled on."""
        self.plan = plan
        self._kept: dict[bytes, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the plan's (q, qd, qdd) at time(s) t [s]: kept for a 1-D grid of times."""
        if np.ndim(t) != 1:
            return self.plan.sample(t)
        key = np.asarray(t, dtype=float).tobytes()
        samples = self._kept.get(key)
        if samples is None:
            samples = self.plan.sample(t)
            for array in samples:
                array.flags.writeable = False
            if len(self._kept) == _KEPT_GRIDS:
                del self._kept[next(iter(self._kept))]
            self._kept[key] = samples
        return samples


@functools.lru_cache(maxsize=2)
def sampled_sweep(robot: RobotDescription, planner: PlannerConfig) -> SampledSweep:
    """Return this process's sampled paper sweep of `robot` and `planner` (one per pair)."""
    return SampledSweep(paper_sweep(robot, planner))


def initial_state(spec: StudySpec, trial: Trial, q0: np.ndarray) -> np.ndarray | None:
    """
    Return the trial's start configuration, or None to start on the plan.

    With an ``initial_error`` of r rad, every joint starts at q0 plus a uniform draw in
    [-r, r] from a generator of the trial's seed alone (the same offset for the same seed,
    whatever else the trial varies, as Drake's MonteCarloSimulation seeds each run).
    """
    radius = initial_error(trial)
    if radius == 0.0:
        return None
    rng = np.random.Generator(np.random.PCG64(trial.seed))
    return q0 + rng.uniform(-radius, radius, size=q0.shape)


def closed_loop_metrics(spec: StudySpec, trial: Trial, _options: EngineOptions) -> dict:
    """Run the trial on the in-process closed loop; return its figures."""
    from biped_sim.closed_loop import run_closed_loop
    from biped_sim.study.discussion import quiet_mujoco
    config = trial_config(spec.config, trial)
    sweep = sampled_sweep(config.robot, config.planner)
    start = initial_state(spec, trial, sweep.sample(0.0)[0])
    with quiet_mujoco(), np.errstate(all='ignore'):
        run = run_closed_loop(sweep, spec.duration, config=config, initial_q=start,
                              terms=False)
    # Row k's total is the command answering state k: the applied ones are all but the last.
    applied = run.terms[:-1, 3]
    return tracking_metrics(run.t, run.q, run.q_ref, applied, config.robot.joint_names,
                            spec.settle_window, spec.settle_tolerance)


@contextlib.contextmanager
def domain_lease(options: EngineOptions, wait: float) -> Iterator[int]:
    """
    Hold a ROS_DOMAIN_ID of this machine's range for one pipeline trial.

    Each domain of ``domain_base .. domain_base + domain_count - 1`` is a lock file in the
    temp dir (flock): trials side by side on one machine, whatever started them, never share
    a domain. Waits up to `wait` seconds for a free one.
    """
    deadline = time.monotonic() + wait
    lock_dir = Path(tempfile.gettempdir())
    while True:
        for domain in range(options.domain_base, options.domain_base + options.domain_count):
            handle = open(lock_dir / f'biped_study_domain_{domain}.lock', 'w')
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except OSError:
                handle.close()
                continue
            try:
                yield domain
            finally:
                handle.close()
            return
        if time.monotonic() > deadline:
            raise TrialTimeout(f'no free ROS_DOMAIN_ID in {options.domain_base}..'
                               f'{options.domain_base + options.domain_count - 1}')
        time.sleep(0.2)


def pipeline_parameters(spec: StudySpec, trial: Trial) -> dict[str, Any]:
    """Return the trial's parameter file: the study's, with the trial's values in it."""
    sections = read_parameter_file(spec.params_file)
    for name, value in trial.values:
        config = trial_config(spec.config, Trial(trial.index, ((name, value),), trial.seed))
        for section in AXIS_SECTIONS.get(name, ()):
            setting = getattr(getattr(config, section), name)
            node = _FILE_SECTIONS[section]
            sections.setdefault(node, {})[name] = \
                list(setting) if isinstance(setting, tuple) else setting
    return {name: {'ros__parameters': body} for name, body in sections.items()}


def pipeline_metrics(spec: StudySpec, trial: Trial, options: EngineOptions) -> dict:
    """
    Run the trial on the ROS pipeline (three nodes in lockstep, recorded); return its figures.

    ``biped_launch --params-file F --duration D --record BAG`` with the trial's parameter
    file, in a ROS_DOMAIN_ID of its own and with discovery on this machine only; the figures
    come from the bag's joint_states (q, and the applied torque as effort) and
    desired_joint_states (q_ref), matched by stamp.
    """
    from biped_control.bag.analysis import read_run
    if initial_error(trial) != 0.0:
        raise ValueError('initial_error: the pipeline starts on the plan')
    config = trial_config(spec.config, trial)
    scratch = Path(tempfile.mkdtemp(prefix=f'trial{trial.index}_', dir=options.work_dir or None))
    try:
        params = scratch / 'params.yaml'
        params.write_text(yaml.safe_dump(pipeline_parameters(spec, trial), sort_keys=False))
        bag = scratch / 'bag'
        with domain_lease(options, spec.timeout) as domain:
            env = dict(os.environ, ROS_DOMAIN_ID=str(domain),
                       ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
            _launch([sys.executable, '-m', 'biped_control.cli.launch', '--params-file',
                     str(params), '--duration', repr(spec.duration), '--record', str(bag),
                     '--quiet'], env)
        run = read_run(bag)
        t, q, q_ref = run.tracking()
        expected = int(round(spec.duration / config.plant.timestep)) + 1
        if len(t) != expected:
            raise RuntimeError(f'the bag holds {len(t)} answered states of {expected}')
        # A state's effort is the torque applied in the step that led to it.
        return tracking_metrics(t, q, q_ref, run.state.effort[1:], config.robot.joint_names,
                                spec.settle_window, spec.settle_tolerance)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def _launch(command: list[str], env: dict[str, str]) -> None:
    """Run biped_launch to its end; a failure raises with its last line. Never leaves it."""
    proc = subprocess.Popen(command, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, stdin=subprocess.DEVNULL)
    try:
        _, err = proc.communicate()
    finally:
        if proc.poll() is None:          # interrupted (a timeout): it stops its nodes
            proc.send_signal(signal.SIGINT)
            try:
                proc.communicate(timeout=_LAUNCH_STOP)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
    if proc.returncode != 0:
        lines = [line for line in err.splitlines() if line.strip()]
        diverged = next((line for line in lines if DIVERGED in line), None)
        if diverged is not None:     # the plant's one line, in the launcher's report
            raise PlantDiverged(diverged[diverged.index(DIVERGED):])
        raise RuntimeError(f'biped_launch exited {proc.returncode}: '
                           f"{lines[-1] if lines else 'no output'}")


#: The engines' trial functions: (spec, trial, options) -> figures.
ENGINE_FUNCTIONS: dict[str, Callable[[StudySpec, Trial, EngineOptions], dict]] = {
    'closed_loop': closed_loop_metrics,
    'pipeline': pipeline_metrics,
}


@contextlib.contextmanager
def _time_limit(seconds: float) -> Iterator[None]:
    """Raise TrialTimeout in this thread after `seconds` (SIGALRM; the main thread only)."""
    def expire(_signum: int, _frame: object) -> None:
        raise TrialTimeout(f'timed out after {seconds:g} s')

    try:
        previous = signal.signal(signal.SIGALRM, expire)
    except ValueError:        # not the main thread: no limit can be set here
        yield
        return
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, previous)


def describe_error(err: BaseException) -> str:
    """One line for a row: the exception's type and message, and where it was raised."""
    frames = traceback.extract_tb(err.__traceback__)
    where = f' ({Path(frames[-1].filename).name}:{frames[-1].lineno})' if frames else ''
    message = ' '.join(str(err).split())
    return f'{type(err).__name__}: {message}{where}'


def run_trial(spec: StudySpec, trial: Trial, options: EngineOptions,
              metrics: Callable[[StudySpec, Trial, EngineOptions], dict] | None = None) -> dict:
    """
    Run one trial to its row: figures, wall time, attempts; a failure is recorded, not raised.

    `metrics` defaults to the spec's engine. A trial that raises or outlives ``spec.timeout``
    is run again up to ``spec.max_retries`` times; after the last attempt its row has status
    ``failed`` and the error. A diverged simulation is not retried: its row has status
    ``diverged``, ``stable`` false and the plant's line. Ctrl-C is not caught.
    """
    metrics = metrics or ENGINE_FUNCTIONS[spec.engine]
    error = ''
    start = time.perf_counter()
    for attempt in range(1, spec.max_retries + 2):
        try:
            with _time_limit(spec.timeout):
                figures = metrics(spec, trial, options)
            return {**figures, 'status': 'ok', 'attempts': attempt, 'error': '',
                    'wall_s': time.perf_counter() - start}
        except PlantDiverged as err:
            return {'stable': False, 'status': 'diverged', 'attempts': attempt,
                    'error': str(err), 'wall_s': time.perf_counter() - start}
        except Exception as err:    # noqa: B902 - any failure of a trial is recorded
            error = describe_error(err)
    return {'status': 'failed', 'attempts': spec.max_retries + 1, 'error': error,
            'wall_s': time.perf_counter() - start}
