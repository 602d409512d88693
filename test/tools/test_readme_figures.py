"""
tools/readme_figures.py keeps the figures' colours: no palette, matplotlib's blue stays blue.

The truth is the source image itself: a flat patch of each of matplotlib's line colours and a
smooth gradient (far more than 128 colours) must come out unchanged, up to resampling.
"""

from __future__ import annotations

import importlib.util

import numpy as np
from PIL import Image

from helpers import REPO

TOOL = REPO / 'tools' / 'readme_figures.py'
#: matplotlib's C0..C4 (blue, orange, green, red, purple), the joints' line colours.
COLOURS = ((0x1f, 0x77, 0xb4), (0xff, 0x7f, 0x0e), (0x2c, 0xa0, 0x2c), (0xd6, 0x27, 0x28),
           (0x94, 0x67, 0xbd))


def _tool():
    spec = importlib.util.spec_from_file_location('readme_figures', TOOL)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _source(width: int, height: int) -> np.ndarray:
    """Five flat colour bands over a gradient of 256 x 256 colours, (height, width, 3)."""
    y, x = np.mgrid[0:height, 0:width]
    image = np.stack([255 * x // width, 255 * y // height, np.full_like(x, 128)], axis=-1)
    band = width // 10
    for k, colour in enumerate(COLOURS):
        image[: height // 2, (2 * k) * band:(2 * k + 1) * band] = colour
    return image.astype(np.uint8)


def test_copies_keep_every_colour(tmp_path):
    tool = _tool()
    run, target = tmp_path / 'run', tmp_path / 'docs'
    run.mkdir()
    source = _source(1000, 500)
    for name in tool.FIGURES:
        Image.fromarray(source).save(run / name)
    assert tool.main([str(run)], target) == 0
    for name in tool.FIGURES:
        with Image.open(target / name) as image:
            assert image.mode == 'RGB' and image.width == tool.WIDTH
            copy = np.asarray(image)
        assert len(np.unique(copy.reshape(-1, 3), axis=0)) > 1000
        band = tool.WIDTH // 10
        for k, colour in enumerate(COLOURS):
            # The middle of each flat band, away from the resampling's edges.
            patch = copy[40:160, (2 * k) * band + 15:(2 * k + 1) * band - 15]
            np.testing.assert_array_equal(np.unique(patch.reshape(-1, 3), axis=0), [colour])


def test_a_missing_figure_is_one_line_and_exit_1(tmp_path, capsys):
    assert _tool().main([str(tmp_path)], tmp_path / 'docs') == 1
    err = capsys.readouterr().err.strip()
    assert err.startswith('error:') and '\n' not in err
