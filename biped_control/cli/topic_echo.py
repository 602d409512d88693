"""
Print the messages of any topic, like `ros2 topic echo`.

    python -m biped_control.cli.topic_echo TOPIC [TYPE] [--once] [--count N] [--field a.b]
        [--csv] [--no-arr] [--no-str] [--flow-style] [--truncate-length L | --full-length]
        [--timeout S] [--ros-args ...]

The type comes from the graph (or the optional TYPE argument, 'pkg/msg/Name'); the tool waits
up to --timeout seconds (default 10) for a publisher and exits with status 1 and a message if
the topic never appears. The subscription adapts to the publishers the way ros2 topic echo
does (RELIABLE / TRANSIENT_LOCAL only if every publisher offers it), so a latched plan is
received too. Output is ros2's: YAML blocks (nested fields indented, sequences as `- item`,
strings and arrays longer than --truncate-length (128) cut with '...') followed by `---`;
`--csv` prints one line of comma-separated, recursively flattened values per message;
`--field` selects a sub-field (dotted path). Exit 0 after --once / --count messages, and
quietly on Ctrl-C.

The formatting functions are pure (no node needed): :func:`message_to_yaml`,
:func:`message_to_csv`, :func:`format_message`. They follow `rosidl_runtime_py.convert`, which
ros2 topic echo uses and which is not available here. One deliberate difference: a selected
field that is not a message (e.g. `--field position`) is printed as YAML (`- 0.1` lines)
instead of ros2's Python repr (`array('d', [0.1, ...])`).
"""

from __future__ import annotations

import argparse
import array
import importlib
import os
import sys
import time
import uuid
from collections import OrderedDict
from typing import Any

import numpy as np
import rclpy
import yaml
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import remove_ros_args
from rosidl_parser import definition

from biped_control.bag.qos_match import adapted_policies
from biped_control.process.dds_profile import use_package_dds_profile
from biped_control.ros.interface import STREAM_TOPICS

DEFAULT_TRUNCATE_LENGTH = 128
DEFAULT_TIMEOUT = 10.0  # s
#: Reader history [messages]: deeper than ros2's sensor_data preset (5), so that a burst
#: printed to a file is not thinned out.
HISTORY_DEPTH = 100
_SPIN_PERIOD = 0.05  # s


class EchoError(RuntimeError):
    """A user error (unknown topic, type or field): printed in one line, exit status 1."""


# -- formatting (pure) ----------------------------------------------------------------------
def _type_name(value_type: Any) -> str:
    if isinstance(value_type, definition.BasicType):
        return value_type.typename
    if isinstance(value_type, definition.AbstractString):
        return 'string'
    if isinstance(value_type, definition.AbstractWString):
        return 'wstring'
    if isinstance(value_type, definition.NamespacedType):
        return '/'.join(value_type.namespaced_name())
    return 'unknown'


def _abbreviated(value: Any, field_type: Any) -> str:
    name = _type_name(field_type.value_type)
    if isinstance(field_type, definition.Array):
        return f'<array type: {name}[{field_type.size}]>'
    if isinstance(field_type, definition.BoundedSequence):
        return f'<sequence type: {name}[{field_type.maximum_size}], length: {len(value)}>'
    return f'<sequence type: {name}, length: {len(value)}>'


def _is_sequence(value: Any) -> bool:
    return isinstance(value, (list, tuple, array.array, np.ndarray))


def _is_message(value: Any) -> bool:
    return hasattr(value, 'get_fields_and_field_types')


def _convert(value: Any, field_type: Any = None, *, truncate: int | None, no_arr: bool,
             no_str: bool) -> Any:
    """Convert a field value to plain data (as ros2's message_to_ordereddict does)."""
    if isinstance(value, bytes):
        text = ''.join(chr(c) for c in value[:truncate])
        return text + '...' if truncate is not None and len(value) > truncate else text
    if isinstance(value, str):
        if no_str:
            return f'<string length: <{len(value)}>>'
        if truncate is not None and len(value) > truncate:
            return value[:truncate] + '...'
        return value
    if _is_sequence(value):
        if no_arr and field_type is not None:
            return _abbreviated(value, field_type)
        items = [_convert(v, truncate=truncate, no_arr=no_arr, no_str=no_str)
                 for v in value[:truncate]]
        return items + ['...'] if truncate is not None and len(value) > truncate else items
    if isinstance(value, np.generic):
        return value.item()
    if _is_message(value):
        return message_to_dict(value, truncate=truncate, no_arr=no_arr, no_str=no_str)
    return value


def message_to_dict(msg: Any, *, truncate: int | None = DEFAULT_TRUNCATE_LENGTH,
                    no_arr: bool = False, no_str: bool = False) -> OrderedDict:
    """Return the fields of a message, in .msg order, as an OrderedDict of plain values."""
    return OrderedDict(
        (name, _convert(getattr(msg, name), slot_type, truncate=truncate, no_arr=no_arr,
                        no_str=no_str))
        for name, slot_type in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))


class _Dumper(yaml.SafeDumper):
    """PyYAML dumper keeping the field order (ros2 registers the same representer)."""


def _represent_mapping(dumper: yaml.SafeDumper, data: dict) -> yaml.MappingNode:
    items = [(dumper.represent_data(k), dumper.represent_data(v)) for k, v in data.items()]
    return yaml.MappingNode('tag:yaml.org,2002:map', items)


_Dumper.add_representer(OrderedDict, _represent_mapping)
_Dumper.add_representer(dict, _represent_mapping)


def _to_yaml(data: Any, flow_style: bool) -> str:
    return yaml.dump(data, Dumper=_Dumper, allow_unicode=True, width=sys.maxsize,
                     default_flow_style=flow_style)


def message_to_yaml(msg: Any, *, truncate: int | None = DEFAULT_TRUNCATE_LENGTH,
                    no_arr: bool = False, no_str: bool = False,
                    flow_style: bool = False) -> str:
    """Format a message as ros2 topic echo prints it (without the `---` line)."""
    return _to_yaml(message_to_dict(msg, truncate=truncate, no_arr=no_arr, no_str=no_str),
                    flow_style)


def _csv_value(value: Any, field_type: Any = None, *, truncate: int | None, no_arr: bool,
               no_str: bool) -> str:
    if _is_sequence(value):
        if no_arr and field_type is not None:
            return _abbreviated(value, field_type)
        parts = []
        for i, item in enumerate(value):
            if truncate is not None and i >= truncate:
                parts.append('...')
                break
            parts.append(_csv_value(item, truncate=truncate, no_arr=no_arr, no_str=no_str))
        return ','.join(parts)
    if _is_message(value):
        return message_to_csv(value, truncate=truncate, no_arr=no_arr, no_str=no_str)
    if isinstance(value, str) and no_str:
        return f'<string length: <{len(value)}>>'
    if isinstance(value, (str, bytes)) and truncate is not None and len(value) > truncate:
        value = value[:truncate] + (b'...' if isinstance(value, bytes) else '...')
    if isinstance(value, np.generic):
        value = value.item()
    return str(value)


def message_to_csv(msg: Any, *, truncate: int | None = DEFAULT_TRUNCATE_LENGTH,
                   no_arr: bool = False, no_str: bool = False) -> str:
    """Format a message as one line of comma-separated values, flattened depth first."""
    return ','.join(
        _csv_value(getattr(msg, name), slot_type, truncate=truncate, no_arr=no_arr,
                   no_str=no_str)
        for name, slot_type in zip(msg.get_fields_and_field_types(), msg.SLOT_TYPES))


def select_field(msg: Any, path: list[str]) -> Any:
    """Return the sub-field of `msg` at `path` (['header', 'stamp']); EchoError if none."""
    value = msg
    for name in path:
        if not _is_message(value) or name not in value.get_fields_and_field_types():
            raise EchoError(f"invalid field '{'.'.join(path)}': "
                            f"{type(value).__name__} has no field '{name}'")
        value = getattr(value, name)
    return value


def format_message(value: Any, *, csv: bool = False,
                   truncate: int | None = DEFAULT_TRUNCATE_LENGTH, no_arr: bool = False,
                   no_str: bool = False, flow_style: bool = False) -> str:
    """Return the text printed for one message (or selected field), with its line ends."""
    options = dict(truncate=truncate, no_arr=no_arr, no_str=no_str)
    if csv:
        if _is_message(value):
            return message_to_csv(value, **options) + '\n'
        return _csv_value(value, **options) + '\n'
    if _is_message(value):
        return message_to_yaml(value, flow_style=flow_style, **options) + '---\n'
    text = _to_yaml(_convert(value, **options), flow_style)
    if not _is_sequence(value):  # a scalar: drop YAML's document end marker
        text = text.removesuffix('...\n')
    return text + '---\n'


def message_class(msgtype: str) -> type:
    """Import the Python class of 'pkg/msg/Name'; EchoError if it is not installed."""
    package, _, name = msgtype.partition('/msg/')
    if not package or not name or '/' in name:
        raise EchoError(f"invalid message type '{msgtype}' (expected 'pkg/msg/Name')")
    try:
        return getattr(importlib.import_module(f'{package}.msg'), name)
    except (ImportError, AttributeError) as err:
        raise EchoError(f"message type '{msgtype}' is not available: {err}") from err


# -- the node -------------------------------------------------------------------------------
class TopicEcho(Node):
    """Waits for a topic, subscribes compatibly with its publishers, prints its messages."""

    def __init__(self, options: argparse.Namespace) -> None:
        """Set up from parsed options; the subscription is made by `poll` once possible."""
        super().__init__(f'topic_echo_{uuid.uuid4().hex[:8]}')
        self.options = options
        self.topic = self.resolve_topic_name(options.topic)
        self.field = [p for p in (options.field or '').split('.') if p]
        if options.field is not None and not self.field:
            raise EchoError(f"invalid field '{options.field}'")
        if options.message_type is not None:
            message_class(options.message_type)  # a bad TYPE fails now, not after --timeout
        self.limit = 1 if options.once else options.count
        self.printed = 0
        self.done = False
        self.subscription = None
        self._deadline = time.monotonic() + options.timeout
        self._format = dict(csv=options.csv, no_arr=options.no_arr, no_str=options.no_str,
                            flow_style=options.flow_style,
                            truncate=None if options.full_length else options.truncate_length)

    def poll(self) -> None:
        """Subscribe once the topic has a publisher; EchoError when --timeout passes first."""
        if self.subscription is not None:
            return
        publishers = self.get_publishers_info_by_topic(self.topic)
        msgtype = self.options.message_type
        if msgtype is None:
            types = dict(self.get_topic_names_and_types()).get(self.topic, [])
            if len(types) > 1:
                raise EchoError(f"cannot echo {self.topic}: it has more than one type "
                                f"({', '.join(types)})")
            msgtype = types[0] if types else None
        timed_out = time.monotonic() >= self._deadline
        if msgtype is None:
            if timed_out:
                raise EchoError(f'topic {self.topic} did not appear within '
                                f'{self.options.timeout:g} s')
            return
        if not publishers:
            if not timed_out:
                return  # known from subscriptions only: wait a little for a publisher
            print(f'no publisher on {self.topic} yet: subscribing BEST_EFFORT, VOLATILE',
                  file=sys.stderr, flush=True)
        self._subscribe(message_class(msgtype), publishers)

    def _subscribe(self, cls: type, publishers: list) -> None:
        if self.field:
            select_field(cls(), self.field)  # a bad --field fails now, not per message
        reliability, durability, warnings = adapted_policies([p.qos_profile for p in publishers])
        for warning in warnings:
            print(warning, file=sys.stderr)
        if self.options.qos_durability != 'auto':
            durability = self.options.qos_durability.upper()
        elif self.topic.rsplit('/', 1)[-1] in {t.lstrip('/') for t in STREAM_TOPICS}:
            # A per-step stream is live: from now on, even from a writer keeping a history.
            durability = 'VOLATILE'
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=HISTORY_DEPTH,
                         reliability=ReliabilityPolicy[reliability],
                         durability=DurabilityPolicy[durability])
        self.subscription = self.create_subscription(cls, self.topic, self._on_message, qos)

    def _on_message(self, msg: Any) -> None:
        if self.done:
            return
        value = select_field(msg, self.field) if self.field else msg
        sys.stdout.write(format_message(value, **self._format))
        sys.stdout.flush()
        self.printed += 1
        if self.limit is not None and self.printed >= self.limit:
            self.done = True


def _positive_float(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError('must be > 0')
    return value


def _positive_int(text: str) -> int:
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError('must be >= 1')
    return value


def _non_negative_int(text: str) -> int:
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError('must be >= 0')
    return value


def parse_arguments(argv: list[str]) -> argparse.Namespace:
    """Parse the command line without its ROS arguments (argv[0] is the program name)."""
    parser = argparse.ArgumentParser(prog='topic_echo',
                                     description='Output messages from a topic.')
    parser.add_argument('topic', help="name of the topic to listen to (e.g. 'joint_states')")
    parser.add_argument('message_type', nargs='?', default=None,
                        help="type of the messages (e.g. 'sensor_msgs/msg/JointState'); "
                             'default: found from the graph')
    parser.add_argument('--once', action='store_true',
                        help='print the first message received and exit')
    parser.add_argument('--count', type=_positive_int, default=None, metavar='N',
                        help='print N messages and exit')
    parser.add_argument('--field', default=None,
                        help="print only this field; '.' selects sub-fields "
                             "(e.g. 'header.stamp.sec')")
    parser.add_argument('--csv', action='store_true',
                        help='print each message as one line of comma-separated values')
    parser.add_argument('--no-arr', action='store_true', help="don't print array fields")
    parser.add_argument('--no-str', action='store_true', help="don't print string fields")
    parser.add_argument('--flow-style', action='store_true',
                        help='print collections in YAML flow style')
    parser.add_argument('--truncate-length', '-l', type=_non_negative_int,
                        default=DEFAULT_TRUNCATE_LENGTH,
                        help='length to cut arrays, bytes and strings to (default: '
                             f'{DEFAULT_TRUNCATE_LENGTH})')
    parser.add_argument('--full-length', '-f', action='store_true',
                        help='print arrays, bytes and strings in full')
    parser.add_argument('--qos-durability', choices=('auto', 'volatile', 'transient_local'),
                        default='auto',
                        help="durability of the subscription; 'auto' (default) adapts to the "
                             "publishers, except that the pipeline's per-step streams are read "
                             'volatile (live messages, not the history kept for recorders)')
    parser.add_argument('--timeout', type=_positive_float, default=DEFAULT_TIMEOUT,
                        metavar='S', help='seconds to wait for the topic to appear '
                                          f'(default: {DEFAULT_TIMEOUT:g})')
    return parser.parse_args(remove_ros_args(argv)[1:])


def main(args: list[str] | None = None) -> int:
    """Echo until --once/--count are satisfied (exit 0) or Ctrl-C (exit 0 quietly)."""
    argv = sys.argv if args is None else args
    options = parse_arguments(argv)
    use_package_dds_profile()
    rclpy.init(args=argv)
    node = None
    try:
        node = TopicEcho(options)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        while rclpy.ok() and not node.done:
            node.poll()
            executor.spin_once(timeout_sec=_SPIN_PERIOD)
    except EchoError as err:
        print(f'[ERROR] topic_echo: {err}', file=sys.stderr, flush=True)
        return 1
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BrokenPipeError:  # piped into `head` and so on: stop quietly
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
