"""
`biped_urdf`: write the robot's URDF (for RViz, Foxglove, robot_state_publisher).

    biped_urdf [-o FILE] [--params-file PATH]

The URDF is generated from a parameter file (default: the installed `config/biped.yaml`) by
:func:`biped_control.urdf.build_urdf`, the same description the Pinocchio and MuJoCo models
come from, with the description's joint limits. Without ``-o`` it goes to stdout. A bad
parameter file gives one line and status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from biped_control.config import ConfigError, load_config
from biped_control.urdf import build_urdf


def main(argv: list[str] | None = None) -> int:
    """Write the URDF; exit 2 on a bad parameter file, 1 if the output cannot be written."""
    parser = argparse.ArgumentParser(
        prog='biped_urdf', description='Write the URDF of the biped, generated from a ROS '
        'parameter file (the robot_description that RViz and Foxglove show).')
    parser.add_argument('-o', '--output', type=Path, default=None,
                        help='URDF file to write (default: stdout)')
    parser.add_argument('--params-file', type=Path, default=None,
                        help='ROS parameter file (default: the installed config/biped.yaml)')
    args = parser.parse_args(argv)
    try:
        text = build_urdf(load_config(args.params_file).robot)
    except (ConfigError, OSError) as err:
        print(f'biped_urdf: {err}', file=sys.stderr)
        return 2
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        args.output.write_text(text)
    except OSError as err:
        print(f'biped_urdf: cannot write {args.output}: {err.strerror}', file=sys.stderr)
        return 1
    print(f'wrote {args.output}', file=sys.stderr)
    return 0


if __name__ == '__main__':
    sys.exit(main())
