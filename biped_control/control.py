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
        self._model, self._data = robot.model, robot.model.createData()
        n = robot.model.nv
        self.gains = gains          # the setter also notes whether the integral is on
        self.torque_limit = torque_limit
        self.integral_limit = float(integral_limit)
        self.integral = np.zeros(n)
        # Scratch of the per-step work (compute, compute_into): one call at a time.
        self._error = np.empty(n)
        self._servo = np.empty(n)
        self._scratch = np.empty(n)
        self._saturated = np.empty(n, dtype=bool)

    @property
    def gains(self) -> Gains:
        """The servo gains; they may be replaced at run time (the integrator is kept)."""
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._gains = gains
        self._kp, self._kv, self._ki = gains.kp, gains.kv, gains.ki
        self._integral_on = bool(np.any(gains.ki))

    @property
    def torque_limit(self) -> float:
        """Symmetric saturation [N m] of every joint; it may be changed at run time."""
        return self._torque_limit

    @torque_limit.setter
    def torque_limit(self, torque_limit: float) -> None:
        self._torque_limit = float(torque_limit)
        # As arrays: a ufunc with a Python-float operand costs several times one with arrays.
        self._upper = np.full(self._model.nv, self._torque_limit)
        self._lower = -self._upper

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
        law, gravity, nonlinear = self._model_terms(q, qd, q_ref, qd_ref, qdd_ref)
        total = np.maximum(law, self._lower)
        np.minimum(total, self._upper, out=total)
        saturated = total != law
        if self._integral_on:
            self._integrate(law, saturated, dt)
        return TorqueTerms(inertial=law - nonlinear, coriolis_centrifugal=nonlinear - gravity,
                           gravity=gravity, total=total, saturated=saturated)

    def compute_into(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray,
                     qd_ref: np.ndarray, qdd_ref: np.ndarray, dt: float,
                     out: np.ndarray) -> np.ndarray:
        """
        Write one step's torque terms into `out` (4, n), rows TERM_NAMES; return `saturated`.

        The same numbers as :meth:`compute`, bit for bit, without building a
        :class:`TorqueTerms`: the form for 1 kHz loops that record or publish the (4, n)
        layout directly (``out[3]`` is the applied torque). The returned (n,) bool array is
        scratch, overwritten by the next call: copy it to keep it.
        """
        law, gravity, nonlinear = self._model_terms(q, qd, q_ref, qd_ref, qdd_ref)
        # The third argument of a ufunc is its output: no temporaries.
        np.subtract(law, nonlinear, out[0])
        np.subtract(nonlinear, gravity, out[1])
        out[2] = gravity
        return self._saturate_into(law, dt, out[3])

    def torque_into(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray,
                    qd_ref: np.ndarray, qdd_ref: np.ndarray, dt: float,
                    out: np.ndarray) -> np.ndarray:
        """
        Write the applied (saturated) torque into `out` (n,); return `saturated`.

        The torque of :meth:`compute_into` (its ``out[3]``), bit for bit, and the same
        integrator update, from one Pinocchio pass: for loops that need the command but not
        its split into terms (stability searches, long studies). The returned (n,) bool array
        is scratch, overwritten by the next call.
        """
        return self._saturate_into(self._law(q, qd, q_ref, qd_ref, qdd_ref), dt, out)

    def _saturate_into(self, law: np.ndarray, dt: float, total: np.ndarray) -> np.ndarray:
        """Write the law clamped to the torque limit into `total`, integrate; return the mask."""
        np.maximum(law, self._lower, out=total)
        np.minimum(total, self._upper, out=total)
        saturated = np.not_equal(total, law, out=self._saturated)
        if self._integral_on:
            self._integrate(law, saturated, dt)
        return saturated

    def _model_terms(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray,
                     qd_ref: np.ndarray, qdd_ref: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return the unsaturated law M v + h + G, then G and h + G, each a new (n,) array.

        Leaves the position error q_ref - q in ``self._error`` for the integrator.
        """
        model, data = self._model, self._data
        # One RNEA gives the law M v + h + G; the split needs h + G and G on their own.
        # (Pinocchio's Python bindings return new arrays, not views of `data`.)
        return (self._law(q, qd, q_ref, qd_ref, qdd_ref),
                pin.computeGeneralizedGravity(model, data, q),
                pin.nonLinearEffects(model, data, q, qd))

    def _law(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray,
             qdd_ref: np.ndarray) -> np.ndarray:
        """
        Return the unsaturated law M v + h + G as a new (n,) array: one RNEA.

        Leaves the position error q_ref - q in ``self._error`` for the integrator.
        """
        error, servo, scratch = self._error, self._servo, self._scratch
        # servo = qdd_ref + K_v (qd_ref - qd) + K_p e (+ K_i integral), in this order.
        np.subtract(q_ref, q, error)
        np.subtract(qd_ref, qd, scratch)
        np.multiply(self._kv, scratch, scratch)
        np.add(qdd_ref, scratch, servo)
        np.multiply(self._kp, error, scratch)
        np.add(servo, scratch, servo)
        if self._integral_on:
            np.multiply(self._ki, self.integral, scratch)
            np.add(servo, scratch, servo)
        return pin.rnea(self._model, self._data, q, qd, servo)

    def _integrate(self, law: np.ndarray, saturated: np.ndarray, dt: float) -> None:
        """Integrate the error of this step (anti-windup: conditional integration)."""
        error = self._error
        # A saturated joint stops integrating outward.
        winding = saturated & (np.sign(error) == np.sign(law))
        self.integral = np.where(winding, self.integral,
                                 np.clip(self.integral + error * dt,
                                         -self.integral_limit, self.integral_limit))
