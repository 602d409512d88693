"""
biped_study end to end on a local Ray with 2 CPUs: rows, determinism, failures, resume, pipeline.

The studies are small (trials of 1-2 s of sim time) but go through everything a user's does:
`biped_study` as a process, Ray started by it, rows appended as batches finish. A trial's
figures are checked against run_closed_loop run directly with the same settings; the pipeline
engine (three ROS nodes in lockstep per trial, in domains 70..89) against the in-process
loop. Every process a test starts is ended, also when it fails, and Ray's are looked for.
"""

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from biped_control import load_config
from biped_control.config import with_changes
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.study.results import columns, read_table
from biped_sim.study.spec import load_spec
from biped_sim.study.trials import closed_loop_metrics

from helpers import REPO

#: The domains of this file's pipeline trials.
DOMAIN_BASE, DOMAIN_COUNT = 70, 20
SPEC = {
    'name': 'small',
    'axes': {'model_mass_scale': [0.9, 1.1], 'integral_gain': [0.0, 1.0e5],
             'natural_frequency_hz': {'low': 8.0, 'high': 15.0}, 'initial_error': [0.0, 0.002]},
    'samples': 2, 'seeds': 2, 'batch_size': 2,
}
#: The sweep of these studies [s] (the paper's takes 5 s); then the default 2 s hold.
SWEEP = 1.0
DURATION = SWEEP + 2.0
N_TRIALS = 32
TIMEOUT = 120   # s for one biped_study run


def _write_spec(directory: Path, data: dict, name: str = 'spec.yaml') -> Path:
    """Write a spec whose trials sweep in SWEEP s (a parameter file beside it)."""
    params = directory / 'short_sweep.yaml'
    text = (REPO / 'config' / 'biped.yaml').read_text()
    params.write_text(text.replace('sweep_duration: 5.0', f'sweep_duration: {SWEEP}'))
    path = directory / name
    path.write_text(yaml.safe_dump({'params_file': params.name, **data}, sort_keys=False))
    return path


def _leftovers(marker: str) -> list[int]:
    """Return the PIDs of the processes whose command line names `marker`."""
    found = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if marker in (entry / 'cmdline').read_bytes().decode(errors='replace'):
                    found.append(int(entry.name))
            except OSError:
                continue
    return found


def _end(proc: subprocess.Popen, out_dir: Path) -> None:
    """End a study process group and any of its Ray processes (by their PIDs)."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    for pid in _leftovers(str(out_dir)):
        try:
            os.kill(pid, signal.SIGKILL)
        except ProcessLookupError:
            pass


def _start(spec: Path, out_dir: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, '-m', 'biped_sim.cli.study', str(spec), '-o', str(out_dir),
         '--no-progress', '--domain-base', str(DOMAIN_BASE), '--domain-count',
         str(DOMAIN_COUNT), *args],
        cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        stdin=subprocess.DEVNULL, start_new_session=True)


def _study(spec: Path, out_dir: Path, *args: str) -> subprocess.CompletedProcess:
    """Run biped_study to its end (ended, with its Ray, if it overruns or the test fails)."""
    proc = _start(spec, out_dir, *args)
    try:
        out, err = proc.communicate(timeout=TIMEOUT)
    finally:
        _end(proc, out_dir)
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _lines_without_wall_time(path: Path) -> list[list[str]]:
    with open(path, newline='') as stream:
        lines = list(csv.reader(stream))
    wall = lines[0].index('wall_s')
    return [line[:wall] + line[wall + 1:] for line in lines]


@pytest.fixture(scope='module')
def studies(tmp_path_factory):
    """Run the small study with 1 and with 2 workers: (spec path, {workers: output dir})."""
    base = tmp_path_factory.mktemp('study')
    spec = _write_spec(base, SPEC)
    outputs = {}
    for workers in (1, 2):
        out = base / f'w{workers}'
        result = _study(spec, out, '--workers', str(workers))
        assert result.returncode == 0, result.stderr[-3000:]
        assert f'{N_TRIALS} trials (0 failed)' in result.stderr, result.stderr[-3000:]
        outputs[workers] = out
    return spec, outputs


def test_a_study_writes_one_row_per_trial_with_every_column(studies):
    spec_path, outputs = studies
    spec = load_spec(spec_path)
    rows = read_table(outputs[2] / 'results.csv', columns(spec))
    assert [row['trial'] for row in rows] == list(range(N_TRIALS))
    names = load_config().robot.joint_names
    for column in ('model_mass_scale', 'integral_gain', 'natural_frequency_hz', 'initial_error',
                   'seed', 'stable', 'worst_final_mrad', 'worst_max_mrad', 'peak_torque_Nm',
                   'wall_s', *(f'rms_mrad_{name}' for name in names)):
        assert all(row[column] is not None for row in rows), column
    assert all(row['status'] == 'ok' and row['stable'] and row['attempts'] == 1 for row in rows)
    for trial, row in zip(spec.trials, rows):
        assert (row['seed'], *(row[name] for name in spec.axis_names)) == \
            (trial.seed, *(value for _, value in trial.values))
    import pyarrow.parquet as pq
    table = pq.read_table(outputs[2] / 'results.parquet').to_pylist()
    assert len(table) == N_TRIALS
    assert table[5]['worst_max_mrad'] == rows[5]['worst_max_mrad']
    text = (outputs[2] / 'study.md').read_text()
    assert '### Best trials' in text and '### Worst trials' in text
    assert '### model_mass_scale' in text and 'ray' in text.lower()
    assert (outputs[2] / 'pd_vs_pid__model_mass_scale.png').stat().st_size > 0
    assert (outputs[2] / 'stability_boundary.png').stat().st_size > 0
    # Ray's logs are in the study's directory (copied there when it ran in a short temp dir).
    runs = json.loads((outputs[2] / 'study.json').read_text())['runs']
    logs = Path(runs[0]['logs'])
    assert logs.is_dir() and outputs[2] in logs.parents and list(logs.glob('raylet*'))
    assert not any(str(outputs[2]) in str(path) for path in Path('/tmp').glob('ray*/session_*'))


def test_the_table_is_the_same_bit_for_bit_whatever_the_number_of_workers(studies):
    _, outputs = studies
    one, two = (_lines_without_wall_time(outputs[w] / 'results.csv') for w in (1, 2))
    assert one == two
    assert len(one) == N_TRIALS + 1


def test_trial_figures_equal_run_closed_loop_run_directly(studies):
    spec_path, outputs = studies
    spec = load_spec(spec_path)
    rows = read_table(outputs[1] / 'results.csv', columns(spec))
    config = load_config(spec_path.parent / 'short_sweep.yaml')
    assert config.planner.sweep_duration == SWEEP
    sweep = paper_sweep(config.robot, config.planner)
    for index in (0, 13, 31):
        row = rows[index]
        controller = with_changes(config.controller, model_mass_scale=row['model_mass_scale'],
                                  integral_gain=row['integral_gain'],
                                  natural_frequency_hz=row['natural_frequency_hz'])
        q0 = sweep.sample(0.0)[0]
        if row['initial_error']:
            rng = np.random.Generator(np.random.PCG64(row['seed']))
            q0 = q0 + rng.uniform(-row['initial_error'], row['initial_error'], size=10)
        run = run_closed_loop(sweep, DURATION, config=config, controller=controller,
                              initial_q=q0)
        errors = run.joint_errors()
        assert row['worst_final_mrad'] == pytest.approx(1e3 * max(e.final for e in errors),
                                                        rel=1e-12, abs=1e-15)
        assert row['worst_max_mrad'] == pytest.approx(1e3 * max(e.max for e in errors),
                                                      rel=1e-12)
        for e in errors:
            assert row[f'rms_mrad_{e.name}'] == pytest.approx(1e3 * e.rms, rel=1e-12)
        # The torques applied in the run: every command but the one answering the last state.
        assert row['peak_torque_Nm'] == pytest.approx(np.max(np.abs(run.terms[:-1, 3])),
                                                      rel=1e-12)


def _failing_metrics(spec, trial, options):
    """Trial 1 raises, trial 2 outlives the timeout; the others run (the engine's input)."""
    if trial.index == 1:
        raise ValueError(f'deliberate failure of trial {trial.index}')
    if trial.index == 2:
        time.sleep(30)
    return closed_loop_metrics(spec, trial, options)


def test_a_trial_that_raises_or_times_out_is_retried_then_recorded_as_failed(tmp_path):
    from biped_sim.study.engine import ray_session, run_trials
    from biped_sim.study.results import finish_table
    from biped_sim.study.trials import EngineOptions
    spec = load_spec(_write_spec(tmp_path, {
        'axes': {'model_mass_scale': [0.9, 1.0, 1.1, 1.2]}, 'timeout': 2.0,
        'max_retries': 1, 'batch_size': 2}))
    out = tmp_path / 'out'
    out.mkdir()
    try:
        with ray_session(out, workers=2) as session:
            import ray
            ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
            counts = run_trials(spec, out, spec.trials, session, EngineOptions(),
                                metrics=_failing_metrics, progress=False)
    finally:
        for pid in _leftovers(str(out)):
            os.kill(pid, signal.SIGKILL)
    assert (counts.done, counts.failed) == (4, 2)
    rows = finish_table(out / 'results.csv', columns(spec))
    assert [row['status'] for row in rows] == ['ok', 'failed', 'failed', 'ok']
    assert rows[1]['attempts'] == 2 and rows[1]['error'].startswith(
        'ValueError: deliberate failure of trial 1 (test_study_engine.py:')
    assert rows[2]['attempts'] == 2 and rows[2]['error'].startswith(
        'TrialTimeout: timed out after 2 s')
    assert rows[1]['worst_final_mrad'] is None and rows[0]['worst_final_mrad'] is not None


def test_a_killed_study_keeps_its_rows_and_resume_runs_only_the_missing_ones(studies, tmp_path):
    spec_path, outputs = studies
    spec = _write_spec(tmp_path, {**SPEC, 'batch_size': 1})
    out = tmp_path / 'killed'
    proc = _start(spec, out, '--workers', '1')
    results = out / 'results.csv'
    try:
        deadline = time.monotonic() + TIMEOUT
        while time.monotonic() < deadline and proc.poll() is None:
            if results.exists() and len(results.read_text().splitlines()) > 6:
                break
            time.sleep(0.02)
        assert proc.poll() is None, 'the study ended before it could be killed'
        os.kill(proc.pid, signal.SIGKILL)       # the driver only: Ray must follow it
        proc.wait()
        deadline = time.monotonic() + 20
        while _leftovers(str(out)) and time.monotonic() < deadline:
            time.sleep(0.2)
        left = _leftovers(str(out))
    finally:
        _end(proc, out)
    assert not left, f'Ray processes outlived the killed study: {left}'
    kept = read_table(results)
    assert 5 <= len(kept) < N_TRIALS
    resumed = _study(spec, out, '--resume', '--workers', '2')
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    assert f'{N_TRIALS - len(kept)} of {N_TRIALS} trials' in resumed.stderr
    assert _lines_without_wall_time(results) == \
        _lines_without_wall_time(outputs[2] / 'results.csv')
    again = _study(spec, out, '--resume')
    assert again.returncode == 0 and 'trials on Ray' not in again.stderr, again.stderr


def test_a_finished_study_directory_is_not_overwritten_and_another_spec_cannot_resume(
        studies, tmp_path):
    spec_path, outputs = studies
    result = _study(spec_path, outputs[2])
    assert result.returncode == 2
    assert result.stderr.strip() == (f'biped_study: error: -o {outputs[2]}: already holds a '
                                     'study (--resume continues it)')
    other = _write_spec(tmp_path, {**SPEC, 'duration': 4.0})
    result = _study(other, outputs[2], '--resume')
    assert result.returncode == 2 and 'holds the results of another spec' in result.stderr


def test_a_bad_spec_is_one_line_and_exit_2(tmp_path):
    spec = _write_spec(tmp_path, {'axes': {'damping_ratio': [1.0, -2.0]}})
    result = _study(spec, tmp_path / 'out')
    assert result.returncode == 2
    assert result.stderr.strip() == \
        'biped_study: error: axes.damping_ratio[1]: must be > 0, got -2.0'
    assert not (tmp_path / 'out').exists()


def test_the_pipeline_engine_agrees_with_the_in_process_loop(tmp_path):
    data = {'name': 'pipeline', 'engine': 'pipeline',
            'axes': {'model_mass_scale': [0.9], 'integral_gain': [0.0, 1.0e5]}}
    spec_path = _write_spec(tmp_path, data)
    result = _study(spec_path, tmp_path / 'out', '--workers', '2')
    assert result.returncode == 0, result.stderr[-3000:]
    spec = load_spec(spec_path)
    rows = read_table(tmp_path / 'out' / 'results.csv', columns(spec))
    assert [row['status'] for row in rows] == ['ok', 'ok'], [row['error'] for row in rows]
    for trial, row in zip(spec.trials, rows):
        reference = closed_loop_metrics(spec, trial, None)
        for column, value in reference.items():
            if column == 'stable':
                assert row[column] == value
            elif column == 'peak_torque_Nm':
                assert math.isclose(row[column], value, rel_tol=0, abs_tol=1e-9), column
            else:      # mrad: to 1e-9 rad
                assert math.isclose(row[column], value, rel_tol=0, abs_tol=1e-6), column


def _listening(port: int) -> bool:
    """Tell whether something listens on the loopback at `port`."""
    import socket
    with socket.socket() as probe:
        return probe.connect_ex(('127.0.0.1', port)) == 0


def _free_port(low: int, high: int) -> int:
    """Return a TCP port in low..high that nothing on the loopback listens on now."""
    import random
    port = next((p for p in random.sample(range(low, high), 200) if not _listening(p)), None)
    assert port is not None, f'no free port in {low}..{high}'
    return port


def test_a_study_on_an_existing_cluster_by_address_gives_the_same_table(studies, tmp_path):
    spec_path, outputs = studies
    temp = Path(tempfile.mkdtemp(prefix='rc', dir='/tmp'))     # short: Unix socket paths
    # The driver joins by the GCS address (as `--address auto` does on a cluster's node);
    # `ray://` goes through the Ray Client proxy, which starts a server per client and took
    # longer than the client's 30 s connection timeout here once under load.
    gcs, client = _free_port(30000, 40000), _free_port(40000, 50000)
    env = dict(os.environ, RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER='0', RAY_USAGE_STATS_ENABLED='0')
    head = subprocess.Popen(
        [str(Path(sys.executable).parent / 'ray'), 'start', '--head', '--block',
         '--num-cpus', '2', '--node-ip-address', '127.0.0.1', '--port', str(gcs),
         '--ray-client-server-port', str(client), '--include-dashboard', 'false',
         '--temp-dir', str(temp), '--disable-usage-stats'],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
        stdin=subprocess.DEVNULL, start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while not (_listening(gcs) and _listening(client)) and time.monotonic() < deadline:
            assert head.poll() is None, 'ray start ended'
            time.sleep(0.5)
        result = _study(spec_path, tmp_path / 'out', '--address', f'127.0.0.1:{gcs}')
    finally:
        _end(head, temp)
        shutil.rmtree(temp, ignore_errors=True)
    assert result.returncode == 0, result.stderr[-3000:]
    assert f'on Ray 127.0.0.1:{gcs}, 2 CPUs' in result.stderr
    assert _lines_without_wall_time(tmp_path / 'out' / 'results.csv') == \
        _lines_without_wall_time(outputs[2] / 'results.csv')
