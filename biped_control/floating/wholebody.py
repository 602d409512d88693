"""
Whole-body inverse dynamics of the floating biped: one QP per control step.

Given the Pinocchio floating state (q, v) and a :class:`TaskReference`, the
:class:`WholeBodyController` solves one dense QP in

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

The step is organised as TSID's formulation: it reads the state's terms once, each task object
(:class:`_Task`: CoM, torso, each swinging foot, posture) adds its weighted cost to the step's
:class:`_Formulation`, the contact and dynamics builders add the equality rows, the bounds
builder the inequalities, then one solve and the torques' recovery. A new task is a new
:class:`_Task` subclass, not more lines in the step.

The torques are then ``tau = M_j a + h_j - J_f,j^T f``. A lifted foot has no force variables:
each contact pattern has a QP of its own, warm-started only from its own previous solution,
so the same sequence of inputs gives the same outputs bit for bit. The solve first takes the
cost's minimiser on the equality rows alone (one KKT solve): when that keeps every bound it is
the QP's one optimum (H is positive definite), which is every step of standing, swaying and
squatting; only a step that presses a bound goes to ProxQP (``StepReport.status``). The
planned contact (corner forces, wrenches, corners, ZMP) is worked out when first read
(:class:`PlannedContact`): a node answering states never reads it. Falls (torso tilt, torso
height, a QP failing for several steps) are reported as one line, never raised.
Pure computation: Pinocchio, ProxQP, LAPACK and numpy; no rclpy, no simulator.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import pinocchio as pin
import proxsuite
from scipy.linalg import lapack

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
_FULL_RANK_BOUND = 1e-5  # a lower bound of sigma_min / sigma_max above this: full rank
_SOLVED = (proxsuite.proxqp.PROXQP_SOLVED,)
_FIRST_GUESS = proxsuite.proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
_WARM_START = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
_SVD = lapack.dgesvd
_CHOLESKY = lapack.dpotrf          # upper factor; the other triangle zeroed
_TRIANGULAR_INVERSE = lapack.dtrtri
_SYMMETRIC_SOLVE = lapack.dsysv
#: The status of a step whose equality-constrained optimum kept every bound (no QP iterations).
EQUALITY_OPTIMUM = 'EQUALITY_OPTIMUM'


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


class PlannedContact:
    """
    The contact a step's QP planned, worked out when first read (a node never reads it).

    From the QP's corner forces and the soles' placements of that step (copies): the corner
    forces per leg (2, 4, 3) [N], their wrench about each sole frame's origin (2, 6) [N, N m]
    (zeros for a lifted foot), the corners in the world (2, 4, 3) [m] and the ZMP (3,) [m] of
    those forces (NaN without contact). A sole's moment is ``sum_c r_c x f_c`` (the corners'
    cross-product matrices of the contact rows); their moment about the world origin adds
    ``o x F`` per sole.
    """

    def __init__(self, forces: np.ndarray, legs: tuple[int, ...], corner_skew: np.ndarray,
                 sole_corners: list[np.ndarray], rotations: np.ndarray,
                 translations: np.ndarray) -> None:
        """Keep the step's numbers: forces (3 per corner of each leg in `legs`), placements."""
        self._forces, self._legs, self._skew = forces, legs, corner_skew
        self._sole_corners, self._rotations, self._translations = (
            sole_corners, rotations, translations)

    @cached_property
    def _values(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        f = self._forces
        forces = np.zeros((2, _CORNERS, 3))
        wrenches = np.zeros((2, 6))
        for k, leg in enumerate(self._legs):
            rows = slice(3 * _CORNERS * k, 3 * _CORNERS * (k + 1))
            forces[leg] = f[rows].reshape(_CORNERS, 3)
            wrenches[leg, :3] = forces[leg].sum(axis=0)
            # [r]x^T = -[r]x: the stacked matrices' transpose applied to f is minus the moment.
            np.negative(f[rows] @ self._skew[rows], out=wrenches[leg, 3:])
        corners = np.empty((2, _CORNERS, 3))
        for i, rotation in enumerate(self._rotations):
            np.matmul(self._sole_corners[i], rotation.T, out=corners[i])
        corners += self._translations[:, None]
        total = wrenches[:, :3].sum(axis=0)
        if not total[2] > MIN_NORMAL_FORCE:
            return forces, wrenches, corners, np.full(3, np.nan)
        moment = (_cross(self._translations, wrenches[:, :3]) + wrenches[:, 3:]).sum(axis=0)
        return forces, wrenches, corners, centre_of_pressure(total, moment, np.zeros(3))

    @property
    def corner_forces(self) -> np.ndarray:
        """(2, 4, 3) N, the planned force at each (shrunk) sole corner; zeros in swing."""
        return self._values[0]

    @property
    def wrenches(self) -> np.ndarray:
        """(2, 6) per leg: planned force and moment about the sole frame's origin, world axes."""
        return self._values[1]

    @property
    def corners(self) -> np.ndarray:
        """(2, 4, 3) m, the (shrunk) sole corners in the world."""
        return self._values[2]

    @property
    def zmp(self) -> np.ndarray:
        """(3,) m, the ZMP of the planned forces (NaN without contact)."""
        return self._values[3]


@dataclass(frozen=True)
class StepReport:
    """The outcome of one control step."""

    tau: np.ndarray          # (10,) N m, joint torques to apply
    acceleration: np.ndarray  # (nv,) the QP's generalised acceleration
    planned: PlannedContact  # the planned contact (forces, wrenches, corners, ZMP)
    status: str              # EQUALITY_OPTIMUM or ProxQP's status name
    iterations: int          # ProxQP's iterations (0 for EQUALITY_OPTIMUM)
    solved: bool             # the QP was solved (a solution within the tolerances)
    fall: str | None         # one line when this step found the robot fallen, else None
    #: The split of the joint torques before the clip at the effort limit [N m], (10,) each:
    #: tau = inertial + nonlinear + contact, inertial = M_j a, nonlinear = h_j (Coriolis,
    #: centrifugal and gravity), contact = -J_f,j^T f of the planned contact forces.
    inertial: np.ndarray
    nonlinear: np.ndarray
    contact: np.ndarray


@dataclass(slots=True)
class _FrameMotion:
    """
    One frame at the step's state, world-aligned axes at the frame (LOCAL_WORLD_ALIGNED).

    Views into the controller's Pinocchio data where Pinocchio gives them: valid until the
    next step's terms.
    """

    rotation: np.ndarray     # (3, 3) the frame's orientation in the world
    translation: np.ndarray  # (3,) m, its origin in the world
    jacobian: np.ndarray   # (6, nv) [linear; angular]
    drift: np.ndarray      # (6,) its classical acceleration at a = 0 (Jdot v)
    velocity: np.ndarray   # (6,) [m/s; rad/s]


@dataclass(slots=True)
class _RobotState:
    """What the step's tasks and rows read of the state (q, v): Pinocchio's terms, world axes."""

    q: np.ndarray                 # (nq,)
    v: np.ndarray                 # (nv,)
    mass: np.ndarray              # (nv, nv) M, both triangles
    h: np.ndarray                 # (nv,) nonlinear effects (Coriolis, centrifugal, gravity)
    com_jacobian: np.ndarray      # (3, nv)
    com: np.ndarray               # (3,) m
    com_velocity: np.ndarray      # (3,) m/s
    com_drift: np.ndarray         # (3,) m/s^2, the CoM's acceleration at a = 0
    torso: _FrameMotion
    soles: tuple[_FrameMotion, ...]   # per leg in LEGS order


@dataclass(frozen=True)
class _Task(ABC):
    """A weighted acceleration task: the cost ``weight / 2 |J a - target|^2``, target by PD."""

    weight: float
    kp: float              # 1/s^2
    kd: float              # 1/s

    @abstractmethod
    def equation(self, state: _RobotState,
                 reference: TaskReference) -> tuple[np.ndarray, np.ndarray]:
        """Return the task's (J (m, nv), target (m,)): its acceleration J a should be target."""

    def add_to(self, problem: _Formulation, state: _RobotState,
               reference: TaskReference) -> None:
        """Add the task's weighted cost at `state` to `problem`."""
        problem.add_cost(self.weight, *self.equation(state, reference))


@dataclass(frozen=True)
class _ComTask(_Task):
    """The CoM follows the reference's CoM trajectory."""

    def equation(self, state: _RobotState,
                 reference: TaskReference) -> tuple[np.ndarray, np.ndarray]:
        """Return (J_com, desired CoM acceleration less its drift)."""
        target = (reference.com_acceleration - state.com_drift
                  + self.kp * (reference.com - state.com)
                  + self.kd * (reference.com_velocity - state.com_velocity))
        return state.com_jacobian, target


@dataclass(frozen=True)
class _TorsoTask(_Task):
    """The torso's orientation follows the reference's (its angular acceleration only)."""

    def equation(self, state: _RobotState,
                 reference: TaskReference) -> tuple[np.ndarray, np.ndarray]:
        """Return (the torso's angular Jacobian, desired angular acceleration less its drift)."""
        torso = state.torso
        rotation = torso.rotation
        error = rotation @ pin.log3(rotation.T @ reference.torso_rotation)
        return (torso.jacobian[3:],
                self.kp * error - self.kd * torso.velocity[3:] - torso.drift[3:])


@dataclass(frozen=True)
class _SwingFootTask(_Task):
    """A lifted sole follows its reference pose; added only while that foot swings."""

    leg: int               # index into LEGS

    def equation(self, state: _RobotState,
                 reference: TaskReference) -> tuple[np.ndarray, np.ndarray]:
        """Return (the sole's Jacobian, desired spatial acceleration less its drift)."""
        sole, foot = state.soles[self.leg], reference.feet[self.leg]
        rotation = sole.rotation
        linear = (foot.acceleration + self.kp * (foot.position - sole.translation)
                  + self.kd * (foot.velocity - sole.velocity[:3]))
        angular = (self.kp * rotation @ pin.log3(rotation.T @ foot.rotation)
                   - self.kd * sole.velocity[3:])
        return sole.jacobian, np.concatenate((linear, angular)) - sole.drift


@dataclass(frozen=True)
class _PostureTask(_Task):
    """The joints follow the reference posture (weighted low: it only fills the null space)."""

    selection: np.ndarray  # (nv - 6, nv) picks the joints' accelerations out of a

    def equation(self, state: _RobotState,
                 reference: TaskReference) -> tuple[np.ndarray, np.ndarray]:
        """Return (the joint selection, desired joint accelerations)."""
        return (self.selection,
                self.kp * (reference.posture - state.q[7:]) - self.kd * state.v[6:])

    def add_to(self, problem: _Formulation, state: _RobotState,
               reference: TaskReference) -> None:
        """Add the cost on the joints' accelerations: J^T J is the identity on their block."""
        _, target = self.equation(state, reference)
        problem.add_joint_cost(self.weight, target)


class _Formulation:
    """
    The QP of one contact pattern in x = [a (nv), forces], its arrays refilled at every step.

    ``min 1/2 x^T H x + g^T x`` s.t. ``A x = b`` and ``lower <= C x <= upper``. The cost gathers
    the tasks' terms and the regularisation; the equality rows are the floating-base dynamics
    (rows 0..5) and one block of six per contact sole; the inequality rows the constant
    friction pyramids, then the joint torques' bounds. It also holds J_f (n forces, nv), the
    corners' Jacobian, which maps the forces into the dynamics. The arrays are allocated once
    per pattern (ProxQP copies what it is given): a step writes every entry that can change.
    """

    __slots__ = ('nv', 'n_friction', 'hessian', 'gradient', 'a_eq', 'b_eq', 'force_jacobian',
                 'sole_jacobian', 'corner_skew', 'c_in', 'lower', 'upper', 'contact_basis',
                 '_diagonal')

    def __init__(self, nv: int, n_forces: int, n_eq: int, friction: np.ndarray) -> None:
        """Allocate the arrays for `n_forces` forces; `friction` holds the constant rows of C."""
        self.nv = nv
        nx = nv + n_forces
        self.n_friction = n_friction = len(friction)
        self.hessian = np.zeros((nx, nx))
        self._diagonal = self.hessian.reshape(-1)[::nx + 1]     # a view of H's
        self.gradient = np.zeros(nx)
        self.a_eq = np.zeros((n_eq, nx))
        self.b_eq = np.zeros(n_eq)
        self.force_jacobian = np.zeros((n_forces, nv))
        #: The contact soles' Jacobians (6 per sole, nv), column-major as LAPACK reads them.
        self.sole_jacobian = np.zeros((n_eq - 6, nv), order='F')
        #: [r]x (3, 3) of each contact corner's offset r from its sole's origin, stacked.
        self.corner_skew = np.zeros((n_forces, 3))
        self.c_in = np.zeros((n_friction + nv - 6, nx))
        self.c_in[:n_friction] = friction
        self.lower = np.full(len(self.c_in), -_INFINITY)
        self.upper = np.zeros(len(self.c_in))
        #: An orthonormal basis (6 per sole, r) of the soles' Jacobian's range when it has
        #: lost rank (the contact rows are then dependent), None at full row rank.
        self.contact_basis: np.ndarray | None = None

    def start(self) -> None:
        """Start the step's cost from zero."""
        self.hessian.fill(0.0)
        self.gradient.fill(0.0)

    def add_cost(self, weight: float, jacobian: np.ndarray, target: np.ndarray) -> None:
        """Add ``weight / 2 |J a - target|^2`` (less its constant) to the cost."""
        nv = self.nv
        self.hessian[:nv, :nv] += weight * jacobian.T @ jacobian
        self.gradient[:nv] -= weight * jacobian.T @ target

    def add_joint_cost(self, weight: float, target: np.ndarray) -> None:
        """Add ``weight / 2 |a_joints - target|^2``: the cost of J = [0 I] without its product."""
        self._diagonal[6:self.nv] += weight
        self.gradient[6:self.nv] -= weight * target

    def regularise(self, acceleration_weight: float, force_weight: float) -> None:
        """Add ``(w_a |a|^2 + w_f |f|^2) / 2``: H positive definite, the forces' split unique."""
        self._diagonal[:self.nv] += acceleration_weight
        self._diagonal[self.nv:] += force_weight


@dataclass(frozen=True)
class _Solution:
    """A step's QP solution: x, the solver's status name and iterations, and whether solved."""

    x: np.ndarray
    status: str
    iterations: int
    solved: bool


@dataclass
class _ContactQP:
    """The QP of one contact pattern: its solver and its formulation's arrays."""

    legs: tuple[int, ...]         # indices into LEGS of the feet in contact
    qp: object                    # proxsuite.proxqp.dense.QP
    problem: _Formulation
    tolerance: float              # the solvers' feasibility tolerance (ProxQP's eps_abs)
    initialised: bool = False

    def solve(self) -> _Solution:
        """
        Solve the problem: the equality-constrained optimum if it keeps every bound, else ProxQP.

        H is positive definite, so the QP has one optimum. The minimiser of the cost on the
        equality rows alone (one KKT solve, :func:`_equality_optimum`) is that optimum
        whenever it also keeps every inequality (within `tolerance`, ProxQP's own): it meets
        the QP's optimality conditions with no inequality active. Standing and swaying that is
        every step (its status ``EQUALITY_OPTIMUM``, 0 iterations); a step that presses a bound
        (a hard push, a friction cone's edge) is solved by ProxQP, warm-started from this
        pattern's last ProxQP solution.
        """
        problem = self.problem
        x = _equality_optimum(problem)
        if x is not None:
            bounded = problem.c_in @ x
            if ((bounded <= problem.upper + self.tolerance).all()
                    and (bounded >= problem.lower - self.tolerance).all()):
                return _Solution(x, EQUALITY_OPTIMUM, 0, True)
        args = (problem.hessian, problem.gradient, problem.a_eq, problem.b_eq,
                problem.c_in, problem.lower, problem.upper)
        if self.initialised:
            self.qp.update(*args)
        else:
            self.qp.init(*args)
        self.qp.solve()
        if not self.initialised:
            self.qp.settings.initial_guess = _WARM_START
            self.initialised = True
        result = self.qp.results
        status = result.info.status
        return _Solution(result.x.copy(), status.name, int(result.info.iter),
                         status in _SOLVED)


def _equality_optimum(problem: _Formulation) -> np.ndarray | None:
    """
    Return the minimiser of the cost on the equality rows alone, or None if singular.

    The KKT system ``[[H, A^T], [A, 0]] [x; -y] = [-g; b]`` by LAPACK's symmetric indefinite
    solver (dsysv). Dependent contact rows (:attr:`_Formulation.contact_basis`) are replaced
    by their independent combinations ``U^T J a = U^T b`` (the target is in the range).
    """
    hessian, a_eq, b_eq = problem.hessian, problem.a_eq, problem.b_eq
    if problem.contact_basis is not None:
        basis = problem.contact_basis
        a_eq = np.concatenate((a_eq[:6], basis.T @ a_eq[6:]))
        b_eq = np.concatenate((b_eq[:6], basis.T @ b_eq[6:]))
    nx, m = len(hessian), len(a_eq)
    kkt = np.zeros((nx + m, nx + m))
    kkt[:nx, :nx] = hessian
    kkt[nx:, :nx] = a_eq
    kkt[:nx, nx:] = a_eq.T
    rhs = np.concatenate((-problem.gradient, b_eq))
    _, _, solution, info = _SYMMETRIC_SOLVE(kkt, rhs)
    if info != 0:
        return None
    return solution[:nx]


#: ``r @ _SKEW`` is the cross-product matrix [r]x of each row r of an (n, 3) array, flattened
#: row by row to (n, 9): [r]x[i, j] = -eps_ijk r_k (exact: every product is by 0 or +-1).
_SKEW = np.zeros((3, 9))
for _i, _j, _k in ((0, 1, 2), (1, 2, 0), (2, 0, 1)):
    _SKEW[_k, 3 * _i + _j], _SKEW[_k, 3 * _j + _i] = -1.0, 1.0


def torso_tilt(q: np.ndarray) -> float:
    """Angle [rad] between the torso's z axis and the world's, of Pinocchio's q."""
    x, y = float(q[3]), float(q[4])
    # The rotation's (2, 2) entry, as Eigen's toRotationMatrix writes it.
    z_z = 1.0 - (2.0 * x * x + 2.0 * y * y)
    return math.acos(min(1.0, max(-1.0, z_z)))


class WholeBodyController:
    """Whole-body inverse dynamics of the floating biped, one QP per step."""

    def __init__(self, description: RobotDescription,
                 settings: WholeBodySettings | None = None) -> None:
        """Build the floating model of `description`, its tasks and the QPs' constant parts."""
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
        self._lower = np.tril_indices(self.model.nv, -1)   # M's strict lower triangle
        self._zero_acceleration = np.zeros(self.model.nv)
        self._make_tasks()
        self._qps: dict[tuple[bool, ...], _ContactQP] = {}
        self._failed = 0
        self.fall: str | None = None     # the first fall reported, kept

    def _make_tasks(self) -> None:
        """Build the weighted tasks of the settings; the step only feeds them the reference."""
        s, nv = self.settings, self.model.nv

        def gains(frequency_hz: float) -> tuple[float, float]:
            return pd_gains(frequency_hz, s.damping_ratio)

        selection = np.zeros((nv - 6, nv))
        selection[:, 6:] = np.eye(nv - 6)
        self._com_task = _ComTask(s.com_weight, *gains(s.com_hz))
        self._torso_task = _TorsoTask(s.torso_weight, *gains(s.torso_hz))
        self._foot_tasks = tuple(_SwingFootTask(s.foot_weight, *gains(s.foot_hz), leg=i)
                                 for i in range(len(LEGS)))
        self._posture_task = _PostureTask(s.posture_weight, *gains(s.posture_hz),
                                          selection=selection)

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
        friction = np.zeros((_PYRAMID_ROWS * _CORNERS * len(legs), nv + n_forces))
        for k in range(_CORNERS * len(legs)):
            friction[_PYRAMID_ROWS * k:_PYRAMID_ROWS * (k + 1),
                     nv + 3 * k:nv + 3 * k + 3] = pyramid
        made = _ContactQP(legs=legs, qp=qp, problem=_Formulation(nv, n_forces, n_eq, friction),
                          tolerance=self.settings.eps_abs)
        self._qps[contact] = made
        return made

    # -- one step -----------------------------------------------------------------------------
    def step(self, t: float, q: np.ndarray, v: np.ndarray,
             reference: TaskReference) -> StepReport:
        """
        Solve the step's QP at state (q (17,), v (16,)) for `reference`; never raises on a fall.

        `t` [s] only labels the fall line. After a fall the QP is still solved and its torques
        returned: the caller decides whether to stop. A QP that ProxQP did not solve (see
        ``status``, ``solved``) returns the torques of its last iterate, clipped to the effort
        limit.
        """
        state = self._read_state(q, v)
        solver = self._contact_qp(tuple(bool(c) for c in reference.contact))
        problem = solver.problem
        self._add_task_costs(problem, state, reference, solver.legs)
        self._add_contact_rows(problem, state, solver.legs)
        self._add_dynamics_rows(problem, state)
        self._add_bounds(problem, state)
        result = solver.solve()
        return self._report(t, state, reference, solver.legs, problem, result)

    def _read_state(self, q: np.ndarray, v: np.ndarray) -> _RobotState:
        """
        Run Pinocchio's terms at (q, v) and read what the tasks and rows need.

        The data keep computeAllTerms' terms and the frame placements (callers read them after
        the step); the drifts are the kinematics at a = 0.
        """
        model, data = self.model, self.data
        pin.computeAllTerms(model, data, q, v)
        mass = data.M.copy()          # computeAllTerms fills the upper triangle
        mass[self._lower] = mass.T[self._lower]
        h = data.nle.copy()
        j_com = data.Jcom.copy()
        com, com_velocity = data.com[0].copy(), data.vcom[0].copy()
        pin.centerOfMass(model, data, q, v, self._zero_acceleration)
        com_drift = data.acom[0].copy()
        pin.updateFramePlacements(model, data)
        torso = self._frame_motion(self.torso)
        soles = tuple(self._frame_motion(frame) for frame in self.soles)
        return _RobotState(q=q, v=v, mass=mass, h=h, com_jacobian=j_com, com=com,
                           com_velocity=com_velocity, com_drift=com_drift, torso=torso,
                           soles=soles)

    def _frame_motion(self, frame: int) -> _FrameMotion:
        """Return `frame`'s placement, Jacobian, drift and velocity of the data's kinematics."""
        model, data = self.model, self.data
        world = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
        placement = data.oMf[frame]
        return _FrameMotion(
            rotation=placement.rotation, translation=placement.translation,
            jacobian=pin.getFrameJacobian(model, data, frame, world),
            drift=pin.getFrameClassicalAcceleration(model, data, frame, world).vector,
            velocity=pin.getFrameVelocity(model, data, frame, world).vector)

    def _add_task_costs(self, problem: _Formulation, state: _RobotState,
                        reference: TaskReference, legs: tuple[int, ...]) -> None:
        """
        Add the tasks' costs: CoM, torso, each lifted foot, posture, then the regularisation.

        The order is fixed: the sums into one Hessian make the bits of the result.
        """
        problem.start()
        swing = tuple(task for task in self._foot_tasks if task.leg not in legs)
        for task in (self._com_task, self._torso_task, *swing, self._posture_task):
            task.add_to(problem, state, reference)
        problem.regularise(self.settings.acceleration_weight, self.settings.force_weight)

    def _add_contact_rows(self, problem: _Formulation, state: _RobotState,
                          legs: tuple[int, ...]) -> None:
        """
        Add each contact sole's rows and its corners' Jacobian J_f.

        Six rows per sole: its spatial acceleration ``J a = -Jdot v - damping * J v`` (zero
        with the sole's velocity braked), kept to the part the soles' Jacobian can reach.
        A corner at r (world axes) from the sole's origin moves with ``J_lin - [r]x J_ang``.
        """
        nv, damping = self.model.nv, self.settings.contact_damping
        for k, leg in enumerate(legs):
            sole = state.soles[leg]
            problem.sole_jacobian[6 * k:6 * (k + 1)] = sole.jacobian
            problem.b_eq[6 + 6 * k:12 + 6 * k] = -sole.drift - damping * sole.velocity
            rows = slice(3 * _CORNERS * k, 3 * _CORNERS * (k + 1))
            skew = problem.corner_skew[rows]
            offsets = self.sole_corners[leg] @ sole.rotation.T         # (4, 3): R c per corner
            np.matmul(offsets, _SKEW, out=skew.reshape(_CORNERS, 9))
            turning = skew @ sole.jacobian[3:]
            np.subtract(sole.jacobian[:3], turning.reshape(_CORNERS, 3, nv),
                        out=problem.force_jacobian[rows].reshape(_CORNERS, 3, nv))
        if legs:
            problem.a_eq[6:, :nv] = problem.sole_jacobian
            problem.b_eq[6:], problem.contact_basis = _in_range(problem.sole_jacobian,
                                                                problem.b_eq[6:])
        else:
            problem.contact_basis = None

    def _add_dynamics_rows(self, problem: _Formulation, state: _RobotState) -> None:
        """Add rows 0..5, the unactuated rows of ``M a + h = J_f^T f`` (J_f: the contact rows')."""
        nv = self.model.nv
        problem.a_eq[:6, :nv] = state.mass[:6]
        problem.a_eq[:6, nv:] = problem.force_jacobian[:, :6].T
        np.negative(problem.a_eq[:6, nv:], out=problem.a_eq[:6, nv:])
        problem.b_eq[:6] = state.h[:6]
        np.negative(problem.b_eq[:6], out=problem.b_eq[:6])

    def _add_bounds(self, problem: _Formulation, state: _RobotState) -> None:
        """
        Write the inequality rows after the friction ones: the joint torques' bounds.

        Five constant rows per corner force (its friction pyramid and ``f_z >= 0``), then
        ``|tau| <= joint_effort_limit`` with ``tau = M_j a + h_j - J_f,j^T f``.
        """
        nv, first = self.model.nv, problem.n_friction
        torque = problem.c_in[first:]
        torque[:, :nv] = state.mass[6:]
        np.negative(problem.force_jacobian[:, 6:].T, out=torque[:, nv:])
        h_joints = state.h[6:]
        np.subtract(-self.effort_limit, h_joints, out=problem.lower[first:])
        np.subtract(self.effort_limit, h_joints, out=problem.upper[first:])

    def _report(self, t: float, state: _RobotState, reference: TaskReference,
                legs: tuple[int, ...], problem: _Formulation, result: _Solution) -> StepReport:
        """Recover the torques and the fall check from the QP's result; keep the plan's data."""
        nv = self.model.nv
        x = result.x
        inertial = state.mass[6:] @ x[:nv]
        contact = problem.force_jacobian[:, 6:].T @ x[nv:]
        tau = inertial + state.h[6:] - contact
        np.clip(tau, -self.effort_limit, self.effort_limit, out=tau)
        soles = state.soles
        planned = PlannedContact(
            x[nv:], legs, problem.corner_skew.copy(), self.sole_corners,
            np.array([soles[0].rotation, soles[1].rotation]),
            np.array([soles[0].translation, soles[1].translation]))
        self._failed = 0 if result.solved else self._failed + 1
        fall = self._check_fall(t, state.q, reference, result.status)
        return StepReport(tau=tau, acceleration=x[:nv], planned=planned, status=result.status,
                          iterations=result.iterations, solved=result.solved, fall=fall,
                          inertial=inertial, nonlinear=state.h[6:], contact=-contact)

    def _check_fall(self, t: float, q: np.ndarray, reference: TaskReference,
                    status: str) -> str | None:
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
            line = f'QP not solved for {self._failed} steps ({status})'
        if line is None:
            return None
        line = f'fall at t = {t:.3f} s: {line}'
        if self.fall is None:
            self.fall = line
        return line


def _in_range(jacobian: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """
    Return the part of `target` that ``jacobian @ a`` can reach, and a basis of that range.

    With both feet on the ground the soles' Jacobian (12, nv) loses rank in the sagittal
    postures (11 at q = 0 and with bent knees): a leg has five joints and no ankle roll, so
    the feet cannot be pulled apart sideways, and a drift along that direction
    (from joint velocities, or the damping of a sliding foot) has no acceleration that
    cancels it: the ground takes it as an internal force. Kept, it makes the QP infeasible.
    The range is spanned by the left singular vectors of the singular values above
    ``_RANK_TOLERANCE`` of the largest: LAPACK's dgesvd on the column-major `jacobian`,
    called directly (numpy's svd, dgesdd through its gufunc, costs a third more here); they
    are returned as the basis (m, r). A Jacobian of full row rank by that rule (the yawed
    posture of the sway) reaches every target: :func:`_full_row_rank` tells so for a fifth
    of the SVD's cost, and the target is then returned as it is, with None for the basis.
    """
    if _full_row_rank(jacobian):
        return target, None
    u, singular, _, info = _SVD(jacobian, compute_uv=1, full_matrices=0)
    if info != 0:
        raise np.linalg.LinAlgError(f'SVD of the contact Jacobian: LAPACK error {info}')
    basis = u[:, singular > _RANK_TOLERANCE * singular[0]]
    return basis @ (basis.T @ target), basis


def _full_row_rank(jacobian: np.ndarray) -> bool:
    """
    Tell whether `jacobian` (m <= n) certainly has every singular value above the tolerance.

    A sufficient test: with ``J J^T = U^T U`` (Cholesky), ``sigma_min^2 = lambda_min(J J^T)
    >= 1 / |U^-1|_F^2`` and ``sigma_max <= |J|_F``, so ``sigma_min / sigma_max >= 1 /
    (|U^-1|_F |J|_F)``. True when that bound exceeds :data:`_FULL_RANK_BOUND`, four orders
    of magnitude above ``_RANK_TOLERANCE``, far beyond the rounding of these products (the
    sway's soles: a bound of 4e-3 for a ratio of 1e-2). False when it does not, or the
    Cholesky fails (a rank-deficient J J^T): then the SVD decides.
    """
    factor, info = _CHOLESKY(jacobian @ jacobian.T)
    if info != 0:
        return False
    inverse, info = _TRIANGULAR_INVERSE(factor)
    if info != 0:
        return False
    return bool(np.linalg.norm(inverse) * np.linalg.norm(jacobian) * _FULL_RANK_BOUND < 1.0)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays (np.cross costs ten times more at this size)."""
    out = np.empty(a.shape)
    np.subtract(a[:, 1] * b[:, 2], a[:, 2] * b[:, 1], out=out[:, 0])
    np.subtract(a[:, 2] * b[:, 0], a[:, 0] * b[:, 2], out=out[:, 1])
    np.subtract(a[:, 0] * b[:, 1], a[:, 1] * b[:, 0], out=out[:, 2])
    return out
