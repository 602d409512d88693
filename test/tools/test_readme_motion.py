"""
tools/readme_motion.py: the README's GIF keeps the run's pace and order, and the still its look.

The truth is a video made here: each frame a flat grey whose level is its index, so the GIF's
frames say which video frames they are.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from PIL import Image

from helpers import REPO

TOOL = REPO / 'tools' / 'readme_motion.py'
FPS = 30.0
FRAMES = 31
SIZE = (320, 240)


def _tool():
    spec = importlib.util.spec_from_file_location('readme_motion', TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _run_folder(folder: Path) -> None:
    """Write a motion.mp4 of FRAMES grey frames (level 8 k) and a robot.png into `folder`."""
    folder.mkdir()
    writer = imageio_ffmpeg.write_frames(str(folder / 'motion.mp4'), SIZE, fps=FPS,
                                         quality=10)
    writer.send(None)
    for k in range(FRAMES):
        writer.send(np.full((SIZE[1], SIZE[0], 3), 8 * k, dtype=np.uint8))
    writer.close()
    still = np.zeros((480, 640, 3), dtype=np.uint8)
    still[:, :320] = (217, 84, 26)
    Image.fromarray(still).save(folder / 'robot.png')


def test_gif_keeps_every_third_frame_at_the_runs_pace(tmp_path):
    tool = _tool()
    run, target = tmp_path / 'run', tmp_path / 'docs'
    _run_folder(run)
    assert tool.main([str(run)], target) == 0
    with Image.open(target / tool.GIF) as gif:
        assert gif.n_frames == -(-FRAMES // tool.STEP)
        assert gif.width == tool.WIDTH and gif.info['loop'] == 0
        levels = []
        for k in range(gif.n_frames):
            gif.seek(k)
            # Each GIF frame lasts as long as the video frames it stands for.
            assert gif.info['duration'] == round(1000 * tool.STEP / FPS)
            levels.append(float(np.asarray(gif.convert('L')).mean()))
    np.testing.assert_allclose(levels, 8 * tool.STEP * np.arange(len(levels)), atol=6)
    with Image.open(target / tool.STILL) as still:
        assert still.width == tool.STILL_WIDTH
        left = np.asarray(still.convert('RGB'))[:, : still.width // 2 - 4].reshape(-1, 3)
        np.testing.assert_allclose(left.mean(axis=0), (217, 84, 26), atol=2)


def test_a_folder_without_a_video_is_refused(tmp_path, capsys):
    tool = _tool()
    (tmp_path / 'run').mkdir()
    assert tool.main([str(tmp_path / 'run')], tmp_path / 'docs') == 1
    assert 'motion.mp4 not found' in capsys.readouterr().err
