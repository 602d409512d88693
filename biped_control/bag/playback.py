"""
What `biped_bag play` replays: a bag's topics with their recorded QoS, messages in order.

:func:`recorded_topics` reads each topic's type and first offered QoS profile from
`metadata.yaml`; :func:`messages` yields the serialized messages in log-time order from the
MCAP file; :class:`Schedule` maps log times to wall-clock deadlines at a rate, as
`ros2 bag play --rate` does. Pure: no rclpy.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Sequence

from mcap.exceptions import McapError as McapReadError
from mcap.reader import make_reader

from biped_control.bag.mcap_file import McapError

#: What the mcap reader raises on a damaged file: its own errors, and those of the record
#: fields it decodes from garbage (lengths past the end, impossible sizes).
_READ_ERRORS = (McapReadError, struct.error, EOFError, ValueError, ArithmeticError,
                LookupError)


@dataclass(frozen=True)
class RecordedTopic:
    """A topic of the bag: name, type, the QoS its publisher offered (rosbag2 v9 keys)."""

    name: str
    msgtype: str
    qos: dict[str, Any]
    count: int


def recorded_topics(information: dict[str, Any]) -> list[RecordedTopic]:
    """Return the topics of a bag's `rosbag2_bagfile_information`."""
    topics = []
    for entry in information.get('topics_with_message_count') or []:
        meta = entry['topic_metadata']
        offered = meta.get('offered_qos_profiles') or [{}]
        topics.append(RecordedTopic(meta['name'], meta['type'], dict(offered[0]),
                                    int(entry['message_count'])))
    return topics


def messages(path: Path, topics: Sequence[str]) -> Iterator[tuple[str, int, bytes]]:
    """
    Yield (topic, log time [ns], serialized data) of `topics` in log-time order.

    A file the mcap reader cannot read (a record cut or overwritten) raises the package's
    :class:`~biped_control.bag.mcap_file.McapError` naming the file, the reader's reason and
    `biped_bag reindex`.
    """
    with Path(path).open('rb') as stream:
        try:
            reader = make_reader(stream)
            for _, channel, message in reader.iter_messages(topics=list(topics),
                                                            log_time_order=True):
                yield channel.topic, message.log_time, message.data
        except _READ_ERRORS as err:
            raise McapError(f'{path}: not a readable MCAP file ({type(err).__name__}: '
                            f'{" ".join(str(err).split())}); run `biped_bag reindex '
                            f'{Path(path).parent}`') from None


class Schedule:
    """Wall-clock deadlines of log times: the first message now, then at `rate` x speed."""

    def __init__(self, first_log_time: int, wall_start: float, rate: float) -> None:
        """Map `first_log_time` [ns] to `wall_start` [s, monotonic]; `rate` > 0."""
        if not rate > 0.0:
            raise ValueError(f'rate: must be > 0, got {rate}')
        self.first = first_log_time
        self.wall_start = wall_start
        self.rate = rate

    def deadline(self, log_time: int) -> float:
        """Return the monotonic time [s] at which the message logged at `log_time` [ns] is due."""
        return self.wall_start + (log_time - self.first) * 1e-9 / self.rate

    def bag_time(self, wall: float) -> int:
        """Return the log time [ns] playback has reached at monotonic time `wall` [s]."""
        return self.first + int((wall - self.wall_start) * self.rate * 1e9)
