"""
`Robot`: one object for the kinematics and dynamics of the biped's lower body.

Kinematics per leg use the numpy DH formulation (:mod:`biped_control.kinematics`,
:mod:`biped_control.ik`); whole-body dynamics use Pinocchio on the model built by
:mod:`biped_control.model`. Joint vectors of the whole body are (10,) in DESIGN.md order;
per-leg vectors are (5,), DH joints 1..5.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pinocchio as pin

from biped_control.config import (
    LEGS, N_JOINTS, N_LEG_JOINTS, ConfigError, RobotDescription, load_config)
from biped_control.ik import IKResult, LegIK
from biped_control.kinematics import LegKinematics, check_leg
from biped_control.model import build_model


def _vector(name: str, value: np.ndarray, size: int) -> np.ndarray:
    array = np.asarray(value, dtype=float)
    if array.shape != (size,):
        raise ValueError(f'{name}: expected shape ({size},), got {array.shape}')
    return array


class Robot:
    """Kinematics and dynamics of the 10-DOF lower body with a fixed torso."""

    def __init__(self, description: RobotDescription) -> None:
        """
        Build the Pinocchio model and the per-leg kinematics from `description`.

        Raises ConfigError for ``base: floating``: these joint-space dynamics hold only for
        a torso welded to the world (the floating model is :func:`build_model`'s).
        """
        if description.base != 'fixed':
            raise ConfigError(f"base: the joint-space Robot needs the fixed torso, got "
                              f"{description.base!r}")
        self.description = description
        self.model = build_model(description)
        self.data = self.model.createData()
        self._kinematics = {leg: LegKinematics(description, leg) for leg in LEGS}
        self._ik = {leg: LegIK(description, leg) for leg in LEGS}
        self._toe_frames = {leg: self.model.getFrameId(f'{leg}_toe') for leg in LEGS}

    # -- structure --------------------------------------------------------------------------
    @property
    def joint_names(self) -> tuple[str, ...]:
        """The 10 joint names in message and array order."""
        return self.description.joint_names

    @property
    def lower_limits(self) -> np.ndarray:
        """(10,) lower joint limits [rad]."""
        return np.tile(self.description.lower_limits, 2)

    @property
    def upper_limits(self) -> np.ndarray:
        """(10,) upper joint limits [rad]."""
        return np.tile(self.description.upper_limits, 2)

    @staticmethod
    def leg_slice(leg: str) -> slice:
        """Slice of `leg`'s joints in a (10,) vector."""
        start = LEGS.index(check_leg(leg)) * N_LEG_JOINTS
        return slice(start, start + N_LEG_JOINTS)

    # -- kinematics -------------------------------------------------------------------------
    def fk(self, q: np.ndarray, leg: str = 'right', frame: str = 'torso') -> np.ndarray:
        """Toe pose (4, 4) of `leg` for its joints q (5,), in frame 'torso' or 'dh'."""
        return self._kinematics[check_leg(leg)].toe_pose(_vector('q', q, N_LEG_JOINTS), frame)

    def link_frames(self, q: np.ndarray, leg: str = 'right', frame: str = 'torso') -> np.ndarray:
        """Poses (6, 4, 4) of DH frames 0..5 of `leg` (frame 5 is the toe)."""
        return self._kinematics[check_leg(leg)].link_frames(_vector('q', q, N_LEG_JOINTS),
                                                            frame)

    def jacobian(self, q: np.ndarray, leg: str = 'right', frame: str = 'torso') -> np.ndarray:
        """Geometric toe Jacobian (6, 5), rows [linear; angular], axes of `frame`."""
        return self._kinematics[check_leg(leg)].jacobian(_vector('q', q, N_LEG_JOINTS), frame)

    def ik(self, target: np.ndarray, leg: str = 'right', frame: str = 'torso',
           seed: np.ndarray | None = None) -> IKResult:
        """Joints of `leg` that put the toe on `target` (3-vector or 4x4 pose) in `frame`."""
        return self._ik[check_leg(leg)].solve(target, frame, seed)

    def ik_path1(self, pose: np.ndarray, leg: str = 'right',
                 frame: str = 'torso') -> list[np.ndarray]:
        """Return the paper's closed-form path-1 solutions (q2 = q3 = 0), both knee branches."""
        return self._ik[check_leg(leg)].path1(pose, frame)

    def ik_closed_form(self, pose: np.ndarray, leg: str = 'right',
                       frame: str = 'torso') -> list[np.ndarray]:
        """
        Return every exact joint vector (5,) that puts `leg`'s toe on the 4x4 `pose`.

        The paper's transform approach carried through for every joint (path 2 and any
        reachable pose; derivation in :mod:`biped_control.ik`); both knee branches where
        the pose has two. Angles in (-pi, pi], limits not applied; [] if unreachable.
        """
        return self._ik[check_leg(leg)].closed_form(pose, frame)

    # -- dynamics ---------------------------------------------------------------------------
    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        """Joint-space inertia matrix M(q), (10, 10), symmetric positive definite."""
        m = pin.crba(self.model, self.data, _vector('q', q, N_JOINTS))
        return np.triu(m) + np.triu(m, 1).T

    def coriolis_centrifugal(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis and centrifugal torques h(q, qd) = C(q, qd) qd, (10,) [N m]."""
        q = _vector('q', q, N_JOINTS)
        qd = _vector('qd', qd, N_JOINTS)
        return (pin.nonLinearEffects(self.model, self.data, q, qd)
                - pin.computeGeneralizedGravity(self.model, self.data, q))

    def coriolis_matrix(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """Coriolis matrix C(q, qd), (10, 10), with M_dot - 2C skew-symmetric."""
        return pin.computeCoriolisMatrix(self.model, self.data, _vector('q', q, N_JOINTS),
                                         _vector('qd', qd, N_JOINTS)).copy()

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques G(q), (10,) [N m]: the torques that hold the legs still."""
        return pin.computeGeneralizedGravity(self.model, self.data,
                                             _vector('q', q, N_JOINTS)).copy()

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques M(q) qdd + h(q, qd) + G(q), (10,) [N m] (Pinocchio's RNEA)."""
        return pin.rnea(self.model, self.data, _vector('q', q, N_JOINTS),
                        _vector('qd', qd, N_JOINTS), _vector('qdd', qdd, N_JOINTS)).copy()

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Joint accelerations (10,) [rad/s^2] under torques `tau` (Pinocchio's ABA)."""
        return pin.aba(self.model, self.data, _vector('q', q, N_JOINTS),
                       _vector('qd', qd, N_JOINTS), _vector('tau', tau, N_JOINTS)).copy()

    def potential_energy(self, q: np.ndarray) -> float:
        """Gravitational potential energy [J], zero at the torso's height."""
        return float(pin.computePotentialEnergy(self.model, self.data,
                                                _vector('q', q, N_JOINTS)))

    def kinetic_energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic energy 0.5 qd^T M(q) qd [J]."""
        return float(pin.computeKineticEnergy(self.model, self.data, _vector('q', q, N_JOINTS),
                                              _vector('qd', qd, N_JOINTS)))

    def toe_jacobian(self, q: np.ndarray, leg: str) -> np.ndarray:
        """Whole-body toe Jacobian (6, 10) of `leg` in torso axes (Pinocchio)."""
        return pin.computeFrameJacobian(self.model, self.data, _vector('q', q, N_JOINTS),
                                        self._toe_frames[check_leg(leg)],
                                        pin.ReferenceFrame.LOCAL_WORLD_ALIGNED).copy()

    def static_torques(self, q: np.ndarray,
                       toe_wrenches: dict[str, np.ndarray] | None = None) -> np.ndarray:
        """
        Joint torques (10,) that hold pose q against gravity and external toe loads.

        `toe_wrenches` maps a leg to the force (3,) [N] or wrench (6,) [N, N m] that the
        environment applies at that toe, in torso axes. Holding requires
        ``tau = G(q) - sum_legs J_toe(q)^T F``.
        """
        tau = self.gravity(q)
        for leg, wrench in (toe_wrenches or {}).items():
            wrench = np.asarray(wrench, dtype=float)
            if wrench.shape not in ((3,), (6,)):
                raise ValueError(f'toe wrench of {leg}: expected 3 or 6 values, '
                                 f'got shape {wrench.shape}')
            jac = self.toe_jacobian(q, leg)
            tau = tau - jac[:wrench.size].T @ wrench
        return tau


def load_robot(path: str | Path | None = None) -> Robot:
    """Load the robot from a parameter file (default: the package's `config/biped.yaml`)."""
    return Robot(load_config(path).robot)
