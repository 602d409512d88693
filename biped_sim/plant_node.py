"""
The MuJoCo plant node `mujoco_plant`: simulates the biped, publishes `/clock` and its state.

There is no controller built-in to this program — it merely sends status and listens for
commands (the shape of Drake's `hardware_sim`). It is a thin rclpy wrapper around
:class:`biped_sim.plant.MujocoPlant`, built from the shared robot description (link masses
times ``plant_mass_scale``) and the `mujoco_plant` parameter section, and it follows the
lockstep protocol of DESIGN.md section 2:

- start-up: wait (wall time, up to ``controller_wait``) until a controller is matched in both
  directions and a plan has arrived, then reset MuJoCo at rest to the plan's first knot (the
  zero pose without a plan) at t = 0;
- ``lockstep``: per step k publish `joint_states` (stamp t_k, effort = the joint torque
  applied during the step that led to this state, disturbance excluded) then `/clock` (t_k;
  the state goes first because the controller waits for it), then step once when the
  controller's `effort_commands` answer arrives (event-driven: the executor dispatches a
  command, and the callback then takes the next ones itself for a short burst, see
  :class:`node_support.SubscriptionPump`). No command within ``command_timeout`` (wall)
  while a controller is matched: the plant holds (sim time stops, so nothing moves) and
  warns until the answer comes or the controller leaves — it never steps without the
  answer, so exactly one command is in flight and a late answer cannot be applied to a newer
  state. No controller matched: run the passive dynamics with zero torque + joint damping
  (``timeout_damping``), paced at real time x ``real_time_factor``, and return to lockstep
  as soon as a controller is matched again;
- ``realtime``: step on the wall clock at ``real_time_factor`` in a thread, which waits for
  commands until each step's deadline and takes them itself; it applies the latest valid
  one, or the safe torque once the latest command is older than ``command_timeout``.

A refused command (wrong length, NaN/Inf) is answered by applying the last valid one. The
achieved real-time factor is logged every ~5 s (wall) and at shutdown. Services: ``~/reset``
(std_srvs/Trigger: back to the latest plan's first knot, at rest, t = 0; in lockstep it waits
for the command in flight so that it cannot answer the new state) and ``~/pause``
(std_srvs/SetBool: true stops stepping and publishing, false resumes).

Commands carry no stamp, so the plant keeps exactly one in flight: when a controller appears
next to a lone plant, its answers to the lone states are dropped until none has come for one
``command_timeout`` (a quiet period), and only then does lockstep start. The plant is the
source of `/clock`: its own node clock does not follow it (``use_sim_time`` is switched off
for this node; stamps are k * timestep and the timers run on the steady clock). With
``end_time`` > 0 the plant stops stepping at that sim time and logs ``end_time reached``.
"""

from __future__ import annotations

import math
import os
import sys
import threading
import time

import mujoco
import numpy as np
import rclpy.logging
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import SetBool, Trigger

from biped_control.ros.graceful_stop import STOP
from biped_control.ros.node_support import (
    NeverExecuted, PeerMatch, SubscriptionPump, declare_node_config, declare_robot, run_node,
    use_cpu_latency, use_realtime_priority)
from biped_control.ros.interface import (
    CLOCK, CLOCK_QOS, EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_PUB_QOS, LOOP_QOS,
    PLAN_QOS, MessageError, effort_values, plan_table, seconds_to_ns)
from biped_control.ros.messages import JOINT_STATE_ARRAYS, joint_state_template
from biped_control.ros.scheduling import CpuLatencyRequest
from biped_control.ros.serialized import SerializedMessage
from biped_sim.plant import MujocoPlant

NODE_NAME = 'mujoco_plant'

_STARTUP_POLL = 0.01          # s (wall), period of the start-up check for controller and plan
_RTF_LOG_PERIOD = 5.0         # s (wall), period of the real-time factor log
_LONE_MIN_PERIOD = 0.001      # s (wall), shortest period of the lone-plant pacing timer
_MAX_LAG = 0.5                # s (wall): a pacer catches up this much, then slips (stall)
_VIEWER_PERIOD = 1.0 / 60.0   # s (wall), shortest interval between viewer syncs
_THROTTLE = 1.0               # s (wall), throttle of repeated warnings and errors
_JOIN_TIMEOUT = 2.0           # s (wall), wait for the realtime thread at shutdown
_BURST = 0.02                 # s (wall), longest run of commands taken without the executor
_POLL = 0.002                 # s (wall), polling for the next command before blocking

# Phases of the plant.
_WAITING = 'waiting'          # start-up: waiting for a controller and a plan
_LOCKSTEP = 'lockstep'        # a controller is matched: one step per command
_DRAINING = 'draining'        # a controller was just matched: drop answers to lone states
_LONE = 'lone'                # no controller: passive dynamics at real time x rtf
_REALTIME = 'realtime'        # realtime mode: the stepping thread runs


def display_available(environ: dict[str, str] | None = None) -> bool:
    """Tell whether an X11 or Wayland display is configured (DISPLAY, WAYLAND_DISPLAY)."""
    environ = os.environ if environ is None else environ
    return bool(environ.get('DISPLAY') or environ.get('WAYLAND_DISPLAY'))


class MujocoPlantNode(Node):
    """The `mujoco_plant` node: MuJoCo physics stepped by `effort_commands`."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._description = declare_robot(self)
        self._config = config = declare_node_config(self, NODE_NAME)
        if self.get_parameter('use_sim_time').value:
            # The plant is the source of /clock: a node clock following its own /clock
            # would cost a second executor wake-up per step (~30 % of the lockstep rate)
            # and time nothing (stamps are k * timestep, timers run on the steady clock).
            self.set_parameters([Parameter('use_sim_time', Parameter.Type.BOOL, False)])
            self.get_logger().info('use_sim_time: the plant publishes /clock itself; its own '
                                   'node clock stays on system time')
        if config.realtime_priority:
            if config.mode == 'realtime':
                use_realtime_priority(self, config.realtime_priority)
            else:
                self.get_logger().info('realtime_priority applies to realtime mode only: '
                                       'lockstep keeps normal scheduling')
        self._cpu_latency: CpuLatencyRequest | None = None
        if config.cpu_latency_us >= 0:
            if config.mode == 'realtime':
                self._cpu_latency = use_cpu_latency(self, config.cpu_latency_us)
            else:
                self.get_logger().info('cpu_latency_us applies to realtime mode only: no '
                                       'request in lockstep')
        # MuJoCo's warnings (e.g. an unstable simulation) go to the node's log, not to stderr
        # and MUJOCO_LOG.TXT in the working directory.
        mujoco.set_mju_user_warning(self._on_mujoco_warning)
        self._plant = MujocoPlant(self._description, config)
        self._n = n = self._plant.model.nv
        self._dt = config.timestep
        self._dt_ns = seconds_to_ns(config.timestep)
        self._end_k = round(config.end_time / config.timestep) if config.end_time > 0 else None
        self._end_wall: float | None = None
        self._damping = -config.timeout_damping
        self._spin = min(config.deadline_spin, self._dt / config.real_time_factor)
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)

        # The per-step messages, kept serialized: a step writes numbers into them and
        # publishes their bytes (no conversion of a message object per publish).
        self._clock_msg = SerializedMessage(ClockMsg(), stamp='clock')
        self._state_msg = SerializedMessage(joint_state_template(self._description.joint_names),
                                            JOINT_STATE_ARRAYS, stamp='header.stamp')
        self._position = self._state_msg.arrays['position']
        self._velocity = self._state_msg.arrays['velocity']
        self._effort = self._state_msg.arrays['effort']
        self._last_valid = np.zeros(n)      # N m, last accepted command
        self._safe = np.zeros(n)            # N m, safe-behaviour torque buffer

        # Plant state (executor thread; the realtime thread shares it under `_lock`).
        self._lock = threading.Lock()
        self._phase = _WAITING
        self._k = 0                         # step index of the current state, t_k = k dt
        self._steps = 0                     # mj_steps since start (real-time factor)
        self._last_step_wall = 0.0          # wall time of the latest step (the summary)
        self._paused = False
        self._unpublished = False           # the current state is still to be published
        self._in_flight = False             # lockstep: the last state is not answered yet
        self._pending: np.ndarray | None = None   # command received while paused
        self._reset_requested = False
        self._initial_q = np.zeros(n)       # rad, the pose of t = 0
        self._plan_q: np.ndarray | None = None    # rad, first knot of the latest plan
        self._created_wall = time.monotonic()
        self._start_wall = math.nan
        self._command_wall = -math.inf     # arrival of the latest valid command (wall)
        self._lone_anchor = (0.0, 0)        # (wall, steps) origin of the lone pacing
        self._rtf_mark = (0.0, 0)           # (wall, steps) at the last real-time factor log
        self._viewer = None
        self._viewer_wall = -math.inf
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

        self._clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, LOOP_PUB_QOS)
        # Lockstep: the executor dispatches a command, and the callback takes the next ones
        # itself (_burst). Realtime: only the stepping thread takes them (_run_realtime).
        self._command_sub = self.create_subscription(
            Float64MultiArray, EFFORT_COMMANDS, self._on_command, LOOP_QOS,
            callback_group=NeverExecuted() if config.mode == 'realtime' else None)
        self._peer = PeerMatch(self, self._state_pub, self._command_sub.topic_name,
                               self._command_sub)
        self._pump = SubscriptionPump(self, self._command_sub, poll=_POLL)
        self._plan_sub = self.create_subscription(
            Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)

        self._startup_timer = self.create_timer(_STARTUP_POLL, self._on_startup_tick,
                                                clock=self._steady)
        self._watchdog = self.create_timer(config.command_timeout, self._on_watchdog,
                                           clock=self._steady, autostart=False)
        self._lone_timer = self.create_timer(
            max(self._dt / config.real_time_factor, _LONE_MIN_PERIOD), self._on_lone_tick,
            clock=self._steady, autostart=False)
        self.create_timer(_RTF_LOG_PERIOD, self._log_rtf, clock=self._steady)

        if config.viewer:
            self._open_viewer()
        self.get_logger().info(
            f'{config.mode} mode, timestep {self._dt:g} s, real_time_factor '
            f'{config.real_time_factor:g}, plant_mass_scale {config.plant_mass_scale:g}, '
            f'disturbance {"on" if np.any(config.disturbance_amplitude) else "off"}; '
            f'waiting up to {config.controller_wait:g} s for a controller and a plan')

    def _on_mujoco_warning(self, text: str) -> None:
        self.get_logger().warning(f'MuJoCo: {text.strip()}', throttle_duration_sec=_THROTTLE)

    # -- start-up -----------------------------------------------------------------------------
    def _matched(self) -> bool:
        """Tell whether a controller is matched both ways (reads states, sends commands)."""
        return self._peer()

    def _on_startup_tick(self) -> None:
        matched = self._matched()
        waited = time.monotonic() - self._created_wall
        if not (matched and self._plan_q is not None) and waited < self._config.controller_wait:
            return
        self._startup_timer.cancel()
        if self._plan_q is not None:
            self._initial_q = self._plan_q.copy()
        origin = "the plan's first knot" if self._plan_q is not None else 'the zero pose (no plan)'
        with self._lock:
            self._reset_state()
            self._start_wall = time.monotonic()
            self._rtf_mark = (self._start_wall, 0)
            if self._config.mode == 'realtime':
                self._phase = _REALTIME
                self._thread = threading.Thread(target=self._run_realtime, daemon=True,
                                                name='mujoco_plant_realtime')
            elif matched:
                self._phase = _LOCKSTEP
            else:
                self._phase = _LONE
        self.get_logger().info(
            f'starting at {origin}, t = 0; controller '
            f'{"matched" if matched else "not matched"} after {waited:.2f} s')
        if self._thread is not None:
            self._thread.start()
            return
        self._publish_or_hold()
        if self._phase == _LONE:
            self._enter_lone()

    # -- stepping -----------------------------------------------------------------------------
    def _reset_state(self) -> None:
        """Back to the initial pose at rest, t = 0 (nothing published)."""
        self._plant.reset(self._initial_q)
        self._k = 0
        self._effort[:] = 0.0
        self._pending = None
        self._reset_requested = False

    def _advance(self, tau: np.ndarray) -> None:
        """One mj_step with joint torque `tau` (10,) [N m], then publish the new state."""
        if self._end_k is not None and self._k >= self._end_k:
            self._finish()
            return
        self._plant.step(tau)
        self._k += 1
        self._steps += 1
        self._last_step_wall = time.monotonic()
        self._effort[:] = tau
        self._publish_or_hold()

    def _finish(self) -> None:
        """Stop stepping for good at end_time: log it once (biped_launch waits for it)."""
        if self._end_wall is not None:
            return
        self._end_wall = time.monotonic()
        self._watchdog.cancel()
        self._lone_timer.cancel()
        self._stop.set()
        self.get_logger().info(
            f'end_time reached at t = {self._k * self._dt:.3f} s: '
            f'{self._rtf_line(self._end_wall - self._start_wall, self._steps)}')

    def _safe_step(self) -> None:
        """One step of the safe behaviour: zero torque + joint damping."""
        np.multiply(self._plant.qd, self._damping, out=self._safe)
        self._advance(self._safe)

    def _publish_or_hold(self) -> None:
        """Publish `joint_states` then `/clock` of the current state (held while paused)."""
        if self._paused:
            self._unpublished = True
            return
        self._unpublished = False
        stamp_ns = self._k * self._dt_ns
        self._clock_msg.set_stamp_ns(stamp_ns)
        self._state_msg.set_stamp_ns(stamp_ns)
        self._position[:] = self._plant.q
        self._velocity[:] = self._plant.qd
        # The state first: it is what the controller waits for, and a publish to a reader
        # costs ~0.1 ms here, which /clock would add to every lockstep step.
        self._state_pub.publish(self._state_msg.data)
        self._clock_pub.publish(self._clock_msg.data)
        if self._phase in (_LOCKSTEP, _DRAINING):
            self._in_flight = True
            self._watchdog.reset()
        if self._viewer is not None:
            self._sync_viewer()

    # -- lockstep -----------------------------------------------------------------------------
    def _validated(self, msg: Float64MultiArray) -> np.ndarray:
        """Return the command's torques, or the last valid command when it is refused."""
        try:
            tau = effort_values(msg, self._n)
        except MessageError as err:
            # One throttled log per kind of problem, so that neither hides the other.
            if len(msg.data) != self._n:
                self.get_logger().error(f'refused {err}: applying the last valid command',
                                        throttle_duration_sec=_THROTTLE)
            else:
                self.get_logger().error(f'refused {err}: applying the last valid command',
                                        throttle_duration_sec=_THROTTLE)
            return self._last_valid
        self._last_valid[:] = tau
        self._command_wall = time.monotonic()
        return self._last_valid

    def _on_command(self, msg: Float64MultiArray) -> None:
        self._handle_command(msg)
        self._burst()

    def _handle_command(self, msg: Float64MultiArray) -> None:
        with self._lock:
            tau = self._validated(msg)
            if self._phase == _DRAINING:
                # An answer to a lone state: extend the quiet period before lockstep.
                self._watchdog.reset()
                return
            if self._phase != _LOCKSTEP:
                # Realtime applies _last_valid in its thread; in the other phases the command
                # answers no state of ours (before the start, answers to lone states).
                return
            self._in_flight = False
            if self._reset_requested:
                self._reset_state()
                self._publish_or_hold()
            elif self._paused:
                self._pending = tau.copy()
            else:
                self._advance(tau)

    def _burst(self) -> None:
        """
        Lockstep: keep taking commands directly, without the executor, while the loop runs.

        While a state is in flight, for up to ``_BURST`` (wall), the next command is polled
        for briefly and then waited for (see :class:`SubscriptionPump`); then the executor
        runs the timers and services again. The commands are handled exactly as if the
        executor had dispatched them.
        """
        end = time.monotonic() + _BURST
        while self._phase == _LOCKSTEP:
            if not self._in_flight or self._paused or self._end_wall is not None:
                return
            remaining = end - time.monotonic()
            if remaining <= 0.0:
                return
            msg = self._pump.take(remaining)
            if msg is None:
                return
            try:
                self._handle_command(msg)
            except Exception:   # the context was shut down from outside during the burst
                if self.context.ok():
                    raise
                return

    def _on_watchdog(self) -> None:
        """Handle command_timeout without a command: hold, start lockstep or go lone."""
        if self._paused or self._phase not in (_LOCKSTEP, _DRAINING):
            self._watchdog.cancel()
            return
        if not self._matched():
            self._watchdog.cancel()
            self._phase = _LONE
            self._enter_lone()
            return
        if self._phase == _DRAINING:
            # Answers to states published before the controller was matched are gone now.
            self._phase = _LOCKSTEP
            self.get_logger().info('controller matched: lockstep')
        elif self._reset_requested:
            self._reset_state()
            self._publish_or_hold()
            return
        else:
            silent = time.monotonic() - max(self._command_wall, self._start_wall)
            self.get_logger().warning(
                f'no command for {silent:.3f} s: holding at t = {self._k * self._dt:.3f} s '
                'until the controller answers or leaves', throttle_duration_sec=_THROTTLE)
            return
        self._safe_step()

    def _enter_lone(self) -> None:
        """No controller matched: pace the passive dynamics at real time x rtf."""
        self.get_logger().info(
            'no controller matched: passive dynamics (zero torque + damping) at real time x '
            f'{self._config.real_time_factor:g}')
        self._lone_anchor = (time.monotonic(), self._steps)
        if not self._paused:
            self._lone_timer.reset()

    def _on_lone_tick(self) -> None:
        if self._paused or self._phase != _LONE:
            self._lone_timer.cancel()
            return
        if self._matched():
            # Answers to the states published before the match may still arrive: drop them
            # for one command_timeout, then step (the watchdog) and run in lockstep.
            self._lone_timer.cancel()
            self._phase = _DRAINING
            self._watchdog.reset()
            return
        now = time.monotonic()
        anchor_wall, anchor_steps = self._lone_anchor
        due = int((now - anchor_wall) * self._config.real_time_factor / self._dt)
        todo = anchor_steps + due - self._steps
        if todo * self._dt / self._config.real_time_factor > _MAX_LAG:
            self._slip(todo * self._dt / self._config.real_time_factor)
            self._lone_anchor = (now, self._steps)
            todo = 1
        for _ in range(todo):
            self._safe_step()

    def _slip(self, lag: float) -> None:
        self.get_logger().warning(f'{lag:.3f} s (wall) behind real time x '
                                  f'{self._config.real_time_factor:g}: slipping',
                                  throttle_duration_sec=_THROTTLE)

    # -- realtime -----------------------------------------------------------------------------
    def _run_realtime(self) -> None:
        """Step on the wall clock at real_time_factor: wait for commands to each deadline."""
        period = self._dt / self._config.real_time_factor
        timeout = self._config.command_timeout
        deadline = time.monotonic()
        with self._lock:
            self._publish_or_hold()
        while self._pump.take(0.0, False) is not None:
            pass                        # nothing from before the start answers our states
        while not (self._stop.is_set() or STOP.is_set()):
            deadline += period
            if not self._take_commands_until(deadline):
                break
            delay = deadline - time.monotonic()
            if -delay > _MAX_LAG:       # a stall: slip instead of racing to catch up
                self._slip(-delay)
                deadline = time.monotonic()
            try:
                with self._lock:
                    if self._paused:
                        deadline = time.monotonic()
                        continue
                    if time.monotonic() - self._command_wall <= timeout:
                        self._advance(self._last_valid)
                        continue
                    # Warn of a matched controller once it has been silent for a timeout
                    # (not on the first steps, before its first answer could arrive).
                    silent = time.monotonic() - max(self._command_wall, self._start_wall)
                    if silent > timeout and self._matched():
                        self.get_logger().warning(
                            f'no command for {silent:.3f} s: zero torque + damping',
                            throttle_duration_sec=_THROTTLE)
                    self._safe_step()
            except Exception:       # the context was shut down from outside under the thread
                if self._stop.is_set() or not self.context.ok():
                    break
                raise

    def _take_commands_until(self, deadline: float) -> bool:
        """
        Realtime: take the commands that arrive until `deadline` (monotonic); False to stop.

        The stepping thread waits on the command subscription itself instead of sleeping, so
        that a command is taken the moment it arrives, without waking the executor's thread
        (which does not see this subscription in realtime mode) and handing it the GIL. It
        blocks only until ``deadline_spin`` before the deadline and polls from there: a
        blocked thread wakes 0.1-0.3 ms after its timeout or its message on a virtual
        machine, time the controller's answer to the next state would lose.
        """
        spin_from = deadline - self._spin
        pump = self._pump
        while True:
            now = time.monotonic()
            if now >= deadline:
                return True
            msg = pump.take(spin_from - now if now < spin_from else 0.0, False)
            if self._stop.is_set() or STOP.is_set() or not self.context.ok():
                return False
            if msg is not None:
                with self._lock:
                    self._validated(msg)
            elif now >= spin_from:
                os.sched_yield()        # let this core's DDS receive thread run

    # -- subscriptions and services -----------------------------------------------------------
    def _on_plan(self, msg: Float64MultiArray) -> None:
        try:
            table = plan_table(msg, self._n)
        except MessageError as err:
            self.get_logger().error(f'refused {err}', throttle_duration_sec=_THROTTLE)
            return
        self._plan_q = table.to_rows()[0, 1:1 + self._n].copy()

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        if self._phase == _WAITING:
            response.success = False
            response.message = 'not started yet: waiting for a controller and a plan'
            return response
        if self._plan_q is not None:
            self._initial_q = self._plan_q.copy()
        with self._lock:
            if self._phase == _LOCKSTEP and self._in_flight:
                # One command is on its way for the last state: reset when it arrives, so
                # that it does not answer the state of t = 0.
                self._reset_requested = True
            else:
                self._reset_state()
                if self._phase == _LONE:
                    self._lone_anchor = (time.monotonic(), self._steps)
                self._publish_or_hold()
        response.success = True
        response.message = 'reset to the initial pose at rest, t = 0'
        self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        with self._lock:
            if request.data == self._paused:
                response.success = True
                response.message = 'already paused' if self._paused else 'already running'
                return response
            self._paused = request.data
            if self._paused:
                self._watchdog.cancel()
                self._lone_timer.cancel()
            elif self._phase in (_LOCKSTEP, _DRAINING):
                if self._unpublished:
                    self._publish_or_hold()
                elif self._pending is not None:
                    pending, self._pending = self._pending, None
                    self._advance(pending)
                else:
                    self._watchdog.reset()
            elif self._phase == _LONE:
                self._lone_anchor = (time.monotonic(), self._steps)
                if self._unpublished:
                    self._publish_or_hold()
                self._lone_timer.reset()
            elif self._phase == _REALTIME and self._unpublished:
                self._publish_or_hold()
        t = self._k * self._dt
        response.success = True
        response.message = f"{'paused' if self._paused else 'resumed'} at t = {t:.3f} s"
        self.get_logger().info(response.message)
        return response

    # -- viewer, logging, shutdown ------------------------------------------------------------
    def _open_viewer(self) -> None:
        if not display_available():
            self.get_logger().warning('viewer: true but no display (DISPLAY and '
                                      'WAYLAND_DISPLAY are unset): running headless')
            return
        try:
            import mujoco.viewer
            self._viewer = mujoco.viewer.launch_passive(
                self._plant.model, self._plant.data, show_left_ui=False, show_right_ui=False)
        except Exception as err:    # no GL context, etc.: run without the viewer
            self.get_logger().warning(f'cannot open the MuJoCo viewer ({err}): running headless')

    def _sync_viewer(self) -> None:
        now = time.monotonic()
        if now - self._viewer_wall < _VIEWER_PERIOD:
            return
        self._viewer_wall = now
        if self._viewer.is_running():
            self._viewer.sync()
        else:
            self.get_logger().info('viewer closed: running headless')
            self._viewer = None

    def _rtf_line(self, wall: float, steps: int) -> str:
        sim = steps * self._dt
        rtf = sim / wall if wall > 0.0 else 0.0
        return f'real-time factor {rtf:.2f} (sim {sim:.3f} s in wall {wall:.3f} s, {steps} steps)'

    def _log_rtf(self) -> None:
        if self._phase == _WAITING or self._end_wall is not None:
            return
        now, steps = time.monotonic(), self._steps
        mark_wall, mark_steps = self._rtf_mark
        self._rtf_mark = (now, steps)
        if not self._paused:
            self.get_logger().info(self._rtf_line(now - mark_wall, steps - mark_steps))

    def stop_work(self) -> None:
        """Stop the stepping thread (before the publishers are flushed; idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(_JOIN_TIMEOUT)

    def destroy_node(self) -> None:
        """Stop the stepping thread, log the run's summary, close the viewer."""
        self.stop_work()
        if self._phase != _WAITING:
            # Up to the last step: the time a stop request takes is not the loop's.
            wall = max(self._last_step_wall, self._start_wall) - self._start_wall
            # After Ctrl-C the context is gone: log to the console only, not to /rosout.
            logger = (self.get_logger() if self.context.ok()
                      else rclpy.logging.get_logger(f'{self.get_name()}.shutdown'))
            logger.info(f'run summary: {self._rtf_line(wall, self._steps)}')
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._pump.destroy()
        if self._cpu_latency is not None:
            self._cpu_latency.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node(MujocoPlantNode, args, NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
