"""
Any robot from a URDF: the one input of the URDF path, read, checked and reduced.

The planner, the computed-torque controller and the MuJoCo plant of a robot other than the
paper's biped all start from its URDF (a file, or the text robot_state_publisher takes as
`robot_description`). :func:`parse_urdf` reads it once and returns a :class:`UrdfRobot`: the
joints that move, in Pinocchio's order (the order of `joint_states`, the plans and the
commands), with their limits, and one reduced URDF text that both the controller's model
(Pinocchio, :mod:`biped_control.any_robot.pinocchio_model`) and the plant's (MuJoCo, which
compiles URDF: :mod:`biped_sim.any_robot_mjcf`) are built from, so the two agree by
construction:

- Joints the user holds (`hold`, or every joint outside `joints`; shell-style patterns such
  as ``leg_*``) become fixed at zero: Panda's fingers, Talos's arms.
- Meshes are dropped from it with one note: dynamics need inertias, not meshes. The pictures
  draw them: :attr:`UrdfRobot.meshes` are the files of the links' meshes found on this
  machine in a format MuJoCo reads (:mod:`biped_control.any_robot.meshes`; what is not found
  gets one note), and :attr:`UrdfRobot.described_urdf` is the reduced text with them as
  ``file://`` visuals, the text a bag and the `robot_description` topic carry. Primitive
  shapes stay.
- Joint damping and friction (``<dynamics>``) are dropped with one note: the plant is then
  exactly the model the controller has, as the paper's computed-torque law assumes.
- ``<gazebo>``, ``<transmission>`` and ``<ros2_control>`` elements are dropped (they belong
  to other simulators and hardware interfaces).

Refusals are one line each (:class:`UrdfError`): text that does not parse; a joint type the
pipeline does not drive (floating, planar and, not yet, continuous: named); a moving joint
that mimics another (hold it); a moving joint whose child link has no ``<inertial>``, a mass
<= 0 or an inertia that is not positive definite or breaks the triangle inequality (no rigid
body has it); a moving joint without a positive effort or velocity limit (the plant clamps
each actuator to its effort limit, the planner keeps within the velocity limit); a revolute
or prismatic joint whose range is empty; a selection naming no joint of the robot.
"""

from __future__ import annotations

import fnmatch
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pinocchio as pin

from biped_control.any_robot.meshes import LinkMesh, link_meshes, with_meshes

#: Joint types the pipeline drives: one degree of freedom, one actuator each.
MOVING_TYPES = ('revolute', 'prismatic')
#: Joint types it refuses unless held: several degrees of freedom and no single actuator
#: (floating, planar), or a position Pinocchio writes as (cos, sin) (continuous: not yet).
REFUSED_TYPES = ('floating', 'planar', 'continuous')
#: Elements of other simulators and hardware interfaces, dropped from the reduced text.
_FOREIGN_ELEMENTS = ('gazebo', 'transmission', 'ros2_control')
_INERTIA_KEYS = ('ixx', 'ixy', 'ixz', 'iyy', 'iyz', 'izz')


class UrdfError(ValueError):
    """A URDF the pipeline cannot drive; the message is the one line a user reads."""


@dataclass(frozen=True)
class JointSpec:
    """One joint that moves: its name, type and limits (SI: rad or m, N*m or N)."""

    name: str
    kind: str                       # one of MOVING_TYPES
    lower: float
    upper: float
    velocity: float                 # rad/s or m/s, > 0
    effort: float                   # N*m or N, > 0


@dataclass(frozen=True)
class UrdfRobot:
    """A robot read from its URDF: what the nodes need, and the text the models come from."""

    name: str                       # the URDF's robot name
    urdf: str                       # the reduced URDF (held joints fixed, no meshes)
    joints: tuple[JointSpec, ...]   # the joints that move, in Pinocchio's order
    held: tuple[str, ...]           # joints held fixed at zero, in the URDF's order
    source: str                     # where it came from (a path, or 'robot_description')
    notes: tuple[str, ...]          # one line per thing the reduction dropped
    meshes: tuple[LinkMesh, ...] = ()   # the links' meshes the pictures can draw

    @property
    def described_urdf(self) -> str:
        """The reduced URDF with :attr:`meshes` as visuals (``file://``): for bags and RViz."""
        return with_meshes(self.urdf, self.meshes)

    @property
    def joint_names(self) -> tuple[str, ...]:
        """The moving joints' names, in the pipeline's order."""
        return tuple(joint.name for joint in self.joints)


def load_urdf(path: str | Path, *, joints: Sequence[str] | None = None,
              hold: Sequence[str] = ()) -> UrdfRobot:
    """Read the URDF file at `path` and reduce it (:func:`parse_urdf`)."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except (OSError, UnicodeDecodeError) as err:
        raise UrdfError(f'{path}: cannot read it as a URDF ({err})') from None
    return parse_urdf(text, source=str(path), joints=joints, hold=hold, base=path.parent)


def parse_urdf(text: str, *, source: str = 'robot_description',
               joints: Sequence[str] | None = None, hold: Sequence[str] = (),
               base: Path | None = None) -> UrdfRobot:
    """
    Check and reduce the URDF `text`; return the robot the pipeline drives.

    `joints` (patterns) selects the joints that move, every other one held; `hold`
    (patterns) holds joints among those; `base` is the folder of the URDF's file (its
    relative mesh paths; None for a text). Raises UrdfError naming `source` and the cause.
    """
    try:
        robot = ET.fromstring(text)
    except ET.ParseError as err:
        raise UrdfError(f'{source}: not a URDF: the XML does not parse ({err})') from None
    if robot.tag != 'robot':
        raise UrdfError(f'{source}: not a URDF: the root element is <{robot.tag}>, '
                        'not <robot>')
    all_joints = robot.findall('joint')
    movable = [j for j in all_joints if j.get('type') != 'fixed']
    held = _held(movable, joints, hold, source)
    for joint in movable:
        if joint.get('name') in held:
            _hold(joint)
    meshes, mesh_notes = link_meshes(robot, base)
    notes = _drop_foreign(robot) + _drop_meshes(robot) + mesh_notes + _drop_dynamics(robot)
    links = {link.get('name'): link for link in robot.findall('link')}
    specs = [_joint_spec(joint, links, source) for joint in all_joints
             if joint.get('type') != 'fixed']
    if not specs:
        raise UrdfError(f'{source}: no joint moves (every joint is fixed or held)')
    order = _in_pinocchio_order(robot, source)
    ET.indent(robot)
    by_name = {spec.name: spec for spec in specs}
    return UrdfRobot(
        name=robot.get('name', ''), urdf=ET.tostring(robot, encoding='unicode'),
        joints=tuple(by_name[name] for name in order),
        held=tuple(j.get('name') for j in movable if j.get('name') in held),
        source=source, notes=tuple(notes), meshes=meshes)


def _matches(name: str, patterns: Iterable[str]) -> bool:
    return any(fnmatch.fnmatchcase(name, pattern) for pattern in patterns)


def _held(movable: list[ET.Element], joints: Sequence[str] | None, hold: Sequence[str],
          source: str) -> set[str]:
    """Return the names of the joints to hold; refuse patterns that name no joint."""
    names = [joint.get('name', '') for joint in movable]
    for pattern in (*(joints or ()), *hold):
        if not any(fnmatch.fnmatchcase(name, pattern) for name in names):
            raise UrdfError(f'{source}: no joint that can move matches {pattern!r} '
                            f'(joints: {", ".join(names)})')
    moving = [name for name in names if joints is None or _matches(name, joints)]
    return {name for name in names if name not in moving or _matches(name, hold)}


def _hold(joint: ET.Element) -> None:
    """Make `joint` fixed at zero (its limits, axis and mimic go with its motion)."""
    joint.set('type', 'fixed')
    for tag in ('limit', 'axis', 'mimic', 'dynamics', 'safety_controller', 'calibration'):
        for element in joint.findall(tag):
            joint.remove(element)


def _drop_foreign(robot: ET.Element) -> list[str]:
    """Drop other simulators' and hardware interfaces' elements (no note: not robot data)."""
    for tag in _FOREIGN_ELEMENTS:
        for element in robot.findall(tag):
            robot.remove(element)
    return []


def _drop_meshes(robot: ET.Element) -> list[str]:
    """Drop every visual or collision whose geometry is a mesh; one note if any."""
    dropped = 0
    for link in robot.findall('link'):
        for tag in ('visual', 'collision'):
            for element in link.findall(tag):
                if element.find('geometry/mesh') is not None:
                    link.remove(element)
                    dropped += 1
    if not dropped:
        return []
    return [f'{dropped} mesh geometries not loaded: the dynamics need inertias, not meshes']


def _drop_dynamics(robot: ET.Element) -> list[str]:
    """Drop joint damping and friction; one note naming how many joints had any."""
    named = []
    for joint in robot.findall('joint'):
        for dynamics in joint.findall('dynamics'):
            if any(float(dynamics.get(key, '0')) != 0.0 for key in ('damping', 'friction')):
                named.append(joint.get('name'))
            joint.remove(dynamics)
    if not named:
        return []
    return [f'damping and friction of {len(named)} joint(s) ignored ({", ".join(named[:3])}'
            f'{", ..." if len(named) > 3 else ""}): the plant is the model the controller '
            'has']


def _number(element: ET.Element, key: str, default: float | None, what: str) -> float:
    """Return the attribute `key` of `element` as a finite float (or `default` if absent)."""
    value = element.get(key)
    if value is None:
        if default is None:
            raise UrdfError(f'{what}: no {key}')
        return default
    try:
        number = float(value)
    except ValueError:
        raise UrdfError(f'{what}: {key}={value!r} is not a number') from None
    if not math.isfinite(number):
        raise UrdfError(f'{what}: {key}={value!r} is not finite')
    return number


def _joint_spec(joint: ET.Element, links: dict[str, ET.Element], source: str) -> JointSpec:
    """Check one joint that moves and return its spec."""
    name = joint.get('name', '?')
    kind = joint.get('type', '?')
    what = f'{source}: joint {name!r}'
    if kind in REFUSED_TYPES:
        raise UrdfError(f'{what} is {kind}: the pipeline drives {" and ".join(MOVING_TYPES)} '
                        'joints; hold it, or give it a range (revolute)')
    if kind not in MOVING_TYPES:
        raise UrdfError(f'{what} has the type {kind!r}, which URDF does not define')
    if joint.find('mimic') is not None:
        raise UrdfError(f'{what} mimics {joint.find("mimic").get("joint")!r}: the pipeline '
                        'drives every joint itself; hold it (hold: [...])')
    child = joint.find('child')
    link = links.get(child.get('link') if child is not None else None)
    if link is None:
        raise UrdfError(f'{what}: its child link is missing')
    _check_inertial(link, f'{source}: link {link.get("name")!r} (moved by {name!r})')
    limit = joint.find('limit')
    if limit is None:
        raise UrdfError(f'{what}: no <limit> (effort and velocity limits are needed: the '
                        'plant clamps each actuator to its effort limit)')
    effort = _number(limit, 'effort', 0.0, what)
    velocity = _number(limit, 'velocity', 0.0, what)
    if effort <= 0.0:
        raise UrdfError(f'{what}: effort limit {effort:g} (give it one > 0: the plant '
                        'clamps its actuator to it)')
    if velocity <= 0.0:
        raise UrdfError(f'{what}: velocity limit {velocity:g} (give it one > 0: the planner '
                        'keeps within it)')
    lower, upper = _number(limit, 'lower', 0.0, what), _number(limit, 'upper', 0.0, what)
    if not lower < upper:
        raise UrdfError(f'{what}: empty range [{lower:g}, {upper:g}]')
    return JointSpec(name, kind, lower, upper, velocity, effort)


def _check_inertial(link: ET.Element, what: str) -> None:
    """Refuse a moving link without a rigid body's mass and inertia."""
    inertial = link.find('inertial')
    if inertial is None:
        raise UrdfError(f'{what}: no <inertial> (the dynamics need its mass and inertia)')
    mass_element, inertia_element = inertial.find('mass'), inertial.find('inertia')
    if mass_element is None or inertia_element is None:
        raise UrdfError(f'{what}: <inertial> needs <mass> and <inertia>')
    mass = _number(mass_element, 'value', None, what)
    if mass <= 0.0:
        raise UrdfError(f'{what}: mass {mass:g} (a moving link needs a mass > 0)')
    xx, xy, xz, yy, yz, zz = (_number(inertia_element, key, 0.0, what)
                              for key in _INERTIA_KEYS)
    principal = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
    if principal[0] <= 0.0:
        raise UrdfError(f'{what}: inertia not positive definite (principal moments '
                        f'{", ".join(f"{v:.3g}" for v in principal)})')
    if principal[0] + principal[1] < principal[2] * (1.0 - 1e-9):
        raise UrdfError(f'{what}: principal moments {", ".join(f"{v:.3g}" for v in principal)}'
                        ' break the triangle inequality (no rigid body has them)')


def _in_pinocchio_order(robot: ET.Element, source: str) -> list[str]:
    """
    Put the joint elements of `robot` in Pinocchio's order; return the moving joints' names.

    Pinocchio's URDF parser walks the tree depth first, a link's children in an order of its
    own (by name: the paper's biped, whose DESIGN.md order is right leg first, comes left leg
    first by this path); MuJoCo walks it taking children in document order. Written in
    Pinocchio's order, the reduced URDF gives both the same order, which is the order of
    `joint_states`, the plans and the commands, and of MuJoCo's ``qpos``, ``qvel`` and
    actuators.
    """
    try:
        model = pin.buildModelFromXML(ET.tostring(robot, encoding='unicode'))
    except (RuntimeError, ValueError) as err:
        raise UrdfError(f'{source}: Pinocchio cannot read it ({err})') from None
    walked = [frame.name for frame in model.frames
              if frame.type in (pin.FrameType.JOINT, pin.FrameType.FIXED_JOINT)]
    rank = {name: k for k, name in enumerate(walked)}
    joints = robot.findall('joint')
    for joint in joints:
        robot.remove(joint)
    for joint in sorted(joints, key=lambda j: rank.get(j.get('name'), len(rank))):
        robot.append(joint)
    return list(model.names[1:])
