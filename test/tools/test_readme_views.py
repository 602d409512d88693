"""
The README's screenshots of the browser views show what they are there to show, by their pixels.

``docs/figures/motion_html.png`` (a demo run's ``motion.html`` mid-sweep),
``floating_motion_html.png`` (the floating sway's), ``live_view.png`` (``biped_launch
--view`` while a run goes) and ``floating_live_view.png`` (the same of a floating sway while
a push acts), made by ``tools/readme_views.py`` (`make readme`): each is
WINDOW px; the 3-D view (under the legend) shows both legs over the checker floor; the
pages of a recorded run have the plot panel under it (the curves, one time cursor per
plot), the floating ones also its CoM and contact forces; the live views have no plot panel,
the floating one draws its push.

These are checked by what they show, not against a fresh screenshot: the live view's
depends on which state the page held when Chromium took it (the run's pace against the
browser's), so no two are alike. The two ``motion.html`` screenshots are of paused pages
of deterministic runs and are also compared with fresh ones (test_readme_images.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from PIL import Image

from helpers import REPO
from biped_control.report.balance_marks import PUSH_RGB
from helpers.view_pixels import (
    CURVE_RGB, FLOATING_CURVE_RGB, floating_problems, near, panel_problems, plot_top,
    view_problems)

DOCS = REPO / 'docs' / 'figures'
WINDOW = (1000, 600)        # px
LEGEND_ROWS = 70            # px at the top: the legend's swatches are not the view's


def _pixels(name: str) -> np.ndarray:
    with Image.open(DOCS / name) as image:
        assert image.size == WINDOW, (name, image.size)
        return np.asarray(image.convert('RGB'))


@pytest.mark.parametrize('name, curves', [('motion_html.png', CURVE_RGB),
                                          ('floating_motion_html.png', FLOATING_CURVE_RGB)])
def test_a_recorded_runs_page_shows_the_robot_on_the_floor_over_its_plots(name, curves):
    image = _pixels(name)
    top = plot_top(image)
    assert top is not None, f'{name}: no plot panel'
    assert view_problems(image[LEGEND_ROWS:top - 10]) == [], name
    assert panel_problems(image[top:], curves) == [], name


def test_the_floating_page_draws_the_com_and_the_contact_forces():
    image = _pixels('floating_motion_html.png')
    assert floating_problems(image[LEGEND_ROWS:plot_top(image) - 10]) == []


@pytest.mark.parametrize('name', ['live_view.png', 'floating_live_view.png'])
def test_the_live_view_shows_the_robot_on_the_floor_and_no_plots(name):
    image = _pixels(name)
    assert plot_top(image) is None
    assert view_problems(image[LEGEND_ROWS:-40]) == []


def test_the_floating_live_view_draws_the_balance_and_the_push():
    view = _pixels('floating_live_view.png')[LEGEND_ROWS:-40]
    assert floating_problems(view) == []
    assert near(view, 255 * np.asarray(PUSH_RGB), 40.0).sum() > 150, 'no push arrow'
