"""
What a screenshot of a browser view shows, by its pixels: the legs, the floor, the plot panel.

The views' colours are the pages' own (:data:`biped_control.report.motion_html.LEG_RGB`, the
floor's two checker colours, the floating marks of :mod:`biped_sim.floating.overlays`); a
lit colour is found at any brightness (the legs are shaded), an unlit one (the floor, the
plots' cursor) by its value.
"""

from __future__ import annotations

import numpy as np

from biped_control.report.motion_html import LEG_RGB, _FLOOR_RGB
from biped_sim.floating import overlays

CURSOR_RGB = (208, 0, 0)    # the plots' time cursor (#d00000)
#: The first four curves' colours of a plot (matplotlib's tab10, as the page draws them).
CURVE_RGB = ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e), (0x2c, 0xa0, 0x2c), (0xd6, 0x27, 0x28))
#: The floating page's: the CoM's y and the ZMP's, the right and the left foot's force.
FLOATING_CURVE_RGB = (tuple(round(255 * c) for c in overlays.COM_RGB),
                      tuple(round(255 * c) for c in overlays.ZMP_RGB),
                      (0xd9, 0x54, 0x1a), (0x00, 0x72, 0xbd))
LEG_PIXELS = 300            # at least this many of each leg's colour in the 3-D view
FLOOR_SHARE = 0.02          # each floor colour on at least this share of the 3-D view


def near(image: np.ndarray, rgb, tol: float) -> np.ndarray:
    """Return where `image` (rgb 0..255) is within `tol` levels of `rgb` (0..255)."""
    return np.linalg.norm(image.astype(float) - np.asarray(rgb, dtype=float), axis=-1) < tol


def hue_mask(image: np.ndarray, rgb, tol: float = 0.12) -> np.ndarray:
    """Return where `image` (rgb or rgba, 0..255) is lit in the colour `rgb` at any brightness."""
    values = image[..., :3].astype(float)
    norm = np.linalg.norm(values, axis=-1, keepdims=True)
    target = np.asarray(rgb) / np.linalg.norm(rgb)
    lit = norm[..., 0] > 60.0
    return lit & (np.linalg.norm(values / np.maximum(norm, 1e-9) - target, axis=-1) < tol)


def hue_pixels(image: np.ndarray, rgb, tol: float = 0.12) -> int:
    """Count the lit pixels of the colour `rgb` (0..1) at any brightness."""
    return int(np.sum(hue_mask(image, rgb, tol)))


def plot_top(image: np.ndarray) -> int | None:
    """Return the first row of the plot panel (under the view's lower 40 %), or None."""
    rows = np.flatnonzero(near(image, CURSOR_RGB, 20.0).sum(axis=1))
    rows = rows[rows > 0.4 * image.shape[0]]       # the cursor, not the ZMP's swatch
    return int(rows[0]) if len(rows) else None


def view_problems(view: np.ndarray) -> list[str]:
    """Return what the 3-D view `view` lacks: either leg, either floor colour ([] if none)."""
    problems = [f'the {leg} leg: {hue_pixels(view, rgb)} px' for leg, rgb in LEG_RGB.items()
                if hue_pixels(view, rgb) <= LEG_PIXELS]
    for rgb in _FLOOR_RGB:
        share = float(near(view, 255 * np.asarray(rgb), 10.0).mean())
        if share <= FLOOR_SHARE:
            problems.append(f'floor colour {rgb} on {share:.1%} of the view')
    return problems


def panel_problems(panel: np.ndarray, curves=CURVE_RGB) -> list[str]:
    """Return what the plot panel `panel` lacks: the `curves`' colours, two cursors."""
    problems = [f'no curve of colour {rgb}' for rgb in curves
                if near(panel, rgb, 30.0).sum() <= 150]
    red = near(panel, CURSOR_RGB, 40.0).sum(axis=0)
    columns = np.flatnonzero(red > 0.5 * red.max()) if red.max() else np.array([], int)
    cursors = len(np.split(columns, np.flatnonzero(np.diff(columns) > 3) + 1)) if len(
        columns) else 0
    if cursors != 2:
        problems.append(f'{cursors} time cursors, not one per plot')
    return problems


def floating_problems(view: np.ndarray) -> list[str]:
    """Return which of the floating base's marks the 3-D view lacks: the CoM, the forces."""
    problems = []
    if hue_pixels(view, overlays.COM_RGB) <= 30:
        problems.append('no CoM')
    if near(view, 255 * np.asarray(overlays.FORCE_RGB), 40.0).sum() <= 20:
        problems.append('no contact force')
    return problems
