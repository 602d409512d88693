"""
A minimal `control_msgs/FollowJointTrajectory` action server, run by `run_node`.

`python trajectory_action_server.py ACTION`: every goal is accepted; executing it publishes
one feedback (the trajectory's last point as `desired`) and succeeds with an `error_string`
that names the joints and counts the points, so the client can tell that the server read its
goal. Nothing moves: the point is the wire format and the action protocol, not control.
"""

import sys

from control_msgs.action import FollowJointTrajectory
from rclpy.action import ActionServer
from rclpy.action.server import ServerGoalHandle
from rclpy.node import Node

from biped_control.ros.runner import run_node


class TrajectoryActionServer(Node):
    """Serves FollowJointTrajectory on ACTION: one feedback, then success."""

    def __init__(self, action: str) -> None:
        """Create the action server."""
        super().__init__('trajectory_action_server')
        self._server = ActionServer(self, FollowJointTrajectory, action, self._execute)

    def _execute(self, goal_handle: ServerGoalHandle) -> FollowJointTrajectory.Result:
        trajectory = goal_handle.request.trajectory
        feedback = FollowJointTrajectory.Feedback(joint_names=trajectory.joint_names)
        feedback.header.stamp = self.get_clock().now().to_msg()
        if trajectory.points:
            feedback.desired = trajectory.points[-1]
        goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        return FollowJointTrajectory.Result(
            error_code=FollowJointTrajectory.Result.SUCCESSFUL,
            error_string=f'{",".join(trajectory.joint_names)}: {len(trajectory.points)} points')


if __name__ == '__main__':
    action = sys.argv[1]
    sys.exit(run_node(lambda: TrajectoryActionServer(action), 'trajectory_action_server',
                      sys.argv[:1]))
