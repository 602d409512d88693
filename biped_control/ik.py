r"""
Inverse kinematics of one leg: the paper's closed forms (path 1, general pose), numeric solver.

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

Path 2 and the general pose: every joint, in closed form
---------------------------------------------------------
Multiplying out ``A_1 A_2 A_3`` of the DH table (theta_2 = q2 + 90 deg, theta_3 = q3 - 90 deg)
gives the axes and origin of frame 3 in frame 0, with c_i = cos q_i, s_i = sin q_i:

    x3 = (s1 c3 - c1 s2 s3,  -c1 c3 - s1 s2 s3,  c2 s3),
    y3 = z2         = (-c1 c2,  -s1 c2,  -s2),
    z3 = a          = (c1 s2 c3 + s1 s3,  s1 s2 c3 - c1 s3,  -c2 c3),
    o3 = o2 + l3 x3,   o2 = (0, 0, l1) + l2 z1 = (l2 s1, -l2 c1, l1).

Joints 3, 4, 5 are parallel (z3 = z4 = z5), so the toe's approach vector ``a = z5`` is z3,
and the last two links lie in the plane through o3 normal to a:

    w = p - l5 n = o3 + l4 (c4 x3 + s4 y3),   n = x5 = cos(q4 + q5) x3 + sin(q4 + q5) y3.

The hip point o2 lies in that plane too (o3 - o2 = l3 x3 is normal to a), so
``a . p = a . o2 = l2 s3 - l1 c2 c3``, and with ``a_z = -c2 c3``:

    s3 = (a . p - l1 a_z) / l2                        -> q3 = asin(s3) or pi - asin(s3),
    c2 = -a_z / c3,  |s2| = sqrt(a_x^2 + a_y^2 - s3^2) / |c3|   -> q2 = atan2(+-|s2|, c2),
    (a_x, a_y) = Rz(q1) (c3 s2, -s3)                  -> q1 = atan2(a_y, a_x) - atan2(-s3, c3 s2),
    q4 = atan2((w - o3) . y3, (w - o3) . x3),   q5 = atan2(n . y3, n . x3) - q4.

That is up to four candidates (two of q3, two signs of s2), each checked against the target
with the same closed form: a 5-joint leg reaches only a 5-dimensional set of poses, and a
candidate is a solution when its ``|w - o3| = l4``. For a general pose exactly one passes
(a search from hundreds of random starts over the whole circle finds no other); the second
knee branch exists on the family where a is parallel to z0, into which the s2 = -|s2|
candidate merges as q2, q3 -> 0. On that family a toe within l2 - l3 + l4 + l5 of the hip
has two more, with the thigh folded back (q2 = q3 = pi, outside the limits).

When a is parallel to z0 (a_x = a_y = 0: s3 = s2 = 0) joint 1 is parallel to joints 4 and 5
and the orientation no longer fixes q1. Then (q2, q3) is (0, 0) or (pi, pi) for a = -z0,
(0, pi) or (pi, 0) for a = +z0, x3 = c3 u(q1) and o3 = (l2 + c3 l3) u(q1) + (0, 0, l1): the
two-link arm of path 1, ``|w_xy - L u(q1)| = l4`` with L = l2 + c3 l3, so
``q1 = beta +- acos((r^2 + L^2 - l4^2) / (2 r L))``, r, beta the polar form of w_xy, and q4,
q5 as above. Close to that family q1 from the orientation loses digits (its error grows as
the rounding of a over |a_xy|); a candidate that misses the target by less than 1e-4 is
therefore finished with at most three Gauss-Newton steps on the pose error.
"""

from __future__ import annotations

from dataclasses import dataclass

import math

import numpy as np

from biped_control.config import RobotDescription
from biped_control.kinematics import MIRROR, LegKinematics, check_leg

#: Weight of orientation errors against position errors [m/rad] in the numeric solver.
_ORIENTATION_SCALE = 0.05
_POSITION_TOL = 1e-7      # m
_ORIENTATION_TOL = 1e-6   # rad
#: A closed-form candidate is a solution when it meets the pose to this [m, rad].
_EXACT_TOL = 1e-10
#: A candidate closer than this [m, rad] but not exact gets Gauss-Newton steps.
_POLISH_RANGE = 1e-4
#: |a_xy| below which the approach vector counts as parallel to z0 (joints 1, 4, 5 parallel).
_PARALLEL_TOL = 1e-12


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
        self._base_inverse = np.linalg.inv(self._own.base)
        l1, l2, l3, l4, l5 = self.lengths
        paper_table = np.array([[0.0, l1, 0.0, np.pi / 2], [np.pi / 2, l2, 0.0, -np.pi / 2],
                                [-np.pi / 2, 0.0, l3, np.pi / 2], [0.0, 0.0, l4, 0.0],
                                [0.0, 0.0, l5, 0.0]])
        #: The closed forms are derived for Table 1's structure; another table has none here.
        self.has_paper_table = bool(np.allclose(description.dh_table, paper_table,
                                                atol=1e-12))
        self.max_iterations = max_iterations
        rng = np.random.default_rng(rng_seed)
        self._random_seeds = rng.uniform(self.lower, self.upper, size=(seeds, 5))

    def _to_right_dh(self, target: np.ndarray, frame: str) -> np.ndarray:
        """Express a 4x4 target in the right leg's DH frame 0 (mirrored for the left leg)."""
        if frame == 'torso':
            target = self._base_inverse @ target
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

    def closed_form(self, target: np.ndarray, frame: str = 'dh') -> list[np.ndarray]:
        """
        Every exact solution (5,) of a 4x4 toe pose, in closed form (module docstring).

        Angles are wrapped to (-pi, pi]; limits are not applied (use :meth:`within_limits`).
        An empty list means the pose is not reachable by this leg, whatever the limits.
        """
        target = np.asarray(target, dtype=float)
        if target.shape != (4, 4) or not np.all(np.isfinite(target)):
            raise ValueError(f'closed-form IK needs a finite 4x4 pose, got shape {target.shape}')
        if not self.has_paper_table:
            raise ValueError("closed-form IK is derived for the paper's DH table (Table 1); "
                             'this description has another one: use the numeric ik')
        target = self._to_right_dh(target, frame)
        lengths = tuple(float(x) for x in self.lengths)
        l1, l2, l3, l4, l5 = lengths
        # Python floats: the candidates are a few dozen scalar operations each.
        p, n, a = target[:3, 3].tolist(), target[:3, 0].tolist(), target[:3, 2].tolist()
        if math.hypot(a[0], a[1]) < _PARALLEL_TOL:
            hips = self._parallel_hips([p[i] - l5 * n[i] for i in range(3)], a[2], l2, l3, l4)
        else:
            hips = self._general_hips(p, a, l1, l2)
        solutions: list[np.ndarray] = []
        for hip in hips:
            q, miss = self._finish(hip, p, n, a, lengths)
            if miss >= _EXACT_TOL:
                q = self._polished(q, target) if miss < _POLISH_RANGE else None
            if q is not None and not any(np.allclose(q, s, atol=1e-9) for s in solutions):
                solutions.append(q)
        return solutions

    @staticmethod
    def _general_hips(p: list[float], a: list[float], l1: float,
                      l2: float) -> list[tuple[float, float, float]]:
        """(q1, q2, q3) candidates from the approach vector `a` and a . p (a not along z0)."""
        s3 = (a[0] * p[0] + a[1] * p[1] + a[2] * p[2] - l1 * a[2]) / l2
        if abs(s3) > 1.0 + 1e-12:
            return []
        s3 = min(1.0, max(-1.0, s3))
        a_xy2 = a[0] ** 2 + a[1] ** 2
        hips = []
        for q3 in (math.asin(s3), math.pi - math.asin(s3)):
            c3 = math.cos(q3)
            if abs(c3) < 1e-12 or abs(a[2] / c3) > 1.0 + 1e-9:
                continue
            c2 = -a[2] / c3
            s2_abs = math.sqrt(max(a_xy2 - s3 * s3, 0.0)) / abs(c3)
            for s2 in {s2_abs, -s2_abs}:
                q1 = math.atan2(a[1], a[0]) - math.atan2(-s3, c3 * s2)
                hips.append((q1, math.atan2(s2, c2), q3))
        return hips

    @staticmethod
    def _parallel_hips(w: list[float], a_z: float, l2: float, l3: float,
                       l4: float) -> list[tuple[float, float, float]]:
        """(q1, q2, q3) candidates when a = +-z0: the planar two-link arm of path 1."""
        r, beta = math.hypot(w[0], w[1]), math.atan2(w[0], -w[1])
        pairs = ((0.0, 0.0), (math.pi, math.pi)) if a_z < 0 else ((0.0, math.pi),
                                                                  (math.pi, 0.0))
        hips = []
        for q2, q3 in pairs:
            thigh = l2 + math.cos(q3) * l3
            if r == 0.0 or thigh == 0.0:
                continue
            cos_knee = (r * r + thigh * thigh - l4 * l4) / (2.0 * r * thigh)
            if abs(cos_knee) > 1.0 + 1e-12:
                continue
            knee = math.acos(min(1.0, max(-1.0, cos_knee)))
            hips += [(beta + knee, q2, q3), (beta - knee, q2, q3)]
        return hips

    @staticmethod
    def _finish(hip: tuple[float, float, float], p: list[float], n: list[float],
                a: list[float], lengths: tuple[float, ...]) -> tuple[np.ndarray, float]:
        """
        Knee and ankle from frame 3 of the `hip` angles: the planar end of the chain.

        Returns the joint vector and how far its toe pose misses (p, n, a) [m, 1]: the
        largest component of the position, x5 and z5 differences, from the same closed
        form, so that no candidate costs a forward-kinematics call.
        """
        l1, l2, l3, l4, l5 = lengths
        q1, q2, q3 = hip
        c1, s1, c2, s2 = math.cos(q1), math.sin(q1), math.cos(q2), math.sin(q2)
        c3, s3 = math.cos(q3), math.sin(q3)
        x3 = (s1 * c3 - c1 * s2 * s3, -c1 * c3 - s1 * s2 * s3, c2 * s3)
        y3 = (-c1 * c2, -s1 * c2, -s2)
        z3 = (c1 * s2 * c3 + s1 * s3, s1 * s2 * c3 - c1 * s3, -c2 * c3)
        o3 = (l2 * s1 + l3 * x3[0], -l2 * c1 + l3 * x3[1], l1 + l3 * x3[2])
        d = [p[i] - l5 * n[i] - o3[i] for i in range(3)]
        q4 = math.atan2(sum(d[i] * y3[i] for i in range(3)), sum(d[i] * x3[i] for i in range(3)))
        q45 = math.atan2(sum(n[i] * y3[i] for i in range(3)), sum(n[i] * x3[i] for i in range(3)))
        c4, s4, c45, s45 = math.cos(q4), math.sin(q4), math.cos(q45), math.sin(q45)
        miss = 0.0
        for i in range(3):
            x5 = c45 * x3[i] + s45 * y3[i]
            toe = o3[i] + l4 * (c4 * x3[i] + s4 * y3[i]) + l5 * x5
            miss = max(miss, abs(toe - p[i]), abs(x5 - n[i]), abs(z3[i] - a[i]))
        q = np.array([q1, q2, q3, q4, q45 - q4])
        return np.pi - (np.pi - q) % (2.0 * np.pi), miss

    def _pose_error(self, q: np.ndarray, target: np.ndarray) -> np.ndarray:
        """[position error; rotation vector] (6,) taking the toe pose of `q` to `target`."""
        pose = self._right.toe_pose(q)
        return np.concatenate([target[:3, 3] - pose[:3, 3],
                               _orientation_error(target[:3, :3], pose[:3, :3])])

    def _polished(self, q: np.ndarray, target: np.ndarray) -> np.ndarray | None:
        """`q` after at most 3 Gauss-Newton steps if it then meets `target`; else None."""
        for _ in range(3):
            q = q + np.linalg.lstsq(self._right.jacobian(q), self._pose_error(q, target),
                                    rcond=None)[0]
        if float(np.max(np.abs(self._pose_error(q, target)))) < _EXACT_TOL:
            return np.pi - (np.pi - q) % (2.0 * np.pi)
        return None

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
