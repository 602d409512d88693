"""
The `computed_torque_controller` node: the paper's computed-torque law (eqs. 16-17) on ROS.

A thin wrapper over :class:`biped_control.control.ComputedTorqueController`. It follows the
lockstep protocol of DESIGN.md: it subscribes the plan (`joint_reference`, transient-local)
at start-up and creates its `joint_states` subscription and its publishers only once it is
ready, that is when a plan has arrived or `plan_timeout` (wall) has passed without one (it
then holds the posture of the first state it gets: gravity compensation + PD). For every
state it samples the plan at the state's stamp (sim time), computes the law and publishes
`effort_commands` first (naming the state it answers by its stamp), then
`desired_joint_states` and `torque_terms`. The stamps are its
sim time: its node clock does not follow `/clock`
(:func:`~biped_control.ros.sim_time.stamps_are_sim_time`).

Per-step path: the executor dispatches a state, and the callback then keeps answering the
next states itself for a short burst (:meth:`.pump.SubscriptionPump.burst`), so that the
executor's per-callback cost is paid once a burst instead of once a step. Only the plant's
states are answered: they are taken with their writer's GID and a state from any other
writer of `joint_states` (a fake plant) is dropped, its node named once in the log
(:class:`~biped_control.ros.peer_match.PeerMatch`); a killed plant is noticed (and logged)
one liveliness lease after its death, and the plant started next is answered at once. This
wiring to the plant, shared with the floating node, is
:class:`~biped_control.ros.controller_wiring.LockstepControllerNode`.

The gains (`natural_frequency_hz`, `damping_ratio`, `integral_gain`, `torque_limit`) may
be changed at run time; the integrated error is kept across a change. `natural_frequency_hz`
and `damping_ratio` are each one value for every joint or a list of one per joint, each
joint checked against its own limit. Gains outside the
stable region of the sampled loop (with a margin, :func:`biped_control.control.check_gains`),
an `integral_gain` that makes the PID error dynamics unstable (with the same margin,
:func:`biped_control.control.check_integral_gain`) and a `torque_limit` above the joints'
effort limit are refused, at start-up (exit 2) and at run time, with one line naming the
limit. A plan that leaves the joint limits, or exceeds the
joints' speed or acceleration limit, is refused with one line and the current plan kept
(:func:`biped_control.control.check_plan`). After a gap in the states, a restart or a reset
the reference blends from the measured state back onto the plan
(:mod:`biped_control.ros.controller_step`); the line that says so is throttled (one a second).

With ``robot_description_file`` (a URDF: :mod:`biped_control.any_robot.selection`) the law
runs on that robot's exact Pinocchio model and saturates each joint at its URDF effort limit
(:meth:`~biped_control.control.ComputedTorqueController.of_urdf`); `torque_limit`, the
biped's, is then not used, and a run-time change to it is refused.

Started with ``base: floating`` the process runs the whole-body controller instead
(:mod:`biped_control.ros.floating.controller_node`), under the same node name.
"""

from __future__ import annotations

import functools
import sys
import time

import numpy as np
from rcl_interfaces.msg import SetParametersResult
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from biped_control.config import ControllerConfig, with_changes
from biped_control.control import (
    ComputedTorqueController, check_controller_gains, check_plan, check_torque_limit,
    gain_words, joint_gains)
from biped_control.ros.controller_step import ControllerStep
from biped_control.ros.controller_wiring import LockstepControllerNode
from biped_control.any_robot.selection import selected_robot
from biped_control.ros.interface import (
    DESIRED_JOINT_STATES, EFFORT_COMMANDS, JOINT_REFERENCE, JOINT_STATES, LOOP_PUB_QOS,
    LOOP_QOS, PLAN_QOS, TORQUE_TERMS, MessageError, plan_table)
from biped_control.ros.pump import POLL, NeverExecuted
from biped_control.ros.sim_time import stamps_are_sim_time
from biped_control.ros.parameters import (
    ParameterError, declare_node_config, declare_robot)
from biped_control.ros.runner import run_node
from biped_control.process.scheduling import use_cpu_latency, use_realtime_priority
from biped_control.trajectory import KnotTable, TrajectoryLimitError

NODE_NAME = SECTION = 'computed_torque_controller'
#: Parameters that may change at run time (validated, then applied to the law).
DYNAMIC_PARAMETERS = ('natural_frequency_hz', 'damping_ratio', 'integral_gain', 'torque_limit')


class ComputedTorqueControllerNode(LockstepControllerNode):
    """Answer every joint state with the computed-torque command for the plan at its stamp."""

    def __init__(self) -> None:
        super().__init__(NODE_NAME)
        self._description = description = declare_robot(self)
        #: The robot of robot_description_file (None: the paper's biped).
        self._urdf = selected_robot(description)
        self._config = declare_node_config(self, SECTION, dynamic=DYNAMIC_PARAMETERS)
        self._names = description.joint_names
        self._n = len(self._names)
        try:
            self._check_limits(self._config)
            self._law = ComputedTorqueController.of_description(description, self._config)
        except ValueError as err:
            raise ParameterError(str(err)) from None
        stamps_are_sim_time(self, 'the plan is sampled at the stamps of the joint states')
        # A FIFO thread that polls would keep normally scheduled processes (the recorder) off
        # its core: under SCHED_FIFO the pump blocks for each state instead.
        fifo = (self._config.realtime_priority > 0
                and use_realtime_priority(self, self._config.realtime_priority))
        self._poll = 0.0 if fifo else POLL
        self._cpu_latency = (use_cpu_latency(self, self._config.cpu_latency_us)
                             if self._config.cpu_latency_us >= 0 else None)
        self.add_on_set_parameters_callback(self._on_set_parameters)

        self._step = ControllerStep(self._law, self._names,
                                    functools.partial(deserialize_message,
                                                      message_type=JointState),
                                    reengage=(self._config.reengage_gap,
                                              self._config.reengage_duration))
        self._holding = False          # the plan is the held start posture
        self._callback_count = 0
        self._skipped = 0                   # stale states passed over for a fresher one
        self._callback_total = 0.0     # s
        self._callback_max = 0.0       # s

        self._log_gains('computed torque')
        self._plan_sub = self.create_subscription(
            Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)
        self._wait_for_plan(self._plan_sub)

    # -- start-up ---------------------------------------------------------------------------
    def _create_endpoints(self, reason: str) -> None:
        """Create the per-step publishers and the state subscription."""
        # Publishers first: when the plant sees the subscription, the commands can flow.
        self._effort_pub = self.create_publisher(Float64MultiArray, EFFORT_COMMANDS,
                                                 LOOP_PUB_QOS)
        self._desired_pub = self.create_publisher(JointState, DESIRED_JOINT_STATES,
                                                  LOOP_PUB_QOS)
        self._terms_pub = self.create_publisher(Float64MultiArray, TORQUE_TERMS, LOOP_PUB_QOS)
        # Raw: the plant's states are read in place from their bytes (ControllerStep.decode),
        # taken with their writer's GID so that only the plant's are answered (PeerMatch).
        self._state_sub = self.create_subscription(JointState, JOINT_STATES, self._on_state,
                                                   LOOP_QOS, raw=True,
                                                   callback_group=NeverExecuted())
        self._answer_plant(self._effort_pub, self._state_sub, self._poll)
        self.get_logger().info(
            f'ready ({reason}): subscribed to {self._state_sub.topic_name}, publishing '
            f'{self._effort_pub.topic_name}, {self._desired_pub.topic_name} and '
            f'{self._terms_pub.topic_name}')

    # -- plan -------------------------------------------------------------------------------
    def _on_plan(self, msg: Float64MultiArray) -> None:
        try:
            table = plan_table(msg, self._n)
        except MessageError as err:
            kept = 'keeping the current plan' if self._step.plan is not None else 'no plan yet'
            self.get_logger().error(f'refused plan on {JOINT_REFERENCE}: {err} ({kept})')
            return
        try:
            check_plan(table, self._description)
        except TrajectoryLimitError as err:
            kept = 'keeping the current plan' if self._step.plan is not None else 'no plan yet'
            self.get_logger().error(f'refused plan on {JOINT_REFERENCE}: it leaves the joint '
                                    f'limits: {err} ({kept})')
            return
        replaced = self._step.plan is not None and not self._holding
        self._step.plan = table
        self._holding = False
        self.get_logger().info(
            f"{'new plan' if replaced else 'plan'} received: {table.n_knots} knots, "
            f't = {table.start_time:.3f} .. {table.end_time:.3f} s')
        if not self._ready:
            self._become_ready('plan received')

    def _hold(self, stamp_ns: int, q: np.ndarray) -> KnotTable:
        """Return a one-knot plan holding posture q (gravity compensation + PD to q)."""
        zeros = np.zeros((1, self._n))
        table = KnotTable([stamp_ns / 1e9], q[None, :], zeros, zeros)
        self._holding = True
        degrees = ', '.join(f'{value:.1f}' for value in np.degrees(q))
        self.get_logger().info(f'no plan: holding the first joint state posture ({degrees}) deg')
        return table

    # -- the control step -------------------------------------------------------------------
    def _answer(self, data: bytes) -> None:
        """Publish the command (then the desired state and the terms) for the freshest state."""
        start = time.perf_counter()
        # Answer the freshest state: in realtime mode states can queue up behind a slow
        # callback, and answering stale ones only adds delay to the loop. In lockstep at most
        # one state is in flight, so nothing is ever skipped there.
        while (newer := self._pump.take(0.0)) is not None:
            data = newer
            self._skipped += 1
        step = self._step
        try:
            stamp_ns, q, qd = step.decode(data)
        except MessageError as err:
            self._throttled.error(f'refused {JOINT_STATES}: {err} (no command sent)')
            return
        self._note_state_arrival()
        if step.plan is None:
            step.plan = self._hold(stamp_ns, q)
        dt, went_back_from = step.elapsed(stamp_ns, time.monotonic())
        if went_back_from is not None:
            self.get_logger().warning(
                f'{JOINT_STATES} stamp went back from {went_back_from / 1e9:.3f} s to '
                f'{stamp_ns / 1e9:.3f} s (plant reset): integrator reset')
        reengaged = step.command(stamp_ns, q, qd, dt)
        if reengaged is not None:
            self._throttled.info(reengaged, key='re-engaging')
        if self._await_reader:
            self._wait_for_command_reader()
        # The command first: the plant waits for it; the split and the reference after.
        self._effort_pub.publish(step.effort.data)
        saturated = step.complete()
        self._desired_pub.publish(step.desired.data)
        self._terms_pub.publish(step.terms.data)
        if saturated.any():
            self._warn_saturation(saturated)

        elapsed = time.perf_counter() - start
        self._callback_count += 1
        self._callback_total += elapsed
        if elapsed > self._callback_max:
            self._callback_max = elapsed

    def _warn_saturation(self, saturated: np.ndarray) -> None:
        names = ', '.join(name for name, hit in zip(self._names, saturated) if hit)
        limit = ('its URDF effort limit' if self._urdf is not None
                 else f'+-{self._law.torque_limit:g} N*m')
        self._throttled.warning(f'torque saturated at {limit} on: {names}', key='saturated')

    # -- parameters -------------------------------------------------------------------------
    def _on_set_parameters(self, parameters: list) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in DYNAMIC_PARAMETERS}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            if self._urdf is not None and 'torque_limit' in changes:
                raise ValueError(f'torque_limit: {self._urdf.source} saturates each joint at '
                                 'its URDF effort limit, not at torque_limit')
            config = with_changes(self._config, **changes)
            self._check_limits(config)
        except ValueError as err:       # a ConfigError too
            self.get_logger().warning(f'refused parameter change: {err}')
            return SetParametersResult(successful=False, reason=str(err))
        self._config = config
        self._law.gains = joint_gains(config, self._names)
        if self._urdf is None:
            self._law.torque_limit = config.torque_limit
        self._log_gains('new gains')
        return SetParametersResult(successful=True)

    def _check_limits(self, config: ControllerConfig) -> None:
        """Raise ValueError, naming the limit, for unstable gains or too high a torque_limit."""
        check_controller_gains(config, self._names)
        if self._urdf is None:
            check_torque_limit(config.torque_limit, self._description)

    def _log_gains(self, what: str) -> None:
        config, gains = self._config, self._law.gains
        self.get_logger().info(
            f'{what}: {gain_words(config, gains)}, K_i '
            f'{config.integral_gain:g} 1/s^3 (clamp {config.integral_limit:g} rad*s), '
            f'torque limit {self._torque_limit_words(config)}, model mass scale '
            f'{config.model_mass_scale:g}')

    def _torque_limit_words(self, config: ControllerConfig) -> str:
        """Return the law's saturation in words: torque_limit, or the URDF's effort limits."""
        if self._urdf is None:
            return f'{config.torque_limit:g} N*m'
        return (f'the effort limits of {self._urdf.name or self._urdf.source} '
                f'({", ".join(f"{j.effort:g}" for j in self._urdf.joints)} N*m)')

    def destroy_node(self) -> None:
        """
        Destroy the node, then report the cost of the control step.

        The report comes after the node is gone, so it goes to the console only.
        """
        self._release_plant()
        if self._cpu_latency is not None:
            self._cpu_latency.close()
        super().destroy_node()
        if self._callback_count:
            self.get_logger().info(
                f'handled {self._callback_count} {JOINT_STATES}: callback mean '
                f'{1e6 * self._callback_total / self._callback_count:.1f} us, max '
                f'{1e6 * self._callback_max:.1f} us; {self._skipped} stale states skipped')


def main(args: list[str] | None = None) -> int:
    """Run the controller of this process's `base` until Ctrl-C or SIGTERM."""
    return run_node(ComputedTorqueControllerNode, NODE_NAME, args,
                    floating='biped_control.ros.floating.controller_node:'
                             'WholeBodyControllerNode')


if __name__ == '__main__':
    sys.exit(main())
