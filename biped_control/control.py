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
are stable for ``0 < K_i < K_v K_p`` (Routh-Hurwitz; 4.96e5 1/s^3 at f_n = 10 Hz, zeta = 1):
the controller node refuses an integral gain above :data:`GAIN_MARGIN` of that limit
(:func:`check_integral_gain`), as it refuses a natural frequency near its own limit.

Gain limit of the sampled loop: with an exact model the law leaves ``e'' = -K_p e - K_v e'``;
with the torque held over each step and MuJoCo's semi-implicit Euler, one step maps (e, e')
by ``A = [[1 - K_p h^2, h (1 - K_v h)], [-K_p h, 1 - K_v h]]`` (h the timestep). With
``x = wn h``: det A = 1 - 2 zeta x and trace A = 2 - 2 zeta x - x^2, and Jury's test gives
stability iff ``x < 1 / zeta`` and ``4 - 4 zeta x - x^2 > 0``; for zeta = 1 that is
``wn h < 2 (sqrt 2 - 1)``, f_n < 131.85 Hz at 1 kHz (:func:`gain_limit_hz`). The controller
node refuses gains above :data:`GAIN_MARGIN` of it (:func:`check_gains`): a model mismatch,
the integral term and a realtime loop's delay all lower the real limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol, Sequence

import numpy as np
import pinocchio as pin

from biped_control.any_robot.pinocchio_model import UrdfDynamics
from biped_control.any_robot.selection import joint_limits, selected_robot
from biped_control.config import ControllerConfig, RobotDescription, per_joint, per_joint_text
from biped_control.robot import Robot
from biped_control.contracts.topics import TERM_NAMES
from biped_control.trajectory import Trajectory, check_limits

#: Fraction of the sampled loop's stability limit that the gains may use.
GAIN_MARGIN = 0.5


def gain_limit_hz(timestep: float, damping_ratio: float) -> float:
    """Highest stable natural frequency [Hz] of the sampled exact-model loop (Jury's test)."""
    zeta = damping_ratio
    # 4 - 4 zeta x - x^2 = 0  ->  x = -2 zeta + 2 sqrt(zeta^2 + 1); and x < 1 / zeta.
    x = min(-2.0 * zeta + 2.0 * math.sqrt(zeta ** 2 + 1.0), 1.0 / zeta)
    return x / (2.0 * math.pi * timestep)


def _joint_words(k: int, names: Sequence[str]) -> str:
    """Return '[k] (name)' for joint `k` of a per-joint setting ('' for one for all)."""
    if k < 0:
        return ''
    return f'[{k}] ({names[k]})' if k < len(names) else f'[{k}]'


def _per_joint_pairs(natural_frequency_hz: float | np.ndarray, damping_ratio: float | np.ndarray
                     ) -> list[tuple[int, float, float]]:
    """(joint index or -1 for all, f_n, zeta) of every joint whose gains differ."""
    f, zeta = np.asarray(natural_frequency_hz, float), np.asarray(damping_ratio, float)
    if f.ndim == 0 and zeta.ndim == 0:
        return [(-1, float(f), float(zeta))]
    f, zeta = np.broadcast_arrays(np.atleast_1d(f), np.atleast_1d(zeta))
    return [(k, float(a), float(b)) for k, (a, b) in enumerate(zip(f, zeta))]


def check_gains(natural_frequency_hz: float | np.ndarray, damping_ratio: float | np.ndarray,
                timestep: float, names: Sequence[str] = ()) -> None:
    """
    Raise ValueError, naming the limit, if the gains leave the stable region with margin.

    The limit is :data:`GAIN_MARGIN` times :func:`gain_limit_hz` at `timestep` [s] and
    `damping_ratio`; `natural_frequency_hz` [Hz] must stay below it. Either may be one value
    per joint (n,) (`names` the joints'): each joint is checked against its own limit, and
    the message names the first joint past it.
    """
    for k, frequency, zeta in _per_joint_pairs(natural_frequency_hz, damping_ratio):
        limit = gain_limit_hz(timestep, zeta)
        allowed = GAIN_MARGIN * limit
        if not frequency < allowed:
            joint = _joint_words(k, names)
            raise ValueError(
                f'natural_frequency_hz{joint}: {frequency:g} Hz is not below {allowed:.2f} Hz, '
                f'{GAIN_MARGIN:g} of the sampled loop\'s stability limit {limit:.2f} Hz at '
                f'timestep {timestep:g} s and damping_ratio{joint} {zeta:g} (Jury\'s test)')


def integral_gain_limit(natural_frequency_hz: float, damping_ratio: float) -> float:
    """
    Return K_v K_p [1/s^3]: the PID error dynamics are stable iff 0 <= K_i < K_v K_p.

    With K_p = wn^2 and K_v = 2 zeta wn (wn = 2 pi f_n) that is 2 zeta wn^3. Routh-Hurwitz
    on ``s^3 + K_v s^2 + K_p s + K_i``: at K_i = K_v K_p a pair of poles sits on the
    imaginary axis (a sustained oscillation at wn), beyond it they grow.
    """
    wn = 2.0 * math.pi * natural_frequency_hz
    return 2.0 * damping_ratio * wn ** 3


def check_integral_gain(integral_gain: float, natural_frequency_hz: float | np.ndarray,
                        damping_ratio: float | np.ndarray, names: Sequence[str] = ()) -> None:
    """
    Raise ValueError, naming the limit, if `integral_gain` [1/s^3] leaves the stable region.

    The limit is :data:`GAIN_MARGIN` times :func:`integral_gain_limit` at the gains' natural
    frequency [Hz] and damping ratio: the exact-model continuous-time bound, which the
    sampled loop, a model mismatch and a realtime loop's delay only lower. With gains per
    joint (n,) the one K_i must pass every joint's; the message names the joint it fails.
    """
    for k, frequency, zeta in _per_joint_pairs(natural_frequency_hz, damping_ratio):
        limit = integral_gain_limit(frequency, zeta)
        allowed = GAIN_MARGIN * limit
        if not integral_gain < allowed:
            joint = _joint_words(k, names)
            raise ValueError(
                f'integral_gain: {integral_gain:g} 1/s^3 is not below {allowed:.4g} 1/s^3, '
                f'{GAIN_MARGIN:g} of the stability limit K_v K_p = {limit:.4g} 1/s^3 of the PID '
                f'error dynamics at natural_frequency_hz{joint} {frequency:g} Hz and '
                f'damping_ratio{joint} {zeta:g} (Routh-Hurwitz: K_i < K_v K_p)')


def joint_gains(config: ControllerConfig, names: Sequence[str]) -> Gains:
    """
    Return the law's gains of `config` for the joints `names`, each its own.

    ``natural_frequency_hz`` and ``damping_ratio`` are each one value for every joint or a
    list of one per joint (ConfigError for a list of another length).
    """
    names = tuple(names)
    frequency = per_joint('natural_frequency_hz', config.natural_frequency_hz, names)
    zeta = per_joint('damping_ratio', config.damping_ratio, names)
    return Gains.from_natural_frequency(frequency, zeta, config.integral_gain, len(names))


def gain_words(config: ControllerConfig, gains: Gains) -> str:
    """Return the servo gains in words: f_n, K_p, K_v and zeta, one for all or per joint."""
    if config.per_joint_gains:
        return (f'f_n {per_joint_text(config.natural_frequency_hz)} Hz (K_p '
                f'{per_joint_text(tuple(gains.kp))} 1/s^2, K_v '
                f'{per_joint_text(tuple(gains.kv))} 1/s), zeta '
                f'{per_joint_text(config.damping_ratio)}, per joint')
    return (f'f_n {config.natural_frequency_hz:g} Hz (K_p {gains.kp[0]:.6g} 1/s^2, K_v '
            f'{gains.kv[0]:.6g} 1/s), zeta {config.damping_ratio:g}')


def check_controller_gains(config: ControllerConfig, names: Sequence[str]) -> None:
    """Raise ValueError (a ConfigError too), naming the joint, for gains `names` cannot take."""
    names = tuple(names)
    frequency = per_joint('natural_frequency_hz', config.natural_frequency_hz, names)
    zeta = per_joint('damping_ratio', config.damping_ratio, names)
    if not config.per_joint_gains:
        frequency, zeta = float(frequency[0]), float(zeta[0])
    check_gains(frequency, zeta, config.timestep, names)
    check_integral_gain(config.integral_gain, frequency, zeta, names)


def check_plan(plan: Trajectory, description: RobotDescription) -> None:
    """
    Raise TrajectoryLimitError, naming joint, time and limit, if `plan` leaves the limits.

    The limits are the description's: joint positions, ``joint_velocity_limit`` and
    ``joint_acceleration_limit`` (a robot from its URDF: its joints' own ranges and velocity
    limits, :func:`biped_control.any_robot.selection.joint_limits`), sampled every
    millisecond and at every knot (:func:`biped_control.trajectory.check_limits`). The
    controller refuses such a plan and the planner never publishes one.
    """
    limits = joint_limits(description)
    check_limits(plan, limits.lower, limits.upper, velocity_limit=limits.velocity,
                 acceleration_limit=limits.acceleration, joint_names=limits.names)


def check_torque_limit(torque_limit: float, description: RobotDescription) -> None:
    """Raise ValueError if the saturation `torque_limit` [N m] exceeds the effort limit."""
    if torque_limit > description.joint_effort_limit:
        raise ValueError(f'torque_limit: {torque_limit:g} N*m exceeds the joints\' effort '
                         f'limit {description.joint_effort_limit:g} N*m (joint_effort_limit)')


class JointSpaceRobot(Protocol):
    """What the law needs of a robot: its fixed-base Pinocchio model, joints in q's order."""

    model: pin.Model


@dataclass(frozen=True)
class Gains:
    """Per-joint servo gains: K_p [1/s^2], K_v [1/s], K_i [1/s^3], each (n,)."""

    kp: np.ndarray
    kv: np.ndarray
    ki: np.ndarray

    @classmethod
    def from_natural_frequency(cls, natural_frequency_hz: float | np.ndarray,
                               damping_ratio: float | np.ndarray, integral_gain: float = 0.0,
                               n_joints: int = 10) -> Gains:
        """
        K_p = wn^2, K_v = 2 zeta wn with wn = 2 pi f_n, per joint.

        `natural_frequency_hz` and `damping_ratio` are each one value for every joint or one
        per joint (n_joints,).
        """
        wn = 2.0 * math.pi * np.asarray(natural_frequency_hz, dtype=float)
        zeta = np.asarray(damping_ratio, dtype=float)
        ones = np.ones(n_joints)
        return cls(kp=wn ** 2 * ones, kv=2.0 * zeta * wn * ones, ki=integral_gain * ones)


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


def stack_state(positions: np.ndarray, velocities: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Write [positions; velocities] (each (n,)) into `out` (2n,) and return it."""
    n = len(positions)
    out[:n] = positions
    out[n:] = velocities
    return out


class ComputedTorqueController:
    """The control law on a Pinocchio model (possibly a mismatched one, for studies)."""

    def __init__(self, robot: Robot | JointSpaceRobot | UrdfDynamics, gains: Gains,
                 torque_limit: float | np.ndarray, integral_limit: float = 0.0) -> None:
        """
        Control `robot`'s model with `gains`, saturating at +-torque_limit [N m].

        `torque_limit` is one for every joint or one per joint (a robot from its URDF).
        """
        if not np.all(np.asarray(torque_limit) > 0.0):
            raise ValueError(f'torque_limit must be > 0, got {torque_limit}')
        self.robot = robot
        self._model, self._data = robot.model, robot.model.createData()
        n = robot.model.nv
        self.gains = gains          # the setter also notes whether the integral is on
        self.torque_limit = torque_limit
        self.integral_limit = float(integral_limit)
        self.integral = np.zeros(n)     # updated in place at every step
        # Scratch of the per-step work: one call at a time. The servo works on stacked
        # [positions; velocities] vectors (2n,), which halves its numpy calls (each costs
        # far more than its ten multiplications) and keeps every element's rounding.
        self._n = n
        self._state, self._reference = np.empty(2 * n), np.empty(2 * n)   # for compute()
        self._state_error = np.empty(2 * n)         # [q_ref - q; qd_ref - qd]
        self._error = self._state_error[:n]         # a view: the integrator's input
        self._weighted = np.empty(2 * n)            # [K_p e; K_v e_dot]
        self._p_term, self._v_term = self._weighted[:n], self._weighted[n:]
        self._servo = np.empty(n)
        self._scratch = np.empty(n)
        self._saturated = np.empty(n, dtype=bool)
        # The integrator's scratch: the next integral, the signs of error and law, winding.
        self._next_integral = np.empty(n)
        self._error_sign, self._law_sign = np.empty(n), np.empty(n)
        self._winding = np.empty(n, dtype=bool)
        self._last_step: tuple[np.ndarray, np.ndarray] | None = None   # (law, applied)

    @property
    def gains(self) -> Gains:
        """The servo gains; they may be replaced at run time (the integrator is kept)."""
        return self._gains

    @gains.setter
    def gains(self, gains: Gains) -> None:
        self._gains = gains
        self._ki = gains.ki
        self._kpv = np.concatenate([gains.kp, gains.kv])   # multiplies [e; e_dot]
        self._integral_on = bool(np.any(gains.ki))

    @property
    def torque_limit(self) -> float | np.ndarray:
        """Symmetric saturation [N m], one or per joint; it may be changed at run time."""
        return self._torque_limit

    @torque_limit.setter
    def torque_limit(self, torque_limit: float | np.ndarray) -> None:
        limit = np.asarray(torque_limit, dtype=float)
        self._torque_limit = float(limit) if limit.ndim == 0 else limit.copy()
        # As arrays: a ufunc with a Python-float operand costs several times one with arrays.
        self._upper = np.broadcast_to(limit, (self._model.nv,)).copy()
        self._lower = -self._upper

    @property
    def integral_limit(self) -> float:
        """Anti-windup clamp [rad s] of every integrated error; it may be changed at run time."""
        return self._integral_limit

    @integral_limit.setter
    def integral_limit(self, integral_limit: float) -> None:
        self._integral_limit = float(integral_limit)
        limit = self._integral_limit
        # The clamp is np.clip(x, -limit, limit). Array bounds take numpy's faster loop, which
        # gives the same bits for a nonzero limit but another sign of zero for a zero one:
        # a zero limit keeps the Python floats.
        self._integral_lower: float | np.ndarray = (
            np.full(self._model.nv, -limit) if limit else -limit)
        self._integral_upper: float | np.ndarray = (
            np.full(self._model.nv, limit) if limit else limit)

    @classmethod
    def from_config(cls, robot: Robot, config: ControllerConfig) -> ComputedTorqueController:
        """
        Build the controller from the `computed_torque_controller` parameters.

        The controller's model is `robot` with its masses scaled by ``model_mass_scale``.
        """
        if config.model_mass_scale != 1.0:
            robot = Robot(robot.description.with_mass_scale(config.model_mass_scale))
        gains = joint_gains(config, robot.description.joint_names)
        return cls(robot, gains, config.torque_limit, config.integral_limit)

    @classmethod
    def of_urdf(cls, dynamics: UrdfDynamics, config: ControllerConfig
                ) -> ComputedTorqueController:
        """
        Build the controller of a robot read from its URDF, on its exact model.

        The gains are the `computed_torque_controller` parameters'; the law saturates at each
        joint's effort limit (the URDF's: what its drives can give). Raises ValueError for a
        ``model_mass_scale`` other than 1 (the studies scale the paper's biped only).
        """
        if config.model_mass_scale != 1.0:
            raise ValueError(f'model_mass_scale: {config.model_mass_scale:g} scales the '
                             "paper's biped only; a robot from its URDF has 1")
        gains = joint_gains(config, dynamics.robot.joint_names)
        efforts = np.array([joint.effort for joint in dynamics.robot.joints])
        return cls(dynamics, gains, efforts, config.integral_limit)

    @classmethod
    def of_description(cls, description: RobotDescription, config: ControllerConfig
                       ) -> ComputedTorqueController:
        """
        Build the controller of the robot `description` runs (the node's choice).

        The paper's biped (:meth:`from_config`), or the robot of its
        ``robot_description_file`` on its exact model (:meth:`of_urdf`).
        """
        robot = selected_robot(description)
        if robot is None:
            return cls.from_config(Robot(description), config)
        return cls.of_urdf(UrdfDynamics.of(robot, description.gravity), config)

    def reset(self) -> None:
        """Forget the integrated error (e.g. after a plant reset)."""
        self.integral[:] = 0.0

    def compute(self, q: np.ndarray, qd: np.ndarray, q_ref: np.ndarray, qd_ref: np.ndarray,
                qdd_ref: np.ndarray, dt: float) -> TorqueTerms:
        """Torques for state (q, qd) tracking (q_ref, qd_ref, qdd_ref); dt [s] integrates e."""
        state, reference = self._state, self._reference
        stack_state(q, qd, state)
        stack_state(q_ref, qd_ref, reference)
        rows = np.empty((len(TERM_NAMES), self._n))
        saturated = self.compute_into(state, reference, qdd_ref, dt, rows).copy()
        return TorqueTerms(inertial=rows[0], coriolis_centrifugal=rows[1], gravity=rows[2],
                           total=rows[3], saturated=saturated)

    def compute_into(self, state: np.ndarray, reference: np.ndarray, qdd_ref: np.ndarray,
                     dt: float, out: np.ndarray) -> np.ndarray:
        """
        Write one step's torque terms into `out` (4, n), rows TERM_NAMES; return `saturated`.

        `state` is [q; qd] and `reference` [q_ref; qd_ref], each (2n,) (see
        :func:`stack_state`). The same numbers as :meth:`compute`, bit for bit, without
        building a :class:`TorqueTerms`: the form for 1 kHz loops that record or publish the
        (4, n) layout directly (``out[3]`` is the applied torque). The returned (n,) bool
        array is scratch, overwritten by the next call: copy it to keep it.
        """
        self.torque_into(state, reference, qdd_ref, dt, out[3])
        return self.terms_into(state, out)

    def torque_into(self, state: np.ndarray, reference: np.ndarray, qdd_ref: np.ndarray,
                    dt: float, out: np.ndarray) -> None:
        """
        Write the applied (saturated) torque into `out` (n,).

        Arguments as :meth:`compute_into`, whose ``out[3]`` this is, bit for bit, with the
        same integrator update, from one Pinocchio pass and no saturation mask unless the
        integrator needs it: for loops that need the command but not its split into terms
        (the in-process closed loop's stability searches and long studies), or that send
        the command before they split it (:meth:`terms_into`).
        """
        servo, n = self._servo, self._n
        # servo = qdd_ref + K_v (qd_ref - qd) + K_p e (+ K_i integral), in this order: the
        # rounding every user of the law (node, closed loop, tests) shares. The position
        # error q_ref - q stays in self._error for the integrator.
        np.subtract(reference, state, self._state_error)
        np.multiply(self._kpv, self._state_error, self._weighted)
        np.add(qdd_ref, self._v_term, servo)
        np.add(servo, self._p_term, servo)
        if self._integral_on:
            scratch = self._scratch
            np.multiply(self._ki, self.integral, scratch)
            np.add(servo, scratch, servo)
        # One RNEA: the unsaturated law M v + h + G (a new array).
        law = pin.rnea(self._model, self._data, state[:n], state[n:], servo)
        np.maximum(law, self._lower, out=out)
        np.minimum(out, self._upper, out=out)
        self._last_step = law, out
        if self._integral_on:
            self._integrate(law, np.not_equal(out, law, out=self._saturated), dt)

    def terms_into(self, state: np.ndarray, out: np.ndarray) -> np.ndarray:
        """
        Write the torque terms of the last :meth:`torque_into` into `out` (4, n).

        `state` is that call's. Rows 0-2 are the split of its unsaturated law, row 3 its
        applied torque: together what :meth:`compute_into` writes, bit for bit. Returns
        the (n,) bool mask of saturated joints (scratch, overwritten by the next call).
        """
        if self._last_step is None:
            raise RuntimeError('terms_into splits the step of a torque_into: none was made')
        law, total = self._last_step
        model, data, n = self._model, self._data, self._n
        q = state[:n]
        # The law is M v + h + G; the split needs h + G and G on their own. (Pinocchio's
        # Python bindings return new arrays, not views of `data`.)
        gravity = pin.computeGeneralizedGravity(model, data, q)
        nonlinear = pin.nonLinearEffects(model, data, q, state[n:])
        # The third argument of a ufunc is its output: no temporaries.
        np.subtract(law, nonlinear, out[0])
        np.subtract(nonlinear, gravity, out[1])
        out[2] = gravity
        out[3] = total
        return np.not_equal(total, law, out=self._saturated)

    def _integrate(self, law: np.ndarray, saturated: np.ndarray, dt: float) -> None:
        """
        Integrate the error of this step (anti-windup: conditional integration).

        The integral becomes ``where(winding, integral, clip(integral + error dt, +-limit))``
        with ``winding = saturated & (sign(error) == sign(law))``: a saturated joint stops
        integrating outward. Computed in place (the same bits as that expression): the loops
        run it at every step, where each temporary array costs more than its arithmetic.
        """
        error, integral, following = self._error, self.integral, self._next_integral
        np.multiply(error, dt, following)
        np.add(integral, following, following)
        following.clip(self._integral_lower, self._integral_upper, out=following)
        if np.count_nonzero(saturated):
            winding = self._winding
            np.equal(np.sign(error, self._error_sign), np.sign(law, self._law_sign), winding)
            np.logical_and(saturated, winding, winding)
            np.copyto(following, integral, where=winding)
        integral[:] = following
