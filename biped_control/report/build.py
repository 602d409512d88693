"""
The paper's results from a recorded run, and the rest of them computed: figures and tables.

:func:`build_report` writes into one output folder:

- from a bag written by `bag_recorder` (section VI of the paper): ``fig08_input_trajectory.png``
  (desired joint positions), ``fig09_gravity_torque.png``,
  ``fig10_coriolis_centrifugal_torque.png``, ``fig11_total_torque.png`` (the `torque_terms`
  rows), ``fig12_actual_trajectory.png`` (measured against desired) and
  ``tracking_error.png``; per joint RMS / max / final tracking error, peak torque of each
  term, the run's parameters and its real-time factor;
- always: the static joint torques that hold a set of named poses, without and with a given
  toe force (the paper's "static forces on the joint to hold a particular position");
- with ``workspace=True``: ``workspace.png``, the toe workspace of each leg (section II) and
  its bounding box;
- with ``study=True``: the discussion (sections VII-VIII) measured: the sweep under a
  nonlinear disturbance and under controller model mismatch (masses x0.8, x1.2), with PD and
  PID (:func:`biped_sim.studies.run_study`), as tables and ``disturbance_study.png``, and
  the gain at which the sampled loop goes unstable (analytic and simulated);
- ``summary.json`` (every number, SI units) and ``report.md`` (the figures embedded with
  relative links, Markdown tables, one paragraph per paper claim derived from the numbers).

Sections not computed in a call are kept from the folder's previous ``summary.json``, so
``--workspace`` or ``--study`` alone adds to an existing report instead of replacing it.
Every file is written atomically (a temporary file renamed over the target), so a failure
midway leaves every file already written intact; the bag is read before anything is written.

This module computes the numbers and writes the files; the figures are drawn by
:mod:`biped_control.report.figures` and report.md is rendered from the summary by
:mod:`biped_control.report.markdown`, whose file names it re-exports. Nothing here imports
rclpy; the bag is read by :func:`biped_control.report.bag_analysis.read_run`, imported only when a
bag is reported.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import sys
import tempfile
import time
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, Sequence

import numpy as np
import yaml

from biped_control.config import LEGS, BipedConfig, default_config_path, load_config, with_changes
from biped_control.ros.topics import TERM_NAMES
from biped_control.report.figures import (
    FIG08, FIGURE_SIZES, RUN_FIGURES, STUDY_FIGURE, WORKSPACE_FIGURE, run_figures, save_figure,
    save_workspace_figure, study_figure)
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE, render_markdown
from biped_control.workspace import sample_workspace

if TYPE_CHECKING:
    from biped_control.report.bag_analysis import RecordedRun

# -- files ----------------------------------------------------------------------------------
#: Facts about a run that the bag cannot hold, written by its caller next to the bag:
#: ``{"mode", "real_time_factor", "duration", "params_file", "overrides": ["name:=value"]}``.
RUN_INFO_FILE = 'run.json'
#: Marks a summary.json written by this module (older or foreign files are not merged).
SUMMARY_SCHEMA = 'biped_report/1'

# -- analysis settings ----------------------------------------------------------------------
#: A joint "misses its target" when its final |error| exceeds this [rad] (1 mrad = 0.057 deg).
MISS_THRESHOLD = 1e-3
#: Default toe force of the static-torque table [N], upward (+z of the torso frame).
DEFAULT_TOE_FORCE = 50.0
#: Default number of joint samples per leg of the workspace.
DEFAULT_WORKSPACE_SAMPLES = 1_000_000

#: Named poses of the static-torque table: (name, joint angles per DH joint [deg], what it is).
#: Both legs take the same joint vector (mirror-image poses).
NAMED_POSES: tuple[tuple[str, tuple[float, ...], str], ...] = (
    ('zero (hanging)', (0.0, 0.0, 0.0, 0.0, 0.0), 'every joint at 0: the leg hangs straight'),
    ('hip pitch 45°', (45.0, 0.0, 0.0, 0.0, 0.0), 'hip pitch 45°, the rest at 0'),
    ('knee bent 90°', (0.0, 0.0, 0.0, 90.0, 0.0), 'knee 90°, the rest at 0'),
    ('stance (crouch)', (30.0, 0.0, 0.0, 60.0, -30.0),
     'hip pitch 30°, knee 60°, ankle −30°: the toe straight under the hip'),
    ('sweep start', (-45.0, -15.0, 0.0, 0.0, -20.0), "the sweep's start (eqs. 11–15 at t = 0)"),
    ('sweep goal', (45.0, 100.0, 45.0, 120.0, 40.0), "the sweep's goal (eqs. 11–15 at t = 5 s)"),
)


class ReportError(ValueError):
    """An input of the report other than the bag is unusable; the message says which."""


# -- writing --------------------------------------------------------------------------------
def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """
    Write `path` by calling ``write(tmp)`` on a temporary file beside it, then renaming it.

    A failure in `write` removes the temporary file and leaves any existing `path` as it was.
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding='utf-8'))


# -- parameters -----------------------------------------------------------------------------
def load_run_info(bag: Path | None, path: Path | None = None) -> tuple[dict | None, Path | None]:
    """
    Read the run's facts (RUN_INFO_FILE): `path` if given, else BAG/run.json, else beside BAG.

    Returns (info, the file read) or (None, None) when there is none; a file that is not a
    JSON object raises ReportError.
    """
    if path is None:
        candidates = [] if bag is None else [bag / RUN_INFO_FILE, bag.parent / RUN_INFO_FILE]
        path = next((c for c in candidates if c.is_file()), None)
        if path is None:
            return None, None
    try:
        info = json.loads(Path(path).read_text(encoding='utf-8'))
    except OSError as err:
        raise ReportError(f'{path}: cannot read the run info ({err.strerror})') from err
    except json.JSONDecodeError as err:
        raise ReportError(f'{path}: the run info is not valid JSON ({err})') from err
    if not isinstance(info, dict):
        raise ReportError(f'{path}: the run info must be a JSON object, got '
                          f'{type(info).__name__}')
    return info, Path(path)


def apply_overrides(config: BipedConfig, overrides: Sequence[str]
                    ) -> tuple[BipedConfig, list[str], list[str]]:
    """
    Apply ``name:=value`` overrides (as given to ``biped_launch -p``) to `config`.

    Each name is looked up in the robot description and every node's settings; values are
    parsed as YAML, like ROS does. Returns (config, applied, ignored): names that no section
    knows (e.g. ``end_time``) are ignored and listed. A bad value raises ConfigError.
    """
    sections = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    applied, ignored = [], []
    for override in overrides:
        name, sep, text = str(override).partition(':=')
        if not sep:
            raise ReportError(f'override {override!r}: expected NAME:=VALUE')
        value = yaml.safe_load(text)
        owners = [key for key, section in sections.items()
                  if name in {f.name for f in dataclasses.fields(section)}]
        if not owners:
            ignored.append(str(override))
            continue
        for key in owners:
            sections[key] = with_changes(sections[key], **{name: value})
        applied.append(str(override))
    return BipedConfig(**sections), applied, ignored


def parameters_summary(config: BipedConfig) -> dict[str, Any]:
    """Return the parameters a report states, units in the keys (SI; angles as named)."""
    robot, controller, plant, planner = (config.robot, config.controller, config.plant,
                                         config.planner)
    wn = 2.0 * math.pi * controller.natural_frequency_hz
    return {
        'link_lengths_m': list(robot.link_lengths),
        'link_masses_kg': list(robot.link_masses),
        'link_radius_m': robot.link_radius,
        'gravity_m_s2': robot.gravity,
        'joint_lower_limits_deg': list(robot.joint_lower_limits_deg),
        'joint_upper_limits_deg': list(robot.joint_upper_limits_deg),
        'natural_frequency_hz': controller.natural_frequency_hz,
        'damping_ratio': controller.damping_ratio,
        'kp_1_s2': wn ** 2,
        'kv_1_s': 2.0 * controller.damping_ratio * wn,
        'integral_gain_1_s3': controller.integral_gain,
        'integral_limit_rad_s': controller.integral_limit,
        'torque_limit_Nm': controller.torque_limit,
        'model_mass_scale': controller.model_mass_scale,
        'mode': plant.mode,
        'timestep_s': plant.timestep,
        'real_time_factor_setting': plant.real_time_factor,
        'disturbance_amplitude_Nm': list(plant.disturbance_amplitude),
        'plant_mass_scale': plant.plant_mass_scale,
        'sweep_start_deg': list(planner.sweep_start_deg),
        'sweep_goal_deg': list(planner.sweep_goal_deg),
        'sweep_duration_s': planner.sweep_duration,
    }


# -- the recorded run -----------------------------------------------------------------------
def real_time_factor(run: RecordedRun) -> dict[str, Any]:
    """
    Real-time factor measured from the bag: sim time span / receive (wall) time span.

    The sim span is that of the `desired_joint_states` stamps, the wall span that of the bag
    receive times of `torque_terms`; the controller publishes one of each per control step.
    """
    sim_span = float(run.desired.t[-1] - run.desired.t[0])
    wall_span = float(run.terms_receive_t[-1] - run.terms_receive_t[0])
    return {
        'sim_span_s': sim_span, 'wall_span_s': wall_span,
        'value': sim_span / wall_span if wall_span > 0.0 else None,
        'method': 'sim time spanned by the desired_joint_states stamps / wall time spanned '
                  'by the bag receive times of torque_terms (one of each per control step)',
    }


def terms_time_base(run: RecordedRun) -> tuple[np.ndarray, np.ndarray, str]:
    """
    Sim times (M',) [s] and torque terms (M', 4, n) to plot, and how the times were found.

    `torque_terms` has no stamp. The controller publishes one with every
    `desired_joint_states`, so when both counts agree (to 0.1 %) the k-th terms are put at the
    k-th desired stamp; otherwise their receive times are mapped linearly onto the sim span.
    """
    n_terms, n_desired = len(run.terms), len(run.desired.t)
    if abs(n_terms - n_desired) <= max(1, n_desired // 1000):
        n = min(n_terms, n_desired)
        return run.desired.t[:n], run.terms[:n], ('the k-th torque_terms at the k-th '
                                                  'desired_joint_states stamp')
    rtf = real_time_factor(run)['value'] or 1.0
    t = run.desired.t[0] + (run.terms_receive_t - run.terms_receive_t[0]) * rtf
    return t, run.terms, 'receive times mapped onto sim time (approximate: counts differ)'


def analyse_run(run: RecordedRun, config: BipedConfig) -> dict[str, Any]:
    """
    Tracking errors [rad], peak torques [N m], durations and real-time factor of a run.

    `run` is a :class:`biped_control.report.bag_analysis.RecordedRun`; `config` gives the torque
    limit that counts as saturated.
    """
    names = list(run.state.names)
    t, _, _ = run.tracking()
    joints = [{'name': name, 'rms_rad': rms, 'max_rad': peak, 'final_rad': final}
              for name, rms, peak, final in run.joint_errors()]
    peaks = np.max(np.abs(run.terms), axis=0)
    peak_torque = {term: dict(zip(names, map(float, peaks[k])))
                   for k, term in enumerate(TERM_NAMES)}
    limit = config.controller.torque_limit
    saturated = int(np.sum(np.abs(run.terms[:, TERM_NAMES.index('total')]) >= limit * (1 - 1e-12)))
    _, _, time_base = terms_time_base(run)
    return {
        'bag': str(run.path),
        'message_counts': dict(sorted(run.message_counts.items())),
        'matched_samples': int(len(t)),
        'sim_time_s': {'start': float(t[0]), 'end': float(t[-1]),
                       'duration': float(t[-1] - t[0])},
        'real_time_factor': real_time_factor(run),
        'tracking_error': {'definition': 'e = q_desired - q_measured, matched by header stamp',
                           'joints': joints},
        'peak_torque_Nm': peak_torque,
        'saturated_samples': saturated,
        'torque_time_base': time_base,
        'plan_knots': None if run.plan_rows is None else int(len(run.plan_rows)),
    }


# -- static torques -------------------------------------------------------------------------
def static_torques(config: BipedConfig, toe_force: float = DEFAULT_TOE_FORCE
                   ) -> dict[str, Any]:
    """
    Joint torques [N m] that hold each of NAMED_POSES, without and with a toe force.

    The force is `toe_force` [N] along +z of the torso frame (up: the ground pushing) on each
    toe, at the origin of DH frame 5. The holding torque is ``G(q) - J_toe^T F``
    (:meth:`biped_control.robot.Robot.static_torques`).
    """
    from biped_control.robot import Robot

    robot = Robot(config.robot)
    force = np.array([0.0, 0.0, float(toe_force)])
    poses = []
    for name, degrees, description in NAMED_POSES:
        leg_q = np.radians(degrees)
        q = np.tile(leg_q, 2)
        poses.append({
            'name': name, 'description': description, 'q_deg': list(degrees),
            'toe_position_m': {leg: robot.fk(leg_q, leg)[:3, 3].tolist() for leg in LEGS},
            'gravity_only_Nm': robot.gravity(q).tolist(),
            'with_toe_force_Nm': robot.static_torques(q, {leg: force for leg in LEGS}).tolist(),
        })
    return {
        'joint_names': list(config.robot.joint_names),
        'toe_force': {'value_N': float(toe_force), 'vector_N': force.tolist(),
                      'frame': 'torso (x forward, y left, z up)',
                      'applied': 'on each toe (origin of DH frame 5), by the environment: '
                                 'positive = upward, the ground pushing'},
        'definition': 'joint torques the actuators apply to hold the pose still: '
                      'tau = G(q) - J_toe(q)^T F',
        'poses': poses,
    }


# -- workspace ------------------------------------------------------------------------------
def write_workspace(config: BipedConfig, out: Path, samples: int = DEFAULT_WORKSPACE_SAMPLES,
                    seed: int = 0) -> dict[str, Any]:
    """Sample both legs' toe workspaces, write WORKSPACE_FIGURE and return the bounding boxes."""
    start = time.perf_counter()
    # The same joint samples for both legs: their clouds are exact mirror images.
    workspaces = {leg: sample_workspace(config.robot, leg, samples, rng=seed) for leg in LEGS}
    elapsed = time.perf_counter() - start
    write_atomic(out / WORKSPACE_FIGURE, partial(save_workspace_figure, workspaces))
    boxes = {}
    for leg, workspace in workspaces.items():
        low, high = workspace.bounding_box
        boxes[leg] = {'min_m': low.tolist(), 'max_m': high.tolist(),
                      'extent_m': workspace.extent.tolist(), 'hip_m': workspace.hip.tolist()}
    return {'frame': 'torso (x forward, y left, z up)', 'samples_per_leg': int(samples),
            'seed': int(seed), 'sampling_s': elapsed, 'bounding_box': boxes,
            'figure': WORKSPACE_FIGURE}


# -- the discussion, measured ---------------------------------------------------------------
@contextlib.contextmanager
def quiet_mujoco() -> Iterator[list[str]]:
    """
    Collect MuJoCo's warnings instead of printing them and writing MUJOCO_LOG.TXT.

    Yields the list the warnings are appended to, through ``mujoco.set_mju_user_warning``
    (as the plant node does); the previous handler is restored on exit.
    """
    import mujoco

    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def run_discussion_study(config: BipedConfig) -> dict[str, Any]:
    """
    Run the disturbance / mismatch / PID study and find the gain limit; numbers in SI.

    Per scenario of :data:`biped_sim.studies.SCENARIOS` the final and max |tracking error|
    [rad] per joint; the analytic (Jury's test) and simulated (bisection) natural frequency
    [Hz] at which the sampled loop goes unstable.
    """
    from biped_sim import studies

    start = time.perf_counter()
    with quiet_mujoco() as warnings, np.errstate(all='ignore'):
        results = studies.run_study(config)
        study_s = time.perf_counter() - start
        timestep, zeta = config.plant.timestep, config.controller.damping_ratio
        analytic = studies.analytic_gain_limit_hz(timestep, zeta)
        gain_start = time.perf_counter()
        simulated = studies.find_gain_limit_hz(config)
        gain_s = time.perf_counter() - gain_start
    scenarios = []
    for result in results:
        scenario = result.scenario
        scenarios.append({
            'name': scenario.name, 'mass_scale': scenario.mass_scale,
            'disturbance_Nm': scenario.disturbance, 'integral_gain_1_s3': scenario.integral_gain,
            'law': 'PID' if scenario.integral_gain > 0.0 else 'PD',
            'final_rad': result.final.tolist(), 'max_rad': result.max.tolist(),
            'duration_s': float(result.run.t[-1] - result.run.t[0]),
        })
    return {
        'joint_names': list(config.robot.joint_names),
        'disturbance': 'tau_d = amplitude * (1 + 0.5 sin q) on every joint, applied by the '
                       'plant on top of the command',
        'hold_after_sweep_s': studies.STUDY_HOLD,
        'miss_threshold_rad': MISS_THRESHOLD,
        'scenarios': scenarios,
        'gain_limit': {
            'timestep_s': timestep, 'damping_ratio': zeta,
            'analytic_hz': analytic, 'simulated_hz': simulated,
            'configured_hz': config.controller.natural_frequency_hz,
            'method': 'analytic: Jury test of the sampled exact-model error dynamics; '
                      'simulated: bisection of the closed loop rejecting a 1 mrad offset',
            'mujoco_warnings': len(warnings),
        },
        'run_s': {'study': study_s, 'gain_search': gain_s},
        'figure': STUDY_FIGURE,
    }


# -- the whole report -----------------------------------------------------------------------
def _previous_summary(out: Path) -> dict[str, Any]:
    path = out / SUMMARY_FILE
    try:
        previous = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        return {}
    return previous if isinstance(previous, dict) and \
        previous.get('schema') == SUMMARY_SCHEMA else {}


def _json_safe(value: Any) -> Any:
    """Copy of `value` with NaN and Inf replaced by None, so that the file is strict JSON."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(item) for item in value]
    return value


def _log_default(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def _parameters(params_file: str | Path | None, info: dict | None, info_path: Path | None
                ) -> tuple[Path, BipedConfig, list[str], list[str]]:
    """
    Find the parameter file and load it with the run info's ``overrides`` applied.

    The file is `params_file` if given, else the run info's ``params_file`` (relative to the
    run info's folder), else the package config. Returns (the file, the configuration, the
    overrides applied, the overrides ignored); raises ReportError or ConfigError.
    """
    if params_file is None and info is not None and info.get('params_file'):
        params_file = Path(info['params_file'])
        if not params_file.is_absolute() and info_path is not None:
            params_file = info_path.parent / params_file
    params_path = Path(params_file) if params_file is not None else default_config_path()
    config = load_config(params_path)
    overrides = info.get('overrides', []) if info is not None else []
    if not isinstance(overrides, list):
        raise ReportError(f'{info_path}: "overrides" must be a list of NAME:=VALUE strings')
    config, applied, ignored = apply_overrides(config, overrides)
    return params_path, config, applied, ignored


def build_report(out: str | Path, *, bag: str | Path | None = None,
                 params_file: str | Path | None = None, run_info: str | Path | None = None,
                 workspace: bool = False, study: bool = False,
                 toe_force: float = DEFAULT_TOE_FORCE,
                 workspace_samples: int = DEFAULT_WORKSPACE_SAMPLES, seed: int = 0,
                 progress: bool = False,
                 log: Callable[[str], None] = _log_default) -> dict[str, Any]:
    """
    Write the report into `out` (created if missing) and return its summary.

    `bag` is read first (BagError if unusable, before anything is written). The parameters
    come from `params_file`, else the run info's ``params_file``, else the package config,
    with the run info's ``overrides`` applied. Sections not computed now (no bag, no
    `workspace`, no `study`) are kept from the folder's previous summary.json.
    Raises BagError, ReportError, ConfigError or OSError.
    """
    out = Path(out)
    bag = None if bag is None else Path(bag)
    run = None
    if bag is not None:
        if not bag.exists():
            raise ReportError(f'{bag}: no such bag directory')
        from biped_control.report.bag_analysis import read_run
        run = read_run(bag, progress=progress)
    info, info_path = load_run_info(bag, None if run_info is None else Path(run_info))
    params_path, config, applied, ignored = _parameters(params_file, info, info_path)
    if out.exists() and not out.is_dir():
        raise ReportError(f'{out}: exists and is not a directory')
    out.mkdir(parents=True, exist_ok=True)

    summary = _previous_summary(out)
    summary.update({
        'schema': SUMMARY_SCHEMA,
        'generated': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'params_file': str(params_path),
        'overrides_applied': applied,
        'parameters': parameters_summary(config),
    })
    figures = dict(summary.get('figures', {}))
    if run is not None:
        section = analyse_run(run, config)
        mode_stated = info is not None and 'mode' in info
        section.update({
            'mode': {'value': info['mode'] if mode_stated else config.plant.mode,
                     'source': 'stated in the run info' if mode_stated else
                               'from the parameter file; a bag does not record parameters'},
            'run_info': info, 'run_info_file': None if info_path is None else str(info_path),
            'overrides_applied': applied, 'overrides_ignored': ignored,
            'torque_limit_Nm': config.controller.torque_limit,
            'params_file': str(params_path),
        })
        log(f'writing figs. 8-12 of {bag} into {out}')
        t_terms, terms, _ = terms_time_base(run)
        for name, fig in run_figures(run, t_terms, terms, config.controller.torque_limit):
            write_atomic(out / name, partial(save_figure, fig))
            figures[name] = list(FIGURE_SIZES[name])
        summary['run'] = section
    summary['static_torques'] = static_torques(config, toe_force)
    summary['static_torques']['params_file'] = str(params_path)
    if workspace:
        log(f'sampling the workspace ({workspace_samples:,} joint vectors per leg)')
        summary['workspace'] = write_workspace(config, out, workspace_samples, seed)
        summary['workspace']['params_file'] = str(params_path)
        figures[WORKSPACE_FIGURE] = list(FIGURE_SIZES[WORKSPACE_FIGURE])
    if study:
        log('running the disturbance / mismatch / PID study and the gain search')
        section = run_discussion_study(config)
        section['params_file'] = str(params_path)
        write_atomic(out / STUDY_FIGURE, partial(save_figure, study_figure(section)))
        figures[STUDY_FIGURE] = list(FIGURE_SIZES[STUDY_FIGURE])
        summary['study'] = section
    summary['figures'] = {name: figures[name] for name in sorted(figures)
                          if (out / name).is_file()}
    summary = _json_safe(summary)
    write_text_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2, ensure_ascii=False,
                                                     allow_nan=False) + '\n')
    write_text_atomic(out / REPORT_FILE, render_markdown(summary))
    return summary


__all__ = ['ReportError', 'build_report', 'static_torques', 'analyse_run', 'write_workspace',
           'run_discussion_study', 'quiet_mujoco', 'write_atomic',
           # The names of the files build_report writes (defined where they are made).
           'FIG08', 'RUN_FIGURES', 'WORKSPACE_FIGURE', 'STUDY_FIGURE', 'FIGURE_SIZES',
           'SUMMARY_FILE', 'REPORT_FILE']
