"""
Make the README's pictures of the floating biped from a `biped_floating` folder.

Usage: ``python tools/readme_floating.py runs/floating-<timestamp>/sway`` (a folder written
by ``biped_floating MOTION -o DIR --video``), or ``make readme-floating``, which takes the
newest sway of `make floating`. Writes ``docs/figures/floating_<motion>.gif`` (the video as
:mod:`readme_motion` makes its GIF: every third frame, 480 px wide, looping, the legs' and the
marks' colours kept in its palette) and
``docs/figures/floating_<motion>_zmp.png`` (the ZMP figure, 960 px wide).
"""

import json
import sys
from pathlib import Path

from PIL import Image

from biped_control.report.motion_html import LEG_RGB
from biped_sim.floating import overlays
from readme_motion import TARGET, gif_frames, write_gif

VIDEO, ZMP, SUMMARY = 'motion.mp4', 'zmp_path.png', 'summary.json'
FIGURE_WIDTH = 960   # px, the ZMP figure in the README


def main(argv: list[str], target: Path = TARGET) -> int:
    """Write the GIF and the ZMP figure of the folder `argv[0]` into `target`."""
    if len(argv) != 1:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    run = Path(argv[0])
    for name in (VIDEO, ZMP, SUMMARY):
        if not (run / name).is_file():
            print(f'error: {run / name} not found (run make floating first)', file=sys.stderr)
            return 1
    motion = json.loads((run / SUMMARY).read_text())['motion']
    target.mkdir(parents=True, exist_ok=True)
    gif, figure = target / f'floating_{motion}.gif', target / f'floating_{motion}_zmp.png'
    frames, fps = gif_frames(run / VIDEO)
    marks = (*LEG_RGB.values(), overlays.COM_RGB, overlays.ZMP_RGB, overlays.POLYGON_RGB,
             overlays.FORCE_RGB, overlays.PUSH_RGB)
    write_gif(frames, fps, gif, keep=[tuple(round(255 * c) for c in rgb) for rgb in marks])
    with Image.open(run / ZMP) as image:
        height = round(image.height * FIGURE_WIDTH / image.width)
        image.convert('RGB').resize((FIGURE_WIDTH, height), Image.LANCZOS).save(
            figure, optimize=True)
    for path in (gif, figure):
        print(f'wrote {path} ({path.stat().st_size / 1e3:.0f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
