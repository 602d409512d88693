"""
The pipeline's ROS 2 interface: topic names, types, QoS profiles and message layouts.

One place for the contract of DESIGN.md §2, shared by every node and tool. The message
layouts and their conversions to numpy arrays are :mod:`biped_control.ros.messages` (free of
rclpy) and re-exported here, so nodes stay thin. This module imports message packages and
`rclpy.qos` but creates no node.

QoS (Fast DDS semantics): RELIABLE + KEEP_LAST(N) drops the oldest sample when a reader
falls N behind, and a reader's N is shared by every writer of its topic, so the loop's own
readers are KEEP_ALL (a writer flooding the topic cannot push the peer's message out) and
its writers keep a history that one message in flight per step cannot outrun; the plan is
RELIABLE + TRANSIENT_LOCAL so a late controller still gets it.
The per-step streams are VOLATILE, as ROS users expect of `joint_states`: a reader that joins
gets the states from then on (``ros2 topic echo --once`` prints the current one), never a
history. Their writers' deep history only holds samples a slow reliable reader has not
acknowledged yet. A recorder's bag still starts at the first step because the plant starts
stepping only once every reader of its streams is matched, the recorder it is told to wait
for (``recorder``, set by the launchers when they record) among them
(:class:`biped_control.ros.reader_wait.ReaderWait`).
"""

from __future__ import annotations

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)

from biped_control.ros.messages import (  # noqa: F401 - re-exported: the interface in one place
    JOINT_LABEL, KNOT_LABEL, ROW_LABEL, TERM_LABEL, MessageError, effort_command,
    effort_values, joint_state, joint_state_arrays, ns_from_time, plan_message, plan_table,
    seconds_to_ns, time_from_ns, torque_terms_array, torque_terms_message)
from biped_control.contracts.topics import (  # noqa: F401 - re-exported, as above
    ACTION_FEEDBACK, ACTION_STATUS, ACTION_TOPICS, BASE_STATE, CLOCK, DESIRED_JOINT_STATES,
    DIAGNOSTICS, DIAGNOSTICS_TYPE, EFFORT_COMMANDS, FOOT_WRENCHES, IMU, JOINT_GOAL,
    JOINT_REFERENCE, JOINT_STATES, JOINT_TRAJECTORY, MOTION_REFERENCE, PIPELINE_TOPICS, PUSH,
    ROBOT_DESCRIPTION, SUPPORT_POLYGON, TORQUE_TERMS, ZMP)

# -- QoS ------------------------------------------------------------------------------------
#: History of the per-step writers [samples]: what a reliable reader may fall behind before
#: the oldest unacknowledged sample is dropped for it (~1.5 s of the fastest lockstep loop).
LOOP_HISTORY = 5000

#: Liveliness lease of the lockstep peers [s]. Each peer offers it on a writer of a quiet
#: topic of its own (`<its per-step writer's topic>/lockstep_liveliness`, so that killing a
#: foreign writer cannot be taken for the peer's death: rmw reports how many writers are
#: alive, not which) and asks for it on a reader of its peer's; nothing is ever published
#: there. Fast DDS renews the lease by itself while the process lives (its writer liveliness
#: protocol, per participant) and checks it at the reader's lease, so a killed plant or
#: controller is reported not alive to its peer at most one lease after its death, where its
#: endpoints would otherwise stay matched until its participant's lease (20 s) ends
#: (:class:`~biped_control.ros.peer_match.PeerMatch`). On a quiet topic the lease costs nothing
#: per step: a reader asking for a lease on the per-step topics would renew it on every
#: sample, which costs the lockstep loop a large share of its rate (bench/RESULTS.md).
LIVELINESS_LEASE = 0.75
_LEASE = Duration(seconds=LIVELINESS_LEASE)
LIVELINESS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE,
                            liveliness=LivelinessPolicy.AUTOMATIC,
                            liveliness_lease_duration=_LEASE)
#: Readers of the per-step topics (the loop's own nodes). KEEP_ALL: a reader's KEEP_LAST
#: depth is shared by every writer of a topic, so a foreign writer flooding `effort_commands`
#: would push the controller's one command out of the plant's queue while the plant waits
#: for the CPU, and lockstep would hold for good; a KEEP_ALL reader refuses what it has no
#: room for, and the reliable writer sends it again (the peer's writers keep a deep
#: KEEP_LAST history, so they never block on it).
LOOP_QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)
#: Writers of the per-step topics: volatile, the ROS convention for streams.
LOOP_PUB_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=LOOP_HISTORY,
                          reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
PLAN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: `robot_description`: reliable + transient-local with depth 1, as robot_state_publisher
#: publishes it, so that RViz, Foxglove or a recorder started later still get the URDF.
ROBOT_DESCRIPTION_QOS = PLAN_QOS
#: /clock writer: like the per-step topics; rclpy's best-effort volatile time-source reader
#: is compatible with it.
CLOCK_QOS = LOOP_PUB_QOS
#: Requests to the planner (`joint_goal`, `joint_trajectory`): reliable and volatile, which
#: `ros2 topic pub` and JointTrajectoryController's clients both match.
GOAL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)

#: A push on the floating torso (`push`): reliable and volatile, as `ros2 topic pub` sends.
PUSH_QOS = GOAL_QOS
#: The planner action's topics as rcl_action publishes them: the feedback reliable and
#: volatile (depth 10), the goals' statuses reliable and transient-local (depth 1).
ACTION_FEEDBACK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                 reliability=ReliabilityPolicy.RELIABLE,
                                 durability=DurabilityPolicy.VOLATILE)
ACTION_STATUS_QOS = PLAN_QOS
#: The floating plant's per-step topics, published with every joint_states.
FLOATING_PLANT_TOPICS = (BASE_STATE, IMU, *FOOT_WRENCHES)
#: The whole-body controller's per-step topics besides the fixed base's, one per state.
FLOATING_CONTROLLER_TOPICS = (ZMP, SUPPORT_POLYGON)

#: The per-step streams (volatile: a reader gets the messages from the moment it matched).
STREAM_TOPICS = frozenset({CLOCK, JOINT_STATES, DESIRED_JOINT_STATES, EFFORT_COMMANDS,
                           TORQUE_TERMS, *FLOATING_PLANT_TOPICS, *FLOATING_CONTROLLER_TOPICS})

#: QoS each topic is published with (recorders and echo tools subscribe compatibly).
TOPIC_QOS: dict[str, QoSProfile] = {
    CLOCK: CLOCK_QOS, JOINT_STATES: LOOP_PUB_QOS, JOINT_REFERENCE: PLAN_QOS,
    DESIRED_JOINT_STATES: LOOP_PUB_QOS, EFFORT_COMMANDS: LOOP_PUB_QOS,
    TORQUE_TERMS: LOOP_PUB_QOS,
    JOINT_GOAL: GOAL_QOS, JOINT_TRAJECTORY: GOAL_QOS,
    **{topic: LOOP_PUB_QOS for topic in FLOATING_PLANT_TOPICS}, PUSH: PUSH_QOS,
    **{topic: LOOP_PUB_QOS for topic in FLOATING_CONTROLLER_TOPICS},
    MOTION_REFERENCE: PLAN_QOS,
    DIAGNOSTICS: PLAN_QOS,
    ACTION_FEEDBACK: ACTION_FEEDBACK_QOS, ACTION_STATUS: ACTION_STATUS_QOS,
}
