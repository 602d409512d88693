"""
A MuJoCo warning ends the run: :class:`PlantDiverged`, raised by the plants after a step.

MuJoCo counts its warnings in ``mjData.warning`` (an unstable simulation: NaN, Inf or a
huge value in qpos, qvel, qacc or ctrl; the constraint or contact arena full; a singular
inertia) and, left to itself, resets the simulation on an unstable one and steps on: the
state would jump back to the model's zero pose and the run would go on as if nothing had
happened. The plants turn MuJoCo's automatic reset off (``mjDSBL_AUTORESET``, so the state
and time of the failure stay where they were) and look at the counters after every step: a
comparison of their bytes with zeros (:class:`WarningWatch`), a few per cent of MuJoCo's own
step. Any warning raises :class:`PlantDiverged`, one line naming the joint, the sim time and
MuJoCo's cause.
"""

from __future__ import annotations

import re

import mujoco
import numpy as np

#: Every message of PlantDiverged starts with this (a pipeline finds it in a node's output).
DIVERGED = 'the simulation diverged'

#: MuJoCo's warnings by their number, named as its API names them.
WARNING_NAMES = {int(value): name for name, value in mujoco.mjtWarning.__members__.items()
                 if name != 'mjNWARNING'}


class PlantDiverged(RuntimeError):
    """
    MuJoCo warned during a step: the simulation cannot be trusted from here, the run ends.

    ``joint`` is the joint the warning concerns (the worst one: the largest magnitude of the
    bad quantity, or the joint of MuJoCo's index), ``time`` [s] the sim time of the state the
    step started from, ``cause`` MuJoCo's warning text and name. A message alone (read back
    from a process's output) leaves the three fields empty.
    """

    def __init__(self, message: str, joint: str = '', time: float = float('nan'),
                 cause: str = '') -> None:
        super().__init__(message)
        self.joint, self.time, self.cause = joint, time, cause

    @classmethod
    def at(cls, joint: str, time: float, cause: str) -> PlantDiverged:
        """Return the exception of a warning on `joint` at sim time `time` [s]."""
        return cls(f'{DIVERGED} at t = {time:.4f} s, joint {joint}: {cause}; the plant '
                   'stops', joint, time, cause)


class WarningWatch:
    """
    MuJoCo's warning counters of `data`, to compare with zeros after each step.

    ``warnings.tobytes() != clear`` tells in about 50 ns whether MuJoCo warned since the data
    was last reset (a plant does that test in its step, then raises :meth:`diverged`):
    ``warnings`` is mjData's array of mjWarningStat {lastinfo, number}, 56 contiguous bytes
    read as one, not the strided view of the numbers alone (a gather, three times slower).
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData) -> None:
        """Watch the warning counters of `data`; turn MuJoCo's automatic reset off in `model`."""
        model.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_AUTORESET
        self._model, self._data = model, data
        self._numbers = data.warning.number
        first = data.warning.lastinfo
        pair = first.itemsize
        if not (first.strides == self._numbers.strides == (2 * pair,)
                and self._numbers.ctypes.data == first.ctypes.data + pair):
            raise RuntimeError('mjWarningStat is not {int lastinfo; int number}')
        #: The counters as one contiguous array (read-only view of mjData's memory).
        self.warnings = np.lib.stride_tricks.as_strided(
            first, shape=(2 * len(first),), strides=(pair,), writeable=False)
        #: What `warnings` holds when MuJoCo has not warned.
        self.clear = bytes(self.warnings.nbytes)

    def diverged(self) -> PlantDiverged:
        """Return the PlantDiverged of the first warning counted (by MuJoCo's numbering)."""
        model, data = self._model, self._data
        warning = int(np.flatnonzero(self._numbers)[0])
        info = int(data.warning[warning].lastinfo)
        # MuJoCo's text names the first bad index; the joint named is the worst one.
        text = _INDEX.sub('', mujoco.mju_warningText(warning, info))
        cause = f'{text} (MuJoCo {WARNING_NAMES.get(warning, warning)})'
        time = max(float(data.time) - model.opt.timestep, 0.0)     # the step's start
        return PlantDiverged.at(worst_joint(model, data, warning, info), time, cause)


_INDEX = re.compile(r' at (DOF|ACTUATOR) \d+')
_BADQPOS = int(mujoco.mjtWarning.mjWARN_BADQPOS)
_BADQVEL = int(mujoco.mjtWarning.mjWARN_BADQVEL)
_BADCTRL = int(mujoco.mjtWarning.mjWARN_BADCTRL)
_INERTIA = int(mujoco.mjtWarning.mjWARN_INERTIA)


def _largest(values: np.ndarray) -> int:
    """Index of the largest |value|, a NaN counting as the largest of all."""
    magnitude = np.abs(values)
    return int(np.argmax(np.where(np.isnan(magnitude), np.inf, magnitude)))


def worst_joint(model: mujoco.MjModel, data: mujoco.MjData, warning: int, info: int) -> str:
    """
    Return the name of the joint a warning concerns.

    A bad position, velocity or acceleration: the joint with the largest magnitude of it (a
    NaN first). A bad control: the actuator's joint; a singular inertia: MuJoCo's dof. A full
    arena names nothing itself: the joint with the largest acceleration.
    """
    if warning == _BADQPOS:
        address = _largest(data.qpos)
        joint = int(np.searchsorted(model.jnt_qposadr, address, side='right')) - 1
    elif warning == _BADCTRL:
        joint = int(model.actuator_trnid[info, 0])
    elif warning == _INERTIA and 0 <= info < model.nv:
        joint = int(model.dof_jntid[info])
    else:
        values = data.qvel if warning == _BADQVEL else data.qacc
        joint = int(model.dof_jntid[_largest(values)])
    return model.joint(joint).name
