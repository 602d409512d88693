"""
Copy a report's figures, scaled down, into docs/figures/ for the README.

Usage: ``python tools/readme_figures.py runs/<timestamp>`` (a folder written by `make demo`).

The copies keep every colour: full RGB, losslessly compressed (PNG ``optimize``, no palette
quantisation, which turned the blue teal and the ankle's purple grey).
"""

import sys
from pathlib import Path

from PIL import Image

FIGURES = ('fig08_input_trajectory.png', 'fig09_gravity_torque.png',
           'fig10_coriolis_centrifugal_torque.png', 'fig11_total_torque.png',
           'fig12_actual_trajectory.png', 'tracking_error.png', 'workspace.png',
           'disturbance_study.png', 'inertial_torque.png', 'frames.png', 'gain_rule.png')
WIDTH = 900  # px, README width
TARGET = Path(__file__).resolve().parent.parent / 'docs' / 'figures'


def main(argv: list[str], target: Path = TARGET) -> int:
    """Scale every figure of the run folder `argv[0]` to WIDTH px into `target`."""
    if len(argv) != 1:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    run = Path(argv[0])
    target.mkdir(parents=True, exist_ok=True)
    for name in FIGURES:
        source = run / name
        if not source.is_file():
            print(f'error: {source} not found (run make demo first)', file=sys.stderr)
            return 1
        with Image.open(source) as image:
            height = round(image.height * WIDTH / image.width)
            small = image.convert('RGB').resize((WIDTH, height), Image.LANCZOS)
            small.save(target / name, optimize=True)
        print(f'wrote {target / name}')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
