"""
topic_echo as a real process over Fast DDS, printing what a probe node of the test publishes.

Truths checked: a JointState is printed exactly as ros2 topic echo prints it (the expected
text is written out here, not produced by the module); --count N prints N successive messages
and exits 0; --field selects a field or a dotted sub-field; --csv prints one flattened line;
a transient-local plan published before the tool started is received; --no-arr abbreviates
arrays; Ctrl-C ends it quietly with status 0; a topic that never appears and an invalid field
end it with status 1 and a clear message.
"""

from __future__ import annotations

import itertools
import signal

import pytest
import yaml
from builtin_interfaces.msg import Time
from helpers.ros_harness import probe_node, processes
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from biped_control.cli import topic_echo
from biped_control.ros import interface as ri

pytestmark = pytest.mark.timeout(60)

MODULE = 'biped_control.cli.topic_echo'
NAMES = ['right_hip_pitch', 'right_hip_yaw', 'right_hip_roll', 'right_knee', 'right_ankle',
         'left_hip_pitch', 'left_hip_yaw', 'left_hip_roll', 'left_knee', 'left_ankle']
POSITIONS = [0.1 * i for i in range(10)]
VELOCITIES = [-0.5, 0.25, 1e-05, 2.0, 0.0, 1.5, -3.0, 0.125, 100.0, -0.0625]


def fixed_state() -> JointState:
    msg = JointState()
    msg.header.stamp.sec = 1
    msg.header.stamp.nanosec = 500_000_000
    msg.name = NAMES
    msg.position = POSITIONS
    msg.velocity = VELOCITIES
    return msg


def plan() -> Float64MultiArray:
    msg = Float64MultiArray()
    msg.layout.dim = [MultiArrayDimension(label=ri.KNOT_LABEL, size=2, stride=62),
                      MultiArrayDimension(label=ri.ROW_LABEL, size=31, stride=31)]
    msg.data = [0.5 * i for i in range(62)]
    return msg


def expected_state_yaml() -> str:
    """Return the ros2 topic echo output for fixed_state(), written out by hand."""
    lines = ['header:', '  stamp:', '    sec: 1', '    nanosec: 500000000', "  frame_id: ''",
             'name:', *[f'- {n}' for n in NAMES],
             'position:', *[f'- {p!r}' for p in POSITIONS],
             'velocity:', '- -0.5', '- 0.25', '- 1.0e-05', '- 2.0', '- 0.0', '- 1.5', '- -3.0',
             '- 0.125', '- 100.0', '- -0.0625',
             'effort: []', '---']
    return '\n'.join(lines) + '\n'


@pytest.fixture(scope='module')
def probe():
    """Publish fixed_state() on joint_states and a running /clock at 50 Hz, and a plan."""
    with probe_node('echo_probe') as node:
        states = node.create_publisher(JointState, ri.JOINT_STATES, ri.LOOP_QOS)
        clock = node.create_publisher(Clock, ri.CLOCK, ri.CLOCK_QOS)
        plans = node.create_publisher(Float64MultiArray, ri.JOINT_REFERENCE, ri.PLAN_QOS)
        plans.publish(plan())  # latched: only this once, before any echo starts
        ticks = itertools.count(1)

        def tick():
            states.publish(fixed_state())
            clock.publish(Clock(clock=ri.time_from_ns(next(ticks) * 20_000_000)))

        node.create_timer(0.02, tick)
        yield node


def echo(tmp_path, *args: str, timeout: float = 15.0) -> tuple[int, str]:
    """Run topic_echo to its end; return its exit code and everything it printed."""
    with processes(tmp_path) as start:
        process = start(MODULE, *args)
        process.proc.wait(timeout)
        return process.proc.returncode, process.log()


def test_once_prints_a_joint_state_like_ros2(probe, tmp_path):
    code, out = echo(tmp_path, 'joint_states', '--once')
    assert code == 0, out
    assert out == expected_state_yaml()


def test_count_prints_successive_messages(probe, tmp_path):
    code, out = echo(tmp_path, '/clock', '--count', '3')
    assert code == 0, out
    documents = out.split('---\n')
    assert documents[-1] == '' and len(documents) == 4, out
    times = [ri.ns_from_time(Time(**yaml.safe_load(d)['clock'])) for d in documents[:3]]
    assert times[0] < times[1] < times[2]
    assert documents[0].startswith('clock:\n  sec: ')


def test_field_selects_a_field_or_a_sub_field(probe, tmp_path):
    code, out = echo(tmp_path, 'joint_states', '--once', '--field', 'position')
    assert code == 0, out
    assert out == ''.join(f'- {p!r}\n' for p in POSITIONS) + '---\n'
    code, out = echo(tmp_path, 'joint_states', '--once', '--field', 'header.stamp')
    assert code == 0, out
    assert out == 'sec: 1\nnanosec: 500000000\n---\n'


def test_csv_prints_one_flattened_line(probe, tmp_path):
    code, out = echo(tmp_path, 'joint_states', '--count', '2', '--csv')
    assert code == 0, out
    line = ','.join(['1', '500000000', '', *NAMES, *map(repr, POSITIONS),
                     *map(repr, VELOCITIES)]) + ','  # effort is empty
    assert out == f'{line}\n{line}\n'


def test_a_latched_plan_is_received(probe, tmp_path):
    code, out = echo(tmp_path, 'joint_reference', '--once')
    assert code == 0, out
    document, rest = out.split('---\n')
    assert rest == ''
    assert yaml.safe_load(document) == {
        'layout': {'dim': [{'label': ri.KNOT_LABEL, 'size': 2, 'stride': 62},
                           {'label': ri.ROW_LABEL, 'size': 31, 'stride': 31}],
                   'data_offset': 0},
        'data': plan().data.tolist()}
    code, out = echo(tmp_path, 'joint_reference', '--once', '--no-arr')
    assert code == 0, out
    assert "data: '<sequence type: double, length: 62>'" in out
    assert "dim: '<sequence type: std_msgs/msg/MultiArrayDimension, length: 2>'" in out


def test_ctrl_c_ends_quietly(probe, tmp_path):
    with processes(tmp_path) as start:
        process = start(MODULE, '/clock')
        process.wait_for_log('---\n')
        code = process.stop(signal.SIGINT)
        out = process.log_path.read_text()
    assert code == 0
    assert 'Traceback' not in out and 'KeyboardInterrupt' not in out
    assert out.startswith('clock:\n')


def test_a_topic_that_never_appears_is_an_error(tmp_path):
    code, out = echo(tmp_path, 'no_such_topic', '--timeout', '1')
    assert code == 1
    assert out == '[ERROR] topic_echo: topic /no_such_topic did not appear within 1 s\n'


def test_an_invalid_field_is_an_error(probe, tmp_path):
    code, out = echo(tmp_path, 'joint_states', '--field', 'header.stamp.minutes')
    assert code == 1
    assert "invalid field 'header.stamp.minutes'" in out and 'Traceback' not in out


# -- the pure formatting (no DDS) -----------------------------------------------------------
def test_formatting_options_follow_ros2():
    msg = fixed_state()
    # Like ros2: sequences keep `truncate` items, strings `truncate` characters.
    assert topic_echo.format_message(msg, truncate=2).splitlines()[5:9] == [
        'name:', '- ri...', '- ri...', "- '...'"]
    assert "frame_id: '<string length: <0>>'" in topic_echo.format_message(msg, no_str=True)
    flow = topic_echo.format_message(plan(), flow_style=True)
    assert flow.startswith('layout:\n  dim: [{label: knot, size: 2, stride: 62}, ')
    assert topic_echo.format_message(Clock(), csv=True) == '0,0\n'
    assert topic_echo.format_message(7) == '7\n---\n'
    with pytest.raises(topic_echo.EchoError, match="invalid field 'header.nope'"):
        topic_echo.select_field(msg, ['header', 'nope'])
