"""biped_sim: the MuJoCo plant of the biped, generated from the one robot description."""

from biped_sim.closed_loop import ClosedLoopResult, run_closed_loop
from biped_sim.mjcf import build_mjcf

__all__ = ['ClosedLoopResult', 'build_mjcf', 'run_closed_loop']
