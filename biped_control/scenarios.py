"""Named trajectories built from the configuration, shared by the planner and the studies."""

from __future__ import annotations

from biped_control.config import PlannerConfig
from biped_control.trajectory import Quintic, quintic


def paper_sweep(planner: PlannerConfig) -> Quintic:
    """Return the paper's sweep (eqs. 11-15): a quintic over every joint's range, both legs."""
    return quintic(planner.sweep_start(), planner.sweep_goal(), planner.sweep_duration,
                   t0=planner.sweep_start_time)
