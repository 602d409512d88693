"""The console script of `mujoco_plant`: Ctrl-C while it imports ends quietly (exit 130)."""

from biped_control.entry import run_quietly


def mujoco_plant() -> int:
    """Run `mujoco_plant` (see :mod:`biped_control.entry`)."""
    return run_quietly('biped_sim.plant_node')
