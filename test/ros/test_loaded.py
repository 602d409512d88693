"""
The pipeline on a loaded machine: two busy loops beside it, in lockstep and in realtime.

Issue 19, item 9, on the machine as users load it: two processes spinning `while True`
share the two cores with the three nodes (real processes over Fast DDS). Truths: the loss
lines of :data:`bench/stress_lockstep.py`'s reading (a lockstep run whose nodes live from
its first step to its last has none: sim time waits for a slow controller, which is no
loss); the description's limits (positions + the hard-stop margin + 1 deg, the velocity
limit), which a starved realtime run must keep by holding its posture instead of flailing;
the plant's own count of what its realtime steps applied, every step counted once; and the
throttle of repeated lines (at most one a second per condition).
"""

from __future__ import annotations

import contextlib
import re
import subprocess
import sys
import threading
from typing import Iterator

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from biped_control import load_config
from biped_control.ros.interface import JOINT_STATES, ns_from_time
from helpers.node_args import ros_args
from helpers.ros_harness import probe_node, processes

# Serial: the load is the busy loops it starts, not another test's.
pytestmark = [pytest.mark.timeout(240), pytest.mark.slow, pytest.mark.serial]

PLANNER, CONTROLLER, PLANT = (
    'biped_control.ros.planner_node', 'biped_control.ros.controller_node', 'biped_sim.plant_node')
CONFIG = load_config()
LOWER = np.tile(CONFIG.robot.lower_limits, 2)
UPPER = np.tile(CONFIG.robot.upper_limits, 2)
BOUND = np.radians(CONFIG.plant.hard_stop_margin_deg + 1.0)
WAIT = 180.0            # s (wall): two busy loops slow everything down
#: The lines of a peer loss (bench/stress_lockstep.py reads the same).
LOSS = re.compile(r'\b(controller|plant) \S+ lost: |no controller matched|controller not '
                  r'matched|no controller: holding|lockstep again|re-engaging at t|standby: '
                  r'plant|answers another plant|commands go nowhere')
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


@contextlib.contextmanager
def busy_loops(count: int = 2) -> Iterator[None]:
    """Run `count` processes that spin on a core each; kill them on the way out."""
    loops = [subprocess.Popen([sys.executable, '-c', 'while True: pass'],
                              stdin=subprocess.DEVNULL) for _ in range(count)]
    try:
        yield
    finally:
        for loop in loops:
            loop.kill()
        for loop in loops:
            loop.wait()


_STAMPED = re.compile(r'^\[\w+\] \[(\d+\.\d+)\] ', re.MULTILINE)


def lines_before(log: str, wall: float) -> str:
    """Return the lines of a node's log stamped (ROS's wall-clock stamp) before `wall` [s]."""
    out = []
    for line in log.splitlines():
        stamp = _STAMPED.match(line)
        if stamp is None or float(stamp.group(1)) < wall:
            out.append(line)
        else:
            break
    return '\n'.join(out)


def test_lockstep_beside_two_busy_loops_loses_no_peer_and_ends(tmp_path):
    with busy_loops(), processes(tmp_path) as start:
        planner = start(PLANNER, *ros_args())
        controller = start(CONTROLLER, *ros_args())
        plant = start(PLANT, *ros_args(end_time=2.0))
        plant.wait_for_log('end_time reached', timeout=WAIT)
        plant.stop()                        # its summary comes as it stops
        logs = {node.name: node.log() for node in (planner, controller, plant)}
    end = re.search(r'^\[INFO\] \[(\d+\.\d+)\] \[mujoco_plant\]: end_time reached at '
                    r't = 2\.000 s: real-time factor [\d.]+ \(sim 2\.000 s in wall [\d.]+ s, '
                    r'2000 steps\)', logs[plant.name], re.MULTILINE)
    assert end, logs[plant.name][-3000:]
    # The run is what every node logged before the plant's last step: after it, the plant's
    # leaving is the run's end, no loss.
    for name, log in logs.items():
        losses = LOSS.findall(lines_before(log, float(end.group(1))))
        assert not losses, f'{name}: a false peer loss under load: {losses}\n{log[-3000:]}'


def test_realtime_beside_two_busy_loops_holds_instead_of_flailing(tmp_path):
    rows: list[tuple[int, np.ndarray, np.ndarray]] = []
    lock = threading.Lock()

    def on_state(msg: JointState) -> None:
        with lock:
            rows.append((ns_from_time(msg.header.stamp), np.array(msg.position),
                         np.array(msg.velocity)))
    with busy_loops(), processes(tmp_path) as start, probe_node('loaded_probe') as node:
        node.create_subscription(JointState, JOINT_STATES, on_state, PROBE_QOS)
        start(PLANNER, *ros_args())
        start(CONTROLLER, *ros_args())
        plant = start(PLANT, *ros_args(mode='realtime', end_time=4.0))
        plant.wait_for_log('end_time reached', timeout=WAIT)
        plant.stop()                        # its summary comes as it stops
        log = plant.log()
    with lock:
        q = np.array([row[1] for row in rows])
        qd = np.array([row[2] for row in rows])
    assert len(q) > 1000, f'{len(q)} states heard'
    excursion = np.max(np.maximum(q - UPPER, LOWER - q))
    assert excursion < BOUND, f'{np.degrees(excursion):.2f} deg past a joint limit'
    speed = np.abs(qd).max()
    assert speed < CONFIG.robot.joint_velocity_limit, f'{speed:.2f} rad/s'
    # Every step counted once in the plant's own account of what it applied.
    counted = re.search(r'realtime commands: ([\d.]+) % of (\d+) steps with a fresh command '
                        r'\(the answer to the state just before\), (\d+) with an older '
                        r'answer, (\d+) held without a command', log)
    assert counted, log[-3000:]
    share, steps, older, held = (float(counted.group(1)), int(counted.group(2)),
                                 int(counted.group(3)), int(counted.group(4)))
    assert 3800 <= steps <= 4000, steps
    # The share is printed to 0.1 %: the fresh count it stands for is known to 0.05 % of the
    # steps (2 of 4,000), plus one for rounding.
    assert abs(share / 100 * steps + older + held - steps) <= 0.0005 * steps + 1
    late = re.search(r'late steps (\d+)', log)
    assert late and int(late.group(1)) == held, log[-2000:]
    # Repeated conditions throttled: at most one line a second of each, over a 4 s run.
    for condition in ('hold released', 'no command for', 'behind real time'):
        count = log.count(condition)
        assert count <= 8, f'{count} lines of {condition!r}'
