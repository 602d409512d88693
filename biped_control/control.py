"""
Computed-torque partitioned PD(+I) control, the paper's eqs. 16-17.

The model-based portion linearises and decouples the legs; the servo portion places every
joint's error dynamics at the same natural frequency and damping::

    v   = qdd_d + K_v (qd_d - qd) + K_p (q_d - q) + K_i integral(q_d - q) dt
    tau = M(q) v + h(q, qd) + G(q),   saturated at +-torque_limit

With an exact model the error obeys ``e'' + K_v e' + K_p e (+ K_i integral e) = 0``, with
``K_p = wn^2`` and ``K_v = 2 zeta wn``. The optional integral term (the paper's "if the
disturbance is more, integral control can be added") has anti-windup: each integrated error
is clamped to +-integral_limit and is not integrated further while its joint is saturated in
the direction that would wind it up. The PID error dynamics ``s^3 + K_v s^2 + K_p s + K_i``
are stable for ``0 < K_i < K_v K_p``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from biped_control.config import ControllerConfig
from biped_control.robot import Robot

#: Row order of the torque terms (the `torque_terms` topic and the paper's figs. 9-11).
TERM_NAMES = ('inertial', 'coriolis_centrifugal', 'gravity', 'total')


@dataclass(frozen=True)
class Gains:
    """Per-joint servo gains: K_p [1/s^2], K_v [1/s], K_i [1/s^3], each (n,)."""

    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray

    @classmethod
    def from_natural_frequency(cls, natural_frequency_hz: float, damping_ratio: float,
                               integral_gain: float = 0.0, n_joints: int = 10) -> Gains:
        """K_p = wn^2, K_v = 2 zeta wn with wn = 2 pi f_n; the same on every joint."""
        wn = 2.0 * math.pi * natural_frequency_hz
        ones = np.ones(n_joints)
        return cls(kp=wn ** 2 * ones, kv=2.0 * damping_ratio * wn * ones,
                   ki=integral_gain * ones)


@dataclass(frozen=True)
class TorqueTerms:
    """
    One control step's torques, each (10,) [N m]; `total` is the applied, saturated tau.

    ``inertial + coriolis_centrifugal + gravity`` is the unsaturated law, so a saturation
    shows as a difference between that sum and `total`.
    """

    inertial: np.ndarray
    coriolis_centrifugal: np.ndarray
    gravity: np.ndarray
    total: np.ndarray
    saturated: np.ndarray    # (10,) bool

    def as_array(self) -> np.ndarray:
        """(4, 10) rows in TERM_NAMES order, the layout of the `torque_terms` topic."""
        return np.stack([self.inertial, self.coriolis_centrifugal, self.gravity, self.total])


class ComputedTorqueController:
    """The control law on a Pinocchio model (possibly a mismatched one, for studies)."""

    def __init__(self, robot: Robot, gains: Gains, torque_limit: float,
                 integral_limit: float = 0.0) -> None:
        """Control `robot`'s model with `gains`, saturating at +-torque_limit [N m]."""
        if not torque_limit > 0.0:
            raise ValueError(f'torque_limit must be > 0, got {torque_limit}')
        self.robot = robot
        self.gains = gains          # the setter also notes whether the integral is on
        self.torque_limit = float(torque_limit)
        self.integral_limit = float(integral_limit)
        self._model, self._data = robot.model, robot.model.createData()
        self.integral = np.zeros(robot.model.nv)

    @property
    def gains(self) -> Gains:
        """The servo gains; they may be replaced at run time (the integrator is kept)."""
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._gains = gains
        self._integral_on = bool(np.any(gains.ki))

    @classmethod
    def from_config(cls, robot: Robot, config: ControllerConfig) -> ComputedTorqueController:
        """
        Build the controller from the `computed_torque_controller` parameters.

        The controller's model is `robot` with its masses scaled by ``model_mass_scale``.
        """
        if config.model_mass_scale != 1.0:
            robot = Robot(robot.description.with_mass_scale(config.model_mass_scale))
        gains = Gains.from_natural_frequency(config.natural_frequency_hz, config.damping_ratio,
                                             config.integral_gain, robot.model.nv)
        return cls(robot, gains, config.torque_limit, config.integral_limit)

    def reset(self) -> None:
        """Forget the integrated error (e.g. after a plant reset)."""
        self.integral[:] = 0.0

    def compute(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray,
                qdd_ref: np.ndarray, dt: float) -> TorqueTerms:
        """Torques for state (q, qd) tracking (q_ref, qd_ref, qdd_ref); dt [s] integrates e."""
        error = q_ref - q
        servo = qdd_ref + self.gains.kv * (qd_ref - qd) + self.gains.kp * error
        if self._integral_on:
            servo = servo + self.gains.ki * self.integral
        model, data = self._model, self._data
        # One RNEA gives the law M v + h + G; the split needs h + G and G on their own.
        law = pin.rnea(model, data, q, qd, servo).copy()
        gravity = pin.computeGeneralizedGravity(model, data, q).copy()
        nonlinear = pin.nonLinearEffects(model, data, q, qd)
        coriolis = nonlinear - gravity
        inertial = law - nonlinear
        total = np.minimum(np.maximum(law, -self.torque_limit), self.torque_limit)
        saturated = total != law
        if self._integral_on:
            # Conditional integration: a saturated joint stops integrating outward.
            winding = saturated & (np.sign(error) == np.sign(law))
            self.integral = np.where(winding, self.integral,
                                     np.clip(self.integral + error * dt,
                                             -self.integral_limit, self.integral_limit))
        return TorqueTerms(inertial=inertial, coriolis_centrifugal=coriolis, gravity=gravity,
                           total=total, saturated=saturated)
