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

Figures are bare :class:`matplotlib.figure.Figure` objects rendered by Agg (no pyplot, no
display), of fixed pixel sizes given below. Nothing here imports rclpy; the bag is read by
:func:`biped_control.bag_analysis.read_run`, imported only when a bag is reported.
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
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np
import yaml

from biped_control.config import (
    LEGS, N_LEG_JOINTS, BipedConfig, ConfigError, default_config_path, load_config,
    with_changes)
from biped_control.control import TERM_NAMES

# -- output files and figure sizes ---------------------------------------------------------
#: Resolution of every figure [dots per inch].
FIGURE_DPI = 100
#: (width, height) [px] of the run figures (figs. 8-12, tracking error) and the study figure.
FIGURE_SIZE_PX = (1400, 800)
#: (width, height) [px] of ``workspace.png`` (three planes side by side).
WORKSPACE_SIZE_PX = (1600, 550)

FIG08 = 'fig08_input_trajectory.png'
FIG09 = 'fig09_gravity_torque.png'
FIG10 = 'fig10_coriolis_centrifugal_torque.png'
FIG11 = 'fig11_total_torque.png'
FIG12 = 'fig12_actual_trajectory.png'
TRACKING_ERROR_FIGURE = 'tracking_error.png'
WORKSPACE_FIGURE = 'workspace.png'
STUDY_FIGURE = 'disturbance_study.png'
SUMMARY_FILE = 'summary.json'
REPORT_FILE = 'report.md'
#: Figures written from a bag, in report order.
RUN_FIGURES = (FIG08, FIG09, FIG10, FIG11, FIG12, TRACKING_ERROR_FIGURE)
#: Pixel size of every figure this module writes.
FIGURE_SIZES = {**{name: FIGURE_SIZE_PX for name in RUN_FIGURES},
                STUDY_FIGURE: FIGURE_SIZE_PX, WORKSPACE_FIGURE: WORKSPACE_SIZE_PX}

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
#: Errors below this [mrad] are drawn at it on the study figure's log axis (numerical zero).
_LOG_FLOOR_MRAD = 1e-4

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

_LEG_COLOURS = ('C0', 'C1', 'C2', 'C3', 'C4')
_DEG_PER_RAD = 180.0 / math.pi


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


def _new_figure(size_px: tuple[int, int] = FIGURE_SIZE_PX) -> Any:
    from matplotlib.figure import Figure

    # A bare Figure renders with Agg and leaves pyplot's global state and backend alone.
    return Figure(figsize=(size_px[0] / FIGURE_DPI, size_px[1] / FIGURE_DPI), dpi=FIGURE_DPI,
                  layout='constrained')


def save_figure(fig: Any, path: Path) -> Path:
    """Render `fig` to the PNG `path` atomically, at FIGURE_DPI (the size is the figure's)."""
    return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=FIGURE_DPI, format='png'))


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
def _leg_groups(names: Sequence[str]) -> list[tuple[str, list[int]]]:
    """(panel title, joint indices) per leg, from the `right_`/`left_` name prefixes."""
    groups = [(f'{leg} leg', [i for i, n in enumerate(names) if n.startswith(f'{leg}_')])
              for leg in LEGS]
    if sum(len(g) for _, g in groups) == len(names) and all(g for _, g in groups):
        return groups
    half = (len(names) + 1) // 2
    return [('joints 1..', list(range(half))), ('joints ..n', list(range(half, len(names))))]


def real_time_factor(run: Any) -> dict[str, Any]:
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


def terms_time_base(run: Any) -> tuple[np.ndarray, np.ndarray, str]:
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


def analyse_run(run: Any, config: BipedConfig) -> dict[str, Any]:
    """
    Tracking errors [rad], peak torques [N m], durations and real-time factor of a run.

    `run` is a :class:`biped_control.bag_analysis.RecordedRun`; `config` gives the names of
    the torque terms' joints and the torque limit.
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


def _leg_panels(fig: Any, names: Sequence[str], title: str) -> list[tuple[Any, list[int]]]:
    fig.suptitle(title, fontsize=15)
    groups = _leg_groups(names)
    axes = fig.subplots(1, len(groups), sharex=True, sharey=True, squeeze=False)[0]
    for ax, (panel, _) in zip(axes, groups):
        ax.set_title(panel, fontsize=13)
        ax.grid(True, color='0.88', linewidth=0.7)
        ax.tick_params(labelsize=11)
        ax.set_xlabel('time [s]', fontsize=12)
        ax.tick_params(labelleft=True)
    return [(ax, index) for ax, (_, index) in zip(axes, groups)]


def _plot_joint_lines(path: Path, t: np.ndarray, values: np.ndarray, names: Sequence[str],
                      title: str, ylabel: str, reference: np.ndarray | None = None,
                      limit: float | None = None, knots: Sequence[float] = ()) -> Path:
    """
    One panel per leg, one line per joint (values (N, n) against t (N,)); save `path`.

    `reference` (N, n) is drawn dashed over the lines; `limit` as dotted lines at +-limit;
    `knots` [s] (the plan's knot times) as faint vertical lines where inside the time span.
    """
    fig = _new_figure()
    # NaN/Inf (a run that went unstable) would break the axis limits; NaN leaves a gap.
    values = np.where(np.isfinite(values), values, np.nan)
    inside = [k for k in knots if t[0] < k < t[-1]]
    for ax, index in _leg_panels(fig, names, title):
        for colour, j in zip(_LEG_COLOURS * 2, index):
            label = names[j] if reference is None else f'{names[j]} measured'
            ax.plot(t, values[:, j], color=colour, linewidth=2.0, label=label)
            if reference is not None:
                ax.plot(t, reference[:, j], color='k', linewidth=1.0, linestyle=(0, (4, 3)),
                        label='desired' if j == index[-1] else None)
        if limit is not None:
            for sign in (1.0, -1.0):
                ax.axhline(sign * limit, color='0.35', linewidth=1.0, linestyle=':',
                           label='torque limit ±%g N·m' % limit if sign > 0 else None)
        for i, knot in enumerate(inside):
            ax.axvline(knot, color='0.55', linewidth=1.0, linestyle='-.',
                       label=None if i else 'plan knot')
        ax.set_ylabel(ylabel, fontsize=12)
        ax.legend(fontsize=10, loc='best', framealpha=0.85)
    return save_figure(fig, path)


def write_run_figures(run: Any, out: Path, config: BipedConfig) -> list[Path]:
    """Write figs. 8-12 and the tracking error figure of `run` into `out`; returns the paths."""
    names = list(run.state.names)
    t, q, q_ref = run.tracking()
    t_terms, terms, _ = terms_time_base(run)
    knots = () if run.plan_rows is None else [float(k) for k in np.asarray(run.plan_rows)[:, 0]]
    written = [
        _plot_joint_lines(out / FIG08, run.desired.t, run.desired.position * _DEG_PER_RAD,
                          run.desired.names,
                          'Fig. 8 — input trajectory: desired joint positions '
                          '(quintic sweep, eqs. 11–15)', 'desired joint position [deg]',
                          knots=knots)]
    for name, term, what in ((FIG09, 'gravity', 'Fig. 9 — gravity torque G(q)'),
                             (FIG10, 'coriolis_centrifugal',
                              'Fig. 10 — Coriolis and centrifugal torque h(q, q̇)')):
        k = TERM_NAMES.index(term)
        written.append(_plot_joint_lines(out / name, t_terms, terms[:, k], names,
                                         f'{what} computed by the controller',
                                         'torque [N·m]', knots=knots))
    total = terms[:, TERM_NAMES.index('total')]
    limit = config.controller.torque_limit
    written.append(_plot_joint_lines(
        out / FIG11, t_terms, total, names,
        'Fig. 11 — total applied joint torque τ = M(q)v + h + G (after saturation)',
        'torque [N·m]', limit=limit if np.max(np.abs(total)) > 0.5 * limit else None,
        knots=knots))
    written.append(_plot_joint_lines(
        out / FIG12, t, q * _DEG_PER_RAD, names,
        'Fig. 12 — actual joint trajectory: measured (solid) against desired (dashed)',
        'joint position [deg]', reference=q_ref * _DEG_PER_RAD, knots=knots))
    written.append(_plot_joint_lines(
        out / TRACKING_ERROR_FIGURE, t, 1e3 * (q_ref - q), names,
        'Tracking error e = q_desired − q_measured', 'tracking error [mrad]', knots=knots))
    return written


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
    from biped_control.workspace import plot_workspace, sample_workspace

    start = time.perf_counter()
    # The same joint samples for both legs: their clouds are exact mirror images.
    workspaces = {leg: sample_workspace(config.robot, leg, samples, rng=seed) for leg in LEGS}
    elapsed = time.perf_counter() - start
    write_atomic(out / WORKSPACE_FIGURE,
                 lambda tmp: plot_workspace(workspaces, tmp, size_px=WORKSPACE_SIZE_PX,
                                            dpi=FIGURE_DPI))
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

    Yields the list the warnings are appended to. Uses ``mujoco.set_mju_user_warning``; a
    MuJoCo without it runs the block in a temporary working directory instead.
    """
    import mujoco

    messages: list[str] = []
    setter = getattr(mujoco, 'set_mju_user_warning', None)
    getter = getattr(mujoco, 'get_mju_user_warning', None)
    if setter is None or getter is None:
        cwd = os.getcwd()
        with tempfile.TemporaryDirectory(prefix='biped_report_mujoco_') as scratch:
            os.chdir(scratch)
            try:
                yield messages
            finally:
                os.chdir(cwd)
        return
    previous = getter()
    setter(messages.append)
    try:
        yield messages
    finally:
        setter(previous)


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


def write_study_figure(study: Mapping[str, Any], path: Path) -> Path:
    """
    Draw grouped bars per scenario of the final and max |error| per joint [mrad], log axis.

    Errors below the axis floor (_LOG_FLOOR_MRAD, numerically zero) get no bar; their group
    is marked "all < floor" instead.
    """
    from matplotlib.patches import Patch

    names = study['joint_names']
    scenarios = study['scenarios']
    fig = _new_figure()
    fig.suptitle('Paper §VII–VIII measured: the sweep + %g s hold under a nonlinear '
                 'disturbance and controller model mismatch, PD against PID'
                 % study['hold_after_sweep_s'], fontsize=14)
    axes = fig.subplots(2, 1, sharex=True)
    n = len(names)
    two_legs = n == 2 * N_LEG_JOINTS
    width = 0.84 / n
    x = np.arange(len(scenarios))
    threshold = 1e3 * study['miss_threshold_rad']
    top = 10.0 ** math.ceil(math.log10(max(
        10.0 * threshold, 1e3 * max(max(s['max_rad']) for s in scenarios)) * 1.5))
    for ax, key, label in ((axes[0], 'final_rad', 'final |error| [mrad]\n(end of the hold)'),
                           (axes[1], 'max_rad', 'max |error| [mrad]\n(over the run)')):
        values = 1e3 * np.array([s[key] for s in scenarios])       # (scenarios, n) mrad
        for j in range(n):
            second_leg = two_legs and j >= N_LEG_JOINTS
            shown = np.where(values[:, j] >= _LOG_FLOOR_MRAD, values[:, j], np.nan)
            ax.bar(x - 0.42 + (j + 0.5) * width, shown, width * 0.9,
                   color=_LEG_COLOURS[j % N_LEG_JOINTS], hatch='///' if second_leg else None,
                   edgecolor='white', linewidth=0.0)
        for i in range(len(scenarios)):
            if np.all(values[i] < _LOG_FLOOR_MRAD):
                ax.text(x[i], _LOG_FLOOR_MRAD * 3, f'all joints\n< {_LOG_FLOOR_MRAD:g} mrad\n'
                        '(numerically 0)', ha='center', va='bottom', fontsize=10,
                        color='0.25')
        ax.set_yscale('log')
        ax.set_ylim(_LOG_FLOOR_MRAD, top)
        ax.axhline(threshold, color='k', linewidth=1.1, linestyle='--')
        ax.text(-0.45, threshold * 1.25, f'miss threshold {threshold:g} mrad', ha='left',
                va='bottom', fontsize=10)
        ax.set_ylabel(label, fontsize=12)
        ax.grid(True, axis='y', color='0.88', linewidth=0.7)
        ax.set_axisbelow(True)
        ax.tick_params(labelsize=11)
        ax.set_xlim(-0.5, len(scenarios) - 0.5)
        for boundary in np.arange(1.5, len(scenarios) - 1, 2.0):
            ax.axvline(boundary, color='0.6', linewidth=0.8)
    axes[1].set_xticks(x, [s['name'] for s in scenarios], fontsize=11)
    axes[1].set_xlabel('scenario (controller model, disturbance, control law)', fontsize=12)
    handles = [Patch(facecolor=_LEG_COLOURS[j % N_LEG_JOINTS],
                     hatch='///' if two_legs and j >= N_LEG_JOINTS else None,
                     edgecolor='white', label=names[j]) for j in range(n)]
    fig.legend(handles=handles, loc='outside right center', fontsize=10, frameon=False)
    return save_figure(fig, path)


# -- report.md ------------------------------------------------------------------------------
def _table(header: Sequence[str], rows: Sequence[Sequence[Any]],
           align: Sequence[str] | None = None) -> str:
    align = align or ['---'] + ['---:'] * (len(header) - 1)
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(align) + '|']
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _num(value: float | None, digits: int = 4) -> str:
    if value is None:
        return '–'
    if value == 0.0:
        return '0'
    if abs(value) < 1e-9:
        return f'{value:.1e}'
    return f'{value:.{digits}g}'


def _fixed(value: float, decimals: int = 4) -> str:
    if abs(value) < 0.5 * 10.0 ** -decimals:
        value = 0.0   # no '-0.0000'
    return f'{value:.{decimals}f}'


def _image(name: str, alt: str) -> str:
    return f'![{alt}]({name})'


def _worst(values: Sequence[float], names: Sequence[str]) -> tuple[str, float]:
    j = int(np.argmax(values))
    return names[j], float(values[j])


def _parameters_md(params: Mapping[str, Any]) -> str:
    rows = [
        ('link lengths l1..l5', ', '.join(_num(v) for v in params['link_lengths_m']), 'm'),
        ('link masses m1..m5', ', '.join(_num(v) for v in params['link_masses_kg']), 'kg'),
        ('link radius', _num(params['link_radius_m']), 'm'),
        ('gravity', _num(params['gravity_m_s2']), 'm/s²'),
        ('joint limits j1..j5', ', '.join(
            f'[{_num(lo)}, {_num(hi)}]' for lo, hi in zip(params['joint_lower_limits_deg'],
                                                          params['joint_upper_limits_deg'])),
         'deg'),
        ('natural frequency f_n', _num(params['natural_frequency_hz']), 'Hz'),
        ('damping ratio ζ', _num(params['damping_ratio']), '–'),
        ('K_p = ω_n²', _num(params['kp_1_s2']), '1/s²'),
        ('K_v = 2ζω_n', _num(params['kv_1_s']), '1/s'),
        ('integral gain K_i', _num(params['integral_gain_1_s3']), '1/s³'),
        ('torque limit', _num(params['torque_limit_Nm']), 'N·m'),
        ("controller model mass scale", _num(params['model_mass_scale']), '–'),
        ('plant mode', params['mode'], ''),
        ('timestep', _num(params['timestep_s']), 's'),
        ('real-time factor setting (realtime mode)', _num(params['real_time_factor_setting']),
         '–'),
        ('disturbance amplitude', ', '.join(_num(v) for v in
                                            params['disturbance_amplitude_Nm']), 'N·m'),
        ('sweep start j1..j5', ', '.join(_num(v) for v in params['sweep_start_deg']), 'deg'),
        ('sweep goal j1..j5', ', '.join(_num(v) for v in params['sweep_goal_deg']), 'deg'),
        ('sweep duration', _num(params['sweep_duration_s']), 's'),
    ]
    return _table(('parameter', 'value', 'unit'), rows, ('---', '---', '---'))


def _run_md(run: Mapping[str, Any]) -> list[str]:
    info = run['run_info']
    rtf = run['real_time_factor']
    # None stands for NaN/Inf in summary.json (a run that went unstable).
    joints = [{key: math.nan if value is None else value for key, value in j.items()}
              for j in run['tracking_error']['joints']]
    names = [j['name'] for j in joints]
    peaks = {term: {name: math.nan if value is None else value
                    for name, value in values.items()}
             for term, values in run['peak_torque_Nm'].items()}
    duration = run['sim_time_s']
    lines = ['## Recorded run (paper §VI, figs. 8–12)', '',
             f"Bag `{run['bag']}`: {run['matched_samples']} control steps matched by stamp, "
             f"sim time {_fixed(duration['start'], 3)}–{_fixed(duration['end'], 3)} s "
             f"({_num(duration['duration'])} s). Messages: "
             + ', '.join(f'{topic} {count}' for topic, count in run['message_counts'].items())
             + '.', '']
    facts = [('plant mode', f"{run['mode']['value']} — {run['mode']['source']}"),
             ('duration (sim time spanned by the matched stamps)',
              f"{_num(duration['duration'])} s"),
             ('real-time factor, measured from the bag', f"{_num(rtf['value'])} "
              f"({_num(rtf['sim_span_s'])} s sim in {_num(rtf['wall_span_s'])} s wall)")]
    if info is not None:
        for key in ('mode', 'real_time_factor', 'duration'):
            if key in info:
                facts.append((f'{key} stated by the caller ({run["run_info_file"]})',
                              str(info[key])))
        if run.get('overrides_applied'):
            facts.append(('parameter overrides applied', ', '.join(
                f'`{o}`' for o in run['overrides_applied'])))
        if run.get('overrides_ignored'):
            facts.append(('overrides that are no model/controller/plant parameter',
                          ', '.join(f'`{o}`' for o in run['overrides_ignored'])))
    lines += [_table(('fact', 'value'), facts, ('---', '---')), '',
              f"The real-time factor is computed from the bag itself: {rtf['method']}.", '']
    lines += ['### Tracking error and peak torques', '']
    header = ('joint', 'RMS error [mrad]', 'max error [mrad]', 'final error [mrad]',
              *(f'peak {t.replace("_", "/")} [N·m]' for t in TERM_NAMES))
    rows = [(j['name'], _num(1e3 * j['rms_rad']), _num(1e3 * j['max_rad']),
             _num(1e3 * j['final_rad']),
             *(_num(peaks[t][j['name']]) for t in TERM_NAMES)) for j in joints]
    lines += [_table(header, rows), '',
              'Error e = q_desired − q_measured (1 mrad = 0.0573°); peaks are max |τ| over '
              'every `torque_terms` message; "total" is the applied torque after saturation.',
              '']
    worst_joint, worst = _worst([j['max_rad'] for j in joints], names)
    worst_rms_joint, worst_rms = _worst([j['rms_rad'] for j in joints], names)
    gravity_joint, gravity_peak = _worst([peaks['gravity'][n] for n in names], names)
    coriolis_joint, coriolis_peak = _worst([peaks['coriolis_centrifugal'][n] for n in names],
                                           names)
    total_joint, total_peak = _worst([peaks['total'][n] for n in names], names)
    saturation = (f"the torque limit ({_num(run['torque_limit_Nm'])} N·m) was reached in "
                  f"{run['saturated_samples']} joint samples"
                  if run['saturated_samples'] else
                  f"the torque limit ({_num(run['torque_limit_Nm'])} N·m) was never reached")
    lines += [
        '**Claim (fig. 12): the actual trajectory follows the desired one.** Measured: the '
        f'largest tracking error of any joint is {_num(1e3 * worst)} mrad '
        f'({_num(worst * _DEG_PER_RAD)}°, {worst_joint}); the largest RMS error '
        f'{_num(1e3 * worst_rms)} mrad ({worst_rms_joint}).', '',
        '**Claim (figs. 9–11): gravity varies with the pose and Coriolis/centrifugal terms '
        'resist the motion, so the torque changes throughout.** Measured: the gravity torque '
        f'peaks at {_num(gravity_peak)} N·m ({gravity_joint}), the Coriolis/centrifugal torque '
        f'at {_num(coriolis_peak)} N·m ({coriolis_joint}), the total applied torque at '
        f'{_num(total_peak)} N·m ({total_joint}); {saturation}.', '',
        _image(FIG08, 'Fig. 8: desired joint positions'), '',
        _image(FIG09, 'Fig. 9: gravity torque'), '',
        _image(FIG10, 'Fig. 10: Coriolis and centrifugal torque'), '',
        _image(FIG11, 'Fig. 11: total torque'), '',
        _image(FIG12, 'Fig. 12: measured against desired joint positions'), '',
        _image(TRACKING_ERROR_FIGURE, 'tracking error'), '',
        f"Time axis of figs. 9–11: {run['torque_time_base']} (torque_terms carry no stamp).",
        '']
    return lines


def _static_md(static: Mapping[str, Any]) -> list[str]:
    names = static['joint_names']
    force = static['toe_force']
    poses = static['poses']
    lines = ['## Static joint torques to hold a pose', '',
             'Holding torque τ = G(q) − J_toe(q)ᵀ F: the torque each actuator applies to '
             'hold the pose still [N·m]. Toe force F: '
             f"{_num(force['value_N'])} N along +z of the {force['frame']} — {force['applied']}."
             ' Both legs take the same joint angles (mirror-image poses).', '']
    rows = [(p['name'], *(_num(v) for v in p['q_deg']),
             ', '.join(_fixed(1e3 * c, 1) for c in p['toe_position_m']['right']))
            for p in poses]
    lines += [_table(('pose', 'j1 hip pitch [deg]', 'j2 hip yaw [deg]', 'j3 hip roll [deg]',
                      'j4 knee [deg]', 'j5 ankle [deg]', 'right toe x, y, z [mm]'), rows), '']
    for key, caption in (('gravity_only_Nm', 'gravity only (F = 0)'),
                         ('with_toe_force_Nm', f"with F = {_num(force['value_N'])} N upward on "
                                               'each toe')):
        lines += [f'Holding torque [N·m], {caption}:', '']
        rows = [(name, *(_fixed(p[key][j]) for p in poses)) for j, name in enumerate(names)]
        lines += [_table(('joint', *(p['name'] for p in poses)), rows), '']
    gravity = np.array([p['gravity_only_Nm'] for p in poses])
    loaded = np.array([p['with_toe_force_Nm'] for p in poses])
    for label, values in (('gravity only', gravity), ('with the toe force', loaded)):
        pose_index, joint = np.unravel_index(np.argmax(np.abs(values)), values.shape)
        lines.append(f'Largest holding torque {label}: {_num(values[pose_index, joint])} N·m '
                     f"({names[joint]}, pose \u201c{poses[pose_index]['name']}\u201d).")
    lines.append('')
    return lines


def _workspace_md(workspace: Mapping[str, Any]) -> list[str]:
    lines = ['## Workspace of each leg (paper §II, DH workspace)', '',
             f"{workspace['samples_per_leg']:,} joint vectors per leg drawn uniformly within "
             f"the joint limits (seed {workspace['seed']}); toe positions in the "
             f"{workspace['frame']} frame.", '']
    rows = []
    for leg, box in workspace['bounding_box'].items():
        rows.append((leg, *(f'{_fixed(1e3 * lo, 1)} … {_fixed(1e3 * hi, 1)}'
                            for lo, hi in zip(box['min_m'], box['max_m'])),
                     ' × '.join(_fixed(1e3 * e, 1) for e in box['extent_m'])))
    lines += [_table(('leg', 'x [mm]', 'y [mm]', 'z [mm]', 'extent x × y × z [mm]'), rows),
              '', _image(workspace['figure'], 'toe workspace of each leg'), '']
    return lines


def _count_misses(values: Sequence[float], threshold: float) -> int:
    return int(np.sum(np.asarray(values) > threshold))


def _study_md(study: Mapping[str, Any]) -> list[str]:
    names = study['joint_names']
    scenarios = {s['name']: s for s in study['scenarios']}
    threshold = study['miss_threshold_rad']
    n = len(names)
    lines = ['## The discussion, measured (paper §VII–VIII)', '',
             f"The paper's sweep plus a {_num(study['hold_after_sweep_s'])} s hold, in the "
             f"in-process closed loop (same plant and law as the pipeline). Disturbance: "
             f"{study['disturbance']}. Model mismatch: the controller's link masses scaled, "
             'the plant keeps the true ones.', '']
    header = ('joint', *scenarios)
    for key, caption in (('final_rad', 'Final |error| [mrad] (end of the hold)'),
                         ('max_rad', 'Max |error| over the run [mrad]')):
        lines += [f'{caption}:', '']
        rows = [(name, *(_num(1e3 * s[key][j], 3) for s in scenarios.values()))
                for j, name in enumerate(names)]
        lines += [_table(header, rows), '']
    lines += [_image(study['figure'], 'final and max error per scenario'), '']

    def finals(name: str) -> list[float] | None:
        return scenarios[name]['final_rad'] if name in scenarios else None

    t_mrad = _num(1e3 * threshold)
    pd, pid = finals('disturbance, PD'), finals('disturbance, PID')
    if pd is not None and pid is not None:
        missed = _count_misses(pd, threshold)
        worst_joint, worst = _worst(pd, names)
        pid_missed = _count_misses(pid, threshold)
        lines.append(
            '**Claim: under a nonlinear disturbance some joints do not reach the desired '
            f'position with PD.** Measured: with PD, {missed} of {n} joints end more than '
            f'{t_mrad} mrad from their target under the disturbance (largest '
            f'{_num(1e3 * worst)} mrad, {worst_joint}).')
        pd_max = scenarios['disturbance, PD']['max_rad']
        pid_max = scenarios['disturbance, PID']['max_rad']
        lines += ['', '**Claim: the integral term of PID brings them back.** Measured: with PID '
                  f'{pid_missed} of {n} joints miss by more than {t_mrad} mrad; the largest '
                  f'final error is {_num(1e3 * max(pid))} mrad '
                  f'(PD: {_num(1e3 * max(pd))} mrad). While the sweep runs the integral acts '
                  f'only partly: the largest error during the run is '
                  f'{_num(1e3 * max(pid_max))} mrad with PID against '
                  f'{_num(1e3 * max(pd_max))} mrad with PD.', '']
    mismatch = []
    for label in ('masses x0.8', 'masses x1.2'):
        pd, pid = finals(f'{label}, PD'), finals(f'{label}, PID')
        if pd is not None and pid is not None:
            mismatch.append(f'controller {label}: PD leaves {_count_misses(pd, threshold)} of '
                            f'{n} joints beyond {t_mrad} mrad (largest {_num(1e3 * max(pd))} '
                            f'mrad), PID {_count_misses(pid, threshold)} (largest '
                            f'{_num(1e3 * max(pid))} mrad)')
    if mismatch:
        lines += ['**Model mismatch (the same claims with a wrong model).** Measured: '
                  + '; '.join(mismatch) + '.', '']
    exact = finals('exact model, PD')
    if exact is not None:
        lines += [f'With the exact model and no disturbance, PD ends within '
                  f'{_num(1e3 * max(exact))} mrad on every joint.', '']
    gain = study['gain_limit']
    ratio = gain['simulated_hz'] / gain['configured_hz']
    lines += [
        '### Gain limit', '',
        _table(('quantity', 'value'), [
            ('timestep (control and physics)', f"{_num(gain['timestep_s'] * 1e3)} ms "
                                               f"({_num(1 / gain['timestep_s'])} Hz)"),
            ('damping ratio ζ', _num(gain['damping_ratio'])),
            ('stability limit f_n, analytic (Jury test)', f"{_fixed(gain['analytic_hz'], 2)} Hz"),
            ('stability limit f_n, simulated (bisection)',
             f"{_fixed(gain['simulated_hz'], 2)} Hz"),
            ('configured f_n', f"{_num(gain['configured_hz'])} Hz"),
        ], ('---', '---:')), '',
        '**Claim: if the gain increases, the system becomes unstable, so the gain must stay '
        'within a limit.** Measured: the sampled loop at '
        f"{_num(1 / gain['timestep_s'])} Hz goes unstable above f_n = "
        f"{_fixed(gain['simulated_hz'], 1)} Hz (K_p = "
        f"{_num((2 * math.pi * gain['simulated_hz']) ** 2)} 1/s²) in simulation; the analytic "
        f"limit is {_fixed(gain['analytic_hz'], 1)} Hz (difference "
        f"{_num(abs(gain['simulated_hz'] - gain['analytic_hz']), 2)} Hz). The configured "
        f"f_n = {_num(gain['configured_hz'])} Hz is {_num(ratio, 3)}× below the limit.", '',
        f"Method: {gain['method']}. MuJoCo instability warnings of the unstable trial runs, "
        f"collected and not printed: {gain['mujoco_warnings']}.", '']
    return lines


def render_markdown(summary: Mapping[str, Any]) -> str:
    """Return the report.md text of a summary (as written to summary.json)."""
    lines = ['# biped_control report', '',
             'Reproduction of Bharadwaj & Prateek (2019), "Kinematics and Dynamics of Lower Body '
             'of Autonomous Humanoid Biped Robot": the recorded run (figs. 8–12), static '
             'holding torques, the workspace and the discussion measured. Every number is '
             f'in `{SUMMARY_FILE}` (SI units).', '',
             f"Generated {summary['generated']} from the parameters in "
             f"`{summary['params_file']}`.", '']
    if 'run' in summary:
        lines += _run_md(summary['run'])
    else:
        lines += ['## Recorded run (paper §VI, figs. 8–12)', '',
                  'Not in this report: run `biped_report BAG -o OUT` on a bag written by '
                  '`bag_recorder`.', '']
    lines += _static_md(summary['static_torques'])
    if 'workspace' in summary:
        lines += _workspace_md(summary['workspace'])
    else:
        lines += ['## Workspace of each leg', '', 'Not in this report: run '
                  '`biped_report --workspace -o OUT`.', '']
    if 'study' in summary:
        lines += _study_md(summary['study'])
    else:
        lines += ['## The discussion, measured (paper §VII–VIII)', '',
                  'Not in this report: run `biped_report --study -o OUT`.', '']
    lines += ['## Parameters', '', f"From `{summary['params_file']}`"
              + (' with the run\'s overrides' if summary.get('overrides_applied') else '')
              + '.', '', _parameters_md(summary['parameters']), '']
    return '\n'.join(lines)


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
        from biped_control.bag_analysis import read_run
        run = read_run(bag, progress=progress)
    info, info_path = load_run_info(bag, None if run_info is None else Path(run_info))
    if params_file is None and info is not None and info.get('params_file'):
        params_file = Path(info['params_file'])
        if not params_file.is_absolute() and info_path is not None:
            params_file = info_path.parent / params_file
    params_path = Path(params_file) if params_file is not None else default_config_path()
    config = load_config(params_path)
    overrides = list(info.get('overrides', [])) if info is not None else []
    if not isinstance(overrides, list):
        raise ReportError(f'{info_path}: "overrides" must be a list of NAME:=VALUE strings')
    config, applied, ignored = apply_overrides(config, overrides)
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
        mode_source = 'stated in the run info' if info and 'mode' in info else \
            'from the parameter file; a bag does not record parameters'
        section.update({
            'mode': {'value': (info or {}).get('mode', config.plant.mode),
                     'source': mode_source},
            'run_info': info, 'run_info_file': None if info_path is None else str(info_path),
            'overrides_applied': applied, 'overrides_ignored': ignored,
            'torque_limit_Nm': config.controller.torque_limit,
            'params_file': str(params_path),
        })
        log(f'writing figs. 8-12 of {bag} into {out}')
        for path in write_run_figures(run, out, config):
            figures[path.name] = list(FIGURE_SIZES[path.name])
        summary['run'] = section
    summary['static_torques'] = static_torques(config, toe_force)
    summary['static_torques']['params_file'] = str(params_path)
    if workspace:
        log(f'sampling the workspace ({workspace_samples:,} joint vectors per leg)')
        summary['workspace'] = write_workspace(config, out, workspace_samples, seed)
        summary['workspace']['params_file'] = str(params_path)
        figures[WORKSPACE_FIGURE] = list(WORKSPACE_SIZE_PX)
    if study:
        log('running the disturbance / mismatch / PID study and the gain search')
        section = run_discussion_study(config)
        section['params_file'] = str(params_path)
        write_study_figure(section, out / STUDY_FIGURE)
        figures[STUDY_FIGURE] = list(FIGURE_SIZE_PX)
        summary['study'] = section
    summary['figures'] = {name: figures[name] for name in sorted(figures)
                          if (out / name).is_file()}
    summary = _json_safe(summary)
    write_text_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2, ensure_ascii=False,
                                                     allow_nan=False) + '\n')
    write_text_atomic(out / REPORT_FILE, render_markdown(summary))
    return summary


__all__ = ['ConfigError', 'ReportError', 'build_report', 'render_markdown', 'static_torques',
           'analyse_run', 'write_run_figures', 'write_workspace', 'run_discussion_study',
           'write_study_figure', 'quiet_mujoco', 'write_atomic', 'FIGURE_SIZE_PX',
           'WORKSPACE_SIZE_PX', 'FIGURE_DPI', 'RUN_FIGURES', 'FIGURE_SIZES']
