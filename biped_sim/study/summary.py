"""
study.md: what a study ran, its best and worst trials, what each axis did, and its figures.

Pure tables from the rows of results.csv (no Ray, no MuJoCo): the counts, the best and worst
trials by worst max error, per axis value the share of stable trials and of trials on target
(every joint within 1 mrad over the whole run), the stability boundary per timestep and
damping ratio against Jury's limit, the largest disturbance that PD and PID each hold, and
the failed and the diverged trials with their errors (a diverged trial ran: it is unstable).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from biped_control.control import gain_limit_hz
from biped_sim.study.figures import TARGET_MRAD, ran, varying_axes
from biped_sim.study.spec import StudySpec

#: Trials listed in each of the best and worst tables, and failures listed.
LISTED = 8


def _cell(value: Any) -> str:
    if value is None:
        return '–'
    if isinstance(value, bool):
        return 'yes' if value else 'no'
    if isinstance(value, float):
        if not math.isfinite(value):
            return str(value)
        return f'{value:.3g}'
    return str(value)


def _table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> list[str]:
    lines = ['| ' + ' | '.join(headers) + ' |',
             '|' + '|'.join(['---'] + ['---:'] * (len(headers) - 1)) + '|']
    lines += ['| ' + ' | '.join(_cell(v) for v in row) + ' |' for row in rows]
    return lines


def on_target(row: dict[str, Any]) -> bool:
    """Whether a trial ran, stayed stable and kept every joint within 1 mrad throughout."""
    return (row['status'] == 'ok' and bool(row['stable'])
            and row['worst_max_mrad'] is not None and row['worst_max_mrad'] <= TARGET_MRAD)


def _error_key(row: dict[str, Any]) -> float:
    value = row['worst_max_mrad']
    return math.inf if value is None or not math.isfinite(value) or not row['stable'] \
        else value


def trial_table(spec: StudySpec, rows: Sequence[dict[str, Any]]) -> list[str]:
    """Best and worst trials that ran, by worst max error (unstable ones last)."""
    done = sorted(ran(rows), key=lambda r: (_error_key(r), r['trial']))
    headers = ['trial', *spec.axis_names, 'seed', 'stable', 'worst final [mrad]',
               'worst max [mrad]', 'peak torque [N m]']

    def line(row: dict[str, Any]) -> list[Any]:
        return [row['trial'], *(row[a] for a in spec.axis_names), row['seed'], row['stable'],
                row['worst_final_mrad'], row['worst_max_mrad'], row['peak_torque_Nm']]

    text = ['### Best trials', '', *_table(headers, [line(r) for r in done[:LISTED]]), '',
            '### Worst trials', '', *_table(headers, [line(r) for r in done[::-1][:LISTED]])]
    return text


def axis_effects(spec: StudySpec, rows: Sequence[dict[str, Any]]) -> list[str]:
    """Per grid axis and value: trials, stable share, on-target share, median/max errors."""
    done = ran(rows)
    text = []
    for axis in spec.axes:
        if not axis.is_grid or len(axis.values) < 2:
            continue
        table = []
        for value in axis.values:
            here = [r for r in done if r[axis.name] == value]
            if not here:
                continue
            final = np.array([r['worst_final_mrad'] for r in here], dtype=float)
            table.append([value, len(here), f'{100 * np.mean([r["stable"] for r in here]):.0f} %',
                          f'{100 * np.mean([on_target(r) for r in here]):.0f} %',
                          float(np.nanmedian(final)), float(np.nanmax(final))])
        text += [f'### {axis.name}', '', *_table(
            [axis.name, 'trials', 'stable', 'within 1 mrad throughout',
             'median worst final [mrad]', 'max worst final [mrad]'], table), '']
    return text


def stability_boundaries(spec: StudySpec, rows: Sequence[dict[str, Any]]) -> list[list[Any]]:
    """
    Per (timestep, damping ratio): Jury's limit, the highest stable and lowest unstable f_n.

    Rows: [timestep s, zeta, Jury limit Hz, highest stable f_n below the first unstable one,
    lowest unstable f_n, their ratio to the limit]. Only where f_n varies.
    """
    done = ran(rows)
    if 'natural_frequency_hz' not in varying_axes(done, spec.axis_names):
        return []
    h0, z0 = spec.config.plant.timestep, spec.config.controller.damping_ratio
    groups: dict[tuple[float, float], list] = {}
    for row in done:
        groups.setdefault((row.get('timestep', h0), row.get('damping_ratio', z0)), []).append(row)
    table = []
    for (h, zeta), here in sorted(groups.items()):
        unstable = [r['natural_frequency_hz'] for r in here if not r['stable']]
        first_bad = min(unstable) if unstable else math.inf
        stable = [r['natural_frequency_hz'] for r in here
                  if r['stable'] and r['natural_frequency_hz'] < first_bad]
        limit = gain_limit_hz(h, zeta)
        best = max(stable) if stable else None
        boundary = 0.5 * (best + first_bad) if best is not None and unstable else None
        table.append([h, zeta, limit, best, first_bad if unstable else None,
                      boundary / limit if boundary is not None else None])
    return table


def disturbance_held(spec: StudySpec,
                     rows: Sequence[dict[str, Any]]) -> tuple[list[str], list[list[Any]]]:
    """
    Per value of the other grid axes and per integral gain: the largest disturbance held.

    Held: every trial up to that amplitude is stable and within 1 mrad — at the end (final
    error) or throughout (max error). Returns (the other axes, rows [their values..., K_i,
    held at the end, held throughout]); empty where integral gain and disturbance do not
    both vary.
    """
    done = ran(rows)
    needed = ('integral_gain', 'disturbance_amplitude')
    varying = varying_axes(done, spec.axis_names)
    if not set(needed) <= set(varying):
        return [], []
    others = [a.name for a in spec.axes
              if a.is_grid and a.name in varying and a.name not in needed]
    groups: dict[tuple, list] = {}
    for row in done:
        groups.setdefault((*(row[a] for a in others), row['integral_gain']), []).append(row)

    def largest(here: list, metric: str) -> float | None:
        held = None
        for amplitude in sorted({r['disturbance_amplitude'] for r in here}):
            at = [r for r in here if r['disturbance_amplitude'] == amplitude]
            if not all(r['stable'] and r[metric] <= TARGET_MRAD for r in at):
                break
            held = amplitude
        return held

    table = [[*key, largest(here, 'worst_final_mrad'), largest(here, 'worst_max_mrad')]
             for key, here in sorted(groups.items())]
    return others, table


def write_summary(spec: StudySpec, rows: Sequence[dict[str, Any]], figures: Sequence[Path],
                  out_dir: Path, run_info: Sequence[str]) -> Path:
    """Write ``out_dir/study.md``; `run_info` lines say how and where it ran."""
    done = ran(rows)
    failed = [r for r in rows if r['status'] not in ('ok', 'diverged')]
    diverged = [r for r in rows if r['status'] == 'diverged']
    stable = sum(bool(r['stable']) for r in done)
    text = [f'# Study: {spec.name}', '']
    if spec.description:
        text += [spec.description, '']
    axes = ', '.join(
        f'{a.name} ({len(a.values)} values)' if a.is_grid else
        f"{a.name} ({'log-' if a.log else ''}uniform {a.low:g}..{a.high:g})" for a in spec.axes)
    text += [f'Engine `{spec.engine}`, {spec.duration:g} s of sim time per trial (the paper\'s '
             f'sweep, then holding its end), {len(spec.trials)} trials: axes {axes}; '
             f'{spec.samples} sample(s), seeds {", ".join(map(str, spec.seeds))}.', '',
             f'- ran: {len(done)} ({len(diverged)} diverged: the simulation went unstable), '
             f'failed: {len(failed)}; stable: {stable} of {len(done)}; '
             f'every joint within 1 mrad throughout: {sum(map(on_target, done))} of '
             f'{len(done)}',
             '- stable: every value finite and every joint settled (its error varies by at '
             f'most {spec.settle_tolerance * 1e3:g} mrad over the last {spec.settle_window:g} '
             's)',
             *(f'- {line}' for line in run_info), '']
    text += ['## Trials', '', *trial_table(spec, rows), '']
    effects = axis_effects(spec, rows)
    if effects:
        text += ['## What the axes did', '', 'Each line: the trials at that value, over every '
                 'other axis.', '', *effects]
    boundaries = stability_boundaries(spec, rows)
    if boundaries:
        text += ['## Stability boundary', '', *_table(
            ['timestep [s]', 'zeta', "Jury's limit [Hz]", 'highest stable f_n [Hz]',
             'lowest unstable f_n [Hz]', 'boundary / limit'], boundaries), '']
    others, held = disturbance_held(spec, rows)
    if held:
        text += ['## Disturbance held, PD against PID', '', 'The largest disturbance amplitude '
                 '(N m on every joint) up to which every trial stays stable and within 1 mrad '
                 '(–: not even the smallest).', '', *_table(
                     [*others, 'K_i [1/s^3]', 'held at the end [N m]',
                      'held throughout [N m]'], held), '']
    for title, listed in (('Failed trials', failed), ('Diverged trials', diverged)):
        if listed:
            text += [f'## {title}', '', *_table(
                ['trial', 'attempts', 'error'],
                [[r['trial'], r['attempts'], r['error']] for r in listed[:LISTED]]), '']
            if len(listed) > LISTED:
                text += [f'({len(listed) - LISTED} more in results.csv)', '']
    if figures:
        text += ['## Figures', '', *(f'![{p.stem}]({p.name})' for p in figures), '']
    path = out_dir / 'study.md'
    path.write_text('\n'.join(text))
    return path
