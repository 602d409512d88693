"""
A reader of `joint_states` that can never match the plant's volatile writer does not hold it.

A transient-local reader of the volatile states (an echo or a recorder asking for latched
data) is in the graph but never matched. Counted among the readers the controller's match
waits for, it kept a lockstep plant from ever taking its controller: after its
controller_wait the plant ran lone, passive dynamics at real time, until that reader left
(a lockstep plant "started 61 s late"). Named as the plant's recorder, it is waited for, and
the plant says once why it can never match.
"""

from __future__ import annotations

import time

import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from biped_control.ros.interface import JOINT_STATES
from helpers import REPO
from helpers.ros_harness import probe_node, processes

pytestmark = pytest.mark.timeout(180)

PARAMS = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
PLANNER, CONTROLLER, PLANT = ('biped_control.ros.planner_node',
                              'biped_control.ros.controller_node', 'biped_sim.plant_node')
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: rmw's warning when the plant learns of the latched reader: from then on it is in its graph.
INCOMPATIBLE = "New subscription discovered on topic 'joint_states', requesting incompatible QoS"


def test_a_latched_reader_of_the_states_does_not_keep_the_plant_from_its_controller(tmp_path):
    """The plant knows the latched reader before its controller comes: lockstep all the same."""
    with probe_node('latched_probe') as probe:
        probe.create_subscription(JointState, JOINT_STATES, lambda _msg: None, LATCHED)
        with processes(tmp_path) as start:
            plant = start(PLANT, *PARAMS, '-p', 'end_time:=0.5', '-p', 'controller_wait:=60.0')
            plant.wait_for_log(INCOMPATIBLE, 60)
            start(PLANNER, *PARAMS)
            start(CONTROLLER, *PARAMS)
            log = plant.wait_for_log('end_time reached', 120)
    assert 'controller matched after' in log, log
    assert 'no controller matched' not in log, log


def test_a_recorder_that_reads_the_states_latched_is_named_as_such(tmp_path):
    """Named as the plant's recorder, the latched reader is waited for, with one line why."""
    with probe_node('latched_recorder') as probe:
        probe.create_subscription(JointState, JOINT_STATES, lambda _msg: None, LATCHED)
        with processes(tmp_path) as start:
            plant = start(PLANT, *PARAMS, '-p', 'recorder:=latched_recorder')
            plant.wait_for_log('can never serve', 60)
            time.sleep(2.0)                 # still waiting, and said so once
            log = plant.log()
    line = next(line for line in log.splitlines() if 'can never serve' in line)
    assert ('latched_recorder reads /joint_states as RELIABLE + TRANSIENT_LOCAL, which this '
            "plant's RELIABLE + VOLATILE writer can never serve") in line, line
    assert log.count('can never serve') == 1, log
    assert 'starting at' not in log, log
