"""
Run a study's trials on Ray: locally on this machine's cores, or on a cluster by address.

Without an address Ray starts here, quietly: no dashboard, no usage statistics, every server
bound to the loopback address, ``num_cpus`` = the workers asked for, its logs under the
study's directory (``ray/``; a deep directory would exceed the 107-byte limit of a Unix socket
path, so Ray then runs in a short temp dir and its logs are copied to ``ray_logs/`` at the
end). With an address (``auto``, ``ray://host:10001``, ``host:6379``) it joins that cluster,
whose workers must have this package installed.

Trials go out in batches (several trials per Ray task: a task costs about a millisecond, a
trial a tenth of a second, and a worker builds its models once per trial anyway), each task
asking for one CPU. Rows come back as each batch finishes and are appended to results.csv at
once, with a progress bar of trials done, failed and the ETA. A trial that raises or times
out is retried inside its task (:func:`biped_sim.study.trials.run_trial`); a task whose
worker dies is retried by Ray (``max_retries``), then its trials are run one task each, and a
trial that still cannot run is recorded as failed with Ray's error. The study never stops for
a trial.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import shutil
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

from tqdm import tqdm

from biped_sim.study.results import RESULTS_CSV, ResultsWriter, columns, read_table
from biped_sim.study.spec import StudySpec, Trial
from biped_sim.study.trials import EngineOptions, describe_error, run_trial

#: Longest temp dir Ray gets: its session dir and socket names add about 65 bytes, and a Unix
#: socket path holds at most 107.
_MAX_TEMP_DIR = 40
#: Batches per worker the auto batch size aims at (enough to balance uneven trials).
_BATCHES_PER_WORKER = 4
_MAX_BATCH = 32
#: Ray retries of a task whose worker died (not of a trial that raised: it retries itself).
_TASK_RETRIES = 2

Metrics = Callable[[StudySpec, Trial, EngineOptions], dict]


@dataclass(frozen=True)
class RaySession:
    """Where the study's Ray runs: its CPUs, its address and where its logs go."""

    cpus: int
    address: str
    log_dir: str            # where Ray's logs are
    start_s: float          # wall time of ray.init [s]


@dataclass
class StudyProgress:
    """Counts of a study run: trials run now, failed now, and the time they took."""

    done: int = 0
    failed: int = 0
    wall_s: float = 0.0


def _temp_dir(out_dir: Path) -> tuple[Path, bool]:
    """Ray's temp dir: ``out_dir/ray`` when short enough, else a new short one; is it inside."""
    inside = (out_dir / 'ray').resolve()
    if len(str(inside)) <= _MAX_TEMP_DIR:
        inside.mkdir(parents=True, exist_ok=True)
        return inside, True
    return Path(tempfile.mkdtemp(prefix='ray', dir='/tmp')), False


@contextlib.contextmanager
def ray_session(out_dir: Path, address: str | None = None,
                workers: int | None = None) -> Iterator[RaySession]:
    """
    Start Ray here (or join the cluster at `address`) for the block; shut it down after.

    `workers`: the CPUs of a local Ray (default: this machine's cores). Ray's environment is
    set before it is imported (usage statistics off; locally, loopback addresses only).
    """
    os.environ.setdefault('RAY_USAGE_STATS_ENABLED', '0')
    local = address is None
    if local or address.split(':')[0] in ('127.0.0.1', 'localhost'):
        # Ray binds its servers to the node's address; this makes the node 127.0.0.1 (its
        # setting for single-machine Ray), so nothing listens beyond this machine (and a
        # driver joins a cluster on this machine's loopback address there).
        os.environ['RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER'] = '0'
    if not local and 'RAY_AUTH_MODE' not in os.environ and (
            'RAY_AUTH_TOKEN' in os.environ or (Path.home() / '.ray' / 'auth_token').exists()):
        # A cluster started by `ray start` asks for its token (Ray's default); a client sends
        # the one it has only when told to.
        os.environ['RAY_AUTH_MODE'] = 'token'
    import ray
    start = time.perf_counter()
    temp, inside = (None, True)
    if local:
        temp, inside = _temp_dir(out_dir)
        ray.init(num_cpus=workers or os.cpu_count(), include_dashboard=False,
                 _temp_dir=str(temp), log_to_driver=False, logging_level='error')
    else:
        ray.init(address=address, log_to_driver=False, logging_level='error')
    started = time.perf_counter() - start
    if local:
        session_dir = Path(ray._private.worker._global_node.get_session_dir_path())
        log_dir = str(session_dir / 'logs' if inside else out_dir / 'ray_logs')
    else:       # a client of a remote cluster has no node of its own here
        log_dir = "the cluster's nodes (their Ray temp dir, e.g. /tmp/ray/session_latest/logs)"
    try:
        cpus = int(ray.cluster_resources().get('CPU', 1))
        yield RaySession(cpus=cpus, address=address or 'local', log_dir=log_dir,
                         start_s=started)
    finally:
        ray.shutdown()
        if local and not inside:
            shutil.copytree(session_dir / 'logs', log_dir, dirs_exist_ok=True)
            shutil.rmtree(temp, ignore_errors=True)


def run_batch(spec: StudySpec, trials: Sequence[Trial], options: EngineOptions,
              metrics: Metrics | None) -> list[dict[str, Any]]:
    """Run trials one after another (a Ray task's body); return their rows."""
    return [{'trial': trial.index, **dict(trial.values), 'seed': trial.seed,
             **run_trial(spec, trial, options, metrics)} for trial in trials]


def batch_size(spec: StudySpec, pending: int, workers: int) -> int:
    """Trials per task: the spec's, else about four tasks per worker, at most 32."""
    if spec.engine == 'pipeline':
        return 1
    if spec.batch_size:
        return spec.batch_size
    return max(1, min(_MAX_BATCH, pending // (workers * _BATCHES_PER_WORKER)))


def task_spec(spec: StudySpec) -> StudySpec:
    """
    Return the spec as a task gets it: without its list of trials (each task has its own).

    Every task deserializes the spec it is given, and the list is most of it: sent whole, a
    task of a 10,000-trial study would rebuild 10,000 trials to run its 32, a cost per task
    that grows with the study.
    """
    return dataclasses.replace(spec, trials=())


def pending_trials(spec: StudySpec, results: Path) -> list[Trial]:
    """Return the trials without a row in `results` (all when it does not exist)."""
    if not results.exists():
        return list(spec.trials)
    done = {row['trial'] for row in read_table(results, columns(spec))}
    return [trial for trial in spec.trials if trial.index not in done]


def _failed_row(trial: Trial, error: str) -> dict[str, Any]:
    return {'trial': trial.index, **dict(trial.values), 'seed': trial.seed,
            'status': 'failed', 'attempts': _TASK_RETRIES + 1, 'error': error}


def run_trials(spec: StudySpec, out_dir: Path, trials: Sequence[Trial], session: RaySession,
               options: EngineOptions, *, workers: int | None = None,
               metrics: Metrics | None = None, progress: bool = True) -> StudyProgress:
    """
    Run `trials` on the Ray of `session`; append each row to ``out_dir/results.csv``.

    `workers` bounds the tasks in flight (default: the session's CPUs). Returns the counts.
    """
    import ray
    from ray.exceptions import RayError
    workers = workers or session.cpus
    size = batch_size(spec, len(trials), workers)
    task = ray.remote(num_cpus=1, max_retries=_TASK_RETRIES)(run_batch)
    spec_ref = ray.put(task_spec(spec))
    queue = [list(trials[k:k + size]) for k in range(0, len(trials), size)]
    queue.reverse()                    # pop() from the end: trials go out in order
    in_flight: dict[Any, list[Trial]] = {}
    counts = StudyProgress()
    start = time.perf_counter()
    total = len(spec.trials)
    writer = ResultsWriter(out_dir / RESULTS_CSV, columns(spec))
    bar = tqdm(total=total, initial=total - len(trials), unit='trial', file=sys.stderr,
               disable=not progress, dynamic_ncols=True)
    try:
        while queue or in_flight:
            while queue and len(in_flight) < 2 * workers:
                batch = queue.pop()
                in_flight[task.remote(spec_ref, batch, options, metrics)] = batch
            ready, _ = ray.wait(list(in_flight), num_returns=1)
            batch = in_flight.pop(ready[0])
            try:
                rows = ray.get(ready[0])
            except RayError as err:
                if len(batch) > 1:       # run them one by one: find the trial that kills
                    queue.extend([trial] for trial in reversed(batch))
                    continue
                rows = [_failed_row(batch[0], describe_error(err))]
            writer.write(rows)
            counts.done += len(rows)
            counts.failed += sum(row['status'] == 'failed' for row in rows)
            bar.update(len(rows))
            bar.set_postfix(failed=counts.failed, refresh=False)
    finally:
        bar.close()
        writer.close()
        counts.wall_s = time.perf_counter() - start
    return counts
