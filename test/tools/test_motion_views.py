"""
motion.mp4 and robot.png as a person looks at them: a floor of known squares, the robot framed.

The whole sweep (6 s: the 5 s sweep and a hold, simulated in process) is rendered through
:func:`biped_sim.render.write_motion_media` and read back with imageio. In every frame both
legs are seen (also folded inside the torso box at the end of the sweep, where the old
grey box hid them), inside the picture and clear of its edges; the floor is a checker of
10 mm squares: the centres of the squares, projected with the camera, alternate between the
two colours; the legend's swatches are the legs' colours. The floor belongs to the rendered
model only: it neither collides nor weighs, and the plant's model has none.
"""

import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest
from PIL import Image

from biped_control.config import load_config
from biped_control.report.motion_frames import floor_height, sample_motion, workspace_view
from biped_control.report.motion_html import LEG_RGB
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.mjcf import load_model
from biped_sim.render import (
    FLOOR_GEOM, FLOOR_SQUARE_MM, STILL_FILE, VIDEO_FILE, VIDEO_SIZE, MotionRenderer,
    legend_entries, scene_model, write_motion_media)
from helpers.view_pixels import hue_mask

FPS = 10.0                 # frames per second of the video checked (every frame is)
RUN_S = 6.0                # s: the demo's run, the sweep and its hold
EDGE = 0.02                # the robot stays this fraction of the picture away from its edges
LEGEND_BAND = 0.12         # the bottom of the picture holds the legend, not the robot
FAR_MM = 110.0             # squares this far from the torso middle lie outside the legs' reach


@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def media(config, tmp_path_factory):
    sweep = paper_sweep(config.robot, config.planner)
    result = run_closed_loop(sweep, RUN_S, config=config, terms=False)
    frames = sample_motion(result.t, result.q, sweep.to_knots().to_rows(), config.robot, FPS)
    out = tmp_path_factory.mktemp('media')
    section = write_motion_media(out, frames, config)
    assert 'unavailable' not in section, section['unavailable']
    reader = imageio.get_reader(out / VIDEO_FILE, format='FFMPEG')
    try:
        video = np.stack(list(reader.iter_data()))
    finally:
        reader.close()
    with Image.open(out / STILL_FILE) as still:
        return video, np.asarray(still.convert('RGB'))


def test_every_frame_shows_both_legs_inside_the_picture(media):
    video, _ = media
    height, width = video.shape[1:3]
    above_legend = round((1.0 - LEGEND_BAND) * height)
    for k, frame in enumerate(video):
        for leg in LEG_RGB:
            mask = hue_mask(frame[:above_legend], LEG_RGB[leg])
            # The end of the sweep folds the legs inside the torso box: still seen.
            assert mask.sum() > 200, f'frame {k}: the {leg} leg is not seen ({mask.sum()} px)'
            rows, cols = np.nonzero(mask)
            assert rows.min() > EDGE * height and cols.min() > EDGE * width, (k, leg)
            assert cols.max() < (1.0 - EDGE) * width, (k, leg)
            assert rows.max() < above_legend - EDGE * height, (k, leg)


def test_the_camera_is_above_the_hips_and_the_robot_fills_the_middle(config, media):
    video, _ = media
    view = workspace_view(config.robot)
    assert view.position[2] > 0.05 and view.elevation < 0.0     # hips at z = 0, looking down
    height = video.shape[1]
    rows = np.concatenate([np.nonzero(hue_mask(frame, LEG_RGB[leg]))[0]
                           for frame in video for leg in LEG_RGB])
    # Over the run the legs span the picture's middle, not its top or bottom only.
    assert np.percentile(rows, 5) < 0.45 * height and np.percentile(rows, 95) > 0.5 * height


def _square_contrast(image: np.ndarray, renderer: MotionRenderer, z: float,
                     side_mm: float) -> float:
    """
    Mean brightness of the odd minus the even squares' centres of a checker of `side_mm`.

    Squares far from the legs only (their shadows); a checker of the floor's own squares
    gives a large difference, one of another size none.
    """
    side = side_mm * 1e-3
    levels = {0: [], 1: []}
    height, width = image.shape[:2]
    grey = image.astype(float).mean(axis=-1)
    count = int(0.25 / side)
    for i in range(-count, count):
        for j in range(-count, count):
            centre = np.array([(i + 0.5) * side, (j + 0.5) * side, z])
            if max(abs(centre[0]), abs(centre[1])) * 1e3 < FAR_MM:
                continue
            col, row = np.round(renderer.project(centre)).astype(int)
            if 3 <= col < width - 3 and 0.3 * height <= row < (1.0 - LEGEND_BAND) * height:
                levels[(i + j) % 2].append(grey[row - 1:row + 2, col - 1:col + 2].mean())
    assert min(len(v) for v in levels.values()) > 10, 'too few floor squares in view'
    return float(np.mean(levels[1]) - np.mean(levels[0]))


def test_the_floor_is_a_checker_of_10_mm_squares_under_the_legs(config, media):
    video, _ = media
    toe_radius = 1.5 * config.robot.link_radius
    z = floor_height(config.robot, toe_radius)
    # Under the toes of the hanging legs, the lowest a toe reaches.
    assert z == pytest.approx(-sum(config.robot.link_lengths[1:]) - toe_radius)
    with MotionRenderer(config, VIDEO_SIZE) as renderer:
        contrast = [_square_contrast(frame, renderer, z, FLOOR_SQUARE_MM)
                    for frame in video[::10]]
        doubled = _square_contrast(video[0], renderer, z, 2 * FLOOR_SQUARE_MM)
    assert all(abs(c) > 12.0 for c in contrast), contrast
    assert len({np.sign(c) for c in contrast}) == 1     # the same squares light in every frame
    assert abs(doubled) < 0.3 * abs(contrast[0]), (doubled, contrast[0])


def test_the_legend_names_the_legs_in_their_colours(config, media):
    _, still = media
    with MotionRenderer(config, VIDEO_SIZE) as renderer:
        entries = dict(legend_entries(config.robot, renderer.model))
    assert set(entries) >= {'right leg', 'left leg', f'floor: {FLOOR_SQUARE_MM} mm squares'}
    band = still[round((1.0 - LEGEND_BAND) * still.shape[0]):, : still.shape[1] // 2]
    for leg in LEG_RGB:
        swatch = np.all(band == np.array(entries[f'{leg} leg'], dtype=np.uint8), axis=-1)
        assert swatch.sum() > 100, f'no {leg} leg swatch in the legend'
        np.testing.assert_allclose(np.array(entries[f'{leg} leg']) / 255.0, LEG_RGB[leg],
                                   atol=1 / 255)


def test_the_floor_is_in_the_rendered_model_only(config):
    rendered = scene_model(config)
    floor = rendered.geom(FLOOR_GEOM)
    assert floor.contype[0] == 0 and floor.conaffinity[0] == 0
    plant = load_model(config.robot, timestep=config.plant.timestep,
                       hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
    np.testing.assert_array_equal(rendered.body_mass, plant.body_mass)
    names = [plant.geom(k).name for k in range(plant.ngeom)]
    assert FLOOR_GEOM not in names
    # Contacts are off in the fixed base's physics; the floor could not collide anyway.
    assert plant.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT
