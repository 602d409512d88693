"""
motion.mp4 and robot.png: the recorded states rendered by MuJoCo, at the run's pace.

The video is read back with imageio (its own ffmpeg reader, not the writer's code); its frames
are checked against frames rendered here from the states the test picks itself by stamp (the
newest state not after k / fps), so a video of the wrong states, the wrong pace or a frozen
robot fails. The report path is run on a bag of the real pipeline (`biped_launch --record`),
once with EGL and once with an OpenGL backend that cannot work here, which must cost the video
and the still only, in one line.
"""

import json
import math
import os
import signal
import subprocess
import sys
from pathlib import Path

import imageio.v2 as imageio
import numpy as np
import pytest
from PIL import Image

from biped_control.config import load_config
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE
from biped_control.report.motion_frames import HOLD, SWEEP, sample_motion
from biped_control.report.motion_html import HTML_FILE, LEG_RGB
from biped_control.scenarios import paper_sweep
from biped_sim import run_closed_loop
from biped_sim.render import (
    STILL_FILE, STILL_SIZE, VIDEO_FILE, VIDEO_SIZE, MotionRenderer, still_pose,
    write_motion_media)
from helpers.ros_harness import NodeProcess
from helpers.view_pixels import hue_pixels

FPS = 30.0
RUN_S = 1.0                # s of sim time simulated in process (the sweep is moving)
BAG_S = 1.0                # s of sim time recorded by the pipeline
LAUNCH_TIMEOUT = 120.0     # s (wall)
REPORT_TIMEOUT = 180.0     # s (wall)


# -- in process: a short closed-loop run ------------------------------------------------------
@pytest.fixture(scope='module')
def config():
    return load_config()


@pytest.fixture(scope='module')
def run(config):
    """Simulate the first second of the paper's sweep (1 kHz states, as a bag has them)."""
    sweep = paper_sweep(config.robot, config.planner)
    result = run_closed_loop(sweep, RUN_S, config=config, terms=False)
    return result, sweep.to_knots().to_rows()


@pytest.fixture(scope='module')
def frames(run, config):
    result, plan = run
    return sample_motion(result.t, result.q, plan, config.robot, FPS)


@pytest.fixture(scope='module')
def media(frames, config, tmp_path_factory):
    out = tmp_path_factory.mktemp('media')
    section = write_motion_media(out, frames, config)
    assert 'unavailable' not in section, section['unavailable']
    return out, section


@pytest.fixture(scope='module')
def decoded(media):
    out, _ = media
    reader = imageio.get_reader(out / VIDEO_FILE, format='FFMPEG')
    try:
        meta = reader.get_meta_data()
        return meta, np.stack(list(reader.iter_data()))
    finally:
        reader.close()


@pytest.fixture(scope='module')
def renderer(config):
    with MotionRenderer(config, VIDEO_SIZE) as r:
        yield r


def test_video_has_a_frame_per_tick_of_the_run(run, decoded, media):
    result, _ = run
    meta, video = decoded
    expected = math.floor((result.t[-1] - result.t[0]) * FPS + 1e-9) + 1
    assert len(video) == expected == media[1]['frames']
    assert video.shape[1:] == (VIDEO_SIZE[1], VIDEO_SIZE[0], 3)
    assert meta['fps'] == pytest.approx(FPS)
    assert meta['codec'] == 'h264'


def _state_at(result, t: float) -> int:
    """Return the newest recorded state stamped at or before `t` (found here, independently)."""
    return int(np.flatnonzero(result.t <= t + 1e-9)[-1])


@pytest.mark.parametrize('k', [0, 7, 16, 30])
def test_frames_are_the_recorded_states_at_the_runs_pace(k, run, frames, decoded, renderer):
    result, _ = run
    _, video = decoded
    t = result.t[0] + k / FPS
    i = _state_at(result, t)
    assert frames.state_index[k] == i and frames.t[k] == pytest.approx(t)
    # The state's joint angles put into MuJoCo give the frame, bit for bit, caption included.
    expected = renderer.caption(renderer.render(result.q[i]), f't = {t:6.3f} s   {SWEEP}')
    np.testing.assert_array_equal(renderer.frame(frames, k), expected)
    # The encoded frame is that image up to the codec's loss, and far from another state's
    # where the two differ (the links that moved; the backdrop carries no information).
    t_other = t + 0.5 if t + 0.5 <= RUN_S else t - 0.5
    other = renderer.render(result.q[_state_at(result, t_other)]).astype(float)
    moved = np.abs(expected - other).sum(axis=-1) > 60.0
    assert moved.sum() > 500
    decoded_k = video[k].astype(float)
    assert np.mean(np.abs(decoded_k - expected)) < 2.0
    near = np.abs(decoded_k - expected).sum(axis=-1)[moved].mean()
    far = np.abs(decoded_k - other).sum(axis=-1)[moved].mean()
    assert near < 0.25 * far, (near, far)


def _changed(a: np.ndarray, b: np.ndarray) -> int:
    """Count the pixels below the caption that differ by far more than the codec's loss."""
    below = round(0.1 * a.shape[0])     # the caption (time, phase) changes every frame
    diff = np.abs(a[below:].astype(float) - b[below:].astype(float)).sum(axis=-1)
    return int(np.sum(diff > 60.0))


def test_the_robot_moves_over_the_sweep(decoded):
    _, video = decoded
    # The quintic starts at rest: the first two frames are the same picture up to the codec,
    # while over the first second whole links move (t^3: slowly, then faster).
    assert _changed(video[0], video[1]) < 20
    assert _changed(video[0], video[len(video) // 2]) > 100
    assert _changed(video[len(video) // 2], video[-1]) > 1000
    for leg in LEG_RGB:
        assert hue_pixels(video[0], LEG_RGB[leg]) > 200
        assert hue_pixels(video[-1], LEG_RGB[leg]) > 200


def test_still_shows_both_legs_at_mid_sweep(media, config, renderer):
    out, section = media
    with Image.open(out / STILL_FILE) as image:
        assert image.format == 'PNG' and image.size == STILL_SIZE
        still = np.asarray(image.convert('RGB'))
    for leg in LEG_RGB:
        assert hue_pixels(still, LEG_RGB[leg]) > 1000, f'the {leg} leg is not in {STILL_FILE}'
    assert section['still'] == STILL_FILE
    # Mid-sweep: half-way between the limits, which the video starts on.
    q = still_pose(config.robot)
    np.testing.assert_allclose(q[:5], 0.5 * (config.robot.lower_limits
                                             + config.robot.upper_limits))
    np.testing.assert_allclose(q[5:], q[:5])


def test_phases_follow_the_plan(config):
    sweep = paper_sweep(config.robot, config.planner)
    t = np.arange(0, 6001) / 1000.0
    q = np.tile(config.robot.lower_limits, 2) * np.ones((len(t), 1))
    motion = sample_motion(t, q, sweep.to_knots().to_rows(), config.robot, FPS)
    end = sweep.end_time
    assert all(p == (SWEEP if tk < end else HOLD) for tk, p in zip(motion.t, motion.phase))
    assert set(sample_motion(t, q, None, config.robot, FPS).phase) == {HOLD}


def test_an_unusable_gl_backend_is_refused_in_one_exception(tmp_path):
    script = ('from biped_control.config import load_config\n'
              'from biped_sim.render import MotionRenderer, RenderUnavailable\n'
              'try:\n    MotionRenderer(load_config())\n'
              'except RenderUnavailable as err:\n    print(err)\n')
    proc = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                          timeout=120, env={**os.environ, 'MUJOCO_GL': 'osmesa'})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.startswith('no OpenGL context') and "MUJOCO_GL='osmesa'" in proc.stdout


# -- through biped_report on a recorded bag -----------------------------------------------------
@pytest.fixture(scope='module')
def recorded_bag(tmp_path_factory) -> Path:
    """Record the real pipeline: `biped_launch --duration 1 --record`."""
    root = tmp_path_factory.mktemp('recorded')
    bag = root / 'bag'
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(BAG_S), '--record', str(bag)], root / 'launch.log')
    try:
        launch.proc.wait(LAUNCH_TIMEOUT)
    except subprocess.TimeoutExpired:
        launch.stop(signal.SIGINT, grace=15.0)
        pytest.fail(f'biped_launch --record did not finish within {LAUNCH_TIMEOUT:g} s:\n'
                    f'{launch.log()[-4000:]}')
    code = launch.stop()
    if code != 0 or not (bag / 'metadata.yaml').is_file():
        pytest.fail(f'biped_launch --record failed (exit code {code}):\n{launch.log()[-4000:]}')
    return bag


def _report(bag: Path, out: Path, gl: str | None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    env.pop('MUJOCO_GL', None)
    if gl is not None:
        env['MUJOCO_GL'] = gl
    return subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', str(bag), '-o',
                           str(out), '--video', '--animation'], capture_output=True, text=True,
                          timeout=REPORT_TIMEOUT, env=env)


def test_the_report_writes_the_video_the_still_and_the_page(recorded_bag, tmp_path):
    out = tmp_path / 'report'
    proc = _report(recorded_bag, out, None)        # EGL chosen by the tool itself
    assert proc.returncode == 0, proc.stderr
    for name in (VIDEO_FILE, STILL_FILE, HTML_FILE):
        assert (out / name).is_file() and f'wrote {out / name}' in proc.stdout
    motion = json.loads((out / SUMMARY_FILE).read_text())['motion']
    duration = motion['sim_time_s']['end'] - motion['sim_time_s']['start']
    assert duration == pytest.approx(BAG_S, abs=1 / FPS)
    reader = imageio.get_reader(out / VIDEO_FILE, format='FFMPEG')
    try:
        assert reader.count_frames() == motion['frames'] == math.floor(BAG_S * FPS + 1e-9) + 1
    finally:
        reader.close()
    text = (out / REPORT_FILE).read_text()
    assert f'({STILL_FILE})' in text and f'({VIDEO_FILE})' in text and f'({HTML_FILE})' in text


def test_without_a_gl_context_the_report_says_so_in_one_line(recorded_bag, tmp_path):
    out = tmp_path / 'report'
    proc = _report(recorded_bag, out, 'osmesa')    # a valid backend without its library here
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if 'no video or still' in line]
    assert len(lines) == 1 and 'no OpenGL context' in lines[0], proc.stderr
    assert 'Traceback' not in proc.stderr
    assert not (out / VIDEO_FILE).exists() and not (out / STILL_FILE).exists()
    for name in (HTML_FILE, REPORT_FILE, SUMMARY_FILE, 'fig08_input_trajectory.png'):
        assert (out / name).is_file(), name
    summary = json.loads((out / SUMMARY_FILE).read_text())
    assert summary['motion']['video']['unavailable'].startswith('no OpenGL context')
    report_lines = [line for line in (out / REPORT_FILE).read_text().splitlines()
                    if line.startswith('No video or still')]
    assert len(report_lines) == 1
