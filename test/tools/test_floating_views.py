"""
The floating biped's video shows its balance: CoM, ZMP, support polygon, forces, the push.

A standing run pushed sideways (in process, MuJoCo and the whole-body controller) is
rendered through :func:`biped_sim.floating.report.write_floating_video` and read back. The
marks are found by their colours: the contact-force arrows and the CoM in every frame; the
push's arrow and label in the frames while it acts and in none before it; the ZMP's mark and
the magnified top view. The phase written on each frame says hold, then the push with its
force, then after the push.
"""

import imageio.v2 as imageio
import numpy as np
import pytest

from biped_control.config import load_config
from biped_control.floating.motions import make_motion
from biped_control.report.motion_frames import DEFAULT_FPS, frame_times, states_shown
from biped_sim.floating import overlays, report
from biped_sim.floating.loop import Push, run_floating
from biped_sim.render import RenderUnavailable, VIDEO_SIZE

PUSH = Push(force=np.array([0.0, 25.0, 0.0]), start=0.3, duration=0.1)
RUN_S = 0.7                 # s simulated: before, during and after the push
TOLERANCE = 45.0            # rgb distance of a mark's pixels after the codec
LEGENDS = 0.8               # the legends (their swatches have the marks' colours) lie below


def _rgb(colour) -> np.ndarray:
    return 255.0 * np.asarray(colour)


def _count(frame: np.ndarray, colour, tol: float = TOLERANCE) -> int:
    """Count the pixels of `colour` above the legends."""
    scene = frame[: round(LEGENDS * frame.shape[0])].astype(float)
    return int(np.sum(np.linalg.norm(scene - _rgb(colour), axis=-1) < tol))


@pytest.fixture(scope='module')
def run():
    config = report.floating_config(load_config())
    motion = make_motion('stand', config.robot)
    return config, run_floating(motion, duration=RUN_S, config=config, push=PUSH)


@pytest.fixture(scope='module')
def video(run, tmp_path_factory):
    config, result = run
    path = tmp_path_factory.mktemp('floating') / report.VIDEO_FILE
    try:
        count = report.write_floating_video(path, result, config, push=PUSH)
    except RenderUnavailable as err:
        pytest.skip(str(err))
    reader = imageio.get_reader(path, format='FFMPEG')
    try:
        frames = np.stack(list(reader.iter_data()))
    finally:
        reader.close()
    assert len(frames) == count
    return frame_times(float(result.t[0]), float(result.t[-1]), DEFAULT_FPS), frames


def test_the_push_is_drawn_while_it_acts_and_not_before(video):
    times, frames = video
    assert frames.shape[1:] == (VIDEO_SIZE[1], VIDEO_SIZE[0], 3)
    during = [k for k, t in enumerate(times) if PUSH.active(t)]
    before = [k for k, t in enumerate(times) if t < PUSH.start - 0.05]
    assert len(during) >= 2 and before
    pushed = [_count(frames[k], overlays.PUSH_RGB) for k in during]
    calm = [_count(frames[k], overlays.PUSH_RGB) for k in before]
    # The arrow and its "push 25 N" label; before the push only the codec's stray pixels.
    assert min(pushed) > 150 and max(calm) < 20, (pushed, calm)


def test_forces_com_zmp_and_the_top_view_are_drawn_in_every_frame(video):
    _, frames = video
    height, width = frames.shape[1:3]
    for k, frame in enumerate(frames[1:], start=1):
        assert _count(frame, overlays.FORCE_RGB) > 150, f'frame {k}: no force arrows'
        assert _count(frame, overlays.COM_RGB) > 40, f'frame {k}: no CoM'
        assert _count(frame, overlays.ZMP_RGB) > 10, f'frame {k}: no ZMP'
        # The top view: a white square in the top-right corner with the ZMP's path in it.
        inset = frame[: round(0.3 * height), round(0.7 * width):]
        assert np.mean(inset.astype(float).mean(axis=-1) > 240) > 0.4, f'frame {k}: no inset'
        assert _count(inset, overlays.ZMP_RGB) + _count(inset, overlays.COM_RGB) > 10


def test_the_phase_says_hold_the_push_and_after_it(run):
    _, result = run
    times = frame_times(float(result.t[0]), float(result.t[-1]), DEFAULT_FPS)
    labels = overlays.phase_labels(result, states_shown(result.t, times), PUSH)
    for t, label in zip(times, labels):
        if t < PUSH.start:
            assert label == 'stand: hold', (t, label)
        elif PUSH.active(t):
            assert label == 'stand: hold, push 25 N', (t, label)
        else:
            assert label == 'stand: hold, after the push', (t, label)


def test_a_centre_of_pressure_is_where_the_moment_about_the_sole_puts_it():
    sole = np.array([0.1, -0.05, 0.0])
    point = sole + np.array([0.004, -0.002, 0.0])
    force = np.array([3.0, -1.0, 150.0])
    wrench = np.concatenate([force, np.cross(point - sole, force)])
    np.testing.assert_allclose(overlays.pressure_centre(sole, wrench), point, atol=1e-15)
    assert np.isnan(overlays.pressure_centre(sole, np.zeros(6))).all()
