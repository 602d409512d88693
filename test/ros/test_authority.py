"""
Who commands the plant, and a hung controller told from a dead one: faults from outside.

Every test runs the real nodes as separate processes over Fast DDS and injects the fault the
way a user meets it: a plain rclpy node that reads `joint_states` and writes zeros on
`effort_commands` started first, a second controller of the same name, a second plant of
one controller, a debugger's SIGSTOP of the controller, a kill -9. The truths are the stamps
the plant wrote, the state each command says it answers (its answer label) and the effort
the plant reports applied, the plans' tracking error, the ROS graph and the wall clock.
"""

from __future__ import annotations

import os
import re
import signal
import threading
import time
from collections import defaultdict

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from helpers.ros_harness import REPO, probe_node, processes, wait_until
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control import load_config
from biped_control.control import ComputedTorqueController
from biped_control.robot import Robot
from biped_control.scenarios import paper_sweep
from biped_control.contracts.topics import DIAGNOSTICS
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, EFFORT_COMMANDS, JOINT_STATES, LIVELINESS_LEASE, LOOP_QOS,
    effort_command, ns_from_time)
from biped_control.ros.messages import command_answer

CONFIG = load_config()
SWEEP = paper_sweep(CONFIG.robot, CONFIG.planner).to_knots()
LAW = ComputedTorqueController.from_config(Robot(CONFIG.robot), CONFIG.controller)
DT_NS = int(round(CONFIG.plant.timestep * 1e9))
DAMPING = CONFIG.plant.timeout_damping      # N m s / rad
PARAMS = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
PLANNER, CONTROLLER, PLANT = ('biped_control.ros.planner_node',
                              'biped_control.ros.controller_node', 'biped_sim.plant_node')
#: The probe's readers: deep and volatile, as the streams are (the plant starts once they match).
PROBE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20000,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
#: The pipeline's usual tracking error on the paper's sweep [rad] (test_pipeline.py).
TRACKING = 1e-3
#: How long a controller is stopped (a debugger's breakpoint) [s, wall].
STOP = 3.0

# Serial: wall-clock windows (stops, kills, leases, deadlines) that a test beside it would
# stretch.
pytestmark = [pytest.mark.timeout(180), pytest.mark.serial]


def _plant(*params: str) -> list[str]:
    """Return the plant's command line with `-p name:=value` for each of `params`."""
    return [*PARAMS, *(arg for param in params for arg in ('-p', param))]


class _Loop:
    """Everything a probe hears of the loop: states, commands (with what they answer)."""

    def __init__(self, node) -> None:
        self._lock = threading.Lock()
        self.states: list[tuple[int, np.ndarray, np.ndarray, np.ndarray, float]] = []
        #: (stamp answered or None, torques, wall) of every effort_commands message.
        self.commands: list[tuple[int | None, np.ndarray, float]] = []
        self.desired: list[tuple[int, np.ndarray]] = []
        #: The plant's status (level, message, values) of every diagnostics message.
        self.status: list[tuple[int, str, dict[str, str]]] = []
        node.create_subscription(JointState, JOINT_STATES, self._on_state, PROBE_QOS)
        node.create_subscription(DiagnosticArray, DIAGNOSTICS, self._on_status, PROBE_QOS)
        node.create_subscription(Float64MultiArray, EFFORT_COMMANDS, self._on_command,
                                 PROBE_QOS)
        node.create_subscription(JointState, DESIRED_JOINT_STATES, self._on_desired, PROBE_QOS)

    def _on_state(self, msg: JointState) -> None:
        with self._lock:
            self.states.append((ns_from_time(msg.header.stamp), np.array(msg.position),
                                np.array(msg.velocity), np.array(msg.effort), time.monotonic()))

    def _on_command(self, msg: Float64MultiArray) -> None:
        answer = command_answer(msg)
        with self._lock:
            self.commands.append((answer, np.array(msg.data), time.monotonic()))

    def _on_desired(self, msg: JointState) -> None:
        with self._lock:
            self.desired.append((ns_from_time(msg.header.stamp), np.array(msg.position)))

    def _on_status(self, msg: DiagnosticArray) -> None:
        with self._lock:
            self.status += [(ord(status.level), status.message,
                             {value.key: value.value for value in status.values})
                            for status in msg.status]

    def count(self) -> int:
        with self._lock:
            return len(self.states)

    def last_status(self) -> tuple[int, str, dict[str, str]] | None:
        with self._lock:
            return self.status[-1] if self.status else None

    def last_stamp(self) -> int:
        with self._lock:
            return self.states[-1][0] if self.states else -1

    def snapshot(self) -> tuple[list, list, list]:
        with self._lock:
            return list(self.states), list(self.commands), list(self.desired)


def _answers(commands: list) -> dict[int, list[np.ndarray]]:
    """Stamp -> the torques of every command that says it answers the state of that stamp."""
    by_stamp: dict[int, list[np.ndarray]] = defaultdict(list)
    for stamp, tau, _ in commands:
        by_stamp[stamp].append(tau)
    return by_stamp


def _distinct(states: list) -> list:
    """Return the states in order, one published again (after an outage) once."""
    seen: set[int] = set()
    return [state for state in states if not (state[0] in seen or seen.add(state[0]))]


def law_answer(state: tuple) -> np.ndarray:
    """
    Return the controller's answer to `state` as the law computes it here (installed config).

    Past the start's blend (``reengage_duration``) the reference is the planner's sweep at
    the state's stamp; the law is memoryless with ``integral_gain`` 0 (the installed value):
    the node's answer is this, bit for bit (test_controller_node.py checks it so).
    """
    stamp, q, qd = state[0], state[1], state[2]
    q_ref, qd_ref, qdd_ref = SWEEP.sample(stamp / 1e9)
    return LAW.compute(q, qd, q_ref, qd_ref, qdd_ref, 0.0).total


def assert_no_stale_command_applied(states: list, commands: list, killed: bool = False) -> None:
    """
    Check that every state's effort answers the state before it, or is the passive torque.

    The plant reports the torque applied during the step that led to a state; the commands
    say which state they answer: so a command applied to any other state than the one it
    answers shows here as an effort that is no answer to the state before.

    `killed`: a controller was killed (SIGKILL) in the run. Its last commands may have
    reached the plant and not this third reader (a dead writer repeats nothing; in a CI run
    the probe missed two). A state whose answer the probe never heard must then show the
    law's own answer to it, computed here (:func:`law_answer`), and no other state's.
    """
    answers = _answers(commands)
    states = _distinct(states)
    for before, state in zip(states, states[1:]):
        effort = state[3]
        if killed and not answers[before[0]]:
            np.testing.assert_allclose(
                effort, law_answer(before), rtol=0.0, atol=1e-9,
                err_msg=f'the state of t = {state[0] / 1e9:.3f} s shows an effort that is not '
                        f'the answer to the state of t = {before[0] / 1e9:.3f} s')
            continue
        passive = np.array_equal(effort, -DAMPING * before[2])
        assert passive or any(np.array_equal(effort, tau) for tau in answers[before[0]]), (
            f'the state of t = {state[0] / 1e9:.3f} s shows an effort that answers no state '
            f'of t = {before[0] / 1e9:.3f} s ({len(answers[before[0]])} commands heard '
            'answer it): a stale command was applied')


def assert_consecutive(states: list) -> None:
    """Check that the stamps advance a timestep at a time (a state published again aside)."""
    stamps = np.array([state[0] for state in _distinct(states)])
    assert np.all(np.diff(stamps) == DT_NS), 'the stamps skip, repeat or go back'


def assert_tracks(states: list, desired: list) -> float:
    """Check that the positions track the controller's reference; return the error [rad]."""
    positions = {stamp: q for stamp, q, *_ in states}
    error = max(np.abs(q_ref - positions[stamp]).max() for stamp, q_ref in desired
                if stamp in positions)
    assert error < TRACKING, f'tracking error {error:.3g} rad'
    return error


def _outages(log: str) -> dict[str, float]:
    """Return the counts of the plant's `run outages:` line."""
    match = re.search(r'run outages: holds (\d+) \(([0-9.]+) s wall, sim time frozen; longest '
                      r'([0-9.]+) s\), controller losses (\d+), passive steps (\d+), late steps '
                      r'(\d+), stale commands (\d+), foreign writers (\d+)', log)
    assert match, f'no outage line in the log:\n{log[-3000:]}'
    names = ('holds', 'held', 'longest', 'losses', 'passive', 'late', 'stale', 'foreign')
    return {name: float(value) for name, value in zip(names, match.groups())}


def _frozen_during(states: list, start: float, end: float) -> set[int]:
    """Return the stamps the probe received between wall times `start` and `end`."""
    return {stamp for stamp, *_, wall in states if start < wall < end}


# == 1. authority ============================================================================

def test_an_impostor_started_first_never_drives_the_plant(tmp_path):
    """
    A plain node reading joint_states and writing zeros, started first, is named and ignored.

    The plant waits for the controller it is configured for (`controller_name`), which then
    drives the whole run and tracks the plan as usual; the impostor is named once in the
    plant's log and counted in its run summary.
    """
    end_time = 1.0
    with (processes(tmp_path) as start, probe_node('impostor') as impostor,
          probe_node('authority_probe') as probe):
        loop = _Loop(probe)
        zeros = effort_command(np.zeros(10))
        publisher = impostor.create_publisher(Float64MultiArray, EFFORT_COMMANDS, LOOP_QOS)
        impostor.create_subscription(JointState, JOINT_STATES,
                                     lambda _msg: publisher.publish(zeros), LOOP_QOS)
        impostor.create_timer(0.005, lambda: publisher.publish(zeros))
        # It waits for its controller however long this loaded machine takes to start it.
        plant = start(PLANT, *_plant(f'end_time:={end_time}', 'controller_wait:=120.0'))
        plant.wait_for_log("ignoring /effort_commands from /impostor", 30)
        time.sleep(1.0)
        assert 'starting at' not in plant.log(), 'the plant started with the impostor'
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        plant.wait_for_log('end_time reached', 60)
        time.sleep(0.3)
        assert plant.stop() == 0
        states, _, desired = loop.snapshot()
        log, controller_log = plant.log(), controller.log()
    assert log.count('ignoring /effort_commands from /impostor') == 1, log
    assert 'controller: /computed_torque_controller (participant' in log
    assert len(states) == round(end_time / CONFIG.plant.timestep) + 1
    assert_consecutive(states)
    error = assert_tracks(states, desired)
    assert min(np.abs(state[3]).max() for state in states[1:]) > 0.0, 'a zero command applied'
    outages = _outages(log)
    assert outages['foreign'] == 1 and '(/impostor (' in log, log[-2000:]
    assert 'standby' not in controller_log and 're-engaging' not in controller_log
    print(f'impostor ignored: tracking error {error:.2e} rad; plant log:\n'
          + '\n'.join(line for line in log.splitlines() if 'impostor' in line))


def test_a_second_controller_of_the_same_name_stands_by_and_takes_over(tmp_path):
    """
    A second `computed_torque_controller` says it stands by, answers nothing, and takes over.

    Every state is answered once (one command per stamp, every command naming its state);
    when the first controller is killed, the plant holds, the second one drives and the run
    tracks as before.
    """
    with processes(tmp_path) as start, probe_node('authority_probe') as probe:
        loop = _Loop(probe)
        start(PLANNER, *PARAMS)
        first = start(CONTROLLER, *PARAMS)
        plant = start(PLANT, *PARAMS)
        # Past the start's blend (reengage_duration 0.5 s): the law's answers are computable.
        wait_until(lambda: loop.count() > 600, 60, 'lockstep with the first controller')
        second = start(CONTROLLER, *PARAMS)
        second.wait_for_log('standby: plant /mujoco_plant obeys another '
                            '/computed_torque_controller', 30)
        before = loop.count()
        wait_until(lambda: loop.count() > before + 300, 30, 'lockstep next to the standby')
        first.proc.kill()
        second.wait_for_log('standby over: answering plant /mujoco_plant', 10)
        taken_over = loop.count()
        wait_until(lambda: loop.count() > taken_over + 300, 30, 'lockstep with the second')
        time.sleep(0.3)
        states, commands, desired = loop.snapshot()
        log, second_log = plant.log(), second.log()
    assert second_log.count('standby: ') == 1, second_log
    answered = [stamp for stamp, _, _ in commands]
    assert None not in answered, 'a command that does not name its state'
    repeated = {stamp for stamp in answered if answered.count(stamp) > 1}
    assert not repeated, f'{len(repeated)} states answered twice'
    stamps = [stamp for stamp, _ in desired]
    assert len(stamps) == len(set(stamps)), 'desired_joint_states twice for one state'
    assert_consecutive(states)
    assert_no_stale_command_applied(states, commands, killed=True)
    assert_tracks(states, desired)
    assert 'controller /computed_torque_controller lost' in log
    assert 'controller matched: lockstep again' in log


def test_a_second_plant_of_one_controller_waits_in_one_line(tmp_path):
    """
    A second `mujoco_plant` next to a running loop waits: no state, no step, one line.

    Its controller answers the first plant; past its `controller_wait` it neither starts
    lone nor steps on the answers to the other plant's states. When the first plant is
    killed, the controller is free and the second plant starts.
    """
    with processes(tmp_path) as start, probe_node('authority_probe') as probe:
        loop = _Loop(probe)
        start(PLANNER, *PARAMS)
        start(CONTROLLER, *PARAMS)
        first = start(PLANT, *PARAMS)
        wait_until(lambda: loop.count() > 300, 60, 'lockstep with the first plant')
        second = start(PLANT, *_plant('controller_wait:=1.0'))
        second.wait_for_log('waiting: /computed_torque_controller answers another plant', 30)
        time.sleep(2.0)                                 # past its controller_wait
        waited = second.log()
        states, commands, _ = loop.snapshot()
        first.proc.kill()
        second.wait_for_log('starting at', 20)
        restarted = loop.count()
        wait_until(lambda: loop.count() > restarted + 300, 30, 'lockstep with the second plant')
    assert 'starting at' not in waited and 'controller matched' not in waited, waited
    assert waited.count('waiting: ') == 1 and 'ignoring' not in waited, waited
    assert_consecutive(states)                          # the first plant's states only
    assert_no_stale_command_applied(states, commands)


def test_a_controller_its_plant_does_not_obey_tells_its_user(tmp_path):
    """
    A controller whose plant is configured for another `controller_name` says so, once.

    The plant (waiting briefly, then lone: passive dynamics) publishes states and ignores the
    controller's commands, naming it once; the controller, answering, is told by the graph
    that the plant's reader of its commands never matched it, and says the plant does not
    take it for its controller, naming the parameter, instead of driving nothing silently.
    """
    with processes(tmp_path) as start:
        plant = start(PLANT, *_plant('controller_name:=other_controller', 'controller_wait:=0.5',
                                     'end_time:=30.0'))
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        controller.wait_for_log('plant /mujoco_plant does not take this node for its '
                                'controller (see its controller_name)', 60)
        plant.wait_for_log('ignoring /effort_commands from /computed_torque_controller', 10)
        time.sleep(1.0)
        log, controller_log = plant.log(), controller.log()
    assert 'controller: /computed_torque_controller' not in log, log[-2000:]
    assert log.count('ignoring /effort_commands from /computed_torque_controller') == 1, log
    assert controller_log.count('does not take this node for its controller') == 1, \
        controller_log


def test_a_controller_waits_for_its_recorder_and_names_one_that_never_comes(tmp_path):
    """
    A controller told to wait for a recorder (`recorder`) commands nothing until it reads.

    The plant's first state waits in lockstep while the controller waits for the recorder,
    which never comes: after 5 s (wall) one line names it and says the bag may miss the
    first commands, and the run then goes on from that same state and tracks as usual. (A
    recorder that comes is waited for the same way: the launchers set `recorder` on the plant
    and the controller when they record, test_launch_end.py.)
    """
    end_time = 0.5
    with processes(tmp_path) as start, probe_node('authority_probe') as probe:
        loop = _Loop(probe)
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *_plant('recorder:=absent_recorder'))
        plant = start(PLANT, *_plant(f'end_time:={end_time}'))
        wait_until(lambda: loop.count() >= 1, 60, "the plant's first state")
        first_state = time.monotonic()
        controller.wait_for_log('absent_recorder does not read /joint_states', 30)
        warned = time.monotonic()
        plant.wait_for_log('end_time reached', 60)
        time.sleep(0.3)
        states, commands, desired = loop.snapshot()
        controller_log = controller.log()
    assert commands, 'no command at all'
    assert min(wall for _, _, wall in commands) > warned - 0.1, \
        'a command was sent before the recorder was given up on'
    assert warned - first_state > 4.0, f'waited {warned - first_state:.2f} s, not 5 s'
    assert controller_log.count('its bag may miss the first commands') == 1, controller_log
    assert len(states) == round(end_time / CONFIG.plant.timestep) + 1
    assert_consecutive(states)
    assert_tracks(states, desired)


def _sigstop_run(tmp_path, end_time: float, loss: str, *params: str,
                 env: dict[str, str] | None = None
                 ) -> tuple[list, list, list, str, float, float, float, tuple]:
    """
    Run the sweep, SIGSTOP the controller at t ~ 0.5 s, SIGCONT, run to `end_time`.

    The controller stays stopped for STOP s and at least 1 s after the plant logged `loss`
    (a loaded machine notices later). Return the probe's states, commands and desired
    states, the plant's log (with its run summary), the wall times of the stop, of the
    plant's `loss` line and of the continue, and the plant's last status (`diagnostics`).
    `env`: of the three nodes.
    """
    with processes(tmp_path) as start, probe_node('authority_probe') as probe:
        loop = _Loop(probe)
        start(PLANNER, *PARAMS, env=env)
        controller = start(CONTROLLER, *PARAMS, env=env)
        plant = start(PLANT, *_plant(f'end_time:={end_time}', *params), env=env)
        wait_until(lambda: loop.last_stamp() >= 500 * DT_NS, 60, 'sim time 0.5 s')
        os.kill(controller.proc.pid, signal.SIGSTOP)
        stopped = time.monotonic()
        plant.wait_for_log(loss, 30)
        lost = time.monotonic()
        time.sleep(max(STOP - (lost - stopped), 1.0))
        # Read before the signal: a loaded machine may run the woken controller, the plant
        # and the probe's next lockstep state before this thread reads the clock again.
        resumed = time.monotonic()
        os.kill(controller.proc.pid, signal.SIGCONT)
        plant.wait_for_log('end_time reached', 60)
        wait_until(lambda: (loop.last_status() or (0, ''))[1].startswith('end_time reached'),
                   5, "the plant's status at the end")
        assert plant.stop() == 0
        states, commands, desired = loop.snapshot()
        log = plant.log()
        status = loop.last_status()
    return states, commands, desired, log, stopped, lost, resumed, status


# == 2. hung vs dead =========================================================================

def test_a_stopped_controller_freezes_lockstep_and_no_stale_answer_is_applied(tmp_path):
    """
    SIGSTOP the controller for 3 s in lockstep: sim time freezes, then the run goes on.

    The plant publishes no new state while the controller is stopped (it says so once),
    applies after SIGCONT only the answer to the state it holds, completes the run and
    tracks as if nothing happened; its run summary counts the hold and the loss.
    """
    # A command_timeout longer than the lease: a slow answer of this loaded machine is no hold.
    states, commands, desired, log, stopped, lost, resumed, status = _sigstop_run(
        tmp_path, 1.5, 'lost: its liveliness lease ran out', 'command_timeout:=1.0')
    during = _frozen_during(states, lost, resumed)
    before = max(stamp for stamp, *_, wall in states if wall < lost)
    assert during <= {before}, f'sim time went on while the controller was stopped: {during}'
    assert len(_distinct(states)) == 1501, 'the run did not complete'
    assert_consecutive(states)
    assert_no_stale_command_applied(states, commands)
    error = assert_tracks(states, desired)
    assert 'lost: its liveliness lease ran out' in log
    assert log.count('holding at t = ') == 1, log[-3000:]     # one line, sim time frozen
    assert 'passive dynamics' not in log
    assert 'controller matched: lockstep again' in log
    outages = _outages(log)
    assert outages['holds'] == 1 and outages['losses'] == 1, outages
    assert resumed - stopped - 1.0 < outages['held'] < resumed - stopped + 2.0, outages
    assert outages['passive'] == 0
    level, _, values = status                   # what a bag of `diagnostics` holds
    assert level == 0 and values['holds'] == '1' and values['controller_losses'] == '1'
    assert float(values['held_wall_s']) == outages['held']
    print(f'SIGSTOP {STOP:g} s: frozen at t = {before / 1e9:.3f} s, tracking error '
          f'{error:.2e} rad; {log[log.index("run outages"):].splitlines()[0]}')


def test_controller_loss_passive_runs_the_passive_dynamics_and_never_a_stale_answer(tmp_path):
    """
    With `controller_loss: passive` the stopped controller's plant runs passive dynamics.

    Sim time goes on (zero torque + damping) once the controller's lease ran out; after
    SIGCONT lockstep resumes, and no answer to a state of the passive stretch is applied.

    Over UDP: Fast DDS's shared-memory transport loses the stopped process for good (it never
    receives again, about one run in four here) when a writer fills its port queue while it
    is stopped, as the passive plant does with its states; a held plant sends nothing then.
    """
    # Passive at real time: the stop takes about STOP s of sim time, then 1 s of lockstep.
    states, commands, _, log, _, lost, resumed, _ = _sigstop_run(
        tmp_path, 0.5 + STOP + 1.0, 'no controller matched: passive dynamics',
        'controller_loss:=passive', env={'FASTDDS_BUILTIN_TRANSPORTS': 'UDPv4'})
    during = sorted(_frozen_during(states, lost, resumed))
    assert len(during) > 100, f'{len(during)} passive states in the last second of the stop'
    assert 'no controller matched: passive dynamics' in log
    assert 'controller matched: lockstep' in log.split('passive dynamics')[-1]
    passive = [(before, state) for before, state in zip(states, states[1:])
               if before[0] in during and state[0] in during]
    for before, state in passive:
        np.testing.assert_array_equal(state[3], -DAMPING * before[2])
    assert_consecutive(states)
    assert_no_stale_command_applied(states, commands)
    outages = _outages(log)
    assert outages['passive'] >= len(during) and outages['losses'] == 1, outages


def test_a_killed_controller_is_noticed_and_lockstep_waits_for_the_next(tmp_path):
    """
    Notice a kill -9 of the controller in lockstep (controller_loss: hold), frozen sim time.

    The plant says within a second that the controller is lost and publishes nothing new;
    a controller started next gets the held state and lockstep goes on from there.
    """
    with processes(tmp_path) as start, probe_node('authority_probe') as probe:
        loop = _Loop(probe)
        start(PLANNER, *PARAMS)
        controller = start(CONTROLLER, *PARAMS)
        plant = start(PLANT, *PARAMS)
        # Past the start's blend (reengage_duration 0.5 s): the law's answers are computable.
        wait_until(lambda: loop.count() > 800, 60, 'lockstep states')
        killed, killed_epoch = time.monotonic(), time.time()
        controller.proc.kill()
        plant.wait_for_log('lost: its liveliness lease ran out', 10)
        time.sleep(2.0)
        held = loop.snapshot()[0]
        start(CONTROLLER, *PARAMS)
        plant.wait_for_log('controller matched: lockstep again', 30)
        restarted = loop.count()
        wait_until(lambda: loop.count() > restarted + 500, 30, 'lockstep with the next one')
        states, commands, _ = loop.snapshot()
        log = plant.log()
    line = next(line for line in log.splitlines() if 'lost: its liveliness lease' in line)
    noticed = float(re.match(r'\[\w+\] \[(\d+\.\d+)\]', line).group(1)) - killed_epoch
    assert noticed < 1.0, f'noticed {noticed:.3f} s after the kill'
    after = _frozen_during(held, killed + 2 * LIVELINESS_LEASE, time.monotonic())
    assert len(after) <= 1, 'sim time went on without a controller'
    assert_consecutive(states)
    assert_no_stale_command_applied(states, commands, killed=True)
    print(f'killed controller noticed after {noticed:.3f} s')
