"""
The per-state work of `computed_torque_controller` on the floating base, free of rclpy.

A floating state is four messages of one stamp, which the plant publishes at every step:
`base_state` (nav_msgs/Odometry), the two `<leg>_foot_wrench` (geometry_msgs/WrenchStamped)
and, last, `joint_states`. DDS does not order topics, so :class:`StampMatcher` keeps what
came per stamp until a stamp has all four. :class:`WholeBodyStep` then turns them into
Pinocchio's (q, v) (:mod:`biped_control.floating.free_joint` conventions: the Odometry twist, in
the torso frame, is v[0:6]), runs :meth:`biped_control.floating.wholebody.WholeBodyController.step`
for the motion's reference at the stamp and fills the messages the node publishes, in this
order: `effort_commands` (the ten torques, as on the fixed base), `torque_terms` (5 x 10,
rows :data:`~biped_control.contracts.topics.FLOATING_TERM_NAMES`), `zmp` (of the state's measured
foot wrenches) and `support_polygon` (the full soles of the feet in contact, from the
controller's model at the state), all stamped with the state's stamp in frame `world`.
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.config import RobotDescription
from biped_control.floating.contact import MIN_NORMAL_FORCE, centre_of_pressure, support_polygon
from biped_control.contracts.frames import WORLD_FRAME
from biped_control.ros.floating.messages import base_state_arrays, wrench_arrays
from biped_control.ros.messages import (
    effort_command, joint_state_arrays, ns_from_time, time_from_ns, torque_terms_message)
from biped_control.contracts.topics import BASE_STATE, FOOT_WRENCHES
from biped_control.structure import biped_structure, foot_structure
from biped_control.floating.wholebody import (
    FootReference, StepReport, TaskReference, WholeBodyController, WholeBodySettings)

#: The messages that come with each joint state, by topic.
SIDE_TOPICS = (BASE_STATE, *FOOT_WRENCHES)


class StampMatcher:
    """
    Collect the messages of several topics by stamp until one stamp has them all.

    Stamps older than the last one completed are dropped (a state answered or given up is
    never answered again); newer ones wait for their turn.
    """

    def __init__(self, topics: tuple[str, ...]) -> None:
        """Match the messages of `topics`."""
        self.topics = tuple(topics)
        self._pending: dict[int, dict[str, Any]] = {}
        self._done = -1     # ns, the last stamp taken

    def add(self, topic: str, stamp_ns: int, message: Any) -> None:
        """Keep `message` of `topic` for `stamp_ns` (a later one of the same key replaces it)."""
        if stamp_ns > self._done:
            self._pending.setdefault(stamp_ns, {})[topic] = message

    def missing(self, stamp_ns: int) -> list[str]:
        """Return the topics that have no message for `stamp_ns` yet, in `topics` order."""
        have = self._pending.get(stamp_ns, {})
        return [topic for topic in self.topics if topic not in have]

    def take(self, stamp_ns: int) -> dict[str, Any]:
        """Return (and forget) what came for `stamp_ns`; forget every older stamp too."""
        found = self._pending.pop(stamp_ns, {})
        self._done = stamp_ns
        self._pending = {stamp: got for stamp, got in self._pending.items() if stamp > stamp_ns}
        return found

    def reset(self) -> None:
        """Forget everything (the plant started again: its stamps begin anew)."""
        self._pending.clear()
        self._done = -1


def stamp_ns(message: Any) -> int:
    """Return the header stamp [ns] of a stamped message."""
    return ns_from_time(message.header.stamp)


def floating_state(odometry: Odometry, q_joints: np.ndarray, v_joints: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return Pinocchio's (q (17,), v (16,)) of a `base_state` and the joints' (10,) each.

    The Odometry's pose is q[:7] and its twist v[:6]
    (:func:`~biped_control.ros.floating.messages.base_state_arrays`, which raises
    MessageError on a wrong frame or a value that is not finite).
    """
    _, q_base, v_base = base_state_arrays(odometry)
    return np.concatenate((q_base, q_joints)), np.concatenate((v_base, v_joints))


def measured_zmp(wrenches: np.ndarray) -> np.ndarray:
    """
    Return the ZMP (3,) [m] on z = 0 of foot wrenches (n, 6): force, moment about the origin.

    The CoP of their sum, ``(-M_y, M_x, 0) / F_z`` (world axes); NaN where they carry no
    weight.
    """
    total = np.asarray(wrenches, dtype=float).sum(axis=0)
    if not total[2] > MIN_NORMAL_FORCE:
        return np.full(3, np.nan)
    return centre_of_pressure(total[:3], total[3:], np.zeros(3))


def hold_reference(controller: WholeBodyController, q: np.ndarray) -> TaskReference:
    """
    Return the reference that holds the state q where it is: its CoM, soles and posture.

    Without a motion the controller keeps the robot standing as it found it, the torso
    upright (every motion's), both feet on the ground.
    """
    model = controller.model
    data = model.createData()
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q).copy()
    feet = tuple(FootReference(position=data.oMf[frame].translation.copy(),
                               rotation=data.oMf[frame].rotation.copy())
                 for frame in controller.soles)
    zeros = np.zeros(3)
    return TaskReference(com=com, com_velocity=zeros, com_acceleration=zeros,
                         torso_rotation=np.eye(3), torso_height=float(q[2]),
                         contact=(True, True), feet=feet, posture=np.array(q[7:]))


@dataclasses.dataclass(frozen=True)
class FloatingAnswer:
    """What the node publishes for one state, in this order, and the controller's report."""

    effort: Float64MultiArray
    terms: Float64MultiArray
    zmp: PointStamped
    polygon: PolygonStamped
    report: StepReport


class WholeBodyStep:
    """The whole-body controller, the motion's reference, and the messages of one state."""

    def __init__(self, description: RobotDescription,
                 settings: WholeBodySettings | None = None) -> None:
        """Build the controller of `description` (floating) and its sole geometry."""
        self._description = description
        self._settings = settings
        self.controller = WholeBodyController(description, settings)
        self._names = tuple(description.joint_names)
        #: Full sole corners (4, 3) per leg in its sole frame.
        self._corners = [foot_structure(description, leg).sole_corners
                         for leg in biped_structure(description)]
        #: Task reference at a time [s]; None: hold the first state (see :meth:`answer`).
        self.reference: Callable[[float], TaskReference] | None = None

    def restart(self) -> None:
        """Start afresh (a new plant): a new controller, whose QPs have no history."""
        self.controller = WholeBodyController(self._description, self._settings)

    def answer(self, joints: JointState, side: dict[str, Any]) -> FloatingAnswer:
        """
        Answer the state of `joints` and its `side` messages (by topic, SIDE_TOPICS).

        Without a reference the first state answered is held (:func:`hold_reference`); the
        command names the state it answers by its stamp
        (:func:`~biped_control.ros.messages.answer_label`). Raises MessageError for a state
        that cannot be read.
        """
        stamp, q_joints, v_joints = joint_state_arrays(joints, self._names)
        q, v = floating_state(side[BASE_STATE], q_joints, v_joints)
        if self.reference is None:
            held = hold_reference(self.controller, q)
            self.reference = lambda _t: held
        t = stamp / 1e9
        task = self.reference(t)
        report = self.controller.step(t, q, v, task)
        # The controller's step left the state's terms and frame placements in its data
        # (computeAllTerms, updateFramePlacements): no second pass over the model per state.
        data = self.controller.data
        gravity = data.g[6:].copy()
        # Rows FLOATING_TERM_NAMES.
        terms = np.stack((report.inertial, report.nonlinear - gravity, gravity, report.contact,
                          report.tau))
        header_stamp = time_from_ns(stamp)
        zmp = PointStamped()
        zmp.header.stamp, zmp.header.frame_id = header_stamp, WORLD_FRAME
        zmp.point.x, zmp.point.y, zmp.point.z = (float(x) for x in measured_zmp(
            [wrench_arrays(side[topic])[1] for topic in FOOT_WRENCHES]))
        corners = [data.oMf[frame].act(corner) for leg, frame in enumerate(self.controller.soles)
                   if task.contact[leg] for corner in self._corners[leg]]
        polygon = PolygonStamped()
        polygon.header.stamp, polygon.header.frame_id = header_stamp, WORLD_FRAME
        if corners:
            polygon.polygon.points = [Point32(x=float(x), y=float(y), z=0.0)
                                      for x, y in support_polygon(np.array(corners))]
        return FloatingAnswer(effort=effort_command(report.tau, stamp),
                              terms=torque_terms_message(terms), zmp=zmp, polygon=polygon,
                              report=report)
