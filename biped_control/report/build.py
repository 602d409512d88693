"""
The paper's results from a recorded run, and the rest of them computed: figures and tables.

:func:`build_report` writes into one output folder:

- from a bag written by `bag_recorder` (section VI of the paper): ``fig08_input_trajectory.png``
  (desired joint positions), ``fig09_gravity_torque.png``,
  ``fig10_coriolis_centrifugal_torque.png``, ``fig11_total_torque.png`` (the `torque_terms`
  rows), ``fig12_actual_trajectory.png`` (measured against desired) and
  ``tracking_error.png``, and ``inertial_torque.png`` (the inertial row M(q)v); per joint
  RMS / max / final tracking error, peak torque of each term, the run's parameters, its
  real-time factor and the plant's outages (holds, passive dynamics, late commands: from
  its `diagnostics` in the bag, :mod:`.outages`), marked on the tracking figures, which then
  say over which steps they were computed;
- always: the static joint torques that hold a set of named poses, without and with a given
  toe force (:mod:`.static_torques`), ``frames.png``, both legs with their DH frames
  (:mod:`.frames_figure`), and Table 2's joint ranges, human and robot, against the
  configured limits with the side effects of their reconciliation (:mod:`.joint_ranges`);
- with ``workspace=True``: ``workspace.png``, the toe workspace of each leg (section II) and
  its bounding box (:mod:`.workspace_section`);
- given a ``study`` section: the discussion (sections VII-VIII) measured, as tables and
  ``disturbance_study.png``; given a ``gain_rule`` section: the paper's gain rule measured,
  ``gain_rule.png`` (error against f / f_n). Both run the simulator, which this package does not
  import: the caller computes the section (:func:`biped_sim.study.discussion.run_discussion_study`)
  with the configuration :func:`read_inputs` loaded, and the report renders and merges it;
- with ``animation=True`` (a bag only): ``motion.html``, the run replayed in 3-D in a browser
  (:mod:`.motion_html`); given a ``video`` writer: what it writes from the same frames, e.g.
  ``motion.mp4`` and ``robot.png`` rendered by MuJoCo (:func:`biped_sim.render.write_motion_media`,
  simulation-side, passed in by the caller like the study);
- ``summary.json`` (every number, SI units) and ``report.md`` (the figures embedded with
  relative links, Markdown tables, one paragraph per paper claim derived from the numbers).

Sections not computed in a call are kept from the folder's previous ``summary.json``, so
``--workspace`` or ``--study`` alone adds to an existing report instead of replacing it.
Every file is written atomically (:mod:`.files`), so a failure midway leaves every file
already written intact; :func:`read_inputs` reads the bag before anything is written.

This module computes the run's numbers and puts the report together; the figures are drawn
by :mod:`.figures` and report.md is rendered from the summary by :mod:`.markdown`. Nothing
here imports rclpy; the bag is read by :func:`biped_control.bag.analysis.read_run`,
imported only when a bag is reported.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Mapping, Sequence

import numpy as np

from biped_control.any_robot.description import UrdfError, UrdfRobot, parse_urdf
from biped_control.config import BipedConfig
from biped_control.report.errors import ReportError
from biped_control.report.figures import (
    FIGURE_SIZES, GAIN_RULE_FIGURE, STUDY_FIGURE, WORKSPACE_FIGURE, gain_rule_figure,
    run_figures, save_figure, study_figure)
from biped_control.report.files import write_atomic, write_text_atomic
from biped_control.report.frames_figure import FRAMES_FIGURE, FRAMES_SIZE_PX, save_frames_figure
from biped_control.report.joint_ranges import joint_ranges
from biped_control.report.motion_frames import (
    DEFAULT_FPS, HOLD, MOVE, MotionFrames, MotionPlots, frame_times, sample_motion,
    sample_plots, states_shown)
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE, render_markdown
from biped_control.report.outages import outage_section, tracking_scope, unanswered_spans
from biped_control.report.parameters import load_parameters, parameters_summary
from biped_control.report.run_info import read_run_info
from biped_control.report.static_torques import DEFAULT_TOE_FORCE, static_torques
from biped_control.report.workspace_section import DEFAULT_WORKSPACE_SAMPLES, write_workspace
from biped_control.contracts.topics import TERM_NAMES

if TYPE_CHECKING:
    from biped_control.bag.analysis import RecordedRun

#: Writes a replay's video files: ``video(out, frames, config)`` returns its section; for a
#: robot from its URDF ``video(out, frames, robot)``.
VideoWriter = Callable[[Path, MotionFrames, 'BipedConfig | UrdfRobot'], Mapping[str, Any]]

#: Marks a summary.json written by this module (older or foreign files are not merged).
SUMMARY_SCHEMA = 'biped_report/1'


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


def analyse_run(run: RecordedRun, config: BipedConfig,
                robot: UrdfRobot | None = None) -> dict[str, Any]:
    """
    Tracking errors [rad], peak torques [N m], durations and real-time factor of a run.

    `run` is a :class:`biped_control.bag.analysis.RecordedRun`; `config` gives the torque
    limit that counts as saturated, or `robot` (a robot from its URDF) each joint's effort
    limit.
    """
    names = list(run.state.names)
    t, _, _ = run.tracking()
    joints = [{'name': name, 'rms_rad': rms, 'max_rad': peak, 'final_rad': final}
              for name, rms, peak, final in run.joint_errors()]
    peaks = np.max(np.abs(run.terms), axis=0)
    peak_torque = {term: dict(zip(names, map(float, peaks[k])))
                   for k, term in enumerate(TERM_NAMES)}
    limit = (config.controller.torque_limit if robot is None
             else np.array([joint.effort for joint in robot.joints]))
    saturated = int(np.sum(np.abs(run.terms[:, TERM_NAMES.index('total')]) >= limit * (1 - 1e-12)))
    _, _, time_base = terms_time_base(run)
    outages = outage_section(run.status)
    unanswered = unanswered_spans(run.state.t, run.desired.t)
    return {
        'bag': str(run.path),
        'message_counts': dict(sorted(run.message_counts.items())),
        'matched_samples': int(len(t)),
        'recorded_states': int(len(run.state.t)),
        'outages': outages,
        'unanswered_states': unanswered,
        'tracking_scope': tracking_scope(outages, int(len(t)), int(len(run.state.t)),
                                         float(t[0]), float(t[-1]), unanswered),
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


def motion_frames(run: RecordedRun, config: BipedConfig, fps: float = DEFAULT_FPS) -> MotionFrames:
    """Return the replay frames of `run` at `fps`: its `joint_states` by stamp, in joint order."""
    names = list(run.state.names)
    missing = [name for name in config.robot.joint_names if name not in names]
    if missing:
        raise ReportError(f"{run.path}: joint_states lack the joints {', '.join(missing)}")
    order = [names.index(name) for name in config.robot.joint_names]
    return sample_motion(run.state.t, run.state.position[:, order], run.plan_rows,
                         config.robot, fps)


def motion_plots(run: RecordedRun, frames: MotionFrames,
                 joint_names: Sequence[str]) -> MotionPlots:
    """Return what motion.html plots at the frames of `joint_names`: desired q, terms."""
    names = list(run.desired.names)
    order = [names.index(name) for name in joint_names]
    t_terms, terms, _ = terms_time_base(run)
    term_order = [list(run.state.names).index(name) for name in joint_names]
    return sample_plots(frames, run.desired.t, run.desired.position[:, order], t_terms,
                        terms[:, :, term_order], TERM_NAMES)


def _motion_section(out: Path, inputs: ReportInputs, animation: bool,
                    video: VideoWriter | None,
                    fps: float, log: Callable[[str], None]) -> dict[str, Any]:
    """Write motion.html and what `video` writes; return the summary's motion section."""
    from biped_control.report.motion_html import HTML_FILE, ViewerUnavailable, write_motion_html
    frames = motion_frames(inputs.run, inputs.config, fps)
    section: dict[str, Any] = {'fps': frames.fps, 'frames': len(frames),
                               'sim_time_s': {'start': float(frames.t[0]),
                                              'end': float(frames.t[-1])},
                               'phases': sorted(set(frames.phase))}
    if animation:
        log(f'writing {HTML_FILE} ({len(frames)} frames at {frames.fps:g} fps)')
        try:
            section['animation'] = write_motion_html(
                out / HTML_FILE, inputs.config.robot, frames,
                plots=motion_plots(inputs.run, frames, inputs.config.robot.joint_names))
        except ViewerUnavailable as err:
            log(str(err))
            section['animation'] = {'unavailable': str(err)}
    if video is not None:
        section['video'] = dict(video(out, frames, inputs.config))
    return section


# -- the inputs -----------------------------------------------------------------------------
@dataclass(frozen=True)
class ReportInputs:
    """What a report is made from, read and checked before anything is written."""

    bag: Path | None
    run: RecordedRun | None
    run_info: dict | None
    run_info_file: Path | None
    params_file: Path
    config: BipedConfig
    overrides_applied: list[str]
    overrides_ignored: list[str]
    #: The run's robot when it is not the paper's biped: from the bag's robot_description.
    robot: UrdfRobot | None = None


def read_inputs(*, bag: str | Path | None = None, params_file: str | Path | None = None,
                run_info: str | Path | None = None, progress: bool = False) -> ReportInputs:
    """
    Read `bag` (if any), the run info and the parameters a report is made with.

    The bag is read first (BagError if unusable). The parameters come from `params_file`,
    else the run info's ``params_file``, else the package config, with the run info's
    ``overrides`` applied. Raises BagError, ReportError or ConfigError.
    """
    bag = None if bag is None else Path(bag)
    run = None
    if bag is not None:
        if not bag.exists():
            raise ReportError(f'{bag}: no such bag directory')
        from biped_control.bag.analysis import read_run
        run = read_run(bag, progress=progress)
    info, info_path = read_run_info(bag, None if run_info is None else Path(run_info))
    params_path, config, applied, ignored = load_parameters(params_file, info, info_path)
    robot = None if run is None else bag_robot(run, config)
    return ReportInputs(bag, run, info, info_path, params_path, config, applied, ignored, robot)


def bag_robot(run: RecordedRun, config: BipedConfig) -> UrdfRobot | None:
    """
    Return the robot of a run that is not the paper's biped, read from its bag; None: the biped.

    A run whose `joint_states` name the biped's joints is the biped's. Any other is a robot
    from its URDF, which the recorder put in the bag (`robot_description`); ReportError
    when the bag has none, or its joints are not those of the states.
    """
    names = tuple(run.state.names)
    if names == tuple(config.robot.joint_names):
        return None
    if run.robot_description is None:
        raise ReportError(f"{run.path}: joint_states name {', '.join(names)}, not the paper's "
                          "biped's joints, and the bag has no robot_description to say which "
                          'robot they are')
    try:
        # The states' joints move, any other is held: a bag of robot_state_publisher's full
        # URDF (robot_description_topic) holds the joints the plant held (Panda's fingers).
        robot = parse_urdf(run.robot_description, source=f'{run.path}: robot_description',
                           joints=names)
    except UrdfError as err:
        raise ReportError(str(err)) from None
    if robot.joint_names != names:
        raise ReportError(f"{run.path}: joint_states name {', '.join(names)}; the bag's "
                          f"robot_description moves {', '.join(robot.joint_names)}")
    return robot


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


def _run_section(inputs: ReportInputs) -> dict[str, Any]:
    """Return the summary's run section: the run's numbers and where its parameters came from."""
    info, config, robot = inputs.run_info, inputs.config, inputs.robot
    section = analyse_run(inputs.run, config, robot)
    mode_stated = info is not None and 'mode' in info
    section.update({
        'mode': {'value': info['mode'] if mode_stated else config.plant.mode,
                 'source': 'stated in the run info' if mode_stated else
                           'from the parameter file; a bag does not record parameters'},
        'run_info': info,
        'run_info_file': None if inputs.run_info_file is None else str(inputs.run_info_file),
        'overrides_applied': inputs.overrides_applied,
        'overrides_ignored': inputs.overrides_ignored,
        'torque_limit_Nm': (config.controller.torque_limit if robot is None
                            else {joint.name: joint.effort for joint in robot.joints}),
        'params_file': str(inputs.params_file),
    })
    return section


def robot_section(robot: UrdfRobot) -> dict[str, Any]:
    """Return the summary's robot section of a robot from its URDF: its joints and limits."""
    return {'name': robot.name,
            'source': "the bag's robot_description, the URDF the plant simulated, reduced: "
                      'held joints fixed, no meshes',
            'held_joints': list(robot.held),
            'joints': [{'name': j.name, 'type': j.kind, 'lower': j.lower, 'upper': j.upper,
                        'velocity_limit': j.velocity, 'effort_limit': j.effort}
                       for j in robot.joints]}


#: What a report of a robot from its URDF leaves out: the paper's biped's sections.
BIPED_ONLY = "the paper's biped only"


def refuse_biped_only(inputs: ReportInputs, **asked: bool) -> None:
    """
    Raise ReportError, in one line, when a robot's report is asked for the biped's parts.

    `asked`: the command-line options given (``workspace=True``, ...), by name.
    """
    flags = [f"--{name.replace('_', '-')}" for name, given in asked.items() if given]
    if inputs.robot is not None and flags:
        raise ReportError(f"{' '.join(flags)}: {BIPED_ONLY} (not yet for a robot from its "
                          f"URDF); {inputs.bag}'s robot is {inputs.robot.name or 'unnamed'}, "
                          f'{len(inputs.robot.joints)} joints')


def build_report(out: str | Path, inputs: ReportInputs, *, workspace: bool = False,
                 study: Mapping[str, Any] | None = None,
                 gain_rule: Mapping[str, Any] | None = None,
                 toe_force: float = DEFAULT_TOE_FORCE,
                 workspace_samples: int = DEFAULT_WORKSPACE_SAMPLES, seed: int = 0,
                 animation: bool = False,
                 video: VideoWriter | None = None,
                 fps: float = DEFAULT_FPS,
                 log: Callable[[str], None] = _log_default) -> dict[str, Any]:
    """
    Write the report of `inputs` into `out` (created if missing) and return its summary.

    `study` and `gain_rule` are sections computed by the caller for ``inputs.config``
    (:func:`biped_sim.study.gain_rule.run_gain_rule`); they are drawn and merged as given.
    With a run, `animation` writes motion.html and `video` (``video(out, frames, config)``,
    returning its section, e.g. :func:`biped_sim.render.write_motion_media`) renders the same
    frames at `fps`; their sections go to the summary's ``motion``.
    Sections not computed now (no bag, no `workspace`, no `study`) are kept from the
    folder's previous summary.json. Raises ReportError or OSError.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ReportError(f'{out}: exists and is not a directory')
    refuse_biped_only(inputs, workspace=workspace, study=study is not None)
    out.mkdir(parents=True, exist_ok=True)
    if inputs.robot is not None:
        return _robot_report(out, inputs, animation, video, fps, log)
    config, params_file = inputs.config, str(inputs.params_file)

    summary = _previous_summary(out)
    summary.update({
        'schema': SUMMARY_SCHEMA,
        'generated': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'params_file': params_file,
        'overrides_applied': inputs.overrides_applied,
        'parameters': parameters_summary(config),
    })
    figures = dict(summary.get('figures', {}))
    if inputs.run is not None:
        section = _run_section(inputs)
        log(f'writing figs. 8-12 of {inputs.bag} into {out}')
        t_terms, terms, _ = terms_time_base(inputs.run)
        for name, fig in run_figures(inputs.run, t_terms, terms, config.controller.torque_limit,
                                     outages=section['outages']['events'],
                                     unanswered=section['unanswered_states'],
                                     scope=section['tracking_scope']):
            write_atomic(out / name, partial(save_figure, fig))
            figures[name] = list(FIGURE_SIZES[name])
        summary['run'] = section
        if animation or video is not None:
            summary['motion'] = _motion_section(out, inputs, animation, video, fps, log)
    summary['static_torques'] = static_torques(config, toe_force)
    summary['static_torques']['params_file'] = params_file
    write_atomic(out / FRAMES_FIGURE, partial(save_frames_figure, config.robot))
    figures[FRAMES_FIGURE] = list(FRAMES_SIZE_PX)
    summary['joint_ranges'] = {**joint_ranges(config.robot), 'figure': FRAMES_FIGURE}
    if workspace:
        log(f'sampling the workspace ({workspace_samples:,} joint vectors per leg)')
        summary['workspace'] = write_workspace(config, out, workspace_samples, seed)
        summary['workspace']['params_file'] = params_file
        figures[WORKSPACE_FIGURE] = list(FIGURE_SIZES[WORKSPACE_FIGURE])
    if study is not None:
        section = {**study, 'figure': STUDY_FIGURE, 'params_file': params_file}
        write_atomic(out / STUDY_FIGURE, partial(save_figure, study_figure(section)))
        figures[STUDY_FIGURE] = list(FIGURE_SIZES[STUDY_FIGURE])
        summary['study'] = section
    if gain_rule is not None:
        section = {**gain_rule, 'figure': GAIN_RULE_FIGURE, 'params_file': params_file}
        write_atomic(out / GAIN_RULE_FIGURE, partial(save_figure, gain_rule_figure(section)))
        figures[GAIN_RULE_FIGURE] = list(FIGURE_SIZES[GAIN_RULE_FIGURE])
        summary['gain_rule'] = section
    summary['figures'] = {name: figures[name] for name in sorted(figures)
                          if (out / name).is_file()}
    return _write_summary(out, summary)


def _write_summary(out: Path, summary: dict[str, Any]) -> dict[str, Any]:
    """Write summary.json and report.md of `summary` into `out`; return it as written."""
    summary = _json_safe(summary)
    write_text_atomic(out / SUMMARY_FILE, json.dumps(summary, indent=2, ensure_ascii=False,
                                                     allow_nan=False) + '\n')
    write_text_atomic(out / REPORT_FILE, render_markdown(summary))
    return summary


def _robot_report(out: Path, inputs: ReportInputs, animation: bool,
                  video: VideoWriter | None, fps: float,
                  log: Callable[[str], None]) -> dict[str, Any]:
    """
    Write the report of a run of a robot from its URDF: its run, tracking and torques.

    The same run section and figures as the biped's (each joint's effort limit for the
    saturation, no limit line), and the robot's joints and limits; none of the paper's
    sections (DH frames, Table 2, static torques, workspace, studies), whose robot it is
    not. `animation` writes its motion.html (:mod:`.robot_page`) and `video`
    (``video(out, frames, robot)``) renders the run, both at `fps`. A previous report in
    `out` is replaced, not merged.
    """
    section = _run_section(inputs)
    log(f'writing the run of {inputs.robot.name or "the robot"} ({inputs.bag}) into {out}')
    t_terms, terms, _ = terms_time_base(inputs.run)
    figures = {}
    for name, fig in run_figures(inputs.run, t_terms, terms, None,
                                 outages=section['outages']['events'],
                                 unanswered=section['unanswered_states'],
                                 scope=section['tracking_scope']):
        write_atomic(out / name, partial(save_figure, fig))
        figures[name] = list(FIGURE_SIZES[name])
    motion = {}
    if animation or video is not None:
        frames = robot_motion_frames(inputs.run, fps)
        replay = {'fps': frames.fps, 'frames': len(frames),
                  'sim_time_s': {'start': float(frames.t[0]), 'end': float(frames.t[-1])},
                  'phases': sorted(set(frames.phase))}
        if animation:
            replay['animation'] = _robot_page(out, inputs, frames, log)
        if video is not None:
            replay['video'] = dict(video(out, frames, inputs.robot))
        motion = {'motion': replay}
    return _write_summary(out, {
        'schema': SUMMARY_SCHEMA,
        'generated': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'params_file': str(inputs.params_file),
        'overrides_applied': inputs.overrides_applied,
        'robot': robot_section(inputs.robot),
        'run': section,
        'figures': dict(sorted(figures.items())),
        **motion,
    })


def _robot_page(out: Path, inputs: ReportInputs, frames: MotionFrames,
                log: Callable[[str], None]) -> dict[str, Any]:
    """Write the robot's motion.html; return its section (``unavailable`` without MeshCat)."""
    from biped_control.report.motion_html import HTML_FILE, ViewerUnavailable
    from biped_control.report.robot_page import write_robot_html
    log(f'writing {HTML_FILE} ({len(frames)} frames at {frames.fps:g} fps)')
    try:
        return write_robot_html(out / HTML_FILE, inputs.robot, frames,
                                motion_plots(inputs.run, frames, inputs.robot.joint_names))
    except ViewerUnavailable as err:
        log(str(err))
        return {'unavailable': str(err)}


def robot_motion_frames(run: RecordedRun, fps: float = DEFAULT_FPS) -> MotionFrames:
    """
    Return the replay frames of a robot's run at `fps`: its `joint_states` by stamp.

    The phase of a frame is MOVE up to the plan's last knot and HOLD after it (there is no
    paper's sweep to tell apart).
    """
    times = frame_times(float(run.state.t[0]), float(run.state.t[-1]), fps)
    index = states_shown(run.state.t, times)
    end = None if run.plan_rows is None else float(np.asarray(run.plan_rows)[-1, 0])
    phase = tuple(HOLD if end is not None and t > end else MOVE for t in times)
    return MotionFrames(fps=float(fps), t=times, state_index=index,
                        q=run.state.position[index], phase=phase)
