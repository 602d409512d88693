"""
The reader a run waits for before its first step: the recorder whose bag must hold all of it.

The per-step streams are volatile (the ROS convention for `joint_states`): a reader gets what
is published once its writer has matched it, nothing from before. A bag that starts at the
first step therefore needs its recorder matched before the plant takes that step. The plant
therefore starts only once :class:`ReaderWait` says every reader of its topics is matched;
a launcher that records also names its recorder to the plant (the plant's ``recorder``
parameter), which must be among them. In lockstep everything else of a run answers the
plant's states, so nothing is published before.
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


class ReaderWait:
    """
    Whether a run may take its first step: every reader of this node's topics is matched.

    Every writer of `node` must have matched every reader of its type that the graph shows
    on its topic and that its QoS can serve (a reader asking more than the writer offers
    never matches: it is not waited for), as :class:`~biped_control.ros.peer_match.PeerMatch`
    requires of the peer: a sample written while a known reader is not yet matched would not
    reach it (a recorder started before the plant thus gets the first `/clock` too, which
    its writer may match a moment after `joint_states`). With a `recorder` name, that node
    must also be among the readers of `topic` (the states), matched (:func:`names_node`): a
    recorder started together with the plant may not be in the graph yet. Asked until the
    run starts.
    """

    def __init__(self, node: Any, recorder: str, topic: str) -> None:
        """Watch `node`'s writers; wait for the reader node `recorder` of `topic` (resolved)."""
        self._node, self._recorder, self._topic = node, recorder, topic
        self._seen = not recorder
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
            offered = writer.qos_profile
            readers = [info for info in node.get_subscriptions_info_by_topic(writer.topic_name)
                       if info.topic_type == type_name(writer.msg_type) and can_hear(
                           info.qos_profile.reliability.name,
                           info.qos_profile.durability.name, offered)]
            if writer.get_subscription_count() < len(readers):
                return False
            if not seen and writer.topic_name == self._topic:
                seen = any(info.node_name != _UNKNOWN_NODE and names_node(
                    self._recorder, info.node_name, info.node_namespace) for info in readers)
        if seen and not self._seen:
            self._seen = True
            node.get_logger().info(f'{self._recorder} reads {self._topic}: the run may start')
        return seen
