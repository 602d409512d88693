"""
bag_recorder as a real process over Fast DDS, fed by a probe node of the test.

Truths checked: every requested topic is in the bag with its type; the counts are exact; each
recorded message is byte for byte the CDR serialisation of what the probe published (raw
recording, no re-encoding); a plan latched before the recorder started is recorded;
metadata.yaml is version 9 (`ros_distro: jazzy`) with the offered QoS profiles and each
type's RIHS01 hash, which the MCAP channels carry too (`topic_type_hash`, as rosbag2 0.26);
the file's log times never go back in file order (what `mcap doctor --strict-message-order`
checks); SIGINT and SIGTERM both close the bag within 5 s; a skipped stamp is counted and
logged as a gap; a burst at the probe's full speed on three topics is recorded completely; an
existing output directory is refused; after SIGKILL, the closed chunks are still readable by
a non-seeking MCAP reader, at most ~0.5 s is lost, and `biped_bag reindex` makes the bag open
in rosbags and in the report again. The bags are read back with two independent readers:
`mcap` and `rosbags`.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from helpers.ros_harness import probe_node, processes, wait_until
from rosbags.rosbag2 import Reader
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String

from biped_control.bag.analysis import BagError, read_run
from biped_control.ros import interface as ri
from biped_control.bag.writer import BagWriter, rosbags_qos
from biped_control.bag.qos_match import adapted_policies
from biped_control.bag.stamps import StampGaps, header_stamp_ns

pytestmark = pytest.mark.timeout(60)

MODULE = 'biped_control.cli.bag_recorder'
NAMES = ['right_hip_pitch', 'right_hip_yaw', 'right_hip_roll', 'right_knee', 'right_ankle',
         'left_hip_pitch', 'left_hip_yaw', 'left_hip_roll', 'left_knee', 'left_ankle']
STEP_NS = 1_000_000  # 1 ms, the plant's default timestep
#: The probe's publishers keep every sample until it is acknowledged, so the tests measure the
#: recorder, not Fast DDS; transient-local, which the recorder's volatile readers of the
#: streams hear as they hear the pipeline's volatile writers (its bag names the writers' QoS).
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL)


# -- helpers --------------------------------------------------------------------------------
def state(k: int) -> JointState:
    """Joint state number k: stamp k ms, values depending on k."""
    return ri.joint_state(NAMES, k * STEP_NS, *[np.full(10, k * 1e-3 + j) for j in range(3)])


def command(k: int) -> Float64MultiArray:
    return ri.effort_command(np.linspace(-1.0, 1.0, 10) * k)


def plan() -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=ri.KNOT_LABEL, size=2, stride=62),
                      MultiArrayDimension(label=ri.ROW_LABEL, size=31, stride=31)]
    msg.data = [float(i) for i in range(62)]
    return msg


def read_mcap(bag: Path) -> tuple[dict[str, str], dict[str, list[bytes]]]:
    """(topic -> schema name, topic -> message payloads) read with the `mcap` library."""
    [path] = bag.glob('*.mcap')
    types: dict[str, str] = {}
    data: dict[str, list[bytes]] = {}
    with path.open('rb') as stream:
        reader = make_reader(stream)
        summary = reader.get_summary()
        for channel in summary.channels.values():
            types[channel.topic] = summary.schemas[channel.schema_id].name
            data[channel.topic] = []
        for _, channel, message in reader.iter_messages(log_time_order=False):
            data[channel.topic].append(message.data)
    return types, data


def log_times_in_file_order(bag: Path) -> list[int]:
    """Return the log times of every message in the order the file stores them."""
    [path] = bag.glob('*.mcap')
    with path.open('rb') as stream:
        return [message.log_time for record in StreamReader(stream).records
                if isinstance(record, Message) for message in [record]]


def rosidl_hash(msgtype: str) -> str:
    """Return the RIHS01 hash rosidl generated for an action's type (its .json)."""
    package, kind, name = msgtype.split('/')
    path = Path(sys.prefix) / 'share' / package / kind / f"{name.split('_')[0]}.json"
    hashes = json.loads(path.read_text())['type_hashes']
    return next(h['hash_string'] for h in hashes if h['type_name'] == msgtype)


def read_rosbags(bag: Path) -> tuple[dict[str, str], dict[str, list[bytes]], list]:
    """(topic -> type, topic -> payloads, connections) read with `rosbags` (uses metadata)."""
    with Reader(bag) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        data: dict[str, list[bytes]] = {c.topic: [] for c in reader.connections}
        for connection, _, raw in reader.messages():
            data[connection.topic].append(bytes(raw))
        return types, data, list(reader.connections)


def read_unfinished(path: Path) -> dict[str, int]:
    """Messages per topic recovered by a non-seeking read of a possibly truncated MCAP file."""
    channels: dict[int, str] = {}
    counts: dict[str, int] = {}
    with path.open('rb') as stream:
        try:
            for record in StreamReader(stream).records:
                if isinstance(record, Channel):
                    channels[record.id] = record.topic
                elif isinstance(record, Message):
                    topic = channels[record.channel_id]
                    counts[topic] = counts.get(topic, 0) + 1
                elif isinstance(record, Schema):
                    pass
        except (McapError, EOFError, ValueError, IndexError, KeyError):
            pass  # the truncated end: an unfinished chunk or record
    return counts


def publisher(node, msg_type, topic: str, qos: QoSProfile):
    return node.create_publisher(msg_type, topic, qos)


def wait_matched(recorder, *publishers, timeout: float = 10.0) -> None:
    """
    Wait until the recorder and the publishers have matched, in both directions.

    The writer side (`get_subscription_count`) may match before the reader side; samples
    published in between are dropped by the reader, so the recorder's own log is awaited.
    """
    wait_until(lambda: all(p.get_subscription_count() >= 1 for p in publishers), timeout,
               'the probe publishers to match the recorder')
    for pub in publishers:
        recorder.wait_for_log(f'{pub.topic_name}: publisher matched', timeout)


def wait_acked(*publishers, timeout: float = 15.0) -> None:
    """Wait until the recorder acknowledged every sample (a resend waits for a heartbeat)."""
    for pub in publishers:
        assert pub.wait_for_all_acked(Duration(seconds=timeout)), 'samples not acknowledged'


def stop_timed(process, sig: int) -> tuple[int, float, str]:
    """Signal the process; return its exit code, the seconds it took and its output."""
    start = time.monotonic()
    code = process.stop(sig)
    return code, time.monotonic() - start, process.log_path.read_text(errors='replace')


# -- tests ----------------------------------------------------------------------------------
def test_records_pipeline_topics_exactly_on_sigint(tmp_path):
    bag = tmp_path / 'bag'
    n = 300
    with probe_node('recorder_probe') as node, processes(tmp_path) as start:
        plan_pub = publisher(node, Float64MultiArray, ri.JOINT_REFERENCE, ri.PLAN_QOS)
        plan_pub.publish(serialize_message(plan()))  # latched before the recorder exists
        # Started as the launch tool starts nodes: the parameter file sets use_sim_time, and
        # nothing publishes /clock here (the recorder's own timers run on the wall clock).
        recorder = start(MODULE, '-o', str(bag), '--ros-args', '--params-file',
                         'config/biped.yaml')
        recorder.wait_for_log('recording 11 topics to')
        states = publisher(node, JointState, ri.JOINT_STATES, PROBE_QOS)
        commands = publisher(node, Float64MultiArray, ri.EFFORT_COMMANDS, PROBE_QOS)
        wait_matched(recorder, plan_pub, states, commands)
        # Published as serialized bytes: the bag must hold these very bytes, padding included
        # (serialize_message leaves CDR alignment padding uninitialised; a re-encoding
        # recorder would not reproduce it).
        sent_states = [serialize_message(state(k)) for k in range(n)]
        sent_commands = [serialize_message(command(k)) for k in range(n)]
        for raw_state, raw_command in zip(sent_states, sent_commands):
            states.publish(raw_state)
            commands.publish(raw_command)
        goals = publisher(node, JointState, ri.JOINT_GOAL, PROBE_QOS)
        wait_matched(recorder, goals)
        goals.publish(state(7))  # a message object: compared after decoding
        wait_acked(plan_pub, states, commands, goals)
        code, took, log = stop_timed(recorder, signal.SIGINT)
    assert code == 0, log
    assert took < 5.0, f'recorder took {took:.1f} s to stop'

    expected = {'/joint_states': sent_states, '/effort_commands': sent_commands}
    all_types = {name if name.startswith('/') else f'/{name}': msgtype
                 for name, msgtype in ri.PIPELINE_TOPICS.items()}
    all_types['/joint_goal'] = 'sensor_msgs/msg/JointState'
    all_types['/joint_trajectory'] = 'trajectory_msgs/msg/JointTrajectory'
    all_types['/diagnostics'] = ri.DIAGNOSTICS_TYPE
    all_types.update({f'/{name}': msgtype for name, msgtype in ri.ACTION_TOPICS.items()})
    # With joint_states recorded, the robot comes along (test_bag_robot.py checks it).
    all_types.update({'/tf': 'tf2_msgs/msg/TFMessage', '/tf_static': 'tf2_msgs/msg/TFMessage',
                      '/robot_description': 'std_msgs/msg/String'})
    for reader in (read_mcap, read_rosbags):
        types, data, *_ = reader(bag)
        assert types == all_types, reader.__name__
        for topic in all_types:
            if topic in expected:
                assert data[topic] == expected[topic], f'{reader.__name__}: {topic}'
        assert [deserialize_message(raw, Float64MultiArray)
                for raw in data['/joint_reference']] == [plan()]
        assert [deserialize_message(raw, JointState) for raw in data['/joint_goal']] == [
            state(7)]
        for topic in ('/clock', '/desired_joint_states', '/torque_terms', '/joint_trajectory',
                      '/diagnostics', *(f'/{name}' for name in ri.ACTION_TOPICS)):
            assert data[topic] == []
    times = log_times_in_file_order(bag)
    assert len(times) == 2 * n + 2 + n + 2   # the recorded ones, n /tf, /tf_static, URDF
    assert all(b >= a for a, b in zip(times, times[1:])), 'log time goes back in the file'

    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['version'] == 9
    assert meta['ros_distro'] == 'jazzy'
    assert meta['storage_identifier'] == 'mcap'
    assert meta['message_count'] == 2 * n + 2 + n + 2
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    typestore = get_typestore(Stores.ROS2_JAZZY)
    [path] = bag.glob('*.mcap')
    with path.open('rb') as stream:
        channels = make_reader(stream).get_summary().channels.values()
    for channel in channels:
        msgtype = all_types[channel.topic]
        expected_hash = (typestore.hash_rihs01(msgtype) if msgtype in typestore.fielddefs
                         else rosidl_hash(msgtype))
        assert channel.metadata['topic_type_hash'] == expected_hash, channel.topic
        assert topics[channel.topic]['topic_metadata']['type_description_hash'] == (
            expected_hash)
        assert yaml.safe_load(channel.metadata['offered_qos_profiles']) == (
            topics[channel.topic]['topic_metadata']['offered_qos_profiles'])
    assert topics['/joint_states']['message_count'] == n
    assert topics['/clock']['message_count'] == 0
    offered = {name: t['topic_metadata']['offered_qos_profiles'] for name, t in topics.items()}
    assert [(p['reliability'], p['durability']) for p in offered['/joint_reference']] == [
        ('reliable', 'transient_local')]
    assert [(p['reliability'], p['durability']) for p in offered['/joint_states']] == [
        ('reliable', 'transient_local')]
    assert offered['/clock'][0]['depth'] == ri.CLOCK_QOS.depth  # the contract's, no publisher
    _, _, connections = read_rosbags(bag)
    plan_qos = next(c for c in connections if c.topic == '/joint_reference').ext
    assert plan_qos.offered_qos_profiles[0].durability.name == 'TRANSIENT_LOCAL'

    assert f'/joint_states (sensor_msgs/msg/JointState): {n} messages' in log
    assert f'/effort_commands (std_msgs/msg/Float64MultiArray): {n} messages' in log
    assert 'gaps: 0' in log


def test_sigterm_closes_the_bag_and_a_gap_is_reported(tmp_path):
    bag = tmp_path / 'bag'
    stamps = [k for k in range(200) if k != 120]  # one state missing
    with probe_node('recorder_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), 'joint_states', '/clock', '--no-robot')
        recorder.wait_for_log('recording 2 topics to')
        states = publisher(node, JointState, ri.JOINT_STATES, PROBE_QOS)
        clock = publisher(node, Clock, ri.CLOCK, PROBE_QOS)
        wait_matched(recorder, states, clock)
        for k in stamps:
            clock.publish(Clock(clock=ri.time_from_ns(k * STEP_NS)))
            states.publish(serialize_message(state(k)))
        wait_acked(states, clock)
        recorder.wait_for_log('stamp gap of 0.002000 s before 0.121000 s')
        code, took, log = stop_timed(recorder, signal.SIGTERM)
    assert code == 0, log
    assert took < 5.0
    assert '199 messages, 1 stamp gaps (~1 messages missing)' in log
    assert 'gaps: 1' in log
    types, data = read_mcap(bag)
    assert types == {'/joint_states': 'sensor_msgs/msg/JointState',
                     '/clock': 'rosgraph_msgs/msg/Clock'}
    assert [deserialize_message(raw, JointState) for raw in data['/joint_states']] == [
        state(k) for k in stamps]
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['message_count'] == 2 * len(stamps)


def test_another_topic_is_waited_for_with_the_type_and_qos_of_its_publisher(tmp_path):
    bag = tmp_path / 'bag'
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    with probe_node('recorder_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), 'probe_status')
        recorder.wait_for_log('waiting for topic /probe_status')
        status = publisher(node, String, 'probe_status', latched)
        for i in range(3):  # before the recorder subscribed: received as latched samples
            status.publish(String(data=f'early {i}'))
        recorder.wait_for_log('recording 1 topics to')
        wait_matched(recorder, status)
        status.publish(String(data='late'))
        wait_acked(status)
        code, _, log = stop_timed(recorder, signal.SIGINT)
    assert code == 0, log
    types, data, connections = read_rosbags(bag)
    assert types == {'/probe_status': 'std_msgs/msg/String'}
    assert [deserialize_message(raw, String).data for raw in data['/probe_status']] == [
        'early 0', 'early 1', 'early 2', 'late']
    [offered] = connections[0].ext.offered_qos_profiles
    assert (offered.reliability.name, offered.durability.name) == ('RELIABLE',
                                                                   'TRANSIENT_LOCAL')


def test_a_burst_on_three_topics_is_recorded_completely(tmp_path):
    bag = tmp_path / 'bag'
    n = 5000
    with probe_node('recorder_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag))
        recorder.wait_for_log('recording 11 topics to')
        pubs = [publisher(node, JointState, ri.JOINT_STATES, PROBE_QOS),
                publisher(node, Float64MultiArray, ri.EFFORT_COMMANDS, PROBE_QOS),
                publisher(node, Float64MultiArray, ri.TORQUE_TERMS, PROBE_QOS)]
        wait_matched(recorder, *pubs)
        messages = [state(0), command(1), ri.torque_terms_message(np.ones((4, 10)))]
        begin = time.monotonic()
        for k in range(n):
            messages[0].header.stamp = ri.time_from_ns(k * STEP_NS)
            for pub, msg in zip(pubs, messages):
                pub.publish(msg)
        rate = 3 * n / (time.monotonic() - begin)
        wait_acked(*pubs)
        code, took, log = stop_timed(recorder, signal.SIGINT)
    assert code == 0, log
    assert took < 5.0
    _, data = read_mcap(bag)
    counts = {topic: len(data[topic]) for topic in
              ('/joint_states', '/effort_commands', '/torque_terms')}
    assert counts == dict.fromkeys(counts, n), f'{counts} (published at {rate:.0f} msg/s)'
    stamps = [np.frombuffer(raw[4:12], '<u4') for raw in data['/joint_states']]
    assert [int(s[0]) * 10**9 + int(s[1]) for s in stamps] == [k * STEP_NS for k in range(n)]
    assert 'gaps: 0' in log
    print(f'burst: {3 * n} messages published at {rate:.0f} msg/s, all recorded')


def test_an_existing_output_directory_is_refused(tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'keep.txt').write_text('precious')
    with processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag))
        recorder.proc.wait(15)
        log = recorder.log()
    assert recorder.proc.returncode == 1
    assert 'exists already' in log and str(bag) in log
    assert sorted(p.name for p in bag.iterdir()) == ['keep.txt']


def test_after_sigkill_the_closed_chunks_are_readable(tmp_path):
    bag = tmp_path / 'bag'
    rate = 3000  # msg/s, like the lockstep loop
    killed_at = 2400  # messages published when the recorder is killed, mid-stream
    with probe_node('recorder_probe') as node, processes(tmp_path) as start:
        recorder = start(MODULE, '-o', str(bag), 'joint_states')
        recorder.wait_for_log('recording 1 topics to')
        states = publisher(node, JointState, ri.JOINT_STATES, PROBE_QOS)
        wait_matched(recorder, states)
        begin = time.monotonic()
        for k in range(killed_at + 300):
            if k == killed_at:
                recorder.proc.kill()
            states.publish(state(k))
            while time.monotonic() < begin + (k + 1) / rate:
                pass
        recorder.proc.wait(5)
    assert not (bag / 'metadata.yaml').exists()
    path = bag / 'bag.mcap'
    recovered = read_unfinished(path).get('/joint_states', 0)
    lost = killed_at - recovered
    size = len(serialize_message(state(0)))
    print(f'SIGKILL: {recovered}/{killed_at} messages recovered, {lost} lost '
          f'({lost / rate:.3f} s of the stream, ~{lost * size} bytes; '
          f'{path.stat().st_size} bytes on disk)')
    # Held at most the reorder window (0.1 s) plus the flush period (0.2 s), plus the
    # executor's own delay: ~0.5 s of the stream at risk.
    assert lost <= 0.5 * rate, f'{lost} of {killed_at} messages lost on SIGKILL'
    with pytest.raises(BagError, match='biped_bag reindex'):
        read_run(bag)

    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.bag', 'reindex', str(bag)],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 0, done.stderr
    _, data, _ = read_rosbags(bag)     # rosbags needs metadata.yaml and the summary
    assert [deserialize_message(raw, JointState) for raw in data['/joint_states']] == [
        state(k) for k in range(recovered)]
    with pytest.raises(BagError, match="topic 'desired_joint_states' is missing"):
        read_run(bag)      # opens now; this probe recorded no controller topics


# -- the pure helpers (no DDS) --------------------------------------------------------------
def test_header_stamp_is_read_from_the_cdr_bytes():
    msg = state(0)
    msg.header.stamp = ri.time_from_ns(12 * 10**9 + 345)
    assert header_stamp_ns(serialize_message(msg)) == 12 * 10**9 + 345
    assert header_stamp_ns(b'\x00\x01\x00\x00') is None


def test_stamp_gaps_count_steps_longer_than_one_and_a_half_typical_ones():
    gaps = StampGaps()
    found = [gaps.add(t) for t in (0, 2, 3, 4, 6, 7, 10, 5, 6)]
    # The first gap (0 -> 2) is only known as one once the typical step 1 has been seen.
    assert found == [None, None, None, None, 2, None, 3, None, None]
    assert (gaps.gaps, gaps.missing, gaps.min_step, gaps.resets) == (3, 4, 1, 1)


def test_qos_conversion_and_adaptation():
    qos = rosbags_qos(ri.PLAN_QOS)
    assert (qos.history.name, qos.depth, qos.reliability.name, qos.durability.name) == (
        'KEEP_LAST', 1, 'RELIABLE', 'TRANSIENT_LOCAL')
    best_effort = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
    assert adapted_policies([ri.PLAN_QOS])[:2] == ('RELIABLE', 'TRANSIENT_LOCAL')
    reliability, durability, warnings = adapted_policies([ri.PLAN_QOS, best_effort])
    assert (reliability, durability, len(warnings)) == ('BEST_EFFORT', 'VOLATILE', 2)
    assert adapted_policies([])[:2] == ('BEST_EFFORT', 'VOLATILE')


def test_the_writer_closes_small_chunks_that_survive_without_a_footer(tmp_path):
    bag = tmp_path / 'bag'
    writer = BagWriter(bag, chunk_bytes=16 * 1024, flush_period=0.05)
    writer.add_topic('/joint_states', 'sensor_msgs/msg/JointState',
                     [rosbags_qos(PROBE_QOS)])
    sent = [serialize_message(state(k)) for k in range(2000)]
    writer.write_batch([('/joint_states', k, k, raw) for k, raw in enumerate(sent)])
    wait_until(lambda: read_unfinished(bag / 'bag.mcap').get('/joint_states') == 2000, 5.0,
               'every message in a closed chunk on disk')
    assert writer.chunks_closed > 2000 * len(sent[0]) // (16 * 1024) - 2
    assert writer.close() == {'/joint_states': 2000}
    _, data, _ = read_rosbags(bag)
    assert data['/joint_states'] == sent
