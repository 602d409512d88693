"""
The plant's logic without DDS: when it steps, with which torque, and when a state goes out.

The `mujoco_plant` node is this machine wired to topics, timers and services. The machine owns
the physics (:class:`~biped_sim.plant.MujocoPlant`, or the floating base's
:class:`~biped_sim.floating.plant.FloatingPlant` in lockstep), the phase of the run and every
decision of DESIGN.md section 2's timing; it tells the node what to do through
:class:`PlantOutputs` (publish a state, arm or disarm the command watchdog, run or stop the
lone-plant pacer) and reads wall time and "is a controller matched?" through the callables it
is given, so that a test drives it directly, step by step, with a clock of its own.

Phases (:class:`Phase`):

- ``WAITING``: start-up. :meth:`PlantMachine.startup_tick` starts the run once a controller
  is matched both ways and a plan has arrived, or after ``controller_wait``: at rest in the
  plan's first knot (the zero pose without a plan), t = 0. While the controller this plant
  is configured for answers another plant, it waits past ``controller_wait`` (one line,
  then one a minute): a second plant of one controller never runs.
- ``LOCKSTEP``: per step k the state of t_k is published and the plant steps once when the
  answer arrives (:meth:`~PlantMachine.command`). It never steps without the answer, so
  exactly one command is in flight; a command that names the state it answers (its stamp,
  :func:`~biped_control.ros.messages.command_answer`) is applied to that state only, any
  other is dropped and counted (stale). No answer within ``command_timeout``: hold (sim
  time stops) and warn (:meth:`~PlantMachine.watchdog`), one line, then one a minute. The
  controller lost (``controller_loss: hold``, the default): hold on, sim time frozen, a
  debugger's breakpoint or a restart away from going on; a controller matched again gets
  the held state again (its answer, by stamp, is the only one applied). With
  ``controller_loss: passive``: ``LONE``.
- ``LONE``: no controller matched: passive dynamics (zero torque + joint damping
  ``timeout_damping``) paced at real time x ``real_time_factor`` (:meth:`~PlantMachine.pace`):
  a plant that never had a controller, or that lost it with ``controller_loss: passive``.
- ``DRAINING``: a controller was matched next to a lone plant. A command of one's own names
  no state, so the controller's answers to lone states are dropped until none has come for
  one ``command_timeout`` (counted as stale); then lockstep starts.
- ``REALTIME``: the node's stepping thread calls :meth:`~PlantMachine.realtime_step` at each
  wall-clock deadline; it applies the latest valid command, or, once that is older than
  ``command_age`` in wall time or in sim time (a plant catching up after it was starved
  itself takes many steps within one wall ms, and one torque held over all of them is
  open loop), holds the posture of that moment (gravity compensated, critically
  damped at ``hold_frequency_hz``: :meth:`~biped_sim.plant.MujocoPlant.hold_torque`; the
  floating base keeps the torque of that moment and adds a joint PD at
  ``floating_hold_frequency_hz``:
  :meth:`~biped_sim.floating.plant.FloatingPlant.hold_torque`). A starved controller thus
  finds the robot where it left it, at rest: zero torque would let the legs fall and gather
  speed, which the controller would then meet with a slam. Only with ``controller_loss:
  passive`` and no controller matched does it run passive.
- ``ENDED``: ``end_time`` reached; nothing steps any more.

Orthogonal to the phase, :meth:`~PlantMachine.pause` holds stepping and publishing, and
:meth:`~PlantMachine.reset` returns to the initial pose at rest, t = 0 (in lockstep after
the answer in flight, so that it cannot answer the new state). A refused command (the node
passes None) is answered by applying the last valid one. Every step goes through one place,
:meth:`PlantMachine._advance`, which clamps the torque to the joints' effort limit, reports
the torque applied and warns (throttled) while it clamps. Every outage is counted in
:class:`Outages` (:attr:`PlantMachine.outages`): the run summary's outage line and the
plant's status. The machine is not thread-safe: the node serialises its calls.
"""

from __future__ import annotations

import enum
import math
import time
from typing import TYPE_CHECKING, Any, Callable, Protocol

import mujoco
import numpy as np

from biped_control.config import PlantConfig
from biped_control.process.throttle import LogThrottle
from biped_sim.plant import MujocoPlant

if TYPE_CHECKING:       # the fixed base does not load the floating base's modules
    from biped_sim.floating.plant import FloatingPlant

#: A pacer catches up at most this much wall time, then slips (a stall) [s].
MAX_LAG = 0.5
#: Throttle of the repeated warnings (slipping, silent realtime controller) [s, wall].
THROTTLE = 1.0
#: A lockstep plant waiting (for an answer, for a controller) says so once, then once this
#: often [s, wall].
WAIT_LOG_PERIOD = 60.0


class Phase(enum.Enum):
    """The phase of a plant run (see the module docstring)."""

    WAITING = 'waiting'
    LOCKSTEP = 'lockstep'
    DRAINING = 'draining'
    LONE = 'lone'
    REALTIME = 'realtime'
    ENDED = 'ended'


class Outages:
    """
    The run's outages, counted: the run summary's outage line and the plant's status.

    Every way the loop ran without its controller's answer to the current state: lockstep
    holds (no answer for ``command_timeout``: sim time frozen) and their wall time, controller
    losses, passive steps (zero torque + damping: a lone plant, ``controller_loss:
    passive``), realtime steps without a fresh command (the posture hold), commands dropped
    because they answer another state than the one in flight (stale), and the messages of
    foreign writers of `effort_commands`, by writer. :attr:`condition` is
    what the loop does now (a level, ``'ok'`` or ``'warn'``, and a text); :attr:`version`
    changes with every change, so that a node publishes only news.
    """

    def __init__(self) -> None:
        self.holds = 0
        self.held = 0.0             # s (wall), the holds' total
        self.longest = 0.0          # s (wall), the longest hold
        self.losses = 0
        self.passive_steps = 0
        self.late_steps = 0
        self.stale = 0
        self.foreign: dict[str, int] = {}       # writer (GID text) -> messages ignored
        self.foreign_nodes: dict[str, str] = {}     # writer -> its node, once known
        self.condition = ('ok', 'waiting for a controller and a plan')
        self.version = 0

    def hold(self, seconds: float) -> None:
        """Count a hold of `seconds` [s, wall] that ended."""
        self.holds += 1
        self.held += seconds
        self.longest = max(self.longest, seconds)
        self.version += 1

    def count(self, name: str) -> None:
        """Add one to the counter `name` (losses, passive_steps, late_steps, stale, ...)."""
        setattr(self, name, getattr(self, name) + 1)
        self.version += 1

    def foreign_message(self, writer: str, node: str | None) -> None:
        """Count one ignored message of foreign writer `writer` (its node, None: unknown)."""
        self.foreign[writer] = self.foreign.get(writer, 0) + 1
        if node is not None:
            self.foreign_nodes[writer] = node
        self.version += 1

    def set_condition(self, level: str, text: str) -> None:
        """Say what the loop does now (`level` 'ok' or 'warn')."""
        if (level, text) != self.condition:
            self.condition = (level, text)
            self.version += 1

    def values(self, ongoing: float = 0.0) -> dict[str, str]:
        """Return the counts by name; `ongoing` [s]: a hold still going on, counted in."""
        holds, held = self.holds + (ongoing > 0.0), self.held + ongoing
        writers = ', '.join(f'{self.foreign_nodes.get(writer, writer)} ({count} messages)'
                            for writer, count in self.foreign.items())
        return {'holds': str(holds), 'held_wall_s': f'{held:.3f}',
                'longest_hold_wall_s': f'{max(self.longest, ongoing):.3f}',
                'controller_losses': str(self.losses),
                'passive_steps': str(self.passive_steps),
                'late_steps': str(self.late_steps), 'stale_commands': str(self.stale),
                'foreign_writers': str(len(self.foreign)),
                'foreign_writer_names': writers or 'none'}

    def line(self, ongoing: float = 0.0) -> str:
        """Return the run summary's outage line; `ongoing` as in :meth:`values`."""
        v = self.values(ongoing)
        return (f"holds {v['holds']} ({v['held_wall_s']} s wall, sim time frozen; longest "
                f"{v['longest_hold_wall_s']} s), controller losses {v['controller_losses']}, "
                f"passive steps {v['passive_steps']}, late steps {v['late_steps']}, stale "
                f"commands {v['stale_commands']}, foreign writers {v['foreign_writers']}"
                + ('' if not self.foreign else f" ({v['foreign_writer_names']})"))


class RealtimeCommands:
    """
    What each realtime step applied, from the controller's first answer on.

    ``fresh``: the answer to the state just before (the command says which state it answers,
    :func:`~biped_control.ros.messages.command_answer`); ``older``: an older answer, or one
    that does not say, still within ``command_age``; ``held``: no usable command, the
    posture hold (the outages' late steps). ``by_age[n]``: the steps that applied the answer
    to the state n steps before the one just published (n = 0: fresh; the last bin: n >=
    :data:`AGE_BINS` - 1), ``unlabelled`` those whose command did not say. A controller that
    answers every m-th state within m steps applies answers at most 2 (m - 1) steps old: at
    half the plant's rate 1 or 2 (the floating base's whole-body controller, whose answer
    takes about a step). The run summary's realtime line.
    """

    #: Bins of :attr:`by_age`: 0, 1, 2 and 3 or more steps.
    AGE_BINS = 4

    def __init__(self) -> None:
        self.fresh = 0
        self.older = 0
        self.held = 0
        self.by_age = [0] * self.AGE_BINS
        self.unlabelled = 0

    def applied(self, age: int | None) -> None:
        """Count a step that applied a command answering the state `age` steps back (None)."""
        if age is None:
            self.unlabelled += 1
            self.older += 1
            return
        self.by_age[min(max(age, 0), self.AGE_BINS - 1)] += 1
        if age == 0:
            self.fresh += 1
        else:
            self.older += 1

    def line(self) -> str | None:
        """Return what the realtime steps applied, as the run summary says it (None: no step)."""
        steps = self.fresh + self.older + self.held
        if not steps:
            return None
        ages = ', '.join(f'{100.0 * count / steps:.1f}' for count in self.by_age)
        return (f'{100.0 * self.fresh / steps:.1f} % of {steps} steps with a fresh command '
                f'(the answer to the state just before), {self.older} with an older answer, '
                f'{self.held} held without a command; by the age of the state answered (0, 1, '
                f'2, 3+ steps): {ages} %, unlabelled {self.unlabelled}')


class PlantOutputs(Protocol):
    """What the machine asks of its node."""

    def publish_state(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray,
                      effort: np.ndarray) -> None:
        """Publish `joint_states` (and `/clock`) of sim time `stamp_ns`; arrays (10,)."""

    def arm_watchdog(self, armed: bool) -> None:
        """(Re)start the ``command_timeout`` countdown, or stop it; on expiry, `watchdog()`."""

    def pace_lone(self, running: bool) -> None:
        """Start or stop calling `pace()` every ``timestep / real_time_factor`` (wall)."""


def rtf_line(timestep: float, wall: float, steps: int) -> str:
    """Return the real-time factor of `steps` steps of `timestep` [s] in `wall` [s], as logged."""
    sim = steps * timestep
    rtf = sim / wall if wall > 0.0 else 0.0
    return f'real-time factor {rtf:.2f} (sim {sim:.3f} s in wall {wall:.3f} s, {steps} steps)'


def joint_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Return the names of the hinge joints of `model` (both bases: the ten joints, in order)."""
    return tuple(model.joint(k).name for k in range(model.njnt)
                 if model.jnt_type[k] == mujoco.mjtJoint.mjJNT_HINGE)


class PlantMachine:
    """
    The plant's phases and stepping rules over one plant.

    A :class:`MujocoPlant` or a :class:`FloatingPlant`: both hold a posture
    (``hold_torque``) for the realtime mode's missing commands.
    """

    def __init__(self, plant: MujocoPlant | FloatingPlant, config: PlantConfig,
                 outputs: PlantOutputs, logger: Any, matched: Callable[[], bool],
                 clock: Callable[[], float] = time.monotonic,
                 busy: Callable[[], str | None] = lambda: None) -> None:
        """
        Drive `plant` with the settings `config`, acting through `outputs`.

        `logger` has a logger's ``info`` and ``warning`` (repeated warnings are throttled
        here, per reason); `matched()` tells whether a controller is matched both
        ways; `clock()` is wall time [s] (monotonic); `busy()` names the controller this
        plant is configured for when it answers another plant (None: it does not).
        """
        self.plant, self.config = plant, config
        self._out, self._log, self._matched, self._clock = outputs, logger, matched, clock
        self._busy = busy
        self._throttled = LogThrottle(logger, THROTTLE, clock)
        self._waiting = LogThrottle(logger, WAIT_LOG_PERIOD, clock)
        #: The run's outages, counted (the node adds those it sees: foreign writers, ...).
        self.outages = Outages()
        self._passive_loss = config.controller_loss == 'passive'
        n = len(plant.q)
        self._dt = config.timestep
        #: Steps a command is applied for at most (command_age of sim time, at least one).
        self._age_steps = max(1, int(config.command_age / config.timestep + 1e-9))
        self._dt_ns = int(round(config.timestep * 1e9))
        self._end_k = round(config.end_time / config.timestep) if config.end_time > 0 else None
        self._damping = -config.timeout_damping
        self._names = joint_names(plant.model)
        self._rtf = config.real_time_factor

        self.phase = Phase.WAITING
        self.paused = False
        self.k = 0                          # step index of the current state, t_k = k dt
        self.steps = 0                      # steps since the start (the real-time factor)
        self.in_flight = False              # lockstep: the last state is not answered yet
        self._unpublished = False           # the current state is still to be published
        self._pending: np.ndarray | None = None   # an answer received while paused
        self._reset_requested = False
        self._effort = np.zeros(n)          # N m, the torque of the step that led here
        self._last_valid = np.zeros(n)      # N m, the last accepted command
        self._safe = np.zeros(n)            # N m, the safe-behaviour torque
        self._initial_q = np.zeros(n)       # rad, the pose of t = 0
        self._plan_q: np.ndarray | None = None    # rad, the first knot of the latest plan
        self._hold_q: np.ndarray | None = None    # rad, realtime: the posture held, if any
        self._hold_t = 0.0                  # s, sim time of that posture
        self._hold_support = np.zeros(n)    # N m, the torque applied when the hold began
        self._created = clock()
        self.start_wall = math.nan
        self.last_step_wall = math.nan
        self.end_wall: float | None = None
        self._command_wall = -math.inf      # arrival of the latest valid command
        self._waiting_since = math.nan      # wall time the state in flight was published
        self._lost_wall: float | None = None    # lockstep hold: when the controller was lost
        self._command_k = 0                 # the step it arrived at
        self._command_answers: int | None = None    # the state [ns] it says it answers
        #: What the realtime steps applied (the run summary's realtime line).
        self.realtime = RealtimeCommands()
        self._lone_anchor = (0.0, 0)        # (wall, steps): origin of the lone pacing
        self._rtf_mark = (0.0, 0)           # (wall, steps) at the last real-time factor log

    @property
    def time(self) -> float:
        """Sim time of the current state [s]."""
        return self.k * self._dt

    # -- inputs -------------------------------------------------------------------------------
    def plan(self, first_q: np.ndarray) -> None:
        """Take the first knot (10,) [rad] of a new plan: the pose of the next start or reset."""
        self._plan_q = np.array(first_q, dtype=float)

    def accept(self, tau: np.ndarray | None, answers: int | None = None) -> np.ndarray:
        """
        Record command `tau` (10,) [N m] as the latest valid one (None: refused); return it.

        `answers`: the stamp [ns] of the state it says it answers (None: it does not say).
        """
        if tau is not None:
            self._last_valid[:] = tau
            self._command_wall, self._command_k = self._clock(), self.k
            self._command_answers = answers
        return self._last_valid

    def command(self, tau: np.ndarray | None, answers: int | None = None) -> None:
        """
        Handle a lockstep answer `tau` (None: refused, so the last valid one applies).

        `answers`: the stamp [ns] of the state the command says it answers (None: it does
        not say, and is taken as the answer to the state in flight). A command answering
        any other state than the one in flight is dropped, counted and warned (throttled).
        """
        if answers is not None and self.phase is Phase.LOCKSTEP and not (
                self.in_flight and answers == self.k * self._dt_ns):
            self._drop_stale(answers)
            return
        tau = self.accept(tau)
        if self.phase is Phase.DRAINING:
            self.outages.count('stale')
            self._out.arm_watchdog(True)    # an answer to a lone state: quiet period again
            return
        if self.phase is not Phase.LOCKSTEP:
            return                          # answers no state of ours (realtime reads _last_valid)
        self.in_flight = False
        if not self.paused:
            self._end_wait()
        if self._reset_requested:
            self._reset_state()
            self.publish()
        elif self.paused:
            self._pending = tau.copy()
        else:
            self._advance(tau)

    # -- start-up -----------------------------------------------------------------------------
    def startup_tick(self) -> bool:
        """Start the run when a controller and a plan are there or waiting is over; True if so."""
        matched = self._matched()
        waited = self._clock() - self._created
        busy = None if matched else self._busy()
        if busy is not None:
            self._waiting.warning(f'waiting: {busy}; this plant starts once it is free',
                                  key='busy')
            self.outages.set_condition('warn', f'waiting: {busy}')
            return False
        if not (matched and self._plan_q is not None) and waited < self.config.controller_wait:
            return False
        if self._plan_q is not None:
            self._initial_q = self._plan_q.copy()
        origin = "the plan's first knot" if self._plan_q is not None else 'the zero pose (no plan)'
        self._reset_state()
        self.start_wall = self._clock()
        self._rtf_mark = (self.start_wall, 0)
        if self.config.mode == 'realtime':
            self.phase = Phase.REALTIME
        else:
            self.phase = Phase.LOCKSTEP if matched else Phase.LONE
        self.outages.set_condition('ok', self.phase.value)
        self._log.info(f'starting at {origin}, t = 0; controller '
                       f'{"matched" if matched else "not matched"} after {waited:.2f} s')
        if self.phase is not Phase.REALTIME:    # the stepping thread publishes its first state
            self.publish()
            if self.phase is Phase.LONE:
                self._enter_lone()
        return True

    # -- timers -------------------------------------------------------------------------------
    def watchdog(self) -> None:
        """``command_timeout`` passed without a command: hold, start lockstep, or go lone."""
        if self.paused or self.phase not in (Phase.LOCKSTEP, Phase.DRAINING):
            self._out.arm_watchdog(False)
            return
        if not self._matched():
            self._controller_gone()
            return
        if self.phase is Phase.DRAINING:
            # Answers to the states published before the controller was matched are gone.
            self.phase = Phase.LOCKSTEP
            self._log.info('controller matched: lockstep')
            self.outages.set_condition('ok', 'lockstep')
            self._safe_step()               # a fresh state for the controller to answer
        elif self._lost_wall is not None:
            self._lockstep_again('its state again')
            self.outages.set_condition('warn', f'holding at t = {self.time:.3f} s: no answer')
            self.publish()                  # the controller that came may not have it
        elif self._reset_requested:
            self._reset_state()
            self.publish()
        else:
            silent = self._clock() - max(self._command_wall, self.start_wall)
            self._waiting.warning(f'no command for {silent:.3f} s: holding at t = '
                                  f'{self.time:.3f} s, sim time frozen, until the controller '
                                  'answers', key=self._hold_key())
            self.outages.set_condition('warn', f'holding at t = {self.time:.3f} s: no answer')

    def _controller_gone(self) -> None:
        """Hold (sim time frozen) or run lone, as set: the watchdog found no controller."""
        if self.phase is Phase.LOCKSTEP and self._lost_wall is None:
            self.outages.count('losses')
        if self.phase is Phase.DRAINING or self._passive_loss:
            self._out.arm_watchdog(False)
            self._lost_wall = None
            self.phase = Phase.LONE
            self._enter_lone()
            return
        if self._lost_wall is None:
            self._lost_wall = self._clock()
        self._waiting.warning(f'no controller: holding at t = {self.time:.3f} s, sim time '
                              f'frozen, for {self._clock() - self._lost_wall:.0f} s until a '
                              'controller answers (controller_loss: hold)',
                              key=self._hold_key())
        self.outages.set_condition('warn', f'holding at t = {self.time:.3f} s: no controller')

    def pace(self) -> None:
        """Lone plant: take the passive steps due by now at real time x real_time_factor."""
        if self.paused or self.phase is not Phase.LONE:
            self._out.pace_lone(False)
            return
        if self._matched():
            # Its answers to the states published so far may still arrive: drop them for one
            # command_timeout (DRAINING), then step and run in lockstep.
            self._out.pace_lone(False)
            self.phase = Phase.DRAINING
            self._out.arm_watchdog(True)
            return
        now = self._clock()
        anchor_wall, anchor_steps = self._lone_anchor
        todo = anchor_steps + int((now - anchor_wall) * self._rtf / self._dt) - self.steps
        lag = todo * self._dt / self._rtf
        if lag > MAX_LAG:
            self.slipped(lag)
            self._lone_anchor = (now, self.steps)
            todo = 1
        for _ in range(todo):
            self._safe_step()

    def realtime_step(self) -> bool:
        """Realtime: step once at a deadline with the latest command or the safe torque."""
        if self.paused or self.phase is not Phase.REALTIME:
            return False
        if self._end_k is not None and self.k >= self._end_k:
            self._finish()                  # end_time: no step, none counted
            return True
        now = self._clock()
        timeout = self.config.command_timeout
        age = self.config.command_age
        if now - self._command_wall <= age and self.k - self._command_k < self._age_steps:
            answers = self._command_answers
            self.realtime.applied(None if answers is None
                                  else self.k - answers // self._dt_ns)
            if self._hold_q is not None:
                self._hold_q = None
                self._throttled.info(f'commands resumed at t = {self.time:.3f} s: hold '
                                     f'released ({self.outages.late_steps} late steps so far)',
                                     key='released')
            self._advance(self._last_valid)
            return True
        # Tell a matched controller from none only once it has been silent for a timeout (not
        # on the first steps, before its first answer could arrive).
        silent = now - max(self._command_wall, self.start_wall)
        gone = silent > timeout and not self._matched()
        if gone and self._passive_loss:
            self._hold_q = None
            self._safe_step()               # no controller, controller_loss: passive
            return True
        if self._hold_q is None:
            self._hold_q, self._hold_t = self.plant.q.copy(), self.time
            self._hold_support[:] = self.plant.command
        if self._command_wall > -math.inf:
            self.outages.count('late_steps')
            self.realtime.held += 1
        if silent > timeout and not gone:
            self._throttled.warning(f'no command for {silent:.3f} s: holding the posture of '
                                    f't = {self._hold_t:.3f} s', key='silent')
        self._advance(self.plant.hold_torque(self._hold_q, self.plant.hold_frequency_hz,
                                             self._hold_support))
        return True

    def slipped(self, lag: float) -> None:
        """Log that a pacer fell `lag` [s] (wall) behind real time and slips instead."""
        self._throttled.warning(f'{lag:.3f} s (wall) behind real time x {self._rtf:g}: '
                                'slipping', key='slipping')

    # -- services -----------------------------------------------------------------------------
    def reset(self) -> tuple[bool, str]:
        """Back to the latest plan's first knot at rest, t = 0; return (success, message)."""
        if self.phase is Phase.WAITING:
            return False, 'not started yet: waiting for a controller and a plan'
        if self.phase is Phase.ENDED:
            return False, 'end_time reached: the run is over'
        if self._plan_q is not None:
            self._initial_q = self._plan_q.copy()
        if self.phase is Phase.LOCKSTEP and self.in_flight:
            # A command is on its way for the last state: reset when it arrives, so that it
            # does not answer the state of t = 0.
            self._reset_requested = True
        else:
            self._reset_state()
            if self.phase is Phase.LONE:
                self._lone_anchor = (self._clock(), self.steps)
            self.publish()
        return True, 'reset to the initial pose at rest, t = 0'

    def pause(self, paused: bool) -> str:
        """Pause (True) or resume (False) stepping and publishing; return the outcome."""
        if paused == self.paused:
            return 'already paused' if paused else 'already running'
        self.paused = paused
        if paused:
            self._out.arm_watchdog(False)
            self._out.pace_lone(False)
        elif self.phase in (Phase.LOCKSTEP, Phase.DRAINING):
            if self._unpublished:
                self.publish()
            elif self._pending is not None:
                pending, self._pending = self._pending, None
                self._advance(pending)
            else:
                self._out.arm_watchdog(True)
        elif self.phase is Phase.LONE:
            self._lone_anchor = (self._clock(), self.steps)
            if self._unpublished:
                self.publish()
            self._out.pace_lone(True)
        elif self._unpublished:
            self.publish()
        return f"{'paused' if paused else 'resumed'} at t = {self.time:.3f} s"

    # -- reports ------------------------------------------------------------------------------
    def rtf_report(self) -> str | None:
        """Return the real-time factor since the last report (None: not running)."""
        if self.phase in (Phase.WAITING, Phase.ENDED):
            return None
        now = self._clock()
        mark_wall, mark_steps = self._rtf_mark
        self._rtf_mark = (now, self.steps)
        return None if self.paused else rtf_line(self._dt, now - mark_wall,
                                                 self.steps - mark_steps)

    def summary(self) -> str | None:
        """Return the whole run's real-time factor, up to its last step (None: not started)."""
        if self.phase is Phase.WAITING:
            return None
        last = self.last_step_wall if self.steps else self.start_wall
        return rtf_line(self._dt, last - self.start_wall, self.steps)

    def ongoing_hold(self) -> float:
        """Return how long [s, wall] lockstep has been holding for the answer in flight, or 0."""
        if self.phase is not Phase.LOCKSTEP or not self.in_flight or self.paused:
            return 0.0
        waited = self._clock() - self._waiting_since
        return waited if waited > self.config.command_timeout else 0.0

    def outage_summary(self) -> str:
        """Return the outage line of the run summary (a hold going on counted in)."""
        return self.outages.line(self.ongoing_hold())

    # -- stepping -----------------------------------------------------------------------------
    def publish(self) -> None:
        """Publish the current state (held back while paused, published on resume)."""
        if self.paused:
            self._unpublished = True
            return
        self._unpublished = False
        self._out.publish_state(self.k * self._dt_ns, self.plant.q, self.plant.qd, self._effort)
        if self.phase in (Phase.LOCKSTEP, Phase.DRAINING):
            if not self.in_flight:
                self._waiting_since = self._clock()
            self.in_flight = True
            self._out.arm_watchdog(True)

    def _hold_key(self) -> str:
        """Return the throttle key of the hold going on: one line, then one a minute, each."""
        return f'hold {self.outages.holds}'

    def _lockstep_again(self, how: str) -> None:
        """Say that a controller is there again after a loss (`how` it got its state)."""
        self._log.info(f'controller matched: lockstep again after '
                       f'{self._clock() - self._lost_wall:.2f} s, from t = {self.time:.3f} s '
                       f'({how}; answers to any other state dropped)')
        self._lost_wall = None

    def _end_wait(self) -> None:
        """Count the wait for the answer that came as a hold if it lasted a timeout."""
        if self._lost_wall is not None:
            self._lockstep_again('its answer to it')
        waited = self._clock() - self._waiting_since
        if waited > self.config.command_timeout:
            self.outages.hold(waited)
            self.outages.set_condition('ok', 'lockstep')

    def _drop_stale(self, answers: int) -> None:
        """Drop a command that answers another state than the one in flight; say so."""
        self.outages.count('stale')
        in_flight = f't = {self.time:.3f} s' if self.in_flight else 'none'
        self._throttled.warning(
            f'dropped a command answering the state of t = {answers / 1e9:.3f} s: the state '
            f'in flight is {in_flight} ({self.outages.stale} stale commands so far)',
            key='stale')

    def _advance(self, tau: np.ndarray) -> None:
        """Step once with torque `tau` (10,) [N m], then publish: the one place that steps."""
        if self.phase is Phase.ENDED:
            return                          # a pacer catching up past end_time: no more
        if self._end_k is not None and self.k >= self._end_k:
            self._finish()
            return
        self.in_flight = False              # a new state: the one in flight is answered
        clamped = self.plant.step(tau)
        self.k += 1
        self.steps += 1
        self.last_step_wall = self._clock()
        self._effort[:] = self.plant.command
        if clamped.any():
            self._warn_clamped(tau, clamped)
        self.publish()

    def _warn_clamped(self, tau: np.ndarray, clamped: np.ndarray) -> None:
        """Warn (throttled) that commands beyond the effort limit were clamped."""
        if not self._throttled.due('clamped'):
            return
        joints = ', '.join(f'{name} {value:.3g}' for name, value, hit
                           in zip(self._names, tau, clamped) if hit)
        self._log.warning(f'clamped commands to the effort limit +-{self.plant.effort_limit:g} '
                          f'N*m: {joints} N*m')

    def _safe_step(self) -> None:
        """One step of the safe behaviour: zero torque + joint damping."""
        np.multiply(self.plant.qd, self._damping, out=self._safe)
        steps = self.steps
        self._advance(self._safe)
        # Not a new version: the status already says "passive".
        self.outages.passive_steps += self.steps - steps

    def _reset_state(self) -> None:
        """Back to the initial pose at rest, t = 0 (nothing published)."""
        self.plant.reset(self._initial_q)
        self.k = 0
        self.in_flight = False              # a new state: the one in flight is given up
        self._hold_q = None
        self._effort[:] = 0.0
        self._pending = None
        self._reset_requested = False

    def _enter_lone(self) -> None:
        self._log.info('no controller matched: passive dynamics (zero torque + damping) at '
                       f'real time x {self._rtf:g}')
        self.outages.set_condition('warn', 'passive dynamics: no controller')
        self._lone_anchor = (self._clock(), self.steps)
        if not self.paused:
            self._out.pace_lone(True)

    def _finish(self) -> None:
        """Stop stepping for good at end_time and say so once (biped_launch waits for it)."""
        self.phase = Phase.ENDED
        self.in_flight = False
        self.end_wall = self._clock()
        self._out.arm_watchdog(False)
        self._out.pace_lone(False)
        self.outages.set_condition('ok', f'end_time reached at t = {self.time:.3f} s')
        self._log.info(f'end_time reached at t = {self.time:.3f} s: '
                       f'{rtf_line(self._dt, self.end_wall - self.start_wall, self.steps)}')
