"""
The marks of a floating state the live view draws (:class:`~.balance_marks.BalanceMarks`).

The marks come from what the plant publishes (the torso's pose, the joints, the foot
wrenches about the world origin, the push acting) through the floating Pinocchio model. The
truths are MuJoCo's, on the plant that stepped: the CoM is MuJoCo's subtree CoM, the support
polygon the hull of the foot boxes' bottom corners that touch the floor, each foot's centre
of pressure the one of its wrench about its sole site, the ZMP the one of the contact points
themselves, the push the one the plant applied, drawn as the video draws it.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pinocchio as pin
import pytest

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.floating.contact import (
    centre_of_pressure, support_polygon, zero_moment_point)
from biped_control.floating.motions import make_motion
from biped_control.floating.wholebody import WholeBodyController
from biped_control.report.balance_marks import BalanceMarks, push_arrow
from biped_sim.floating import overlays
from biped_sim.floating.plant import FloatingPlant, Push

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
PUSH = Push(np.array([0.0, 25.0, 0.0]), start=0.30, duration=0.05)
STEPS = 450                     # of 1 ms: the sway's start, the push and after it


def _xyzw(wxyz: np.ndarray) -> np.ndarray:
    return np.concatenate([wxyz[1:], wxyz[:1]])


def _states() -> list[dict]:
    """Step the floating plant under the whole-body controller; keep every 50th step's truths."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    motion = make_motion('sway', FLOATING)
    plant.reset_floating(motion.start.q)
    plant.schedule(PUSH)
    controller = WholeBodyController(FLOATING)
    model, data = plant.model, plant.data
    sites = [model.site(f'{leg}_sole').id for leg in LEGS]
    kept = []
    for k in range(STEPS):
        q, v = plant.pinocchio_state()
        t = k * plant.timestep
        plant.step(controller.step(t, q, v, motion.reference(t)).tau)
        if k % 50 == 49 or k == int(PUSH.start / plant.timestep) + 10:
            corners = overlays.sole_corners(model, data)
            kept.append({
                'base': np.concatenate([data.qpos[:3], _xyzw(data.qpos[3:7])]),
                'q': data.qpos[7:].copy(), 'wrenches': plant.foot_wrenches.copy(),
                'push': plant.push_acting, 'com': data.subtree_com[0].copy(),
                'touching': corners[corners[:, 2] < 1e-3],
                'centres': [centre_of_pressure(*np.split(plant.sole_wrenches[f], 2),
                                               data.site_xpos[s]) for f, s in enumerate(sites)],
                'zmp': zero_moment_point(plant.contacts), 'torso': data.qpos[:3].copy()})
    return kept


@pytest.fixture(scope='module')
def states() -> list[dict]:
    return _states()


def test_the_marks_are_mujocos_com_support_pressure_centres_and_zmp(states):
    marks = BalanceMarks(FLOATING)
    for state in states:
        drawn = marks.marks(state['base'], state['q'], state['wrenches'], state['push'])
        json.dumps(drawn)                                   # what /state sends
        np.testing.assert_allclose(drawn['com'], state['com'], atol=2e-6)
        assert len(state['touching']) == 8                  # both soles flat on the floor
        np.testing.assert_allclose(drawn['support'], support_polygon(state['touching']),
                                   atol=2e-6)
        for drawn_centre, centre in zip(drawn['pressure_centres'], state['centres']):
            # The sole's moment point is its site at contact time, a step before site_xpos.
            np.testing.assert_allclose(drawn_centre, centre, atol=1e-5)
        np.testing.assert_allclose(drawn['zmp'], state['zmp'], atol=2e-6)
        np.testing.assert_allclose(drawn['forces'], state['wrenches'][:, :3], atol=1e-3)
        weight = sum(force[2] for force in drawn['forces'])
        assert weight == pytest.approx(9.81 * pin.computeTotalMass(marks.model), rel=0.05)


def test_the_push_is_drawn_while_it_acts_and_not_otherwise(states):
    marks = BalanceMarks(FLOATING)
    pushed = [marks.marks(s['base'], s['q'], s['wrenches'], s['push'])['push'] for s in states]
    acting = [bool(np.any(s['push'])) for s in states]
    assert acting.count(True) == 2 and acting.count(False) >= 5, acting
    for drawn, state, on in zip(pushed, states, acting):
        if not on:
            assert drawn is None
            continue
        np.testing.assert_array_equal(state['push'], PUSH.force)
        tail, tip = push_arrow(PUSH.force, state['torso'])
        np.testing.assert_allclose(drawn['tail'], tail, atol=1e-6)
        np.testing.assert_allclose(drawn['tip'], tip, atol=1e-6)
        assert drawn['label'] == 'push 25 N'


def test_a_foot_in_the_air_has_no_pressure_centre_and_leaves_the_polygon(states):
    state = states[0]
    wrenches = state['wrenches'].copy()
    wrenches[1] = 0.0                                       # the left foot lifted
    drawn = BalanceMarks(FLOATING).marks(state['base'], state['q'], wrenches, np.zeros(3))
    assert drawn['pressure_centres'][1] is None and drawn['pressure_centres'][0] is not None
    right = state['touching'][:4]                           # sole_corners: right foot first
    np.testing.assert_allclose(drawn['support'], support_polygon(right), atol=2e-6)
    np.testing.assert_allclose(drawn['zmp'], drawn['pressure_centres'][0], atol=1e-6)
    lifted = BalanceMarks(FLOATING).marks(state['base'], state['q'], np.zeros((2, 6)),
                                          np.zeros(3))
    assert lifted['zmp'] is None and lifted['support'] == []


def test_marks_are_for_the_floating_base_only():
    with pytest.raises(ValueError, match="not 'floating'"):
        BalanceMarks(CONFIG.robot)
