"""
End to end on the floating base: planner, whole-body controller and plant over Fast DDS.

`biped_launch -p base:=floating -p motion:=... --duration ... --record ...` runs the three
nodes in lockstep with the recorder; the bag is read back with the `mcap` reader and ROS's
deserializer. The pipeline must reproduce the in-process loop (`run_floating`), publish the
ZMP of the wrenches it recorded, stand still, end upright, and be deterministic. In
``mode:=realtime`` (no recorder: a fourth busy process on two cores) the torso, heard by a
probe, must sway as the in-process loop's does, and the plant's summary count every step.
"""

from __future__ import annotations

import dataclasses
import math
import re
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
from biped_control.ros.floating.messages import base_state_arrays
from biped_control.ros.interface import BASE_STATE
from biped_control.ros.messages import ns_from_time
from biped_control.contracts.topics import FOOT_WRENCHES
from biped_sim.floating.loop import run_floating
from helpers import REPO
from helpers.ros_harness import probe_node

FLOATING = dataclasses.replace(load_config().robot, base='floating')
SWAY_TIME = 3.0     # s of sim time: the hold and the sway's first move and a half
STAND_TIME = 5.0    # s
DT = 1e-3           # s, the plant's timestep (biped.yaml)
TYPES = {'joint_states': JointState, 'base_state': Odometry, 'zmp': PointStamped,
         **{topic: WrenchStamped for topic in FOOT_WRENCHES}}


def _launch(bag: Path | None, motion: str, duration: float, *params: str
            ) -> subprocess.CompletedProcess:
    """Run biped_launch on the floating base; past its time it gets Ctrl-C, then fail."""
    args = ['-p', 'base:=floating', '-p', f'motion:={motion}', '--duration', str(duration),
            *(arg for param in params for arg in ('-p', param)),
            *(('--record', str(bag)) if bag is not None else ())]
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


#: The plant's realtime line in its run summary (biped_sim.plant_machine.RealtimeCommands).
_REALTIME = re.compile(r'realtime commands: ([\d.]+) % of (\d+) steps with a fresh command '
                       r'\(the answer to the state just before\), (\d+) with an older '
                       r'answer, (\d+) held without a command; by the age of the state '
                       r'answered \(0, 1, 2, 3\+ steps\): ([\d., ]+) %, unlabelled (\d+)')


@pytest.mark.serial
def test_a_realtime_floating_run_sways_as_in_process_and_counts_every_step():
    """
    A realtime floating run sways as the in-process loop does and counts every step.

    ``mode:=realtime``: the plant steps on the wall clock with the whole-body controller's
    latest answer. Heard by a probe, the torso follows the in-process (lockstep) loop's sway
    within a third of its excursion and covers most of it (a posture hold would keep it still),
    the robot ends upright, and the plant's summary accounts for every step it took.
    """
    heard: dict[int, np.ndarray] = {}

    def on_base(data: bytes) -> None:
        stamp, pose, _ = base_state_arrays(deserialize_message(data, Odometry))
        heard[stamp] = pose
    with probe_node('realtime_floating_probe') as node:
        node.create_subscription(Odometry, BASE_STATE, on_base, 100, raw=True)
        launched = _launch(None, 'sway', SWAY_TIME, 'mode:=realtime')
    log = launched.stdout + launched.stderr
    assert 'fall at' not in log, log[-3000:]
    counted = _REALTIME.search(log)
    assert counted, log[-3000:]
    share, steps, older, held = (float(counted.group(1)), int(counted.group(2)),
                                 int(counted.group(3)), int(counted.group(4)))
    by_age = [float(value) for value in counted.group(5).split(', ')]
    # Counted from the controller's first answer on, so a few steps short of the run's.
    assert round(SWAY_TIME / DT) - 50 <= steps <= round(SWAY_TIME / DT), steps
    assert abs(share / 100 * steps + older + held - steps) <= 0.0005 * steps + 1
    # Every applied command says which state it answers: the ages and the holds are all.
    assert by_age[0] == share and int(counted.group(6)) == 0
    assert abs(sum(by_age) / 100 * steps + held - steps) <= 0.002 * steps + 2
    late = re.search(r'late steps (\d+)', log)
    assert late and int(late.group(1)) == held, log[-2000:]
    reference = run_floating(make_motion('sway', FLOATING), duration=SWAY_TIME)
    stamps = sorted(stamp for stamp in heard if stamp < round(SWAY_TIME * 1e9))
    assert len(stamps) > 0.9 * SWAY_TIME / DT, f'{len(stamps)} states heard'
    index = [round(stamp / (DT * 1e9)) for stamp in stamps]
    y = np.array([heard[stamp][1] for stamp in stamps])     # the sway is sideways
    expected = reference.base_position[index, 1]
    sway = np.ptp(reference.base_position[:, 1])
    deviation = np.abs(y - expected).max()
    assert deviation < 0.35 * sway, (f'torso y {deviation * 1e3:.3f} mm from the in-process '
                                     f'sway of {sway * 1e3:.3f} mm')
    assert np.ptp(y) > 0.8 * sway, (np.ptp(y), sway)
    o = heard[stamps[-1]][3:7]
    assert math.degrees(math.acos(1.0 - 2.0 * (o[0] ** 2 + o[1] ** 2))) < 1.0
