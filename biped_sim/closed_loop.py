"""
The closed loop without ROS: MuJoCo plant + computed-torque law + a plan, in one process.

This is the engine behind tests, benchmarks and batch studies, and the reference the ROS
pipeline must match. Per step k (period = the plant's timestep): read the state at t_k,
sample the plan at t_k, compute the torques, apply them for one step — the same order the
lockstep pipeline runs in over DDS.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike
from tqdm import tqdm

from biped_control.any_robot import UrdfRobot
from biped_control.any_robot.pinocchio_model import UrdfDynamics
from biped_control.config import BipedConfig, ControllerConfig, PlantConfig, load_config
from biped_control.control import ComputedTorqueController
from biped_control.contracts.topics import TERM_NAMES
from biped_control.robot import Robot
from biped_sim.plant import MujocoPlant, disturbance_torque


#: Rows run between two updates of the progress bar.
PROGRESS_CHUNK = 1000


class Plan(Protocol):
    """Anything that gives the reference (q, qd, qdd) at times t: each t.shape + (10,)."""

    def sample(self, t: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Return the reference at time(s) t [s]."""


@dataclass(frozen=True)
class JointErrors:
    """Tracking error statistics of one joint [rad]."""

    name: str
    rms: float
    max: float
    final: float


@dataclass(frozen=True)
class ClosedLoopResult:
    """Time series of a closed-loop run, one row per control step (N+1 rows)."""

    joint_names: tuple[str, ...]
    t: np.ndarray            # (N+1,) s
    q: np.ndarray            # (N+1, 10) rad, measured
    qd: np.ndarray           # (N+1, 10) rad/s, measured
    q_ref: np.ndarray        # (N+1, 10) rad
    qd_ref: np.ndarray       # (N+1, 10) rad/s
    qdd_ref: np.ndarray      # (N+1, 10) rad/s^2
    terms: np.ndarray        # (N+1, 4, 10) N m, rows TERM_NAMES (total = applied); NaN
    #                          but the total when the run was asked for no terms
    disturbance: np.ndarray  # (N+1, 10) N m, applied by the plant on top of the command

    @property
    def error(self) -> np.ndarray:
        """Position tracking error q_ref - q, (N+1, 10) [rad]."""
        return self.q_ref - self.q

    def joint_errors(self) -> list[JointErrors]:
        """RMS, max |.| and final |.| of the tracking error of every joint."""
        err = self.error
        rms = np.sqrt(np.mean(err ** 2, axis=0))
        peak = np.max(np.abs(err), axis=0)
        final = np.abs(err[-1])
        return [JointErrors(name, float(r), float(m), float(f))
                for name, r, m, f in zip(self.joint_names, rms, peak, final)]

    def peak_torques(self) -> dict[str, np.ndarray]:
        """Max |torque| (10,) of each term over the run, keyed by TERM_NAMES."""
        peaks = np.max(np.abs(self.terms), axis=0)
        return dict(zip(TERM_NAMES, peaks))

    def format_table(self) -> str:
        """Per-joint tracking table: errors in mrad and peak applied torque in N m."""
        peak_tau = self.peak_torques()['total']
        lines = [f"{'joint':<17} {'rms [mrad]':>11} {'max [mrad]':>11} {'final [mrad]':>13} "
                 f"{'peak tau [N m]':>15}"]
        for row, tau in zip(self.joint_errors(), peak_tau):
            lines.append(f'{row.name:<17} {1e3 * row.rms:>11.5f} {1e3 * row.max:>11.5f} '
                         f'{1e3 * row.final:>13.5f} {tau:>15.4f}')
        return '\n'.join(lines)


def run_closed_loop(plan: Plan, duration: float, *, config: BipedConfig | None = None,
                    controller: ControllerConfig | None = None,
                    plant: PlantConfig | None = None, initial_q: np.ndarray | None = None,
                    terms: bool = True, progress: bool = False,
                    robot: UrdfRobot | None = None) -> ClosedLoopResult:
    """
    Simulate `duration` seconds of the plant tracking `plan` under computed torque.

    `config` defaults to the package's `biped.yaml`; `controller` and `plant` replace its
    sections (e.g. ``dataclasses.replace(config.controller, model_mass_scale=0.8)``). The
    plant always uses the true description; the controller's model is scaled by
    ``model_mass_scale``. The plant starts at rest on the plan's reference at t = 0, or at
    `initial_q` (10,) when given. With `terms` False only the applied torque is computed
    (one RNEA per step instead of three; the same torque and trajectory, bit for bit) and
    the other three term rows are NaN: for studies that need the motion, not the split.
    A simulation that diverges raises :class:`biped_sim.divergence.PlantDiverged` (one line:
    the joint, the sim time, MuJoCo's cause) at the step it happens.

    With `robot` (read from its URDF) the plant and the controller's exact model are that
    robot's (:meth:`MujocoPlant.of_urdf`, :class:`UrdfDynamics`), the law saturating at each
    joint's effort limit; `config` then gives the gains and the plant's settings only.
    """
    config = config or load_config()
    controller_config = controller or config.controller
    plant_config = plant or config.plant
    if not duration > 0.0:
        raise ValueError(f'duration must be > 0, got {duration}')
    if robot is None:
        sim = MujocoPlant(config.robot, plant_config)
        law = ComputedTorqueController.from_config(Robot(config.robot), controller_config)
        joint_names = config.robot.joint_names
    else:
        sim = MujocoPlant.of_urdf(robot, plant_config)
        law = ComputedTorqueController.of_urdf(UrdfDynamics.of(robot), controller_config)
        joint_names = robot.joint_names
    dt = plant_config.timestep
    steps = int(round(duration / dt))
    n = sim.model.nv
    rows = steps + 1
    # The pipeline's clock: t_k = k * timestep in integer nanoseconds, as the plant stamps
    # (the same floats as the controller's stamp_ns / 1e9).
    dt_ns = int(round(dt * 1e9))
    t = np.arange(rows) * dt_ns / 1e9
    # One record per row, [q; qd; command before this state], written by the plant in one
    # call; the law reads the state part, [q; qd], which is its own stacked layout
    # (ComputedTorqueController.torque_into), and writes the command into the plant's input.
    records = np.empty((rows, 3 * n))
    states = records[:, :2 * n]
    # The whole reference at once: the plan is known in advance, and one vectorised call
    # costs far less than a call per step.
    q_ref, qd_ref, qdd_ref = plan.sample(t)
    references = np.concatenate([q_ref, qd_ref], axis=1)
    split = np.empty((rows, len(TERM_NAMES), n))
    split_rows = split if terms else [None] * rows
    sim.reset(plan.sample(0.0)[0] if initial_q is None else initial_q)
    # No per-step allocation but Pinocchio's results (torque_into then terms_into is
    # compute_into, bit for bit).
    record_into, step, command = sim.record_into, sim.step_command, sim.command
    torque_into, terms_into = law.torque_into, law.terms_into
    steps_dt = [0.0] + [dt] * steps        # the integrator's dt: none before the first state
    # The last row is stepped too, though its result is not recorded: one step more than
    # needed costs less than a test in every step. Progress is counted per chunk of rows.
    with tqdm(total=rows, unit='step', file=sys.stderr,
              disable=not (progress and sys.stderr.isatty())) as bar:
        for chunk in range(0, rows, PROGRESS_CHUNK):
            part = slice(chunk, chunk + PROGRESS_CHUNK)
            for record, state, reference, acceleration, dt_k, split_row in zip(
                    records[part], states[part], references[part], qdd_ref[part],
                    steps_dt[part], split_rows[part]):
                record_into(record)
                torque_into(state, reference, acceleration, dt_k, command)
                if terms:
                    terms_into(state, split_row)
                step()
            bar.update(len(steps_dt[part]))
    if not terms:
        split[:, :3] = np.nan
        # Row k's command was recorded with the state of row k + 1; the last is still set.
        split[:-1, 3] = records[1:, 2 * n:]
        split[-1, 3] = command
    q, qd = np.ascontiguousarray(records[:, :n]), np.ascontiguousarray(records[:, n:2 * n])
    # What the plant added at each state (MujocoPlant.step applies it): the same function
    # of the same q, after the loop, so that undisturbed runs do not pay for it per step.
    dist = (disturbance_torque(sim.disturbance_amplitude, q)
            if np.any(sim.disturbance_amplitude) else np.zeros((rows, n)))
    return ClosedLoopResult(joint_names=joint_names, t=t, q=q, qd=qd, q_ref=q_ref,
                            qd_ref=qd_ref, qdd_ref=qdd_ref, terms=split, disturbance=dist)
