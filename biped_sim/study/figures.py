"""
Figures of a study's table: error maps over two axes, the stability boundary, PD against PID.

Each figure is drawn only where the study has the axes it needs, from the rows of results.csv
(trials that ran; a failed trial has no figures). Where other axes vary too, a map cell or a
curve point shows the worst trial over them: a map answers "does it hold everywhere else".
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from biped_control.control import gain_limit_hz

#: Error a joint may keep and still count as on target [mrad] (the discussion's threshold).
TARGET_MRAD = 1.0
#: Smallest error the colour scales show [mrad]; an exact model's 1e-12 would flatten them.
FLOOR_MRAD = 1e-4
#: Axes with fewer values than this are not mapped (two values are a comparison, not a map).
MAP_VALUES = 3
#: Pairs of axes mapped at most (the first axes of the spec first).
MAX_MAPS = 6
#: Metrics of the maps and the PD/PID figure: column and label.
ERROR_METRICS = (('worst_final_mrad', 'worst final |error| [mrad]'),
                 ('worst_max_mrad', 'worst max |error| [mrad]'))
_DPI = 110


def _pyplot() -> Any:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def ran(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Return the rows of the trials that ran: status ok, or diverged (unstable, no figures)."""
    return [row for row in rows if row['status'] in ('ok', 'diverged')]


def varying_axes(rows: Sequence[dict[str, Any]], axes: Sequence[str]) -> list[str]:
    """Return the axes that take at least two values in `rows`."""
    return [axis for axis in axes if len({row[axis] for row in rows}) > 1]


def worst_by(rows: Sequence[dict[str, Any]], keys: Sequence[str],
             metric: str) -> dict[tuple, tuple[float, bool]]:
    """(values of `keys`) -> (largest `metric` over the rows there, all of them stable)."""
    worst: dict[tuple, tuple[float, bool]] = {}
    for row in rows:
        key = tuple(row[k] for k in keys)
        value = row[metric] if row[metric] is not None else math.nan
        previous, stable = worst.get(key, (-math.inf, True))
        if not np.isfinite(value):
            value = math.inf
        worst[key] = (max(previous, value), stable and bool(row['stable']))
    return worst


def _norm(values: np.ndarray) -> Any:
    """Log colours from the smallest error (at least FLOOR_MRAD: below is "exact") up."""
    from matplotlib.colors import LogNorm
    finite = values[np.isfinite(values) & (values > 0)]
    low = max(float(finite.min()) if finite.size else FLOOR_MRAD, FLOOR_MRAD)
    high = max(float(finite.max()) if finite.size else 1.0, low * 10)
    return LogNorm(vmin=low, vmax=high, clip=True)


def _ticks(ax: Any, axis: str, values: Sequence[float]) -> None:
    """Label a categorical axis with (at most about 12 of) its values."""
    step = max(1, math.ceil(len(values) / 12))
    positions = list(range(0, len(values), step))
    labels = [f'{values[k]:.3g}' for k in positions]
    (ax.set_xticks if axis == 'x' else ax.set_yticks)(positions, labels,
                                                      rotation=45 if axis == 'x' else 0)


def _grid_panel(ax: Any, rows: Sequence[dict[str, Any]], x: str, y: str, metric: str) -> Any:
    """One map of a grid: the worst trial per cell, x on unstable cells, the 1 mrad line."""
    xs, ys = sorted({r[x] for r in rows}), sorted({r[y] for r in rows})
    image = np.full((len(ys), len(xs)), np.nan)
    unstable = []
    for (vx, vy), (value, stable) in worst_by(rows, (x, y), metric).items():
        i, j = ys.index(vy), xs.index(vx)
        image[i, j] = value if np.isfinite(value) else np.nan
        if not stable:
            unstable.append((j, i))
    mesh = ax.pcolormesh(np.arange(len(xs) + 1) - 0.5, np.arange(len(ys) + 1) - 0.5,
                         np.ma.masked_invalid(image), norm=_norm(image), cmap='viridis',
                         shading='flat')
    if np.nanmin(image) < TARGET_MRAD < np.nanmax(image):
        ax.contour(np.arange(len(xs)), np.arange(len(ys)), np.nan_to_num(image, nan=1e9),
                   levels=[TARGET_MRAD], colors='w', linewidths=1.5)
    if unstable:
        ux, uy = zip(*unstable)
        ax.plot(ux, uy, 'x', color='red', markersize=5, label='unstable')
        ax.legend(loc='upper right', fontsize=8)
    _ticks(ax, 'x', xs)
    _ticks(ax, 'y', ys)
    return mesh


def _scatter_panel(ax: Any, rows: Sequence[dict[str, Any]], x: str, y: str, metric: str) -> Any:
    """One map of drawn values: every trial a point coloured by its error, x if unstable."""
    values = np.array([r[metric] for r in rows], dtype=float)
    order = np.argsort(values)
    mesh = ax.scatter(np.array([r[x] for r in rows])[order],
                      np.array([r[y] for r in rows])[order], c=values[order],
                      norm=_norm(values), cmap='viridis', s=14)
    bad = [r for r in rows if not r['stable']]
    if bad:
        ax.plot([r[x] for r in bad], [r[y] for r in bad], 'x', color='red', markersize=5,
                label='unstable')
        ax.legend(loc='upper right', fontsize=8)
    for axis, name in (('x', x), ('y', y)):
        low, high = min(r[name] for r in rows), max(r[name] for r in rows)
        if low > 0 and high / low > 20:
            (ax.set_xscale if axis == 'x' else ax.set_yscale)('log')
    return mesh


def error_map(rows: Sequence[dict[str, Any]], x: str, y: str, grid: bool, path: Path,
              facet: str | None = None) -> Path:
    """
    Draw the worst final and worst max error over axes `x` and `y` into `path`.

    One row of two panels per value of `facet` (e.g. the integral gain: PD and PID apart),
    else one. A grid's cells are the worst trial over the other axes, x marks a cell with
    an unstable trial and the white line is the 1 mrad contour; drawn axes are a scatter.
    """
    plt = _pyplot()
    facets = sorted({r[facet] for r in rows}) if facet else [None]
    fig, panels = plt.subplots(len(facets), 2, figsize=(12, 4.6 * len(facets)), squeeze=False)
    for row_panels, value in zip(panels, facets):
        here = [r for r in rows if facet is None or r[facet] == value]
        for ax, (metric, label) in zip(row_panels, ERROR_METRICS):
            draw = _grid_panel if grid else _scatter_panel
            fig.colorbar(draw(ax, here, x, y, metric), ax=ax, label=label)
            ax.set_xlabel(x)
            ax.set_ylabel(y)
            title = label + (' (white: 1 mrad)' if grid else '')
            if facet:
                title = f'{facet} = {value:g}: {title}'
            ax.set_title(title, fontsize=10)
    fig.suptitle(f'{y} x {x}: the worst trial over every other axis', fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def stability_boundary(rows: Sequence[dict[str, Any]], timestep: float, damping: float,
                       path: Path) -> Path:
    """
    Draw every trial's stability over f_n, per timestep and damping ratio, into `path`.

    `timestep` [s] and `damping` are the configuration's, for the axes the study does not
    vary. The line is the analytic limit of the sampled exact-model loop (Jury's test,
    :func:`biped_control.control.gain_limit_hz`).
    """
    plt = _pyplot()
    steps = sorted({r.get('timestep', timestep) for r in rows})
    fig, panels = plt.subplots(1, len(steps), figsize=(5.5 * len(steps), 4.5), squeeze=False)
    for ax, h in zip(panels[0], steps):
        here = [r for r in rows if r.get('timestep', timestep) == h]
        zetas = sorted({r.get('damping_ratio', damping) for r in here})
        for stable, style, label in ((True, dict(marker='o', color='tab:green', s=10),
                                      'stable'),
                                     (False, dict(marker='x', color='tab:red', s=16),
                                      'unstable')):
            pick = [r for r in here if bool(r['stable']) == stable]
            ax.scatter([r.get('damping_ratio', damping) for r in pick],
                       [r['natural_frequency_hz'] for r in pick], label=label, **style)
        dense = np.linspace(min(zetas) * 0.9, max(zetas) * 1.1, 200) if len(zetas) > 1 \
            else np.array([zetas[0] * 0.8, zetas[0] * 1.2])
        ax.plot(dense, [gain_limit_hz(h, z) for z in dense], 'k-', label="Jury's limit")
        ax.set_yscale('log')
        ax.set_xlabel('damping ratio zeta')
        ax.set_ylabel('natural frequency f_n [Hz]')
        ax.set_title(f'timestep {h * 1e3:g} ms ({1 / h:.0f} Hz)', fontsize=10)
        ax.legend(fontsize=8)
    fig.suptitle('Stability of the sampled loop against the analytic limit', fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def pd_against_pid(rows: Sequence[dict[str, Any]], x: str, path: Path) -> Path:
    """
    Draw the worst final and worst max error over axis `x`, one line per integral gain.

    Each point is the worst trial over the other axes; the dashed line is 1 mrad.
    """
    plt = _pyplot()
    fig, panels = plt.subplots(1, 2, figsize=(12, 4.5))
    gains = sorted({r['integral_gain'] for r in rows})
    for ax, (metric, label) in zip(panels, ERROR_METRICS):
        worst = worst_by(rows, ('integral_gain', x), metric)
        for ki in gains:
            points = sorted((vx, value) for (k, vx), (value, _) in worst.items() if k == ki)
            name = 'PD' if ki == 0 else f'PID, K_i = {ki:g} 1/s^3'
            xs, values = zip(*points)
            ax.plot(xs, np.maximum(values, 1e-12), marker='o', markersize=3, label=name)
        ax.axhline(TARGET_MRAD, color='k', linestyle='--', linewidth=1, label='1 mrad')
        ax.set_yscale('log')
        ax.set_xlabel(x)
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    fig.suptitle(f'PD against PID over {x} (the worst trial over every other axis)',
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=_DPI)
    plt.close(fig)
    return path


def draw_figures(rows: Sequence[dict[str, Any]], axes: Sequence[str], grid_axes: Sequence[str],
                 timestep: float, damping: float, out_dir: Path) -> list[Path]:
    """Draw every figure the study's axes allow into `out_dir`; return their paths."""
    done = ran(rows)
    if not done:
        return []
    varying = varying_axes(done, axes)
    facet = 'integral_gain' if 'integral_gain' in varying else None
    mapped = [a for a in varying if a != facet and len({r[a] for r in done}) >= MAP_VALUES]
    paths = []
    for x, y in itertools.islice(itertools.combinations(mapped, 2), MAX_MAPS):
        grid = x in grid_axes and y in grid_axes
        paths.append(error_map(done, x, y, grid, out_dir / f'map_{y}__{x}.png', facet))
    if 'natural_frequency_hz' in varying:
        paths.append(stability_boundary(done, timestep, damping,
                                        out_dir / 'stability_boundary.png'))
    gains = {r['integral_gain'] for r in done} if 'integral_gain' in axes else set()
    if 0.0 in gains and len(gains) > 1:
        others = [a for a in varying if a != 'integral_gain']
        preferred = [a for a in ('disturbance_amplitude', 'model_mass_scale') if a in others]
        if preferred or others:
            x = (preferred or others)[0]
            paths.append(pd_against_pid(done, x, out_dir / f'pd_vs_pid__{x}.png'))
    return paths
