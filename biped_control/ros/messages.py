"""
The pipeline's message layouts and their conversions to and from numpy arrays.

The layouts of DESIGN.md section 2 (the `effort_commands`, `torque_terms` and
`joint_reference` Float64MultiArray layouts, JointState by name), free of rclpy: message
packages only, so that the controller's per-step code, the reports and the tests can use them
without a ROS context. :mod:`biped_control.ros.interface` re-exports everything here, next to
the topic names and QoS profiles.
"""

from __future__ import annotations

import array
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from biped_control.contracts.topics import FLOATING_TERM_NAMES, TERM_NAMES
from biped_control.trajectory import KnotTable

# -- layouts --------------------------------------------------------------------------------
KNOT_LABEL = 'knot'
ROW_LABEL = 't_q_qd_qdd'
TERM_LABEL = 'term'
JOINT_LABEL = 'joint'
#: The label of a command's dimension that names the state it answers, and after its stamp.
ANSWER_PREFIX, ANSWER_SUFFIX = 'answers t = ', ' s'


def type_name(message: Any) -> str:
    """Return 'pkg/msg/Name' of a message class or message object (rosidl's Python types)."""
    cls = message if isinstance(message, type) else type(message)
    return f"{cls.__module__.split('.')[0]}/msg/{cls.__name__}"


class MessageError(ValueError):
    """A received message does not have the layout or values the contract requires."""


def time_from_ns(nanoseconds: int) -> Time:
    """builtin_interfaces/Time from integer nanoseconds."""
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def ns_from_time(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def seconds_to_ns(seconds: float) -> int:
    """Nanoseconds nearest to `seconds` (sim times are multiples of the timestep)."""
    return int(round(seconds * 1e9))


def joint_state(names: list[str], stamp_ns: int, position: np.ndarray,
                velocity: np.ndarray, effort: np.ndarray | None = None) -> JointState:
    """Build a JointState with the given stamp [ns] and arrays (effort optional)."""
    msg = JointState()
    msg.header.stamp = time_from_ns(stamp_ns)
    msg.name = names
    msg.position = position.tolist()
    msg.velocity = velocity.tolist()
    if effort is not None:
        msg.effort = effort.tolist()
    return msg


def finite_vector(name: str, values: object, size: int) -> np.ndarray:
    """Return `values` as a finite float vector of `size`, else raise MessageError naming it."""
    array = np.asarray(values, dtype=float)
    if array.shape != (size,):
        raise MessageError(f'{name}: expected {size} values, got {array.size}')
    if not np.all(np.isfinite(array)):
        raise MessageError(f'{name}: contains NaN or Inf')
    return array


def joint_state_arrays(msg: JointState, names: tuple[str, ...]
                       ) -> tuple[int, np.ndarray, np.ndarray]:
    """
    (stamp [ns], q (n,), qd (n,)) of a JointState, in the order of `names`.

    Messages in the pipeline's own order are taken as they are; others are reordered by
    name. Missing joints, wrong lengths or non-finite values raise MessageError.
    """
    n = len(names)
    if tuple(msg.name) == names:
        q = finite_vector('position', msg.position, n)
        qd = finite_vector('velocity', msg.velocity, n)
    else:
        index = {name: i for i, name in enumerate(msg.name)}
        missing = [name for name in names if name not in index]
        if missing:
            raise MessageError(f"joint state lacks joint '{missing[0]}'")
        order = [index[name] for name in names]
        position = finite_vector('position', msg.position, len(msg.name))
        velocity = finite_vector('velocity', msg.velocity, len(msg.name))
        q, qd = position[order], velocity[order]
    return ns_from_time(msg.header.stamp), q, qd


#: The float64[] fields of the plant's per-step JointState, in wire order.
JOINT_STATE_ARRAYS = ('position', 'velocity', 'effort')


def joint_state_template(names: tuple[str, ...] | list[str]) -> JointState:
    """
    Return the plant's per-step JointState: `names`, zero position, velocity and effort.

    The layout the plant keeps serialized and the controller recognises (its arrays
    ``position``, ``velocity`` and ``effort``, stamp ``header.stamp``, frame_id empty).
    """
    state = JointState()
    state.name = list(names)
    state.position = state.velocity = state.effort = [0.0] * len(names)
    return state


def answer_stamp(stamp_ns: int) -> bytes:
    """Return the stamp [ns] as an answer label writes it: 10 + 9 digits of sec, nanosec."""
    return b'%010d.%09d' % divmod(stamp_ns, 1_000_000_000)


def answer_label(stamp_ns: int) -> str:
    """
    Return the label naming the state a command answers, by its stamp [ns].

    Fixed width (:func:`answer_stamp`), so that the controller writes the stamp in place
    into the serialized command of every step; the same in every run of a scenario, so that
    lockstep bags stay identical.
    """
    return f'{ANSWER_PREFIX}{answer_stamp(stamp_ns).decode()}{ANSWER_SUFFIX}'


def effort_command(tau: np.ndarray, answers: int | None = None) -> Float64MultiArray:
    """
    effort_commands message: the joint torques [N m], dimension 'joint' (n).

    `answers`, the stamp [ns] of the state this command answers: the layout is then n x 1,
    its inner dimension labelled :func:`answer_label`, so that the plant applies it to that
    state only (:func:`command_answer`).
    """
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=JOINT_LABEL, size=tau.size, stride=tau.size)]
    if answers is not None:
        msg.layout.dim.append(MultiArrayDimension(label=answer_label(answers), size=1,
                                                  stride=1))
    msg.data = tau.tolist()
    return msg


def command_answer(msg: Float64MultiArray) -> int | None:
    """
    Return the stamp [ns] of the state a command answers, None if it does not say.

    A command of a controller of one's own (`ros2 topic pub`, a plain Float64MultiArray) has
    no answer label; a label that starts like one but does not parse raises MessageError.
    """
    dims = msg.layout.dim
    if len(dims) != 2 or not dims[1].label.startswith(ANSWER_PREFIX):
        return None
    label = dims[1].label
    stamp = label[len(ANSWER_PREFIX):].removesuffix(ANSWER_SUFFIX)
    sec, _, nanosec = stamp.partition('.')
    if not (label.endswith(ANSWER_SUFFIX) and sec.isdigit() and nanosec.isdigit()
            and len(nanosec) == 9):
        raise MessageError(f'effort command: unreadable answer label {label!r}')
    return int(sec) * 1_000_000_000 + int(nanosec)


def effort_values(msg: Float64MultiArray, n_joints: int) -> np.ndarray:
    """Return the torques (n,) of an effort command; wrong length or NaN/Inf raise MessageError."""
    return finite_vector('effort command', msg.data, n_joints)


def _matrix_message(values: np.ndarray, row_label: str, column_label: str
                    ) -> Float64MultiArray:
    """Return a row-major 2-D Float64MultiArray of `values` with labelled dimensions."""
    rows, cols = values.shape
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=row_label, size=rows, stride=rows * cols),
                      MultiArrayDimension(label=column_label, size=cols, stride=cols)]
    # As an array('d') of the values' bytes: rclpy takes it as it is, while a list is checked
    # element by element (seconds for a plan of 10^5 knots).
    msg.data = array.array('d', np.ascontiguousarray(values, dtype=float).tobytes())
    return msg


def torque_terms_message(terms: np.ndarray) -> Float64MultiArray:
    """torque_terms message: (4, n) rows TERM_NAMES, or (5, n) FLOATING_TERM_NAMES."""
    return _matrix_message(terms, TERM_LABEL, JOINT_LABEL)


def torque_terms_array(msg: Float64MultiArray) -> np.ndarray:
    """
    Return the (rows, n) array of a torque_terms message.

    Rows TERM_NAMES (4, the fixed base's computed-torque split) or FLOATING_TERM_NAMES (5,
    the whole-body controller's, with the contact term); other shapes, or data that does not
    fill the dims, raise MessageError.
    """
    dims = msg.layout.dim
    rows = (len(TERM_NAMES), len(FLOATING_TERM_NAMES))
    if len(dims) != 2 or dims[0].size not in rows or len(msg.data) != dims[0].size * dims[1].size:
        raise MessageError(f'torque_terms: expected dims ({TERM_LABEL}: 4 or 5, '
                           f'{JOINT_LABEL}: n) filled by the data')
    return np.asarray(msg.data, dtype=float).reshape(dims[0].size, dims[1].size)


def plan_message(table: KnotTable) -> Float64MultiArray:
    """joint_reference message: the knot table, dims 'knot' (K) and 't_q_qd_qdd' (1 + 3n)."""
    return _matrix_message(table.to_rows(), KNOT_LABEL, ROW_LABEL)


def plan_table(msg: Float64MultiArray, n_joints: int) -> KnotTable:
    """Decode a joint_reference message; a malformed plan raises MessageError."""
    dims = msg.layout.dim
    width = 1 + 3 * n_joints
    if len(dims) != 2 or dims[0].label != KNOT_LABEL or dims[1].label != ROW_LABEL:
        raise MessageError(f"plan: expected dims '{KNOT_LABEL}', '{ROW_LABEL}'")
    if dims[1].size != width or len(msg.data) != dims[0].size * width:
        raise MessageError(f'plan: expected {dims[0].size} rows of {width} values, '
                           f'got {len(msg.data)} values')
    try:
        return KnotTable.from_rows(np.asarray(msg.data).reshape(dims[0].size, width), n_joints)
    except ValueError as err:
        raise MessageError(f'plan: {err}') from err
