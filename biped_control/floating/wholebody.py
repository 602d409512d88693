"""
Whole-body inverse dynamics of the floating biped: one QP per control step.

Given the Pinocchio floating state (q, v) and a :class:`TaskReference`, the
:class:`WholeBodyController` solves one dense QP (ProxQP) in

    x = [a (nv), one force (3,) per sole corner of every foot in contact]

- equalities: the six unactuated rows of ``M a + h = J_f^T f`` (floating-base dynamics) and,
  for each foot in contact, zero spatial acceleration of its sole (``J a + Jdot v``) less a
  damping of the sole's velocity (a Baumgarte-type term: a foot that slid is braked);
- inequalities: a linearised friction pyramid with a margin below the ground's friction and a
  non-negative normal force at every corner (the corners are the sole's, shrunk by
  ``cop_scale``, so the centre of pressure stays inside each foot's rectangle), and
  ``|tau| <= joint_effort_limit`` with ``tau = M_j a + h_j - J_f,j^T f``;
- cost: weighted tasks with PD feedback: CoM acceleration, torso orientation, swing-foot
  pose, joint posture, and a small force regularisation.

The torques are then ``tau = M_j a + h_j - J_f,j^T f``. A lifted foot has no force variables:
each contact pattern has a QP of its own, warm-started only from its own previous solution,
so the same sequence of inputs gives the same outputs bit for bit. Falls (torso tilt, torso
height, a QP failing for several steps) are reported as one line, never raised.
Pure computation: Pinocchio, ProxQP and numpy; no rclpy, no simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import proxsuite

from biped_control.config import LEGS, RobotDescription
from biped_control.floating.contact import MIN_NORMAL_FORCE, centre_of_pressure
from biped_control.model import build_model
from biped_control.structure import biped_structure, foot_structure

#: Rows of the friction pyramid and the normal force bound of one corner force (fx, fy, fz):
#: +-fx - mu fz <= 0, +-fy - mu fz <= 0, -fz <= 0.
_PYRAMID_ROWS = 5
_CORNERS = 4
_INFINITY = 1e20
_RANK_TOLERANCE = 1e-9   # singular values below this fraction of the largest are zero
_SOLVED = (proxsuite.proxqp.PROXQP_SOLVED,)
_FIRST_GUESS = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
_WARM_START = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT


@dataclass(frozen=True)
class WholeBodySettings:
    """Gains, weights and margins of the whole-body QP (one place; later a config section)."""

    com_hz: float = 4.0               # Hz, CoM task natural frequency
    torso_hz: float = 6.0             # Hz, torso orientation task
    foot_hz: float = 8.0              # Hz, swing-foot pose task
    posture_hz: float = 2.0           # Hz, joint posture task
    damping_ratio: float = 1.0        # of every task's PD
    contact_damping: float = 50.0     # 1/s, sole velocity braked in the contact rows
    com_weight: float = 1.0
    torso_weight: float = 0.01
    foot_weight: float = 1.0
    posture_weight: float = 1e-5
    force_weight: float = 1e-7        # 1/N^2 relative to the tasks' (m/s^2)^2
    acceleration_weight: float = 1e-7  # keeps the Hessian positive definite
    friction_margin: float = 0.75     # the QP's friction = margin * ground_friction
    cop_scale: float = 0.9            # corners at this fraction of the sole's half size
    fall_tilt_deg: float = 10.0       # deg, torso tilt beyond which the robot has fallen
    fall_height_fraction: float = 0.9  # torso below this fraction of its planned height
    infeasible_steps: int = 5         # consecutive failed QPs that count as a fall
    eps_abs: float = 1e-7             # ProxQP absolute tolerance
    max_iter: int = 200               # ProxQP iterations per solve


def pd_gains(frequency_hz: float, damping_ratio: float) -> tuple[float, float]:
    """Return (kp [1/s^2], kd [1/s]) of a second-order task at f_n and zeta."""
    wn = 2.0 * math.pi * frequency_hz
    return wn * wn, 2.0 * damping_ratio * wn


@dataclass(frozen=True)
class FootReference:
    """Desired pose and motion of one sole frame (world axes); used while it swings."""

    position: np.ndarray                     # (3,) m
    rotation: np.ndarray                     # (3, 3)
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))      # (3,) m/s
    acceleration: np.ndarray = field(default_factory=lambda: np.zeros(3))  # (3,) m/s^2


@dataclass(frozen=True)
class TaskReference:
    """What the robot should do at one instant: every task's target (world axes, SI)."""

    com: np.ndarray                  # (3,) m
    com_velocity: np.ndarray         # (3,) m/s
    com_acceleration: np.ndarray     # (3,) m/s^2
    torso_rotation: np.ndarray       # (3, 3) torso orientation in the world
    torso_height: float              # m, planned height of the torso frame (fall check)
    contact: tuple[bool, ...]        # per leg in LEGS order: the foot is on the ground
    feet: tuple[FootReference, ...]  # per leg in LEGS order
    posture: np.ndarray              # (10,) rad, joint positions in joint order


@dataclass(frozen=True)
class StepReport:
    """The outcome of one control step."""

    tau: np.ndarray          # (10,) N m, joint torques to apply
    acceleration: np.ndarray  # (nv,) the QP's generalised acceleration
    wrenches: np.ndarray     # (2, 6) per leg: planned contact force and moment about the
    #                          sole frame's origin [N, N m], world axes; zeros in swing
    corner_forces: np.ndarray  # (2, 4, 3) N, planned force at each (shrunk) sole corner
    corners: np.ndarray      # (2, 4, 3) m, those corners in the world
    zmp: np.ndarray          # (3,) m, ZMP of the planned wrenches (NaN without contact)
    status: str              # ProxQP's status name
    iterations: int
    fall: str | None         # one line when this step found the robot fallen, else None
    #: The split of the joint torques before the clip at the effort limit [N m], (10,) each:
    #: tau = inertial + nonlinear + contact, inertial = M_j a, nonlinear = h_j (Coriolis,
    #: centrifugal and gravity), contact = -J_f,j^T f of the planned contact forces.
    inertial: np.ndarray
    nonlinear: np.ndarray
    contact: np.ndarray


@dataclass
class _ContactQP:
    """The QP of one contact pattern and its constant blocks."""

    legs: tuple[int, ...]         # indices into LEGS of the feet in contact
    qp: object                    # proxsuite.proxqp.dense.QP
    friction: np.ndarray          # (5 * corners, n forces) constant pyramid rows
    initialised: bool = False


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def torso_tilt(q: np.ndarray) -> float:
    """Angle [rad] between the torso's z axis and the world's, of Pinocchio's q."""
    rotation = pin.Quaternion(np.asarray(q[3:7])).toRotationMatrix()
    return math.acos(min(1.0, max(-1.0, rotation[2, 2])))


class WholeBodyController:
    """Whole-body inverse dynamics of the floating biped, one ProxQP per step."""

    def __init__(self, description: RobotDescription,
                 settings: WholeBodySettings | None = None) -> None:
        """Build the floating model of `description` and the QPs' constant parts."""
        if description.base != 'floating':
            raise ValueError(f"whole-body controller: needs base 'floating', got "
                             f"'{description.base}'")
        self.settings = settings or WholeBodySettings()
        self.model = build_model(description)
        self.data = self.model.createData()
        self.effort_limit = description.joint_effort_limit
        self.friction = self.settings.friction_margin * description.ground_friction
        self.soles = [self.model.getFrameId(f'{leg}_sole') for leg in LEGS]
        self.torso = self.model.getFrameId('torso')
        self.sole_corners = [self.settings.cop_scale * foot_structure(description, leg)
                             .sole_corners for leg in biped_structure(description)]
        self._qps: dict[tuple[bool, ...], _ContactQP] = {}
        self._failed = 0
        self.fall: str | None = None     # the first fall reported, kept

    # -- the QP of one contact pattern --------------------------------------------------------
    def _contact_qp(self, contact: tuple[bool, ...]) -> _ContactQP:
        found = self._qps.get(contact)
        if found is not None:
            return found
        legs = tuple(i for i, touching in enumerate(contact) if touching)
        nv = self.model.nv
        n_forces = 3 * _CORNERS * len(legs)
        n_eq = 6 + 6 * len(legs)
        n_in = _PYRAMID_ROWS * _CORNERS * len(legs) + (nv - 6)
        qp = proxsuite.proxqp.dense.QP(nv + n_forces, n_eq, n_in)
        qp.settings.eps_abs = self.settings.eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.max_iter = self.settings.max_iter
        # The first solve of a pattern starts from the equality-constrained least squares (from
        # nothing, ProxQP declared feasible standing problems infeasible after one iteration);
        # every later one from this pattern's previous solution.
        qp.settings.initial_guess = _FIRST_GUESS
        mu = self.friction
        pyramid = np.array([[1.0, 0.0, -mu], [-1.0, 0.0, -mu], [0.0, 1.0, -mu],
                            [0.0, -1.0, -mu], [0.0, 0.0, -1.0]])
        friction = np.zeros((_PYRAMID_ROWS * _CORNERS * len(legs), n_forces))
        for k in range(_CORNERS * len(legs)):
            friction[_PYRAMID_ROWS * k:_PYRAMID_ROWS * (k + 1), 3 * k:3 * k + 3] = pyramid
        made = _ContactQP(legs=legs, qp=qp, friction=friction)
        self._qps[contact] = made
        return made

    # -- one step -----------------------------------------------------------------------------
    def step(self, t: float, q: np.ndarray, v: np.ndarray,
             reference: TaskReference) -> StepReport:
        """
        Solve the step's QP at state (q (17,), v (16,)) for `reference`; never raises on a fall.

        `t` [s] only labels the fall line. After a fall the QP is still solved and its torques
        returned: the caller decides whether to stop. A QP that ProxQP did not solve (see
        ``status``) returns the torques of its last iterate, clipped to the effort limit.
        """
        model, data, s = self.model, self.data, self.settings
        nv = model.nv
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        pin.computeAllTerms(model, data, q, v)
        mass = np.triu(data.M) + np.triu(data.M, 1).T
        h = data.nle.copy()
        j_com = data.Jcom.copy()
        com, com_vel = data.com[0].copy(), data.vcom[0].copy()
        # Kinematics with a = 0: the drifts Jdot v of the CoM and of the frames.
        pin.centerOfMass(model, data, q, v, np.zeros(nv))
        com_drift = data.acom[0].copy()
        pin.updateFramePlacements(model, data)
        solver = self._contact_qp(tuple(bool(c) for c in reference.contact))
        n_c = len(solver.legs)
        n_forces = 3 * _CORNERS * n_c
        nx = nv + n_forces
        hess = np.zeros((nx, nx))
        grad = np.zeros(nx)
        a_eq = np.zeros((6 + 6 * n_c, nx))
        b_eq = np.zeros(6 + 6 * n_c)
        j_f = np.zeros((n_forces, nv))
        corners_world = np.zeros((2, _CORNERS, 3))

        def add_task(weight: float, jac: np.ndarray, target: np.ndarray) -> None:
            hess[:nv, :nv] += weight * jac.T @ jac
            grad[:nv] -= weight * jac.T @ target

        kp, kd = pd_gains(s.com_hz, s.damping_ratio)
        add_task(s.com_weight, j_com, reference.com_acceleration - com_drift
                 + kp * (reference.com - com) + kd * (reference.com_velocity - com_vel))
        kp, kd = pd_gains(s.torso_hz, s.damping_ratio)
        torso = data.oMf[self.torso]
        j_torso = pin.getFrameJacobian(model, data, self.torso, world)[3:]
        torso_drift = pin.getFrameClassicalAcceleration(model, data, self.torso, world).angular
        omega = pin.getFrameVelocity(model, data, self.torso, world).angular
        rotation_error = torso.rotation @ pin.log3(torso.rotation.T @ reference.torso_rotation)
        add_task(s.torso_weight, j_torso, kp * rotation_error - kd * omega - torso_drift)
        row = 6
        for i, frame in enumerate(self.soles):
            sole = data.oMf[frame]
            j6 = pin.getFrameJacobian(model, data, frame, world)
            drift = pin.getFrameClassicalAcceleration(model, data, frame, world).vector
            velocity = pin.getFrameVelocity(model, data, frame, world).vector
            corners_world[i] = sole.translation + self.sole_corners[i] @ sole.rotation.T
            if i in solver.legs:
                k = solver.legs.index(i)
                a_eq[row:row + 6, :nv] = j6
                b_eq[row:row + 6] = -drift - s.contact_damping * velocity
                row += 6
                for c, corner in enumerate(self.sole_corners[i]):
                    r = sole.rotation @ corner
                    j_f[3 * (_CORNERS * k + c):3 * (_CORNERS * k + c) + 3] = \
                        j6[:3] - _skew(r) @ j6[3:]
            else:
                foot = reference.feet[i]
                kp, kd = pd_gains(s.foot_hz, s.damping_ratio)
                linear = (foot.acceleration + kp * (foot.position - sole.translation)
                          + kd * (foot.velocity - velocity[:3]))
                angular = (kp * sole.rotation @ pin.log3(sole.rotation.T @ foot.rotation)
                           - kd * velocity[3:])
                add_task(s.foot_weight, j6, np.concatenate((linear, angular)) - drift)
        if n_c:
            b_eq[6:] = _in_range(a_eq[6:, :nv], b_eq[6:])
        kp, kd = pd_gains(s.posture_hz, s.damping_ratio)
        posture = np.zeros((nv - 6, nv))
        posture[:, 6:] = np.eye(nv - 6)
        add_task(s.posture_weight, posture,
                 kp * (reference.posture - q[7:]) - kd * v[6:])
        hess[np.diag_indices(nv)] += s.acceleration_weight
        hess[nv:, nv:] += s.force_weight * np.eye(n_forces)
        a_eq[:6, :nv], a_eq[:6, nv:], b_eq[:6] = mass[:6], -j_f[:, :6].T, -h[:6]
        c_tau = np.hstack((mass[6:], -j_f[:, 6:].T))
        c_in = np.vstack((np.hstack((np.zeros((len(solver.friction), nv)), solver.friction)),
                          c_tau))
        n_friction = len(solver.friction)
        lower = np.concatenate((np.full(n_friction, -_INFINITY), -self.effort_limit - h[6:]))
        upper = np.concatenate((np.zeros(n_friction), self.effort_limit - h[6:]))
        if solver.initialised:
            solver.qp.update(hess, grad, a_eq, b_eq, c_in, lower, upper)
        else:
            solver.qp.init(hess, grad, a_eq, b_eq, c_in, lower, upper)
        solver.qp.solve()
        if not solver.initialised:
            solver.qp.settings.initial_guess = _WARM_START
            solver.initialised = True
        result = solver.qp.results
        x = result.x.copy()
        status = result.info.status
        inertial, contact = mass[6:] @ x[:nv], j_f[:, 6:].T @ x[nv:]
        tau = inertial + h[6:] - contact
        tau = np.clip(tau, -self.effort_limit, self.effort_limit)
        forces = np.zeros((2, _CORNERS, 3))
        for k, leg in enumerate(solver.legs):
            forces[leg] = x[nv + 3 * _CORNERS * k:nv + 3 * _CORNERS * (k + 1)].reshape(_CORNERS, 3)
        wrenches = np.zeros((2, 6))
        for i, frame in enumerate(self.soles):
            arm = corners_world[i] - data.oMf[frame].translation
            wrenches[i, :3] = forces[i].sum(axis=0)
            wrenches[i, 3:] = _cross(arm, forces[i]).sum(axis=0)
        zmp = _planned_zmp(forces, corners_world)
        self._failed = 0 if status in _SOLVED else self._failed + 1
        fall = self._check_fall(t, q, reference, status)
        return StepReport(tau=tau, acceleration=x[:nv], wrenches=wrenches,
                          corner_forces=forces, corners=corners_world, zmp=zmp,
                          status=status.name, iterations=int(result.info.iter), fall=fall,
                          inertial=inertial, nonlinear=h[6:], contact=-contact)

    def _check_fall(self, t: float, q: np.ndarray, reference: TaskReference,
                    status: object) -> str | None:
        """Return the fall line of this step (and keep the first one), or None."""
        s = self.settings
        tilt = math.degrees(torso_tilt(q))
        line = None
        if tilt > s.fall_tilt_deg:
            line = f'torso tilt {tilt:.1f} deg > {s.fall_tilt_deg:g} deg'
        elif q[2] < s.fall_height_fraction * reference.torso_height:
            line = (f'torso height {q[2] * 1e3:.1f} mm < {s.fall_height_fraction:g} x planned '
                    f'{reference.torso_height * 1e3:.1f} mm')
        elif self._failed >= s.infeasible_steps:
            line = f'QP not solved for {self._failed} steps ({status.name})'
        if line is None:
            return None
        line = f'fall at t = {t:.3f} s: {line}'
        if self.fall is None:
            self.fall = line
        return line


def _in_range(jacobian: np.ndarray, target: np.ndarray) -> np.ndarray:
    """
    Return the part of `target` that ``jacobian @ a`` can reach (its projection on the range).

    With both feet on the ground the soles' Jacobian (12, nv) loses rank in the sagittal
    postures (11 at q = 0 and with bent knees): a leg has five joints and no ankle roll, so
    the feet cannot be pulled apart sideways, and a drift along that direction
    (from joint velocities, or the damping of a sliding foot) has no acceleration that
    cancels it: the ground takes it as an internal force. Kept, it makes the QP infeasible.
    """
    u, singular, _ = np.linalg.svd(jacobian, full_matrices=False)
    basis = u[:, singular > _RANK_TOLERANCE * singular[0]]
    return basis @ (basis.T @ target)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs ten times more at this size)."""
    return np.stack((a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), axis=1)


def _planned_zmp(forces: np.ndarray, corners: np.ndarray) -> np.ndarray:
    """ZMP (3,) on z = 0 of point forces (.., 3) at points (.., 3); NaN when nothing pushes."""
    f = forces.reshape(-1, 3)
    total = f.sum(axis=0)
    if not total[2] > MIN_NORMAL_FORCE:
        return np.full(3, np.nan)
    moment = _cross(corners.reshape(-1, 3), f).sum(axis=0)    # about the world origin
    return centre_of_pressure(total, moment, np.zeros(3))
