"""
The streams' QoS as ROS users expect it, checked with the real `ros2` tools.

`joint_states` and the other per-step streams are volatile: ``ros2 topic echo --once`` during
a run prints the current state (a 5,000-deep transient-local history gave one 5 s old, with
"A message was lost!!!"). The recorder hears volatile writers as it hears transient-local
ones: a `ros2 topic pub` of `joint_states` and of `joint_trajectory` is in the bag, each with
its writer's QoS in the metadata. Pure parts: the recorder's QoS rule and the plant's start
condition's node names.
"""

from __future__ import annotations

import re
import signal
import subprocess
import threading
import types

import pytest
import yaml
from rosbags.rosbag2 import Reader
from sensor_msgs.msg import JointState

from biped_control.bag.qos_match import can_hear, recording_policies
from biped_control.ros.interface import JOINT_STATES, LOOP_PUB_QOS, PLAN_QOS, ns_from_time
from biped_control.ros.reader_wait import names_node
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, processes, wait_until

pytestmark = pytest.mark.timeout(240)

RECORDER = 'biped_control.cli.bag_recorder'
#: Sim time [s] the realtime run reaches before the echo: past the old 5 s history.
PAST_HISTORY = 6.0
START_TIMEOUT = 90.0    # s (wall): three nodes importing on a shared machine


class NewestState:
    """The stamp of the newest joint_states a probe received (volatile, like the streams)."""

    def __init__(self, node) -> None:
        self._lock = threading.Lock()
        self._stamp: int | None = None
        node.create_subscription(JointState, JOINT_STATES, self._on_state, 10)

    def _on_state(self, msg: JointState) -> None:
        with self._lock:
            self._stamp = ns_from_time(msg.header.stamp)

    def seconds(self) -> float:
        with self._lock:
            return 0.0 if self._stamp is None else self._stamp / 1e9


def _profile(reliability: str, durability: str) -> types.SimpleNamespace:
    """Return a QoS profile as the graph reports it (the attributes qos_match reads)."""
    return types.SimpleNamespace(reliability=types.SimpleNamespace(name=reliability),
                                 durability=types.SimpleNamespace(name=durability))


def test_the_streams_are_written_volatile_and_the_plan_latched():
    assert LOOP_PUB_QOS.durability.name == 'VOLATILE'
    assert PLAN_QOS.durability.name == 'TRANSIENT_LOCAL'


def test_the_recorder_adapts_to_its_publishers_and_else_takes_the_contract():
    volatile, latched = _profile('RELIABLE', 'VOLATILE'), _profile('RELIABLE', 'TRANSIENT_LOCAL')
    assert recording_policies('TRANSIENT_LOCAL', []) == ('RELIABLE', 'TRANSIENT_LOCAL', [])
    assert recording_policies('VOLATILE', [latched])[:2] == ('RELIABLE', 'TRANSIENT_LOCAL')
    reliability, durability, warnings = recording_policies('TRANSIENT_LOCAL',
                                                           [latched, volatile])
    assert (reliability, durability) == ('RELIABLE', 'VOLATILE') and warnings
    assert can_hear('RELIABLE', 'VOLATILE', latched) and can_hear('RELIABLE', 'VOLATILE',
                                                                  volatile)
    assert not can_hear('RELIABLE', 'TRANSIENT_LOCAL', volatile)
    assert not can_hear('RELIABLE', 'VOLATILE', _profile('BEST_EFFORT', 'VOLATILE'))
    assert can_hear('BEST_EFFORT', 'VOLATILE', _profile('BEST_EFFORT', 'VOLATILE'))


@pytest.mark.parametrize('name, node, namespace, expected', [
    ('bag_recorder', 'bag_recorder', '/', True),
    ('bag_recorder', 'bag_recorder', '/robot1', True),
    ('/robot1/bag_recorder', 'bag_recorder', '/robot1', True),
    ('/robot1/bag_recorder', 'bag_recorder', '/', False),
    ('bag_recorder', 'topic_echo', '/', False),
])
def test_the_awaited_recorder_is_named_as_in_the_graph(name, node, namespace, expected):
    assert names_node(name, node, namespace) is expected


def _stamp_of_echo(text: str) -> float:
    """Return header.stamp [s] of the one JointState ``ros2 topic echo`` printed."""
    stamp = yaml.safe_load(text.split('---')[0])['header']['stamp']
    return stamp['sec'] + stamp['nanosec'] * 1e-9


@pytest.mark.slow
def test_ros2_topic_echo_once_prints_the_current_state(ros2_env, tmp_path):
    """During a realtime run past 5 s, echo --once gives a state from the moment it started."""
    with commands(tmp_path, ros2_env) as start, probe_node('newest_state') as node:
        newest = NewestState(node)
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py', 'mode:=realtime')
        wait_until(lambda: newest.seconds() > PAST_HISTORY, START_TIMEOUT + 2 * PAST_HISTORY,
                   f'the realtime run past t = {PAST_HISTORY} s')
        before = newest.seconds()
        echo = subprocess.run(['ros2', 'topic', 'echo', '--once', '/joint_states'],
                              env=ros2_env, capture_output=True, text=True, timeout=60)
        after = newest.seconds()
        assert launch.proc.poll() is None, launch.log()[-3000:]
    assert echo.returncode == 0, echo.stdout + echo.stderr
    assert 'message was lost' not in echo.stdout + echo.stderr, echo.stdout + echo.stderr
    printed = _stamp_of_echo(echo.stdout)
    assert before - 0.1 <= printed <= after + 0.1, (
        f'echo --once printed the state of t = {printed:.3f} s; the plant was at '
        f't = {before:.3f} s when echo started and at {after:.3f} s when it ended')


def _recorded(bag) -> tuple[dict[str, int], dict[str, list]]:
    """Return (messages per topic, offered QoS profiles per topic) read with rosbags."""
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        offered = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
    return counts, offered


@pytest.mark.slow
def test_a_ros2_topic_pub_is_recorded_with_its_writers_qos(ros2_env, tmp_path):
    """The volatile writers of ros2 topic pub, on a stream and on joint_trajectory, recorded."""
    bag = tmp_path / 'bag'
    sent = {'/joint_states': ('sensor_msgs/msg/JointState', 10,
                              '{header: {stamp: {sec: 1}}, name: [right_knee], position: [1.0]}'),
            '/joint_trajectory': ('trajectory_msgs/msg/JointTrajectory', 5,
                                  '{joint_names: [right_knee], points: [{positions: [1.0], '
                                  'time_from_start: {sec: 1}}]}')}
    with processes(tmp_path) as start, commands(tmp_path, ros2_env) as run:
        recorder = start(RECORDER, '-o', str(bag), '--no-robot')
        recorder.wait_for_log('recording ')
        pubs = [run('ros2', 'topic', 'pub', '-t', str(times), '-r', '20', '--keep-alive', '2',
                    '--max-wait-time-secs', '30', topic, msgtype, text)
                for topic, (msgtype, times, text) in sent.items()]
        for pub in pubs:
            assert pub.proc.wait(90) == 0, pub.log()
        assert recorder.stop(signal.SIGINT) == 0, recorder.log()
    counts, offered = _recorded(bag)
    for topic, (_, times, _) in sent.items():
        assert counts[topic] == times, f'{topic}: {counts[topic]} of {times} recorded'
        assert [(p.reliability.name, p.durability.name) for p in offered[topic]] == [
            ('RELIABLE', 'VOLATILE')], topic
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    states = next(t['topic_metadata'] for t in meta['topics_with_message_count']
                  if t['topic_metadata']['name'] == '/joint_states')
    assert [p['durability'] for p in states['offered_qos_profiles']] == ['volatile']
    assert not re.search(r'cannot hear', recorder.log())
