"""
The floating biped's closed loop without ROS: MuJoCo plant + whole-body QP + a motion.

Per step k (the plant's timestep): the state of the plant
(:class:`biped_sim.floating.plant.FloatingPlant`, the one the `mujoco_plant` node steps) at
t_k in Pinocchio's convention, the motion's task reference at t_k, the whole-body
controller's QP, and its torques applied for one step — the order a lockstep pipeline runs
in. Recorded per step: base pose, CoM (planned and
actual), the contact wrenches MuJoCo measured (``mj_contactForce`` summed per foot, world
axes), the ZMP of those and its margin inside the support polygon of the contact points,
the planned wrenches and ZMP, the controller's cost. An optional push is a force at the
torso for a while (:class:`~biped_sim.floating.plant.Push`, scheduled on the plant next to
the ``push_force`` of the plant settings). A fall ends the run early, reported in one line.
"""

from __future__ import annotations

import dataclasses
import sys
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from biped_control.config import BipedConfig, load_config
from biped_control.floating.contact import (
    MIN_NORMAL_FORCE, support_margin, support_polygon, zero_moment_point)
from biped_control.floating.motions import Motion
from biped_control.floating.wholebody import WholeBodyController, WholeBodySettings
from biped_sim.floating.plant import FloatingPlant, Push


@dataclass(frozen=True)
class FloatingResult:
    """Time series of one run (N rows, one per control step) and its figures."""

    motion: str
    t: np.ndarray                 # (N,) s
    base_position: np.ndarray     # (N, 3) m, torso frame origin in the world
    base_quaternion: np.ndarray   # (N, 4) torso orientation (w, x, y, z)
    qpos: np.ndarray              # (N, 7 + 10) MuJoCo's positions: base pose, joints [rad]
    tilt: np.ndarray              # (N,) rad, torso z axis from the vertical
    torso_height_ref: np.ndarray  # (N,) m
    com: np.ndarray               # (N, 3) m, measured (MuJoCo's subtree CoM)
    com_velocity: np.ndarray      # (N, 3) m/s, measured
    com_ref: np.ndarray           # (N, 3) m
    tau: np.ndarray               # (N, 10) N m, applied
    wrenches: np.ndarray          # (N, 2, 6) measured force, moment about the sole origin
    planned_wrenches: np.ndarray  # (N, 2, 6) the QP's, same layout
    zmp: np.ndarray               # (N, 3) m, of the measured contact forces (NaN: none)
    planned_zmp: np.ndarray       # (N, 3) m, of the QP's forces
    margin: np.ndarray            # (N,) m, measured ZMP inside the support polygon
    step_cost: np.ndarray         # (N,) s (wall), controller step, QP included
    solved: np.ndarray            # (N,) bool, the QP's status was solved
    fall: str | None              # the controller's fall line, None when the run ended upright

    @property
    def com_error(self) -> np.ndarray:
        """Tracking error |com_ref - com| (N,) [m]."""
        return np.linalg.norm(self.com_ref - self.com, axis=1)


def run_floating(motion: Motion, *, duration: float | None = None,
                 config: BipedConfig | None = None, settings: WholeBodySettings | None = None,
                 push: Push | None = None, progress: bool = False) -> FloatingResult:
    """
    Simulate the floating biped doing `motion` for `duration` s (default: the motion's).

    The plant starts at rest in the motion's start state. `config` defaults to the
    package's ``biped.yaml`` with ``base: floating``; its plant settings apply (mass scale,
    disturbance, the ``push_force`` schedule, besides `push`). The run stops at the first fall.
    `progress` shows a progress bar on stderr where it is a terminal. A simulation that
    diverges raises :class:`biped_sim.divergence.PlantDiverged` (joint, sim time, cause).
    """
    config = config or load_config()
    description = dataclasses.replace(config.robot, base='floating')
    plant = FloatingPlant(description, config.plant)
    plant.reset_floating(motion.start.q)
    if push is not None:
        plant.schedule(push)
    model, data = plant.model, plant.data
    controller = WholeBodyController(description, settings)
    torso = model.body('torso').id
    dt = model.opt.timestep
    steps = int(round((duration if duration is not None else motion.duration) / dt))
    rows: dict[str, list] = {key: [] for key in (
        't', 'base_position', 'base_quaternion', 'qpos', 'tilt', 'torso_height_ref', 'com',
        'com_velocity', 'com_ref', 'tau', 'wrenches', 'planned_wrenches', 'zmp',
        'planned_zmp', 'margin', 'step_cost', 'solved')}
    fall = None
    with tqdm(total=steps, unit='step', desc=motion.name, file=sys.stderr,
              disable=not (progress and sys.stderr.isatty()), mininterval=0.5) as bar:
        for k in range(steps):
            t = k * dt
            # The plant holds the positions, velocities and contacts of t_k (mj_step1 done).
            q, v = plant.pinocchio_state()
            com = data.subtree_com[0].copy()
            rotation = data.xmat[torso].reshape(3, 3).copy()
            qpos = data.qpos.copy()
            base = qpos[:7]
            reference = motion.reference(t)
            began = time.perf_counter()
            report = controller.step(t, q, v, reference)
            cost = time.perf_counter() - began
            plant.step(report.tau)                # contact forces of t_k under tau_k, then t_k+1
            wrenches, points = plant.sole_wrenches.copy(), plant.contacts
            zmp, margin = np.full(3, np.nan), np.nan
            if points and sum(f[2] for f, _, _ in points) > MIN_NORMAL_FORCE:
                zmp = zero_moment_point(points)
                polygon = support_polygon(np.array([p for _, _, p in points]))
                if len(polygon) >= 3:
                    margin = support_margin(zmp, polygon)
            for key, value in (
                    ('t', t), ('base_position', base[:3]), ('base_quaternion', base[3:]),
                    ('qpos', qpos),
                    ('tilt', float(np.arccos(np.clip(rotation[2, 2], -1.0, 1.0)))),
                    ('torso_height_ref', reference.torso_height), ('com', com),
                    ('com_velocity', controller.data.vcom[0].copy()),
                    ('com_ref', reference.com), ('tau', report.tau), ('wrenches', wrenches),
                    ('planned_wrenches', report.planned.wrenches), ('zmp', zmp),
                    ('planned_zmp', report.planned.zmp), ('margin', margin), ('step_cost', cost),
                    ('solved', report.solved)):
                rows[key].append(value)
            bar.update()
            if report.fall is not None:
                fall = report.fall
                break
    arrays = {key: np.array(value) for key, value in rows.items()}
    return FloatingResult(motion=motion.name, fall=fall, **arrays)
