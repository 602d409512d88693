"""
motion.html as a person looks at it, in a real headless Chromium: floor, robot, plot panel.

A page of 3 s of the sweep simulated in process, with its plots (the desired positions and
the torque terms the controller computed), is screenshotted paused at two sim times. The
pixels show the robot (both legs' colours) over the floor's two checker colours in the 3-D
view, and under it the plot panel: the curves in the joints' colours and the red time
cursor, which stands where the sim time puts it on each plot's time axis and moves with it.
The DOM says which frame and joint are shown, and ``#speed=2`` plays at twice the pace.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from biped_control.config import load_config
from biped_control.contracts.topics import TERM_NAMES
from biped_control.report.motion_frames import sample_motion, sample_plots
from biped_control.report.motion_html import LEG_RGB, _FLOOR_RGB, write_motion_html
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from helpers.browser import browse
from helpers.view_pixels import hue_pixels

FPS = 30.0
RUN_S = 3.0                 # s of the sweep (moving throughout)
WINDOW = (1000, 700)        # px
CURSOR_RGB = (208, 0, 0)    # the plots' time cursor (#d00000)
JOINT_RGB = ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e), (0x2c, 0xa0, 0x2c), (0xd6, 0x27, 0x28))
PLOT_LEFT = 58              # px, each plot's axes start this far into its canvas
LEGEND_WIDTH = 190          # px, and leave this much for the legend at its right


@pytest.fixture(scope='module')
def page(tmp_path_factory) -> Path:
    config = load_config()
    sweep = paper_sweep(config.robot, config.planner)
    result = run_closed_loop(sweep, RUN_S, config=config, terms=True)
    frames = sample_motion(result.t, result.q, sweep.to_knots().to_rows(), config.robot, FPS)
    plots = sample_plots(frames, result.t, result.q_ref, result.t, result.terms, TERM_NAMES)
    path = tmp_path_factory.mktemp('page') / 'motion.html'
    write_motion_html(path, config.robot, frames, plots=plots)
    return path


def _shot(page: Path, folder: Path, fragment: str, budget: int = 1500) -> np.ndarray:
    shot = folder / f'shot{fragment.replace("=", "_").replace("&", "_")}.png'
    browse(page.as_uri() + fragment, folder / f'profile{len(list(folder.iterdir()))}',
           budget, WINDOW, screenshot=shot)
    with Image.open(shot) as image:
        assert image.size == WINDOW
        return np.asarray(image.convert('RGB'))


def _near(image: np.ndarray, rgb, tol: float) -> np.ndarray:
    return np.linalg.norm(image.astype(float) - np.asarray(rgb, dtype=float), axis=-1) < tol


def _plot_top(image: np.ndarray) -> int:
    """Return the first row of the plot panel: below it the rows hold the cursor's red."""
    red = _near(image, CURSOR_RGB, 40.0).sum(axis=1)
    return int(np.flatnonzero(red > 0)[0])


def _cursor_columns(image: np.ndarray, top: int) -> list[float]:
    """Return the mean column of each of the plots' cursors (tall red runs), left first."""
    red = _near(image[top:], CURSOR_RGB, 40.0).sum(axis=0)
    columns = np.flatnonzero(red > 0.5 * red.max())
    groups = np.split(columns, np.flatnonzero(np.diff(columns) > 3) + 1)
    return [float(g.mean()) for g in groups]


@pytest.fixture(scope='module')
def shots(page, tmp_path_factory):
    folder = tmp_path_factory.mktemp('shots')
    return {t: _shot(page, folder, f'#t={t}') for t in (1.0, 2.5)}


def test_the_3d_view_shows_the_robot_over_the_checker_floor(shots):
    for t, image in shots.items():
        view = image[:_plot_top(image) - 10]
        for leg in LEG_RGB:
            assert hue_pixels(view, LEG_RGB[leg]) > 300, f't = {t}: the {leg} leg is not drawn'
        # The floor's two colours (an unlit material) each cover a part of the view.
        for rgb in _FLOOR_RGB:
            share = _near(view, 255 * np.asarray(rgb), 10.0).mean()
            assert share > 0.02, f't = {t}: floor colour {rgb} on {share:.1%} of the view'


def test_the_plot_panel_draws_the_curves_and_a_cursor_at_the_time_shown(shots):
    width = WINDOW[0] // 2                       # two plots side by side
    plot_width = width - PLOT_LEFT - LEGEND_WIDTH
    cursors = {}
    for t, image in shots.items():
        top = _plot_top(image)
        assert top > 0.4 * WINDOW[1], 'the plots are not under the 3-D view'
        panel = image[top:]
        for rgb in JOINT_RGB:
            assert _near(panel, rgb, 30.0).sum() > 150, f'no curve of colour {rgb}'
        cursors[t] = _cursor_columns(image, top)
        assert len(cursors[t]) == 2, cursors[t]
        for k, column in enumerate(cursors[t]):
            # The run's time axis spans the plot's width: t = 0 at its left, 3 s at its right.
            expected = k * width + PLOT_LEFT + plot_width * t / RUN_S
            assert abs(column - expected) < 4.0, (t, k, column, expected)
    assert all(b > a for a, b in zip(cursors[1.0], cursors[2.5]))


def test_the_dom_says_the_frame_and_joint_shown_and_speed_scales_the_pace(page, tmp_path):
    dom = browse(page.as_uri() + '#t=1.2', tmp_path / 'p1', 800, WINDOW)
    assert re.search(r'<body[^>]*data-frame="36"', dom)
    assert re.search(r'<body[^>]*data-joint="right_hip_pitch"', dom)
    for control in ('id="speed"', 'id="back"', 'id="forward"', 'id="phasebar"', 'id="joint"'):
        assert control in dom
    frames = {}
    for speed in (1, 2):
        dom = browse(page.as_uri() + f'#speed={speed}', tmp_path / f's{speed}', 1000, WINDOW)
        frames[speed] = int(re.search(r'<body[^>]*data-frame="(\d+)"', dom).group(1))
    # 1 s of the page's clock: about 30 frames at 1x, 60 at 2x.
    assert abs(frames[1] - FPS) <= 3 and abs(frames[2] - 2 * FPS) <= 4, frames
