"""
The plant's step machine driven directly, without DDS: a clock of the test's own, real MuJoCo.

Truths: a :class:`MujocoPlant` built from the same description and stepped in process with
the same torques (the machine must reproduce it bit for bit), the lockstep rules of
DESIGN.md section 2 (one state per answer, never a step without one, stamps k * timestep),
the passive-dynamics torque -damping * qd, real time x real_time_factor for the pacer,
Pinocchio's gravity torque for the realtime hold, and the effort limit of the description for
the clamp.
"""

from __future__ import annotations

import numpy as np
import pytest

from biped_control import load_config
from biped_control.config import with_changes
from biped_control.robot import Robot
from biped_sim.plant import MujocoPlant
from biped_sim.plant_machine import MAX_LAG, Phase, PlantMachine

CONFIG = load_config()
ROBOT = Robot(CONFIG.robot)
N = 10


class Clock:
    """Wall time that moves only when the test says so."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


class Outputs:
    """The node side: every published state and the timers' wanted states."""

    def __init__(self) -> None:
        self.states: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        self.watchdog = False
        self.pacing = False

    def publish_state(self, stamp_ns, q, qd, effort):
        self.states.append((stamp_ns, q.copy(), qd.copy(), effort.copy()))

    def arm_watchdog(self, armed):
        self.watchdog = armed

    def pace_lone(self, running):
        self.pacing = running


class Log:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text):
        self.lines.append(('info', text))

    def warning(self, text):
        self.lines.append(('warning', text))

    def text(self) -> str:
        return '\n'.join(line for _, line in self.lines)


class Rig:
    """A machine over a real plant, its outputs, log and clock; `matched` is settable."""

    def __init__(self, **changes) -> None:
        self.config = with_changes(CONFIG.plant, **changes)
        self.clock, self.out, self.log = Clock(), Outputs(), Log()
        self.matched = True
        self.machine = PlantMachine(MujocoPlant(CONFIG.robot, self.config), self.config,
                                    self.out, self.log, lambda: self.matched, self.clock)

    def start(self, plan_q=None) -> None:
        if plan_q is not None:
            self.machine.plan(plan_q)
        self.clock.now += self.config.controller_wait
        assert self.machine.startup_tick()


def reference_run(q0, torques):
    """States [q, qd] of an in-process plant from rest at q0 under each torque in turn."""
    plant = MujocoPlant(CONFIG.robot, CONFIG.plant)
    plant.reset(q0)
    states = [(plant.q.copy(), plant.qd.copy())]
    for tau in torques:
        plant.step(tau)
        states.append((plant.q.copy(), plant.qd.copy()))
    return states


Q0 = np.radians(np.tile([10.0, 20.0, 5.0, 30.0, -5.0], 2))


def test_lockstep_one_state_per_answer_bit_for_bit():
    rig = Rig()
    rig.start(Q0)
    assert rig.machine.phase is Phase.LOCKSTEP and rig.out.watchdog
    torques = [np.full(N, 0.01 * k) for k in range(20)]
    for k, tau in enumerate(torques):
        assert len(rig.out.states) == k + 1 and rig.machine.in_flight
        rig.machine.command(tau)
    expected = reference_run(Q0, torques)
    assert [s[0] for s in rig.out.states] == [k * 1_000_000 for k in range(21)]
    for k, (stamp, q, qd, effort) in enumerate(rig.out.states):
        np.testing.assert_array_equal(q, expected[k][0])
        np.testing.assert_array_equal(qd, expected[k][1])
        np.testing.assert_array_equal(effort, torques[k - 1] if k else np.zeros(N))


def test_a_silent_controller_holds_the_plant():
    rig = Rig()
    rig.start()
    rig.machine.command(np.zeros(N))
    for _ in range(3):
        rig.clock.now += rig.config.command_timeout
        rig.machine.watchdog()
    assert len(rig.out.states) == 2 and rig.machine.k == 1, 'stepped without an answer'
    assert 'holding at t = 0.001 s' in rig.log.text()
    assert rig.log.text().count('holding') == 1, 'the warning is throttled'
    rig.machine.command(np.zeros(N))
    assert rig.machine.k == 2


def test_refused_command_applies_the_last_valid_one():
    rig = Rig()
    rig.start()
    valid = np.full(N, 0.2)
    rig.machine.command(valid)
    rig.machine.command(None)
    np.testing.assert_array_equal(rig.out.states[-1][3], valid)
    assert rig.machine.k == 2


def test_lone_plant_paces_passive_dynamics_at_real_time():
    rig = Rig(real_time_factor=2.0)
    rig.matched = False
    rig.start()
    assert rig.machine.phase is Phase.LONE and rig.out.pacing
    rig.clock.now += 0.010
    rig.machine.pace()
    assert rig.machine.k == 20, '10 ms of wall time at x2 is 20 steps of 1 ms'
    # Every step applied zero torque + damping: -timeout_damping * qd of the state before.
    for before, after in zip(rig.out.states[:-1], rig.out.states[1:]):
        np.testing.assert_array_equal(after[3], -rig.config.timeout_damping * before[2])


def test_lone_pacer_slips_instead_of_racing_after_a_stall():
    rig = Rig()
    rig.matched = False
    rig.start()
    rig.clock.now += 2 * MAX_LAG
    rig.machine.pace()
    assert rig.machine.k == 1
    assert 'behind real time x 1: slipping' in rig.log.text()


def test_controller_joins_a_lone_plant_after_a_quiet_period_and_leaves_it():
    rig = Rig(controller_loss='passive')
    rig.matched = False
    rig.start()
    rig.matched = True
    rig.machine.pace()
    assert rig.machine.phase is Phase.DRAINING and not rig.out.pacing and rig.out.watchdog
    published = len(rig.out.states)
    rig.machine.command(np.full(N, 5.0))        # an answer to a lone state: dropped
    assert len(rig.out.states) == published
    rig.machine.watchdog()                      # quiet for a timeout: lockstep, a fresh state
    assert rig.machine.phase is Phase.LOCKSTEP and len(rig.out.states) == published + 1
    assert not np.any(rig.out.states[-1][3] == 5.0)
    rig.matched = False
    rig.machine.watchdog()
    assert rig.machine.phase is Phase.LONE and rig.out.pacing


def test_pause_holds_the_state_and_an_answer_until_resumed():
    rig = Rig()
    rig.start()
    assert rig.machine.pause(True) == 'paused at t = 0.000 s' and not rig.out.watchdog
    rig.machine.command(np.full(N, 0.3))
    assert rig.machine.k == 0, 'stepped while paused'
    assert rig.machine.pause(True) == 'already paused'
    assert rig.machine.pause(False) == 'resumed at t = 0.001 s'   # the held answer applied
    assert rig.machine.k == 1
    np.testing.assert_array_equal(rig.out.states[-1][3], np.full(N, 0.3))


def test_reset_waits_for_the_answer_in_flight():
    rig = Rig()
    rig.start(Q0)
    for _ in range(5):
        rig.machine.command(np.zeros(N))
    assert rig.machine.reset() == (True, 'reset to the initial pose at rest, t = 0')
    assert rig.machine.k == 5 and len(rig.out.states) == 6, 'reset before the answer came'
    rig.machine.command(np.full(N, 9.0))        # the answer to state 5: not applied
    stamp, q, qd, effort = rig.out.states[-1]
    assert stamp == 0 and rig.machine.k == 0
    np.testing.assert_array_equal(q, Q0)
    np.testing.assert_array_equal(qd, np.zeros(N))
    np.testing.assert_array_equal(effort, np.zeros(N))


def test_reset_is_refused_before_the_start():
    rig = Rig()
    success, message = rig.machine.reset()
    assert not success and 'waiting for a controller and a plan' in message


def test_start_waits_for_a_plan_and_a_controller():
    rig = Rig()
    assert not rig.machine.startup_tick(), 'started without a plan'
    rig.machine.plan(Q0)
    assert rig.machine.startup_tick()
    np.testing.assert_array_equal(rig.out.states[0][1], Q0)


def test_end_time_stops_stepping_for_good():
    rig = Rig(end_time=0.005)
    rig.start()
    for _ in range(10):
        rig.machine.command(np.zeros(N))
    assert rig.machine.phase is Phase.ENDED and rig.machine.k == 5
    assert len(rig.out.states) == 6
    assert 'end_time reached at t = 0.005 s' in rig.log.text()
    assert rig.machine.reset()[0] is False


@pytest.mark.parametrize('fresh', [True, False])
def test_realtime_applies_the_latest_command_while_it_is_fresh(fresh):
    rig = Rig(mode='realtime')
    rig.start(Q0)
    assert rig.machine.phase is Phase.REALTIME and rig.out.states == []
    rig.machine.publish()
    rig.machine.accept(np.full(N, 0.1))
    if not fresh:
        rig.clock.now += 2 * rig.config.command_timeout
    assert rig.machine.realtime_step()
    effort = rig.out.states[-1][3]
    if fresh:
        np.testing.assert_array_equal(effort, np.full(N, 0.1))
    else:
        # At rest the hold is gravity compensation: Pinocchio's G(q) of the same model.
        np.testing.assert_allclose(effort, ROBOT.gravity(Q0), rtol=1e-9, atol=1e-12)
        assert 'holding the posture of t = 0.000 s' in rig.log.text()


def test_a_starved_realtime_controller_finds_the_robot_where_it_left_it():
    """Commands stop mid-motion: the plant brakes and holds that posture, it does not fall."""
    rig = Rig(mode='realtime')
    rig.start(Q0)
    rig.machine.publish()
    for _ in range(30):                         # 30 ms of zero torque: the legs start to fall
        rig.machine.accept(np.zeros(N))
        rig.machine.realtime_step()
    left = rig.machine.plant.q.copy()
    assert np.abs(rig.machine.plant.qd).max() > 0.1
    rig.clock.now += 2 * rig.config.command_timeout
    speeds = []
    for _ in range(2000):                       # 2 s without a command
        rig.machine.realtime_step()
        speeds.append(np.abs(rig.machine.plant.qd).max())
    # Critically damped towards the posture of the moment the commands went stale.
    assert max(speeds) <= speeds[0] + 1e-9, 'the hold gathered speed'
    np.testing.assert_allclose(rig.machine.plant.q, left, atol=1e-6)
    assert speeds[-1] < 1e-6
    rig.machine.accept(np.full(N, 0.01))        # commands again: applied as they come
    rig.machine.realtime_step()
    np.testing.assert_array_equal(rig.out.states[-1][3], np.full(N, 0.01))
    assert 'hold released' in rig.log.text()


def test_commands_beyond_the_effort_limit_are_clamped_reported_and_warned():
    rig = Rig()
    rig.start(Q0)
    limit = CONFIG.robot.joint_effort_limit
    huge = np.array([1e6, -1e6, 1e12, -1e12, 0.5, 30.0, -limit, limit, 0.0, 1e300])
    applied = np.clip(huge, -limit, limit)
    for _ in range(3):
        rig.machine.command(huge)
    expected = reference_run(Q0, [applied] * 3)
    for k in (1, 2, 3):
        np.testing.assert_array_equal(rig.out.states[k][3], applied)
        np.testing.assert_array_equal(rig.out.states[k][1], expected[k][0])
    assert np.isfinite(rig.machine.plant.qd).all()
    warnings = [text for level, text in rig.log.lines if 'clamped' in text]
    assert len(warnings) == 1, 'the warning is throttled'
    assert warnings[0].startswith(f'clamped commands to the effort limit +-{limit:g} N*m: '
                                  'right_hip_pitch 1e+06, right_hip_yaw -1e+06')
    assert 'left_hip_pitch 30' in warnings[0] and 'left_hip_roll' not in warnings[0]


def test_real_time_factor_reports():
    rig = Rig()
    assert rig.machine.summary() is None
    rig.start()
    for _ in range(100):
        rig.clock.now += 0.0005
        rig.machine.command(np.zeros(N))
    line = 'real-time factor 2.00 (sim 0.100 s in wall 0.050 s, 100 steps)'
    assert rig.machine.rtf_report() == line
    rig.clock.now += 1.0                        # idle time after the last step is not counted
    assert rig.machine.summary() == line


def test_realtime_applies_a_command_for_command_age_only():
    """Older than command_age, a command is no longer applied; the warning waits a timeout."""
    rig = Rig(mode='realtime', command_age=0.01, command_timeout=0.05)
    rig.start(Q0)
    rig.machine.publish()
    rig.machine.accept(np.full(N, 0.1))
    rig.clock.now += 0.009
    rig.machine.realtime_step()
    np.testing.assert_array_equal(rig.out.states[-1][3], np.full(N, 0.1))
    rig.clock.now += 0.002
    rig.machine.realtime_step()
    assert not np.array_equal(rig.out.states[-1][3], np.full(N, 0.1))
    assert 'holding' not in rig.log.text()
    rig.clock.now += 0.05
    rig.machine.realtime_step()
    assert 'no command for 0.061 s: holding the posture of t = 0.001 s' in rig.log.text()


def test_realtime_catching_up_applies_a_command_for_command_age_of_sim_time_only():
    """
    A plant catching up (many steps in no wall time) applies a command for command_age steps.

    After it was starved itself, the stepping thread takes the steps due in a burst; one
    torque held over all of them would be open loop (seen: 70 steps of 0.46 N m drove a hip
    20 deg past its limit at 15 rad/s). Past command_age of sim time the plant holds.
    """
    rig = Rig(mode='realtime', command_age=0.003)
    rig.start(Q0)
    rig.machine.publish()
    tau = np.full(N, 0.1)
    rig.machine.accept(tau)
    for _ in range(10):                         # the wall clock stands still
        rig.machine.realtime_step()
    applied = [np.array_equal(state[3], tau) for state in rig.out.states[1:]]
    assert applied == [True] * 3 + [False] * 7
    _, q, qd, _ = rig.out.states[3]             # the posture the plant holds from then on
    plant = MujocoPlant(CONFIG.robot, rig.config)
    plant.reset(q, qd)
    hold = plant.hold_torque(q, rig.config.hold_frequency_hz)
    np.testing.assert_array_equal(rig.out.states[4][3], hold)
