"""
The report's figures: the recorded run (figs. 8-12, M(q)v, tracking error), workspace, study.

Each figure is a bare :class:`matplotlib.figure.Figure` rendered by Agg, of the pixel size
FIGURE_SIZES gives for its file: no pyplot and no display, so drawing leaves pyplot's global
state and backend alone. The functions here draw from numbers already computed and render to
the path they are given; :mod:`biped_control.report.build` computes the numbers, chooses the
paths and makes every write atomic. matplotlib is imported only when a figure is drawn.
"""

from __future__ import annotations

import math
import textwrap
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterator, Mapping, Sequence

import numpy as np

from biped_control.config import LEGS, N_LEG_JOINTS
from biped_control.contracts.topics import TERM_NAMES
from biped_control.workspace import Workspace, plot_workspace

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from biped_control.bag.analysis import RecordedRun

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
INERTIAL_FIGURE = 'inertial_torque.png'
TRACKING_ERROR_FIGURE = 'tracking_error.png'
WORKSPACE_FIGURE = 'workspace.png'
STUDY_FIGURE = 'disturbance_study.png'
GAIN_RULE_FIGURE = 'gain_rule.png'
#: Figures drawn from a bag, in report order.
RUN_FIGURES = (FIG08, FIG09, FIG10, INERTIAL_FIGURE, FIG11, FIG12, TRACKING_ERROR_FIGURE)
#: (width, height) [px] of every figure file, by name.
FIGURE_SIZES = {**dict.fromkeys((*RUN_FIGURES, STUDY_FIGURE, GAIN_RULE_FIGURE), FIGURE_SIZE_PX),
                WORKSPACE_FIGURE: WORKSPACE_SIZE_PX}

#: Errors below this [mrad] are drawn at it on the study figure's log axis (numerical zero).
_LOG_FLOOR_MRAD = 1e-4
#: A left − right difference below this times the largest |value| is rounding (a note).
_ROUNDING = 1e-9
#: The SI unit of a panel's unit, in which a note gives the rounding difference.
_SI_UNITS = {'µrad': 'rad', 'mrad': 'rad', 'rad': 'rad', 'mN·m': 'N·m', 'N·m': 'N·m'}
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
def mirror_pairs(names: Sequence[str]) -> list[tuple[int, int]] | None:
    """
    (right index, left index) per joint when `names` are two legs of the same joints.

    The legs are mirror images (DESIGN.md §1) and the sweep gives both the same joint
    vector, so their curves coincide: a figure then shows the right leg and, in the space
    the left would take, the left-minus-right difference. None when the names are not so.
    """
    right = {n[len('right_'):]: i for i, n in enumerate(names) if n.startswith('right_')}
    left = {n[len('left_'):]: i for i, n in enumerate(names) if n.startswith('left_')}
    if not right or set(right) != set(left) or len(right) + len(left) != len(names):
        return None
    return [(i, left[joint]) for joint, i in right.items()]


def _leg_groups(names: Sequence[str]) -> list[tuple[str, list[int]]]:
    """(panel title, joint indices) per leg, from the `right_`/`left_` name prefixes."""
    groups = [(f'{leg} leg', [i for i, n in enumerate(names) if n.startswith(f'{leg}_')])
              for leg in LEGS]
    if sum(len(g) for _, g in groups) == len(names) and all(g for _, g in groups):
        return groups
    half = (len(names) + 1) // 2
    return [('joints 1..', list(range(half))), ('joints ..n', list(range(half, len(names))))]


def _style(ax: Any, title: str, ylabel: str) -> None:
    """Title, grid, tick labels and axis labels of one time panel."""
    ax.set_title(title, fontsize=13)
    ax.grid(True, color='0.88', linewidth=0.7)
    ax.tick_params(labelsize=11, labelleft=True)
    ax.set_xlabel('time [s]', fontsize=12)
    ax.set_ylabel(ylabel, fontsize=12)


def _knot_lines(ax: Any, t: np.ndarray, knots: Sequence[float]) -> None:
    """Draw the plan's knot times [s] inside the span of `t` as faint vertical lines."""
    for i, knot in enumerate(k for k in knots if t[0] < k < t[-1]):
        ax.axvline(knot, color='0.55', linewidth=1.0, linestyle='-.',
                   label=None if i else 'plan knot')


#: The outages drawn as a span of sim time (:func:`_outage_marks`).
_SPANS = ('late steps',)


def gaps_broken(t: np.ndarray, *series: np.ndarray) -> tuple[np.ndarray, ...]:
    """
    Return `t` (N,) and each of `series` (N, n) with a NaN row in every gap of `t`.

    A gap is a step over 1.5 times the usual one (the median: a state answered twice gives a
    step of zero), where states are left out of the tracking (passive dynamics); a line is
    then broken there instead of drawn straight across it.
    """
    steps = np.diff(t)
    if not np.any(steps > 0.0):
        return (t, *series)
    gap = steps > 1.5 * float(np.median(steps[steps > 0.0]))
    if not gap.any():
        return (t, *series)
    at = np.flatnonzero(gap) + 1
    t = np.insert(t.astype(float), at, np.nan)
    return (t, *(np.insert(values.astype(float), at, np.nan, axis=0) for values in series))


def _with_scope(title: str, scope: str | None) -> str:
    """Return `title` with `scope` (over which steps, if said) wrapped on the lines under it."""
    return title if scope is None else '\n'.join([title, *textwrap.wrap(scope, 120)])


def _outage_marks(ax: Any, t: np.ndarray, outages: Sequence[Mapping[str, Any]],
                  unanswered: Sequence[Mapping[str, Any]] = ()) -> None:
    """
    Mark the plant's outages (:func:`biped_control.report.outages.outage_section`'s events).

    A hold (sim time frozen) is a red vertical line at its time, labelled with its wall
    length; a stretch of late steps a shaded span; the stretches of states the controller did
    not answer (`unanswered`, :func:`biped_control.report.outages.unanswered_spans`: passive
    dynamics, dated by the bag itself) a darker span. Stale commands and foreign writers are
    counted between two statuses, not timed: not marked.
    """
    if not len(t):
        return
    labelled: set[str] = set()
    for event in outages:
        start, end, kind = event['start_s'], event['end_s'], event['kind']
        if end < t[0] or start > t[-1]:
            continue
        if kind == 'hold':
            label = f"hold, {event['wall_s']:.2f} s wall (sim time frozen)"
            ax.axvline(start, color='tab:red', linewidth=1.6, linestyle='--',
                       label=None if 'hold' in labelled else label)
        elif kind in _SPANS and end > start:
            ax.axvspan(start, end, color='tab:red', alpha=0.12,
                       label=None if kind in labelled else kind)
        labelled.add(kind)
    for k, span in enumerate(unanswered):
        ax.axvspan(span['start_s'], span['end_s'], color='tab:red', alpha=0.25, linewidth=0,
                   label=None if k else 'no answer: left out')


def _finite(values: np.ndarray) -> np.ndarray:
    """NaN/Inf (a run that went unstable) as NaN, which leaves a gap instead of breaking axes."""
    return np.where(np.isfinite(values), values, np.nan)


def _lines(ax: Any, t: np.ndarray, values: np.ndarray, names: Sequence[str],
           index: Sequence[int], *, reference: np.ndarray | None = None) -> None:
    """One line per joint of `index`; `reference` dashed over them."""
    for colour, j in zip(_LEG_COLOURS * 2, index):
        label = names[j] if reference is None else f'{names[j]} measured'
        ax.plot(t, values[:, j], color=colour, linewidth=2.0, label=label)
        if reference is not None:
            ax.plot(t, reference[:, j], color='k', linewidth=1.0, linestyle=(0, (4, 3)),
                    label='desired' if j == index[-1] else None)


def mirror_difference(values: np.ndarray, pairs: Sequence[tuple[int, int]]) -> float:
    """Return max |left − right| over the joints of `pairs` of `values` (N, n), NaN left out."""
    return float(np.nanmax(np.abs(values[:, [lf for _, lf in pairs]]
                                  - values[:, [r for r, _ in pairs]]), initial=0.0))


def is_rounding(values: np.ndarray, difference: float) -> bool:
    """
    Whether a left − right `difference` of `values` (N, n) is rounding, not a difference.

    It is when it stays below _ROUNDING times the largest |value|: the legs then compute the
    same numbers in another order, and a panel of it would draw noise at full height.
    """
    scale = float(np.nanmax(np.abs(values), initial=0.0))
    return difference <= _ROUNDING * scale


def difference_note(difference: float, unit: str) -> str:
    """Return the one line that stands for a rounding-noise difference panel."""
    text = (f"the left leg's curves are the right's (mirror image): max |left − right| = "
            f'{difference:.2g}')
    return f'{text} {unit}' + (' (rounding)' if difference else '')


def _note(fig: Figure, text: str) -> None:
    """Write a one-line note under the figure's panels (kept in its layout)."""
    fig.supxlabel(text, fontsize=12, color='0.25')


def _difference(ax: Any, t: np.ndarray, values: np.ndarray, names: Sequence[str],
                pairs: Sequence[tuple[int, int]], scale: float, unit: str) -> None:
    """Panel of left − right per joint, times `scale`, in `unit`."""
    for colour, (r, left) in zip(_LEG_COLOURS, pairs):
        ax.plot(t, scale * (values[:, left] - values[:, r]), color=colour, linewidth=1.6,
                label=names[left].replace('left_', 'left − right '))
    _style(ax, 'left − right (mirror image)', f'difference [{unit}]')
    worst = mirror_difference(values, pairs)
    ax.text(0.02, 0.95, f'max |left − right| = {scale * worst:.3g} {unit}',
            transform=ax.transAxes, fontsize=11, va='top',
            bbox={'facecolor': 'white', 'edgecolor': '0.7', 'alpha': 0.9})


def _mirror_panel(values: np.ndarray, pairs: Sequence[tuple[int, int]] | None, scale: float,
                  unit: str) -> tuple[bool, str | None]:
    """
    Whether a left − right panel is drawn and, if not, the note that stands for it.

    No pairs: neither. A rounding difference (:func:`is_rounding`): the note, in the SI
    unit of `unit` (the panel's, after `scale`); a real difference: the panel.
    """
    if pairs is None:
        return False, None
    worst = mirror_difference(values, pairs)
    if is_rounding(values, worst):
        si = _SI_UNITS.get(unit)
        return False, (difference_note(worst, si) if si else
                       difference_note(scale * worst, unit))
    return True, None


def _joint_lines_figure(t: np.ndarray, values: np.ndarray, names: Sequence[str], title: str,
                        unit: str, *, scale: float = 1.0, diff: tuple[float, str] | None = None,
                        reference: np.ndarray | None = None, limit: float | None = None,
                        knots: Sequence[float] = (),
                        outages: Sequence[Mapping[str, Any]] = (),
                        unanswered: Sequence[Mapping[str, Any]] = (),
                        scope: str | None = None) -> Figure:
    """
    One line per joint of `values` (N, n) × `scale` in `unit` against `t` (N,) [s].

    Two legs of the same joints: the right leg, then left − right (× diff[0] in diff[1]),
    or a one-line note of its largest value where it is rounding (:func:`is_rounding`);
    otherwise one panel per half of the joints. `reference` (N, n) dashed over the lines,
    `limit` [N m] dotted at ±limit, the plan's `knots` [s] as faint vertical lines, the
    plant's `outages` marked (:func:`_outage_marks`) and `scope` (over which steps the
    values were computed) under the title.
    """
    fig = _new_figure()
    fig.suptitle(_with_scope(title, scope), fontsize=15 if scope is None else 12)
    raw = _finite(values)
    values = raw * scale
    reference = None if reference is None else reference * scale
    pairs = mirror_pairs(names)
    d_scale, d_unit = diff or (1.0, unit)
    panel, note = _mirror_panel(raw, pairs, d_scale, d_unit)
    groups = ([('right leg', [r for r, _ in pairs])] if pairs is not None
              else _leg_groups(names))
    axes = fig.subplots(1, 2 if panel or pairs is None else 1, sharex=True,
                        squeeze=False)[0]
    for ax, (title_k, index) in zip(axes, groups):
        _lines(ax, t, values, names, index, reference=reference)
        if limit is not None:
            for sign in (1.0, -1.0):
                ax.axhline(sign * limit * scale, color='0.35', linewidth=1.0, linestyle=':',
                           label='torque limit ±%g N·m' % limit if sign > 0 else None)
        _knot_lines(ax, t, knots)
        _outage_marks(ax, t, outages, unanswered)
        _style(ax, title_k, unit)
        ax.legend(fontsize=10, loc='best', framealpha=0.85)
    if panel:
        _difference(axes[1], t, raw, names, pairs, d_scale, d_unit)
        axes[1].legend(fontsize=9, loc='lower right', framealpha=0.85)
    if note:
        _note(fig, note)
    return fig


def _total_torque_figure(t: np.ndarray, total: np.ndarray, gravity: np.ndarray,
                         names: Sequence[str], limit: float | None,
                         knots: Sequence[float]) -> Figure:
    """Fig. 11: the total torque [N m] and, on its own axis, its dynamic part τ − G [mN m]."""
    fig = _new_figure()
    fig.suptitle('Fig. 11 — total applied torque τ = M(q)v + h + G (after saturation), and '
                 'its dynamic part τ − G', fontsize=15)
    total, dynamic = _finite(total), 1e3 * _finite(total - gravity)
    pairs = mirror_pairs(names)
    panel, note = _mirror_panel(total, pairs, 1e3, 'mN·m')
    index = [r for r, _ in pairs] if pairs is not None else list(range(len(names)))
    axes = fig.subplots(1, 3 if panel else 2, sharex=True, squeeze=False)[0]
    _lines(axes[0], t, total, names, index)
    if limit is not None:
        for sign in (1.0, -1.0):
            axes[0].axhline(sign * limit, color='0.35', linewidth=1.0, linestyle=':',
                            label='torque limit ±%g N·m' % limit if sign > 0 else None)
    _style(axes[0], 'total τ' + (' (right leg)' if pairs else ''), 'torque [N·m]')
    _lines(axes[1], t, dynamic, names, index)
    _style(axes[1], 'τ − G = M(q)v + h: what is not gravity', 'torque [mN·m]')
    for ax in axes[:2]:
        _knot_lines(ax, t, knots)
        ax.legend(fontsize=9, loc='best', framealpha=0.85)
    if panel:
        _difference(axes[2], t, total, names, pairs, 1e3, 'mN·m')
        axes[2].legend(fontsize=9, loc='lower right', framealpha=0.85)
    if note:
        _note(fig, note)
    return fig


def _actual_trajectory_figure(t: np.ndarray, q: np.ndarray, q_ref: np.ndarray,
                              names: Sequence[str],
                              outages: Sequence[Mapping[str, Any]] = (),
                              unanswered: Sequence[Mapping[str, Any]] = (),
                              scope: str | None = None) -> Figure:
    """
    Fig. 12: one small panel per joint, desired and measured [deg], the error on a twin axis.

    At micro-radian errors the measured line hides the desired one; the twin axis [µrad]
    shows what separates them. With two mirror legs the panels are the right leg's and the
    last is left − right of the measured positions, or a note where that is rounding. The
    plant's `outages` are marked on each panel, `scope` goes under the title.
    """
    fig = _new_figure()
    title = ('Fig. 12 — actual joint trajectory: desired (dashed) and measured (solid) '
             '[deg]; tracking error q_desired − q on the right axis [µrad]')
    fig.suptitle(_with_scope(title, scope), fontsize=14 if scope is None else 12)
    q, q_ref = _finite(q), _finite(q_ref)
    pairs = mirror_pairs(names)
    panel, note = _mirror_panel(q, pairs, 1e6, 'µrad')
    index = [r for r, _ in pairs] if pairs is not None else list(range(len(names)))
    panels = len(index) + panel
    cols = min(3, panels)
    axes = fig.subplots(math.ceil(panels / cols), cols, sharex=True, squeeze=False).ravel()
    for k, j in enumerate(index):
        ax = axes[k]
        colour = _LEG_COLOURS[k % len(_LEG_COLOURS)]
        ax.plot(t, np.degrees(q[:, j]), color=colour, linewidth=2.2, label='measured')
        ax.plot(t, np.degrees(q_ref[:, j]), color='k', linewidth=1.0, linestyle=(0, (4, 3)),
                label='desired')
        twin = ax.twinx()
        twin.plot(t, 1e6 * (q_ref[:, j] - q[:, j]), color='0.45', linewidth=0.9,
                  label='error')
        _outage_marks(ax, t, outages, unanswered)
        twin.set_ylabel('error [µrad]', fontsize=10, color='0.35')
        twin.tick_params(labelsize=9, colors='0.35')
        ax.set_title(names[j], fontsize=12)
        ax.grid(True, color='0.88', linewidth=0.7)
        ax.tick_params(labelsize=10)
        ax.set_ylabel('position [deg]', fontsize=10)
        if k == 0:
            handles = ax.get_legend_handles_labels()[0] + twin.get_legend_handles_labels()[0]
            ax.legend(handles=handles, fontsize=9, loc='upper left', framealpha=0.85)
    if panel:
        ax = axes[len(index)]
        _difference(ax, t, q, names, pairs, 1e6, 'µrad')
        ax.set_title('left − right, measured', fontsize=12)
        ax.legend(fontsize=8, loc='lower right', framealpha=0.85)
    for k in range(panels, len(axes)):
        axes[k].set_visible(False)
        # The panel above an empty place is the last of its column: its time axis shows.
        axes[k - cols].tick_params(labelbottom=True)
        axes[k - cols].set_xlabel('time [s]', fontsize=11)
    for ax in axes[-cols:]:
        ax.set_xlabel('time [s]', fontsize=11)
    if note:
        _note(fig, note)
    return fig


def run_figures(run: RecordedRun, t_terms: np.ndarray, terms: np.ndarray,
                torque_limit: float | None, outages: Sequence[Mapping[str, Any]] = (),
                unanswered: Sequence[Mapping[str, Any]] = (),
                scope: str | None = None) -> Iterator[tuple[str, Figure]]:
    """
    Draw figs. 8-12, the inertial term and the tracking error: (file name, figure), RUN_FIGURES.

    `t_terms` (M,) [s] and `terms` (M, 4, n) [N m] are the torque terms on the sim time axis
    (:func:`biped_control.report.build.terms_time_base`); `torque_limit` [N m] is drawn on
    fig. 11 when the total torque comes within half of it (None: no one limit, none drawn).
    Each figure shows the right leg and the left − right difference (:func:`mirror_pairs`),
    or a note of its largest value where it is rounding. The plant's `outages`
    (:func:`biped_control.report.outages.outage_section`'s events) and the stretches of
    unanswered states (`unanswered`) are marked on fig. 12 and the tracking error, which say
    under their title over which steps they were computed (`scope`, when an outage happened)
    and break their lines across a left-out stretch.
    """
    names = list(run.state.names)
    t, q, q_ref = run.tracking()
    knots = () if run.plan_rows is None else [float(k) for k in np.asarray(run.plan_rows)[:, 0]]
    yield FIG08, _joint_lines_figure(
        run.desired.t, run.desired.position, run.desired.names,
        'Fig. 8 — input trajectory: desired joint positions (quintic sweep, eqs. 11–15)',
        'desired joint position [deg]', scale=math.degrees(1.0), diff=(1e6, 'µrad'),
        knots=knots)
    term = {name: terms[:, TERM_NAMES.index(name)] for name in TERM_NAMES}
    yield FIG09, _joint_lines_figure(
        t_terms, term['gravity'], names, 'Fig. 9 — gravity torque G(q) computed by the '
        'controller', 'torque [N·m]', diff=(1e3, 'mN·m'), knots=knots)
    yield FIG10, _joint_lines_figure(
        t_terms, term['coriolis_centrifugal'], names, 'Fig. 10 — Coriolis and centrifugal '
        'torque h(q, q̇) computed by the controller', 'torque [mN·m]', scale=1e3,
        diff=(1e3, 'mN·m'), knots=knots)
    yield INERTIAL_FIGURE, _joint_lines_figure(
        t_terms, term['inertial'], names, 'Inertial torque M(q)v, v = q̈_d + K_v ė + K_p e '
        '(the torque that accelerates the links)', 'torque [mN·m]', scale=1e3,
        diff=(1e3, 'mN·m'), knots=knots)
    total = term['total']
    yield FIG11, _total_torque_figure(
        t_terms, total, term['gravity'], names,
        torque_limit if torque_limit is not None
        and np.nanmax(np.abs(_finite(total)), initial=0.0) > 0.5 * torque_limit else None,
        knots)
    t, q, q_ref = gaps_broken(t, q, q_ref)
    yield FIG12, _actual_trajectory_figure(t, q, q_ref, names, outages, unanswered,
                                           None if scope is None else f'Tracking {scope}.')
    yield TRACKING_ERROR_FIGURE, _joint_lines_figure(
        t, q_ref - q, names, 'Tracking error e = q_desired − q_measured',
        'tracking error [mrad]', scale=1e3, diff=(1e6, 'µrad'), knots=knots, outages=outages,
        unanswered=unanswered, scope=None if scope is None else f'{scope[0].upper()}{scope[1:]}.')


# -- the discussion, measured ---------------------------------------------------------------
def study_figure(study: Mapping[str, Any]) -> Figure:
    """
    Draw grouped bars per scenario of the final and max |error| per joint [mrad], log axis.

    `study` is the summary's study section (:func:`biped_sim.study.discussion.run_discussion_study`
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


def gain_rule_figure(section: Mapping[str, Any]) -> Figure:
    """
    Draw the error gain |E/A| against f / f_n per case, measured and linearised, log-log.

    `section` is the summary's gain-rule section (:func:`biped_sim.study.gain_rule.run_gain_rule`);
    the paper's rule f <= 0.5 f_n is shaded.
    """
    fig = _new_figure()
    fig.suptitle('The paper\'s gain rule measured: tracking error gain |E / A| against '
                 'excitation frequency / natural frequency (f_n = %g Hz, ζ = %g)'
                 % (section['natural_frequency_hz'], section['damping_ratio']), fontsize=14)
    ax = fig.subplots()
    ratios = np.asarray(section['ratios'])
    ax.axvspan(ratios[0] * 0.8, 0.5, color='0.93', label='paper: excitation ≤ 0.5 f_n')
    ax.axvline(1.0, color='0.5', linewidth=1.0, linestyle=':')
    for colour, case in zip(_LEG_COLOURS, section['cases']):
        label = f"{case['name']} (ζ = {case['damping_ratio']:g})"
        ax.plot(ratios, case['measured_gain'], color=colour, marker='o', linewidth=2.0,
                label=f'{label}: measured')
        if case['model_mass_scale'] != 1.0:
            ax.plot(ratios, case['analytic_gain'], color=colour, linewidth=1.2,
                    linestyle=(0, (4, 3)), label=f'{label}: linearised model')
    ax.set_xscale('log')
    ax.set_yscale('log')
    ax.set_xlim(ratios[0] * 0.8, ratios[-1] * 1.2)
    ax.set_xlabel('excitation frequency / natural frequency f / f_n', fontsize=12)
    ax.set_ylabel('error amplitude / reference amplitude (worst joint)', fontsize=12)
    ax.grid(True, which='both', color='0.9', linewidth=0.6)
    ax.tick_params(labelsize=11)
    ax.legend(fontsize=10, loc='lower right', framealpha=0.9)
    return fig
