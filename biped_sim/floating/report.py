"""
The floating biped's run as a user looks at it: summary numbers, figures, markdown, video.

:func:`summarise` turns a :class:`~biped_sim.floating.loop.FloatingResult` into the numbers of
``summary.json`` (CoM tracking, ZMP margin, contact forces, tilt, fall, controller cost);
the ``save_*`` functions draw the figures (matplotlib's Agg, no pyplot) and
:func:`write_markdown` the report that shows them; :func:`write_floating_video` replays the
run with the torso moving. Every file is written atomically.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping, Sequence

import numpy as np
import pinocchio as pin

from biped_control.config import LEGS, BipedConfig, RobotDescription
from biped_control.floating.contact import support_polygon
from biped_control.model import build_model
from biped_control.floating.motions import Motion
from biped_control.report.files import write_atomic
from biped_control.report.motion_frames import (
    DEFAULT_FPS, floating_view, frame_times, states_shown)
from biped_sim.floating.loop import FloatingResult, Push
from biped_sim.floating.push_recovery import PUSH_DURATION, PUSH_START, PushBound, velocity_change
from biped_sim.render import (
    VIDEO_SIZE, MotionRenderer, follow_shifts, write_video)

if TYPE_CHECKING:
    from matplotlib.figure import Figure

SUMMARY_FILE = 'summary.json'
REPORT_FILE = 'floating.md'
VIDEO_FILE = 'motion.mp4'
#: Video of the largest survived push in a direction ('forward', 'sideways').
PUSH_VIDEO_FILE = 'push_{}_survived.mp4'
ZMP_FIGURE = 'zmp_path.png'
COM_FIGURE = 'com_tracking.png'
FORCE_FIGURE = 'contact_forces.png'
TORSO_FIGURE = 'torso.png'
PUSH_FIGURE = 'push_recovery.png'
#: Where a run of the in-process loop comes from, as the report says it.
IN_PROCESS = 'MuJoCo plant, whole-body QP controller, in process'
#: The run's figures, in report order.
RUN_FIGURES = (ZMP_FIGURE, COM_FIGURE, FORCE_FIGURE, TORSO_FIGURE)
#: s; the robot starts touching the ground unloaded: MuJoCo's soft contacts take the weight
#: within 3 ms, so the force figures leave that transient out.
LOADED = 0.01
_FIGURE_SIZE_PX = (1400, 800)
_DPI = 100
_GRAVITY = 9.81                 # m/s^2, as the MJCF's
_STILL_M = 1e-6                 # m: a CoM axis whose offsets stay within this is not drawn


def robot_mass(description: RobotDescription) -> float:
    """Return the robot's total mass [kg] (Pinocchio's model of the description)."""
    return float(pin.computeTotalMass(build_model(description)))


def _finite_or_none(value: float) -> float | None:
    return float(value) if np.isfinite(value) else None


def _timestep(result: FloatingResult) -> float:
    """Return the run's control step [s] (its rows are one step apart from t = 0)."""
    return float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.0


def summarise(result: FloatingResult, mass: float, push: Push | None = None
              ) -> dict[str, Any]:
    """
    Return the run's figures for ``summary.json`` (JSON types; None where undefined).

    CoM error |planned - measured| [mm] (RMS, max); the measured ZMP's smallest margin in
    the support polygon [mm] (the first step, before any contact force, left out); the
    measured normal force per foot and of both [N] from LOADED on, against the weight m g;
    the largest torso tilt [deg]; the controller's wall time per step [us] (median, 99th
    percentile) and the fraction of steps whose QP was solved, None where the result does not
    hold them (NaN: a run read from a bag, :mod:`biped_sim.floating.bag`); the fall line and
    its time, or upright.
    """
    error = result.com_error
    loaded = np.searchsorted(result.t, LOADED)
    normal = result.wrenches[loaded:, :, 2]
    margin = result.margin[1:]
    cost = result.step_cost * 1e6
    timed = bool(np.isfinite(cost).all())
    solved = np.asarray(result.solved, dtype=float)
    forces = None
    if len(normal):
        total = normal.sum(axis=1)
        forces = {'per_foot_min': float(normal.min()), 'per_foot_max': float(normal.max()),
                  'total_min': float(total.min()), 'total_max': float(total.max()),
                  'weight': mass * _GRAVITY}
    return {
        'motion': result.motion,
        'steps': len(result.t),
        'simulated_s': len(result.t) * _timestep(result),
        'last_step_s': float(result.t[-1]),
        'upright': result.fall is None,
        'fall': result.fall,
        'fall_time_s': None if result.fall is None else float(result.t[-1]),
        'push': None if push is None else {
            'force_N': [float(f) for f in push.force], 'start_s': push.start,
            'duration_s': push.duration},
        'mass_kg': mass,
        'com_error_mm': {'rms': float(np.sqrt(np.mean(error ** 2))) * 1e3,
                         'max': float(error.max()) * 1e3},
        'min_zmp_margin_mm': (_finite_or_none(np.nanmin(margin) * 1e3)
                              if np.isfinite(margin).any() else None),
        'contact_normal_force_N': forces,
        'max_tilt_deg': float(np.degrees(result.tilt.max())),
        'planned_zmp_recorded': bool(np.isfinite(result.planned_zmp).any()),
        'qp_solved_fraction': (float(np.mean(solved)) if np.isfinite(solved).all()
                               else None),
        'step_cost_us': ({'median': float(np.median(cost)),
                          'p99': float(np.percentile(cost, 99))} if timed else None),
    }


def summarise_push(bound: PushBound, mass: float) -> dict[str, Any]:
    """Return one direction's push-recovery figures (forces [N], CoM velocity changes [m/s])."""
    run = bound.survived_run
    before, after = np.searchsorted(run.t, (PUSH_START, PUSH_START + PUSH_DURATION))
    change = velocity_change(run)
    return {'direction': [float(d) for d in bound.direction],
            'largest_survived_N': bound.survived, 'smallest_fatal_N': bound.fatal,
            'fall': bound.fall, 'impulse_over_mass_mps': bound.survived * PUSH_DURATION / mass,
            'com_dv_at_push_end_mps': float(change[after]),
            'max_com_dv_after_push_mps': float(change[before:].max()), 'runs': bound.runs}


def write_summary(path: Path, summary: Mapping[str, Any]) -> Path:
    """Write `summary` as indented JSON."""
    text = json.dumps(summary, indent=2) + '\n'
    return write_atomic(path, lambda tmp: tmp.write_text(text))


def _new_figure() -> Figure:
    from matplotlib.figure import Figure

    return Figure(figsize=(_FIGURE_SIZE_PX[0] / _DPI, _FIGURE_SIZE_PX[1] / _DPI), dpi=_DPI,
                  layout='constrained')


def _save(fig: Figure, path: Path) -> Path:
    return write_atomic(path, lambda tmp: fig.savefig(tmp, dpi=_DPI, format='png'))


def _shade_push(axes: Any, push: Push | None) -> None:
    """Shade the push's time window on `axes` (time on x)."""
    if push is not None:
        axes.axvspan(push.start, push.start + push.duration, color='C3', alpha=0.15,
                     label='push')


def sole_outlines(motion: Motion, description: RobotDescription) -> list[np.ndarray]:
    """Corners (4, 2) [m] of each sole at the motion's start (the soles stay where they are)."""
    half = 0.5 * np.array(description.foot_size[:2])
    signs = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]], dtype=float)
    return [sole.translation[:2] + (signs * half) @ sole.rotation[:2, :2].T
            for sole in motion.start.soles]


def save_zmp_figure(path: Path, result: FloatingResult, outlines: list[np.ndarray],
                    push: Push | None = None) -> Path:
    """
    Draw the measured ZMP over the soles (coloured by time) and both ZMPs against time.

    Left: the whole support polygon (the hull of both soles) seen from above, the measured
    ZMP's path on it. Right: its x and y [mm] against time, measured and planned (where the
    result has a plan: a run read from a bag has none), the push shaded: the paths go there
    and back along one line, which a plane drawing would draw over itself.
    """
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    measured = result.zmp[:, :2] * 1e3
    planned = bool(np.isfinite(result.planned_zmp).any())
    series = np.stack([result.zmp[:, :2], np.where(planned, result.planned_zmp[:, :2], 0.0)],
                      axis=1)
    padded = np.concatenate([series, np.zeros(series.shape[:2] + (1,))], axis=2)
    still = [k for k in still_axes(padded) if k < 2]          # on the floor: x and y only
    moving = [k for k in range(2) if k not in still]
    fig = _new_figure()
    names = ['xyz'[k] for k in moving] or ['x']
    panels = fig.subplot_mosaic([['whole', name] for name in names], width_ratios=(1.0, 1.3))
    whole = panels['whole']
    hull = support_polygon(np.vstack(outlines))
    whole.fill(*np.vstack([hull, hull[:1]]).T * 1e3, color='0.92')
    for corners in outlines:
        whole.plot(*np.vstack([corners, corners[:1]]).T * 1e3, color='0.4', lw=1)
    points = whole.scatter(*measured.T, c=result.t, s=6, cmap='viridis')
    handles = [Patch(facecolor='0.92', edgecolor='0.4', label='support polygon'),
               Line2D([], [], marker='o', linestyle='none', markersize=6,
                      color=points.cmap(0.5), label='measured ZMP (colour: time)')]
    if push is not None:
        during = (result.t >= push.start) & (result.t < push.start + push.duration)
        whole.plot(*measured[during].T, 'o', mfc='none', color='C3', ms=6)
        handles.append(Line2D([], [], marker='o', mfc='none', color='C3', linestyle='none',
                              markersize=6, label='during the push'))
    whole.set(xlabel='x [mm]', ylabel='y [mm]')
    whole.set_aspect('equal', adjustable='datalim')
    for leg, corners in zip(LEGS, outlines):
        whole.annotate(f'{leg} sole', corners.mean(axis=0) * 1e3, ha='center', color='0.4')
    whole.set_title(f'{result.motion}: measured ZMP over the support polygon')
    whole.legend(handles=handles, loc='upper center', bbox_to_anchor=(0.5, -0.08), ncols=2)
    fig.colorbar(points, ax=whole, label='t [s]', location='right', shrink=0.7)
    title = 'the ZMP against time'
    for k in still:
        title += (f'\n{"xy"[k]}: within {np.nanmax(np.abs(series[..., k])) * 1e3:.1g} mm of '
                  '0 (not drawn)')
    for k in moving:
        axes = panels['xy'[k]]
        if planned:
            axes.plot(result.t, result.planned_zmp[:, k] * 1e3, color='k', lw=1.2,
                      ls=(0, (4, 3)), label='planned', zorder=3)
        axes.plot(result.t, measured[:, k], color='C0', lw=1.6, label='measured')
        _shade_push(axes, push)
        axes.set(ylabel=f'ZMP {"xy"[k]} [mm]')
        axes.grid(True, color='0.9')
    first, last = panels[names[0]], panels[names[-1]]
    first.set_title(title)
    if moving:
        first.legend(loc='upper right')
    last.set_xlabel('t [s]')
    for name in names[:-1]:
        panels[name].sharex(last)
    return _save(fig, path)


def still_axes(offsets: np.ndarray) -> list[int]:
    """
    Return the axes (0 x, 1 y, 2 z) along which the offsets (N, 2, 3) [m] are rounding.

    `offsets` holds a planned and a measured point less where they start (the CoM) or 0
    (the ZMP); along an axis where both stay within _STILL_M nothing moves (the sway's x),
    and a panel of it would draw noise at full height. NaN (no contact force) is left out.
    """
    return [k for k in range(3) if not np.nanmax(np.abs(offsets[..., k]), initial=0.0)
            > _STILL_M]


def save_com_figure(path: Path, result: FloatingResult, push: Push | None = None) -> Path:
    """
    Draw the CoM planned and measured per axis (from the planned start) and the error.

    An axis along which neither moves (:func:`still_axes`) gets no panel; the title says
    how far it stayed.
    """
    origin = result.com_ref[0]
    offsets = np.stack([result.com_ref - origin, result.com - origin], axis=1)
    still = still_axes(offsets)
    moving = [k for k in range(3) if k not in still]
    fig = _new_figure()
    grid = fig.subplots(len(moving) + 1, 1, sharex=True, squeeze=False)[:, 0]
    for axes, k in zip(grid, moving):
        axes.plot(result.t, offsets[:, 0, k] * 1e3, 'k', label='planned')
        axes.plot(result.t, offsets[:, 1, k] * 1e3, 'C0', label='measured')
        axes.set_ylabel(f'{"xyz"[k]} [mm]')
        _shade_push(axes, push)
    if moving:
        grid[0].legend(loc='upper right')
    start = ', '.join(f'{np.round(c, 1) + 0.0:.1f}' for c in origin * 1e3)
    title = f'{result.motion}: centre of mass, from the planned start ({start}) mm'
    for k in still:
        title += (f'\n{"xyz"[k]}: planned and measured within '
                  f'{np.nanmax(np.abs(offsets[..., k])) * 1e3:.1g} mm of the start (not drawn)')
    grid[0].set_title(title)
    grid[-1].plot(result.t, result.com_error * 1e3, 'C3')
    grid[-1].set(ylabel='|error| [mm]', xlabel='t [s]')
    _shade_push(grid[-1], push)
    return _save(fig, path)


def save_force_figure(path: Path, result: FloatingResult, mass: float,
                      push: Push | None = None) -> Path:
    """Draw the measured normal force per foot and their sum against the weight m g."""
    fig = _new_figure()
    axes = fig.add_subplot()
    normal = result.wrenches[:, :, 2]
    for k, leg in enumerate(LEGS):
        axes.plot(result.t, normal[:, k], f'C{k}', label=f'{leg} foot')
    axes.plot(result.t, normal.sum(axis=1), 'k', label='sum')
    axes.axhline(mass * _GRAVITY, color='0.5', ls='--', label=f'm g = {mass * _GRAVITY:.1f} N')
    _shade_push(axes, push)
    top = max(1.0, float(normal[np.searchsorted(result.t, LOADED):].sum(axis=1).max()))
    axes.set(xlabel='t [s]', ylabel='normal force [N]', ylim=(0.0, 1.15 * top),
             title=f'{result.motion}: measured contact forces (the first {LOADED * 1e3:.0f} '
                   'ms, the soles loading, off the scale)')
    axes.legend(loc='lower right')
    return _save(fig, path)


def save_torso_figure(path: Path, result: FloatingResult, push: Push | None = None) -> Path:
    """Draw the torso height (planned and measured) and its tilt from the vertical."""
    fig = _new_figure()
    height, tilt = fig.subplots(2, 1, sharex=True)
    height.plot(result.t, result.torso_height_ref * 1e3, 'k', label='planned')
    height.plot(result.t, result.base_position[:, 2] * 1e3, 'C0', label='measured')
    height.set(ylabel='torso height [mm]', title=f'{result.motion}: torso')
    height.legend(loc='upper right')
    tilt.plot(result.t, np.degrees(result.tilt), 'C1')
    tilt.set(ylabel='tilt [deg]', xlabel='t [s]')
    for axes in (height, tilt):
        _shade_push(axes, push)
    return _save(fig, path)


def save_push_figure(path: Path, bounds: Mapping[str, PushBound]) -> Path:
    """Draw the CoM velocity change after the largest survived and smallest fatal pushes."""
    fig = _new_figure()
    grid = fig.subplots(1, len(bounds), sharey=True, squeeze=False)[0]
    for axes, (label, bound) in zip(grid, bounds.items()):
        for run, force, style in ((bound.survived_run, bound.survived, 'C0'),
                                  (bound.fatal_run, bound.fatal, 'C3')):
            outcome = 'survived' if run.fall is None else f'fell at {run.t[-1]:.2f} s'
            axes.plot(run.t, velocity_change(run), style, label=f'{force:.0f} N: {outcome}')
        axes.axvspan(PUSH_START, PUSH_START + PUSH_DURATION, color='0.5', alpha=0.2,
                     label=f'push ({PUSH_DURATION:g} s)')
        axes.set(xlabel='t [s]', title=f'{label} push while standing')
        axes.legend(loc='upper right')
    grid[0].set_ylabel('horizontal CoM velocity change [m/s]')
    return _save(fig, path)


def write_run_figures(out: Path, result: FloatingResult, motion: Motion,
                      description: RobotDescription, mass: float,
                      push: Push | None = None) -> list[str]:
    """Draw RUN_FIGURES into `out`; return their names."""
    save_zmp_figure(out / ZMP_FIGURE, result, sole_outlines(motion, description), push)
    save_com_figure(out / COM_FIGURE, result, push)
    save_force_figure(out / FORCE_FIGURE, result, mass, push)
    save_torso_figure(out / TORSO_FIGURE, result, push)
    return list(RUN_FIGURES)


def _number(value: float | None, fmt: str) -> str:
    return 'n/a' if value is None else format(value, fmt)


def write_markdown(path: Path, summary: Mapping[str, Any], *, source: str = IN_PROCESS,
                   notes: Sequence[str] = ()) -> Path:
    """
    Write the report: the outcome, the table of figures, the pictures and videos.

    `source` says where the run comes from (in the first paragraph); `notes` are paragraphs
    after the pictures. The controller's rows (QP solved, step cost) appear where the
    summary has them.
    """
    forces = summary['contact_normal_force_N']
    push = summary['push']
    outcome = 'upright' if summary['upright'] else f"fell ({summary['fall']})"
    lines = [f"# Floating biped: {summary['motion']}", '',
             f"{summary['simulated_s']:.3f} s simulated in {summary['steps']} control steps "
             f'({source}). Outcome: **{outcome}**.', '']
    if push is not None:
        lines += [f"Push: {np.round(push['force_N'], 3).tolist()} N at the torso from "
                  f"t = {push['start_s']:g} s for {push['duration_s']:g} s.", '']
    lines += ['| figure | value |', '| --- | --- |',
              f"| CoM error RMS / max [mm] | {summary['com_error_mm']['rms']:.3f} / "
              f"{summary['com_error_mm']['max']:.3f} |",
              f"| min ZMP margin in the support polygon [mm] | "
              f"{_number(summary['min_zmp_margin_mm'], '.2f')} |"]
    if forces is not None:
        lines += [f"| normal force per foot [N] (from t = {LOADED * 1e3:.0f} ms) | "
                  f"{forces['per_foot_min']:.1f} .. {forces['per_foot_max']:.1f} |",
                  f"| normal force of both feet [N] / m g | {forces['total_min']:.1f} .. "
                  f"{forces['total_max']:.1f} / {forces['weight']:.1f} |"]
    lines.append(f"| max torso tilt [deg] | {summary['max_tilt_deg']:.3f} |")
    if summary['qp_solved_fraction'] is not None:
        lines.append(f"| QP solved | {summary['qp_solved_fraction'] * 100:.1f} % of the "
                     'steps |')
    cost = summary['step_cost_us']
    if cost is not None:
        lines.append(f"| controller step median / p99 [us] | {cost['median']:.0f} / "
                     f"{cost['p99']:.0f} |")
    lines.append('')
    planned = 'and planned, ' if summary['planned_zmp_recorded'] else ''
    captions = {ZMP_FIGURE: f'ZMP path, measured (coloured by time) {planned}over the soles',
                COM_FIGURE: 'CoM planned against measured, and the error',
                FORCE_FIGURE: 'Contact normal forces per foot and their sum against m g',
                TORSO_FIGURE: 'Torso height and tilt'}
    for name in summary.get('figures', []):
        lines += [f'![{captions.get(name, name)}]({name})', '']
    recovery = summary.get('push_recovery')
    if recovery:
        lines += ['## Largest survivable push while standing', '',
                  f'A force at the torso for {PUSH_DURATION:g} s from t = {PUSH_START:g} s, '
                  'bisected; survived: no fall reported within the watch time.', '',
                  '| direction | largest survived [N] | impulse / mass [m/s] | '
                  'CoM dv at its end [m/s] | max CoM dv after it [m/s] | '
                  'smallest fatal [N]: report |', '| --- | --- | --- | --- | --- | --- |']
        for label, row in recovery.items():
            lines.append(f"| {label} | {row['largest_survived_N']:.0f} | "
                         f"{row['impulse_over_mass_mps']:.3f} | "
                         f"{row['com_dv_at_push_end_mps']:.3f} | "
                         f"{row['max_com_dv_after_push_mps']:.3f} | "
                         f"{row['smallest_fatal_N']:.0f}: {row['fall']} |")
        lines += ['', f'![CoM velocity change after the pushes]({PUSH_FIGURE})', '']
    for note in notes:
        lines += [note, '']
    video = summary.get('video')
    if video:
        if 'unavailable' in video:
            lines += [f"No video: {video['unavailable']}", '']
        else:
            lines += [f'Videos: {", ".join(f"[{f}]({f})" for f in video["files"])}', '']
    page = summary.get('animation')
    if page and 'file' in page:
        lines += [f"[`{page['file']}`]({page['file']}): the run in 3-D in a browser (one file, "
                  'offline), its CoM, ZMP, support polygon, contact forces and push drawn, '
                  'with plots of the CoM, the ZMP and the contact forces.', '']
    text = '\n'.join(lines).rstrip('\n') + '\n'
    return write_atomic(path, lambda tmp: tmp.write_text(text))


def floating_config(config: BipedConfig) -> BipedConfig:
    """Return `config` with the floating base (the model the loop simulates)."""
    return dataclasses.replace(config, robot=dataclasses.replace(config.robot, base='floating'))


def write_floating_video(path: Path, result: FloatingResult, config: BipedConfig, *,
                         push: Push | None = None, fps: float = DEFAULT_FPS,
                         progress: bool = False) -> int:
    """
    Replay `result` into an MP4 at `fps`; return the number of frames.

    Each frame shows the newest state at or before its time, from a camera that starts on the
    robot (:func:`biped_control.report.motion_frames.floating_view`) and follows the base
    horizontally once it has left its start, with the marks of
    :mod:`biped_sim.floating.overlays` (CoM, ZMP, support polygon, contact forces, the push
    while it acts, a magnified top view) and the phase. Raises
    :class:`biped_sim.render.RenderUnavailable` where no OpenGL context can be made.
    """
    from biped_sim.floating import overlays as marks

    config = floating_config(config)
    times = frame_times(float(result.t[0]), float(result.t[-1]), fps)
    shown = states_shown(result.t, times)
    shifts = follow_shifts(result.base_position[shown])
    view = floating_view(config.robot, result.qpos[0])
    phases = marks.phase_labels(result, shown, push)

    with MotionRenderer(config, VIDEO_SIZE, view) as renderer:
        soles = marks.soles_at(renderer, result.qpos[shown])
        frames = marks.frame_overlays(result, shown, soles, push)

        def draw(k: int) -> np.ndarray:
            image = renderer.render_qpos(result.qpos[shown[k]], shifts[k],
                                         marks.overlay_marks(frames[k], renderer.model))
            return marks.annotate(renderer, image, f't = {times[k]:6.3f} s   {phases[k]}',
                                  frames, k, shifts[k])

        write_video(path, len(times), fps, renderer.size, draw, progress=progress)
    return len(times)
