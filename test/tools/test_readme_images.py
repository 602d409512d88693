"""
docs/figures/ holds what a fresh run draws: the README's pictures against ones made now.

The runs `make readme` makes are made again here: the demo (the pipeline recorded for 6 s,
`biped_report --workspace --study --video --animation`) and the floating sway
(`biped_floating sway --video`); the tools copy their pictures into a folder of the test's,
as `make readme` copies them into docs/figures/, and draw the URDF robots by their meshes.
Each copy is compared with the committed one by what it shows, not by its bytes (encoders
and fonts may change those): the same size (and for a GIF the same number of frames and
pace), a mean |difference| of at most MEAN_LEVELS and at most CHANGED_SHARE of the pixels
off by more than CHANGED_LEVELS.

The browser views' screenshots (``tools/readme_views.py``) are made too: those of the two
runs' ``motion.html``, paused pages of deterministic runs, are compared like the rest; the
live views', taken while a run goes, show whichever state the page held then, so they are
checked by what they show (both legs over the floor, and on the floating base the marks and
the push, as test_readme_views.py checks the committed ones). Without Chromium they are not
made, and their tests skip, saying so.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from helpers import REPO
from biped_control.report.balance_marks import PUSH_RGB
from helpers.view_pixels import floating_problems, near, view_problems

DOCS = REPO / 'docs' / 'figures'
TOOLS = REPO / 'tools'
DURATION = 6.0              # s of sim time: the demo's
RUN_TIMEOUT = 600.0         # s (wall) per command
MEAN_LEVELS = 2.0           # mean |difference| [0..255 levels]
CHANGED_LEVELS = 64.0       # a pixel this far off counts as changed
CHANGED_SHARE = 0.005       # of the pixels

pytestmark = [pytest.mark.slow, pytest.mark.timeout(1800)]


def _tool(name: str):
    """Import tools/<name>.py (the tools import one another: tools/ on the path)."""
    sys.path.insert(0, str(TOOLS))
    try:
        spec = importlib.util.spec_from_file_location(name, TOOLS / f'{name}.py')
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    finally:
        sys.path.remove(str(TOOLS))
    return module


def _run(args: list[str], cwd: Path) -> None:
    env = {**os.environ, 'MUJOCO_GL': os.environ.get('MUJOCO_GL', 'egl')}
    done = subprocess.run([sys.executable, '-m', *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=RUN_TIMEOUT)
    assert done.returncode == 0, f'{args[0]} failed:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}'


@pytest.fixture(scope='module')
def fresh(tmp_path_factory) -> Path:
    """Make the README's pictures from fresh runs into a folder; return that folder."""
    work = tmp_path_factory.mktemp('readme')
    run, target = work / 'run', work / 'figures'
    _run(['biped_control.cli.launch', '--duration', str(DURATION), '--record',
          str(run / 'bag'), '--quiet'], work)
    _run(['biped_sim.cli.report', str(run / 'bag'), '-o', str(run), '--workspace', '--study',
          '--video', '--animation'], work)
    _run(['biped_sim.cli.floating', 'sway', '-o', str(run / 'sway'), '--video'], work)
    assert _tool('readme_figures').main([str(run)], target) == 0
    assert _tool('readme_motion').main([str(run)], target) == 0
    assert _tool('readme_floating').main([str(run / 'sway')], target) == 0
    assert _tool('readme_robots').main([], target) == 0
    if _browser():
        assert _tool('readme_views').main([str(run), str(run / 'sway')], target) == 0
    return target


def _browser() -> bool:
    """Whether there is a Chromium for the browser views' screenshots."""
    return any(shutil.which(name) for name in ('chromium', 'chromium-browser'))


def _made(fresh: Path, name: str) -> Path:
    """Return the fresh picture `name`; skip where no Chromium made it."""
    if not (fresh / name).exists() and not _browser():
        pytest.skip(f'{name}: no chromium on PATH (Debian: apt-get install -y chromium)')
    return fresh / name


def _frames(path: Path) -> tuple[list[np.ndarray], list[int]]:
    """Return a picture's frames (RGB) and their durations [ms] (a PNG: one frame, 0)."""
    frames, durations = [], []
    with Image.open(path) as image:
        for k in range(getattr(image, 'n_frames', 1)):
            image.seek(k)
            frames.append(np.asarray(image.convert('RGB'), dtype=float))
            durations.append(image.info.get('duration', 0))
    return frames, durations


def _names() -> list[str]:
    figures, motion, views, robots = (_tool(name) for name in (
        'readme_figures', 'readme_motion', 'readme_views', 'readme_robots'))
    return [*figures.FIGURES, motion.GIF, motion.STILL, 'floating_sway.gif',
            'floating_sway_zmp.png', views.FIXED_SHOT, views.FLOATING_SHOT, robots.NAME]


@pytest.mark.parametrize('name', _names())
def test_the_readmes_picture_is_what_a_fresh_run_draws(fresh, name):
    committed, durations = _frames(DOCS / name)
    made, made_durations = _frames(_made(fresh, name))
    assert len(made) == len(committed) and made_durations == durations, name
    assert made[0].shape == committed[0].shape, (name, made[0].shape, committed[0].shape)
    for k, (a, b) in enumerate(zip(made, committed)):
        difference = np.abs(a - b).max(axis=-1)
        changed = float(np.mean(difference > CHANGED_LEVELS))
        assert difference.mean() <= MEAN_LEVELS and changed <= CHANGED_SHARE, (
            f'{name} frame {k}: mean |difference| {difference.mean():.2f} levels, '
            f'{changed:.2%} of the pixels changed: make readme')


@pytest.mark.parametrize('name', _tool('readme_views').LIVE_RUNS)
def test_a_fresh_live_view_shows_the_robot_on_the_floor(fresh, name):
    made, _ = _frames(_made(fresh, name))
    committed, _ = _frames(DOCS / name)
    assert made[0].shape == committed[0].shape
    # Under the legend, over the status line.
    view = made[0][70:-40].astype(np.uint8)
    assert view_problems(view) == []
    if name.startswith('floating'):
        assert floating_problems(view) == []
        assert near(view, 255 * np.asarray(PUSH_RGB), 40.0).sum() > 150, 'no push arrow'
