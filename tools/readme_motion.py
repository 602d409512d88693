"""
Make the README's pictures of the robot from a run folder: the sweep as a GIF, and the still.

Usage: ``python tools/readme_motion.py runs/<timestamp>`` (a folder written by `make demo`,
with its ``motion.mp4`` and ``robot.png``), or ``make readme-motion``, which takes the newest
run. Writes ``docs/figures/motion.gif`` (the sweep at the run's pace: every STEP-th frame of
the video, scaled to WIDTH px, looping) and ``docs/figures/robot.png``.
"""

import sys
from pathlib import Path
from typing import Sequence

import imageio.v2 as imageio
import numpy as np
from PIL import Image

VIDEO, STILL, GIF = 'motion.mp4', 'robot.png', 'motion.gif'
WIDTH = 480          # px, GIF width
STILL_WIDTH = 720    # px, still width in the README
PALETTE_COLOURS = 192
KEEP_SHARE = 0.01    # the band of a colour kept in the palette, as a share of the frames
STEP = 3             # keep every STEP-th video frame: 30 fps -> 10 fps (GIF delays are in 10 ms)
TARGET = Path(__file__).resolve().parent.parent / 'docs' / 'figures'


def gif_frames(video: Path, width: int = WIDTH, step: int = STEP) -> tuple[list, float]:
    """Return the video's frames, every `step`-th, scaled to `width`, and their fps."""
    reader = imageio.get_reader(video, format='FFMPEG')
    try:
        fps = reader.get_meta_data()['fps'] / step
        frames = []
        for k, frame in enumerate(reader.iter_data()):
            if k % step == 0:
                image = Image.fromarray(np.asarray(frame))
                height = round(image.height * width / image.width)
                frames.append(image.resize((width, height), Image.LANCZOS))
    finally:
        reader.close()
    return frames, fps


def write_gif(frames: list, fps: float, path: Path, keep: Sequence[Sequence[int]] = ()) -> None:
    """
    Write `frames` as a looping GIF at `fps`, on one palette of them all (no flicker).

    The colours `keep` (rgb 0..255) get entries of their own: small marks of a colour (a
    force arrow, the CoM) would otherwise be merged into a larger area's colour.
    """
    rows = [np.asarray(frame) for frame in frames]
    if keep:
        # A band of each colour the size of KEEP_SHARE of the frames.
        band = max(1, round(KEEP_SHARE * len(rows) * rows[0].shape[0]))
        rows += [np.full((band, rows[0].shape[1], 3), rgb, dtype=np.uint8) for rgb in keep]
    montage = Image.fromarray(np.vstack(rows))
    palette = montage.quantize(colors=PALETTE_COLOURS, method=Image.Quantize.MEDIANCUT)
    quantized = [frame.quantize(palette=palette, dither=Image.Dither.NONE) for frame in frames]
    quantized[0].save(path, save_all=True, append_images=quantized[1:], loop=0,
                      duration=round(1000.0 / fps), optimize=True, disposal=1)


def main(argv: list[str], target: Path = TARGET) -> int:
    """Write GIF and STILL of the run folder `argv[0]` into `target`."""
    if len(argv) != 1:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    run = Path(argv[0])
    for name in (VIDEO, STILL):
        if not (run / name).is_file():
            print(f'error: {run / name} not found (run make demo first)', file=sys.stderr)
            return 1
    target.mkdir(parents=True, exist_ok=True)
    frames, fps = gif_frames(run / VIDEO)
    write_gif(frames, fps, target / GIF)
    with Image.open(run / STILL) as still:
        height = round(still.height * STILL_WIDTH / still.width)
        still.convert('RGB').resize((STILL_WIDTH, height), Image.LANCZOS).save(
            target / STILL, optimize=True)
    for name in (GIF, STILL):
        size = (target / name).stat().st_size
        print(f'wrote {target / name} ({size / 1e3:.0f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
