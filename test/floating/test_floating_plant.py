"""
The floating plant (:class:`biped_sim.floating.plant.FloatingPlant`) in process.

Truths: MuJoCo's own ``mj_step`` on a copy of the model (the plant's split step must be the
same physics bit for bit), the in-process loop's recorded run (the plant stepped alone with
its torques reproduces it), Newton's second law on Pinocchio's centre of mass (a push and
the measured contact forces change the linear momentum by their impulse; in free fall the
IMU reads zero, at rest +g up, the ZMP of the foot wrenches lies under the centre of mass)
and Pinocchio's placement of the start posture.

The `mujoco_plant` node with ``base:=floating`` runs as a real process over Fast DDS; the
test process is its controller (the whole-body QP of the `stand` motion on the states it
receives). Every message of every state must be what the in-process plant stepped with the
same torques and pushes reads out, bit for bit; stamps, start height, weight, pushes and
refusals are checked on the messages themselves.
"""

from __future__ import annotations

import dataclasses
import math
import re
import threading
import time
from collections import defaultdict
from dataclasses import dataclass, field

import mujoco
import numpy as np
import pinocchio as pin
import pytest
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import probe_node, processes, wait_until
from sensor_msgs.msg import Imu, JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.config import LEGS
from biped_control.floating.free_joint import quaternion_to_rotation
from biped_control.model import build_model
from biped_control.floating.motions import MotionError, make_motion, place_on_ground
from biped_control.ros.floating.messages import base_state_arrays, imu_arrays, wrench_arrays
from biped_control.ros.interface import (
    BASE_STATE, EFFORT_COMMANDS, FOOT_WRENCHES, IMU, JOINT_REFERENCE, JOINT_STATES, LOOP_QOS,
    PLAN_QOS, PUSH, PUSH_QOS, effort_command, ns_from_time, plan_message)
from biped_control.trajectory import quintic
from biped_control.floating.wholebody import WholeBodyController, torso_tilt
from biped_sim.floating.loop import run_floating
from biped_sim.floating.plant import FloatingPlant, Push
from biped_sim.plant import disturbance_torque

CONFIG = load_config()
FLOATING = dataclasses.replace(CONFIG.robot, base='floating')
DT = CONFIG.plant.timestep                  # s
DT_NS = int(round(DT * 1e9))
G = CONFIG.robot.gravity                    # m/s^2
STAND = make_motion('stand', FLOATING)
Q0 = STAND.start.q[7:]                      # rad, the stand's start: the node tests' first knot


@pytest.fixture(scope='module')
def pin_model():
    return WholeBodyController(FLOATING).model


def momentum(pin_model, plant: FloatingPlant) -> np.ndarray:
    """Return the linear momentum m v_com [N s] (3,) of the plant's state, by Pinocchio."""
    data = pin_model.createData()
    q, v = plant.pinocchio_state()
    pin.centerOfMass(pin_model, data, q, v)
    return pin.computeTotalMass(pin_model) * data.vcom[0].copy()


class Stand:
    """The whole-body QP of the `stand` motion, stepping a plant from its start at rest."""

    def __init__(self, plant: FloatingPlant) -> None:
        self.plant, self.k = plant, 0
        self.motion = make_motion('stand', FLOATING)
        self.controller = WholeBodyController(FLOATING)
        plant.reset(self.motion.start.q[7:])

    def run(self, steps: int, each=None) -> None:
        """Take `steps` steps; call `each()` after each of them."""
        for _ in range(steps):
            t = self.k * DT
            q, v = self.plant.pinocchio_state()
            report = self.controller.step(t, q, v, self.motion.reference(t))
            assert report.fall is None, report.fall
            self.plant.step(report.tau)
            self.k += 1
            if each is not None:
                each()


def airborne(plant: FloatingPlant, height: float = 0.5) -> None:
    """Lift the plant's zero-pose start `height` m off the ground, at rest."""
    q = place_on_ground(FLOATING, np.zeros(10))
    q[2] += height
    plant.reset_floating(q)


def test_a_step_is_mujocos_mj_step_bit_for_bit():
    """The split step (mj_step2, measure, mj_step1) is MuJoCo's mj_step on the same model."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    motion = make_motion('squat', FLOATING)
    plant.reset(motion.start.q[7:])
    model = plant.model
    data = mujoco.MjData(model)
    data.qpos[:] = plant.data.qpos
    rng = np.random.default_rng(5)
    for k in range(300):
        tau = rng.normal(0.0, 0.3, 10)
        plant.step(tau)
        data.ctrl[:] = tau
        mujoco.mj_step(model, data)
        np.testing.assert_array_equal(plant.data.qpos, data.qpos, err_msg=f'step {k}')
        np.testing.assert_array_equal(plant.data.qvel, data.qvel, err_msg=f'step {k}')
    assert plant.time == data.time


def test_the_plant_alone_reproduces_the_in_process_loop():
    """Stepped with a run_floating run's torques, the plant gives its states and wrenches."""
    motion = make_motion('sway', FLOATING)
    push = Push(np.array([0.0, 15.0, 0.0]), start=0.15, duration=0.05)
    result = run_floating(motion, duration=0.3, push=push)
    assert result.fall is None
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset(motion.start.q[7:])
    plant.schedule(push)
    np.testing.assert_array_equal(plant.data.qpos, result.qpos[0])
    for k, tau in enumerate(result.tau[:-1]):
        plant.step(tau)
        np.testing.assert_array_equal(plant.data.qpos, result.qpos[k + 1], err_msg=f'step {k}')
        np.testing.assert_array_equal(plant.sole_wrenches, result.wrenches[k])


def test_standing_wrenches_carry_the_weight_under_the_com_and_the_imu_reads_g(pin_model):
    """At rest under the QP: foot forces sum to m g, their ZMP is under the CoM, IMU +g up."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    standing = Stand(plant)
    # At t = 0 no step has led to the state: no wrench, the specific force of rest.
    np.testing.assert_array_equal(plant.foot_wrenches, np.zeros((2, 6)))
    np.testing.assert_allclose(plant.imu()[2], [0.0, 0.0, G], atol=1e-12)
    standing.run(500)
    weight = pin.computeTotalMass(pin_model) * G
    force = plant.foot_wrenches[:, :3].sum(axis=0)
    moment = plant.foot_wrenches[:, 3:].sum(axis=0)     # about the world origin
    np.testing.assert_allclose(force, [0.0, 0.0, weight], atol=1e-3 * weight)
    np.testing.assert_allclose(plant.foot_wrenches[:, 2], weight / 2, rtol=0.05)  # both feet
    zmp = np.array([-moment[1], moment[0]]) / force[2]
    data = pin_model.createData()
    com = pin.centerOfMass(pin_model, data, plant.pinocchio_state()[0])
    np.testing.assert_allclose(zmp, com[:2], atol=1e-4)             # m
    orientation, gyro, specific_force = plant.imu()
    np.testing.assert_array_equal(orientation, plant.base_state()[0][3:])
    np.testing.assert_allclose(specific_force, [0.0, 0.0, G], atol=0.01)
    np.testing.assert_allclose(gyro, np.zeros(3), atol=1e-3)        # rad/s


def test_foot_wrenches_are_the_sums_of_the_contact_points_forces():
    """Each foot's wrench (MuJoCo's cfrc_ext of its body) is its contacts' forces, summed."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    standing = Stand(plant)
    plant.schedule(Push(np.array([20.0, -15.0, 0.0]), 0.1, 0.1))
    feet = [plant.model.geom(f'{leg}_foot_geom').id for leg in LEGS]
    checked = 0
    for _ in range(300):
        standing.run(1)
        sums = np.zeros((2, 6))
        for force, _, point in plant.contacts:
            # Each contact point's force on its foot: which foot by the sole nearest to it.
            sole = np.argmin([np.linalg.norm(point[:2] - plant.data.geom_xpos[g][:2])
                              for g in feet])
            sums[sole] += np.concatenate([force, np.cross(point, force)])
        np.testing.assert_allclose(plant.foot_wrenches, sums, rtol=0.0, atol=1e-9)
        checked += len(plant.contacts) >= 4         # at least the corners of one sole
    assert checked >= 299


def test_the_realtime_hold_keeps_a_swaying_robot_standing_for_its_controller_to_resume():
    """
    The posture hold of a silent controller: joints held, torso upright, control resumes.

    One second of the sway under the whole-body QP, then two seconds of ``hold_torque`` (as
    the realtime plant applies it once no command is recent enough), then the QP again.
    """
    sway = make_motion('sway', FLOATING)
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    plant.reset_floating(sway.start.q)
    controller = WholeBodyController(FLOATING)

    def control(steps: int) -> None:
        for _ in range(steps):
            q, v = plant.pinocchio_state()
            report = controller.step(plant.time, q, v, sway.reference(plant.time))
            assert report.fall is None, report.fall
            plant.step(report.tau)
    control(1000)
    held, support = plant.q.copy(), plant.command.copy()
    height = plant.base_state()[0][2]
    tilts, errors = [], []
    for _ in range(2000):
        plant.step(plant.hold_torque(held, plant.hold_frequency_hz, support).copy())
        tilts.append(math.degrees(torso_tilt(plant.pinocchio_state()[0])))
        errors.append(np.abs(plant.q - held).max())
    assert max(errors) < 5e-3                              # rad, while the sway stops
    assert max(errors[-500:]) < 2e-4                       # rad, settled
    assert abs(plant.base_state()[0][2] - height) < 1e-4   # m: it does not sink
    assert max(tilts) < 1.0                                # deg
    np.testing.assert_allclose(plant.qd, 0.0, atol=1e-3)   # at rest
    control(1000)


def test_in_free_fall_the_imu_reads_zero_and_no_foot_carries_anything():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    airborne(plant)
    for _ in range(50):
        plant.step(np.zeros(10))
    np.testing.assert_allclose(plant.imu()[2], np.zeros(3), atol=1e-9)
    np.testing.assert_array_equal(plant.foot_wrenches, np.zeros((2, 6)))
    assert plant.contacts == []
    _, twist = plant.base_state()
    np.testing.assert_allclose(twist[:3], [0.0, 0.0, -G * 50 * DT], rtol=1e-9, atol=1e-12)


def test_a_push_changes_the_momentum_by_its_impulse_in_the_air(pin_model):
    """Airborne: a push F for T and gravity change m v_com by (F + m g) T, T in whole steps."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    airborne(plant)
    force, start, duration = np.array([12.0, -7.0, 3.0]), 0.02, 0.05
    plant.schedule(Push(force, start, duration))
    before = momentum(pin_model, plant)
    steps = 100
    for _ in range(steps):
        plant.step(np.zeros(10))
    change = momentum(pin_model, plant) - before
    mass = pin.computeTotalMass(pin_model)
    expected = force * duration + np.array([0.0, 0.0, -mass * G]) * steps * DT
    # Exact without the push (free fall); the push swings the limp legs, and the momentum of
    # a step's new velocities in its old posture is what the integration conserves: 2e-5.
    # One step more or less of the push would be 2 %.
    np.testing.assert_allclose(change, expected, rtol=1e-4)


def test_a_push_while_standing_is_balanced_by_the_measured_contact_forces(pin_model):
    """On the ground: d(m v_com) = (push + foot forces + m g) dt, the forces as measured."""
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    standing = Stand(plant)
    standing.run(200)
    mass = pin.computeTotalMass(pin_model)
    before = momentum(pin_model, plant)
    force = np.array([20.0, 0.0, 0.0])
    plant.push_now(force, duration=0.05)
    impulses = []
    standing.run(50, lambda: impulses.append(
        DT * (plant.foot_wrenches[:, :3].sum(axis=0) + [0.0, 0.0, -mass * G])))
    change = momentum(pin_model, plant) - before
    push_impulse = force * 0.05
    np.testing.assert_allclose(change, push_impulse + np.sum(impulses, axis=0),
                               atol=1e-4 * push_impulse[0])
    assert change[0] > 0.1 * push_impulse[0]        # the push did move the robot forward


def test_pushes_act_in_their_window_and_a_reset_ends_the_requested_ones():
    settings = dataclasses.replace(CONFIG.plant, push_force=(5.0, 0.0, 0.0), push_start=0.01,
                                   push_duration=0.02)
    plant = FloatingPlant(FLOATING, settings)
    assert [plant.push_force(t)[0] for t in (0.0, 0.01, 0.029, 0.03)] == [0.0, 5.0, 5.0, 0.0]
    for _ in range(5):
        plant.step(np.zeros(10))
    push = plant.push_now([0.0, 2.0, 0.0])          # from the next step, for push_duration
    assert (push.start, push.duration) == (5 * DT, 0.02)
    np.testing.assert_array_equal(plant.push_force(0.012), [5.0, 2.0, 0.0])
    np.testing.assert_array_equal(plant.data.xfrc_applied[plant.model.body('torso').id, :3],
                                  [0.0, 0.0, 0.0])     # the last step had none
    plant.step(np.zeros(10))
    np.testing.assert_array_equal(plant.data.xfrc_applied[plant.model.body('torso').id, :3],
                                  [0.0, 2.0, 0.0])
    plant.reset(np.zeros(10))
    np.testing.assert_array_equal(plant.push_force(0.012), [5.0, 0.0, 0.0])  # schedule stays


def test_reset_stands_the_posture_on_the_ground_at_rest():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    motion = make_motion('squat', FLOATING)
    plant.step(np.full(10, 1.0))
    plant.reset(motion.start.q[7:])
    pose, twist = plant.base_state()
    np.testing.assert_array_equal(pose, motion.start.q[:7])
    np.testing.assert_array_equal(plant.q, motion.start.q[7:])
    np.testing.assert_array_equal(twist, np.zeros(6))
    np.testing.assert_array_equal(plant.qd, np.zeros(10))
    assert plant.time == 0.0
    soles = [plant.data.site(f'{leg}_sole').xpos[2] for leg in LEGS]
    np.testing.assert_allclose(soles, 0.0, atol=1e-12)
    with pytest.raises(MotionError, match='the soles are not level'):
        plant.reset(np.radians([10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0]))


def test_commands_are_clamped_to_the_effort_limit():
    plant = FloatingPlant(FLOATING, CONFIG.plant)
    limit = FLOATING.joint_effort_limit
    tau = np.array([0.5, 100.0, -100.0, 0, 0, 0, 0, 0, 0, limit])
    clamped = plant.step(tau)
    np.testing.assert_array_equal(plant.command, np.clip(tau, -limit, limit))
    assert clamped.tolist() == [False, True, True] + [False] * 7


def test_mass_scale_and_disturbance_apply_as_on_the_fixed_plant():
    """plant_mass_scale scales the legs' links; the disturbance torque acts on the joints."""
    settings = dataclasses.replace(CONFIG.plant, plant_mass_scale=1.2,
                                   disturbance_amplitude=tuple(np.linspace(-0.2, 0.2, 10)))
    plant = FloatingPlant(FLOATING, settings)
    heavier = build_model(FLOATING.with_mass_scale(1.2))
    assert plant.model.body_subtreemass[0] == pytest.approx(pin.computeTotalMass(heavier),
                                                            rel=1e-12)
    plant.reset(STAND.start.q[7:])
    model, data = plant.model, mujoco.MjData(plant.model)
    data.qpos[:] = plant.data.qpos
    for k in range(20):
        data.qfrc_applied[6:] = disturbance_torque(np.array(settings.disturbance_amplitude),
                                                   data.qpos[7:])
        plant.step(np.zeros(10))
        mujoco.mj_step(model, data)
        np.testing.assert_array_equal(plant.data.qvel, data.qvel, err_msg=f'step {k}')
    assert np.any(data.qfrc_applied[6:] != 0.0)


def test_the_fixed_base_is_refused():
    with pytest.raises(ValueError, match="needs base 'floating', got 'fixed'"):
        FloatingPlant(CONFIG.robot, CONFIG.plant)


# -- the node, over DDS --------------------------------------------------------------------
PLANT = 'biped_sim.plant_node'
#: command_timeout [s, wall]: a stall of this shared machine must not hold the lockstep loop.
PATIENT = 1.0
#: The probe's readers: deep enough that nothing is dropped while the test process is busy.
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def plant_args(**params: object) -> list[str]:
    """Return the floating plant's command line (the package's file, `-p name:=value`)."""
    args = ['--ros-args', '--params-file', 'config/biped.yaml', '-p', 'base:=floating']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    return args


@dataclass
class Received:
    """Every floating message of one stamp [ns], as arrays."""

    joints: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None   # q, qd, effort
    base: tuple[np.ndarray, np.ndarray] | None = None                 # pose (7,), twist (6,)
    imu: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    wrenches: dict[str, np.ndarray] = field(default_factory=dict)


class WholeBodyProbe:
    """
    The test's controller: the whole-body QP of `stand` answering the plant's states.

    It records every message per stamp, and answers a state (once its joint_states and
    base_state are both in) with the QP's torques until `steps` states are answered;
    `before_answer(k)` runs before the answer to state k (to send pushes). Without `steps`
    it only listens (no effort_commands writer: the plant sees no controller).
    """

    def __init__(self, node, steps: int | None, before_answer=None,
                 first_knot: np.ndarray = Q0) -> None:
        self.received: dict[int, Received] = defaultdict(Received)
        self.order: list[int] = []                # joint_states stamps, as they came
        self.sent: list[np.ndarray] = []          # the torques answering state k
        self.walls: list[float] = []              # s, time.monotonic() of each joint_states
        self.steps, self._before = steps, before_answer
        self._controller = WholeBodyController(FLOATING)
        self._lock = threading.Lock()
        self._pub = (node.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
                     if steps is not None else None)
        self._plan = node.create_publisher(Float64MultiArray, JOINT_REFERENCE, PLAN_QOS)
        self._plan.publish(plan_message(quintic(first_knot, first_knot, 1.0).to_knots()))
        node.create_subscription(Odometry, BASE_STATE, self._on_base, PROBE_QOS)
        node.create_subscription(Imu, IMU, self._on_imu, PROBE_QOS)
        for topic in FOOT_WRENCHES:
            node.create_subscription(WrenchStamped, topic,
                                     lambda msg, topic=topic: self._on_wrench(topic, msg),
                                     PROBE_QOS)
        node.create_subscription(JointState, JOINT_STATES, self._on_joints, PROBE_QOS)

    def _on_base(self, msg: Odometry) -> None:
        stamp, pose, twist = base_state_arrays(msg)
        with self._lock:
            self.received[stamp].base = (pose, twist)
            self._answer(stamp)

    def _on_imu(self, msg: Imu) -> None:
        stamp, *values = imu_arrays(msg)
        with self._lock:
            self.received[stamp].imu = tuple(values)

    def _on_wrench(self, topic: str, msg: WrenchStamped) -> None:
        stamp, wrench = wrench_arrays(msg)
        with self._lock:
            self.received[stamp].wrenches[topic] = wrench

    def _on_joints(self, msg: JointState) -> None:
        stamp = ns_from_time(msg.header.stamp)
        with self._lock:
            self.received[stamp].joints = (np.array(msg.position), np.array(msg.velocity),
                                           np.array(msg.effort))
            self.order.append(stamp)
            self.walls.append(time.monotonic())
            self._answer(stamp)

    def _answer(self, stamp: int) -> None:
        """Answer the state of `stamp` once both its messages are in (lock held)."""
        got = self.received[stamp]
        k = len(self.sent)
        if (self._pub is None or got.joints is None or got.base is None or k >= self.steps
                or stamp != k * DT_NS):
            return
        if self._before is not None:
            self._before(k)
        t = k * DT
        q = np.concatenate([got.base[0], got.joints[0]])
        v = np.concatenate([got.base[1], got.joints[1]])
        tau = self._controller.step(t, q, v, STAND.reference(t)).tau
        self.sent.append(tau)
        self._pub.publish(effort_command(tau))

    def snapshot(self) -> tuple[list[int], dict[int, Received], list[np.ndarray]]:
        with self._lock:
            return list(self.order), dict(self.received), list(self.sent)


def assert_replayed(plant: FloatingPlant, received: dict[int, Received], torques) -> None:
    """Step `plant` with `torques`; every state's messages must be its read-outs bit for bit."""
    def check(k: int) -> None:
        got = received[k * DT_NS]
        pose, twist = plant.base_state()
        for name, sent, truth in (
                ('pose', got.base[0], pose), ('twist', got.base[1], twist),
                ('q', got.joints[0], plant.q), ('qd', got.joints[1], plant.qd),
                *zip(('orientation', 'gyro', 'specific force'), got.imu, plant.imu()),
                *((topic, got.wrenches[topic], wrench)
                  for topic, wrench in zip(FOOT_WRENCHES, plant.foot_wrenches))):
            np.testing.assert_array_equal(sent, truth, err_msg=f'{name} of state {k}')

    check(0)
    for k, tau in enumerate(torques, start=1):
        plant.step(tau)
        np.testing.assert_array_equal(received[k * DT_NS].joints[2], plant.command)
        check(k)


@pytest.mark.timeout(90)
def test_node_publishes_the_floating_topics_and_takes_scheduled_and_topic_pushes(tmp_path,
                                                                                 pin_model):
    """
    Lockstep under the test's whole-body QP: every topic for every state, the plant's physics.

    A scheduled push (parameters) and one from the `push` topic each move the torso; bad
    pushes are refused in one throttled line and change nothing: the in-process plant with
    the same torques and the two good pushes gives every message bit for bit.
    """
    n = 600
    scheduled = Push(np.array([40.0, 0.0, 0.0]), 0.3, 0.05)
    topic_push = np.array([0.0, 60.0, 0.0])

    def push_message(frame: str, force) -> WrenchStamped:
        msg = WrenchStamped()
        msg.header.frame_id = frame
        msg.wrench.force.x, msg.wrench.force.y, msg.wrench.force.z = force
        return msg

    def pushes(k: int) -> None:
        if k == 200:
            for bad in (push_message('torso', topic_push), push_message('', [math.nan, 0, 0]),
                        push_message('world', [2e4, 0.0, 0.0])):
                push_pub.publish(bad)
        elif k == 400:
            push_pub.publish(push_message('world', topic_push))

    with processes(tmp_path) as start, probe_node('floating_plant_test') as node:
        push_pub = node.create_publisher(WrenchStamped, PUSH, PUSH_QOS)
        probe = WholeBodyProbe(node, n, pushes)
        plant = start(PLANT, *plant_args(
            command_timeout=PATIENT, controller_name='/floating_plant_test',
            push_force=scheduled.force.tolist(),
            push_start=scheduled.start, push_duration=scheduled.duration))
        wait_until(lambda: len(probe.snapshot()[2]) >= n, 60, f'{n} answered states')
        wait_until(lambda: len(probe.snapshot()[0]) > n, 5, 'the state of the last answer')
        order, received, sent = probe.snapshot()
        log = plant.log()
    print(f'lockstep: {n / (probe.walls[n] - probe.walls[0]):.0f} steps/s with the test '
          'process answering')
    assert 'controller matched' in log
    assert order == [k * DT_NS for k in range(n + 1)]
    for k in range(n + 1):                  # every topic, with the state's stamp
        got = received[k * DT_NS]
        assert got.base is not None and got.imu is not None, f'state {k}'
        assert set(got.wrenches) == set(FOOT_WRENCHES), f'state {k}'
    # The start: the plan's first knot standing on the ground, at rest.
    np.testing.assert_array_equal(received[0].base[0], place_on_ground(FLOATING, Q0)[:7])
    np.testing.assert_array_equal(received[0].joints[0], Q0)
    # Settled before the push: the feet carry the weight, the IMU reads +g.
    before = received[int(round(0.29 / DT)) * DT_NS]
    weight = pin.computeTotalMass(pin_model) * G
    total = sum(before.wrenches.values())
    np.testing.assert_allclose(total[:3], [0.0, 0.0, weight], atol=1e-3 * weight)
    np.testing.assert_allclose(before.imu[2], [0.0, 0.0, G], atol=0.01)
    # Each push moves the torso along it (world velocity of the torso frame's origin).
    velocity = np.array([quaternion_to_rotation(np.roll(received[k * DT_NS].base[0][3:], 1))
                         @ received[k * DT_NS].base[1][:3] for k in range(n + 1)])
    assert np.abs(velocity[:300, :2]).max() < 1e-3
    assert velocity[300:400, 0].max() > 0.02
    assert np.abs(velocity[300:400, 1]).max() < 1e-3
    refused = [line for line in log.splitlines() if 'refused push' in line]
    assert len(refused) == 1, refused
    assert "push: expected frame 'world' (or empty), got 'torso'" in refused[0]
    match = re.search(r'push \[0\.0, 60\.0, 0\.0\] N from t = ([0-9.]+) s for 0\.05 s', log)
    assert match, log
    k_push = int(round(float(match.group(1)) / DT))
    # Sent before the answer to state 400; taken once the plant's command burst (at most
    # pump.BURST of wall time) lets its executor run.
    assert 400 <= k_push < 460
    assert velocity[k_push + 1:, 1].max() > 0.02
    # Nothing else pushed: the in-process plant with both pushes gives every message.
    twin = FloatingPlant(FLOATING, dataclasses.replace(
        CONFIG.plant, push_force=tuple(scheduled.force), push_start=scheduled.start,
        push_duration=scheduled.duration))
    twin.reset(Q0)
    twin.schedule(Push(topic_push, k_push * DT, scheduled.duration))
    assert_replayed(twin, received, sent)


@pytest.mark.timeout(60)
def test_lone_floating_plant_falls_as_in_process_and_refuses_a_start_it_cannot_stand(tmp_path):
    """No controller: passive steps (zero torque + damping) like the in-process plant."""
    steps = 300
    bad_knot = np.radians([10.0, 0, 0, 0, 0, 0, 0, 0, 0, 0])
    with processes(tmp_path) as start, probe_node('floating_plant_lone') as node:
        listener = WholeBodyProbe(node, None, first_knot=bad_knot)
        plant = start(PLANT, *plant_args(controller_wait=2.0))
        wait_until(lambda: len(listener.snapshot()[0]) > steps, 20, f'{steps} lone states')
        plant.wait_for_log('refused plan', 5)
        order, received, _ = listener.snapshot()
        log = plant.log()
    assert "refused plan: its first knot cannot be the floating start: start posture" in log
    assert 'starting at the zero pose (no plan)' in log
    assert order[:steps + 1] == [k * DT_NS for k in range(steps + 1)]
    twin = FloatingPlant(FLOATING, CONFIG.plant)
    twin.reset(np.zeros(10))
    damping = CONFIG.plant.timeout_damping
    torques = []
    for k in range(steps):
        torques.append(-damping * received[k * DT_NS].joints[1])
    assert_replayed(twin, received, torques)
    assert twin.base_state()[0][2] < place_on_ground(FLOATING, np.zeros(10))[2]   # sinks


@pytest.mark.timeout(60)
def test_a_push_after_end_time_is_refused_in_one_line(tmp_path):
    """After end_time nothing steps: a push then is refused, not announced as acting."""
    steps = 100
    with processes(tmp_path) as start, probe_node('floating_plant_end') as node:
        push_pub = node.create_publisher(WrenchStamped, PUSH, PUSH_QOS)
        WholeBodyProbe(node, 2 * steps)      # answers every state up to the end
        plant = start(PLANT, *plant_args(command_timeout=PATIENT, end_time=steps * DT,
                                         controller_name='/floating_plant_end'))
        plant.wait_for_log('end_time reached', 30)
        wait_until(lambda: push_pub.get_subscription_count() > 0, 5, 'the plant on push')
        msg = WrenchStamped()
        msg.header.frame_id = 'world'
        msg.wrench.force.x = 40.0
        push_pub.publish(msg)
        plant.wait_for_log('refused push', 5)
        log = plant.log()
    assert 'refused push: end_time reached, nothing steps any more' in log
    assert not re.search(r'push \[40\.0, 0\.0, 0\.0\] N from t', log), log
