"""
What a recorded run's bag holds of the plant's outages and of the planner's action, by default.

The real pipeline (planner, controller, MuJoCo plant in lockstep) runs over Fast DDS with
`bag_recorder` and its default topics. In one run an rclpy client sends a
FollowJointTrajectory goal: the bag holds the action's feedback and goal statuses with the
goal's id, decoded by `mcap` and `rosbags` from the bag's own schemas (nothing of
control_msgs installed is needed to read it), and `biped_bag info` lists them;
`biped_report` on that clean run says there was no outage. In the other the controller is
SIGSTOPped for ~2 s (a debugger's breakpoint) and SIGCONTed: the plant's `diagnostics` in
the bag hold the hold, and `biped_report` names it (its sim time, its wall length, its
kind) in the console, summary.json and report.md, and says over which steps it tracked.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from builtin_interfaces.msg import Duration
from control_msgs.action import FollowJointTrajectory
from helpers import REPO
from helpers.ros_harness import on_executor, probe_node, processes, wait_until
from mcap.reader import make_reader
from rclpy.action import ActionClient
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from biped_control.contracts.topics import ACTION_FEEDBACK, ACTION_STATUS, DIAGNOSTICS

# Serial: wall-clock windows (stops, kills, leases, deadlines) that a test beside it would
# stretch.
pytestmark = [pytest.mark.timeout(300), pytest.mark.slow, pytest.mark.serial]

PARAMS = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
PLANNER, CONTROLLER, PLANT = ('biped_control.ros.planner_node',
                              'biped_control.ros.controller_node', 'biped_sim.plant_node')
#: The plant: records from t = 0 (it waits for the recorder); a slow answer of this shared
#: machine is no hold (the outage of the test is a 2 s stop).
PLANT_ARGS = ['-p', 'recorder:=bag_recorder', '-p', 'command_timeout:=1.0']
ACTION = '/trajectory_planner/follow_joint_trajectory'
#: How long the controller is stopped [s, wall].
STOP = 2.0


def _record(tmp_path: Path, end_time: float, during) -> tuple[Path, str]:
    """Record a lockstep run to `end_time` [s]; `during(controller)` once it started."""
    bag = tmp_path / 'bag'
    with processes(tmp_path) as start:
        recorder = start('biped_control.cli.bag_recorder', '-o', str(bag), *PARAMS)
        recorder.wait_for_log('recording 11 topics to', timeout=30)
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        plant = start(PLANT, *PARAMS, '-p', f'end_time:={end_time}', *PLANT_ARGS)
        plant.wait_for_log('starting at', timeout=60)
        during(controller)
        plant.wait_for_log('end_time reached', timeout=120)
        time.sleep(2.0)         # the status of the end goes out within a second
        assert plant.stop() == 0, plant.log()[-3000:]
        assert recorder.stop() == 0, recorder.log()[-3000:]
        log = plant.log()
    return bag, log


def _report(bag: Path, out: Path) -> tuple[str, dict, str]:
    """Run biped_report on `bag`; return its console output, summary.json and report.md."""
    done = subprocess.run([sys.executable, '-m', 'biped_sim.cli.report', str(bag), '-o',
                           str(out)], capture_output=True, text=True, timeout=240, cwd=REPO,
                          env={**os.environ, 'MPLBACKEND': 'Agg'})
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((out / 'summary.json').read_text())
    return done.stdout, summary, (out / 'report.md').read_text()


def _decoded(bag: Path) -> tuple[dict[str, str], dict[str, list]]:
    """Topic -> schema name and topic -> messages, decoded from the bag's own schemas."""
    [path] = bag.glob('*.mcap')
    typestore = get_typestore(Stores.EMPTY)
    types: dict[str, str] = {}
    messages: dict[str, list] = {}
    with path.open('rb') as stream:
        for schema, channel, message in make_reader(stream).iter_messages():
            if schema.name not in typestore.fielddefs:
                typestore.register(get_types_from_msg(schema.data.decode(), schema.name))
            types[channel.topic] = schema.name
            messages.setdefault(channel.topic, []).append(
                typestore.deserialize_cdr(message.data, schema.name))
    return types, messages


def _send_goal(node, client: ActionClient) -> tuple[bytes, int]:
    """Send a knee move of 0.5 s; return its goal id and the result's status."""
    assert client.wait_for_server(timeout_sec=30.0), 'no action server'
    trajectory = JointTrajectory(joint_names=['right_knee'], points=[JointTrajectoryPoint(
        positions=[0.3], time_from_start=Duration(sec=0, nanosec=500_000_000))])
    sent = on_executor(node, lambda: client.send_goal_async(
        FollowJointTrajectory.Goal(trajectory=trajectory)))
    wait_until(sent.done, 30, 'the goal response')
    handle = sent.result()
    assert handle.accepted
    result = on_executor(node, handle.get_result_async)
    wait_until(result.done, 60, 'the goal result')
    return bytes(handle.goal_id.uuid), result.result().status


def test_a_goal_s_feedback_and_status_are_in_the_bag_and_a_clean_run_has_no_outage(tmp_path):
    sent: dict[str, object] = {}
    with probe_node('outage_action_client') as node:
        client = ActionClient(node, FollowJointTrajectory, ACTION)

        def during(_controller) -> None:
            sent['id'], sent['status'] = _send_goal(node, client)

        bag, _ = _record(tmp_path, 2.0, during)
        client.destroy()
    types, messages = _decoded(bag)
    feedback, status = f'/{ACTION_FEEDBACK}', f'/{ACTION_STATUS}'
    assert types[feedback] == 'control_msgs/action/FollowJointTrajectory_FeedbackMessage'
    assert types[status] == 'action_msgs/msg/GoalStatusArray'
    assert messages[feedback], 'no feedback in the bag'
    assert all(bytes(m.goal_id.uuid) == sent['id'] for m in messages[feedback])
    assert all('right_knee' in m.feedback.joint_names for m in messages[feedback])
    statuses = {(bytes(s.goal_info.goal_id.uuid), int(s.status))
                for m in messages[status] for s in m.status_list}
    assert (sent['id'], sent['status']) in statuses, statuses
    assert f'/{DIAGNOSTICS}' in types
    info = subprocess.run([sys.executable, '-m', 'biped_control.cli.bag', 'info', str(bag)],
                          capture_output=True, text=True, timeout=60, cwd=REPO)
    assert info.returncode == 0, info.stderr
    for topic, msgtype in ((feedback, types[feedback]), (status, types[status]),
                           ('/joint_trajectory', 'trajectory_msgs/msg/JointTrajectory')):
        assert topic in info.stdout and msgtype in info.stdout, info.stdout
    console, summary, report = _report(bag, tmp_path / 'report')
    print(f"{len(messages[feedback])} feedback, {len(messages[status])} status messages; "
          f"{console.strip().splitlines()[-1]}")
    outages = summary['run']['outages']
    assert outages['recorded'] and not outages['any'] and outages['events'] == [], outages
    assert summary['run']['tracking_scope'] is None
    assert 'Outages: none' in console
    assert "None: the plant's status (`diagnostics`" in report


def test_a_stopped_controller_s_hold_is_in_the_bag_and_named_by_the_report(tmp_path):
    times: dict[str, float] = {}

    def during(controller) -> None:
        time.sleep(0.5)
        os.kill(controller.proc.pid, signal.SIGSTOP)
        times['stopped'] = time.monotonic()
        time.sleep(STOP)
        os.kill(controller.proc.pid, signal.SIGCONT)
        times['resumed'] = time.monotonic()

    bag, log = _record(tmp_path, 2.0, during)
    console, summary, report = _report(bag, tmp_path / 'report')
    run = summary['run']
    holds = [event for event in run['outages']['events'] if event['kind'] == 'hold']
    print(console.strip().split('Outages:')[-1], run['tracking_scope'], sep='\n')
    assert len(holds) == 1, run['outages']
    [hold] = holds
    stopped = times['resumed'] - times['stopped']
    # The hold ends when the resumed controller answers again: on a loaded machine that
    # took 1.0 s past the SIGCONT (3.009 s held for 2.0 s stopped in a CI run).
    assert stopped - 1.0 < hold['wall_s'] < stopped + 2.0, (hold, stopped)
    assert 0.0 < hold['start_s'] < 2.0
    assert hold['start_s'] == hold['end_s']
    assert run['outages']['totals']['holds'] == 1
    plant_line = log[log.index('run outages: '):].splitlines()[0]
    assert f"holds 1 ({run['outages']['totals']['held_wall_s']:.3f} s wall" in plant_line
    assert f"hold at t = {hold['start_s']:.3f} s for {hold['wall_s']:.3f} s wall" in console
    assert f"| hold | {hold['start_s']:.3f} | {hold['wall_s']:.3f} s wall |" in report
    scope = run['tracking_scope']
    assert scope is not None and f"t = {hold['start_s']:.3f} s" in scope
    assert f"of {run['recorded_states']} recorded states" in scope
    assert f'Tracking {scope}.' in report
