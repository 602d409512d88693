"""
``use_sim_time`` is honoured: a node asked for it keeps it, and its clock follows `/clock`.

Every pipeline node calls :func:`biped_control.ros.sim_time.stamps_are_sim_time`, which used to set
``use_sim_time`` to False whatever the user asked. Checked on a node of the test process (its
``get_clock()`` against a `/clock` the test publishes), and on the real nodes under the real
`ros2 launch` (``ros2 param get`` says True, and the run ends as without it: the plan's time
base is the plant's stamps either way).
"""

from __future__ import annotations

import contextlib
import time

import pytest
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock

from biped_control.params.node_set import NODES
from biped_control.ros.sim_time import CLOCK_FOLLOW_PERIOD, stamps_are_sim_time
from helpers.ros2_processes import commands
from helpers.ros_harness import probe_node, wait_until

pytestmark = pytest.mark.timeout(240)

SIM_NS = 123_000_000_456        # ns, the /clock the test publishes
START_TIMEOUT = 90.0            # s (wall)
RUN = 15.0                      # s of sim time (realtime: wall) for three ros2 param get


def spun_node(use_sim_time: bool) -> contextlib.AbstractContextManager[Node]:
    """Give a node of the test process on its own context, spun in a thread."""
    return probe_node('sim_time_subject', parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, use_sim_time)])


def test_a_node_asked_for_sim_time_keeps_it_and_its_clock_follows_clock():
    with probe_node('clock_source') as source, spun_node(True) as node:
        assert stamps_are_sim_time(node, 'the stamps are the time base') is True
        assert node.get_parameter('use_sim_time').value is True
        clock = source.create_publisher(Clock, '/clock', 10)
        message = Clock()
        message.clock.sec, message.clock.nanosec = divmod(SIM_NS, 1_000_000_000)

        def follows() -> bool:
            clock.publish(message)
            return node.get_clock().now().nanoseconds == SIM_NS
        wait_until(follows, 20.0, f'the node clock at the published /clock ({SIM_NS} ns)')


def test_a_node_without_sim_time_stays_on_system_time():
    with spun_node(False) as node:
        assert stamps_are_sim_time(node, 'the stamps are the time base') is False
        assert node.get_parameter('use_sim_time').value is False
        assert abs(node.get_clock().now().nanoseconds / 1e9 - time.time()) < 5.0


def test_the_clock_is_not_a_callback_per_message():
    """The time source's /clock subscription is read on a timer, not by the executor."""
    with spun_node(True) as node:
        stamps_are_sim_time(node, 'the stamps are the time base')
        [subscription] = [s for s in node.subscriptions if s.topic_name == '/clock']
        assert not subscription.callback_group.can_execute(subscription)
    assert CLOCK_FOLLOW_PERIOD <= 0.05


@pytest.mark.slow
def test_ros2_launch_use_sim_time_true_is_honoured_and_the_run_ends(ros2_env, tmp_path):
    with commands(tmp_path, ros2_env) as start:
        launch = start('ros2', 'launch', 'biped_control', 'biped.launch.py',
                       'use_sim_time:=true', 'mode:=realtime', f'end_time:={RUN}')
        launch.wait_for_log('starting at', timeout=START_TIMEOUT)
        answers = {}
        for spec in NODES:
            run = start('ros2', 'param', 'get', f'/{spec.executable}', 'use_sim_time')
            run.proc.wait(60)
            answers[spec.executable] = run.log().strip()
        code = launch.proc.wait(START_TIMEOUT)
        log = launch.log()
    for node, answer in answers.items():
        assert answer == 'Boolean value is: True', f'{node}: {answer}\n{log[-3000:]}'
    assert 'the node clock follows /clock' in log, log[-3000:]
    assert code == 0 and f'end_time reached at t = {RUN:.3f} s' in log, log[-3000:]
