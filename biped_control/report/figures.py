"""
The report's figures: the recorded run (figs. 8-12, tracking error), the workspace, the study.

Each figure is a bare :class:`matplotlib.figure.Figure` rendered by Agg, of the pixel size
FIGURE_SIZES gives for its file: no pyplot and no display, so drawing leaves pyplot's global
state and backend alone. The functions here draw from numbers already computed and render to
the path they are given; :mod:`biped_control.report.build` computes the numbers, chooses the
paths and makes every write atomic. matplotlib is imported only when a figure is drawn.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import numpy as np

from biped_control.config import LEGS, N_LEG_JOINTS
from biped_control.ros.topics import TERM_NAMES
from biped_control.workspace import Workspace, plot_workspace

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from biped_control.report.bag_analysis import RecordedRun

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
#: Figures drawn from a bag, in report order.
RUN_FIGURES = (FIG08, FIG09, FIG10, FIG11, FIG12, TRACKING_ERROR_FIGURE)
#: (width, height) [px] of every figure file, by name.
FIGURE_SIZES = {**dict.fromkeys((*RUN_FIGURES, STUDY_FIGURE), FIGURE_SIZE_PX),
                WORKSPACE_FIGURE: WORKSPACE_SIZE_PX}

#: Errors below this [mrad] are drawn at it on the study figure's log axis (numerical zero).
_LOG_FLOOR_MRAD = 1e-4
#: Line colours of the joints of one leg (the other leg repeats them).
_LEG_COLOURS = ('C0', 'C1', 'C2', 'C3', 'C4')


def _new_figure() -> Figure:
    """Return an empty figure of FIGURE_SIZE_PX at FIGURE_DPI with constrained layout."""
    from matplotlib.figure import Figure

    return Figure(figsize=(FIGURE_SIZE_PX[0] / FIGURE_DPI, FIGURE_SIZE_PX[1] / FIGURE_DPI),
                  dpi=FIGURE_DPI, layout='constrained')


def save_figure(fig: Figure, path: Path) -> None:
    """Render `fig` to the PNG `path` at FIGURE_DPI (the size is the figure's)."""
    fig.savefig(path, dpi=FIGURE_DPI, format='png')


def save_workspace_figure(workspaces: Mapping[str, Workspace], path: Path) -> None:
    """Render the toe clouds of `workspaces` (leg name -> Workspace) to the PNG `path`."""
    plot_workspace(workspaces, path, size_px=WORKSPACE_SIZE_PX, dpi=FIGURE_DPI)


# -- the recorded run -----------------------------------------------------------------------
def _leg_groups(names: Sequence[str]) -> list[tuple[str, list[int]]]:
    """(panel title, joint indices) per leg, from the `right_`/`left_` name prefixes."""
    groups = [(f'{leg} leg', [i for i, n in enumerate(names) if n.startswith(f'{leg}_')])
              for leg in LEGS]
    if sum(len(g) for _, g in groups) == len(names) and all(g for _, g in groups):
        return groups
    half = (len(names) + 1) // 2
    return [('joints 1..', list(range(half))), ('joints ..n', list(range(half, len(names))))]


def _leg_panels(fig: Figure, names: Sequence[str], title: str) -> list[tuple[Any, list[int]]]:
    """Title `fig` and give it one panel per leg; returns (axes, joint indices) per panel."""
    fig.suptitle(title, fontsize=15)
    groups = _leg_groups(names)
    axes = fig.subplots(1, len(groups), sharex=True, sharey=True, squeeze=False)[0]
    for ax, (panel, _) in zip(axes, groups):
        ax.set_title(panel, fontsize=13)
        ax.grid(True, color='0.88', linewidth=0.7)
        # Shared y axes hide the tick labels of all panels but the first: show them on each.
        ax.tick_params(labelsize=11, labelleft=True)
        ax.set_xlabel('time [s]', fontsize=12)
    return [(ax, index) for ax, (_, index) in zip(axes, groups)]


def _joint_lines_figure(t: np.ndarray, values: np.ndarray, names: Sequence[str], title: str,
                        ylabel: str, reference: np.ndarray | None = None,
                        limit: float | None = None, knots: Sequence[float] = ()) -> Figure:
    """
    Draw one panel per leg, one line per joint: `values` (N, n) against `t` (N,) [s].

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
    return fig


def run_figures(run: RecordedRun, t_terms: np.ndarray, terms: np.ndarray,
                torque_limit: float) -> Iterator[tuple[str, Figure]]:
    """
    Draw figs. 8-12 and the tracking error of `run`: yields (file name, figure), RUN_FIGURES.

    `t_terms` (M,) [s] and `terms` (M, 4, n) [N m] are the torque terms on the sim time axis
    (:func:`biped_control.report.build.terms_time_base`); `torque_limit` [N m] is drawn on fig. 11
    when the total torque comes within half of it.
    """
    names = list(run.state.names)
    t, q, q_ref = run.tracking()
    knots = () if run.plan_rows is None else [float(k) for k in np.asarray(run.plan_rows)[:, 0]]
    yield FIG08, _joint_lines_figure(
        run.desired.t, np.degrees(run.desired.position), run.desired.names,
        'Fig. 8 — input trajectory: desired joint positions (quintic sweep, eqs. 11–15)',
        'desired joint position [deg]', knots=knots)
    for name, term, what in ((FIG09, 'gravity', 'Fig. 9 — gravity torque G(q)'),
                             (FIG10, 'coriolis_centrifugal',
                              'Fig. 10 — Coriolis and centrifugal torque h(q, q̇)')):
        yield name, _joint_lines_figure(t_terms, terms[:, TERM_NAMES.index(term)], names,
                                        f'{what} computed by the controller', 'torque [N·m]',
                                        knots=knots)
    total = terms[:, TERM_NAMES.index('total')]
    yield FIG11, _joint_lines_figure(
        t_terms, total, names,
        'Fig. 11 — total applied joint torque τ = M(q)v + h + G (after saturation)',
        'torque [N·m]',
        limit=torque_limit if np.max(np.abs(total)) > 0.5 * torque_limit else None,
        knots=knots)
    yield FIG12, _joint_lines_figure(
        t, np.degrees(q), names,
        'Fig. 12 — actual joint trajectory: measured (solid) against desired (dashed)',
        'joint position [deg]', reference=np.degrees(q_ref), knots=knots)
    yield TRACKING_ERROR_FIGURE, _joint_lines_figure(
        t, 1e3 * (q_ref - q), names, 'Tracking error e = q_desired − q_measured',
        'tracking error [mrad]', knots=knots)


# -- the discussion, measured ---------------------------------------------------------------
def study_figure(study: Mapping[str, Any]) -> Figure:
    """
    Draw grouped bars per scenario of the final and max |error| per joint [mrad], log axis.

    `study` is the summary's study section (:func:`biped_sim.studies.run_discussion_study`
    computes it). Errors below the axis floor (_LOG_FLOOR_MRAD, numerically zero) get no
    bar; their group is marked "all < floor" instead.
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
    width = 0.84 / n
    x = np.arange(len(scenarios))
    threshold = 1e3 * study['miss_threshold_rad']
    top = 10.0 ** math.ceil(math.log10(max(
        10.0 * threshold, 1e3 * max(max(s['max_rad']) for s in scenarios)) * 1.5))
    # Joints of the second leg (when there are two) repeat the first leg's colours, hatched.
    second_leg = [n == 2 * N_LEG_JOINTS and j >= N_LEG_JOINTS for j in range(n)]
    for ax, key, label in ((axes[0], 'final_rad', 'final |error| [mrad]\n(end of the hold)'),
                           (axes[1], 'max_rad', 'max |error| [mrad]\n(over the run)')):
        values = 1e3 * np.array([s[key] for s in scenarios])       # (scenarios, n) mrad
        for j in range(n):
            shown = np.where(values[:, j] >= _LOG_FLOOR_MRAD, values[:, j], np.nan)
            ax.bar(x - 0.42 + (j + 0.5) * width, shown, width * 0.9,
                   color=_LEG_COLOURS[j % N_LEG_JOINTS], hatch='///' if second_leg[j] else None,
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
                     hatch='///' if second_leg[j] else None, edgecolor='white',
                     label=names[j]) for j in range(n)]
    fig.legend(handles=handles, loc='outside right center', fontsize=10, frameon=False)
    return fig
