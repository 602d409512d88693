"""
The pipeline's topic names and types (DESIGN.md section 2), without any ROS import.

Relative names, so that namespaces and remapping apply. Pure, so that bag readers and
reports use the same names without rclpy; :mod:`biped_control.ros.interface` adds the QoS
profiles and message conversions.
"""

#: The plant's sim time (rosgraph_msgs/Clock). Relative like the rest: `/clock`, which
#: rclpy's time source follows, in the root namespace; `/<ns>/clock` for a plant in a
#: namespace, so that plants side by side do not interleave one global clock (remap one of
#: them, ``-r clock:=/clock``, for a tool that needs a global one).
CLOCK = 'clock'
JOINT_STATES = 'joint_states'
JOINT_REFERENCE = 'joint_reference'
JOINT_GOAL = 'joint_goal'
#: trajectory_msgs/JointTrajectory, the topic interface of ros2_control's
#: JointTrajectoryController.
JOINT_TRAJECTORY = 'joint_trajectory'
#: control_msgs/action/FollowJointTrajectory, the planner's action under its node's name
#: (`/<ns>/trajectory_planner/follow_joint_trajectory`), as JointTrajectoryController's.
FOLLOW_JOINT_TRAJECTORY = '~/follow_joint_trajectory'
#: The topics of that action (hidden: `ros2 topic list --include-hidden-topics`), relative to
#: the namespace, under the planner's node name: every goal's feedback with the goal's id,
#: and the goals' statuses (transient-local, depth 1, as rcl_action publishes them).
ACTION_FEEDBACK = 'trajectory_planner/follow_joint_trajectory/_action/feedback'
ACTION_STATUS = 'trajectory_planner/follow_joint_trajectory/_action/status'
ACTION_TOPICS: dict[str, str] = {
    ACTION_FEEDBACK: 'control_msgs/action/FollowJointTrajectory_FeedbackMessage',
    ACTION_STATUS: 'action_msgs/msg/GoalStatusArray',
}
DESIRED_JOINT_STATES = 'desired_joint_states'
EFFORT_COMMANDS = 'effort_commands'
TORQUE_TERMS = 'torque_terms'
#: std_msgs/String, the URDF (latched), the topic of robot_state_publisher.
ROBOT_DESCRIPTION = 'robot_description'
#: tf2_msgs/TFMessage, the links' frames: every state's on `/tf`, the fixed ones once on
#: `/tf_static` (latched). Absolute, as tf2 and robot_state_publisher have them: the frames of
#: every robot of a graph share one tree, kept apart by a frame prefix, not by a namespace.
TF = '/tf'
TF_STATIC = '/tf_static'
#: Floating base only (``base: floating``), published by the plant with every `joint_states`,
#: before it and with its stamp. `base_state`: the sim ground truth of the torso
#: (nav_msgs/Odometry, frame `world`, child frame `torso`: the pose of the torso frame in the
#: world, the twist in the torso frame as REP 105 has it, i.e. Pinocchio's free-flyer
#: velocity v[0:6]). `imu`: what an IMU at the torso frame would measure (sensor_msgs/Imu,
#: frame `torso`: orientation, angular velocity, specific force). `<leg>_foot_wrench`: the
#: contact wrench the ground exerts on that foot over the step that led to this state
#: (geometry_msgs/WrenchStamped, frame `world`: force in world axes, moment about the world
#: origin, so that the ZMP of any set of feet is their summed wrench's, (-M_y, M_x) / F_z on
#: the ground z = 0, with no kinematics).
BASE_STATE = 'base_state'
IMU = 'imu'
FOOT_WRENCHES = ('right_foot_wrench', 'left_foot_wrench')   # per leg, in LEGS order
#: geometry_msgs/WrenchStamped, input: a push on the torso (interactive use).
PUSH = 'push'
#: The whole-body controller's ZMP (geometry_msgs/PointStamped: of the state's measured
#: foot wrenches) and support polygon (geometry_msgs/PolygonStamped: the convex hull of the
#: soles in contact), both in `world`, one each per answered state, with its stamp.
ZMP = 'zmp'
SUPPORT_POLYGON = 'support_polygon'
#: The planner's motion for the whole-body controller (std_msgs/Float64MultiArray, latched
#: like `joint_reference`).
MOTION_REFERENCE = 'motion_reference'
#: The last name of the lockstep peers' liveliness topics: each side holds a lease on
#: `<its per-step writer's topic>/lockstep_liveliness` and reads its peer's; nothing is
#: published there (:func:`biped_control.ros.peer_match.liveliness_topic`).
LIVELINESS = 'lockstep_liveliness'
#: The last name of the lockstep peers' claim topics (std_msgs/String, latched): each side
#: says on `<its per-step writer's topic>/lockstep_peer` which peer it chose (the plant: the
#: controller it obeys; the controller: the plant it answers), as "<participant> <node>", or
#: "" for none, and reads its peer's (:class:`biped_control.ros.peer_match.PeerMatch`).
CLAIM = 'lockstep_peer'
#: The plant's outages (diagnostic_msgs/DiagnosticArray, latched, the topic
#: diagnostic_updater publishes on, relative like the rest): one status named after the
#: plant node, its level and message the loop's condition (lockstep, holding, passive,
#: waiting), its values the counts of the run summary's outage line; published when they
#: change (at most once a second) and when the run ends.
DIAGNOSTICS = 'diagnostics'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
#: The plant's copy of its newest state for live viewers: `view/joint_states` (and on the
#: floating base `view/base_state`), the same messages as the loop's, at most `view_rate`
#: a second of wall time and only while a viewer reads them (best effort, depth 1), so that a
#: viewer never receives every step (:class:`biped_control.ros.view_copy.ViewCopy`).
VIEW_PREFIX = 'view/'
VIEW_JOINT_STATES = VIEW_PREFIX + JOINT_STATES
VIEW_BASE_STATE = VIEW_PREFIX + BASE_STATE
#: The floating base's marks for viewers, with the same copy: each foot's wrench
#: (`view/<leg>_foot_wrench`, the loop's messages) and `view/push_acting`, the push on the
#: torso in the step that led to the state (geometry_msgs/WrenchStamped, frame `world`, the
#: force [N]; zero while none acts), whether scheduled or sent on `push`.
PUSH_ACTING = 'push_acting'
VIEW_PUSH_ACTING = VIEW_PREFIX + PUSH_ACTING

#: Row labels of `torque_terms` (4 x 10): the computed-torque law's split of the applied torque,
#: tau = M(q) v + h(q, qd) + G(q), and the total.
TERM_NAMES = ('inertial', 'coriolis_centrifugal', 'gravity', 'total')
#: Row labels of `torque_terms` on the floating base (5 x 10): the whole-body controller's
#: split tau = M_j a + h_j - J_f,j^T f into M_j a, h_j less gravity, gravity, the contact
#: forces' -J_f,j^T f, and the total applied (clipped at the effort limit, which the first
#: four rows, summed, are not).
FLOATING_TERM_NAMES = ('inertial', 'coriolis_centrifugal', 'gravity', 'contact', 'total')

#: Every pipeline topic and its type, as `ros2 topic list -t` would print them.
PIPELINE_TOPICS: dict[str, str] = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
    JOINT_REFERENCE: 'std_msgs/msg/Float64MultiArray',
    DESIRED_JOINT_STATES: 'sensor_msgs/msg/JointState',
    EFFORT_COMMANDS: 'std_msgs/msg/Float64MultiArray',
    TORQUE_TERMS: 'std_msgs/msg/Float64MultiArray',
}

#: The floating base's topics besides PIPELINE_TOPICS, and their types.
FLOATING_TOPICS: dict[str, str] = {
    BASE_STATE: 'nav_msgs/msg/Odometry',
    IMU: 'sensor_msgs/msg/Imu',
    **{name: 'geometry_msgs/msg/WrenchStamped' for name in FOOT_WRENCHES},
    ZMP: 'geometry_msgs/msg/PointStamped',
    SUPPORT_POLYGON: 'geometry_msgs/msg/PolygonStamped',
    MOTION_REFERENCE: 'std_msgs/msg/Float64MultiArray',
}
