"""
The marks of a floating biped's balance, as the video, ``motion.html`` and the live view draw them.

One source for their colours and sizes (:data:`COM_RGB` ... :data:`FORCE_SCALE`,
:func:`marks_style`: the part of a page's `world` payload that says how to draw them) and
for the push's arrow (:func:`push_arrow`). :class:`BalanceMarks` computes the marks of one
state from what the plant publishes, with no MuJoCo: the CoM from the floating Pinocchio
model at the torso's pose and the joints, the measured ZMP and each foot's centre of
pressure from the foot wrenches (force, moment about the world origin: on the floor z = 0
their CoP is ``(-M_y, M_x) / F_z``), the support polygon of the soles that carry weight,
and the push acting. Pure: no rclpy.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from biped_control.config import RobotDescription
from biped_control.floating.contact import (
    MIN_NORMAL_FORCE, centre_of_pressure, measured_zmp, support_polygon)

#: Colours (rgb 0..1) of the marks.
COM_RGB = (0.95, 0.75, 0.05)
ZMP_RGB = (0.85, 0.1, 0.1)
POLYGON_RGB = (0.1, 0.55, 0.2)
FORCE_RGB = (0.15, 0.65, 0.3)
PUSH_RGB = (0.8, 0.0, 0.55)
FORCE_SCALE = 2.5e-4            # m of arrow per N of contact force (170 N: 42 mm)
COM_RADIUS = 0.004              # m
ZMP_RADIUS = 0.0035             # m
ABOVE_FLOOR = 4e-4              # m: marks on the floor drawn this high (not inside it)
_PUSH_SCALE = 1e-3              # m of arrow per N of push, within _PUSH_LENGTH
_PUSH_LENGTH = (0.04, 0.08)     # m, shortest and longest push arrow
_DECIMALS = 6                   # of the positions [m] in a page (1 um)


def push_arrow(force: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return the push arrow's tail and tip (3,) [m]: pointing at `centre` along `force`."""
    size = float(np.linalg.norm(force))
    direction = force / size if size > 0 else np.array([1.0, 0.0, 0.0])
    length = float(np.clip(_PUSH_SCALE * size, *_PUSH_LENGTH))
    tip = centre - 0.02 * direction                 # stops 2 cm before the centre
    return tip - length * direction, tip


def push_payload(force: np.ndarray, centre: np.ndarray) -> dict[str, Any]:
    """Return a page's push of `force` [N] on the torso centred at `centre` [m], labelled."""
    tail, tip = push_arrow(force, centre)
    return {'tail': np.round(tail, _DECIMALS).tolist(), 'tip': np.round(tip, _DECIMALS).tolist(),
            'label': f'push {np.linalg.norm(force):.0f} N'}


def point_rows(values: np.ndarray) -> list:
    """Rows of `values` rounded to 1 um, a row with a NaN as None."""
    return [None if not np.isfinite(row).all() else np.round(row, _DECIMALS).tolist()
            for row in np.asarray(values, dtype=float)]


def marks_style(push: bool) -> dict[str, Any]:
    """
    Return how a page draws the marks: sizes [m], the force scale [m/N], colours, legend.

    The legend has the push's entry when `push` (a run with a push, or a live view, where
    one may come).
    """
    return {'force_scale': FORCE_SCALE, 'above_floor': ABOVE_FLOOR,
            'com_radius': COM_RADIUS, 'zmp_radius': ZMP_RADIUS,
            'colours': {'com': list(COM_RGB), 'zmp': list(ZMP_RGB),
                        'support': list(POLYGON_RGB), 'force': list(FORCE_RGB),
                        'push': list(PUSH_RGB)},
            'legend': [['CoM', 'com'], ['ZMP', 'zmp'], ['support polygon', 'support'],
                       [f'contact force ({FORCE_SCALE * 1e5:.0f} mm / 100 N)', 'force'],
                       *([['push', 'push']] if push else [])]}


class BalanceMarks:
    """The marks of one state of the floating biped, from the plant's published state."""

    def __init__(self, description: RobotDescription) -> None:
        """Build the floating model of `description` (``base: floating``) and its soles."""
        import pinocchio as pin

        from biped_control.config import LEGS
        from biped_control.model import build_model
        from biped_control.structure import biped_structure, foot_structure

        if description.base != 'floating':
            raise ValueError(f"balance marks: the base is {description.base!r}, not 'floating'")
        self._pin = pin
        self.model = build_model(description)
        self.data = self.model.createData()
        self._soles = [self.model.getFrameId(f'{leg}_sole') for leg in LEGS]
        #: Full sole corners (4, 3) per leg in its sole frame.
        self._corners = [foot_structure(description, leg).sole_corners
                         for leg in biped_structure(description)]

    def marks(self, base: np.ndarray, q: np.ndarray, wrenches: np.ndarray,
              push: np.ndarray) -> dict[str, Any]:
        """
        Return one state's marks as a page's `world` has them per frame.

        `base` (7,): the torso's position [m] and quaternion (x, y, z, w) in the world; `q`
        the joints [rad]; `wrenches` (2, 6) per foot (LEGS order) the contact force [N] and
        moment [N m] about the world origin; `push` (3,) [N] the push acting (zeros: none).
        Positions [m] rounded to 1 um; a foot without weight has no centre of pressure.
        """
        pin, model, data = self._pin, self.model, self.data
        configuration = np.concatenate([base, q])
        com = pin.centerOfMass(model, data, configuration)
        pin.updateFramePlacements(model, data)
        wrenches = np.asarray(wrenches, dtype=float)
        loaded = wrenches[:, 2] > MIN_NORMAL_FORCE
        corners = [self._corners[leg] @ data.oMf[frame].rotation.T + data.oMf[frame].translation
                   for leg, frame in enumerate(self._soles) if loaded[leg]]
        support = support_polygon(np.concatenate(corners)) if corners else np.zeros((0, 2))
        centres = np.array([centre_of_pressure(w[:3], w[3:], np.zeros(3)) if loaded[k]
                            else np.full(3, np.nan) for k, w in enumerate(wrenches)])
        push = np.asarray(push, dtype=float)
        return {'com': np.round(com, _DECIMALS).tolist(),
                'zmp': point_rows([measured_zmp(wrenches)])[0],
                'forces': np.round(wrenches[:, :3], 3).tolist(),
                'pressure_centres': point_rows(centres),
                'support': np.round(support, _DECIMALS).tolist(),
                'push': push_payload(push, np.asarray(base[:3])) if push.any() else None}
