"""Named trajectories built from the configuration, shared by the planner and the studies."""

from __future__ import annotations

import numpy as np

from biped_control.config import PlannerConfig, RobotDescription
from biped_control.trajectory import Quintic, quintic


def paper_sweep(robot: RobotDescription, planner: PlannerConfig) -> Quintic:
    """
    Return the paper's sweep (Section IV, eqs. 11-15): every joint over its full range.

    A quintic on both legs from the lower to the upper joint limits of `robot`, taking
    ``planner.sweep_duration`` from sim time ``planner.sweep_start_time``. The limits are the
    one copy of the sweep's end points, so it starts and ends exactly on them. With the
    paper's limits (-45, -15, 0, 0, -20) to (45, 100, 45, 120, 40) deg and 5 s,
    ``np.degrees(coefficients)`` are the printed ones, e.g.
    q1 = -45 + 7.2 t^3 - 2.16 t^4 + 0.1728 t^5.
    """
    return quintic(np.tile(robot.lower_limits, 2), np.tile(robot.upper_limits, 2),
                   planner.sweep_duration, t0=planner.sweep_start_time)
