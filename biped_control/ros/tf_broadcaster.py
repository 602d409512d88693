"""
The plant's live frames: `/tf` with every state and `/tf_static` once, as robot_state_publisher.

:class:`TfBroadcaster` publishes what robot_state_publisher would publish from the plant's
`joint_states` (:mod:`biped_control.robot_frames`: the URDF's link names after
``frame_prefix``, the model's forward kinematics; a robot from its URDF: that file's links
and joints), but from the plant itself, with the state:
one TFMessage per state with that state's stamp, published as CDR bytes written in place (no
message object per state), and the fixed joints once on `/tf_static`, transient-local so that
a late RViz gets them. On the floating base the plant adds ``world`` -> ``torso``, the torso's
pose of `base_state`, as a TFMessage of its own (:meth:`TfBroadcaster.publish_base`).

The topics are absolute (``/tf``, ``/tf_static``) like tf2's and robot_state_publisher's: a
node in a namespace still publishes the one tree of the graph, so two robots side by side set
``frame_prefix`` (``r1/``, ``r2/``) instead. The QoS are tf2_ros's broadcasters': reliable,
volatile, depth 100 on `/tf`; reliable, transient-local, depth 1 on `/tf_static`. With
``publish_tf: false`` nothing is published (for a robot_state_publisher of one's own).
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from tf2_msgs.msg import TFMessage

from biped_control.config import PlantConfig, RobotDescription
from biped_control.contracts.topics import TF, TF_STATIC
from biped_control.robot_frames import RobotFrames

#: tf2_ros::DynamicBroadcasterQoS.
TF_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
#: tf2_ros::StaticBroadcasterQoS.
TF_STATIC_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.TRANSIENT_LOCAL)


class TfBroadcaster:
    """Publishes the frames of each state of a plant on /tf, the fixed ones on /tf_static."""

    def __init__(self, node: Node, description: RobotDescription, config: PlantConfig) -> None:
        """Create the publishers and publish /tf_static (stamp 0), unless publish_tf is off."""
        self.enabled = config.publish_tf
        if not self.enabled:
            return
        self._frames = frames = RobotFrames.of_description(description, config.frame_prefix)
        order = frames.order(description.joint_names)
        #: The plant's joint order as the model's (None: the same).
        self._columns = None if np.array_equal(order, np.arange(len(order))) else order
        self._tf = node.create_publisher(TFMessage, TF, TF_QOS)
        self._static = node.create_publisher(TFMessage, TF_STATIC, TF_STATIC_QOS)
        self._static.publish(frames.tf_static_message(0))

    def publish(self, stamp_ns: int, q: np.ndarray) -> None:
        """Publish the moving joints' frames of the state at `stamp_ns` [ns], q in plant order."""
        if self.enabled:
            positions = q if self._columns is None else q[self._columns]
            self._tf.publish(self._frames.tf_message(stamp_ns, positions))

    def publish_base(self, stamp_ns: int, q_base: np.ndarray) -> None:
        """Publish ``world`` -> ``torso`` of the floating base: pose (7,), xyz, quaternion xyzw."""
        if self.enabled:
            self._tf.publish(self._frames.base_tf_message(stamp_ns, q_base))
