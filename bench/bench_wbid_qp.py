"""
Prototype whole-body inverse dynamics of the floating biped, timed: Pinocchio + ProxQP.

A measurement for the controller choice of the floating base (docs/floating_base.md), not
part of the package: it needs ``proxsuite`` (``pip install proxsuite==0.8.0``), which the
package does not depend on. Per MuJoCo step (1 kHz) it reads the state, builds one QP in
x = [a (16), corner forces (8 x 3)] and applies the joint torques it implies:

- equalities: the floating base's six rows of ``M a + h = J_c^T f`` (the unactuated
  dynamics) and both soles' spatial accelerations zero (``J a + Jdot v = 0``, 12 rows);
- inequalities: a friction pyramid and a non-negative normal force at each sole corner
  (CoP inside each foot follows), and |tau| <= joint_effort_limit with
  ``tau = M_j a + h_j - J_c,j^T f``;
- cost: centre-of-mass acceleration (PD to a reference), torso orientation, joint posture,
  a small force regularisation.

Run: ``PYTHONPATH=<proxsuite site dir> .venv/bin/python bench/bench_wbid_qp.py``. It stands
the robot, moves the CoM 5 mm forward and back, and prints the timings and the tracking.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import mujoco
import numpy as np
import pinocchio as pin

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.free_joint import mujoco_to_pinocchio
from biped_control.model import build_model
from biped_control.structure import biped_structure, foot_structure
from biped_sim.mjcf import load_model

try:
    import proxsuite
except ImportError as err:                       # not a dependency of the package
    raise SystemExit(f'this prototype needs proxsuite ({err}); see its docstring') from err

_W_COM, _W_TORSO, _W_POSTURE, _W_FORCE = 1.0, 1.0, 1e-4, 1e-6   # task weights
_COM_HZ, _TORSO_HZ, _POSTURE_HZ = 3.0, 5.0, 2.0                 # task natural frequencies
_STEP_CM = 0.005                                                # m, CoM step forward


def _pd(hz: float) -> tuple[float, float]:
    wn = 2.0 * np.pi * hz
    return wn * wn, 2.0 * wn


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


class WholeBodyQP:
    """One ProxQP per step: accelerations and sole-corner forces for the tasks."""

    def __init__(self, description) -> None:
        self.model = build_model(description)
        self.data = self.model.createData()
        self.mu = description.ground_friction
        self.effort = description.joint_effort_limit
        self.soles = [self.model.getFrameId(f'{leg}_sole') for leg in LEGS]
        self.torso = self.model.getFrameId('torso')
        self.corners = [foot_structure(description, leg).sole_corners
                        for leg in biped_structure(description)]
        nv = self.model.nv
        self.nx = nv + 3 * 8
        n_in = 5 * 8 + (nv - 6)
        self.qp = proxsuite.proxqp.dense.QP(self.nx, 18, n_in)
        self.qp.settings.eps_abs = 1e-6
        self.initialised = False
        friction = np.array([[1.0, 0.0, -self.mu], [-1.0, 0.0, -self.mu],
                             [0.0, 1.0, -self.mu], [0.0, -1.0, -self.mu], [0.0, 0.0, -1.0]])
        self.c_friction = np.zeros((40, self.nx))
        for k in range(8):
            self.c_friction[5 * k:5 * k + 5, nv + 3 * k:nv + 3 * k + 3] = friction

    def solve(self, q, v, com_ref, q_ref) -> tuple[np.ndarray, dict[str, float]]:
        """Return the joint torques (10,) [N m] and the step's timings [s]."""
        model, data, nv = self.model, self.data, self.model.nv
        t0 = time.perf_counter()
        pin.computeAllTerms(model, data, q, v)
        m = np.triu(data.M) + np.triu(data.M, 1).T
        h = data.nle.copy()
        j_com = data.Jcom.copy()
        # Kinematics with a = 0: the drifts Jdot v of the CoM and of the frames.
        pin.centerOfMass(model, data, q, v, np.zeros(nv))
        pin.updateFramePlacements(model, data)
        com, com_vel, com_drift = data.com[0].copy(), data.vcom[0].copy(), data.acom[0].copy()
        j_c = np.zeros((12, nv))        # both soles' 6D Jacobians
        drift_c = np.zeros(12)
        j_points = []
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        for i, (frame, corners) in enumerate(zip(self.soles, self.corners)):
            j6 = pin.getFrameJacobian(model, data, frame, world)
            j_c[6 * i:6 * i + 6] = j6
            drift_c[6 * i:6 * i + 6] = pin.getFrameAcceleration(model, data, frame,
                                                                world).vector
            rotation = data.oMf[frame].rotation
            for corner in corners:
                j_points.append(j6[:3] - _skew(rotation @ corner) @ j6[3:])
        j_f = np.vstack(j_points)       # (24, nv): the corner forces' generalised force
        torso = data.oMf[self.torso]
        j_torso = pin.getFrameJacobian(model, data, self.torso, pin.ReferenceFrame.LOCAL)[3:]
        torso_drift = pin.getFrameAcceleration(model, data, self.torso,
                                               pin.ReferenceFrame.LOCAL).angular
        t1 = time.perf_counter()
        kp, kd = _pd(_COM_HZ)
        com_acc = kp * (com_ref - com) - kd * com_vel - com_drift
        kp_t, kd_t = _pd(_TORSO_HZ)
        omega = v[3:6]
        torso_acc = kp_t * pin.log3(torso.rotation.T) - kd_t * omega - torso_drift
        kp_p, kd_p = _pd(_POSTURE_HZ)
        posture_acc = kp_p * (q_ref - q[7:]) - kd_p * v[6:]
        hess = np.zeros((self.nx, self.nx))
        grad = np.zeros(self.nx)
        for weight, jac, target in ((_W_COM, j_com, com_acc), (_W_TORSO, j_torso, torso_acc)):
            hess[:nv, :nv] += weight * jac.T @ jac
            grad[:nv] -= weight * jac.T @ target
        hess[6:nv, 6:nv] += _W_POSTURE * np.eye(nv - 6)
        grad[6:nv] -= _W_POSTURE * posture_acc
        hess[nv:, nv:] += _W_FORCE * np.eye(24)
        a_eq = np.zeros((18, self.nx))
        b_eq = np.zeros(18)
        a_eq[:6, :nv], a_eq[:6, nv:], b_eq[:6] = m[:6], -j_f[:, :6].T, -h[:6]
        a_eq[6:, :nv], b_eq[6:] = j_c, -drift_c
        c_tau = np.hstack((m[6:], -j_f[:, 6:].T))
        c_in = np.vstack((self.c_friction, c_tau))
        lower = np.concatenate((np.full(40, -1e20), -self.effort - h[6:]))
        upper = np.concatenate((np.zeros(40), self.effort - h[6:]))
        t2 = time.perf_counter()
        if self.initialised:
            self.qp.update(hess, grad, a_eq, b_eq, c_in, lower, upper)
        else:
            self.qp.init(hess, grad, a_eq, b_eq, c_in, lower, upper)
            self.initialised = True
        self.qp.solve()
        x = self.qp.results.x
        t3 = time.perf_counter()
        tau = m[6:] @ x[:nv] + h[6:] - j_f[:, 6:].T @ x[nv:]
        return tau, {'model': t1 - t0, 'build': t2 - t1, 'solve': t3 - t2,
                     'iterations': float(self.qp.results.info.iter)}


def main() -> None:
    """Stand, step the CoM forward and back, print timings and tracking."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--duration', type=float, default=4.0, help='sim time [s]')
    args = parser.parse_args()
    config = load_config()
    description = dataclasses.replace(config.robot, base='floating')
    plant = load_model(description, timestep=config.plant.timestep,
                       hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
    data = mujoco.MjData(plant)
    controller = WholeBodyQP(description)
    q_ref = plant.qpos0[7:].copy()
    q, _ = mujoco_to_pinocchio(plant.qpos0, np.zeros(plant.nv))
    com0 = pin.centerOfMass(controller.model, controller.data, q).copy()
    timings: dict[str, list[float]] = {}
    errors, torques = [], []
    steps = round(args.duration / plant.opt.timestep)
    for k in range(steps):
        t = k * plant.opt.timestep
        forward = _STEP_CM if args.duration / 4 <= t < args.duration / 2 else 0.0
        com_ref = com0 + np.array([forward, 0.0, 0.0])
        q, v = mujoco_to_pinocchio(data.qpos, data.qvel)
        tau, timing = controller.solve(q, v, com_ref, q_ref)
        for key, value in timing.items():
            timings.setdefault(key, []).append(value)
        data.ctrl[:] = np.clip(tau, -description.joint_effort_limit,
                               description.joint_effort_limit)
        mujoco.mj_step(plant, data)
        errors.append(data.subtree_com[0] - com_ref)
        torques.append(np.abs(tau).max())
    errors = np.array(errors)
    print(f'steps: {steps}, MuJoCo dt {plant.opt.timestep} s, proxsuite '
          f'{proxsuite.__version__}, pinocchio {pin.__version__}')
    for key, values in timings.items():
        values = np.array(values[10:])
        scale, unit = (1.0, '') if key == 'iterations' else (1e6, ' us')
        print(f'{key:>10}: median {np.median(values) * scale:.1f}{unit}, '
              f'p99 {np.percentile(values, 99) * scale:.1f}{unit}')
    total = sum(np.array(timings[key][10:]) for key in ('model', 'build', 'solve'))
    print(f'     total: median {np.median(total) * 1e6:.1f} us, '
          f'p99 {np.percentile(total, 99) * 1e6:.1f} us per step')
    print(f'CoM error x at the end of the step: {errors[steps // 2 - 1, 0] * 1e3:.3f} mm, '
          f'at the end: {errors[-1, 0] * 1e3:.3f} mm; max |tau| {max(torques):.2f} N m; '
          f'torso height {data.qpos[2]:.5f} m')


if __name__ == '__main__':
    main()
