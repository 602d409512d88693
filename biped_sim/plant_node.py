"""
The MuJoCo plant node `mujoco_plant`: simulates the biped, publishes `/clock` and its state.

There is no controller built-in to this program — it merely sends status and listens for
commands (the shape of Drake's `hardware_sim`). Every decision of the lockstep protocol, the
lone plant, pause, reset and end time is :class:`biped_sim.plant_machine.PlantMachine`'s,
over a :class:`biped_sim.plant.MujocoPlant` built from the shared robot description (link
masses times ``plant_mass_scale``) and the `mujoco_plant` parameter section. This node wires
the machine to DDS:

- `joint_states` (stamp t_k, effort = the torque applied during the step that led to this
  state, disturbance excluded) then `/clock`, both kept serialized and written in place;
- `effort_commands`, of the matched controller only: the first node named
  ``controller_name`` (resolved in the plant's namespace) that matched, by the writer's
  GID (:class:`~biped_control.ros.peer_match.PeerMatch`; a foreign writer's commands are
  dropped with one warning naming it and counted, so they neither step nor move the
  plant), and in lockstep only for the state in flight when they name the state they answer
  (:func:`~biped_control.ros.messages.command_answer`): in lockstep the executor dispatches
  a command and the callback takes the next ones itself for a short burst
  (:mod:`biped_control.ros.pump`); in realtime a stepping thread waits for them until each
  deadline. A killed or stopped controller is noticed one liveliness lease after its last
  sign of life, then ``controller_loss`` applies;
- `diagnostics` (diagnostic_msgs/DiagnosticArray, latched): the loop's condition and the
  run's outage counts (:class:`~biped_sim.plant_machine.Outages`), when they change (at
  most once a second, ``_STATUS_PERIOD``) and at the end; the same counts close the log
  (``run outages:``);
- `robot_description` (std_msgs/String, reliable + transient-local, as
  robot_state_publisher publishes it): the URDF of the simulated robot, once (a robot from
  ``robot_description_file``: the reduced file it simulates, held joints fixed, no meshes);
- `/tf` after each state and `/tf_static` once, the links' frames as robot_state_publisher
  would publish them (:mod:`biped_control.ros.tf_broadcaster`; ``publish_tf``,
  ``frame_prefix``);
- `view/joint_states`: a copy of the newest state for live viewers, at most ``view_rate``
  a second and only while one reads it (:class:`~biped_control.ros.view_copy.ViewCopy`);
- `joint_reference`: the first knot of the latest plan (the pose of a start or reset);
- services ``~/reset`` (std_srvs/Trigger) and ``~/pause`` (std_srvs/SetBool);
- the command watchdog (``command_timeout``), the lone-plant pacer and the real-time factor
  log (every ``_RTF_LOG_PERIOD``, and a summary at shutdown) on the steady clock.

With ``robot_description_file`` (a URDF: :mod:`biped_control.any_robot.selection`) it
simulates that robot (:meth:`biped_sim.plant.MujocoPlant.of_urdf`) and publishes its frames.

With ``base: floating`` the node is :class:`biped_sim.floating.plant_node.FloatingPlantNode`:
this node over the floating plant, with its base state, IMU, foot wrench and push topics.

A diverged simulation (:class:`biped_sim.divergence.PlantDiverged`: any MuJoCo warning in a
step) ends the node in one line naming the joint, the sim time and the cause, exit 1.

The plant is the source of sim time on `clock`: the global `/clock` in the root namespace,
`/<ns>/clock` for a plant in a namespace (so that two plants never interleave one clock;
``-r clock:=/clock`` makes one of them the global clock). Its own node clock follows neither.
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
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import SetBool, Trigger

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from biped_control.any_robot.selection import robot_urdf
from biped_control.config import PlantConfig, RobotDescription
from biped_control.contracts.exit_codes import EXIT_FAILURE
from biped_control.contracts.topics import DIAGNOSTICS
from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import (
    CLOCK, CLOCK_QOS, EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_PUB_QOS, LOOP_QOS,
    PLAN_QOS, ROBOT_DESCRIPTION, ROBOT_DESCRIPTION_QOS, MessageError, effort_values,
    plan_table)
from biped_control.ros.parameters import ParameterError
from biped_control.ros.peer_match import PeerMatch
from biped_control.ros.reader_wait import ReaderWait
from biped_control.ros.pump import (
    POLL, NeverExecuted, PumpDispatch, SubscriptionPump)
from biped_control.ros.sim_time import stamps_are_sim_time
from biped_control.ros.messages import (
    JOINT_STATE_ARRAYS, command_answer, joint_state_template, time_from_ns)
from biped_control.ros.parameters import declare_node_config, declare_robot
from biped_control.ros.runner import run_node
from biped_control.process.scheduling import (
    CpuLatencyRequest, use_cpu_latency, use_realtime_priority)
from biped_control.ros.serialized import SerializedMessage
from biped_control.ros.view_copy import ViewCopy
from biped_control.ros.tf_broadcaster import TfBroadcaster
from biped_control.ros.writer_take import gid_text
from biped_control.process.throttle import LogThrottle
from biped_sim.divergence import PlantDiverged
from biped_sim.plant import MujocoPlant
from biped_sim.plant_machine import MAX_LAG, THROTTLE, Phase, PlantMachine

NODE_NAME = 'mujoco_plant'

_STARTUP_POLL = 0.01          # s (wall), period of the start-up check for controller and plan
_RTF_LOG_PERIOD = 5.0         # s (wall), period of the real-time factor log
_LONE_MIN_PERIOD = 0.001      # s (wall), shortest period of the lone-plant pacing timer
_VIEWER_PERIOD = 1.0 / 60.0   # s (wall), shortest interval between viewer syncs
_JOIN_TIMEOUT = 2.0           # s (wall), wait for the realtime thread at shutdown
_STATUS_PERIOD = 1.0          # s (wall), shortest interval between two status messages
_STATUS_LEVELS = {'ok': DiagnosticStatus.OK, 'warn': DiagnosticStatus.WARN}


def display_available(environ: dict[str, str] | None = None) -> bool:
    """Tell whether an X11 or Wayland display is configured (DISPLAY, WAYLAND_DISPLAY)."""
    environ = os.environ if environ is None else environ
    return bool(environ.get('DISPLAY') or environ.get('WAYLAND_DISPLAY'))


class MujocoPlantNode(Node):
    """The `mujoco_plant` node: a :class:`PlantMachine` on topics, timers and services."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        description = declare_robot(self)
        self._config = config = declare_node_config(self, NODE_NAME)
        plant = self._set_up_plant(description, config)
        self._set_up_scheduling(config)
        self._set_up_messages(description)
        self._set_up_publishers(description, config)
        self._set_up_inputs(realtime=config.mode == 'realtime')
        self._set_up_timers(config)
        self._set_up_machine(plant, config)
        self._set_up_viewer(config)
        self.get_logger().info(
            f'{config.mode} mode, timestep {config.timestep:g} s, real_time_factor '
            f'{config.real_time_factor:g}, plant_mass_scale {config.plant_mass_scale:g}, '
            f'disturbance {"on" if np.any(config.disturbance_amplitude) else "off"}; '
            f'waiting up to {config.controller_wait:g} s for a controller and a plan')

    def _set_up_plant(self, description: RobotDescription, config: PlantConfig) -> MujocoPlant:
        """Build the plant, with MuJoCo's warnings in the node's log; return it."""
        self._throttled = LogThrottle(self.get_logger(), THROTTLE)
        # MuJoCo's warnings (e.g. an unstable simulation) go to the node's log, not to stderr
        # and MUJOCO_LOG.TXT in the working directory.
        mujoco.set_mju_user_warning(self._on_mujoco_warning)
        plant = self._make_plant(description, config)
        stamps_are_sim_time(self, f'the plant publishes {self.resolve_topic_name(CLOCK)} itself')
        self._n = len(plant.q)
        return plant

    def _set_up_scheduling(self, config: PlantConfig) -> None:
        """Request real-time priority and CPU latency: realtime mode only (else say so)."""
        realtime = config.mode == 'realtime'
        if config.realtime_priority:
            if realtime:
                use_realtime_priority(self, config.realtime_priority)
            else:
                self.get_logger().info('realtime_priority applies to realtime mode only: '
                                       'lockstep keeps normal scheduling')
        self._cpu_latency: CpuLatencyRequest | None = None
        if config.cpu_latency_us >= 0:
            if realtime:
                self._cpu_latency = use_cpu_latency(self, config.cpu_latency_us)
            else:
                self.get_logger().info('cpu_latency_us applies to realtime mode only: no '
                                       'request in lockstep')

    def _set_up_messages(self, description: RobotDescription) -> None:
        """
        Make the per-step messages, kept serialized.

        A step writes numbers into them and publishes their bytes (no conversion of a message
        object per publish).
        """
        self._clock_msg = SerializedMessage(ClockMsg(), stamp='clock')
        self._state_msg = SerializedMessage(joint_state_template(description.joint_names),
                                            JOINT_STATE_ARRAYS, stamp='header.stamp')
        self._position = self._state_msg.arrays['position']
        self._velocity = self._state_msg.arrays['velocity']
        self._effort = self._state_msg.arrays['effort']

    def _set_up_publishers(self, description: RobotDescription, config: PlantConfig) -> None:
        """
        Create the publishers; publish the URDF of the simulated robot (once).

        Not where the URDF came from (``robot_description_topic`` naming this node's
        `robot_description`): that topic has its writer (robot_state_publisher), and a second
        one with another text would leave each reader one of the two.
        """
        own = self.resolve_topic_name(ROBOT_DESCRIPTION)
        if description.robot_description_topic and self.resolve_topic_name(
                description.robot_description_topic) == own:
            self.get_logger().info(f'not publishing {own}: the URDF came from it')
            self._description_pub = None
        else:
            publisher = self.create_publisher(String, ROBOT_DESCRIPTION, ROBOT_DESCRIPTION_QOS)
            publisher.publish(String(data=robot_urdf(
                description.with_mass_scale(config.plant_mass_scale))))
            self._description_pub = publisher
        self._clock_pub = self.create_publisher(ClockMsg, CLOCK, CLOCK_QOS)
        self._state_pub = self.create_publisher(JointState, JOINT_STATES, LOOP_PUB_QOS)
        self._view = ViewCopy(self, config.view_rate, self._view_types())
        self._tf = TfBroadcaster(self, description, config)
        self._status_pub = self.create_publisher(DiagnosticArray, DIAGNOSTICS, PLAN_QOS)
        self._status_version = -1

    def _set_up_inputs(self, *, realtime: bool) -> None:
        """
        Subscribe to the controller's commands and the plans; create the services.

        Commands are taken as bytes with their writer's GID, only the controller's kept.
        Lockstep: the executor dispatches one (PumpDispatch), and the callback takes the next
        ones itself. Realtime: only the stepping thread takes them (_run_realtime).
        """
        self._command_sub = self.create_subscription(
            Float64MultiArray, EFFORT_COMMANDS, self._on_command, LOOP_QOS, raw=True,
            callback_group=NeverExecuted())
        self._controller = PeerMatch(self, self._state_pub, self._command_sub, 'controller',
                                     name=self._controller_name(),
                                     on_foreign=self._on_foreign)
        self._pump = SubscriptionPump(self, self._command_sub, poll=POLL, peer=self._controller)
        if not realtime:
            PumpDispatch(self, self._pump, self._on_command)
        self.create_subscription(Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)
        self.create_service(Trigger, '~/reset', self._on_reset)
        self.create_service(SetBool, '~/pause', self._on_pause)

    def _set_up_timers(self, config: PlantConfig) -> None:
        """Create the start-up, watchdog, lone-plant and real-time factor timers (steady)."""
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._readers = ReaderWait(self, config.recorder, self._state_pub.topic_name)
        self._startup_timer = self.create_timer(_STARTUP_POLL, self._on_startup_tick,
                                                clock=steady)
        self._watchdog = self.create_timer(config.command_timeout, self._on_watchdog,
                                           clock=steady, autostart=False)
        self._lone_timer = self.create_timer(
            max(config.timestep / config.real_time_factor, _LONE_MIN_PERIOD), self._on_pace,
            clock=steady, autostart=False)
        self.create_timer(_RTF_LOG_PERIOD, self._log_rtf, clock=steady)
        self.create_timer(_STATUS_PERIOD, self._publish_status, clock=steady)

    def _set_up_machine(self, plant: MujocoPlant, config: PlantConfig) -> None:
        """Create the plant machine and what the realtime stepping thread needs."""
        # The machine's calls come from the executor and, in realtime, the stepping thread.
        self._lock = threading.Lock()
        self._machine = PlantMachine(plant, config, self, self.get_logger(), self._controller,
                                     busy=self._controller_busy)
        self._spin = min(config.deadline_spin, config.timestep / config.real_time_factor)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        # The stepping thread hands a divergence to the executor, which ends the node with it.
        self._diverged: PlantDiverged | None = None
        self._diverged_guard = self.create_guard_condition(self._raise_diverged)

    def _set_up_viewer(self, config: PlantConfig) -> None:
        """Open the MuJoCo viewer if asked (``viewer``) and a display is there."""
        self._viewer = None
        self._viewer_wall = -math.inf
        if config.viewer:
            self._open_viewer()

    def _make_plant(self, description: RobotDescription, config: PlantConfig) -> MujocoPlant:
        """Return the plant this node runs (before anything else is set up or logged)."""
        try:
            return MujocoPlant.of_description(description, config)
        except ValueError as err:       # a setting of the biped's only, given for a URDF
            raise ParameterError(str(err)) from None

    def _start_pose(self, first_knot: np.ndarray) -> np.ndarray:
        """Return the pose (10,) [rad] of a start or reset from a plan's first knot."""
        return first_knot

    def _controller_name(self) -> str:
        """Return the full node name of `controller_name` (resolved in our namespace)."""
        name = self._config.controller_name.strip()
        if not name or name == '/':
            raise ParameterError("controller_name: '' names no node: the plant would obey "
                                 'nobody')
        if name.startswith('/'):
            return name
        return f"{self.get_namespace().rstrip('/')}/{name}"

    def _controller_busy(self) -> str | None:
        """Name our controller when it answers another plant (None: it does not)."""
        peers = self._controller
        for controller, (plant, plant_name) in peers.taken.items():
            return (f'{peers.name_of(controller)} answers another plant '
                    f'({plant_name or gid_text(plant)})')
        return None

    def _on_foreign(self, gid: bytes, node: str | None) -> None:
        """Count a message of a foreign writer of the commands (dropped by the peer match)."""
        with self._lock:
            self._machine.outages.foreign_message(gid_text(gid), node)

    def _on_mujoco_warning(self, text: str) -> None:
        self._throttled.warning(f'MuJoCo: {text.strip()}', key='mujoco')

    # -- PlantOutputs -------------------------------------------------------------------------
    def publish_state(self, stamp_ns: int, q: np.ndarray, qd: np.ndarray,
                      effort: np.ndarray) -> None:
        """Publish `joint_states`, `/clock`, then `/tf` (the state first: the controller waits)."""
        self._clock_msg.set_stamp_ns(stamp_ns)
        self._state_msg.set_stamp_ns(stamp_ns)
        self._position[:] = q
        self._velocity[:] = qd
        self._effort[:] = effort
        self._state_pub.publish(self._state_msg.data)
        self._clock_pub.publish(self._clock_msg.data)
        self._tf.publish(stamp_ns, q)
        if self._view.due():
            self._publish_view(stamp_ns)
        if self._viewer is not None:
            self._sync_viewer()

    def _view_types(self) -> dict[str, type]:
        """Return the topics the live viewers' copy holds (topic -> message class)."""
        return {JOINT_STATES: JointState}

    def _publish_view(self, stamp_ns: int) -> None:
        """Publish the live viewers' copy of the state just published (stamp `stamp_ns`)."""
        self._view.publish(JOINT_STATES, self._state_msg.data)

    def arm_watchdog(self, armed: bool) -> None:
        """(Re)start or stop the command_timeout timer."""
        if armed:
            self._watchdog.reset()
        else:
            self._watchdog.cancel()

    def pace_lone(self, running: bool) -> None:
        """Start or stop the lone-plant pacing timer."""
        if running:
            self._lone_timer.reset()
        else:
            self._lone_timer.cancel()

    # -- executor callbacks -------------------------------------------------------------------
    def _on_startup_tick(self) -> None:
        if not self._readers():
            return
        with self._lock:
            if not self._machine.startup_tick():
                return
        self._startup_timer.cancel()
        if self._machine.phase is Phase.REALTIME:
            self._thread = threading.Thread(target=self._run_realtime, daemon=True,
                                            name='mujoco_plant_realtime')
            self._thread.start()

    def _validated(self, data: bytes) -> tuple[np.ndarray | None, int | None]:
        """
        Return (torques, stamp of the state answered) of a command (CDR bytes).

        The torques are None (logged) when the command is refused, the stamp None when the
        command does not say which state it answers.
        """
        try:
            msg = deserialize_message(data, Float64MultiArray)
            return effort_values(msg, self._n), command_answer(msg)
        except MessageError as err:
            self._throttled.error(f'refused {err}: applying the last valid command')
            return None, None

    def _on_command(self, data: bytes) -> None:
        self._handle_command(data)
        machine = self._machine
        self._pump.burst(self._handle_command, lambda: (
            machine.phase is Phase.LOCKSTEP and machine.in_flight and not machine.paused))

    def _handle_command(self, data: bytes) -> None:
        tau, answers = self._validated(data)
        with self._lock:
            self._machine.command(tau, answers)

    def _on_watchdog(self) -> None:
        with self._lock:
            self._machine.watchdog()

    def _on_pace(self) -> None:
        with self._lock:
            self._machine.pace()

    def _on_plan(self, msg: Float64MultiArray) -> None:
        try:
            pose = self._start_pose(plan_table(msg, self._n).to_rows()[0, 1:1 + self._n])
        except MessageError as err:
            self._throttled.error(f'refused {err}')
            return
        with self._lock:
            self._machine.plan(pose)

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response
                  ) -> Trigger.Response:
        with self._lock:
            response.success, response.message = self._machine.reset()
        if response.success:
            self.get_logger().info(response.message)
        return response

    def _on_pause(self, request: SetBool.Request, response: SetBool.Response
                  ) -> SetBool.Response:
        with self._lock:
            response.message = self._machine.pause(request.data)
        response.success = True
        self.get_logger().info(response.message)
        return response

    def _publish_status(self, final: bool = False) -> None:
        """Publish the loop's condition and outage counts (`diagnostics`) when they changed."""
        with self._lock:
            machine = self._machine
            outages = machine.outages
            if outages.version == self._status_version and not final:
                return
            self._status_version = outages.version
            level, text = outages.condition
            values = outages.values(machine.ongoing_hold())
            stamp = machine.k * int(round(self._config.timestep * 1e9))
        status = DiagnosticStatus(
            level=_STATUS_LEVELS[level], name=self.get_fully_qualified_name(), message=text,
            hardware_id='mujoco', values=[KeyValue(key=key, value=value)
                                          for key, value in values.items()])
        message = DiagnosticArray(status=[status])
        message.header.stamp = time_from_ns(stamp)
        self._status_pub.publish(message)

    def _log_rtf(self) -> None:
        with self._lock:
            line = self._machine.rtf_report()
        if line is not None:
            self.get_logger().info(line)

    # -- realtime -----------------------------------------------------------------------------
    def _run_realtime(self) -> None:
        """Step on the wall clock at real_time_factor: wait for commands to each deadline."""
        machine = self._machine
        period = self._config.timestep / self._config.real_time_factor
        deadline = time.monotonic()
        with self._lock:
            machine.publish()
        while self._pump.take(0.0, False) is not None:
            pass                        # nothing from before the start answers our states
        while not (self._stop.is_set() or STOP.is_set() or machine.phase is Phase.ENDED):
            deadline += period
            if not self._take_commands_until(deadline):
                break
            delay = deadline - time.monotonic()
            if -delay > MAX_LAG:        # a stall: slip instead of racing to catch up
                machine.slipped(-delay)
                deadline = time.monotonic()
            try:
                with self._lock:
                    if not machine.realtime_step():
                        deadline = time.monotonic()     # paused
            except PlantDiverged as err:
                self._diverged = err
                self._diverged_guard.trigger()
                break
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
        blocks only until ``deadline_spin`` before the deadline and polls from there: on a
        virtual machine a blocked thread wakes late after its timeout or its message, time
        the controller's answer to the next state would lose. Past the deadline it still takes
        what has arrived (without waiting): a plant whose steps overrun their period would
        otherwise never see a command again.
        """
        spin_from = deadline - self._spin
        pump = self._pump
        while True:
            now = time.monotonic()
            late = now >= deadline
            msg = pump.take(spin_from - now if now < spin_from else 0.0, False)
            if self._stop.is_set() or STOP.is_set() or not self.context.ok():
                return False
            if msg is not None:
                tau, answers = self._validated(msg)
                with self._lock:
                    self._machine.accept(tau, answers)
            elif late:
                return True
            elif now >= spin_from:
                os.sched_yield()        # let this core's DDS receive thread run

    def _raise_diverged(self) -> None:
        """Raise the stepping thread's PlantDiverged in the executor (it ends the node)."""
        if self._diverged is not None:
            raise self._diverged

    # -- viewer and shutdown ------------------------------------------------------------------
    def _open_viewer(self) -> None:
        if not display_available():
            self.get_logger().warning('viewer: true but no display (DISPLAY and '
                                      'WAYLAND_DISPLAY are unset): running headless')
            return
        try:
            import mujoco.viewer
            plant = self._machine.plant
            self._viewer = mujoco.viewer.launch_passive(
                plant.model, plant.data, show_left_ui=False, show_right_ui=False)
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

    def stop_work(self) -> None:
        """Stop the stepping thread (before the publishers are flushed; idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(_JOIN_TIMEOUT)

    def destroy_node(self) -> None:
        """Stop the stepping thread, log the run's summary, close the viewer."""
        self.stop_work()
        summary = self._machine.summary()
        # After Ctrl-C the context is gone: log to the console only, not to /rosout.
        logger = (self.get_logger() if self.context.ok()
                  else rclpy.logging.get_logger(f'{self.get_name()}.shutdown'))
        if summary is not None:
            logger.info(f'run summary: {summary}')
        realtime = self._machine.realtime.line()
        if realtime is not None:
            logger.info(f'realtime commands: {realtime}')
        logger.info(f'run outages: {self._machine.outage_summary()}')
        if self.context.ok():
            self._publish_status(final=True)
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None
        self._pump.destroy()
        self._controller.destroy()
        if self._cpu_latency is not None:
            self._cpu_latency.close()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    """
    Run the plant of this process's `base` until Ctrl-C, SIGTERM or a stop after end_time.

    A diverged simulation ends it (after the usual shutdown) in one [FATAL] line, exit 1.
    """
    try:
        return run_node(MujocoPlantNode, NODE_NAME, args,
                        floating='biped_sim.floating.plant_node:FloatingPlantNode')
    except PlantDiverged as err:
        print(f'[FATAL] [{NODE_NAME}] {err}', file=sys.stderr, flush=True)
        return EXIT_FAILURE


if __name__ == '__main__':
    sys.exit(main())
