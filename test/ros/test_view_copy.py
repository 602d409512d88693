"""
The plant's copy of its state for live viewers: `view/joint_states`, a few dozen a second.

Truths, over DDS with the real pipeline (lockstep: thousands of states a second): a reader of
`view/joint_states` gets at most `view_rate` messages a second of wall time, each one a
state the plant also published on `joint_states` (same stamp, same positions, bit for bit);
with ``view_rate: 0`` there is no such writer at all.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from biped_control.contracts.topics import JOINT_STATES, VIEW_JOINT_STATES
from biped_control.ros.interface import ns_from_time
from biped_control.ros.view_copy import VIEW_QOS
from helpers.node_args import ros_args
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.timeout(180)]

PLANNER, CONTROLLER, PLANT = (
    'biped_control.ros.planner_node', 'biped_control.ros.controller_node', 'biped_sim.plant_node')
RATE = 20.0                 # Hz: the view_rate asked of the plant
END_TIME = 8.0              # s of sim time: a few seconds of wall time in lockstep
#: Every state, however long the test process stalls (the plant waits for this reader).
ALL_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=100000,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)


class _Rows:
    """Every message of one JointState topic: (wall time, stamp [ns], positions)."""

    def __init__(self, node, topic: str, qos: QoSProfile) -> None:
        self.rows: list[tuple[float, int, np.ndarray]] = []
        self._lock = threading.Lock()
        node.create_subscription(JointState, topic, self._on, qos)

    def _on(self, msg: JointState) -> None:
        with self._lock:
            self.rows.append((time.monotonic(), ns_from_time(msg.header.stamp),
                              np.array(msg.position)))

    def snapshot(self) -> list:
        with self._lock:
            return list(self.rows)


def test_a_viewer_gets_at_most_view_rate_copies_of_the_plants_own_states(tmp_path):
    with processes(tmp_path) as start, probe_node('view_probe') as node:
        states = _Rows(node, JOINT_STATES, ALL_QOS)
        view = _Rows(node, VIEW_JOINT_STATES, VIEW_QOS)
        start(PLANNER, *ros_args())
        start(CONTROLLER, *ros_args())
        plant = start(PLANT, *ros_args(view_rate=RATE, end_time=END_TIME))
        plant.wait_for_log('end_time reached', timeout=120)
        time.sleep(0.3)
        every, copies = states.snapshot(), view.snapshot()
    assert len(every) > 1000, len(every)
    assert len(copies) >= 5, f'{len(copies)} copies'
    walls = np.array([wall for wall, _, _ in copies])
    span = walls[-1] - walls[0]
    # A period of 1/RATE between copies (one delivered late may be followed by one early).
    assert len(copies) - 1 <= RATE * span + 2, (len(copies), span)
    assert len(copies) < len(every) / 20
    by_stamp = {stamp: q for _, stamp, q in every}
    for _, stamp, q in copies:
        assert stamp in by_stamp, stamp
        np.testing.assert_array_equal(q, by_stamp[stamp])
    print(f'{len(every)} states, {len(copies)} copies over {span:.2f} s wall '
          f'({(len(copies) - 1) / span:.1f} a second, view_rate {RATE:g})')


def test_view_rate_0_has_no_viewer_copy(tmp_path):
    with processes(tmp_path) as start, probe_node('view_probe_off') as node:
        states = _Rows(node, JOINT_STATES, ALL_QOS)
        start(PLANNER, *ros_args())
        start(CONTROLLER, *ros_args())
        start(PLANT, *ros_args(view_rate=0.0))
        wait_until(lambda: len(states.snapshot()) > 10, 60, 'the run under way')
        assert node.count_publishers(VIEW_JOINT_STATES) == 0
        assert node.count_publishers(JOINT_STATES) == 1
