"""
The MuJoCo plant: the biped's physics, stepped with joint torques.

There is no controller in here: the plant takes torques and reports state, as a real robot
would. The same class runs inside the in-process closed loop and inside the plant node.

Like a real drive, the plant limits what it applies: every command is clamped to the
description's ``joint_effort_limit`` (the URDF's ``<limit effort>``), and :meth:`step` tells
which joints were clamped; at that limit a drive's torque falls with speed to nothing at
``no_load_speed`` (:mod:`biped_sim.drive`). A huge command therefore cannot blow the
simulation up: it drives a joint into its hard stop, which holds it. Like a drive's
position-hold mode, :meth:`hold_torque` gives the torque that keeps a posture while commands
are missing. Any MuJoCo warning during a step (an unstable simulation, a full constraint
arena) raises :class:`~biped_sim.divergence.PlantDiverged` instead of MuJoCo's silent reset.
"""

from __future__ import annotations

import mujoco
import numpy as np

from biped_control.any_robot import UrdfRobot
from biped_control.any_robot.selection import selected_robot
from biped_control.config import PlantConfig, RobotDescription
from biped_sim.any_robot_mjcf import build_urdf_plant
from biped_sim.divergence import WarningWatch
from biped_sim.drive import Drive
from biped_sim.mjcf import load_model

#: mj_getState's selection of [qpos; qvel; ctrl], in that order.
_RECORD = (mujoco.mjtState.mjSTATE_QPOS | mujoco.mjtState.mjSTATE_QVEL
           | mujoco.mjtState.mjSTATE_CTRL)


def disturbance_torque(amplitude: np.ndarray, q: np.ndarray) -> np.ndarray:
    """
    Return the studies' nonlinear disturbance ``amplitude * (1 + 0.5 sin q)`` [N m], (10,).

    A configuration-dependent torque with a non-zero mean, standing in for the paper's
    unspecified "nonlinear disturbance": PD control leaves a steady error under it, an
    integral term removes that error once the motion holds still.
    """
    return amplitude * (1.0 + 0.5 * np.sin(q))


def load_actuated_model(description: RobotDescription, config: PlantConfig
                        ) -> tuple[RobotDescription, mujoco.MjModel]:
    """
    Return the plant's description and its MuJoCo model, actuators clamped to the effort limit.

    The description's link masses are multiplied by ``config.plant_mass_scale`` (the
    model-mismatch factor of the studies); the model has the plant's timestep and hard stops.
    The actuators' range is the joints' ``joint_effort_limit``: MuJoCo clamps what it applies
    also when a loop writes a plant's ``command`` directly (this model is a copy of our own).
    """
    if config.plant_mass_scale != 1.0:
        description = description.with_mass_scale(config.plant_mass_scale)
    model = load_model(description, timestep=config.timestep,
                       hard_stop_margin_deg=config.hard_stop_margin_deg)
    model.actuator_ctrllimited[:] = 1
    model.actuator_ctrlrange[:] = (-description.joint_effort_limit,
                                   description.joint_effort_limit)
    return description, model


def effort_bounds(limit: float | np.ndarray, n: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the clamp's bounds (n,) at +-`limit` [N m] (one, or per joint) and its mask."""
    upper = np.broadcast_to(np.asarray(limit, dtype=float), (n,)).copy()
    return upper, -upper, np.zeros(n, dtype=bool)


class MujocoPlant:
    """MuJoCo model and data of the biped with joint-torque actuation."""

    def __init__(self, description: RobotDescription, config: PlantConfig) -> None:
        """
        Generate the MJCF from `description` and the plant settings, and load it.

        The plant's link masses are the description's times ``config.plant_mass_scale`` (the
        model-mismatch factor of the studies); its drives have the torque-speed line of
        ``config.no_load_speed``; MuJoCo's warnings end the run.
        """
        description, model = load_actuated_model(description, config)
        self._setup(model, description.joint_effort_limit, config)

    @classmethod
    def of_urdf(cls, robot: UrdfRobot, config: PlantConfig, gravity: float = 9.81
                ) -> MujocoPlant:
        """
        Return the plant of a robot read from its URDF: its joints' own effort limits.

        The model is :func:`biped_sim.any_robot_mjcf.build_urdf_plant`'s at the plant's
        timestep and hard stops, gravity `gravity` [m/s^2]. Raises ValueError for a
        ``plant_mass_scale`` other than 1 (the mass-mismatch studies scale the paper's
        biped's description, not a URDF) or a ``disturbance_amplitude`` (the biped's ten
        joints') that is not zero.
        """
        if config.plant_mass_scale != 1.0:
            raise ValueError(f'plant_mass_scale: {config.plant_mass_scale:g} scales the '
                             "paper's biped only; a robot from its URDF has 1")
        if np.any(config.disturbance_amplitude):
            raise ValueError("disturbance_amplitude: the paper's biped's ten joints only; a "
                             'robot from its URDF has none (zeros)')
        plant = cls.__new__(cls)
        plant._setup(build_urdf_plant(robot, timestep=config.timestep,
                                      hard_stop_margin_deg=config.hard_stop_margin_deg,
                                      gravity=gravity),
                     np.array([joint.effort for joint in robot.joints]), config)
        return plant

    @classmethod
    def of_description(cls, description: RobotDescription, config: PlantConfig) -> MujocoPlant:
        """
        Return the plant of the robot `description` runs (the node's choice).

        The paper's biped, or the robot of its ``robot_description_file``
        (:meth:`of_urdf`), at the description's gravity.
        """
        robot = selected_robot(description)
        if robot is None:
            return cls(description, config)
        return cls.of_urdf(robot, config, gravity=description.gravity)

    def _setup(self, model: mujoco.MjModel, effort_limit: float | np.ndarray,
               config: PlantConfig) -> None:
        """Take `model` (actuated in joint order) with `effort_limit` (one, or per joint)."""
        self.model = model
        self.effort_limit = effort_limit
        self.data = mujoco.MjData(self.model)
        n = self.model.nv
        self._upper, self._lower, self._clamped = effort_bounds(self.effort_limit, n)
        self._hold_acc, self._hold = np.zeros(n), np.zeros(n)
        # Views of the command inputs, taken once (each attribute access builds a new view).
        self._ctrl, self._qfrc_applied = self.data.ctrl, self.data.qfrc_applied
        self.timestep = config.timestep
        #: Hz, the natural frequency of the realtime mode's posture hold (:meth:`hold_torque`).
        self.hold_frequency_hz = config.hold_frequency_hz
        self.disturbance_amplitude = np.asarray(config.disturbance_amplitude, dtype=float)
        self._disturbed = bool(np.any(self.disturbance_amplitude))
        self._drive = Drive(self.model, self.data, effort_limit=self.effort_limit,
                            no_load_speed=config.no_load_speed, dofs=slice(0, n))
        self._watch = WarningWatch(self.model, self.data)
        self._warnings, self._no_warning = self._watch.warnings, self._watch.clear

    def reset(self, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Put the plant at rest (or at velocity `qd`) in configuration `q`, time zero."""
        self._drive.release()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:] = q
        if qd is not None:
            self.data.qvel[:] = qd
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        """Simulation time [s]."""
        return float(self.data.time)

    @property
    def q(self) -> np.ndarray:
        """Joint positions (10,) [rad] (a view: copy it to keep it)."""
        return self.data.qpos

    @property
    def qd(self) -> np.ndarray:
        """Joint velocities (10,) [rad/s] (a view: copy it to keep it)."""
        return self.data.qvel

    @property
    def command(self) -> np.ndarray:
        """
        The joint torques (10,) [N m] the next :meth:`step_command` applies (a view).

        MuJoCo's own ``ctrl``: a loop can write the torques here and skip a copy.
        """
        return self._ctrl

    def record_into(self, out: np.ndarray) -> np.ndarray:
        """Write [q; qd; command] (30,) into `out` in one call and return it (a copy)."""
        mujoco.mj_getState(self.model, self.data, out, _RECORD)
        return out

    def disturbance(self) -> np.ndarray:
        """Return the disturbance torque (10,) [N m] at the current state."""
        if not self._disturbed:
            return np.zeros(self.model.nv)
        return disturbance_torque(self.disturbance_amplitude, self.data.qpos)

    def step(self, tau: np.ndarray) -> np.ndarray:
        """
        Apply joint torques `tau` (10,) [N m], clamped, (plus the disturbance) for one step.

        The torque applied is :attr:`command` afterwards, `tau` clamped to
        +-``effort_limit``. Returns the (10,) bool mask of the clamped joints (scratch,
        overwritten by the next call).
        """
        np.maximum(tau, self._lower, out=self._ctrl)
        np.minimum(self._ctrl, self._upper, out=self._ctrl)
        np.not_equal(self._ctrl, tau, out=self._clamped)
        self.step_command()
        return self._clamped

    def hold_torque(self, q_hold: np.ndarray, frequency_hz: float,
                    support: np.ndarray | None = None) -> np.ndarray:
        """
        Return the torque (10,) [N m] that holds posture `q_hold` [rad] (a scratch array).

        ``M(q) (wn^2 (q_hold - q) - 2 wn qd) + bias(q, qd)`` with wn = 2 pi `frequency_hz`:
        gravity and Coriolis terms compensated, the error critically damped, from MuJoCo's
        own model at the current state (without the armature of a drive's last step at its
        limit: that is the step's numerics, not the robot). Its speed decays without
        overshoot, so holding cannot wind up energy, whatever the posture. `support` (the
        torque of the hold's start, which the floating plant's hold keeps) is not needed: a
        fixed base's gravity is compensated exactly from its model.
        """
        mujoco.mj_forward(self.model, self.data)
        wn = 2.0 * np.pi * frequency_hz
        np.subtract(q_hold, self.data.qpos, out=self._hold_acc)
        self._hold_acc *= wn * wn
        self._hold_acc -= 2.0 * wn * self.data.qvel
        mujoco.mj_mulM(self.model, self.data, self._hold, self._hold_acc)
        if self._drive.engaged:
            self._hold -= self._drive.armature * self._hold_acc
        self._hold += self.data.qfrc_bias
        return self._hold

    def step_command(self) -> None:
        """
        Apply :attr:`command` (plus the disturbance) for one timestep, through the drives.

        The disturbance is :func:`disturbance_torque` computed in place, the same operations
        in the same order (so the same bits), without its temporaries: a study runs this
        thousands of times a second. Raises PlantDiverged if MuJoCo warned in the step.
        """
        if self._disturbed:
            applied = self._qfrc_applied
            np.sin(self.data.qpos, out=applied)
            applied *= 0.5
            applied += 1.0
            applied *= self.disturbance_amplitude
        self._drive.apply()
        mujoco.mj_step(self.model, self.data)
        if self._warnings.tobytes() != self._no_warning:
            raise self._watch.diverged()
