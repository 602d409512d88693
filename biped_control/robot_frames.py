"""
The `/tf` and `/tf_static` of robot_state_publisher, from joint positions: live and in bags.

robot_state_publisher sends, for every joint state it receives, one TFMessage with the
transform of each moving joint (parent link -> child link, stamped like the joint state),
and once, on `/tf_static`, those of the fixed joints. :class:`RobotFrames` computes the same
transforms from the robot's own Pinocchio model (a joint's transform is its placement times
the rotation about its axis by q, which is what Pinocchio's forward kinematics composes) and
writes the TFMessage bytes directly: the CDR layout of one message is fixed by the frame
names, so a template serialised once with rosbags' CDR encoder is filled with the stamps and
the 7 numbers of each transform. The plant publishes these bytes live, one state at a time
written in place (:meth:`RobotFrames.tf_message`, a few microseconds, no message object);
the recorder derives them into a bag for a whole batch of states at once
(:meth:`RobotFrames.tf_messages`).

Link names are those of the URDF (:mod:`biped_control.urdf`): ``torso``, ``{joint}_link``,
``{leg}_toe`` and, on the floating base, ``{leg}_foot`` and ``{leg}_sole`` (fixed, on
`/tf_static`), each after ``frame_prefix`` as robot_state_publisher's parameter of that name
puts it (prefixed as is: ``r1/`` gives ``r1/torso``). The floating base's free joint is no
joint of robot_state_publisher's (the URDF has none): its transform ``world`` -> ``torso`` is
the torso's pose in `base_state`, sent on `/tf` as a message of its own with the base state's
stamp, as an odometry source broadcasts it. Pure: no rclpy.
"""

from __future__ import annotations

import sys
import xml.etree.ElementTree as ET
from typing import Sequence

import numpy as np
import pinocchio as pin
from rosbags.typesys import Stores, get_typestore

from biped_control.any_robot import UrdfError, UrdfRobot
from biped_control.any_robot.selection import selected_robot
from biped_control.config import RobotDescription
from biped_control.contracts.frames import TORSO_FRAME, WORLD_FRAME
from biped_control.model import build_model

TF_TYPE = 'tf2_msgs/msg/TFMessage'
ROOT_LINK = 'torso'
_TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
_STAMP_SENTINEL = 0x1BAD0000   # sec of transform i is this + i in the template
_ROTATION = slice(3, 7)        # the quaternion's columns among a transform's 7 numbers


def _quaternion_product(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton products of quaternions (..., 4) stored (x, y, z, w)."""
    ax, ay, az, aw = np.moveaxis(a, -1, 0)
    bx, by, bz, bw = np.moveaxis(b, -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def _xyzw(rotation: np.ndarray) -> np.ndarray:
    return np.asarray(pin.Quaternion(rotation).coeffs())   # Eigen order: x, y, z, w


def _body_links(model: pin.Model) -> dict[int, str]:
    """Return the link of each joint: its first body frame (a foot is a second one)."""
    links = {0: ROOT_LINK}
    for frame in model.frames:
        if frame.type == pin.FrameType.BODY:
            links.setdefault(frame.parentJoint, frame.name)
    return links


def _floats(element: ET.Element, key: str) -> np.ndarray:
    """Return the three numbers of a URDF attribute (``xyz``, ``rpy``); zeros if absent."""
    return np.array([float(v) for v in element.get(key, '0 0 0').split()])


def _placement_values(placement: pin.SE3) -> np.ndarray:
    """Return the 7 numbers of a transform: xyz [m], quaternion xyzw."""
    return np.concatenate([placement.translation, _xyzw(placement.rotation)])


class _Template:
    """
    A TFMessage with fixed frame names, serialised once; stamps and numbers in place.

    :meth:`fill` makes the messages of a batch of states; :meth:`write` rewrites one message
    kept for the purpose, for the state of the moment.
    """

    def __init__(self, pairs: Sequence[tuple[str, str]]) -> None:
        types = _TYPESTORE.types
        sentinels = 1e6 + np.arange(len(pairs) * 7, dtype=float).reshape(-1, 7) + 0.123456789
        transforms = []
        for i, (parent, child) in enumerate(pairs):
            t = sentinels[i]
            transforms.append(types['geometry_msgs/msg/TransformStamped'](
                header=types['std_msgs/msg/Header'](
                    stamp=types['builtin_interfaces/msg/Time'](sec=_STAMP_SENTINEL + i,
                                                               nanosec=0),
                    frame_id=parent),
                child_frame_id=child,
                transform=types['geometry_msgs/msg/Transform'](
                    translation=types['geometry_msgs/msg/Vector3'](x=t[0], y=t[1], z=t[2]),
                    rotation=types['geometry_msgs/msg/Quaternion'](x=t[3], y=t[4], z=t[5],
                                                                   w=t[6]))))
        data = bytes(_TYPESTORE.serialize_cdr(types[TF_TYPE](transforms=transforms), TF_TYPE))
        self.bytes = np.frombuffer(data, dtype=np.uint8)
        self.stamp_offsets = [self._find(data, np.array([_STAMP_SENTINEL + i, 0], '<i4'))
                              for i in range(len(pairs))]
        self.value_offsets = [self._find(data, sentinels[i]) for i in range(len(pairs))]
        self._set_up_in_place(data)

    @staticmethod
    def _find(data: bytes, values: np.ndarray) -> int:
        pattern = values.tobytes()
        offset = data.find(pattern)
        if offset < 0 or data.rfind(pattern) != offset:
            raise ValueError('TFMessage template: a sentinel is not found exactly once')
        return offset

    def _set_up_in_place(self, data: bytes) -> None:
        """
        Keep one copy of the message with int32 and float64 views on its stamps and numbers.

        CDR aligns each field to its size from the payload, which follows a 4-byte
        encapsulation header: 4 bytes of slack in front of the message put every float64
        on an 8-byte boundary of the storage, so the views index whole words.
        """
        if sys.byteorder != 'little':
            raise NotImplementedError('RobotFrames writes in place on little-endian hosts only')
        storage = np.zeros(-(-(len(data) + 4) // 8) * 8, dtype=np.uint8)
        storage[4:4 + len(data)] = self.bytes
        self._message = storage[4:4 + len(data)]
        self._words = storage.view(np.int32)
        self._doubles = storage.view(np.float64)
        offsets = np.array(self.value_offsets) + 4
        stamps = np.array(self.stamp_offsets) + 4
        if np.any(offsets % 8) or np.any(stamps % 4):
            raise ValueError('TFMessage template: a number is not aligned as CDR aligns it')
        #: Index (n_transforms, 7) of each transform's numbers in the float64 view.
        self.value_index = offsets[:, None] // 8 + np.arange(7)
        self._sec_index = stamps // 4
        self._nanosec_index = self._sec_index + 1

    def fill(self, stamps_ns: np.ndarray, values: np.ndarray) -> list[bytes]:
        """Return the messages for stamps (N,) [ns] and values (N, n_transforms, 7)."""
        n = len(stamps_ns)
        rows = np.tile(self.bytes, (n, 1))
        sec, nanosec = np.divmod(np.asarray(stamps_ns, dtype=np.int64), 1_000_000_000)
        stamp = np.stack([sec.astype('<i4').view('<u4'), nanosec.astype('<u4')], axis=1)
        stamp_bytes = np.ascontiguousarray(stamp).view(np.uint8).reshape(n, 8)
        value_bytes = np.ascontiguousarray(values, dtype='<f8').view(np.uint8).reshape(
            n, values.shape[1], 56)
        for i, (s, v) in enumerate(zip(self.stamp_offsets, self.value_offsets)):
            rows[:, s:s + 8] = stamp_bytes
            rows[:, v:v + 56] = value_bytes[:, i]
        return [row.tobytes() for row in rows]

    def write(self, stamp_ns: int, index: np.ndarray, values: np.ndarray) -> bytes:
        """
        Return the message of one state: every stamp `stamp_ns`, `values` at `index`.

        `index` is a part of :attr:`value_index` (the numbers that change); the others keep
        what the last write, or :meth:`write` with all of them, left there.
        """
        sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self._words[self._sec_index] = sec
        self._words[self._nanosec_index] = nanosec
        self._doubles[index] = values
        return self._message.tobytes()


class RobotFrames:
    """The transforms robot_state_publisher would send for a Pinocchio model's joints."""

    def __init__(self, model: pin.Model, frame_prefix: str = '') -> None:
        """
        Read each joint's links, placement and axis, and each fixed frame, off `model`.

        `frame_prefix` goes in front of every frame id, as robot_state_publisher's
        ``frame_prefix`` parameter puts it (``world`` included on the floating base).
        """
        links = _body_links(model)
        #: Whether joint 1 is a free flyer (the floating base): its transform comes from
        #: `base_state`, :meth:`base_tf_messages`.
        self.floating = model.njoints > 1 and model.joints[1].shortname() == 'JointModelFreeFlyer'
        first = 2 if self.floating else 1
        self.joint_names = tuple(model.names[first:])
        pairs, translations, rotations, axes = [], [], [], []
        for j in range(first, model.njoints):
            joint = model.joints[j].extract()
            if not hasattr(joint, 'axis'):
                raise ValueError(f'joint {model.names[j]}: only revolute joints are supported')
            placement = model.jointPlacements[j]
            pairs.append((links[model.parents[j]], links[j]))
            translations.append(placement.translation.copy())
            rotations.append(_xyzw(placement.rotation))
            axes.append(np.asarray(joint.axis, dtype=float))
        static_pairs, static_values = [], []
        for frame in model.frames:
            link = links[frame.parentJoint]
            if frame.type == pin.FrameType.OP_FRAME and frame.name.endswith('_toe'):
                static_pairs.append((link, frame.name))
                static_values.append(_placement_values(frame.placement))
            elif frame.type == pin.FrameType.BODY and frame.name != link:   # a foot
                static_pairs.append((link, frame.name))
                static_values.append(_placement_values(frame.placement))
            elif frame.type == pin.FrameType.OP_FRAME and frame.name.endswith('_sole'):
                # The URDF hangs the sole from its foot.
                foot = model.frames[model.getFrameId(frame.name[:-len('_sole')] + '_foot')]
                static_pairs.append((foot.name, frame.name))
                static_values.append(_placement_values(foot.placement.actInv(frame.placement)))
        self._set_up(pairs, translations, rotations, axes, static_pairs, static_values,
                     frame_prefix)

    @classmethod
    def of_urdf(cls, robot: UrdfRobot, frame_prefix: str = '') -> RobotFrames:
        """
        Return the frames of a robot read from its URDF, from its reduced URDF's joints.

        Each moving joint (revolute) gives parent link -> child link, its ``<origin>`` turned
        about its ``<axis>`` by q; each fixed joint (held ones too) its ``<origin>`` on
        `/tf_static`, as robot_state_publisher reads the same file. Raises UrdfError for a
        prismatic joint (its frame slides: not written yet; hold it, or ``publish_tf:
        false``).
        """
        frames = cls.__new__(cls)
        frames.floating = False
        frames.joint_names = robot.joint_names
        moving: dict[str, tuple] = {}
        static_pairs, static_values = [], []
        for joint in ET.fromstring(robot.urdf).findall('joint'):
            pair = (joint.find('parent').get('link'), joint.find('child').get('link'))
            origin = joint.find('origin')
            xyz = _floats(origin, 'xyz') if origin is not None else np.zeros(3)
            rpy = _floats(origin, 'rpy') if origin is not None else np.zeros(3)
            rotation = _xyzw(pin.rpy.rpyToMatrix(*rpy))
            if joint.get('type') == 'fixed':
                static_pairs.append(pair)
                static_values.append(np.concatenate([xyz, rotation]))
            elif joint.get('type') == 'revolute':
                axis = joint.find('axis')
                u = _floats(axis, 'xyz') if axis is not None else np.array([1.0, 0.0, 0.0])
                moving[joint.get('name')] = (pair, xyz, rotation, u / np.linalg.norm(u))
            else:
                raise UrdfError(f"{robot.source}: joint {joint.get('name')!r} is "
                                f"{joint.get('type')}: no /tf for it yet (hold it, or "
                                'publish_tf: false)')
        rows = [moving[name] for name in robot.joint_names]
        frames._set_up([r[0] for r in rows], [r[1] for r in rows], [r[2] for r in rows],
                       [r[3] for r in rows], static_pairs, static_values, frame_prefix)
        return frames

    @classmethod
    def of_description(cls, description: RobotDescription,
                       frame_prefix: str = '') -> RobotFrames:
        """Return the frames of the robot `description` runs: the biped's, or its URDF's."""
        robot = selected_robot(description)
        if robot is None:
            return cls(build_model(description), frame_prefix)
        return cls.of_urdf(robot, frame_prefix)

    def _set_up(self, pairs: list, translations: list, rotations: list, axes: list,
                static_pairs: list, static_values: list, frame_prefix: str) -> None:
        """Keep the moving joints' placements and axes and the fixed ones; make templates."""
        #: (parent link, child link) of each moving joint, in joint order, with the prefix.
        self.moving = _prefixed(pairs, frame_prefix)
        self._translations = np.array(translations)
        # A joint's rotation is its placement's quaternion a times the turn by q about its
        # axis u, a (sin(q/2) u, cos(q/2)) = sin(q/2) a (u, 0) + cos(q/2) a: two constant
        # quaternions per joint.
        self._turn_sin = _quaternion_product(np.array(rotations),
                                             np.pad(np.array(axes), ((0, 0), (0, 1))))
        self._turn_cos = np.array(rotations)
        #: (parent link, child link) of each fixed joint (the toes; the feet and soles).
        self.fixed = _prefixed(static_pairs, frame_prefix)
        self._static_values = np.array(static_values).reshape(-1, 7)
        self._moving = _Template(self.moving)
        self._static = _Template(self.fixed)
        self._base = (_Template(_prefixed([(WORLD_FRAME, TORSO_FRAME)], frame_prefix))
                      if self.floating else None)
        # The live messages: the translations never change, the rotations do.
        values = self.joint_values(np.zeros(len(self.joint_names)))[0]
        self._moving.write(0, self._moving.value_index, values)
        self._rotation_index = self._moving.value_index[:, _ROTATION]

    def joint_values(self, positions: np.ndarray) -> np.ndarray:
        """Return the transforms (N, n_joints, 7) (xyz [m], quaternion xyzw) for q (N, n)."""
        q = np.atleast_2d(np.asarray(positions, dtype=float))
        half = 0.5 * q[..., None]
        rotation = np.sin(half) * self._turn_sin + np.cos(half) * self._turn_cos
        translation = np.broadcast_to(self._translations, (*q.shape, 3))
        return np.concatenate([translation, rotation], axis=-1)

    def order(self, names: Sequence[str]) -> np.ndarray:
        """Return the columns of a JointState's `names` for the model's joints (or KeyError)."""
        missing = [name for name in self.joint_names if name not in names]
        if missing:
            raise KeyError(f'joint states lack {", ".join(missing)}')
        position = {name: i for i, name in enumerate(names)}
        return np.array([position[name] for name in self.joint_names])

    def tf_messages(self, stamps_ns: np.ndarray, positions: np.ndarray) -> list[bytes]:
        """Serialize one /tf TFMessage per state: stamps (N,) [ns], q (N, n) in model order."""
        return self._moving.fill(np.asarray(stamps_ns), self.joint_values(positions))

    def tf_message(self, stamp_ns: int, positions: np.ndarray) -> bytes:
        """
        Serialize the /tf TFMessage of one state, q (n,) in model order: the live path.

        The same message as :meth:`tf_messages` gives for that state, written in place into
        one kept message (only the rotations and the stamps change).
        """
        half = 0.5 * np.asarray(positions, dtype=float)[:, None]
        rotation = np.sin(half) * self._turn_sin + np.cos(half) * self._turn_cos
        return self._moving.write(stamp_ns, self._rotation_index, rotation)

    def base_tf_messages(self, stamps_ns: np.ndarray, q_base: np.ndarray) -> list[bytes]:
        """
        Serialize one /tf TFMessage ``world`` -> ``torso`` per base state (floating base).

        Stamps (N,) [ns]; `q_base` (N, 7): the torso's position [m] and quaternion (x, y, z,
        w) in the world, the pose of `base_state` (Pinocchio's free-flyer q[:7]).
        """
        values = np.asarray(q_base, dtype=float).reshape(-1, 1, 7)
        return self._base_template().fill(np.asarray(stamps_ns), values)

    def base_tf_message(self, stamp_ns: int, q_base: np.ndarray) -> bytes:
        """Serialize the /tf TFMessage ``world`` -> ``torso`` of one base state, in place."""
        template = self._base_template()
        return template.write(stamp_ns, template.value_index, np.asarray(q_base)[None])

    def _base_template(self) -> _Template:
        if self._base is None:
            raise ValueError('a fixed-base model has no world -> torso transform')
        return self._base

    def tf_static_message(self, stamp_ns: int) -> bytes:
        """Serialize the /tf_static TFMessage of the fixed joints, stamped `stamp_ns`."""
        return self._static.fill(np.array([stamp_ns]), self._static_values[None])[0]


def _prefixed(pairs: Sequence[tuple[str, str]], prefix: str) -> tuple[tuple[str, str], ...]:
    """Return (parent, child) pairs with `prefix` in front of both names."""
    return tuple((prefix + parent, prefix + child) for parent, child in pairs)


def string_message(text: str) -> bytes:
    """Serialize a std_msgs/String (the `robot_description` message)."""
    msg = _TYPESTORE.types['std_msgs/msg/String'](data=text)
    return bytes(_TYPESTORE.serialize_cdr(msg, 'std_msgs/msg/String'))
