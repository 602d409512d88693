"""
The `trajectory_planner` node on the floating base: the motion, not joint plans.

Started with ``base: floating``, the planner publishes the motion named by its `motion`
parameter for the whole-body controller (`motion_reference`) and the motion's start posture
(`joint_reference`); joint moves are refused, since they are not tasks of the whole-body
controller: `joint_goal` and `joint_trajectory` in the log, and every goal of the action
`~/follow_joint_trajectory` aborted with INVALID_GOAL and the reason, so that a
FollowJointTrajectory client learns why. The runner
(:func:`biped_control.ros.runner.run_node`) chooses this class.
"""

from __future__ import annotations

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from trajectory_msgs.msg import JointTrajectory

from biped_control.config import RobotDescription
from biped_control.contracts.topics import FOLLOW_JOINT_TRAJECTORY, MOTION_REFERENCE
from biped_control.floating.motions import Motion, MotionError, make_motion
from biped_control.process.throttle import LogThrottle
from biped_control.ros.floating.motion_plan import motion_message
from biped_control.ros.interface import (
    GOAL_QOS, JOINT_GOAL, JOINT_REFERENCE, JOINT_TRAJECTORY, PLAN_QOS, plan_message)
from biped_control.ros.sim_time import stamps_are_sim_time
from biped_control.ros.parameters import ParameterError, declare_node_config, declare_robot
from biped_control.ros.planner_node import NODE_NAME, SECTION
from biped_control.ros.trajectory_action import RefusingTrajectoryAction
from biped_control.trajectory import KnotTable


#: Motions of the issue that this leg cannot do, and why (docs/floating_base.md).
NOT_POSSIBLE = {
    name: 'not possible with this leg: it has no ankle roll, and with both soles flat the '
          'CoM stays 8.7 mm or more outside a sole, so the weight cannot go over one foot'
    for name in ('stand_on_one_foot', 'step_in_place')}
_REQUEST_LOG_PERIOD = 5.0      # s (wall), throttle of the refused requests' line


def floating_motion(name: str, description: RobotDescription) -> Motion:
    """Return the motion `name` of the floating base; ParameterError (one line) if none."""
    if name in NOT_POSSIBLE:
        raise ParameterError(f'motion: {name!r} is {NOT_POSSIBLE[name]}')
    try:
        return make_motion(name, description)
    except MotionError as err:
        raise ParameterError(f'motion: {err}') from None


class FloatingPlannerNode(Node):
    """
    Publish the floating base's motion for the whole-body controller, and its start posture.

    `motion_reference` carries the motion (:mod:`biped_control.ros.floating.motion_plan`), and
    `joint_reference` a one-knot plan of its start joints at t = 0, which the plant takes as
    its start posture (torso placed so that both soles stand on the ground). Both are
    latched and published once: the motion is fixed at start-up by the `motion` parameter.
    `joint_goal` and `joint_trajectory` requests and FollowJointTrajectory goals are refused
    in one throttled line: joint moves are not tasks of the whole-body controller.
    """

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        description = declare_robot(self)
        config = declare_node_config(self, SECTION)
        motion = floating_motion(config.motion, description)
        stamps_are_sim_time(self, "the motion's times are the stamps of the plant's "
                                  'joint_states')
        self._motion = motion.name
        self._throttled = LogThrottle(self.get_logger(), _REQUEST_LOG_PERIOD)
        self._posture_pub = self.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._motion_pub = self.create_publisher(Float64MultiArray, MOTION_REFERENCE, PLAN_QOS)
        self._goal_sub = self.create_subscription(
            JointState, JOINT_GOAL, lambda _msg: self._refuse(JOINT_GOAL), GOAL_QOS)
        self._trajectory_sub = self.create_subscription(
            JointTrajectory, JOINT_TRAJECTORY, lambda _msg: self._refuse(JOINT_TRAJECTORY),
            GOAL_QOS)
        self._action = RefusingTrajectoryAction(
            self, lambda: self._refuse(FOLLOW_JOINT_TRAJECTORY))
        joints = motion.start.q[7:]
        zeros = np.zeros((1, joints.size))
        self._posture_pub.publish(plan_message(KnotTable([0.0], joints[None, :], zeros, zeros)))
        self._motion_pub.publish(motion_message(motion))
        start = ', '.join(f'{value:g}' for value in np.degrees(joints[:5]).round(6))
        self.get_logger().info(
            f'published the motion {motion.name} on {self._motion_pub.topic_name} (t = 0 .. '
            f'{motion.duration:g} s) and its start posture ({start}) deg per leg on '
            f'{self._posture_pub.topic_name}')

    def _refuse(self, topic: str) -> str:
        """Log, throttled, that a request on `topic` is refused; return the reason."""
        reason = (f'on the floating base the whole-body controller runs the motion '
                  f'{self._motion}, not joint moves')
        self._throttled.error(f'refused {topic}: {reason}', key=topic)
        return reason
