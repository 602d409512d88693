"""
The readers a run waits for before its first step: its controller's and its recorder's.

The per-step streams are volatile (the ROS convention for `joint_states`): a reader gets what
is published once its writer has matched it, nothing from before. A lockstep plant whose
controller misses the first state holds for good, and a bag that starts at the first step
needs its recorder matched before the plant takes that step. The plant therefore starts only
once :class:`ReaderWait` says every reader of its topics is matched and the recorder it was
named (the plant's ``recorder`` parameter; a launcher that records sets it) is among them;
its controller is waited for by :class:`~biped_control.ros.peer_match.PeerMatch`, with the
same rule (:func:`all_matched`). In lockstep everything else of a run answers the plant's
states, so nothing is published before.

The race this closes. A writer can only wait for the readers its participant has
discovered, and the graph grows one endpoint at a time: a process started next to a running
graph learns each remote participant, then each of its endpoints, in an order nobody
chooses (a plant learnt the transient-local reader of a participant 2 s older than itself
2.7 s after it started). One run in ten of a test that starts a new plant beside a live
controller and a probe, the plant learnt and matched the controller and started 0.15 s
after it was created, every reader it knew of matched: the probe, not yet known to it,
never got the new plant's state of t = 0. Waiting for "every reader known now" is thus no
guarantee for a particular reader: one that must hear the first step has to be waited for
by name (the controller by ``controller_name``, a recorder or a probe by ``recorder``),
until the graph shows it and the writer has matched it. Two facts make that enough:

- A participant announces its endpoints on a reliable builtin writer, so they are learnt in
  the order they were created. Both named nodes create their reader of the states last
  among their readers of the plant's streams (the controllers in ``_create_endpoints``,
  the recorder in :class:`~biped_control.ros.recorder_node.BagRecorder`): once the
  plant's graph shows that one, it shows all of them.
- rmw reports how many readers a writer matched, not which (``get_subscription_count``,
  the matched event's ``current_count``; rclpy has no per-endpoint match). A writer that
  has matched as many readers as the graph lists has matched each one listed, provided the
  list is the same before and after the count is read (:func:`all_matched`): a reader
  being added or removed while we look makes us look again.

A reader whose QoS can never match the writer (it asks transient-local of a volatile stream,
reliable of a best-effort one) is not waited for (:func:`hearing_readers`; rmw already warns
of the incompatible QoS). Counted by the controller's match, a transient-local reader of
`joint_states` kept a lockstep plant from ever taking its controller: it ran lone, passive
dynamics at real time, once its controller_wait was over, until that reader left the graph.
"""

from __future__ import annotations

from typing import Any

from biped_control.bag.qos_match import can_hear
from biped_control.ros.messages import type_name

#: The graph's node name of an endpoint whose node it has not learnt yet.
_UNKNOWN_NODE = '_NODE_NAME_UNKNOWN_'
#: Topics of every rclpy node's own that no run waits on.
_INFRASTRUCTURE = ('/parameter_events', '/rosout')


def names_node(name: str, node_name: str, namespace: str) -> bool:
    """
    Tell whether `name` names the node `node_name` in `namespace`, as the graph reports it.

    A plain name (``bag_recorder``) names that node in any namespace; a name with a slash
    (``/r1/bag_recorder``) is a fully qualified one.
    """
    if '/' not in name:
        return node_name == name
    return f"{namespace.rstrip('/')}/{node_name}" == '/' + name.strip('/')


def _policies(profile: Any) -> tuple[str, str]:
    """Return (reliability, durability) names of a QoS profile."""
    return profile.reliability.name, profile.durability.name


def hearing_readers(node: Any, writer: Any) -> list[Any]:
    """
    Return the graph's readers of `writer`'s topic that can match it: its type, a QoS it serves.

    Only reliability and durability are compared (``can_hear``): the graph reports the
    infinite durations of a remote endpoint in a form that ``qos_check_compatible`` misreads.
    """
    offered, wanted = writer.qos_profile, type_name(writer.msg_type)
    return [info for info in node.get_subscriptions_info_by_topic(writer.topic_name)
            if info.topic_type == wanted and can_hear(*_policies(info.qos_profile), offered)]


def heard_writers(node: Any, reader: Any) -> list[Any]:
    """Return the graph's writers of `reader`'s topic that it can match (type and QoS)."""
    wanted, asked = type_name(reader.msg_type), _policies(reader.qos_profile)
    return [info for info in node.get_publishers_info_by_topic(reader.topic_name)
            if info.topic_type == wanted and can_hear(*asked, info.qos_profile)]


def all_matched(node: Any, endpoint: Any, *, writer: bool,
                confirm: bool = True) -> tuple[bool, list[Any]]:
    """
    Tell whether `endpoint` has matched every peer the graph lists for it; return them too.

    For a writer the peers are :func:`hearing_readers`, for a reader :func:`heard_writers`.
    With `confirm` the list is read before and after the matched count and only an
    unchanged list is believed (the module's docstring: rmw counts matches without naming
    them); without, once (half the graph walks, for a loop already running).
    """
    listed = hearing_readers if writer else heard_writers
    before = listed(node, endpoint) if confirm else None
    count = endpoint.get_subscription_count() if writer else endpoint.get_publisher_count()
    after = listed(node, endpoint)
    same = before is None or sorted(bytes(info.endpoint_gid) for info in before) == sorted(
        bytes(info.endpoint_gid) for info in after)
    return same and count >= len(after), after


def recorder_matched(node: Any, recorder: str, topic: str) -> bool:
    """
    Tell whether `recorder` reads `topic` and every writer of `node` matched all its readers.

    For a node that does not write `topic` (a controller, of the plant's states): the
    recorder creates its reader of the states last, so once that reader is in this node's
    graph, its readers of this node's topics are too (the module's docstring), and
    :func:`all_matched` on every writer then covers them.
    """
    if not any(info.node_name != _UNKNOWN_NODE
               and names_node(recorder, info.node_name, info.node_namespace)
               for info in node.get_subscriptions_info_by_topic(topic)):
        return False
    return all(all_matched(node, writer, writer=True)[0] for writer in node.publishers
               if writer.topic_name not in _INFRASTRUCTURE)


class ReaderWait:
    """
    Whether a run may take its first step: every reader of this node's topics is matched.

    Every writer of `node` must have matched every reader the graph shows on its topic that
    can match it (:func:`all_matched`), as :class:`~biped_control.ros.peer_match.PeerMatch`
    requires of the controller. With a `recorder` name, that node must also be among the
    matched readers of `topic` (the states, :func:`names_node`): a recorder started
    together with the plant may not be in the graph yet, and its reader of the states is
    its last one, so its readers of `/clock` and the other streams are in the graph once
    that one is (the module's docstring). Asked until the run starts.
    """

    def __init__(self, node: Any, recorder: str, topic: str) -> None:
        """Watch `node`'s writers; wait for the reader node `recorder` of `topic` (resolved)."""
        self._node, self._recorder, self._topic = node, recorder, topic
        self._seen = not recorder
        self._unmatchable_said = False
        if recorder:
            node.get_logger().info(f'waiting for {recorder} to read {topic} before the first '
                                   'step')

    def __call__(self) -> bool:
        """Return True when every reader is matched and the recorder reads the states."""
        node = self._node
        seen = self._seen
        for writer in node.publishers:
            if writer.topic_name in _INFRASTRUCTURE:
                continue
            matched, readers = all_matched(node, writer, writer=True)
            if not matched:
                return False
            if not seen and writer.topic_name == self._topic:
                seen = any(info.node_name != _UNKNOWN_NODE and names_node(
                    self._recorder, info.node_name, info.node_namespace) for info in readers)
        if seen and not self._seen:
            self._seen = True
            node.get_logger().info(f'{self._recorder} reads {self._topic}: the run may start')
        elif not seen and not self._unmatchable_said:
            self._say_unmatchable()
        return seen

    def _say_unmatchable(self) -> None:
        """Say once why the recorder's reader of the states, if in the graph, never matches."""
        writer = next((writer for writer in self._node.publishers
                       if writer.topic_name == self._topic), None)
        if writer is None:
            return
        heard = {bytes(info.endpoint_gid) for info in hearing_readers(self._node, writer)}
        for info in self._node.get_subscriptions_info_by_topic(self._topic):
            if (info.node_name != _UNKNOWN_NODE and bytes(info.endpoint_gid) not in heard
                    and names_node(self._recorder, info.node_name, info.node_namespace)):
                self._unmatchable_said = True
                asked, offered = _policies(info.qos_profile), _policies(writer.qos_profile)
                self._node.get_logger().warning(
                    f'{self._recorder} reads {self._topic} as {" + ".join(asked)}, which '
                    f'this plant\'s {" + ".join(offered)} writer can never serve: the run '
                    'waits for a reader of it that can match')
                return
