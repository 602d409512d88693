"""
The plant node over DDS: a diverged simulation ends it in one line, exit 1; saturation holds.

Truths: the same plant in process (its PlantDiverged line, its states), the description's
limits and ``hard_stop_margin_deg + 1`` degree. Each test fails on the node that let MuJoCo
reset itself and went on publishing the teleported state with exit 0 (a peer answering 1e6
past step 50 made MuJoCo reset at t = 0.096 s).
"""

from __future__ import annotations

import dataclasses
import threading

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.node_args import ros_args
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.config import N_JOINTS, with_changes
from biped_control.ros.interface import (
    EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_QOS, PLAN_QOS, effort_command,
    ns_from_time, plan_message)
from biped_control.scenarios import paper_sweep
from biped_sim.divergence import DIVERGED, PlantDiverged
from biped_sim.floating.plant import FloatingPlant
from biped_sim.plant import MujocoPlant
from biped_sim.study.discussion import quiet_mujoco

PLANT = 'biped_sim.plant_node'
CONFIG = load_config()
ANKLE = CONFIG.robot.joint_names.index('right_ankle')
#: Link masses 1e-4 of the robot's and 1000 N m of disturbance on the right ankle: 1e11
#: rad/s^2 at once, beyond MuJoCo's bound of 1e10 (the plant's parameters allow both).
ABSURD = {'plant_mass_scale': 1e-4,
          'disturbance_amplitude': tuple(1000.0 if k == ANKLE else 0.0 for k in range(10))}
LOWER = np.tile(CONFIG.robot.lower_limits, 2)
UPPER = np.tile(CONFIG.robot.upper_limits, 2)
BOUND = np.radians(CONFIG.plant.hard_stop_margin_deg + 1.0)
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)

pytestmark = pytest.mark.timeout(120)


def in_process_line(plant, damping: float) -> str:
    """Return the [FATAL] line of the passive steps (zero torque + damping) in process."""
    with quiet_mujoco(), pytest.raises(PlantDiverged) as caught:
        for _ in range(100):
            plant.step(-damping * plant.qd)
    return f'[FATAL] [mujoco_plant] {caught.value}'


def _last_line(process) -> str:
    return process.log().strip().splitlines()[-1]


def _peer(probe, answer) -> None:
    """Make `probe` the plant's controller: the sweep as plan, `answer(msg)` per state."""
    probe.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS).publish(
        plan_message(SWEEP))
    probe.create_subscription(JointState, JOINT_STATES, answer, PROBE_QOS)


@pytest.mark.parametrize('mode', ['lockstep', 'realtime'])
def test_a_diverged_lone_plant_ends_in_one_line_exit_1(tmp_path, mode):
    """No controller: passive dynamics, which the absurd load makes diverge at once."""
    plant = MujocoPlant(CONFIG.robot, with_changes(CONFIG.plant, **ABSURD))
    plant.reset(np.zeros(N_JOINTS))
    expected = in_process_line(plant, CONFIG.plant.timeout_damping)
    with processes(tmp_path) as start:
        node = start(PLANT, *ros_args(mode=mode, controller_wait=0.5, **ABSURD))
        assert node.proc.wait(30) == 1, node.log()
    assert _last_line(node) == expected, node.log()
    assert expected.startswith(f'[FATAL] [mujoco_plant] {DIVERGED} at t = 0.0000 s, joint '
                               'right_ankle: Nan, Inf or huge value in QACC')
    assert 'Traceback' not in node.log()


def test_the_floating_plant_node_ends_the_same_way(tmp_path):
    settings = with_changes(CONFIG.plant, **ABSURD)
    plant = FloatingPlant(dataclasses.replace(CONFIG.robot, base='floating'), settings)
    expected = in_process_line(plant, settings.timeout_damping)
    with processes(tmp_path) as start:
        node = start(PLANT, *ros_args(base='floating', controller_wait=0.5, **ABSURD))
        assert node.proc.wait(30) == 1, node.log()
    assert _last_line(node) == expected, node.log()
    assert 'Traceback' not in node.log()


def test_a_matched_controller_s_step_that_diverges_ends_the_plant(tmp_path):
    """Lockstep with a peer answering zeros: the first answer's step ends the run."""
    states: list[int] = []
    plant = MujocoPlant(CONFIG.robot, with_changes(CONFIG.plant, **ABSURD))
    plant.reset(SWEEP.to_rows()[0, 1:1 + N_JOINTS])
    expected = in_process_line(plant, 0.0)
    with processes(tmp_path) as start, probe_node('divergence_peer') as probe:
        commands = probe.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)

        def answer(msg: JointState) -> None:
            states.append(ns_from_time(msg.header.stamp))
            commands.publish(effort_command(np.zeros(N_JOINTS)))

        _peer(probe, answer)
        node = start(PLANT, *ros_args(controller_wait=20.0, controller_name='divergence_peer',
                                      **ABSURD))
        assert node.proc.wait(40) == 1, node.log()
    assert 'controller matched after' in node.log(), node.log()
    assert states == [0], states                   # the state of t = 0, then the end
    assert _last_line(node) == expected, node.log()


def test_a_peer_answering_1e6_past_step_50_is_held_by_the_stops(tmp_path):
    """
    The issue's lockstep case (MuJoCo reset at t = 0.096 s): 2 s within the stops' bound.

    From the sweep's start (every joint on its lower limit) to every upper stop: the longest
    run-up there is, then held.
    """
    rows: list[tuple[int, np.ndarray]] = []
    lock = threading.Lock()
    steps = 2000
    with processes(tmp_path) as start, probe_node('saturating_peer') as probe:
        commands = probe.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)

        def answer(msg: JointState) -> None:
            with lock:
                rows.append((ns_from_time(msg.header.stamp), np.array(msg.position)))
                count = len(rows)
            if count <= steps:
                huge = np.full(N_JOINTS, 1e6 if count > 50 else 0.0)
                commands.publish(effort_command(huge))

        _peer(probe, answer)
        node = start(PLANT, *ros_args(controller_wait=20.0, command_timeout=1.0,
                                      controller_name='saturating_peer'))
        wait_until(lambda: len(rows) > steps, 90, f'{steps} answered states')
        log = node.log()
        assert node.proc.poll() is None, log       # still running
    with lock:
        run = rows[:steps + 1]
    assert [stamp for stamp, _ in run] == [k * 1_000_000 for k in range(steps + 1)]
    q = np.array([position for _, position in run])
    past = np.maximum(np.maximum(q - UPPER, LOWER - q), 0.0).max(axis=0)
    assert np.all(past <= BOUND), np.degrees(past)
    assert np.all(past > BOUND - np.radians(1.1)), np.degrees(past)    # at the stops
    assert 'MuJoCo' not in log and DIVERGED not in log, log
