"""
Make the README's picture of the robots from their URDFs: each drawn by its own meshes.

Usage: ``python tools/readme_robots.py`` (``make readme`` calls it). Writes
``docs/figures/robots.png``: UR5, Franka Panda (fingers held), Solo12 (base fixed) and
Talos's legs from example-robot-data, each at the middle of its joints' ranges, rendered
offscreen by MuJoCo as ``biped_report --video`` draws a robot's run (its meshes where their
files are here, sticks elsewhere, the checker floor), side by side, each captioned with its
name and joint count.
"""

from __future__ import annotations

import importlib.metadata
import sys
from pathlib import Path

import numpy as np
from PIL import Image

from readme_motion import TARGET

NAME = 'robots.png'
TILE = (460, 340)           # px, each robot's picture (its legend fits)
#: (caption, URDF in example-robot-data's robots/, joints that move, joints held)
ROBOTS = (
    ('UR5', 'ur_description/urdf/ur5_robot.urdf', None, ()),
    ('Panda', 'panda_description/urdf/panda.urdf', None, ('panda_finger_joint*',)),
    ('Solo12', 'solo_description/robots/solo12.urdf', None, ()),
    ("Talos's legs", 'talos_data/robots/talos_reduced.urdf', ('leg_*',), ()),
)


def robots_dir() -> Path:
    """Return example-robot-data's robots/ folder (the wheel requirements.txt installs)."""
    wheel = importlib.metadata.distribution('example-robot-data')
    return Path(wheel.locate_file('cmeel.prefix/share/example-robot-data/robots'))


def robot_tile(caption: str, path: Path, joints, hold) -> Image.Image:
    """Render one robot at the middle of its ranges, captioned."""
    from biped_control.any_robot import load_urdf
    from biped_sim.any_robot_render import RobotRenderer

    robot = load_urdf(path, joints=joints, hold=hold)
    q = np.array([0.5 * (joint.lower + joint.upper) for joint in robot.joints])
    with RobotRenderer(robot, q[None], TILE) as renderer:
        return Image.fromarray(renderer.caption(renderer.render(q),
                                                f'{caption}: {len(robot.joints)} joints'))


def main(argv: list[str], target: Path = TARGET) -> int:
    """Write NAME into `target`."""
    if argv:
        print(__doc__.strip(), file=sys.stderr)
        return 2
    try:
        folder = robots_dir()
    except importlib.metadata.PackageNotFoundError:
        print('error: example-robot-data is not installed (pip install -r requirements.txt)',
              file=sys.stderr)
        return 1
    tiles = [robot_tile(caption, folder / relative, joints, hold)
             for caption, relative, joints, hold in ROBOTS]
    strip = Image.new('RGB', (TILE[0] * len(tiles), TILE[1]), 'white')
    for k, tile in enumerate(tiles):
        strip.paste(tile, (k * TILE[0], 0))
    target.mkdir(parents=True, exist_ok=True)
    strip.save(target / NAME, optimize=True)
    print(f'wrote {target / NAME} ({(target / NAME).stat().st_size / 1e3:.0f} kB)')
    return 0


if __name__ == '__main__':
    sys.exit(main(sys.argv[1:]))
