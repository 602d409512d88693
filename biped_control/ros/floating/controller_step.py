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

As on the fixed base, nothing is built per state on the node's way: the plant's layouts of
the four messages are recognised and read in place
(:class:`~biped_control.ros.serialized.SerializedLayout`,
:class:`~biped_control.ros.floating.fixed_layout.FixedLayout`; anything else is deserialized
and checked the general way), and the four answers are kept serialized, their numbers
written into the bytes Fast DDS sends. Building and converting the message objects cost
more than the QP itself (bench/RESULTS.md, benchmark 8).
"""

from __future__ import annotations

import dataclasses
from typing import Any, Callable

import numpy as np
import pinocchio as pin
from geometry_msgs.msg import Point32, PointStamped, PolygonStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.config import RobotDescription
from biped_control.contracts.frames import WORLD_FRAME
from biped_control.contracts.topics import BASE_STATE, FLOATING_TERM_NAMES, FOOT_WRENCHES
from biped_control.floating.contact import measured_zmp, support_polygon
from biped_control.floating.wholebody import (
    FootReference, StepReport, TaskReference, WholeBodyController, WholeBodySettings)
from biped_control.ros.floating.fixed_layout import FixedLayout
from biped_control.ros.floating.messages import base_state_arrays, wrench_arrays
from biped_control.ros.floating.state_layouts import base_state_layout, wrench_layout
from biped_control.ros.messages import (
    ANSWER_PREFIX, ANSWER_SUFFIX, JOINT_STATE_ARRAYS, MessageError, answer_label, answer_stamp,
    effort_command, joint_state_arrays, joint_state_template, ns_from_time, time_from_ns,
    torque_terms_message)
from biped_control.ros.serialized import SerializedLayout, SerializedMessage
from biped_control.structure import biped_structure, foot_structure

#: The messages that come with each joint state, by topic, and their types.
SIDE_TOPICS = (BASE_STATE, *FOOT_WRENCHES)
SIDE_TYPES = {BASE_STATE: Odometry, **{topic: WrenchStamped for topic in FOOT_WRENCHES}}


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


@dataclasses.dataclass(frozen=True, slots=True)
class InPlace:
    """A message recognised in its writer's layout: its bytes and views of its numbers."""

    stamp_ns: int
    data: bytes
    values: dict[str, np.ndarray]


#: A received message as kept until its state is answered: an InPlace, or a message object
#: (deserialized from another writer's layout, or given as one to :meth:`WholeBodyStep.answer`).
Received = Any


def _side_layouts() -> dict[str, FixedLayout]:
    """Return the plant's layouts of `base_state` and the foot wrenches, to read in place."""
    wrench = wrench_layout()
    return {BASE_STATE: base_state_layout(), **{topic: wrench for topic in FOOT_WRENCHES}}


def _polygon_layout(points: int) -> FixedLayout:
    """Return the layout of a `support_polygon` of `points` corners (frame world)."""
    polygon = PolygonStamped()
    polygon.header.frame_id = WORLD_FRAME
    polygon.polygon.points = [Point32() for _ in range(points)]
    blocks = {'points': tuple(f'polygon.points.{i}.{axis}' for i in range(points)
                              for axis in 'xyz')} if points else {}
    return FixedLayout(polygon, blocks)


class WholeBodyStep:
    """
    The whole-body controller, the motion's reference, and the messages of one state.

    Two ways in, one computation. The node reads each message's bytes with
    :meth:`read_state` / :meth:`read_side` (the plant's layouts in place, others
    deserialized), calls :meth:`command`, publishes :attr:`effort`, calls :meth:`complete`
    and publishes :attr:`terms`, :attr:`zmp` and :meth:`polygon_data`: the messages are kept
    serialized and written in place, as on the fixed base
    (:mod:`biped_control.ros.controller_step`). :meth:`answer` takes message objects and
    returns message objects of the same numbers (tests, tools).
    """

    def __init__(self, description: RobotDescription,
                 settings: WholeBodySettings | None = None,
                 deserialize: Callable[[bytes, type], Any] | None = None) -> None:
        """
        Build the controller of `description` (floating), its sole geometry and messages.

        `deserialize` (rclpy's ``deserialize_message``) turns bytes in another writer's layout
        into a message object; without it such bytes are refused.
        """
        self._description = description
        self._settings = settings
        self._deserialize = deserialize
        self.controller = WholeBodyController(description, settings)
        self._names = tuple(description.joint_names)
        n = len(self._names)
        #: Full sole corners (4, 3) per leg in its sole frame.
        self._corners = [foot_structure(description, leg).sole_corners
                         for leg in biped_structure(description)]
        #: Task reference at a time [s]; None: hold the first state (see :meth:`command`).
        self.reference: Callable[[float], TaskReference] | None = None
        self._state_layout = SerializedLayout(joint_state_template(self._names),
                                              JOINT_STATE_ARRAYS, stamp='header.stamp')
        self._side_layouts = _side_layouts()
        #: `effort_commands`, `torque_terms` and `zmp`, ready to publish.
        self.effort = SerializedMessage(effort_command(np.zeros(n), 0), ('data',))
        self._answer = self.effort.text_view(answer_label(0))[
            len(ANSWER_PREFIX):-len(ANSWER_SUFFIX)]
        self.terms = SerializedMessage(
            torque_terms_message(np.zeros((len(FLOATING_TERM_NAMES), n))), ('data',))
        zmp = PointStamped()
        zmp.header.frame_id = WORLD_FRAME
        self.zmp = FixedLayout(zmp, {'point': ('point.x', 'point.y', 'point.z')})
        self._polygons: dict[int, FixedLayout] = {}
        self._polygon = self._polygon_of(0)
        self._pending: tuple[int, TaskReference, np.ndarray] | None = None

    def restart(self) -> None:
        """Start afresh (a new plant): a new controller, whose QPs have no history."""
        self.controller = WholeBodyController(self._description, self._settings)

    # -- reading ------------------------------------------------------------------------------
    def read_state(self, data: bytes) -> tuple[int, Received]:
        """
        Return (stamp [ns], the state as kept) of a serialized `joint_states`.

        Raises MessageError on bytes that are not a JointState; its values are checked when
        it is answered.
        """
        found = self._state_layout.read(data)
        if found is not None:
            return found[0], InPlace(found[0], data, found[1])
        msg = self._deserialized(data, JointState, 'not a JointState: ')
        return stamp_ns(msg), msg

    def read_side(self, topic: str, data: bytes) -> tuple[int, Received]:
        """
        Return (stamp [ns], the message as kept) of a serialized side message of `topic`.

        Raises MessageError on bytes that are not its type; its values are checked when its
        state is answered.
        """
        found = self._side_layouts[topic].read(data)
        if found is not None:
            return found[0], InPlace(found[0], data, found[1])
        msg = self._deserialized(data, SIDE_TYPES[topic])
        return stamp_ns(msg), msg

    def _deserialized(self, data: bytes, kind: type, prefix: str = '') -> Any:
        """Return the `kind` message of `data`; MessageError (`prefix`, the reason) if bad."""
        if self._deserialize is None:
            raise MessageError(f'{prefix}not in the plant\'s layout, and nothing deserializes')
        try:
            return self._deserialize(data, kind)
        except Exception as err:    # rclpy raises a bare RuntimeError on malformed bytes
            raise MessageError(f'{prefix}{err}') from None

    def _joint_arrays(self, state: Received) -> tuple[int, np.ndarray, np.ndarray]:
        """(stamp, q, qd) of a kept joint state; MessageError as joint_state_arrays raises."""
        if isinstance(state, InPlace):
            q, qd = state.values['position'], state.values['velocity']
            if np.isfinite(q).all() and np.isfinite(qd).all():
                return state.stamp_ns, q, qd
            state = self._deserialized(state.data, JointState)
        return joint_state_arrays(state, self._names)

    def _base_arrays(self, base: Received) -> tuple[np.ndarray, np.ndarray]:
        """(q_base (7,), v_base (6,)) of a kept `base_state`, as base_state_arrays checks."""
        if isinstance(base, InPlace):
            pose, twist = base.values['pose'], base.values['twist']
            if np.isfinite(pose).all() and np.isfinite(twist).all():
                return pose, twist
            base = self._deserialized(base.data, Odometry)
        return base_state_arrays(base)[1:]

    def _wrench(self, wrench: Received) -> np.ndarray:
        """Return the wrench (6,) of a kept foot wrench, as wrench_arrays checks."""
        if isinstance(wrench, InPlace):
            if np.isfinite(wrench.values['wrench']).all():
                return wrench.values['wrench']
            wrench = self._deserialized(wrench.data, WrenchStamped)
        return wrench_arrays(wrench)[1]

    # -- answering ----------------------------------------------------------------------------
    def command(self, state: Received, side: dict[str, Received]) -> StepReport:
        """
        Run the controller for a kept state and its `side` messages (by topic, SIDE_TOPICS).

        Writes :attr:`effort` (labelled with the state's stamp,
        :func:`~biped_control.ros.messages.answer_label`) and :attr:`terms`; publish the
        command and the terms, then call :meth:`complete`. Without a reference the first
        state answered is held (:func:`hold_reference`). Raises MessageError for a state that
        cannot be read.
        """
        stamp, q_joints, v_joints = self._joint_arrays(state)
        q_base, v_base = self._base_arrays(side[BASE_STATE])
        q, v = np.concatenate((q_base, q_joints)), np.concatenate((v_base, v_joints))
        if self.reference is None:
            held = hold_reference(self.controller, q)
            self.reference = lambda _t: held
        t = stamp / 1e9
        task = self.reference(t)
        report = self.controller.step(t, q, v, task)
        wrenches = np.array([self._wrench(side[topic]) for topic in FOOT_WRENCHES])
        self.effort.arrays['data'][:] = report.tau
        self._answer[:] = answer_stamp(stamp)
        # Rows FLOATING_TERM_NAMES. The controller's step left the state's terms and frame
        # placements in its data (computeAllTerms, updateFramePlacements): no second pass.
        gravity = self.controller.data.g[6:]
        terms = self.terms.arrays['data'].reshape(len(FLOATING_TERM_NAMES), -1)
        terms[0] = report.inertial
        np.subtract(report.nonlinear, gravity, out=terms[1])
        terms[2] = gravity
        terms[3] = report.contact
        terms[4] = report.tau
        self._pending = (stamp, task, wrenches)
        return report

    def complete(self) -> None:
        """Write :attr:`zmp` and the support polygon for the state of the last :meth:`command`."""
        stamp, task, wrenches = self._pending
        self.zmp.set_stamp_ns(stamp)
        self.zmp.blocks['point'][:] = measured_zmp(wrenches)
        placements = [self.controller.data.oMf[frame] for frame in self.controller.soles]
        corners = [self._corners[leg] @ sole.rotation.T + sole.translation       # R c + o
                   for leg, sole in enumerate(placements) if task.contact[leg]]
        hull = support_polygon(np.concatenate(corners)) if corners else np.zeros((0, 2))
        self._polygon = self._polygon_of(len(hull))
        self._polygon.set_stamp_ns(stamp)
        if len(hull):
            self._polygon.blocks['points'].reshape(-1, 3)[:, :2] = hull

    def _polygon_of(self, points: int) -> FixedLayout:
        """Return the support polygon's layout of `points` corners (made once per count)."""
        found = self._polygons.get(points)
        if found is None:
            found = self._polygons[points] = _polygon_layout(points)
        return found

    @property
    def polygon_data(self) -> bytes:
        """The `support_polygon` of the last :meth:`complete`, serialized."""
        return self._polygon.data

    def answer(self, joints: JointState, side: dict[str, Any]) -> FloatingAnswer:
        """
        Answer the state of `joints` and its `side` messages (by topic, SIDE_TOPICS).

        :meth:`command` and :meth:`complete` on message objects; returns message objects of
        the numbers they wrote. Raises MessageError for a state that cannot be read.
        """
        report = self.command(joints, side)
        self.complete()
        stamp = self._pending[0]
        header_stamp = time_from_ns(stamp)
        zmp = PointStamped()
        zmp.header.stamp, zmp.header.frame_id = header_stamp, WORLD_FRAME
        zmp.point.x, zmp.point.y, zmp.point.z = self.zmp.blocks['point'].tolist()
        polygon = PolygonStamped()
        polygon.header.stamp, polygon.header.frame_id = header_stamp, WORLD_FRAME
        if 'points' in self._polygon.blocks:
            polygon.polygon.points = [Point32(x=x, y=y, z=z) for x, y, z in
                                      self._polygon.blocks['points'].reshape(-1, 3).tolist()]
        terms = self.terms.arrays['data'].reshape(len(FLOATING_TERM_NAMES), -1)
        return FloatingAnswer(effort=effort_command(report.tau, stamp),
                              terms=torque_terms_message(terms), zmp=zmp, polygon=polygon,
                              report=report)
