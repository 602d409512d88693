"""
The floating base on the node set: the motion plan's layout, the planner, the controller.

The planner and the controller run as real processes over DDS; the test process plays the
plant: MuJoCo stepped in the order of :func:`biped_sim.floating.loop.run_floating`, its
state published as the plant does (`base_state`, both foot wrenches, then `joint_states`,
one stamp), each step applying the controller's answer. The answers are checked against
:class:`biped_control.ros.floating.controller_step.WholeBodyStep` run here on the same messages,
and the run against `run_floating` itself.
"""

from __future__ import annotations

import dataclasses
import queue
import subprocess
import sys

import mujoco
import numpy as np
import pytest
from geometry_msgs.msg import PointStamped, PolygonStamped, WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.config import LEGS, load_config
from biped_control.floating.contact import support_polygon
from biped_control.floating.free_joint import mujoco_to_pinocchio, pinocchio_to_mujoco
from biped_control.floating.motions import MOTION_NAMES, make_motion
from biped_control.ros.floating.messages import base_state_message, wrench_message
from biped_control.ros.interface import (
    EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_PUB_QOS, LOOP_QOS, PLAN_QOS,
    TORQUE_TERMS, MessageError, joint_state, ns_from_time, plan_table, seconds_to_ns)
from biped_control.ros.floating.motion_plan import motion_from_message, motion_message
from biped_control.contracts.topics import (
    BASE_STATE, FLOATING_TERM_NAMES, FOOT_WRENCHES, SUPPORT_POLYGON, ZMP)
from biped_control.ros.floating.controller_step import SIDE_TOPICS, StampMatcher, WholeBodyStep
from biped_control.structure import biped_structure, foot_structure
from biped_sim.floating.loop import run_floating
from biped_sim.mjcf import load_model
from helpers import REPO
from helpers.ros_harness import probe_node, processes, wait_until

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
NAMES = list(FLOATING.joint_names)
FLOATING_ARGS = ('--ros-args', '-p', 'base:=floating')
_PLANT_TOPICS = ((BASE_STATE, Odometry), *((t, WrenchStamped) for t in FOOT_WRENCHES),
                 (JOINT_STATES, JointState))
_ANSWER_TOPICS = ((EFFORT_COMMANDS, Float64MultiArray), (TORQUE_TERMS, Float64MultiArray),
                  (ZMP, PointStamped), (SUPPORT_POLYGON, PolygonStamped))


def _same_reference(a, b) -> bool:
    """Tell whether two TaskReferences are equal in every number (bit for bit)."""
    for field in dataclasses.fields(a):
        x, y = getattr(a, field.name), getattr(b, field.name)
        if field.name == 'feet':
            if not all(np.array_equal(getattr(f, g.name), getattr(h, g.name))
                       for f, h in zip(x, y) for g in dataclasses.fields(f)):
                return False
        elif not np.array_equal(x, y):
            return False
    return True


# -- the motion_reference layout ------------------------------------------------------------
@pytest.mark.parametrize('name', MOTION_NAMES)
def test_motion_message_round_trip_gives_the_same_reference_bit_for_bit(name):
    """Through its CDR bytes, the motion's reference is the planner's at every time."""
    from rclpy.serialization import deserialize_message, serialize_message
    motion = make_motion(name, FLOATING)
    msg = deserialize_message(serialize_message(motion_message(motion)), Float64MultiArray)
    back = motion_from_message(msg)
    assert (back.name, back.duration) == (motion.name, motion.duration)
    np.testing.assert_array_equal(back.start.q, motion.start.q)
    rng = np.random.default_rng(1)
    steps = np.arange(seconds_to_ns(motion.duration + 0.5) // 1_000_000) * 1e-3
    times = np.concatenate((steps, rng.uniform(-1.0, motion.duration + 1.0, 500)))
    different = [t for t in times if not _same_reference(motion.reference(t),
                                                         back.reference(t))]
    assert different == []


def test_motion_message_is_labelled():
    """The blocks are named in the layout; the name rides in the first label."""
    msg = motion_message(make_motion('sway', FLOATING))
    labels = [(d.label, d.size) for d in msg.layout.dim]
    assert labels[:6] == [('motion:sway', 0), ('duration', 1), ('start_q', 17),
                          ('start_com', 3), ('start_soles', 24), ('torso_height', 1)]
    assert labels[6] == ('com_moves', 3 * 8)      # the sway: to one side, the other, back
    assert len(msg.data) == sum(size for _, size in labels)


@pytest.mark.parametrize('spoil, match', [
    (lambda m: m.layout.dim.pop(), 'expected the blocks'),
    (lambda m: setattr(m.layout.dim[0], 'label', 'sway'), 'expected the blocks'),
    (lambda m: setattr(m.layout.dim[2], 'size', 16), 'block sizes'),
    (lambda m: m.data.pop(), 'values, the blocks hold'),
    (lambda m: m.data.__setitem__(3, float('nan')), 'NaN or Inf'),
    (lambda m: m.data.__setitem__(len(m.data) - 7, -1.0), 'a CoM move: duration'),
], ids=['block-missing', 'unnamed', 'size', 'short', 'nan', 'negative-duration'])
def test_a_malformed_motion_message_is_refused(spoil, match):
    msg = motion_message(make_motion('sway', FLOATING))
    msg.data = list(msg.data)
    spoil(msg)
    with pytest.raises(MessageError, match=match):
        motion_from_message(msg)


def test_stamp_matcher_pairs_by_stamp_and_forgets_the_old():
    matcher = StampMatcher(SIDE_TOPICS)
    matcher.add(BASE_STATE, 2, 'b2')
    matcher.add(FOOT_WRENCHES[0], 1, 'r1')
    matcher.add(FOOT_WRENCHES[1], 2, 'l2')
    assert matcher.missing(2) == [FOOT_WRENCHES[0]]
    matcher.add(FOOT_WRENCHES[0], 2, 'r2')
    assert matcher.missing(2) == []
    assert matcher.take(2) == {BASE_STATE: 'b2', FOOT_WRENCHES[0]: 'r2',
                               FOOT_WRENCHES[1]: 'l2'}
    matcher.add(BASE_STATE, 1, 'late')            # older than the stamp taken: dropped
    assert matcher.missing(1) == list(SIDE_TOPICS)


# -- the planner ----------------------------------------------------------------------------
@pytest.mark.parametrize('motion, line', [
    ('stand_on_one_foot', "motion: 'stand_on_one_foot' is not possible with this leg: it has "
                          'no ankle roll, and with both soles flat the CoM stays 8.7 mm or '
                          'more outside a sole, so the weight cannot go over one foot'),
    ('step_in_place', "motion: 'step_in_place' is not possible with this leg"),
    ('hop', "motion: unknown motion 'hop': valid motions are stand, sway, squat"),
])
def test_the_planner_refuses_motions_it_cannot_plan_in_one_line(motion, line):
    proc = subprocess.run(
        [sys.executable, '-m', 'biped_control.ros.planner_node', *FLOATING_ARGS, '-p',
         f'motion:={motion}'], cwd=REPO, capture_output=True, text=True, timeout=60)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert len(lines) == 1 and lines[0].startswith(f'[FATAL] parameter error: {line}'), lines


def test_the_floating_planner_refuses_joint_requests_in_one_throttled_line(tmp_path):
    """joint_goal and joint_trajectory are not the whole-body controller's tasks."""
    from trajectory_msgs.msg import JointTrajectory
    from biped_control.ros.interface import GOAL_QOS, JOINT_GOAL, JOINT_TRAJECTORY
    with processes(tmp_path) as start, probe_node('request_probe') as node:
        planner = start('biped_control.ros.planner_node', *FLOATING_ARGS)
        planner.wait_for_log('published the motion stand')
        goals = node.create_publisher(JointState, JOINT_GOAL, GOAL_QOS)
        trajectories = node.create_publisher(JointTrajectory, JOINT_TRAJECTORY, GOAL_QOS)
        wait_until(lambda: goals.get_subscription_count() >= 1
                   and trajectories.get_subscription_count() >= 1, 20.0, 'the planner')
        for _ in range(3):
            goals.publish(JointState(name=['right_knee'], position=[0.5]))
        trajectories.publish(JointTrajectory(joint_names=['right_knee']))
        planner.wait_for_log('refused joint_trajectory')
        log = planner.wait_for_log('refused joint_goal')
    goal = [line for line in log.splitlines() if 'refused joint_goal' in line]
    trajectory = [line for line in log.splitlines() if 'refused joint_trajectory' in line]
    assert len(goal) == 1 and len(trajectory) == 1, log      # three goals: one line
    assert goal[0].startswith('[ERROR]') and goal[0].endswith(
        'refused joint_goal: on the floating base the whole-body controller runs the motion '
        'stand, not joint moves'), goal


class FloatingProbePlant:
    """The test's plant: MuJoCo stepped as run_floating does, its state published each step."""

    def __init__(self, node, motion, namespace=''):
        """Start in the motion's start state; the topics under `namespace` ('' or '/ns')."""
        config = CONFIG
        self.model = load_model(FLOATING, timestep=config.plant.timestep,
                                hard_stop_margin_deg=config.plant.hard_stop_margin_deg)
        self.model.actuator_ctrllimited[:] = 1
        self.model.actuator_ctrlrange[:] = (-FLOATING.joint_effort_limit,
                                            FLOATING.joint_effort_limit)
        self.feet = [self.model.geom(f'{leg}_foot_geom').id for leg in LEGS]
        self.dt = self.model.opt.timestep
        self.reset(motion)
        self.node = node
        self.publishers = {topic: node.create_publisher(kind, f'{namespace}/{topic}',
                                                        LOOP_PUB_QOS)
                           for topic, kind in _PLANT_TOPICS}
        self.answers = {topic: queue.Queue() for topic, _ in _ANSWER_TOPICS}
        self.subs = [node.create_subscription(kind, f'{namespace}/{topic}',
                                              self.answers[topic].put, LOOP_QOS)
                     for topic, kind in _ANSWER_TOPICS]

    def reset(self, motion) -> None:
        """Start (again) at rest in the motion's start state."""
        self.data = mujoco.MjData(self.model)
        self.data.qpos[:], self.data.qvel[:] = pinocchio_to_mujoco(
            motion.start.q, np.zeros(self.model.nv))
        mujoco.mj_forward(self.model, self.data)
        self.wrenches = self._foot_wrenches()
        self.tau = np.zeros(len(NAMES))

    def _foot_wrenches(self) -> np.ndarray:
        """Return the ground's wrench (2, 6) on each foot: force, moment about the origin."""
        out = np.zeros((2, 6))
        local = np.zeros(6)
        for i in range(self.data.ncon):
            contact = self.data.contact[i]
            mujoco.mj_contactForce(self.model, self.data, i, local)
            force = contact.frame.reshape(3, 3).T @ local[:3]
            for k, geom in enumerate(self.feet):
                if geom in (contact.geom1, contact.geom2):
                    on_foot = force if contact.geom2 == geom else -force
                    out[k, :3] += on_foot
                    out[k, 3:] += np.cross(contact.pos, on_foot)
        return out

    def ready(self) -> bool:
        return (self.publishers[JOINT_STATES].get_subscription_count() >= 1
                and all(sub.get_publisher_count() >= 1 for sub in self.subs))

    def publish_state(self, k: int, topics=(*SIDE_TOPICS, JOINT_STATES)):
        """mj_step1 at t_k and publish the state (or only `topics` of it); return the messages."""
        mujoco.mj_step1(self.model, self.data)
        q, v = mujoco_to_pinocchio(self.data.qpos, self.data.qvel)
        stamp = seconds_to_ns(k * self.dt)
        messages = {BASE_STATE: base_state_message(stamp, q[:7], v[:6]),
                    **{topic: wrench_message(stamp, self.wrenches[i])
                       for i, topic in enumerate(FOOT_WRENCHES)},
                    JOINT_STATES: joint_state(NAMES, stamp, q[7:], v[6:], self.tau)}
        for topic in (*SIDE_TOPICS, JOINT_STATES):
            if topic in topics:
                self.publishers[topic].publish(messages[topic])
        return messages

    def answer(self, timeout: float = 10.0) -> dict:
        """Wait for the controller's four answers to the state just published."""
        return {topic: box.get(timeout=timeout) for topic, box in self.answers.items()}

    def apply(self, tau: np.ndarray) -> None:
        """Apply `tau` for the step (mj_step2) and measure the contact wrenches it led to."""
        self.tau = np.array(tau)
        self.data.ctrl[:] = self.tau
        mujoco.mj_step2(self.model, self.data)
        self.wrenches = self._foot_wrenches()


# -- the controller answering a plant -------------------------------------------------------
STEPS = 800      # 0.8 s: the hold and the start of the sway's first move
RESTART_STEPS = 50


@pytest.fixture(scope='module')
def sway(tmp_path_factory):
    """
    Run the real planner (motion:=sway) and controller, the test's plant: STEPS steps.

    Then a state without its base_state and wrenches, a complete one, a fallen one, one
    after it, and RESTART_STEPS of the plant started again. Yields (records,
    joint_reference, late, after_late, fallen, after_fall, restarted, controller log): a
    record per step (also of `restarted`) is (the plant's messages, the node's answers, the
    answer computed here, by a fresh controller after the restart), the others are the
    node's answers (None: none came).
    """
    motion = make_motion('sway', FLOATING)
    tmp = tmp_path_factory.mktemp('sway')
    with processes(tmp) as start, probe_node('floating_probe') as node:
        posture = queue.Queue()
        node.create_subscription(Float64MultiArray, JOINT_REFERENCE, posture.put, PLAN_QOS)
        start('biped_control.ros.planner_node', *FLOATING_ARGS, '-p', 'motion:=sway')
        controller = start('biped_control.ros.controller_node', *FLOATING_ARGS)
        plant = FloatingProbePlant(node, motion)
        wait_until(plant.ready, 30.0, 'the controller to subscribe and publish')
        local = WholeBodyStep(FLOATING)
        local.reference = motion.reference
        records = []
        for k in range(STEPS):
            sent = plant.publish_state(k)
            got = plant.answer()
            records.append((sent, got, local.answer(sent[JOINT_STATES], sent)))
            plant.apply(np.array(got[EFFORT_COMMANDS].data))
        plant.publish_state(STEPS, topics=(JOINT_STATES,))
        controller.wait_for_log('no base_state, right_foot_wrench, left_foot_wrench with the '
                                f'stamp of joint_states t = {STEPS * 1e-3:.3f} s within 1 s: '
                                'no command for it')
        late = _maybe(plant)
        plant.publish_state(STEPS + 1)
        after_late = _maybe(plant)
        plant.data.qpos[3:7] = [np.cos(0.2), np.sin(0.2), 0.0, 0.0]   # rolled 22.9 deg
        plant.publish_state(STEPS + 2)
        fallen = _maybe(plant)
        plant.publish_state(STEPS + 3)
        after_fall = _maybe(plant)
        plant.reset(motion)         # the plant starts again: stamps from 0
        fresh = WholeBodyStep(FLOATING)
        fresh.reference = motion.reference
        restarted = []
        for k in range(RESTART_STEPS):
            sent = plant.publish_state(k)
            got = plant.answer()
            restarted.append((sent, got, fresh.answer(sent[JOINT_STATES], sent)))
            plant.apply(np.array(got[EFFORT_COMMANDS].data))
        yield (records, posture.get(timeout=10.0), late, after_late, fallen, after_fall,
               restarted, controller.log())


def _maybe(plant):
    """Return the node's answers to the state just published, None if none within 2 s."""
    try:
        return plant.answer(timeout=2.0)
    except queue.Empty:
        return None


def test_the_planner_publishes_the_start_posture_as_the_first_knot(sway):
    posture = plan_table(sway[1], len(NAMES))
    assert posture.n_knots == 1 and posture.start_time == 0.0
    np.testing.assert_array_equal(posture.q[0], make_motion('sway', FLOATING).start.q[7:])


def test_every_answer_equals_the_whole_body_step_here_bit_for_bit(sway):
    records = sway[0]
    for sent, got, expected in records:
        assert list(got[EFFORT_COMMANDS].data) == list(expected.effort.data)
        assert list(got[TORQUE_TERMS].data) == list(expected.terms.data)
    np.testing.assert_array_equal(
        np.array([got[EFFORT_COMMANDS].data for _, got, _ in records]),
        np.array([expected.report.tau for _, _, expected in records]))


def test_the_run_is_run_floating(sway):
    """The states the test's plant stepped under the node's torques are run_floating's."""
    records = sway[0]
    reference = run_floating(make_motion('sway', FLOATING), duration=STEPS * 1e-3)
    assert reference.fall is None
    q = np.array([sent[JOINT_STATES].position for sent, _, _ in records])
    np.testing.assert_allclose(q, reference.qpos[:, 7:], rtol=0.0, atol=1e-9)


def test_answers_carry_the_state_stamp_and_the_layouts(sway):
    for sent, got, _ in sway[0]:
        stamp = ns_from_time(sent[JOINT_STATES].header.stamp)
        for topic in (ZMP, SUPPORT_POLYGON):
            assert ns_from_time(got[topic].header.stamp) == stamp
            assert got[topic].header.frame_id == 'world'
        dims = got[TORQUE_TERMS].layout.dim
        assert [(d.label, d.size) for d in dims] == [('term', len(FLOATING_TERM_NAMES)),
                                                     ('joint', len(NAMES))]
        terms = np.reshape(got[TORQUE_TERMS].data, (len(FLOATING_TERM_NAMES), len(NAMES)))
        np.testing.assert_array_equal(terms[-1], got[EFFORT_COMMANDS].data)
        if np.all(np.abs(terms[-1]) < FLOATING.joint_effort_limit):
            np.testing.assert_allclose(terms[:-1].sum(axis=0), terms[-1], rtol=0.0,
                                       atol=1e-9)


def test_zmp_is_that_of_the_published_foot_wrenches(sway):
    for k, (sent, got, _) in enumerate(sway[0]):
        total = sum(np.array([w.wrench.force.x, w.wrench.force.y, w.wrench.force.z,
                              w.wrench.torque.x, w.wrench.torque.y, w.wrench.torque.z])
                    for w in (sent[topic] for topic in FOOT_WRENCHES))
        point = [got[ZMP].point.x, got[ZMP].point.y, got[ZMP].point.z]
        if total[2] == 0.0:     # the first steps: the soles only just touch
            assert k < 10 and np.isnan(point).all(), k
            continue
        np.testing.assert_allclose(point, [-total[4] / total[2], total[3] / total[2], 0.0],
                                   rtol=0.0, atol=1e-12)


def test_support_polygon_is_the_hull_of_both_full_soles(sway):
    """Both feet are down in the sway: the hull of their eight sole corners at the state."""
    import pinocchio as pin
    from biped_control.model import build_model
    model = build_model(FLOATING)
    data = model.createData()
    corners = [foot_structure(FLOATING, leg).sole_corners for leg in biped_structure(FLOATING)]
    for sent, got, _ in sway[0][::100]:
        q = np.concatenate((
            [getattr(sent[BASE_STATE].pose.pose.position, a) for a in 'xyz'],
            [getattr(sent[BASE_STATE].pose.pose.orientation, a) for a in 'xyzw'],
            sent[JOINT_STATES].position))
        pin.framesForwardKinematics(model, data, q)
        points = [data.oMf[model.getFrameId(f'{leg}_sole')].act(c)
                  for leg, leg_corners in zip(LEGS, corners) for c in leg_corners]
        hull = support_polygon(np.array(points))
        got_xy = np.array([[p.x, p.y] for p in got[SUPPORT_POLYGON].polygon.points])
        np.testing.assert_allclose(got_xy, hull, rtol=0.0, atol=1e-7)     # float32 points


def test_a_state_without_its_side_messages_is_warned_and_never_hangs(sway):
    _, _, late, after_late, _, _, _, log = sway
    assert late is None
    assert after_late is not None
    assert log.count('no base_state, right_foot_wrench, left_foot_wrench') == 1


def test_a_fall_is_one_error_line_and_the_controller_keeps_answering(sway):
    _, _, _, _, fallen, after_fall, _, log = sway
    assert fallen is not None and after_fall is not None
    falls = [line for line in log.splitlines() if 'fall at t = ' in line]
    assert len(falls) == 1 and '[ERROR]' in falls[0], falls
    assert f'fall at t = {(STEPS + 2) * 1e-3:.3f} s: torso tilt 22.9 deg > 10 deg' in falls[0]
    assert 'Traceback' not in log


def test_a_plant_started_again_gets_a_fresh_controller(sway):
    """Stamps going back: the node answers as a new controller would, bit for bit."""
    restarted, log = sway[6], sway[7]
    assert 'its stamps went back: starting afresh at t = 0.000 s' in log
    for _, got, expected in restarted:
        assert list(got[EFFORT_COMMANDS].data) == list(expected.effort.data)


def test_without_a_motion_the_controller_holds_the_first_state(tmp_path):
    """plan_timeout 0 and no planner: the first state's CoM, soles and posture are held."""
    motion = make_motion('squat', FLOATING)
    with processes(tmp_path) as start, probe_node('hold_probe') as node:
        # In a namespace of its own: the module's sway fixture may still run its nodes.
        controller = start('biped_control.ros.controller_node', *FLOATING_ARGS, '-p',
                           'plan_timeout:=0.0', '-r', '__ns:=/hold')
        plant = FloatingProbePlant(node, motion, namespace='/hold')
        wait_until(plant.ready, 30.0, 'the controller to subscribe and publish')
        local = WholeBodyStep(FLOATING)
        answers = []
        for k in range(100):
            sent = plant.publish_state(k)
            got = plant.answer()
            answers.append((got, local.answer(sent[JOINT_STATES], sent)))
            plant.apply(np.array(got[EFFORT_COMMANDS].data))
        log = controller.log()
    assert 'ready (plan_timeout is 0)' in log
    for got, expected in answers:
        assert list(got[EFFORT_COMMANDS].data) == list(expected.effort.data)
    held = local.reference(0.0)
    np.testing.assert_array_equal(held.posture, motion.start.q[7:])
    assert held.contact == (True, True)
