"""
The pipeline's topic names and types (DESIGN.md section 2), without any ROS import.

Relative names, so that namespaces and remapping apply. Pure, so that bag readers and
reports use the same names without rclpy; :mod:`biped_control.ros_interface` adds the QoS
profiles and message conversions.
"""

CLOCK = '/clock'
JOINT_STATES = 'joint_states'
JOINT_REFERENCE = 'joint_reference'
JOINT_GOAL = 'joint_goal'
DESIRED_JOINT_STATES = 'desired_joint_states'
EFFORT_COMMANDS = 'effort_commands'
TORQUE_TERMS = 'torque_terms'

#: Every pipeline topic and its type, as `ros2 topic list -t` would print them.
PIPELINE_TOPICS: dict[str, str] = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    JOINT_REFERENCE: 'std_msgs/msg/Float64MultiArray',
    DESIRED_JOINT_STATES: 'sensor_msgs/msg/JointState',
    EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    TORQUE_TERMS: 'std_msgs/msg/Float64MultiArray',
}
