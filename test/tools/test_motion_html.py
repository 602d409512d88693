"""
motion.html: the recorded run in 3-D in a browser, one self-contained file.

The link poses in the page are checked against MuJoCo's own body poses (the MJCF from the same
description), the file against its size budget and for anything it would fetch, and the page
itself in a real headless Chromium (software WebGL): it draws both legs, plays at the run's
pace (the frame shown after 0.5 s and 2.5 s of the page's clock), and a page opened at
``#t=...`` holds that frame, paused.
"""

import re
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from biped_control.config import load_config
from biped_control.report.motion_frames import body_names, body_poses, sample_motion
from biped_control.report.motion_html import (
    HTML_FILE, LEG_RGB, motion_payload, render_html, viewer_bundle, write_motion_html)
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.mjcf import load_model
from helpers.browser import browse, page_data
from helpers.view_pixels import hue_pixels

FPS = 30.0
RUN_S = 3.0                 # s of the sweep simulated for the browser (moving throughout)
WINDOW = (800, 600)         # px
MAX_BYTES_10_S = 5_000_000  # the page of a 10 s run stays below this


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def frames(config):
    sweep = paper_sweep(config.robot, config.planner)
    result = run_closed_loop(sweep, RUN_S, config=config, terms=False)
    return sample_motion(result.t, result.q, sweep.to_knots().to_rows(), config.robot, FPS)


@pytest.fixture(scope='module')
def page(frames, config, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp('page') / HTML_FILE
    write_motion_html(path, config.robot, frames)
    return path


def test_link_poses_are_mujocos_body_poses(config):
    model = load_model(config.robot, timestep=config.plant.timestep,
                       hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(7)
    lower = np.tile(config.robot.lower_limits, 2)
    upper = np.tile(config.robot.upper_limits, 2)
    for q in rng.uniform(lower, upper, size=(20, len(lower))):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        poses = body_poses(config.robot, q)
        for k, name in enumerate(body_names(config.robot)):
            body = model.body(name).id
            np.testing.assert_allclose(poses[k, :3, 3], data.xpos[body], rtol=0, atol=1e-12)
            np.testing.assert_allclose(poses[k, :3, :3], data.xmat[body].reshape(3, 3),
                                       rtol=0, atol=1e-12)


def test_the_page_carries_every_frame_as_position_and_quaternion(page, frames, config):
    payload = page_data(page)
    assert payload['bodies'] == list(body_names(config.robot))
    assert len(payload['t']) == len(payload['poses']) == len(frames)
    np.testing.assert_allclose(payload['t'], frames.t, atol=1e-6)
    poses = np.asarray(payload['poses']).reshape(len(frames), -1, 7)
    expected = body_poses(config.robot, frames.q)
    np.testing.assert_allclose(poses[..., :3], expected[..., :3, 3], atol=1e-6)
    rotations = Rotation.from_quat(poses[..., 3:].reshape(-1, 4)).as_matrix()
    np.testing.assert_allclose(rotations, expected[..., :3, :3].reshape(-1, 3, 3), atol=1e-5)
    assert [payload['phases'][p] for p in payload['phase']] == list(frames.phase)


def test_the_page_fetches_nothing_and_a_10_s_run_stays_small(page, config):
    text = page.read_text(encoding='utf-8')
    assert '<script src' not in text and '<link' not in text
    assert text.count('<script') == 3          # the viewer, the data, the player
    assert viewer_bundle() in text.replace('<\\/script', '</script')
    t = np.arange(10001) / 1000.0               # 10 s of 1 kHz states
    q = np.linspace(np.tile(config.robot.lower_limits, 2), np.tile(config.robot.upper_limits, 2),
                    len(t))
    long_run = sample_motion(t, q, None, config.robot, FPS)
    size = len(render_html(motion_payload(config.robot, long_run), viewer_bundle()).encode())
    assert size < MAX_BYTES_10_S, f'{size:,} bytes for 10 s'


# -- in a real browser ----------------------------------------------------------------------

def _shown_frame(dom: str) -> int:
    match = re.search(r'<body[^>]*data-frame="(\d+)"', dom)
    assert match, 'the player never showed a frame'
    return int(match.group(1))


def test_chromium_draws_both_legs_and_they_move(page, tmp_path):
    shots = []
    for budget in (500, 2500):
        shot = tmp_path / f'shot_{budget}.png'
        browse(page.as_uri(), tmp_path / f'profile_{budget}', budget, WINDOW, screenshot=shot)
        with Image.open(shot) as image:
            assert image.size == WINDOW
            shots.append(np.asarray(image.convert('RGB')))
    for shot in shots:
        for leg in LEG_RGB:
            assert hue_pixels(shot, LEG_RGB[leg]) > 500, f'the {leg} leg is not drawn'
    # The 3-D view (the player's bar at the bottom shows the time, which changes too).
    view = slice(0, WINDOW[1] - 60)
    moved = np.abs(shots[0][view].astype(float) - shots[1][view]).sum(axis=-1) > 60.0
    assert moved.sum() > 1000, 'the robot did not move between the screenshots'


def test_chromium_plays_at_the_runs_pace_and_holds_a_chosen_time(page, tmp_path):
    early = _shown_frame(browse(page.as_uri(), tmp_path / 'p1', 500, WINDOW))
    late = _shown_frame(browse(page.as_uri(), tmp_path / 'p2', 2500, WINDOW))
    # 2 s more of the page's clock is 2 s more of the run: 60 frames at 30 fps.
    assert abs((late - early) - 2.0 * FPS) <= 3, (early, late)
    paused = _shown_frame(browse(page.as_uri() + '#t=1.2', tmp_path / 'p3', 1500, WINDOW))
    assert paused == round(1.2 * FPS)
