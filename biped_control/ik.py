r"""
Inverse kinematics of one leg: the paper's closed form for path 1 and a numeric solver.

Both solvers work in the right leg's DH frame 0. A left-leg target is mirrored first: the
left chain is ``S T_right(q) S`` with ``S = diag(1, -1, 1, 1)`` (see
:mod:`biped_control.kinematics`), so ``S T S`` is the right-leg target with the same q.

Path 1, the paper's "transform approach" (joints 1, 4, 5 with joints 2, 3 at zero)
-------------------------------------------------------------------------------------
With q2 = q3 = 0 the middle factors ``A_2(0) A_3(0)`` are constant and the leg is a planar
chain in the x0-y0 (sagittal) plane at height z0 = l1. Write ``u(phi) = (sin phi, -cos phi)``
for the unit vector that points straight down (-y0) at phi = 0 and turns forward with phi.
Joint 1 turns about +z0 while joints 4 and 5 turn about z3 = z4 = -z0, so multiplying out
``T = A_1 A_2(0) A_3(0) A_4 A_5`` gives

    p_xy = (l2 + l3) u(q1) + l4 u(q1 - q4) + l5 u(q1 - q4 - q5),   p_z = l1,
    n = x5 = (u(psi), 0),   a = z5 = (0, 0, -1),   psi = q1 - q4 - q5.

The transform approach peels the last factor off: ``T A_5^{-1}`` is the pose of frame 4,
whose origin is the ankle point ``w = p - l5 n`` (the paper's ``p - l5 n`` terms). Then
``w = L u(q1) + l4 u(q1 - q4)`` with ``L = l2 + l3``, a two-link planar arm:

    |w|^2 = L^2 + l4^2 + 2 L l4 cos q4   =>   q4 = +-acos((|w|^2 - L^2 - l4^2) / (2 L l4)),
    q1 = atan2(w_x, -w_y) + atan2(l4 sin q4, L + l4 cos q4),
    q5 = q1 - q4 - psi,   psi = atan2(n_x, -n_y).

The two signs of q4 are the two knee branches. The OCR'd paper prints ``tan^-1`` of
``(p_y - l5 n_y) / (p_x - l5 n_x)`` for theta_1, which is only the direction of w and
ignores the knee, and mixes ``+ l5 n`` and ``- l5 n`` in theta_5; the forms above are the
corrected ones and are checked against forward kinematics in the tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from biped_control.config import RobotDescription
from biped_control.kinematics import MIRROR, LegKinematics, check_leg

#: Weight of orientation errors against position errors [m/rad] in the numeric solver.
_ORIENTATION_SCALE = 0.05
_POSITION_TOL = 1e-7      # m
_ORIENTATION_TOL = 1e-6   # rad


@dataclass(frozen=True)
class IKResult:
    """
    Outcome of an IK solve: the best joint vector found and how far it misses.

    ``residual`` is the norm of the task error: position [m] for a position target, and
    ``sqrt(position_error^2 + (0.05 m/rad * orientation_error)^2)`` for a pose target.
    When ``success`` is False, ``q`` is the nearest solution found within the joint limits.
    """

    q: np.ndarray
    residual: float
    success: bool
    position_error: float
    orientation_error: float
    message: str = ''
    iterations: int = 0
    seeds_tried: int = 0


def _orientation_error(r_target: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) taking `r` to `r_target`, both in the same frame."""
    r_err = r_target @ r.T
    cos_angle = np.clip(0.5 * (np.trace(r_err) - 1.0), -1.0, 1.0)
    angle = np.arccos(cos_angle)
    axis = np.array([r_err[2, 1] - r_err[1, 2], r_err[0, 2] - r_err[2, 0],
                     r_err[1, 0] - r_err[0, 1]])
    if angle < 1e-9:
        return 0.5 * axis
    if np.pi - angle < 1e-6:
        # Near a half turn the skew part vanishes; take the axis from the symmetric part.
        sym = 0.5 * (r_err + np.eye(3))
        k = int(np.argmax(np.diag(sym)))
        axis = sym[:, k] / np.sqrt(max(sym[k, k], 1e-300))
        return angle * axis
    return angle * axis / (2.0 * np.sin(angle))


class LegIK:
    """IK solvers of one leg; targets are in the leg's DH frame 0 or in the torso frame."""

    def __init__(self, description: RobotDescription, leg: str, *, seeds: int = 8,
                 max_iterations: int = 100, rng_seed: int = 0) -> None:
        """Prepare the solver; `seeds` random starts follow the deterministic ones."""
        self.leg = check_leg(leg)
        self._right = LegKinematics(description, 'right')
        self._own = LegKinematics(description, leg)
        self.lower = description.lower_limits
        self.upper = description.upper_limits
        self.lengths = np.asarray(description.link_lengths)
        self.max_iterations = max_iterations
        rng = np.random.default_rng(rng_seed)
        self._random_seeds = rng.uniform(self.lower, self.upper, size=(seeds, 5))

    def _to_right_dh(self, target: np.ndarray, frame: str) -> np.ndarray:
        """Express a 4x4 target in the right leg's DH frame 0 (mirrored for the left leg)."""
        if frame == 'torso':
            target = np.linalg.inv(self._own.base) @ target
        elif frame != 'dh':
            raise ValueError(f"frame must be 'dh' or 'torso', got {frame!r}")
        return MIRROR @ target @ MIRROR if self.leg == 'left' else target

    def path1(self, target: np.ndarray, frame: str = 'dh') -> list[np.ndarray]:
        """
        Closed-form solutions (q2 = q3 = 0) of a 4x4 toe pose, both knee branches.

        Returns every branch whose pose matches the target, limits not applied (use
        :meth:`within_limits`); an empty list when the pose is not reachable along path 1
        (toe off the sagittal plane z0 = l1, foot axis not -z0, or out of reach).
        """
        target = np.asarray(target, dtype=float)
        if target.shape != (4, 4) or not np.all(np.isfinite(target)):
            raise ValueError(f'path-1 IK needs a finite 4x4 pose, got shape {target.shape}')
        target = self._to_right_dh(target, frame)
        l1, l2, l3, l4, l5 = self.lengths
        p, n = target[:3, 3], target[:3, 0]
        w = p - l5 * n
        thigh = l2 + l3
        cos_q4 = (w[0] ** 2 + w[1] ** 2 - thigh ** 2 - l4 ** 2) / (2.0 * thigh * l4)
        if abs(cos_q4) > 1.0 + 1e-12:
            return []
        psi = np.arctan2(n[0], -n[1])
        solutions = []
        for branch in (1.0, -1.0):
            q4 = branch * np.arccos(np.clip(cos_q4, -1.0, 1.0))
            q1 = np.arctan2(w[0], -w[1]) + np.arctan2(l4 * np.sin(q4), thigh + l4 * np.cos(q4))
            q = np.array([q1, 0.0, 0.0, q4, q1 - q4 - psi])
            q = (q + np.pi) % (2.0 * np.pi) - np.pi
            pose = self._right.toe_pose(q)
            if (np.linalg.norm(pose[:3, 3] - p) < 1e-9
                    and np.linalg.norm(_orientation_error(target[:3, :3], pose[:3, :3])) < 1e-9):
                solutions.append(q)
        return solutions

    def within_limits(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """Return True when every joint of `q` (5,) lies within the joint limits."""
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))

    def _errors(self, q: np.ndarray, p_target: np.ndarray,
                r_target: np.ndarray | None) -> tuple[np.ndarray, float, float]:
        pose = self._right.toe_pose(q)
        e_pos = p_target - pose[:3, 3]
        if r_target is None:
            return e_pos, float(np.linalg.norm(e_pos)), 0.0
        e_rot = _orientation_error(r_target, pose[:3, :3])
        err = np.concatenate([e_pos, _ORIENTATION_SCALE * e_rot])
        return err, float(np.linalg.norm(e_pos)), float(np.linalg.norm(e_rot))

    def _solve_from(self, q: np.ndarray, p_target: np.ndarray,
                    r_target: np.ndarray | None) -> tuple[np.ndarray, float, float, int]:
        """Projected Levenberg-Marquardt from one seed; returns q, errors, iterations."""
        q = np.clip(q, self.lower, self.upper)
        err, e_pos, e_rot = self._errors(q, p_target, r_target)
        damping = 1e-6
        for iteration in range(1, self.max_iterations + 1):
            if e_pos < _POSITION_TOL and e_rot < _ORIENTATION_TOL:
                return q, e_pos, e_rot, iteration - 1
            jac = self._right.jacobian(q)
            jac = jac[:3] if r_target is None else np.vstack([jac[:3],
                                                              _ORIENTATION_SCALE * jac[3:]])
            cost = float(err @ err)
            # Joints pinned on a limit whose gradient pushes them outward leave the step.
            grad = jac.T @ err
            free = ~(((q <= self.lower) & (grad < 0)) | ((q >= self.upper) & (grad > 0)))
            j_free = jac[:, free]
            improved = False
            while damping < 1e6:
                step = np.zeros(5)
                h = j_free.T @ j_free + damping * np.eye(int(free.sum()))
                step[free] = np.linalg.solve(h, j_free.T @ err)
                q_new = np.clip(q + step, self.lower, self.upper)
                err_new, e_pos_new, e_rot_new = self._errors(q_new, p_target, r_target)
                if float(err_new @ err_new) < cost:
                    q, err, e_pos, e_rot = q_new, err_new, e_pos_new, e_rot_new
                    damping = max(damping * 0.1, 1e-9)
                    improved = True
                    break
                damping *= 10.0
            if not improved:
                return q, e_pos, e_rot, iteration
        return q, e_pos, e_rot, self.max_iterations

    def solve(self, target: np.ndarray, frame: str = 'dh',
              seed: np.ndarray | None = None) -> IKResult:
        """
        Solve for a toe target: a 3-vector position or a 4x4 pose, within the limits.

        Seeds, in order: `seed` if given, the path-1 closed form when it applies, the middle
        of the joint range, then random configurations (fixed generator: deterministic).
        The first seed that converges wins; otherwise the nearest result is returned with
        ``success=False`` and a message.
        """
        target = np.asarray(target, dtype=float)
        if target.shape == (3,):
            pose = np.eye(4)
            pose[:3, 3] = target
            r_target = None
        elif target.shape == (4, 4):
            pose = target
        else:
            raise ValueError(f'IK target must be a 3-vector or a 4x4 pose, got {target.shape}')
        if not np.all(np.isfinite(target)):
            raise ValueError('IK target contains NaN or Inf')
        pose = self._to_right_dh(pose, frame)
        p_target = pose[:3, 3]
        if target.shape == (4, 4):
            r_target = pose[:3, :3]
        seeds = []
        if seed is not None:
            seed = np.asarray(seed, dtype=float)
            if seed.shape != (5,) or not np.all(np.isfinite(seed)):
                raise ValueError(f'IK seed must be 5 finite joint values, got {seed!r}')
            seeds.append(seed)
        if r_target is not None:
            seeds += [q for q in self.path1(pose) if self.within_limits(q)]
        seeds += [0.5 * (self.lower + self.upper), *self._random_seeds]
        best = None
        total_iterations = 0
        for count, start in enumerate(seeds, start=1):
            q, e_pos, e_rot, iterations = self._solve_from(start, p_target, r_target)
            total_iterations += iterations
            residual = float(np.hypot(e_pos, _ORIENTATION_SCALE * e_rot))
            if best is None or residual < best[1]:
                best = (q, residual, e_pos, e_rot)
            if e_pos < _POSITION_TOL and e_rot < _ORIENTATION_TOL:
                return IKResult(q=q, residual=residual, success=True, position_error=e_pos,
                                orientation_error=e_rot, iterations=total_iterations,
                                seeds_tried=count)
        q, residual, e_pos, e_rot = best
        return IKResult(q=q, residual=residual, success=False, position_error=e_pos,
                        orientation_error=e_rot, iterations=total_iterations,
                        seeds_tried=len(seeds),
                        message=(f'target unreachable within the joint limits: nearest toe '
                                 f'position misses by {e_pos:.3e} m, orientation by '
                                 f'{e_rot:.3e} rad'))
