"""
The robot the recorder adds to a bag: /robot_description, /tf_static and /tf from states.

The transforms robot_state_publisher would publish, derived from each recorded `joint_states`
(and, on the floating base, `base_state`) with :mod:`biped_control.robot_frames`, logged
with the state they come from: the plant publishes the same frames live, but a bag derives
them, so that its /tf has every recorded state's frames (the states are recorded from the
first one on; a live /tf, volatile like robot_state_publisher's, only from when the recorder
heard it), a bag holds only its own robot (/tf is global: two robots side by side share it),
and a bag of states from anywhere else (a replay, ``ros2 topic pub``) gets its frames too. A
topic named on the recorder's command line is recorded from the graph instead and not derived,
so a bag never has two writers of one frame.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Collection

from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime
from sensor_msgs.msg import JointState

from biped_control.config import RobotDescription
from biped_control.contracts.topics import BASE_STATE, TF, TF_STATIC
from biped_control.ros import interface as ros_interface

#: QoS robot_state_publisher offers on what the recorder derives from joint_states.
_ZERO = QosTime(sec=0, nsec=0)
_INFINITE = QosTime(sec=2147483647, nsec=4294967295)


def _derived_qos(depth: int, durability: QosDurability) -> list[Qos]:
    return [Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
                durability=durability, deadline=_INFINITE, lifespan=_INFINITE,
                liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=_INFINITE,
                avoid_ros_namespace_conventions=False)]


ROBOT_DESCRIPTION = 'robot_description'
_DERIVED = {TF: ('tf2_msgs/msg/TFMessage', _derived_qos(100, QosDurability.VOLATILE)),
            TF_STATIC: ('tf2_msgs/msg/TFMessage', _derived_qos(1, QosDurability.TRANSIENT_LOCAL)),
            ROBOT_DESCRIPTION: ('std_msgs/msg/String',
                                _derived_qos(1, QosDurability.TRANSIENT_LOCAL))}


class RobotInBag:
    """Turns batches of recorded joint states into /tf (and once /tf_static, the URDF)."""

    def __init__(self, node: Node, description: RobotDescription,
                 recorded: Collection[str]) -> None:
        """
        Derive, of /tf, /tf_static and `robot_description`, those not in `recorded`.

        `recorded`: the resolved names of the topics recorded from the graph. A
        `description` that names a ``robot_description_topic`` gets its URDF from there
        first, as the nodes do (:func:`biped_control.ros.robot_topic.wait_for_urdf`).
        """
        from biped_control.any_robot.selection import described, robot_urdf
        from biped_control.robot_frames import RobotFrames, string_message
        from biped_control.ros.robot_topic import wait_for_urdf

        if description.robot_description_topic and not description.robot_description:
            text, _ = wait_for_urdf(node, description.robot_description_topic)
            given = dataclasses.replace(description, robot_description=text)
            description = described(given, joint_names_given=False)

        self.frames = RobotFrames.of_description(description)
        self.urdf = string_message(robot_urdf(description))
        self.description_topic = node.resolve_topic_name(ROBOT_DESCRIPTION)
        #: The floating base's `base_state` topic, whose poses give world -> torso (else None).
        self.base_topic = (node.resolve_topic_name(BASE_STATE) if self.frames.floating
                           else None)
        #: The derived topics (resolved names) and their types and offered QoS.
        self._derived = {name: _DERIVED[key] for key, name in (
            (TF, TF), (TF_STATIC, TF_STATIC), (ROBOT_DESCRIPTION, self.description_topic))
            if name not in recorded}
        self._columns: dict[tuple[str, ...], Any] = {}
        self._started = False
        self._logger = node.get_logger()

    def topics(self) -> list[tuple[str, str, list[Qos]]]:
        """(name, type, offered QoS) of the derived topics."""
        return [(name, *typed) for name, typed in self._derived.items()]

    def derive(self, batch: list[tuple[str, int, int, bytes]]
               ) -> list[tuple[str, int, int, bytes]]:
        """Derive the /tf (etc.) messages of a batch of joint states, logged with each state."""
        import numpy as np

        times, stamps_ns, rows = [], [], []
        for _, received, published, data in batch:
            msg = deserialize_message(data, JointState)
            names = tuple(msg.name)
            columns = self._columns.get(names)
            if columns is None:
                try:
                    columns = self._columns[names] = self.frames.order(names)
                except KeyError as err:
                    self._logger.warn(f'no /tf for joint states: {err.args[0]}',
                                      throttle_duration_sec=5.0)
                    continue
            if len(msg.position) != len(names):
                continue
            times.append((received, published))
            stamps_ns.append(msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec)
            rows.append(np.asarray(msg.position)[columns])
        if not rows:
            return []
        out = []
        if not self._started:
            self._started = True
            received, published = times[0]
            if TF_STATIC in self._derived:
                out.append((TF_STATIC, received, published,
                            self.frames.tf_static_message(stamps_ns[0])))
            if self.description_topic in self._derived:
                out.append((self.description_topic, received, published, self.urdf))
        if TF in self._derived:
            messages = self.frames.tf_messages(np.array(stamps_ns), np.array(rows))
            out.extend((TF, r, p, data) for (r, p), data in zip(times, messages))
        return out

    def derive_base(self, batch: list[tuple[str, int, int, bytes]]
                    ) -> list[tuple[str, int, int, bytes]]:
        """Derive the /tf world -> torso of a batch of base states, logged with each state."""
        import numpy as np
        from nav_msgs.msg import Odometry

        from biped_control.ros.floating.messages import base_state_arrays

        if TF not in self._derived:
            return []
        times, stamps_ns, poses = [], [], []
        for _, received, published, data in batch:
            try:
                stamp, q_base, _ = base_state_arrays(deserialize_message(data, Odometry))
            except ros_interface.MessageError as err:
                self._logger.warn(f'no /tf for base state: {err}', throttle_duration_sec=5.0)
                continue
            times.append((received, published))
            stamps_ns.append(stamp)
            poses.append(q_base)
        if not poses:
            return []
        messages = self.frames.base_tf_messages(np.array(stamps_ns), np.array(poses))
        return [(TF, r, p, data) for (r, p), data in zip(times, messages)]
