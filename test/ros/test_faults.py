"""
Faults injected from outside, one section per guarantee of the README's Faults section.

Every test runs the real nodes as separate processes over Fast DDS and injects the fault the
way a user would meet it (a foreign node on the loop's topics, kill -9); the truths are the
recorded bytes of a clean run, the stamps the plant wrote, the ROS graph and the wall clock.
Nothing of what is tested is mocked.
"""

from __future__ import annotations

import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from helpers import REPO
from helpers.ros_harness import probe_node, processes, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.contracts.topics import DIAGNOSTICS
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, EFFORT_COMMANDS, JOINT_STATES, LIVELINESS_LEASE, LOOP_PUB_QOS,
    LOOP_QOS, effort_command, joint_state, ns_from_time)
from biped_control.ros.peer_match import liveliness_writers
from biped_control.ros.pump import NeverExecuted
from biped_control.ros.writer_take import WriterTake

CONFIG = load_config()
DAMPING = CONFIG.plant.timeout_damping      # N m s / rad
PARAMS = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
PLANNER, CONTROLLER, PLANT = ('biped_control.ros.planner_node',
                              'biped_control.ros.controller_node', 'biped_sim.plant_node')
#: The probes' readers: deep enough that a hiccup of the test process drops nothing, and
#: volatile as the streams are (a plant starts stepping once every reader it knows of is
#: matched; a probe that must get its very first state is named to it as its ``recorder``,
#: since the plant may learn of the probe only after it started: reader_wait).
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: What a user sees as "within a second" [s, wall].
NOTICE = 1.0

# Serial: wall-clock windows (stops, kills, leases, deadlines) that a test beside it would
# stretch.
pytestmark = [pytest.mark.timeout(180), pytest.mark.serial]


def _launch(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    """Run biped_launch to its end; past `timeout` it gets Ctrl-C, then the test fails."""
    proc = subprocess.Popen([sys.executable, '-m', 'biped_control.cli.launch', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            cwd=REPO)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
        raise AssertionError(f'biped_launch did not end within {timeout} s:\n{out[-3000:]}')
    return subprocess.CompletedProcess(proc.args, proc.returncode, out)


def _bag_messages(bag: Path) -> dict[str, list[bytes]]:
    """Topic -> the recorded CDR bytes in log order, read with the mcap library alone."""
    files = list(bag.glob('*.mcap'))
    assert len(files) == 1, f'expected one MCAP file in {bag}, found {files}'
    topics: dict[str, list[bytes]] = {}
    with open(files[0], 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages(log_time_order=True):
            topics.setdefault(channel.topic, []).append(message.data)
    return topics


class _Repeater:
    """A thread of a probe node that publishes one message as fast as `rate` [Hz] allows."""

    def __init__(self, publisher, message, rate: float) -> None:
        self.sent = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, args=(publisher, message, rate),
                                        daemon=True)
        self._thread.start()

    def _run(self, publisher, message, rate: float) -> None:
        period, next_time = 1.0 / rate, time.monotonic()
        while not self._stop.is_set():
            publisher.publish(message)
            self.sent += 1
            next_time += period
            time.sleep(max(0.0, next_time - time.monotonic()))

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)


@pytest.fixture()
def probe():
    """Give a probe node of the test process (its own DDS participant)."""
    with probe_node('fault_probe') as node:
        yield node


class _States:
    """Every joint_states message a probe receives, with its wall arrival time."""

    def __init__(self, node) -> None:
        self.stamps: list[int] = []
        self.qd: list[np.ndarray] = []
        self.effort: list[np.ndarray] = []
        self.wall: list[float] = []
        self._lock = threading.Lock()
        node.create_subscription(JointState, JOINT_STATES, self._on_state, PROBE_QOS)

    def _on_state(self, msg: JointState) -> None:
        with self._lock:
            self.stamps.append(ns_from_time(msg.header.stamp))
            self.qd.append(np.array(msg.velocity))
            self.effort.append(np.array(msg.effort))
            self.wall.append(time.monotonic())

    def count(self) -> int:
        with self._lock:
            return len(self.stamps)


def _log_time(log: str, text: str) -> float:
    """Return the wall time (epoch s) of the first ROS log line containing `text`."""
    for line in log.splitlines():
        if text in line:
            match = re.match(r'\[\w+\] \[(\d+\.\d+)\]', line)
            assert match, line
            return float(match.group(1))
    raise AssertionError(f'{text!r} not in the log:\n{log}')


# == Only the peer is obeyed =================================================================

def test_the_writer_gid_of_a_message_is_the_one_the_graph_reports(probe):
    """The GID taken with a message through rcl is its writer's endpoint GID in the graph."""
    with probe_node('fault_probe_writer') as other:
        publisher = other.create_publisher(Float64MultiArray, 'gid_check', LOOP_QOS)
        subscription = probe.create_subscription(Float64MultiArray, 'gid_check',
                                                 lambda _: None, LOOP_QOS, raw=True,
                                                 callback_group=NeverExecuted())
        take = WriterTake(subscription)
        try:
            wait_until(lambda: publisher.get_subscription_count() == 1, 10, 'the match')
            message = effort_command(np.arange(10.0))
            publisher.publish(message)
            taken: list = []
            wait_until(lambda: taken.append(take.take()) or taken[-1] is not None, 5,
                       'the message')
            graph = other.get_publishers_info_by_topic('/gid_check')
        finally:
            take.destroy()
    data, gid = taken[-1]
    assert list(deserialize_message(data, Float64MultiArray).data) == list(message.data)
    assert [bytes(info.endpoint_gid) for info in graph] == [gid]


def test_foreign_commands_leave_a_lockstep_bag_unchanged(tmp_path, probe):
    """
    A foreign node publishing zero commands at 2 kHz changes nothing the pipeline does.

    The plant steps on, and applies, its controller's commands only: a run recorded while
    the foreign node publishes gives exactly the bytes of a clean run on every topic, once
    the foreign commands are left out (the recorder hears every writer, as ros2 bag record
    does; the controller never commands exact zeros), but for the plant's status
    (`diagnostics`, published on the wall clock), which counts the foreign writer.
    """
    duration = '2.0'
    clean = tmp_path / 'clean'
    result = _launch('--duration', duration, '--record', str(clean))
    assert result.returncode == 0, result.stdout[-3000:]
    zeros = effort_command(np.zeros(10))
    publisher = probe.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
    repeater = _Repeater(publisher, zeros, 2000.0)
    try:
        foreign = tmp_path / 'foreign'
        result = _launch('--duration', duration, '--record', str(foreign))
    finally:
        repeater.stop()
    assert result.returncode == 0, result.stdout[-3000:]
    print(f'{repeater.sent} foreign commands sent')
    expected, got = _bag_messages(clean), _bag_messages(foreign)
    got['/effort_commands'] = [data for data in got['/effort_commands'] if any(
        deserialize_message(data, Float64MultiArray).data)]
    assert sorted(got) == sorted(expected)
    statuses = {run: [deserialize_message(data, DiagnosticArray).status[0] for data in
                      messages.pop(f'/{DIAGNOSTICS}')] for run, messages in
                (('clean', expected), ('foreign', got))}
    last = {run: {value.key: value.value for value in found[-1].values}
            for run, found in statuses.items()}
    assert last['clean']['foreign_writers'] == '0', last['clean']
    assert last['foreign']['foreign_writers'] == '1', last['foreign']
    for topic in expected:
        assert got[topic] == expected[topic], f'{topic} differs from the clean run'
    assert re.search(r'ignoring /effort_commands from /fault_probe \(writer [0-9a-f.]+\): not '
                     r'the matched controller', result.stdout), result.stdout[-3000:]


def test_a_fake_plant_is_not_answered(tmp_path, probe):
    """
    The controller answers its plant only, not a second writer of joint_states.

    The fake plant's states go unanswered (no desired_joint_states with their stamp) and its
    node is named once in the controller's log.
    """
    fake_stamp = 777 * 10 ** 9      # ns, a stamp the real plant does not reach in this test
    answered: list[int] = []
    probe.create_subscription(JointState, DESIRED_JOINT_STATES,
                              lambda msg: answered.append(ns_from_time(msg.header.stamp)),
                              PROBE_QOS)
    states = _States(probe)
    fake = joint_state(CONFIG.robot.joint_names, fake_stamp, np.zeros(10), np.zeros(10),
                       np.zeros(10))
    with processes(tmp_path) as start:
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        start(PLANT, *PARAMS, '-p', 'command_timeout:=1.0')
        wait_until(lambda: states.count() > 500, 60, 'lockstep states')
        publisher = probe.create_publisher(JointState, JOINT_STATES, LOOP_PUB_QOS)
        repeater = _Repeater(publisher, fake, 200.0)
        try:
            before = states.count()
            wait_until(lambda: repeater.sent > 200 and states.count() > before + 1000, 30,
                       'lockstep going on next to the fake plant')
        finally:
            repeater.stop()
        time.sleep(0.5)                     # answers to the last states
        log = controller.log()
    assert fake_stamp not in answered, 'the controller answered the fake plant'
    # Every answer is to one of the plant's states: its stamps are k * timestep < fake_stamp.
    dt_ns = int(CONFIG.plant.timestep * 1e9)
    assert all(stamp % dt_ns == 0 and stamp < fake_stamp for stamp in answered)
    assert log.count('ignoring /joint_states from /fault_probe') == 1, log


# == A dead peer is noticed within a second ==================================================

#: Kill a peer after this many lockstep states: right after it matched (before Fast DDS
#: first renewed its liveliness, 2/3 of a lease after it started) and while it runs.
KILL_AFTER = pytest.mark.parametrize('states_before_kill', [1, 1000],
                                     ids=['just_matched', 'running'])


def _peer_named(node: str) -> str:
    """
    Return a pattern of a peer as PeerMatch names it in the log: `node`, or its participant.

    A peer killed right after it matched may die before this side learnt its node's name.
    """
    return rf'({re.escape(node)}|[0-9a-f]{{2}}(\.[0-9a-f]{{2}}){{11}})'


@KILL_AFTER
def test_a_killed_controller_is_noticed_within_a_second(tmp_path, probe, states_before_kill):
    """
    Notice a SIGKILLed controller within a second: the plant goes to its passive dynamics.

    In lockstep the plant holds while the controller is silent; once it knows the controller
    is dead it runs, asked to (`controller_loss: passive`), its passive dynamics (zero torque
    + damping), within a second of the kill instead of after the ~20 s of the participant's
    lease.
    """
    states = _States(probe)
    with processes(tmp_path) as start:
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        plant = start(PLANT, *PARAMS, '-p', 'controller_loss:=passive')
        wait_until(lambda: states.count() >= states_before_kill, 60, 'lockstep states')
        # The plant publishes its first state once it took the controller as its peer. The
        # controller creates its liveliness writer right after the endpoints the plant takes
        # it by; killed before that, it would be noticed only at its participant's lease.
        plant.wait_for_log('mujoco_plant]: controller: ', 10)
        commands = probe.resolve_topic_name(EFFORT_COMMANDS)
        wait_until(lambda: liveliness_writers(probe, commands) == 1, 10,
                   "the controller's liveliness writer")
        killed, killed_epoch = time.monotonic(), time.time()
        controller.proc.kill()
        wait_until(lambda: states.count() > 0 and states.wall[-1] > killed + 1.5, 10,
                   'states after the kill')
        log = plant.log()
    first = next(i for i in range(1, states.count()) if states.wall[i] > killed and
                 np.array_equal(states.effort[i], -DAMPING * states.qd[i - 1]))
    delay = states.wall[first] - killed
    noticed = _log_time(log, 'lost: its liveliness lease ran out') - killed_epoch
    print(f'killed controller: the plant says so after {noticed:.3f} s, its passive dynamics '
          f'reach the probe after {delay:.3f} s (liveliness lease {LIVELINESS_LEASE} s)')
    assert delay < NOTICE, f'the plant noticed the dead controller after {delay:.3f} s'
    assert re.search(f'controller {_peer_named("/computed_torque_controller")} lost: its '
                     'liveliness lease ran out', log), log
    assert 'no controller matched: passive dynamics' in log
    for i in range(first, states.count()):      # from then on, passive steps only
        np.testing.assert_array_equal(states.effort[i], -DAMPING * states.qd[i - 1])
        assert states.stamps[i] == states.stamps[i - 1] + int(CONFIG.plant.timestep * 1e9)


def test_a_killed_second_controller_leaves_the_loop_running(tmp_path, probe):
    """
    SIGKILL a second controller next to the pipeline: the first one keeps its plant.

    The second controller is foreign to the plant; its death must count against nobody
    else (rmw counts the liveliness writers alive and not alive, not which ones they are).
    """
    states = _States(probe)
    with processes(tmp_path) as start:
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        start(PLANT, *PARAMS)
        wait_until(lambda: states.count() > 1000, 60, 'lockstep states')
        second = start(CONTROLLER, *PARAMS, '-r', '__node:=second_controller')
        second.wait_for_log('ready', 30)
        time.sleep(2.0)                 # past its first liveliness renewal: it is alive
        second.proc.kill()
        killed = time.monotonic()
        time.sleep(3.0 * LIVELINESS_LEASE)
        log = controller.log()
        after = [wall for wall in list(states.wall) if wall > killed + 2.0 * LIVELINESS_LEASE]
    assert 'lost' not in log, log
    assert len(after) > 100, f'lockstep stopped: {len(after)} states after the kill'


@KILL_AFTER
def test_a_controller_notices_its_killed_plant_and_answers_the_next(tmp_path, probe,
                                                                    states_before_kill):
    """
    Notice a SIGKILLed plant within a second, and answer the plant started next.

    The dead plant's endpoints are still in the graph when the next one starts; the new one
    is the controller's plant all the same, and lockstep runs again.
    """
    states = _States(probe)
    with processes(tmp_path) as start:
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        plant = start(PLANT, *PARAMS)
        wait_until(lambda: states.count() >= states_before_kill, 60, 'lockstep states')
        # The plant steps once it sees the controller; the controller may take the plant as
        # its peer a moment later, and only a chosen peer can be lost.
        controller.wait_for_log('computed_torque_controller]: plant: ', 10)
        killed = time.time()
        plant.proc.kill()
        controller.wait_for_log('lost: its liveliness lease ran out', 10)
        restarted = states.count()
        # The probe must get the new plant's first state: named, it is waited for.
        start(PLANT, *PARAMS, '-p', f'recorder:={probe.get_name()}')
        wait_until(lambda: states.count() > restarted + 2000, 60, 'lockstep with the new plant')
        log = controller.log()
    assert re.search(f'plant {_peer_named("/mujoco_plant")} lost: its liveliness lease ran out',
                     log), log
    noticed = _log_time(log, 'lost: its liveliness lease ran out') - killed
    print(f'the controller noticed the dead plant {noticed:.3f} s after the kill')
    assert noticed < NOTICE, f'noticed after {noticed:.3f} s'
    new = states.stamps[restarted:]
    start_index = new.index(0)                    # the new plant starts at t = 0
    steps = np.diff(new[start_index:])
    assert np.all(steps == int(CONFIG.plant.timestep * 1e9)), 'the new plant holds or skips'
