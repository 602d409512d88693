"""
Any robot from its URDF in the in-process closed loop: the paper's law on its exact model.

The plant is MuJoCo on the robot's reduced URDF, the controller computed torque on
Pinocchio's model of the same text (:mod:`biped_sim.closed_loop`). Truths: the analytic
quintic the robot tracks (within 1 mrad, the issue's bound for the exact model); each joint's
effort limit from the URDF, which bounds what the plant applies and what the law asks for;
the velocity limits, which refuse a sweep too fast for the robot by the joint's name.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from biped_control import load_config
from biped_control.any_robot import load_urdf
from biped_control.any_robot.motions import home_posture, sweep
from biped_control.trajectory import TrajectoryLimitError
from biped_sim.closed_loop import run_closed_loop
from biped_sim.plant import MujocoPlant
from helpers.example_robots import EXAMPLES

CONFIG = load_config()
TRACKING = 1e-3          # rad: the exact model's tracking bound


@pytest.fixture(params=EXAMPLES, ids=lambda example: example.name, scope='module')
def robot(request):
    example = request.param
    return load_urdf(example.path, joints=example.joints, hold=example.hold)


def test_each_robot_tracks_its_sweep_within_a_milliradian(robot):
    plan = sweep(robot, 2.0)
    result = run_closed_loop(plan, 2.5, robot=robot)
    assert result.joint_names == robot.joint_names
    np.testing.assert_allclose(result.q[0], home_posture(robot), rtol=0, atol=0)
    worst = np.abs(result.error).max()
    assert worst < TRACKING, worst
    # The robot moved as planned: the end is the sweep's goal, at rest.
    np.testing.assert_allclose(result.q[-1], plan.sample(2.5)[0], rtol=0, atol=TRACKING)
    efforts = np.array([joint.effort for joint in robot.joints])
    assert np.all(np.abs(result.terms[:, 3]) <= efforts)


def test_the_plant_clamps_each_joint_to_its_own_effort_limit(robot):
    plant = MujocoPlant.of_urdf(robot, CONFIG.plant)
    plant.reset(home_posture(robot))
    n = len(robot.joints)
    clamped = plant.step(np.full(n, 1e6)).copy()
    assert clamped.all()
    np.testing.assert_array_equal(plant.command, [joint.effort for joint in robot.joints])
    clamped = plant.step(np.full(n, -1e-3))
    assert not clamped.any()


def test_one_joint_at_its_own_effort_limit_engages_its_own_drive(robot):
    # A drive at its limit gets its own joint's armature, dt L_j / no_load_speed (a UR5 whose
    # one joint reached its limit while the others did not ended its plant with a ValueError).
    plant = MujocoPlant.of_urdf(robot, CONFIG.plant)
    plant.reset(home_posture(robot))
    efforts = np.array([joint.effort for joint in robot.joints])
    own = CONFIG.plant.timestep * efforts / CONFIG.plant.no_load_speed
    tau = np.zeros(len(efforts))
    tau[0] = 10.0 * efforts[0]
    for _ in range(50):
        clamped = plant.step(tau)
        assert clamped.tolist() == [True] + [False] * (len(efforts) - 1)
        armature = plant.model.dof_armature
        assert armature[0] == pytest.approx(own[0])
        engaged = armature != 0.0
        np.testing.assert_allclose(armature[engaged], own[engaged], rtol=1e-12)
    assert plant.command[0] == efforts[0] and np.abs(plant.data.qvel[0]) > 0.0


def test_a_sweep_too_fast_for_the_robot_is_refused_naming_the_joint(robot):
    # A rest-to-rest quintic over T peaks at 15/8 of its mean speed: the shortest sweep
    # within every joint's velocity limit takes 15/8 max(span_j / limit_j).
    spans = np.array([0.25 * (j.upper - j.lower) for j in robot.joints])
    limits = np.array([j.velocity for j in robot.joints])
    shortest = 15.0 / 8.0 * np.max(spans / limits)
    fastest = robot.joint_names[int(np.argmax(spans / limits))]
    sweep(robot, 1.01 * shortest)
    with pytest.raises(TrajectoryLimitError, match=rf'^{fastest} at t=.*: velocity'):
        sweep(robot, 0.9 * shortest)


def test_the_studies_mass_scales_are_refused_for_a_robot_from_its_urdf(robot):
    with pytest.raises(ValueError, match="plant_mass_scale: 0.8 scales the paper's biped"):
        run_closed_loop(sweep(robot, 3.0), 0.1, robot=robot,
                        plant=dataclasses.replace(CONFIG.plant, plant_mass_scale=0.8))
    with pytest.raises(ValueError, match="model_mass_scale: 1.2 scales the paper's biped"):
        run_closed_loop(sweep(robot, 3.0), 0.1, robot=robot,
                        controller=dataclasses.replace(CONFIG.controller, model_mass_scale=1.2))
