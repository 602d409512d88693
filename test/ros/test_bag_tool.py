"""
`biped_bag` info, reindex and play, against independent readers and a real recorder.

Truths: `reindex` of a bag file cut at any byte keeps exactly the messages that mcap's own
non-seeking reader finds in the cut file, leaves those bytes where they were, and rosbags
then opens the bag; `info` reports the counts, types, duration and QoS that metadata.yaml
holds, and a bag without metadata.yaml gets one line naming `biped_bag reindex`; `play`
publishes a bag back so that `bag_recorder` records the same bytes on the same topics with
the same offered reliability and durability, no faster than the recording's pace at the given rate,
and with ``--clock`` publishes the bag's own time on /clock.
"""

from __future__ import annotations

import shutil
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest
import yaml
from mcap.exceptions import McapError
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rclpy.serialization import deserialize_message
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import processes
from rosbags.rosbag2 import Reader
from rosgraph_msgs.msg import Clock
from std_msgs.msg import String

from biped_control.bag.mcap_file import scan
from biped_control.bag.reindex import reindex
from biped_control.ros import interface as ri
from biped_control.bag.writer import BagWriter, rosbags_qos
from biped_control.ros.serialized import cdr_bytes

pytestmark = pytest.mark.timeout(120)

NAMES = [f'{leg}_{joint}' for leg in ('right', 'left')
         for joint in ('hip_pitch', 'hip_yaw', 'hip_roll', 'knee', 'ankle')]
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.TRANSIENT_LOCAL)
BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=7,
                         reliability=ReliabilityPolicy.BEST_EFFORT,
                         durability=DurabilityPolicy.VOLATILE)
START = 1_700_000_000_000_000_000   # ns


def bag_tool(*args: str) -> subprocess.CompletedProcess:
    """Run `biped_bag` with `args` and return what it did."""
    return subprocess.run([sys.executable, '-m', 'biped_control.cli.bag', *args],
                          capture_output=True, text=True, timeout=90)


def write_bag(path, n: int = 400) -> dict[str, list[bytes]]:
    """Write a bag of n states and n status strings 1 ms apart, in small chunks."""
    sent: dict[str, list[bytes]] = {'/joint_states': [], '/probe_status': []}
    writer = BagWriter(path, chunk_bytes=8 * 1024, flush_period=60.0)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState', [rosbags_qos(STREAM_QOS)])
    writer.add_topic('/probe_status', 'std_msgs/msg/String', [rosbags_qos(BEST_EFFORT)])
    batch = []
    for k in range(n):
        t = START + k * 1_000_000
        # As Fast DDS sends them (rclpy's serialize_message pads with stray bytes).
        state = cdr_bytes(ri.joint_state(NAMES, k * 1_000_000, np.full(10, k * 1e-3),
                                         np.zeros(10), np.zeros(10)))
        status = cdr_bytes(String(data=f'status {k}'))
        batch += [('/joint_states', t, t, state), ('/probe_status', t + 500, t, status)]
        sent['/joint_states'].append(state)
        sent['/probe_status'].append(status)
    writer.write_batch(batch)
    assert writer.close() == {'/joint_states': n, '/probe_status': n}
    assert writer.error is None
    return sent


def stream_messages(path) -> list[bytes]:
    """Message payloads that mcap's non-seeking reader finds in a possibly cut file."""
    found = []
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Message):
                    found.append(record.data)
        except (McapError, EOFError, ValueError, IndexError, KeyError, struct.error):
            pass  # the cut end: an unfinished record
    return found


def rosbags_messages(bag) -> list[bytes]:
    """Every payload in log-time order, read by rosbags (needs metadata and summary)."""
    with Reader(bag) as reader:
        return [bytes(raw) for _, _, raw in reader.messages()]


def test_reindex_keeps_what_a_cut_file_holds_in_place(tmp_path):
    whole = tmp_path / 'whole'
    write_bag(whole)
    data = (whole / 'whole.mcap').read_bytes()
    cuts = sorted({*np.linspace(200, len(data) - 1, 13).astype(int).tolist(), len(data) // 2})
    for cut in cuts:
        bag = tmp_path / f'cut{cut}'
        bag.mkdir()
        path = bag / 'whole.mcap'
        path.write_bytes(data[:cut])
        expected = stream_messages(path)
        complete = scan(path).data_end
        done = bag_tool('reindex', str(bag))
        assert done.returncode == 0, done.stderr
        assert rosbags_messages(bag) == expected, f'cut at {cut}'
        assert path.read_bytes()[:complete] == data[:complete]   # the chunks stay in place
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        assert meta['rosbag2_bagfile_information']['message_count'] == len(expected)
    # A closed bag reindexes to the same contents.
    before = rosbags_messages(whole)
    assert reindex(whole).messages == len(before)
    assert rosbags_messages(whole) == before


def test_info_reports_the_bag_like_ros2_bag_info(tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag)
    done = bag_tool('info', str(bag))
    assert done.returncode == 0, done.stderr
    out = done.stdout
    assert 'Storage id:        mcap' in out and 'ROS Distro:        jazzy' in out
    assert 'Duration:          0.399000500s' in out
    assert 'Messages:          800' in out
    assert ('Topic: /joint_states | Type: sensor_msgs/msg/JointState | Count: 400 | '
            'Serialization Format: cdr') in out
    assert 'QoS: reliable, transient_local, keep_last 5000' in out
    assert 'QoS: best_effort, volatile, keep_last 7' in out
    (bag / 'metadata.yaml').unlink()
    done = bag_tool('info', str(bag))
    assert done.returncode == 1
    assert done.stderr.count('\n') == 1 and f'biped_bag reindex {bag}' in done.stderr


def test_play_publishes_the_bag_back_with_its_qos_and_pace(tmp_path):
    bag, again = tmp_path / 'bag', tmp_path / 'again'
    sent = write_bag(bag)
    rate = 0.25     # slow enough for the recorder to find the best-effort topic in time
    with processes(tmp_path) as start:
        recorder = start('biped_control.cli.bag_recorder', '-o', str(again), 'joint_states',
                         'probe_status', '--no-robot')
        recorder.wait_for_log('waiting for topic /probe_status')
        begin = time.monotonic()
        # The recorder reads volatile (as ros2 bag record, to hear volatile writers too): it
        # gets what the player publishes once their endpoints have matched, so the player
        # waits a moment first, as ros2 bag play --delay does.
        player = start('biped_control.cli.bag', 'play', str(bag), '--rate', str(rate),
                       '--delay', '2.0')
        player.proc.wait(60)
        took = time.monotonic() - begin
        assert player.proc.returncode == 0, player.log()
        assert 'played 800 messages' in player.log()
        assert recorder.stop(signal.SIGINT) == 0, recorder.log()
    with Reader(again) as reader:
        got: dict[str, list[bytes]] = {c.topic: [] for c in reader.connections}
        for connection, _, raw in reader.messages():
            got[connection.topic].append(bytes(raw))
        qos = {c.topic: c.ext.offered_qos_profiles[0] for c in reader.connections}
    assert got['/joint_states'] == sent['/joint_states']
    # Best effort and volatile: found a moment after play began, and it may drop on a busy
    # machine; what arrives is in order and unchanged (Fast DDS pads a string's payload to 4
    # bytes, so the messages are compared, not the bytes).
    texts = [deserialize_message(raw, String).data for raw in sent['/probe_status']]
    status = [deserialize_message(raw, String).data for raw in got['/probe_status']]
    assert status and all(text in texts for text in status)
    order = [texts.index(text) for text in status]
    assert order == sorted(order)
    # Discovery tells a reader the writer's reliability and durability, not its depth.
    assert (qos['/joint_states'].reliability.name, qos['/joint_states'].durability.name) == (
        'RELIABLE', 'TRANSIENT_LOCAL')
    assert (qos['/probe_status'].reliability.name, qos['/probe_status'].durability.name) == (
        'BEST_EFFORT', 'VOLATILE')
    assert took >= 2.0 + 0.399 / rate, f'played 0.4 s of bag in {took:.3f} s at rate {rate}'


def test_play_refuses_what_the_bag_lacks_in_one_line(tmp_path):
    bag = tmp_path / 'bag'
    write_bag(bag, n=5)
    done = bag_tool('play', str(bag), '--topics', '/nothing')
    assert done.returncode == 2
    assert done.stderr.strip() == 'biped_bag: error: --topics: not in the bag: /nothing'
    done = bag_tool('play', str(bag), '--delay', '-1')
    assert done.returncode == 2
    assert done.stderr.strip() == 'biped_bag: error: --delay: must be >= 0, got -1.0'
    shutil.rmtree(bag)
    done = bag_tool('play', str(bag))
    assert done.returncode == 1 and done.stderr.count('\n') == 1


def test_play_with_clock_publishes_the_bag_time(tmp_path):
    bag, again = tmp_path / 'bag', tmp_path / 'again'
    write_bag(bag)
    with processes(tmp_path) as start:
        recorder = start('biped_control.cli.bag_recorder', '-o', str(again), '/clock',
                         '--no-robot')
        recorder.wait_for_log('recording 1 topics to')
        player = start('biped_control.cli.bag', 'play', str(bag), '--rate', '0.25', '--clock',
                       '200', '--topics', '/probe_status')
        player.proc.wait(60)
        assert player.proc.returncode == 0, player.log()
        assert recorder.stop(signal.SIGINT) == 0, recorder.log()
    with Reader(again) as reader:
        clock = [deserialize_message(bytes(raw), Clock).clock for _, _, raw in reader.messages()]
    times = [c.sec * 10**9 + c.nanosec for c in clock]
    # 1.6 s of playback at 200 Hz; the bag's own time, from its start to its end.
    assert len(times) > 50, times
    assert all(START <= t <= START + 400_000_000 for t in times), times
    assert times == sorted(times)
