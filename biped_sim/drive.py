"""
The joints' drives: a torque (current) limit, and beyond it the voltage limit of a motor.

A drive applies the torque commanded, clamped to ``joint_effort_limit`` L, as long as its
motor has the voltage for it. The voltage a current-controlled DC motor needs grows with its
back-EMF: in torque units it is ``tau + B qd`` with ``B = L / no_load_speed``, and it cannot
exceed the supply, L. Beyond that the drive delivers only what is left: the torque-speed
line ``+-L - B qd``, from L at stall to nothing at the no-load speed (and the same braking
limit the other way). A drive at its limit therefore cannot spin a joint faster than the
no-load speed, as no real motor can.

This matters on this robot because its links are light: the ankle's own inertia about its
axis is 7e-5 kg m^2, so L = 20 N m would accelerate it by 2.9e5 rad/s^2, 290 rad/s within one
1 ms step, and carry it 17 deg in that step, over any hard stop a few degrees away. Bounded to
the no-load speed, a joint moves at most ``no_load_speed * timestep`` per step (0.69 deg at
12 rad/s and 1 ms), so the hard stop's constraint sees it coming within a step.

The line is a damping of ``B`` that acts only while the drive is at its limit, and a damping
that large must be integrated implicitly (``B dt`` is 24 times the ankle's inertia). MuJoCo's
Euler integrates joint damping implicitly only after its constraint solver has computed the
forces with the plain inertia, which then stop a joint 24 times too weakly. So this drive
writes the implicit step in MuJoCo's own terms: the damping torque of the step's start
``-B qd_k`` in the actuator's force, and the implicit part as ``B dt`` of armature on the
joint, the same velocity update, ``(M + B dt) qd_k+1 = M qd_k + dt (tau + B qd_k - B qd_k)``,
now seen by the constraint solver as well.

Both stay in the model until the next step decides again, so that MuJoCo's own mj_step on
the plant's model is the plant's step; what computes M(q) between steps for the robot (a
posture hold) leaves the drive's :attr:`Drive.armature` out: it is the step's numerics, not
the robot's inertia. Below its limit the drive changes nothing: no armature, no bias, the
command as MuJoCo's ``ctrl`` exactly, so every unsaturated run is bit for bit what it was. A
cheap test per step (two norms) tells when no joint can be at its limit; only then are the
joints looked at one by one (with a limit per joint, against the smallest limit and the
largest back-EMF). The command the plant reports (``ctrl``) stays the clamped
command: the voltage's loss is the actuator's bias (``biasprm[0]``, its force
``ctrl + bias``).
"""

from __future__ import annotations

import mujoco
import numpy as np

_AFFINE = int(mujoco.mjtBias.mjBIAS_AFFINE)
_NONE = int(mujoco.mjtBias.mjBIAS_NONE)


class Drive:
    """The voltage limit of the joints' drives on a MuJoCo model (see the module docstring)."""

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, *,
                 effort_limit: float | np.ndarray, no_load_speed: float, dofs: slice) -> None:
        """
        Drive the actuators of `model` (one per joint, in joint order) on the `dofs` of `data`.

        `effort_limit` [N m] is the current limit L, one for all joints or one per joint (a
        robot from its URDF), `no_load_speed` [rad/s] where the torque-speed line reaches
        zero; the model's timestep makes the implicit armature.
        """
        if not no_load_speed > 0.0:
            raise ValueError(f'no_load_speed: must be > 0, got {no_load_speed}')
        self.limit = effort_limit
        self.back_emf = effort_limit / no_load_speed          # B [N m s/rad]
        # The cheap test's bounds: no joint is at its limit while |ctrl| + max B |qd| is
        # below the smallest L (one limit: L and B themselves, the same test bit for bit).
        self._test_limit = float(np.min(effort_limit))
        self._test_back_emf = float(np.max(self.back_emf))
        self._ctrl, self._qd = data.ctrl, data.qvel[dofs]
        self._armature = model.dof_armature[dofs]
        self._biastype = model.actuator_biastype
        self._loss = model.actuator_biasprm[:, 0]
        self._step_armature = model.opt.timestep * self.back_emf
        n = len(self._ctrl)
        self._voltage, self._line = np.zeros(n), np.zeros(n)
        self._at_limit, self._bool = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        self._engaged_at = np.zeros(n, dtype=bool)      # the joints given armature
        self._norm = mujoco.mju_norm       # |x| >= max |x_j|: no joint at its limit below
        self.engaged = False

    def apply(self) -> bool:
        """
        Set the drive's part of the next step for the command in ``ctrl``; True if it changed.

        The command must already be within +-L. The bias and armature of a drive at its limit
        stay in the model until the next call decides again (anything computing M(q) between
        steps subtracts :attr:`armature`). Returns whether the armature changed: a split step
        must then do its first half (M and its factor) again.
        """
        norm = self._norm
        if norm(self._ctrl) + self._test_back_emf * norm(self._qd) < self._test_limit:
            return self.release()
        ctrl, qd, b, limit = self._ctrl, self._qd, self.back_emf, self.limit
        voltage, line, at_limit, scratch = self._voltage, self._line, self._at_limit, self._bool
        np.multiply(qd, b, out=voltage)
        voltage += ctrl
        np.greater_equal(np.abs(voltage, out=line), limit, out=at_limit)
        np.greater_equal(np.abs(ctrl, out=line), limit, out=scratch)
        at_limit |= scratch
        if not at_limit.any():
            return self.release()
        np.clip(voltage, -limit, limit, out=line)
        np.multiply(qd, b, out=voltage)
        line -= voltage
        np.clip(line, -limit, limit, out=line)
        line -= ctrl                                # the loss: what the voltage takes away
        self._loss[:] = 0.0
        np.copyto(self._loss, line, where=at_limit)
        self._biastype[:] = _NONE
        self._biastype[at_limit] = _AFFINE
        changed = not (self.engaged and np.array_equal(at_limit, self._engaged_at))
        if changed:
            self._armature[:] = 0.0
            # One step armature for all joints, or one per joint (a robot from its URDF).
            np.copyto(self._armature, self._step_armature, where=at_limit)
            self._engaged_at[:] = at_limit
        self.engaged = True
        return changed

    @property
    def armature(self) -> np.ndarray:
        """The joints' armature of the drive's last step (10,) [kg m^2] (a view; 0: plain)."""
        return self._armature

    def release(self) -> bool:
        """Give the model back its plain joints and actuators; True if they had changed."""
        if not self.engaged:
            return False
        self._armature[:] = 0.0
        self._loss[:] = 0.0
        self._biastype[:] = _NONE
        self.engaged = False
        return True
