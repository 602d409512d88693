"""
Typed, validated configuration: the robot description and each node's settings.

`config/biped.yaml` (ROS parameter format) is the one source of the robot's numbers. This
module turns it, or a flat ROS parameter dict, into immutable dataclasses. Every field carries
its unit, description and valid range in its metadata, so the same schema validates YAML
files, builds ROS parameter descriptors and documents itself. Nothing here imports rclpy.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from biped_control.yaml_file import YamlFileError, read_yaml

N_LEG_JOINTS = 5
N_JOINTS = 2 * N_LEG_JOINTS
LEGS = ('right', 'left')

#: Key of the shared section of a ROS parameter file.
SHARED_SECTION = '/**'

#: Values of the shared parameter `base`: the torso welded to the world, or a free body.
BASES = ('fixed', 'floating')
#: Values of the plant's `controller_loss`: freeze the simulation, or run it passive.
CONTROLLER_LOSS = ('hold', 'passive')


class ConfigError(ValueError):
    """A configuration value is missing, unknown or invalid; the message names the key."""


def _spec(description: str, unit: str = '', *, kind: str = 'float', length: int | None = None,
          low: float | None = None, high: float | None = None, positive: bool = False,
          choices: tuple[str, ...] | None = None) -> Any:
    """Declare a required config field with its documentation and validation rules."""
    return field(metadata={
        'description': description, 'unit': unit, 'kind': kind, 'length': length,
        'low': low, 'high': high, 'positive': positive, 'choices': choices})


def _check_integer(key: str, value: Any, meta: Mapping[str, Any]) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f'{key}: expected an integer, got {value!r}')
    _check_number(key, value, meta)
    return value


def _check_number(key: str, value: Any, meta: Mapping[str, Any]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{key}: expected a number, got {value!r}')
    value = float(value)
    if not math.isfinite(value):
        raise ConfigError(f'{key}: must be finite, got {value}')
    if meta['positive'] and value <= 0.0:
        raise ConfigError(f'{key}: must be > 0, got {value}')
    if meta['low'] is not None and value < meta['low']:
        raise ConfigError(f"{key}: must be >= {meta['low']}, got {value}")
    if meta['high'] is not None and value > meta['high']:
        raise ConfigError(f"{key}: must be <= {meta['high']}, got {value}")
    return value


def _coerce(key: str, value: Any, meta: Mapping[str, Any]) -> Any:
    """Check one value against its field's metadata and return it in canonical form."""
    kind = meta['kind']
    if kind == 'float':
        return _check_number(key, value, meta)
    if kind == 'int':
        return _check_integer(key, value, meta)
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ConfigError(f'{key}: expected true or false, got {value!r}')
        return value
    if kind == 'str':
        if not isinstance(value, str):
            raise ConfigError(f'{key}: expected a string, got {value!r}')
        if meta['choices'] and value not in meta['choices']:
            raise ConfigError(f"{key}: must be one of {', '.join(meta['choices'])}, got {value!r}")
        return value
    if kind == 'float_per_joint':       # one number for every joint, or one per joint
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return _check_number(key, value, meta)
        if isinstance(value, (str, bytes)) or not hasattr(value, '__len__') or not len(value):
            raise ConfigError(f'{key}: expected a number or a list of one per joint, got '
                              f'{value!r}')
    # Lists: 'float_list', 'str_list' or a 'float_per_joint' list.
    if isinstance(value, (str, bytes)) or not hasattr(value, '__len__'):
        raise ConfigError(f'{key}: expected a list, got {value!r}')
    items = list(value)
    if meta['length'] is not None and len(items) != meta['length']:
        raise ConfigError(f"{key}: expected {meta['length']} values, got {len(items)}")
    item_meta = dict(meta, kind=kind.removesuffix('_list').removesuffix('_per_joint'))
    return tuple(_coerce(f'{key}[{i}]', item, item_meta) for i, item in enumerate(items))


def build_section(cls: type, values: Mapping[str, Any], section: str) -> Any:
    """Validate `values` against the fields of dataclass `cls`; unknown or missing keys fail."""
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - names - {'use_sim_time'})
    if unknown:
        raise ConfigError(f"{unknown[0]}: unknown parameter in section '{section}' "
                          f"(known: {', '.join(sorted(names))})")
    missing = [name for name in sorted(names) if name not in values]
    if missing:
        raise ConfigError(f"{missing[0]}: missing from section '{section}'")
    kwargs = {f.name: _coerce(f.name, values[f.name], f.metadata) for f in dataclasses.fields(cls)}
    return cls(**kwargs)


@dataclass(frozen=True)
class RobotDescription:
    """
    The 10-DOF lower body: Table 1 DH structure, Table 4 masses and lengths, limits.

    All per-joint arrays are per DH joint of one leg (5); the left leg is the mirror image of
    the right leg through the torso's x-z plane and shares every number.
    """

    joint_names: tuple[str, ...] = _spec(
        'joint order of every message and array: right leg j1..j5, then left leg (a robot '
        "from robot_description_file: its URDF's moving joints, which a given list must "
        'match)', kind='str_list')
    link_lengths: tuple[float, ...] = _spec(
        'Table 4 link lengths l1..l5', 'm', kind='float_list', length=N_LEG_JOINTS,
        positive=True, high=10.0)
    link_masses: tuple[float, ...] = _spec(
        'Table 4 link masses m1..m5', 'kg', kind='float_list', length=N_LEG_JOINTS,
        positive=True, high=1000.0)
    link_radius: float = _spec('radius of the uniform cylinder of every link', 'm',
                               positive=True, high=1.0)
    dh_theta_offset_deg: tuple[float, ...] = _spec(
        'DH joint angle offsets: theta_i = q_i + offset_i', 'deg', kind='float_list',
        length=N_LEG_JOINTS, low=-180.0, high=180.0)
    dh_alpha_deg: tuple[float, ...] = _spec(
        'DH link twists alpha_i', 'deg', kind='float_list', length=N_LEG_JOINTS,
        low=-180.0, high=180.0)
    dh_length_axis: tuple[str, ...] = _spec(
        "which DH length each l_i fills: 'd' (along z_{i-1}) or 'a' (along x_i)",
        kind='str_list', length=N_LEG_JOINTS, choices=('d', 'a'))
    joint_lower_limits_deg: tuple[float, ...] = _spec(
        'lower joint limits per DH joint', 'deg', kind='float_list', length=N_LEG_JOINTS,
        low=-360.0, high=360.0)
    joint_upper_limits_deg: tuple[float, ...] = _spec(
        'upper joint limits per DH joint', 'deg', kind='float_list', length=N_LEG_JOINTS,
        low=-360.0, high=360.0)
    gravity: float = _spec('magnitude of gravity along -z of the torso frame', 'm/s^2',
                           low=0.0, high=100.0)
    joint_effort_limit: float = _spec(
        "every joint's actuator torque limit: the URDF's <limit effort>, the plant's clamp "
        "and the ceiling of the controller's torque_limit", 'N*m', positive=True, high=1e4)
    joint_velocity_limit: float = _spec(
        "every joint's speed limit: the URDF's <limit velocity>; no plan may exceed it",
        'rad/s', positive=True, high=1e3)
    joint_acceleration_limit: float = _spec(
        "every joint's acceleration limit; no plan may exceed it", 'rad/s^2', positive=True,
        high=1e6)
    base: str = _spec(
        "'fixed': the torso is welded to the world (the paper); 'floating': the torso is a "
        'free body and the robot stands on its feet on a ground plane', kind='str',
        choices=BASES)
    torso_size: tuple[float, ...] = _spec(
        'torso box, full lengths along x (forward), y (left), z (up), centred on the torso '
        'frame; drawn in both bases, its inertia in the floating base', 'm',
        kind='float_list', length=3, positive=True, high=10.0)
    torso_mass: float = _spec('mass of the free torso (floating base; uniform box)', 'kg',
                              positive=True, high=1e4)
    foot_size: tuple[float, ...] = _spec(
        'flat foot box (floating base), full lengths along x (forward), y (left), z (up) at '
        'the zero pose; the ankle end (DH frame 5) on the middle of its top face',
        'm', kind='float_list', length=3, positive=True, high=1.0)
    foot_mass: float = _spec('mass of each foot (floating base; uniform box)', 'kg',
                             positive=True, high=1000.0)
    ground_friction: float = _spec('Coulomb friction coefficient of the soles on the ground '
                                   '(floating base)', positive=True, high=10.0)
    robot_description_file: str = _spec(
        'path of a URDF: every node runs that robot (fixed base) instead of the paper\'s '
        'biped, its joints, limits and inertias from the file; empty: the biped of this '
        'description', kind='str')
    robot_description: str = _spec(
        "a URDF itself (its XML), as robot_state_publisher's parameter of that name: every "
        'node runs that robot, as with robot_description_file (give one of the two); empty: '
        'none', kind='str')
    robot_description_topic: str = _spec(
        'a std_msgs/String topic to take the URDF from at start-up, as robot_state_publisher '
        'publishes it (robot_description, transient local): every node waits for it and '
        'runs that robot, its text then the robot_description parameter; empty: none',
        kind='str')
    robot_joints: str = _spec(
        'robot_description_file: the joints that move, comma-separated shell patterns '
        "(Talos's legs: leg_*), every other one held fixed at zero; empty: every joint",
        kind='str')
    robot_hold: str = _spec(
        'robot_description_file: joints held fixed at zero, comma-separated shell patterns '
        "(Panda's fingers: panda_finger_joint*); empty: none", kind='str')

    def __post_init__(self) -> None:
        """Check the relations between fields that single-field rules cannot."""
        if self.robot_description_file and self.robot_description:
            raise ConfigError('robot_description: a URDF is given both as a file '
                              '(robot_description_file) and as text (robot_description); '
                              'give one')
        if not self.from_urdf and len(self.joint_names) != N_JOINTS:
            raise ConfigError(f'joint_names: expected {N_JOINTS} values, got '
                              f'{len(self.joint_names)}')
        if len(set(self.joint_names)) != len(self.joint_names):
            raise ConfigError('joint_names: names must be unique')
        for i, (lo, hi) in enumerate(zip(self.joint_lower_limits_deg,
                                         self.joint_upper_limits_deg)):
            if lo >= hi:
                raise ConfigError(f'joint_lower_limits_deg[{i}]: lower limit {lo} must be '
                                  f'below the upper limit {hi} (joint_upper_limits_deg[{i}])')
        feet_apart = 2.0 * self.link_lengths[0]
        if self.base == 'floating' and self.foot_size[1] >= feet_apart:
            raise ConfigError(f'foot_size[1]: foot width {self.foot_size[1]} m must be below '
                              f'the distance between the feet at the zero pose, '
                              f'2 link_lengths[0] = {feet_apart} m (the feet would overlap)')

    @property
    def from_urdf(self) -> bool:
        """True when the robot is a URDF's (a file or its text), not the paper's biped."""
        return bool(self.robot_description_file or self.robot_description)

    @property
    def dh_table(self) -> np.ndarray:
        """(5, 4) array of DH rows [theta_offset (rad), d (m), a (m), alpha (rad)]."""
        rows = []
        for offset, alpha, axis, length in zip(self.dh_theta_offset_deg, self.dh_alpha_deg,
                                               self.dh_length_axis, self.link_lengths):
            d, a = (length, 0.0) if axis == 'd' else (0.0, length)
            rows.append([math.radians(offset), d, a, math.radians(alpha)])
        return np.array(rows)

    @property
    def lower_limits(self) -> np.ndarray:
        """(5,) lower joint limits of one leg [rad]."""
        return np.radians(self.joint_lower_limits_deg)

    @property
    def upper_limits(self) -> np.ndarray:
        """(5,) upper joint limits of one leg [rad]."""
        return np.radians(self.joint_upper_limits_deg)

    def with_mass_scale(self, scale: float) -> RobotDescription:
        """Return a copy whose link masses are multiplied by `scale` (model mismatch)."""
        if not scale > 0.0:
            raise ConfigError(f'mass scale: must be > 0, got {scale}')
        return dataclasses.replace(self, link_masses=tuple(m * scale for m in self.link_masses))


def _realtime_priority(scope: str = '') -> Any:
    """Return the `realtime_priority` field of a node's settings, its text after `scope`."""
    return _spec(f'{scope}SCHED_FIFO priority of the process (needs CAP_SYS_NICE or an '
                 'rtprio limit); 0: normal scheduling', kind='int', low=0, high=98)


def _cpu_latency(scope: str = '') -> Any:
    """Return the `cpu_latency_us` field of a node's settings, its text after `scope`."""
    return _spec(f"{scope}hold a PM QoS request bounding every CPU's wake-up latency to this "
                 'many us while the node runs (/dev/cpu_dma_latency, needs root; idle CPUs '
                 'then poll: power); -1: no request', 'us', kind='int', low=-1, high=1_000_000)


@dataclass(frozen=True)
class PlantConfig:
    """Settings of the MuJoCo plant (node `mujoco_plant`)."""

    mode: str = _spec('lockstep: step when the command for the last state arrives; '
                      'realtime: step on the wall clock', kind='str',
                      choices=('lockstep', 'realtime'))
    timestep: float = _spec('physics and control period', 's', positive=True, high=0.1)
    real_time_factor: float = _spec('sim seconds per wall second in realtime mode',
                                    positive=True, high=100.0)
    command_timeout: float = _spec('time without a command before the plant warns; in '
                                   'lockstep it then holds, or runs lone if the controller '
                                   'is gone', 's (wall)', positive=True, high=60.0)
    controller_wait: float = _spec('lockstep: wait this long at start-up for a controller '
                                   'before running the passive dynamics', 's (wall)',
                                   low=0.0, high=3600.0)
    recorder: str = _spec(
        'node name of a recorder to wait for: the plant starts stepping only once it reads '
        'joint_states (the streams are volatile, so its bag then holds the run from t = 0); '
        'a plain name matches that node in any namespace; empty: none (the launchers set it '
        'when they record)', kind='str')
    timeout_damping: float = _spec('lone plant: joint damping of the passive dynamics',
                                   'N*m*s/rad', low=0.0, high=100.0)
    controller_name: str = _spec(
        'the node whose effort_commands the plant obeys (relative: in the plant\'s '
        'namespace); the first such node to match is the controller, every other writer '
        'of effort_commands is ignored and named once', kind='str')
    controller_loss: str = _spec(
        'what the plant does once its controller is lost (silent past its liveliness '
        'lease, killed, gone): hold: lockstep freezes sim time until a controller answers '
        '(realtime keeps its posture hold); passive: zero torque + timeout_damping, in '
        'lockstep at real time x real_time_factor', kind='str', choices=CONTROLLER_LOSS)
    command_age: float = _spec(
        'realtime mode: a command is applied for at most this long after it arrived, in wall '
        'and in sim time (longer is open loop on this light robot); then the plant holds its '
        'posture', 's (wall and sim)',
        positive=True, high=60.0)
    hold_frequency_hz: float = _spec(
        'realtime mode, commands older than command_age: the plant holds the position it '
        'had then, gravity compensated, critically damped at this natural frequency',
        'Hz', positive=True, high=100.0)
    floating_hold_frequency_hz: float = _spec(
        'the same hold with base: floating: the joint torques of the hold\'s start plus a '
        'joint PD, critically damped at this natural frequency (stable from 15 to 30 Hz on '
        'the paper\'s biped; softer lets it sag and fall)', 'Hz', low=10.0, high=35.0)
    viewer: bool = _spec('open the MuJoCo viewer (needs a display)', kind='bool')
    view_rate: float = _spec(
        'most copies a second of the newest state on view/joint_states (and view/base_state) '
        'for live viewers (biped_view), published only while one reads them; 0: none',
        'Hz (wall)', low=0.0, high=1000.0)
    publish_tf: bool = _spec(
        "publish /tf (every state) and /tf_static (once, transient-local): the links' frames "
        "by the model's forward kinematics, robot_state_publisher's names", kind='bool')
    frame_prefix: str = _spec(
        "put in front of every frame id of /tf and /tf_static, as robot_state_publisher's "
        'frame_prefix (r1/ gives r1/torso): one tree per robot in one graph', kind='str')
    hard_stop_margin_deg: float = _spec('hard stops sit this far outside the joint limits',
                                        'deg', low=0.0, high=90.0)
    no_load_speed: float = _spec(
        "the joints' drives: at their effort limit their torque falls along the torque-speed "
        'line of their motor to nothing at this speed, which a saturated command cannot '
        'exceed', 'rad/s', positive=True, high=1e4)
    disturbance_amplitude: tuple[float, ...] = _spec(
        'nonlinear disturbance tau_d = amplitude * (1 + 0.5 sin q) per joint', 'N*m',
        kind='float_list', length=N_JOINTS, low=-1000.0, high=1000.0)
    plant_mass_scale: float = _spec("factor on the plant's own link masses (model mismatch "
                                    'studies; 1 = the description)', positive=True, high=100.0)
    end_time: float = _spec('stop stepping at this sim time (0: run until stopped)', 's',
                            low=0.0, high=1e9)
    realtime_priority: int = _realtime_priority('realtime mode: ')
    cpu_latency_us: int = _cpu_latency('realtime mode: ')
    deadline_spin: float = _spec(
        'realtime mode: poll for commands instead of blocking for this long before each '
        "step's deadline (a blocked thread wakes late); 0: block until the deadline",
        's (wall)', low=0.0, high=0.1)
    push_force: tuple[float, ...] = _spec(
        "floating base: a push on the torso's centre of mass, world axes (x, y, z); zeros: "
        'none', 'N', kind='float_list', length=3, low=-1e4, high=1e4)
    push_start: float = _spec('floating base: sim time at which push_force starts', 's',
                              low=0.0, high=1e9)
    push_duration: float = _spec('floating base: how long push_force (and a push from the '
                                 '`push` topic) acts', 's', positive=True, high=60.0)


@dataclass(frozen=True)
class ControllerConfig:
    """Settings of the computed-torque controller (node `computed_torque_controller`)."""

    natural_frequency_hz: float | tuple[float, ...] = _spec(
        'closed-loop natural frequency f_n, wn = 2 pi f_n: one for every joint, or a list of '
        'one per joint in joint_names order', 'Hz', kind='float_per_joint', positive=True,
        high=1000.0)
    damping_ratio: float | tuple[float, ...] = _spec(
        'closed-loop damping ratio zeta: one for every joint, or a list of one per joint',
        kind='float_per_joint', positive=True, high=10.0)
    integral_gain: float = _spec('integral gain K_i on the position error (0 = PD)',
                                 '1/s^3', low=0.0, high=1e9)
    integral_limit: float = _spec('anti-windup clamp on each integrated error', 'rad*s',
                                  low=0.0, high=100.0)
    torque_limit: float = _spec('symmetric torque saturation of every joint, at most the '
                                'joint_effort_limit', 'N*m', positive=True, high=1e4)
    timestep: float = _spec("period of the states answered (the plant's timestep): the "
                            'gains must keep this sampled loop stable', 's', positive=True,
                            high=0.1)
    reengage_gap: float = _spec('a gap this long between answered states (or a restart, '
                                'a reset) re-engages: the reference blends from the '
                                'measured state back onto the plan', 's', positive=True,
                                high=60.0)
    reengage_duration: float = _spec('duration of that blend', 's', positive=True, high=60.0)
    recorder: str = _spec(
        'node name of a recorder to wait for before the first command to a plant: once its '
        'reader of joint_states is in the graph, every reader of this node\'s topics is '
        'matched (the streams are volatile: its bag then holds the first commands); a plain '
        'name matches that node in any namespace; empty: none (the launchers set it when '
        'they record)', kind='str')
    model_mass_scale: float = _spec("factor on the controller model's link masses",
                                    positive=True, high=100.0)
    state_timeout: float = _spec('time without joint_states before the controller warns '
                                 'that the plant is silent', 's (wall)', positive=True,
                                 high=60.0)
    plan_timeout: float = _spec('wait this long for the first plan, then hold the start '
                                'posture', 's (wall)', low=0.0, high=3600.0)
    realtime_priority: int = _realtime_priority()
    cpu_latency_us: int = _cpu_latency()

    def __post_init__(self) -> None:
        """Check that per-joint gains given as two lists have one length."""
        frequency, zeta = self.natural_frequency_hz, self.damping_ratio
        if isinstance(frequency, tuple) and isinstance(zeta, tuple) and len(frequency) != len(
                zeta):
            raise ConfigError(f'damping_ratio: {len(zeta)} values per joint, '
                              f'natural_frequency_hz {len(frequency)}; give both for the same '
                              'joints')

    @property
    def per_joint_gains(self) -> bool:
        """True when natural_frequency_hz or damping_ratio is a list (one value per joint)."""
        return any(isinstance(value, tuple)
                   for value in (self.natural_frequency_hz, self.damping_ratio))


@dataclass(frozen=True)
class PlannerConfig:
    """
    Settings of the trajectory planner (node `trajectory_planner`).

    The sweep's start and goal are not settings: the paper's sweep runs every joint from its
    lower to its upper limit, so they are the description's joint limits
    (:func:`biped_control.scenarios.paper_sweep`).
    """

    sweep_duration: float = _spec('duration of the sweep', 's', positive=True, high=3600.0)
    sweep_start_time: float = _spec('sim time of the first knot of the sweep', 's',
                                    low=0.0, high=1e6)
    move_duration: float = _spec('duration of a move to a goal from joint_goal', 's',
                                 positive=True, high=3600.0)
    action_feedback_rate: float = _spec(
        'rate of the follow_joint_trajectory feedback and tolerance checks, on the wall '
        "clock (JointTrajectoryController's action_monitor_rate)", 'Hz', positive=True,
        high=1000.0)
    goal_time_tolerance: float = _spec(
        'a goal that sets no goal_time_tolerance may take this long after its end to reach '
        "its goal tolerances (0: no limit, as JointTrajectoryController's goal_time)", 's',
        low=0.0, high=3600.0)
    stopped_velocity_tolerance: float = _spec(
        "default goal tolerance of every joint's velocity (0: not checked; "
        "JointTrajectoryController's stopped_velocity_tolerance)", 'rad/s', low=0.0,
        high=100.0)
    start_wait: float = _spec(
        'at start-up, look this long for the states of a plant already running: one past '
        't = 0 means a run under way (a restarted planner), whose plan stays; none, a run not '
        'begun, which gets the sweep', 's (wall)', low=0.0, high=60.0)
    max_trajectory_points: int = _spec(
        'most points a joint_trajectory may have (each is a knot of the plan, ~1.9 kB in the '
        'planner and the controller); a longer one is refused', kind='int', low=1,
        high=1_000_000)
    motion: str = _spec('floating base: the motion planned for the whole-body controller '
                        '(biped_control.floating.motions.MOTION_NAMES)', kind='str')
    start_posture: str = _spec(
        'robot_description_file: a YAML file of joint name: position [rad or m], where the '
        'sweep starts (joints it does not name: the middle of their range); empty: the '
        "middle of every joint's range", kind='str')


#: Section name of each node in the parameter file and the dataclass of its settings.
NODE_SECTIONS: dict[str, type] = {
    'mujoco_plant': PlantConfig,
    'computed_torque_controller': ControllerConfig,
    'trajectory_planner': PlannerConfig,
}


@dataclass(frozen=True)
class BipedConfig:
    """The whole parameter file: the shared robot description and every node's settings."""

    robot: RobotDescription
    plant: PlantConfig
    controller: ControllerConfig
    planner: PlannerConfig


def default_config_path() -> Path:
    """Return the installed `share/biped_control/config/biped.yaml`, else the source tree's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory('biped_control')) / 'config' / 'biped.yaml'
        if path.is_file():
            return path
    except (ImportError, LookupError, OSError, ValueError):
        pass
    return Path(__file__).resolve().parent.parent / 'config' / 'biped.yaml'


def read_parameter_file(path: str | Path | None = None) -> dict[str, dict[str, Any]]:
    """Read a ROS parameter file into {section: {name: value}} (sections without the wrapper)."""
    path = Path(path) if path is not None else default_config_path()
    try:
        raw = read_yaml(path, 'parameter file')
    except YamlFileError as err:
        raise ConfigError(str(err)) from None
    if not isinstance(raw, dict):
        raise ConfigError(f'{path}: expected a mapping of sections, got {type(raw).__name__}')
    sections: dict[str, dict[str, Any]] = {}
    for name, body in raw.items():
        if name != SHARED_SECTION and name not in NODE_SECTIONS:
            raise ConfigError(f"{name}: unknown section in {path} (known: {SHARED_SECTION}, "
                              f"{', '.join(NODE_SECTIONS)})")
        if not isinstance(body, dict) or set(body) != {'ros__parameters'}:
            raise ConfigError(f"{name}: section must hold exactly one 'ros__parameters' map")
        sections[name] = dict(body['ros__parameters'] or {})
    return sections


def robot_from_parameters(values: Mapping[str, Any]) -> RobotDescription:
    """Build the robot description from a flat parameter dict (the shared section)."""
    return build_section(RobotDescription, values, SHARED_SECTION)


def node_config_from_parameters(node: str, values: Mapping[str, Any]) -> Any:
    """Build one node's settings (`node` is a key of NODE_SECTIONS) from a flat dict."""
    return build_section(NODE_SECTIONS[node], values, node)


def load_config(path: str | Path | None = None) -> BipedConfig:
    """Load and validate a whole parameter file (default: the package's `biped.yaml`)."""
    sections = read_parameter_file(path)
    for name in (SHARED_SECTION, *NODE_SECTIONS):
        if name not in sections:
            raise ConfigError(f'{name}: section missing from the parameter file')
    robot = robot_from_parameters(sections[SHARED_SECTION])
    nodes = {name: node_config_from_parameters(name, sections[name]) for name in NODE_SECTIONS}
    return BipedConfig(robot=robot, plant=nodes['mujoco_plant'],
                       controller=nodes['computed_torque_controller'],
                       planner=nodes['trajectory_planner'])


def per_joint(name: str, value: float | tuple[float, ...], names: tuple[str, ...]
              ) -> np.ndarray:
    """
    Return a `float_per_joint` setting as one value per joint of `names` (n,).

    A number is every joint's; a list must have one value per joint (ConfigError otherwise).
    """
    values = np.asarray(value, dtype=float)
    if values.ndim == 0:
        return np.full(len(names), float(values))
    if len(values) != len(names):
        raise ConfigError(f'{name}: {len(values)} values for the {len(names)} joints '
                          f"({', '.join(names)}); give one for every joint, or one per joint")
    return values.copy()


def per_joint_text(value: float | tuple[float, ...]) -> str:
    """Return a `float_per_joint` setting in words: ``10`` or ``[10, 10, 20]``."""
    if isinstance(value, tuple):
        return '[' + ', '.join(f'{v:g}' for v in value) + ']'
    return f'{value:g}'


def with_changes(settings: Any, **changes: Any) -> Any:
    """Copy of a config dataclass with `changes` applied, validated like a file's values."""
    cls = type(settings)
    section = next((name for name, kind in NODE_SECTIONS.items() if kind is cls),
                   SHARED_SECTION)
    values = {f.name: getattr(settings, f.name) for f in dataclasses.fields(cls)}
    values.update(changes)
    return build_section(cls, values, section)
