"""
The floating biped's MuJoCo plant: a free torso on two flat feet, stepped with joint torques.

The counterpart of :class:`biped_sim.plant.MujocoPlant` for ``base: floating``, with the same
interface for :class:`biped_sim.plant_machine.PlantMachine` (``q``, ``qd`` and ``command`` are
the ten joints, :meth:`FloatingPlant.step` clamps to ``joint_effort_limit``,
:meth:`FloatingPlant.reset` takes ten joint angles) and what a floating robot adds: the base
pose and twist, an IMU on the torso, the contact wrench under each foot, and pushes on the
torso. There is no controller in here; the in-process loop
(:func:`biped_sim.floating.loop.run_floating`) and the `mujoco_plant` node both step this
class, so the floating physics and its measurements exist once. Its drives and its end on a
MuJoCo warning are the fixed plant's (:mod:`biped_sim.drive`,
:class:`~biped_sim.divergence.PlantDiverged`).

A step is MuJoCo's ``mj_step`` split in two: the plant keeps the first half (``mj_step1``:
kinematics, contacts, velocities of the current state) done for the state it holds, so that
the read-outs are of that state, and a step writes the command and the push, runs
``mj_step2`` (forces, accelerations, integration), measures the contact forces MuJoCo applied
in it and runs ``mj_step1`` of the new state. The measurements that describe a step (foot
wrenches, the IMU's specific force) belong to the state it led to; the state of a reset has
had no step: its wrenches are zero and its specific force that of rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from biped_control.config import LEGS, PlantConfig, RobotDescription
from biped_control.floating.free_joint import (
    FREE_NQ, FREE_NV, mujoco_to_pinocchio, pinocchio_to_mujoco)
from biped_control.floating.motions import place_on_ground
from biped_sim.divergence import WarningWatch
from biped_sim.drive import Drive
from biped_sim.plant import disturbance_torque, effort_bounds, load_actuated_model


def _cross(a: list[float], b: list[float]) -> list[float]:
    """Return ``a x b`` of two 3-vectors as Python floats (numpy's call costs more than this)."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


@dataclass(frozen=True)
class Push:
    """A force [N] (world axes) on the torso's centre of mass from `start` for `duration` s."""

    force: np.ndarray
    start: float
    duration: float = 0.1

    def active(self, t: float) -> bool:
        """Tell whether the push acts during the step from sim time `t` [s]."""
        return self.start <= t < self.start + self.duration


#: One contact point of the last step: force on the foot (3,) [N, world], zero moment (3,),
#: the contact point (3,) [m, world]: the (force, moment, point) of biped_control.floating.contact.
ContactPoint = tuple[np.ndarray, np.ndarray, np.ndarray]
_NO_CONTACTS = (np.zeros((0, 6)), np.zeros((0, 9)), np.zeros((0, 3)), np.zeros((0, 2), dtype=int))


class FloatingPlant:
    """MuJoCo model and data of the floating biped with joint-torque actuation."""

    def __init__(self, description: RobotDescription, config: PlantConfig) -> None:
        """
        Generate the floating MJCF from `description` and the plant settings, and load it.

        As :class:`~biped_sim.plant.MujocoPlant`: the link masses times
        ``config.plant_mass_scale``, commands clamped to ``joint_effort_limit``, the
        ``disturbance_amplitude`` torque on the joints. ``config.push_force`` (non-zero) is
        scheduled from ``push_start`` for ``push_duration``. The plant starts at rest
        standing on the zero pose.
        """
        if description.base != 'floating':
            raise ValueError(f"FloatingPlant: needs base 'floating', got '{description.base}'")
        self.description, self.model = load_actuated_model(description, config)
        self.effort_limit = self.description.joint_effort_limit
        self.data = mujoco.MjData(self.model)
        n = self.model.nu
        self._upper, self._lower, self._clamped = effort_bounds(self.effort_limit, n)
        self._ctrl = self.data.ctrl
        self.timestep = config.timestep
        #: Hz, the natural frequency of the realtime mode's posture hold (:meth:`hold_torque`).
        self.hold_frequency_hz = config.floating_hold_frequency_hz
        self.push_duration = config.push_duration
        self.disturbance_amplitude = np.asarray(config.disturbance_amplitude, dtype=float)
        self._disturbed = bool(np.any(self.disturbance_amplitude))
        self._torso = self.model.body('torso').id
        self._feet = [self.model.geom(f'{leg}_foot_geom').id for leg in LEGS]
        self._sites = [self.model.site(f'{leg}_sole').id for leg in LEGS]
        self._foot_bodies = self.model.geom_bodyid[self._feet].tolist()
        self._foot_roots = self.model.body_rootid[self._foot_bodies].tolist()
        self._push = self.data.xfrc_applied[self._torso, :3]
        self._schedule: list[Push] = []
        if np.any(config.push_force):
            self._schedule.append(Push(np.array(config.push_force, dtype=float),
                                       config.push_start, config.push_duration))
        self._requested: list[Push] = []
        self._k = 0                                 # steps since the reset
        self._local = np.zeros(6)
        self._base_acceleration = np.zeros(3)       # m/s^2, world, of the last step
        #: Per foot (LEGS order) the contact wrench of the last step (2, 6): force [N] and
        #: moment [N m] about the world origin, world axes.
        self.foot_wrenches = np.zeros((len(LEGS), 6))
        #: The same wrenches with the moment about each foot's sole site at contact time.
        self.sole_wrenches = np.zeros((len(LEGS), 6))
        #: The last step's contacts: forces in their frames, frames, points, geoms (n, ...).
        self._contact_record = _NO_CONTACTS
        self._drive = Drive(self.model, self.data, effort_limit=self.effort_limit,
                            no_load_speed=config.no_load_speed, dofs=slice(FREE_NV, None))
        self._hold_acc, self._hold_force = np.zeros(self.model.nv), np.zeros(self.model.nv)
        self._watch = WarningWatch(self.model, self.data)
        self._warnings, self._no_warning = self._watch.warnings, self._watch.clear
        self.reset(np.zeros(n))

    # -- state --------------------------------------------------------------------------------
    def start_state(self, joints: np.ndarray) -> np.ndarray:
        """
        Return Pinocchio's q (17,) standing on `joints` (10,) [rad]: soles on z = 0, x = y = 0.

        :func:`biped_control.floating.motions.place_on_ground`: raises MotionError unless both
        soles are level and at one height in that posture.
        """
        return place_on_ground(self.description, joints)

    def reset(self, q: np.ndarray) -> None:
        """Stand at rest on joint angles `q` (10,) [rad] (:meth:`start_state`), t = 0."""
        self.reset_floating(self.start_state(q))

    def reset_floating(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        """Put the plant in Pinocchio's state `q` (17,), `v` (16,) (default: rest), t = 0."""
        self._drive.release()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:], self.data.qvel[:] = pinocchio_to_mujoco(
            q, np.zeros(self.model.nv) if v is None else v)
        mujoco.mj_forward(self.model, self.data)
        mujoco.mj_step1(self.model, self.data)
        self._k = 0
        self._requested.clear()
        self._base_acceleration[:] = 0.0
        self.foot_wrenches[:] = 0.0
        self.sole_wrenches[:] = 0.0
        self._contact_record = _NO_CONTACTS

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        """Joint positions (10,) [rad] (a view: copy it to keep it)."""
        return self.data.qpos[FREE_NQ:]

    @property
    def qd(self) -> np.ndarray:
        """Joint velocities (10,) [rad/s] (a view: copy it to keep it)."""
        return self.data.qvel[FREE_NV:]

    @property
    def command(self) -> np.ndarray:
        """The joint torques (10,) [N m] applied by the last step (MuJoCo's ``ctrl``, a view)."""
        return self._ctrl

    def pinocchio_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Return Pinocchio's (q (17,), v (16,)) of the current state (copies)."""
        return mujoco_to_pinocchio(self.data.qpos, self.data.qvel)

    def base_state(self) -> tuple[np.ndarray, np.ndarray]:
        """
        Return the torso's pose (7,) and twist (6,), Pinocchio's free-flyer convention.

        Pose: position [m] in the world, quaternion (x, y, z, w); twist: linear [m/s] and
        angular [rad/s] velocity of the torso frame in torso axes.
        """
        q, v = self.pinocchio_state()
        return q[:FREE_NQ], v[:FREE_NV]

    def imu(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return what an IMU at the torso frame reads: orientation, gyro, specific force.

        Orientation (4,): the torso's quaternion (x, y, z, w) in the world; angular velocity
        (3,) [rad/s] in torso axes; specific force (3,) [m/s^2] in torso axes: the torso
        origin's acceleration over the last step less gravity, so +g up at rest (an
        accelerometer's reading; that of rest after a reset).
        """
        rotation = self.data.xmat[self._torso].reshape(3, 3)
        orientation = self.data.qpos[[4, 5, 6, 3]]               # (w, x, y, z) -> (x, y, z, w)
        specific_force = rotation.T @ (self._base_acceleration - self.model.opt.gravity)
        return orientation, self.data.qvel[3:FREE_NV].copy(), specific_force

    def hold_torque(self, q_hold: np.ndarray, frequency_hz: float,
                    support: np.ndarray) -> np.ndarray:
        """
        Return the joint torques (10,) [N m] that hold posture `q_hold` [rad] (a scratch array).

        The realtime mode's hold while no command is recent enough: ``support + M_jj (wn^2
        (q_hold - q) - 2 wn qd)`` with wn = 2 pi `frequency_hz` and M_jj the joints' block of
        the mass matrix at this state (``mj_step1`` made it; less a drive's armature as the
        fixed plant's hold). `support` is the torque applied when the hold began: the
        controller's last, which carried the robot on its feet. The ground's forces are not
        fed back: the last step's constraint forces, subtracted as a fixed base subtracts
        gravity, make a delayed loop that rings and grows (seen at 5 and 20 Hz). A stopgap
        that keeps a standing robot standing through an outage (stable from 15 to 30 Hz
        stopped anywhere in the sway: the ``floating_hold_frequency_hz`` parameter), not a
        balance controller: a robot falling when its controller went silent keeps falling.
        """
        wn = 2.0 * np.pi * frequency_hz
        acc = self._hold_acc
        np.subtract(q_hold, self.q, out=acc[FREE_NV:])
        acc[FREE_NV:] *= wn * wn
        acc[FREE_NV:] -= 2.0 * wn * self.qd
        mujoco.mj_mulM(self.model, self.data, self._hold_force, acc)
        hold = self._hold_force[FREE_NV:]
        if self._drive.engaged:
            hold -= self._drive.armature * acc[FREE_NV:]
        hold += support
        return hold

    # -- pushes -------------------------------------------------------------------------------
    def schedule(self, push: Push) -> None:
        """Schedule `push` (kept over resets: its times are sim times from t = 0)."""
        self._schedule.append(push)

    def push_now(self, force: np.ndarray, duration: float | None = None) -> Push:
        """
        Push the torso's centre of mass with `force` (3,) [N, world] from the next step.

        For `duration` s (default ``push_duration``); a reset ends it. Returns the push.
        """
        push = Push(np.array(force, dtype=float), self._k * self.timestep,
                    self.push_duration if duration is None else duration)
        self._requested.append(push)
        return push

    @property
    def push_acting(self) -> np.ndarray:
        """The push (3,) [N, world] on the torso in the last step (zeros: none), a copy."""
        return self._push.copy()

    def push_force(self, t: float) -> np.ndarray:
        """Return the sum of the pushes (3,) [N, world] acting in the step from sim time `t`."""
        force = np.zeros(3)
        for push in self._schedule + self._requested:
            if push.active(t):
                force = force + push.force
        return force

    # -- stepping -----------------------------------------------------------------------------
    def disturbance(self) -> np.ndarray:
        """Return the disturbance torque (10,) [N m] at the current state."""
        if not self._disturbed:
            return np.zeros(self.model.nu)
        return disturbance_torque(self.disturbance_amplitude, self.q)

    def step(self, tau: np.ndarray) -> np.ndarray:
        """
        Apply joint torques `tau` (10,) [N m], clamped, (plus the disturbance) for one step.

        The torque applied is :attr:`command` afterwards. Returns the (10,) bool mask of the
        clamped joints (scratch, overwritten by the next call).
        """
        np.maximum(tau, self._lower, out=self._ctrl)
        np.minimum(self._ctrl, self._upper, out=self._ctrl)
        np.not_equal(self._ctrl, tau, out=self._clamped)
        self.step_command()
        return self._clamped

    def step_command(self) -> None:
        """
        Apply :attr:`command`, the disturbance and the pushes due for one timestep.

        Through the drives: when they change the joints' armature, the first half of the
        step (M and the constraints of t_k) is done again. Raises PlantDiverged if MuJoCo
        warned in the step.
        """
        t = self._k * self.timestep
        if self._disturbed:
            self.data.qfrc_applied[FREE_NV:] = self.disturbance()
        self._push[:] = self.push_force(t)
        if self._drive.apply():
            mujoco.mj_step1(self.model, self.data)
        mujoco.mj_step2(self.model, self.data)      # contact forces at t_k, then t_k+1
        self._base_acceleration[:] = self.data.qacc[:3]   # free joint: world, frame origin
        self._measure_contacts()
        mujoco.mj_step1(self.model, self.data)      # kinematics and contacts of t_k+1
        if self._warnings.tobytes() != self._no_warning:
            raise self._watch.diverged()
        self._k += 1
        self._requested = [push for push in self._requested
                           if push.start + push.duration > self._k * self.timestep]

    def _measure_contacts(self) -> None:
        """
        Measure the contact forces MuJoCo applied in the last step (before mj_step1).

        The wrench on each foot is MuJoCo's own sum of the external forces on the foot's body
        (``cfrc_ext`` of :func:`mujoco.mj_rnePostConstraint`: the contacts', about the
        subtree CoM of the body's root), moved to the world origin and to the sole site. Each
        contact's force is read (:func:`mujoco.mj_contactForce`, in its contact frame) with its
        frame, point and geoms, for :attr:`contacts`.
        """
        model, data = self.model, self.data
        n = data.ncon
        local = np.empty((n, 6))
        for i in range(n):
            mujoco.mj_contactForce(model, data, i, local[i])
        contact = data.contact
        self._contact_record = (local, contact.frame[:n].copy(), contact.pos[:n].copy(),
                                contact.geom[:n].copy())
        mujoco.mj_rnePostConstraint(model, data)
        external, centres, sites = data.cfrc_ext, data.subtree_com, data.site_xpos
        for k, (body, root, site) in enumerate(zip(self._foot_bodies, self._foot_roots,
                                                   self._sites)):
            torque_x, torque_y, torque_z, *force = external[body].tolist()
            centre = centres[root].tolist()     # the point cfrc_ext's torque is about
            sole = sites[site].tolist()
            at_origin = _cross(centre, force)
            at_sole = _cross([c - s for c, s in zip(centre, sole)], force)
            self.foot_wrenches[k] = (*force, torque_x + at_origin[0], torque_y + at_origin[1],
                                     torque_z + at_origin[2])
            self.sole_wrenches[k] = (*force, torque_x + at_sole[0], torque_y + at_sole[1],
                                     torque_z + at_sole[2])

    @property
    def contacts(self) -> list[ContactPoint]:
        """
        The contact points of the feet in the last step: (force on the foot, zero moment, point).

        The force in world axes (a contact frame's rows are its axes) with its sign on the foot
        (geom1 pushes geom2), in MuJoCo's order of the contacts, for each foot in LEGS order.
        """
        local, frames, points, geoms = self._contact_record
        found = []
        for i in range(len(local)):
            force = frames[i].reshape(3, 3).T @ local[i, :3]
            for geom in self._feet:
                if geom in geoms[i]:
                    found.append((force if geoms[i, 1] == geom else -force, np.zeros(3),
                                  points[i].copy()))
        return found
