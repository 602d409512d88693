"""
The recorder under faults injected from outside: a full disk, a second writer, sim time.

Truths: on a real 2 MB tmpfs the recorder stops at once with one line naming the bag file
and "no space left on device", exits 1 without a traceback, and leaves a bag that rosbags
opens, holding exactly the first messages sent; a second publisher of `joint_states` with
unrelated stamps (a fake plant) gives no stamp gaps, because gaps are counted per writer,
while a message really missing from one writer still counts; with ``--use-sim-time`` each
message is logged at the sim time of the `/clock` sample sent just before it.
"""

from __future__ import annotations

import signal
import subprocess
import time

import numpy as np
import pytest
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from helpers.ros_harness import probe_node, processes, wait_until
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from biped_control.ros import interface as ri

pytestmark = pytest.mark.timeout(90)

MODULE = 'biped_control.cli.bag_recorder'
QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
NAMES = [f'{leg}_{joint}' for leg in ('right', 'left')
         for joint in ('hip_pitch', 'hip_yaw', 'hip_roll', 'knee', 'ankle')]


@pytest.fixture
def small_disk(tmp_path):
    """Yield a directory on a fresh 2 MB tmpfs (needs mount rights; skipped without)."""
    mount = tmp_path / 'disk'
    mount.mkdir()
    done = subprocess.run(['mount', '-t', 'tmpfs', '-o', 'size=2m', 'tmpfs', str(mount)],
                          capture_output=True, text=True)
    if done.returncode != 0:
        pytest.skip(f'cannot mount a 2 MB tmpfs here: {done.stderr.strip()}')
    try:
        yield mount
    finally:
        subprocess.run(['umount', '-l', str(mount)], check=False)


def test_a_full_disk_stops_the_recorder_in_one_line_and_leaves_a_readable_bag(
        tmp_path, small_disk):
    bag = small_disk / 'bag'
    sent = []
    with probe_node('disk_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), ri.TORQUE_TERMS)
        recorder.wait_for_log('recording 1 topics to')
        pub = node.create_publisher(Float64MultiArray, ri.TORQUE_TERMS, QOS)
        wait_until(lambda: pub.get_subscription_count() >= 1, 10.0, 'the recorder')
        recorder.wait_for_log('publisher matched')
        begin = time.monotonic()
        k = 0
        # 16 kB messages at ~500/s until the recorder gives up: a 2 MB disk fills in < 1 s.
        while recorder.proc.poll() is None and time.monotonic() < begin + 30.0:
            msg = Float64MultiArray(data=np.full(2000, float(k)).tolist())
            pub.publish(msg)
            sent.append(msg)
            k += 1
            time.sleep(0.002)
        took = time.monotonic() - begin
        code = recorder.stop(signal.SIGINT)
        log = recorder.log()
    assert code == 1, log
    assert 'Traceback' not in log, log
    lines = [line for line in log.splitlines() if 'no space left on device' in line]
    assert len(lines) == 1, log
    assert str(bag / 'bag.mcap') in lines[0] and 'stopped recording' in lines[0]
    print(f'disk full: recorder stopped after {took:.2f} s and {len(sent)} messages sent')
    assert (bag / 'metadata.yaml').is_file(), log
    with Reader(bag) as reader:      # rosbags: needs metadata.yaml and the summary
        kept = [deserialize_message(bytes(raw), Float64MultiArray)
                for _, _, raw in reader.messages()]
        assert reader.message_count == len(kept)
    assert 0 < len(kept) < len(sent)
    assert kept == sent[:len(kept)]


def test_a_second_writer_of_joint_states_does_not_fake_gaps(tmp_path):
    n = 300
    missing = 150   # one real gap, in the real plant's stream
    with probe_node('plant_probe') as plant, probe_node('fake_plant') as fake, \
            processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(tmp_path / 'bag'), 'joint_states', '--no-robot')
        recorder.wait_for_log('recording 1 topics to')
        real = plant.create_publisher(JointState, ri.JOINT_STATES, QOS)
        stray = fake.create_publisher(JointState, ri.JOINT_STATES, QOS)
        wait_until(lambda: real.get_subscription_count() >= 1
                   and stray.get_subscription_count() >= 1, 10.0, 'the recorder')
        recorder.wait_for_log('/joint_states: publisher matched (2 in all)')
        wall = time.time_ns()
        for k in range(n):
            zeros = np.zeros(10)
            if k != missing:
                real.publish(ri.joint_state(NAMES, k * 1_000_000, zeros, zeros, zeros))
            stray.publish(ri.joint_state(NAMES, wall + k * 1_000_000, zeros, zeros, zeros))
        for pub in (real, stray):
            assert pub.wait_for_all_acked(Duration(seconds=15.0))
        recorder.wait_for_log('writer 2 appeared')
        code = recorder.stop(signal.SIGINT)
        log = recorder.log()
    assert code == 0, log
    assert '2 writers, counted apart' in log, log
    assert f'writer 1: {n - 1} messages, 1 stamp gaps (~1 messages missing)' in log, log
    assert f'writer 2: {n} messages, 0 stamp gaps (~0 messages missing)' in log, log
    assert 'gaps: 1' in log


def test_use_sim_time_logs_the_clock_of_each_message(tmp_path):
    bag = tmp_path / 'bag'
    sim = [5_000_000_000 + 7_000_000 * k for k in range(40)]
    with probe_node('sim_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), 'probe_sim', '--use-sim-time')
        recorder.wait_for_log('waiting for topic /probe_sim')
        clock = node.create_publisher(Clock, ri.CLOCK, QOS)
        data = node.create_publisher(String, 'probe_sim', QOS)
        recorder.wait_for_log('recording 1 topics to')
        recorder.wait_for_log('/clock: publisher matched')
        recorder.wait_for_log('/probe_sim: publisher matched')
        for k, t in enumerate(sim):
            clock.publish(Clock(clock=ri.time_from_ns(t)))
            time.sleep(0.01)
            data.publish(String(data=f'm{k}'))
            time.sleep(0.01)
        for pub in (clock, data):
            assert pub.wait_for_all_acked(Duration(seconds=15.0))
        code = recorder.stop(signal.SIGINT)
        log = recorder.log()
    assert code == 0, log
    with Reader(bag) as reader:
        assert [c.topic for c in reader.connections] == ['/probe_sim']   # /clock: time only
        logged = [(deserialize_message(bytes(raw), String).data, t)
                  for _, t, raw in reader.messages()]
    assert logged == [(f'm{k}', t) for k, t in enumerate(sim)]
