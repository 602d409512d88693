"""
motion.html of a floating-base run in a real headless Chromium: the robot on its feet, its marks.

A standing run pushed sideways (in process) is written by
:func:`biped_sim.floating.page.write_floating_page` and screenshotted paused before, during
and after the push. The pixels show the robot (both legs' colours) on the checker floor,
the CoM's and the contact forces' colours, and the push's colour (its arrow and the "push"
label) only while it acts; the plot panel has the red cursor at each time. The page carries
the torso's pose per frame, which moves after the push, and the phases of the video.
"""

import re
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from biped_control.config import load_config
from biped_control.floating.motions import make_motion
from biped_control.report.motion_html import LEG_RGB, _FLOOR_RGB
from biped_sim.floating import overlays, report
from biped_sim.floating.loop import Push, run_floating
from biped_sim.floating.page import write_floating_page
from helpers.browser import browse, page_data

PUSH = Push(force=np.array([0.0, 25.0, 0.0]), start=0.3, duration=0.1)
RUN_S = 0.7                 # s simulated: before, during and after the push
WINDOW = (1000, 700)        # px
CURSOR_RGB = (208, 0, 0)


@pytest.fixture(scope='module')
def page(tmp_path_factory) -> Path:
    config = report.floating_config(load_config())
    result = run_floating(make_motion('stand', config.robot), duration=RUN_S, config=config,
                          push=PUSH)
    path = tmp_path_factory.mktemp('page') / 'motion.html'
    write_floating_page(path, result, config, push=PUSH)
    return path


def _near(image: np.ndarray, rgb, tol: float) -> np.ndarray:
    return np.linalg.norm(image.astype(float) - np.asarray(rgb, dtype=float), axis=-1) < tol


def _hue(image: np.ndarray, rgb, tol: float = 0.12) -> int:
    """Count the lit pixels of the colour `rgb` (0..1) at any brightness."""
    values = image.astype(float)
    norm = np.linalg.norm(values, axis=-1, keepdims=True)
    target = np.asarray(rgb) / np.linalg.norm(rgb)
    lit = norm[..., 0] > 60.0
    return int(np.sum(lit & (np.linalg.norm(values / np.maximum(norm, 1e-9) - target,
                                            axis=-1) < tol)))


@pytest.fixture(scope='module')
def shots(page, tmp_path_factory):
    folder = tmp_path_factory.mktemp('shots')
    images = {}
    for t in (0.2, 0.35, 0.6):
        shot = folder / f'shot_{t}.png'
        browse(page.as_uri() + f'#t={t}', folder / f'profile_{t}', 1200, WINDOW,
               screenshot=shot)
        with Image.open(shot) as image:
            images[t] = np.asarray(image.convert('RGB'))
    return images


def _view(image: np.ndarray) -> np.ndarray:
    """Return the 3-D view: under the legend (swatches of the marks' colours), over the plots."""
    red = np.flatnonzero(_near(image, CURSOR_RGB, 20.0).sum(axis=1))
    red = red[red > 0.4 * image.shape[0]]       # the plots' cursor, not the ZMP's swatch
    assert len(red), 'no plot cursor'
    return image[70:red[0] - 10]


def test_the_robot_stands_on_the_checker_floor_with_its_marks(shots):
    for t, image in shots.items():
        view = _view(image)
        for leg, rgb in LEG_RGB.items():
            assert _hue(view, rgb) > 300, f't = {t}: the {leg} leg is not drawn'
        for rgb in _FLOOR_RGB:
            assert _near(view, 255 * np.asarray(rgb), 10.0).mean() > 0.02, (t, rgb)
        assert _hue(view, overlays.COM_RGB) > 30, f't = {t}: no CoM'
        assert _near(view, 255 * np.asarray(overlays.FORCE_RGB), 40.0).sum() > 20, t


def test_the_push_is_drawn_and_labelled_while_it_acts_only(shots):
    pushed = {t: int(_near(_view(image), 255 * np.asarray(overlays.PUSH_RGB), 40.0).sum())
              for t, image in shots.items()}
    assert pushed[0.35] > 150 and pushed[0.2] < 10 and pushed[0.6] < 10, pushed


def test_the_page_moves_the_torso_and_names_the_phases(page, tmp_path):
    data = page_data(page)
    base = np.asarray(data['world']['base'])
    assert base.shape == (len(data['t']), 7)
    # The push moves the torso sideways (+y), by tens of micrometres.
    assert base[-1, 1] - base[0, 1] > 2e-5
    phases = [data['phases'][p] for p in data['phase']]
    assert phases[0] == 'stand: hold' and 'stand: hold, push 25 N' in phases
    assert phases[-1] == 'stand: hold, after the push'
    assert [panel['unit'] for panel in data['plots']['panels']] == ['mm', 'N']
    dom = browse(page.as_uri() + '#t=0.35', tmp_path / 'p', 600, WINDOW)
    assert re.search(r'id="push-label"[^>]*style="[^"]*display: block', dom)
    assert 'push 25 N' in dom
