"""
Two namespaced pipelines side by side in one domain, each as if it ran alone.

Each robot is the full set (planner, controller, plant, recorder) started with
``-r __ns:=/robotN``; robot2 runs a different scenario (a softer controller) so that any
crosstalk shows. The truth is a single run of the same scenario: the bag of each robot in
the side-by-side run holds exactly the messages (the CDR bytes, topic by topic, in order)
of its single run, which lockstep makes bit-identical. A global `/clock` that both plants
published would interleave the two sim times in both bags; a namespaced plant publishes
its sim time on `/<ns>/clock` instead, and no one publishes `/clock`.
"""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml
from rosbags.rosbag2 import Reader

from biped_control.ros.interface import DIAGNOSTICS, PIPELINE_TOPICS
from helpers.ros_harness import probe_node, processes

pytestmark = [pytest.mark.timeout(300), pytest.mark.slow]

END_TIME = 1.0      # s of sim time per run
#: Each robot's scenario: parameters of its nodes (fully qualified node names).
SCENARIOS = {
    'robot1': {'mujoco_plant': {'end_time': END_TIME}},
    'robot2': {'mujoco_plant': {'end_time': END_TIME},
               'computed_torque_controller': {'natural_frequency_hz': 5.0}},
}
NODES = {'trajectory_planner': 'biped_control.ros.planner_node',
         'computed_torque_controller': 'biped_control.ros.controller_node',
         'mujoco_plant': 'biped_sim.plant_node'}


def _params_file(tmp_path: Path, robot: str) -> Path:
    """Write `robot`'s scenario as a ROS parameter file keyed by fully qualified node names."""
    path = tmp_path / f'{robot}.yaml'
    sections = {f'/{robot}/{node}': {'ros__parameters': values}
                for node, values in SCENARIOS[robot].items()}
    path.write_text(yaml.safe_dump(sections))
    return path


def _run(tmp_path: Path, robots: list[str], tag: str) -> tuple[dict[str, Path], list[str]]:
    """Run the robots' pipelines side by side until each plant's end_time; return the bags."""
    bags = {robot: tmp_path / f'{tag}-{robot}' for robot in robots}
    clock_publishers: list[str] = []
    with processes(tmp_path) as start, probe_node('two_robots_probe') as probe:
        recorders, plants = {}, {}
        for robot in robots:
            recorders[robot] = start('biped_control.cli.bag_recorder', '-o', str(bags[robot]),
                                     '--ros-args', '-r', f'__ns:=/{robot}')
        for robot in robots:
            recorders[robot].wait_for_log('recording', timeout=30.0)
        for robot in robots:
            args = ['--ros-args', '-r', f'__ns:=/{robot}', '--params-file',
                    str(_params_file(tmp_path, robot))]
            for node, module in NODES.items():
                process = start(module, *args)
                if node == 'mujoco_plant':
                    plants[robot] = process
        for robot in robots:
            plants[robot].wait_for_log('end_time reached', timeout=120.0)
        clock_publishers = [f'{info.node_namespace}/{info.node_name}'
                            for info in probe.get_publishers_info_by_topic('/clock')]
        for robot in robots:
            assert recorders[robot].stop() == 0, recorders[robot].log()
    return bags, clock_publishers


def _messages(bag: Path, robot: str) -> dict[str, list[bytes]]:
    """Every message of `bag` by topic (the robot's namespace taken off), read by rosbags."""
    prefix = f'/{robot}/'
    out: dict[str, list[bytes]] = {}
    with Reader(bag) as reader:
        for connection, _, data in reader.messages():
            topic = connection.topic.removeprefix(prefix)
            out.setdefault(topic, []).append(bytes(data))
    return out


def test_two_namespaced_robots_run_as_if_alone(tmp_path):
    """Side by side, each robot's bag equals the bag of its single run of the same scenario."""
    alone = {}
    for robot in SCENARIOS:
        bags, _ = _run(tmp_path, [robot], 'alone')
        alone[robot] = _messages(bags[robot], robot)
    together, clock_publishers = _run(tmp_path, list(SCENARIOS), 'together')
    assert clock_publishers == [], f'a namespaced plant published /clock: {clock_publishers}'
    steps = round(END_TIME / 0.001) + 1
    for robot in SCENARIOS:
        single, side_by_side = alone[robot], _messages(together[robot], robot)
        for topic in PIPELINE_TOPICS:
            assert topic in single, f'{robot}: no {topic} in its single run'
        assert len(single['clock']) == len(single['joint_states']) == steps
        assert sorted(side_by_side) == sorted(single), robot
        for topic, messages in single.items():
            if topic == DIAGNOSTICS:
                continue        # the plant's status: published on the wall clock, with wall times
            assert side_by_side[topic] == messages, (
                f'{robot} {topic}: {len(side_by_side[topic])} messages side by side, '
                f'{len(messages)} alone, or different contents')
    # The two scenarios really differ: the same bytes would hide a swapped namespace.
    assert alone['robot1']['effort_commands'] != alone['robot2']['effort_commands']
