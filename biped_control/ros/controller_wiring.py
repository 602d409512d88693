"""
The wiring both `computed_torque_controller` nodes share: start-up, the plant's match, liveliness.

The fixed-base node (:mod:`biped_control.ros.controller_node`) and the floating one
(:mod:`biped_control.ros.floating.controller_node`) differ in what they compute and publish, not in
how they are tied to the plant. :class:`LockstepControllerNode` is that tie, written once:

- start-up (DESIGN.md's lockstep protocol): the per-step endpoints are created only once the
  node is ready, that is when a plan has arrived or `plan_timeout` (wall) has passed without
  one (0: at once);
- the plant's states are taken through a :class:`~biped_control.ros.pump.SubscriptionPump`
  with the plant as its peer (:class:`~biped_control.ros.peer_match.PeerMatch`, by the writers'
  GIDs), so a fake plant is dropped and a killed one noticed one liveliness lease after its
  death; the plant's other per-step topics (the floating base's) are pumped with the same peer;
- a plant that obeys another controller (a second `computed_torque_controller`, or the node
  its `controller_name` names) is not answered: this node stands by, says so once per
  condition, and takes over when the plant is free;
- the executor dispatches a state and the node then answers the next ones itself for a short
  burst (:meth:`~biped_control.ros.pump.SubscriptionPump.burst`);
- before the first command to a (new) plant it waits until the plant's command reader matched;
- a wall-clock timer warns when the states stop for longer than `state_timeout` and logs when
  they resume.
"""

from __future__ import annotations

import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node

from biped_control.process.graceful_stop import STOP
from biped_control.ros.interface import JOINT_STATES
from biped_control.ros.peer_match import PeerMatch
from biped_control.ros.pump import PumpDispatch, SubscriptionPump
from biped_control.ros.reader_wait import recorder_matched
from biped_control.process.throttle import LogThrottle
from biped_control.ros.writer_take import gid_text

_LOG_PERIOD = 1.0             # s (wall), throttle of repeated errors and warnings
_SILENCE_LOG_PERIOD = 5.0     # s (wall), repetition of the "no joint_states" warning
_READER_WAIT = 5.0            # s (wall), wait for the plant's effort reader to match
#: s (wall) the standby line waits for the plant's node name: a name reaches other processes
#: on ros_discovery_info, apart from the plant's writers, and may come a moment later.
_NAME_WAIT = 2.0


class LockstepControllerNode(Node):
    """
    A controller node tied to the lockstep plant; subclasses compute and publish the answer.

    A subclass sets ``self._config`` (its :class:`~biped_control.config.ControllerConfig`:
    `plan_timeout`, `state_timeout`) before :meth:`_wait_for_plan`, creates its publishers and
    state subscriptions in :meth:`_create_endpoints` and hands them to :meth:`_answer_plant`,
    answers one state's bytes in :meth:`_answer` (calling :meth:`_note_state_arrival` for each
    state it takes and :meth:`_wait_for_command_reader` while ``self._await_reader``), and
    calls :meth:`_become_ready` when a plan arrives.
    """

    #: What the start-up lines call the plan ('plan', 'motion').
    PLAN_WORD = 'plan'
    #: What the node does without a plan, in the line logged when `plan_timeout` passed.
    WITHOUT_PLAN = 'will hold the posture of the first joint state'

    def __init__(self, node_name: str) -> None:
        """Create the node `node_name`, not yet ready, with no plant."""
        super().__init__(node_name)
        self._config: Any = None
        self._wall = Clock(clock_type=ClockType.STEADY_TIME)
        self._throttled = LogThrottle(self.get_logger(), _LOG_PERIOD)
        self._ready = False
        self._plan_timer = None
        self._await_reader = True      # check that the plant's effort reader has matched
        self._recorder_said = False    # the recorder was waited for (or said missing) once
        self._last_state_time: float | None = None   # time.monotonic() of the last state
        self._silent = False
        self._next_silence_log = 0.0
        self._pump: SubscriptionPump | None = None
        self._side_pumps: dict[str, SubscriptionPump] = {}
        self._state_timer = None
        self._standby: tuple = ()      # the plants that obey another controller, last seen
        self._standby_since = 0.0      # when they were first seen (wall, monotonic)
        self._standby_said = True      # whether the standby line of them was said

    # -- start-up ---------------------------------------------------------------------------
    def _wait_for_plan(self, plan_sub: Any) -> None:
        """Become ready after `plan_timeout` (wall) unless a plan on `plan_sub` comes first."""
        timeout = self._config.plan_timeout
        if timeout > 0.0:
            self.get_logger().info(
                f'waiting up to {timeout:g} s for a {self.PLAN_WORD} on {plan_sub.topic_name}')
            self._plan_timer = self.create_timer(timeout, self._on_plan_timeout,
                                                 clock=self._wall)
        else:
            self._become_ready('plan_timeout is 0')

    def _on_plan_timeout(self) -> None:
        if not self._ready:
            self._become_ready(f'no {self.PLAN_WORD} within plan_timeout '
                               f'{self._config.plan_timeout:g} s: {self.WITHOUT_PLAN}')

    def _become_ready(self, reason: str) -> None:
        """Create the per-step endpoints (once), telling why in the ready line."""
        if self._ready:
            return
        self._ready = True
        if self._plan_timer is not None:
            self.destroy_timer(self._plan_timer)
            self._plan_timer = None
        self._create_endpoints(reason)

    def _create_endpoints(self, reason: str) -> None:
        """Create the publishers, then the state subscriptions (:meth:`_answer_plant`)."""
        raise NotImplementedError

    def _answer_plant(self, effort_pub: Any, state_sub: Any, poll: float,
                      side_subs: dict[str, Any] | None = None) -> None:
        """
        Answer the plant's states on `state_sub` (raw, never executed by the executor).

        The plant is the peer that reads `effort_pub`'s commands and writes the states; its
        states and the messages of `side_subs` (topic: raw subscription) are taken through
        pumps (``self._pump``, ``self._side_pumps``) that drop any other writer's. `poll`
        [s]: the pumps' polling (0 blocks).
        """
        self._effort_topic, self._state_topic = effort_pub.topic_name, state_sub.topic_name
        self._plant_matched = PeerMatch(self, effort_pub, state_sub, 'plant',
                                        settle=_READER_WAIT)
        self._pump = SubscriptionPump(self, state_sub, poll=poll, peer=self._plant_matched)
        self._side_pumps = {topic: SubscriptionPump(self, sub, poll=poll,
                                                    peer=self._plant_matched)
                            for topic, sub in (side_subs or {}).items()}
        PumpDispatch(self, self._pump, self._on_state)
        period = min(self._config.state_timeout / 4.0, 0.25)
        self._state_timer = self.create_timer(period, self._check_states, clock=self._wall)

    # -- the control step -------------------------------------------------------------------
    def _on_state(self, data: bytes) -> None:
        self._answer(data)
        self._pump.burst(self._answer)

    def _answer(self, data: bytes) -> None:
        """Answer the state in `data` (serialized JointState), or the freshest one queued."""
        raise NotImplementedError

    def _wait_for_command_reader(self) -> None:
        """
        Before the first command to a (new) plant, wait briefly until its reader matched.

        A plant that starts after this node may see our endpoints before our writer has
        matched its reader; a command published in that window would be lost, and a lockstep
        plant would then hold for good, waiting for it. On a busy machine the matching can
        take more than half a second, hence the generous wait (it ends as soon as it matches).
        Another reader of the commands (`bag_recorder`) does not count: the process that sends
        the states must be matched (see :class:`~biped_control.ros.peer_match.PeerMatch`).
        """
        self._await_reader = False
        deadline = time.monotonic() + _READER_WAIT
        while not self._plant_matched():
            if STOP.is_set():
                return
            if time.monotonic() > deadline:
                plant = self._plant_matched.peer_name
                self.get_logger().warning(
                    f'nobody subscribes {self._effort_topic}: commands go nowhere'
                    if plant is None else f'plant {plant} does not take this node for its '
                    'controller (see its controller_name): it ignores these commands')
                return
            time.sleep(0.001)
        self._wait_for_recorder(deadline)

    def _wait_for_recorder(self, deadline: float) -> None:
        """
        Wait, until `deadline` (time.monotonic()), for the `recorder` to read our topics.

        The recorder's bag holds only what was published once its readers matched (the
        streams are volatile): on a loaded machine it matched a controller's writers 20
        states into a run. Once the graph shows its reader of the states, every reader of
        ours it has is known and matched
        (:func:`~biped_control.ros.reader_wait.recorder_matched`). Past the deadline, one
        line says the bag may miss commands.
        """
        recorder = self._config.recorder
        if not recorder or self._recorder_said:
            return
        while not recorder_matched(self, recorder, self._state_topic):
            if STOP.is_set():
                return
            if time.monotonic() > deadline:
                self._recorder_said = True
                self.get_logger().warning(
                    f'{recorder} does not read {self._state_topic} or has not matched every '
                    f'topic of this node within {_READER_WAIT:g} s: its bag may miss the first '
                    'commands')
                return
            time.sleep(0.001)
        self._recorder_said = True

    # -- liveliness of the plant --------------------------------------------------------------
    def _note_state_arrival(self) -> None:
        now = time.monotonic()
        if self._silent:
            self._silent = False
            self._await_reader = True
            self.get_logger().info(
                f'{JOINT_STATES} resumed after {now - self._last_state_time:.2f} s')
        self._last_state_time = now

    def _check_states(self) -> None:
        self._plant_matched()           # notices (and logs) a plant that died or left
        self._report_standby()
        if self._last_state_time is None or (self._standby and self._plant_matched.peer is None):
            return                      # standing by: no states are meant for this node
        now = time.monotonic()
        silence = now - self._last_state_time
        if silence <= self._config.state_timeout:
            return
        self._silent = True
        if now >= self._next_silence_log:
            self._next_silence_log = now + _SILENCE_LOG_PERIOD
            self.get_logger().warning(
                f'no {JOINT_STATES} for {silence:.2f} s (state_timeout '
                f'{self._config.state_timeout:g} s): the plant applies its own safe behaviour')

    def _report_standby(self) -> None:
        """
        Say once per condition that the plant obeys another controller: this one stands by.

        The plant names the controller it obeys on its claim topic
        (:class:`~biped_control.ros.peer_match.PeerMatch`); while that is another process
        (a second controller of the same name, one its `controller_name` names instead),
        this node answers none of its states, and takes over when the plant is free.
        """
        peers = self._plant_matched
        taken = tuple(sorted((plant, claim) for plant, claim in peers.taken.items()))
        if taken != self._standby:
            was_standing_by, self._standby = bool(self._standby), taken
            self._standby_since, self._standby_said = time.monotonic(), False
            if was_standing_by and not taken and peers.peer is not None:
                self.get_logger().info(f'standby over: answering plant {peers.peer_name}')
        if self._standby_said or not taken or peers.peer is not None:
            return
        if (any(not peers.knows_name(plant) for plant, _ in taken)
                and time.monotonic() - self._standby_since < _NAME_WAIT):
            return                          # said once the plant's name is known
        self._standby_said = True
        me = self.get_fully_qualified_name()
        for plant, (controller, name) in taken:
            who = (f'another {me} (participant {gid_text(controller)})' if name == me
                   else f'{name or gid_text(controller)}, its controller_name')
            self.get_logger().warning(
                f'standby: plant {peers.name_of(plant)} obeys {who}, not this process: '
                f'answering none of its states until it is free')

    def _release_plant(self) -> None:
        """Release the pumps and the peer match (call before the node is destroyed)."""
        if self._pump is not None:
            self._pump.destroy()
            for pump in self._side_pumps.values():
                pump.destroy()
            self._plant_matched.destroy()
