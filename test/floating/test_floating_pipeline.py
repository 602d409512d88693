"""
End to end on the floating base: planner, whole-body controller and plant over Fast DDS.

`biped_launch -p base:=floating -p motion:=... --duration ... --record ...` runs the three
nodes in lockstep with the recorder; the bag is read back with the `mcap` reader and ROS's
deserializer. The pipeline must reproduce the in-process loop (`run_floating`), publish the
ZMP of the wrenches it recorded, stand still, end upright, and be deterministic.
"""

from __future__ import annotations

import dataclasses
import math
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, WrenchStamped
from mcap.reader import make_reader
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from biped_control.config import load_config
from biped_control.floating.motions import make_motion
from biped_control.ros.messages import ns_from_time
from biped_control.contracts.topics import FOOT_WRENCHES
from biped_sim.floating.loop import run_floating
from helpers import REPO

FLOATING = dataclasses.replace(load_config().robot, base='floating')
SWAY_TIME = 3.0     # s of sim time: the hold and the sway's first move and a half
STAND_TIME = 5.0    # s
DT = 1e-3           # s, the plant's timestep (biped.yaml)
TYPES = {'joint_states': JointState, 'base_state': Odometry, 'zmp': PointStamped,
         **{topic: WrenchStamped for topic in FOOT_WRENCHES}}


def _launch(bag: Path, motion: str, duration: float) -> subprocess.CompletedProcess:
    """Run biped_launch on the floating base; past its time it gets Ctrl-C, then fail."""
    args = ['-p', 'base:=floating', '-p', f'motion:={motion}', '--duration', str(duration),
            '--record', str(bag)]
    proc = subprocess.Popen([sys.executable, '-m', 'biped_control.cli.launch', *args],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=REPO)
    try:
        out, err = proc.communicate(timeout=180.0)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
        raise AssertionError(f'biped_launch {" ".join(args)} did not end:\n{out[-3000:]}'
                             f'{err[-3000:]}')
    assert proc.returncode == 0, out[-3000:] + err[-3000:]
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


def _read_bag(bag: Path) -> dict[str, list[bytes]]:
    """Topic (relative name) -> raw CDR messages in log order, via the mcap library only."""
    (path,) = bag.glob('*.mcap')
    out: dict[str, list[bytes]] = {}
    with open(path, 'rb') as stream:
        for _, channel, message in make_reader(stream).iter_messages():
            out.setdefault(channel.topic.lstrip('/'), []).append(message.data)
    return out


def _decoded(topics: dict[str, list[bytes]], topic: str) -> dict[int, object]:
    """Stamp [ns] -> message of `topic`."""
    messages = (deserialize_message(data, TYPES[topic]) for data in topics[topic])
    return {ns_from_time(msg.header.stamp): msg for msg in messages}


@pytest.fixture(scope='module')
def runs(tmp_path_factory):
    """Two identical sway runs and a stand: (launch output, bag topics) each."""
    out = {}
    for key, motion, duration in (('sway', 'sway', SWAY_TIME), ('sway_again', 'sway', SWAY_TIME),
                                  ('stand', 'stand', STAND_TIME)):
        bag = tmp_path_factory.mktemp(key) / 'bag'
        out[key] = (_launch(bag, motion, duration), _read_bag(bag))
    return out


def test_the_pipeline_is_run_floating(runs):
    """Every recorded state (base pose and joints) is the in-process loop's, to 1e-9."""
    _, topics = runs['sway']
    states = _decoded(topics, 'joint_states')
    bases = _decoded(topics, 'base_state')
    stamps = sorted(states)
    assert stamps == [round(k * DT * 1e9) for k in range(len(stamps))]
    assert len(stamps) == round(SWAY_TIME / DT) + 1
    reference = run_floating(make_motion('sway', FLOATING), duration=SWAY_TIME)
    assert reference.fall is None
    joints = np.array([states[s].position for s in stamps[:-1]])
    np.testing.assert_allclose(joints, reference.qpos[:, 7:], rtol=0.0, atol=1e-9)
    position = np.array([[getattr(bases[s].pose.pose.position, a) for a in 'xyz']
                         for s in stamps[:-1]])
    np.testing.assert_allclose(position, reference.base_position, rtol=0.0, atol=1e-9)


def test_the_zmp_is_that_of_the_recorded_foot_wrenches(runs):
    _, topics = runs['sway']
    zmp = _decoded(topics, 'zmp')
    wrenches = [_decoded(topics, topic) for topic in FOOT_WRENCHES]
    assert set(zmp) == set(wrenches[0]) == set(wrenches[1])
    weighted = 0
    for stamp, point in zmp.items():
        total = sum(np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z,
                              w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z])
                    for w in (feet[stamp] for feet in wrenches))
        published = [point.point.x, point.point.y, point.point.z]
        if total[2] <= 0.0:
            assert np.isnan(published).all()
            continue
        weighted += 1
        np.testing.assert_allclose(published, [-total[4] / total[2], total[3] / total[2], 0.0],
                                   rtol=0.0, atol=1e-9)
    assert weighted >= len(zmp) - 10


def test_standing_drifts_less_than_a_millimetre_and_ends_upright(runs):
    launched, topics = runs['stand']
    bases = _decoded(topics, 'base_state')
    stamps = sorted(bases)
    assert stamps[-1] == round(STAND_TIME * 1e9)
    position = np.array([[getattr(bases[s].pose.pose.position, a) for a in 'xyz']
                         for s in stamps])
    drift = np.linalg.norm(position - position[0], axis=1).max()
    assert drift < 1e-3, drift
    o = bases[stamps[-1]].pose.pose.orientation
    tilt = math.degrees(math.acos(1.0 - 2.0 * (o.x * o.x + o.y * o.y)))
    assert tilt < 1.0, tilt
    assert 'fall at' not in launched.stdout + launched.stderr


def test_the_sway_ends_upright(runs):
    launched, topics = runs['sway']
    bases = _decoded(topics, 'base_state')
    o = bases[max(bases)].pose.pose.orientation
    assert math.degrees(math.acos(1.0 - 2.0 * (o.x * o.x + o.y * o.y))) < 1.0
    assert 'fall at' not in launched.stdout + launched.stderr


def test_two_lockstep_runs_give_identical_commands_and_states(runs):
    (_, first), (_, second) = runs['sway'], runs['sway_again']
    assert len(first['effort_commands']) == round(SWAY_TIME / DT) + 1
    assert first['effort_commands'] == second['effort_commands']
    assert first['joint_states'] == second['joint_states']
