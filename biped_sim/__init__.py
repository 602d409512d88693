"""
biped_sim: the MuJoCo plant of the biped, generated from the one robot description.

:mod:`.mjcf` (the MuJoCo model), :mod:`.plant` (the physics), :mod:`.plant_machine` (the
plant's phases and stepping rules, DDS-free) and :mod:`.plant_node` (the node wiring it to
topics); :mod:`.closed_loop` (plant and control law in one process) and :mod:`.render`
(offscreen video); :mod:`.floating` (the floating base: plant, node, loop, push recovery, bag
and report); :mod:`.study` (parameter studies and the paper's discussion measured);
:mod:`.cli` (the tools `biped_closed_loop`, `biped_floating`, `biped_report`,
`biped_study`).
`run_closed_loop`, `ClosedLoopResult` and `build_mjcf` are imported on first use, so that a
tool's ``--help`` does not load MuJoCo and Pinocchio.
"""

from typing import Any

__all__ = ['ClosedLoopResult', 'build_mjcf', 'run_closed_loop']


def __getattr__(name: str) -> Any:
    """Import the public names from their modules when first asked for."""
    if name in ('ClosedLoopResult', 'run_closed_loop'):
        from biped_sim import closed_loop
        return getattr(closed_loop, name)
    if name == 'build_mjcf':
        from biped_sim import mjcf
        return mjcf.build_mjcf
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
