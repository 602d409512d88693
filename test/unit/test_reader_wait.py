"""
The plant's start rule on a fake graph: which readers it waits for, and when it believes a match.

rmw counts a writer's matches without naming them (reader_wait): the rule believes the count
only against an unchanged list of the readers that can match, and leaves out those that
never can (a transient-local reader of a volatile stream).
"""

from __future__ import annotations

import types

from sensor_msgs.msg import JointState

from biped_control.ros.reader_wait import all_matched, hearing_readers

_TYPE = 'sensor_msgs/msg/JointState'


def _qos(reliability: str, durability: str) -> types.SimpleNamespace:
    return types.SimpleNamespace(reliability=types.SimpleNamespace(name=reliability),
                                 durability=types.SimpleNamespace(name=durability))


def _reader(gid: int, durability: str = 'VOLATILE', topic_type: str = _TYPE):
    return types.SimpleNamespace(endpoint_gid=[gid] * 16, topic_type=topic_type,
                                 qos_profile=_qos('RELIABLE', durability))


class _Graph:
    """A node whose graph answers the given reader lists in turn (the last one from then on)."""

    def __init__(self, *answers: list) -> None:
        self._answers = list(answers)

    def get_subscriptions_info_by_topic(self, _topic: str) -> list:
        return self._answers.pop(0) if len(self._answers) > 1 else self._answers[0]


def _writer(matched: int) -> types.SimpleNamespace:
    return types.SimpleNamespace(topic_name='/joint_states', msg_type=JointState,
                                 qos_profile=_qos('RELIABLE', 'VOLATILE'),
                                 get_subscription_count=lambda: matched)


def test_readers_that_can_never_match_are_not_waited_for():
    graph = _Graph([_reader(1), _reader(2, durability='TRANSIENT_LOCAL'),
                    _reader(3, topic_type='std_msgs/msg/String')])
    assert [info.endpoint_gid[0] for info in hearing_readers(graph, _writer(1))] == [1]
    assert all_matched(graph, _writer(1), writer=True)[0]


def test_a_match_is_believed_against_an_unchanged_list_only():
    assert not all_matched(_Graph([_reader(1), _reader(2)]), _writer(1), writer=True)[0]
    assert all_matched(_Graph([_reader(1), _reader(2)]), _writer(2), writer=True)[0]
    # A reader added while the count was read: look again.
    changing = _Graph([_reader(1)], [_reader(1), _reader(2)])
    assert not all_matched(changing, _writer(2), writer=True)[0]
    assert all_matched(changing, _writer(2), writer=True)[0]     # the next look
