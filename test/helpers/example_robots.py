"""
Robots of example-robot-data (a PyPI wheel of URDFs with meshes, offline) for the URDF path.

Each case names a URDF of the wheel and the selection that makes it a robot the pipeline
drives: UR5 as it is, Panda with its fingers held, Solo12 with its base fixed (its URDF has
no free joint), Talos's legs (every other joint held).
"""

from __future__ import annotations

import importlib.metadata
from dataclasses import dataclass, field
from pathlib import Path

import pytest


@dataclass(frozen=True)
class ExampleRobot:
    """One robot of the wheel: its URDF's path in the wheel and the joints that move."""

    name: str
    relative: str
    joints: tuple[str, ...] | None = None
    hold: tuple[str, ...] = field(default=())
    dof: int = 0

    @property
    def path(self) -> Path:
        """The URDF's path; skip (with the reason) where the wheel is not installed."""
        return robots_dir() / self.relative


EXAMPLES = (
    ExampleRobot('ur5', 'ur_description/urdf/ur5_robot.urdf', dof=6),
    ExampleRobot('panda', 'panda_description/urdf/panda.urdf', hold=('panda_finger_joint*',),
                 dof=7),
    ExampleRobot('solo12', 'solo_description/robots/solo12.urdf', dof=12),
    ExampleRobot('talos_legs', 'talos_data/robots/talos_reduced.urdf', joints=('leg_*',),
                 dof=12),
)


def robots_dir() -> Path:
    """Return the wheel's robots/ directory, or skip saying why."""
    try:
        wheel = importlib.metadata.distribution('example-robot-data')
    except importlib.metadata.PackageNotFoundError:
        pytest.skip('example-robot-data is not installed (requirements.txt installs it)')
    return Path(wheel.locate_file('cmeel.prefix/share/example-robot-data/robots'))
