"""
The `motion_reference` layout: a floating-base motion as a plan, and the motion back from it.

The planner publishes the motion the whole-body controller tracks as one
std_msgs/Float64MultiArray (reliable, transient-local, like `joint_reference`). A motion of
:mod:`biped_control.floating.motions` is its start state (both soles flat on the ground) and the
CoM's offset from the start CoM, a chain of the paper's rest-to-rest quintics (eqs. 11-15) with
holds between them; so the message carries exactly those numbers, and the controller
rebuilds the quintics with the same constructor (:func:`biped_control.trajectory.quintic`)
and samples them by the same rule. Its reference at every time is then bit for bit the
planner's: floats survive the message unchanged, and the same operations run on them.

Layout: the data are blocks, one after another, each a ``layout.dim`` entry whose label
names it, whose size is its number of values and whose stride is that size too:

=================  =======  =============================================================
label              size     values
=================  =======  =============================================================
``motion:<name>``  0        the motion's name, in the label (no values)
``duration``       1        s, the motion's end; after it the reference holds
``start_q``        17       Pinocchio's floating q at the start (x, y, z, quaternion
                            (x, y, z, w), ten joints [rad] in joint order)
``start_com``      3        m, the start CoM (world)
``start_soles``    24       per leg in LEGS order: sole position (3) [m], then its rotation
                            matrix (9, row-major), world
``torso_height``   1        m, the torso frame's start height
``com_moves``      8 K      K moves, each t0 [s], duration T [s], start offset (3) [m],
                            goal offset (3) [m]; the offset at t is the latest move with
                            t0 <= t (the first before any), sampled: it holds its start
                            before t0 and its goal after t0 + T
=================  =======  =============================================================

Pure: message packages and numpy only, no rclpy context.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from biped_control.floating.motions import Motion, StartState
from biped_control.ros.messages import MessageError
from biped_control.trajectory import quintic

#: Label prefix of the block that names the motion.
NAME_PREFIX = 'motion:'
#: Values of one move in ``com_moves``: t0, duration, start (3), goal (3).
MOVE_WIDTH = 8
_Q_SIZE = 17
#: The fixed-size blocks after the name, in order, and their sizes.
BLOCKS = (('duration', 1), ('start_q', _Q_SIZE), ('start_com', 3), ('start_soles', 24),
          ('torso_height', 1))
MOVES_LABEL = 'com_moves'


def motion_message(motion: Motion) -> Float64MultiArray:
    """Return the `motion_reference` message of `motion` (see the module's layout)."""
    start = motion.start
    soles = np.concatenate([np.concatenate((sole.translation, sole.rotation.ravel()))
                            for sole in start.soles])
    moves = np.array([np.concatenate(([move.t0, move.duration], move.start, move.goal))
                      for move in motion.moves])
    blocks = [np.array([motion.duration]), np.asarray(start.q, dtype=float),
              np.asarray(start.com, dtype=float), soles, np.array([start.torso_height]),
              moves.ravel()]
    labels = [label for label, _ in BLOCKS] + [MOVES_LABEL]
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=NAME_PREFIX + motion.name, size=0, stride=0)]
    msg.layout.dim += [MultiArrayDimension(label=label, size=block.size, stride=block.size)
                       for label, block in zip(labels, blocks)]
    msg.data = np.concatenate(blocks).tolist()
    return msg


def motion_from_message(msg: Float64MultiArray) -> Motion:
    """
    Return the motion of a `motion_reference` message; a malformed one raises MessageError.

    Its ``reference(t)`` equals the planner's motion's at every t, bit for bit.
    """
    dims = list(msg.layout.dim)
    expected = ['motion:<name>'] + [label for label, _ in BLOCKS] + [MOVES_LABEL]
    if len(dims) != len(expected) or not dims[0].label.startswith(NAME_PREFIX) or \
            [d.label for d in dims[1:]] != expected[1:]:
        raise MessageError(f"motion_reference: expected the blocks {', '.join(expected)}, "
                           f"got {', '.join(d.label for d in dims)}")
    name = dims[0].label[len(NAME_PREFIX):]
    sizes = [size for _, size in BLOCKS]
    if [d.size for d in dims[1:-1]] != sizes or dims[-1].size == 0 or \
            dims[-1].size % MOVE_WIDTH:
        raise MessageError(f'motion_reference: block sizes {[d.size for d in dims[1:]]}, '
                           f'expected {sizes} and a positive multiple of {MOVE_WIDTH}')
    data = np.asarray(msg.data, dtype=float)
    if data.size != sum(d.size for d in dims):
        raise MessageError(f'motion_reference: {data.size} values, the blocks hold '
                           f'{sum(d.size for d in dims)}')
    if not np.isfinite(data).all():
        raise MessageError('motion_reference: contains NaN or Inf')
    parts = np.split(data, np.cumsum([d.size for d in dims[1:-1]]))
    (duration,), q, com, soles, (torso_height,), moves = parts
    placements = tuple(pin.SE3(block[3:].reshape(3, 3), block[:3])
                       for block in soles.reshape(2, 12))
    try:
        chain = tuple(quintic(row[2:5], row[5:8], float(row[1]), float(row[0]))
                      for row in moves.reshape(-1, MOVE_WIDTH))
    except ValueError as err:
        raise MessageError(f'motion_reference: a CoM move: {err}') from None
    start = StartState(q=q.copy(), com=com.copy(), soles=placements,
                       torso_height=float(torso_height))
    return Motion(name=name, start=start, duration=float(duration), moves=chain)
