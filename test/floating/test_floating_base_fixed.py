"""
The fixed base is unchanged, bit for bit, by the floating-base option.

``base: fixed`` (the default) reproduces the paper: its generated MJCF and URDF texts and its
Pinocchio model must stay exactly what they were before the floating base existed. The
digests below are SHA-256 of those outputs for the default ``biped.yaml`` as the commit before
the floating base produced them; they change only with an intended change of the fixed-base
model (then regenerate them with :func:`fixed_base_digests` and say why in the commit).
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pinocchio as pin

from biped_control import load_config
from biped_control.model import build_model
from biped_control.urdf import build_urdf
from biped_sim.mjcf import build_mjcf

#: Digests of the fixed-base outputs for the default configuration (see the module text).
FIXED_DIGESTS = {
    'mjcf': '04a3abb9ab611b6e66cdde2d4554a785b7de7e2badbf49f2975344d91576e25b',
    'urdf': '04d81973be6385f14aff0042397560136fb0b11d1d0145972f35f28f5b472760',
    'pinocchio': '759054df2f2cd55d45e33f1f7af1578f10708b42cdf0ff8e822edefdc9fccfd6',
}


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def pinocchio_bytes(model: pin.Model) -> bytes:
    """
    Return every number and name of a Pinocchio model as bytes, in model order.

    Joints (name, parent, kind, placement, limits), body inertias (mass, com, rotational
    inertia), frames (name, parent joint, type, placement) and gravity: the model's dynamics
    and frames exactly, independent of Pinocchio's own serialisation format.
    """
    parts: list[bytes] = [repr((model.nq, model.nv, model.njoints, model.nframes)).encode()]
    for j in range(model.njoints):
        parts.append(repr((model.names[j], model.parents[j],
                           model.joints[j].shortname())).encode())
        parts.append(model.jointPlacements[j].homogeneous.tobytes())
        inertia = model.inertias[j]
        parts.append(np.concatenate(([inertia.mass], inertia.lever,
                                     inertia.inertia.ravel())).tobytes())
    for frame in model.frames:
        parts.append(repr((frame.name, frame.parentJoint, str(frame.type))).encode())
        parts.append(frame.placement.homogeneous.tobytes())
    parts += [model.lowerPositionLimit.tobytes(), model.upperPositionLimit.tobytes(),
              model.gravity.vector.tobytes()]
    return b'\n'.join(parts)


def fixed_base_digests(config=None) -> dict[str, str]:
    """Digests of the MJCF text, the URDF text and the Pinocchio model of `config` (default)."""
    config = config or load_config()
    options = {'timestep': config.plant.timestep,
               'hard_stop_margin_deg': config.plant.hard_stop_margin_deg}
    return {'mjcf': _sha(build_mjcf(config.robot, **options).encode()),
            'urdf': _sha(build_urdf(config.robot).encode()),
            'pinocchio': _sha(pinocchio_bytes(build_model(config.robot)))}


def test_fixed_base_outputs_are_unchanged():
    """MJCF and URDF texts and the Pinocchio model of the default file: the same bits."""
    assert fixed_base_digests() == FIXED_DIGESTS


def test_digest_sees_a_one_ulp_change():
    """The Pinocchio digest changes with one ulp of one mass (it can fail)."""
    config = load_config()
    masses = list(config.robot.link_masses)
    masses[4] = float(np.nextafter(masses[4], np.inf))
    changed = dataclasses.replace(config, robot=dataclasses.replace(
        config.robot, link_masses=tuple(masses)))
    digests = fixed_base_digests(changed)
    assert digests['pinocchio'] != FIXED_DIGESTS['pinocchio']
    assert digests['mjcf'] != FIXED_DIGESTS['mjcf']
