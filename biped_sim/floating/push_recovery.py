"""
The largest push the standing floating biped survives, by bisection on the in-process loop.

A push is a force at the torso for PUSH_DURATION s from PUSH_START (the soles have settled by
then) in one horizontal direction; the robot survives it when the controller reports no fall
within the watch time after the push starts (:func:`biped_sim.floating.loop.run_floating`,
the ``stand`` motion). The force is bracketed by doubling from FIRST_PUSH, then bisected down
to a resolution. Runs are deterministic, so the runs at both ends of the final bracket are
the ones kept: the largest survived and the smallest fatal push.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from biped_control.config import BipedConfig, RobotDescription
from biped_control.floating.motions import make_motion
from biped_sim.floating.loop import FloatingResult, Push, run_floating

PUSH_DURATION = 0.1     # s
PUSH_START = 0.5        # s, after the soles settled
PUSH_WATCH = 1.5        # s of standing after the push starts
FIRST_PUSH = 50.0       # N, the first force tried
RESOLUTION = 1.0        # N, width of the final bracket
#: Horizontal push directions (world axes) by label.
DIRECTIONS = {'forward': np.array([1.0, 0.0, 0.0]), 'sideways': np.array([0.0, 1.0, 0.0])}


@dataclass(frozen=True)
class PushBound:
    """The bisection's result in one direction: the last bracket and its two runs."""

    direction: np.ndarray      # (3,) unit, world axes
    survived: float            # N, the largest force survived (0: none tried survived)
    fatal: float               # N, the smallest force that felled the robot
    survived_run: FloatingResult
    fatal_run: FloatingResult
    runs: int                  # simulations the search took

    @property
    def fall(self) -> str:
        """The controller's fall line of the smallest fatal push."""
        return self.fatal_run.fall or ''


def pushed_stand(description: RobotDescription, force: np.ndarray, *,
                 watch: float = PUSH_WATCH, config: BipedConfig | None = None
                 ) -> FloatingResult:
    """Run the ``stand`` motion with `force` (3,) [N] at the torso from PUSH_START on."""
    return run_floating(make_motion('stand', description), duration=PUSH_START + watch,
                        config=config, push=Push(force=np.asarray(force, dtype=float),
                                                 start=PUSH_START, duration=PUSH_DURATION))


def velocity_change(run: FloatingResult) -> np.ndarray:
    """Horizontal CoM velocity change (N,) [m/s] from the one at the push's start."""
    before = np.searchsorted(run.t, PUSH_START)
    return np.linalg.norm(run.com_velocity[:, :2] - run.com_velocity[before, :2], axis=1)


def largest_survivable_push(description: RobotDescription, direction: np.ndarray, *,
                            resolution: float = RESOLUTION, watch: float = PUSH_WATCH,
                            config: BipedConfig | None = None,
                            on_run: Callable[[float, FloatingResult], None] | None = None
                            ) -> PushBound:
    """
    Bisect the force [N] along `direction` (3,) that the standing robot survives.

    The bracket starts at (0, FIRST_PUSH] and doubles until a push fells the robot, then
    halves until it is at most `resolution` [N] wide. `on_run(force, run)` is called after
    every simulation (a progress bar). A zero force is assumed survived (not simulated
    unless the first push already fells the robot and the bracket shrinks to it).
    """
    if not resolution > 0.0:
        raise ValueError(f'push resolution: must be > 0 N, got {resolution}')
    direction = np.asarray(direction, dtype=float)
    count = 0

    def outcome(force: float) -> FloatingResult:
        nonlocal count
        run = pushed_stand(description, force * direction, watch=watch, config=config)
        count += 1
        if on_run is not None:
            on_run(force, run)
        return run

    low, high = 0.0, FIRST_PUSH
    low_run, high_run = None, outcome(high)
    while high_run.fall is None:
        low, low_run = high, high_run
        high = 2.0 * high
        high_run = outcome(high)
    while high - low > resolution:
        middle = 0.5 * (low + high)
        run = outcome(middle)
        if run.fall is None:
            low, low_run = middle, run
        else:
            high, high_run = middle, run
    if low_run is None:
        low_run = outcome(low)
    return PushBound(direction=direction, survived=low, fatal=high, survived_run=low_run,
                     fatal_run=high_run, runs=count)
