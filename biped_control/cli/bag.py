"""
`biped_bag`: info, play and reindex of rosbag2 bags, like `ros2 bag` (which has no wheel).

    biped_bag info BAG
    biped_bag play BAG [--rate R] [--topics T ...] [--clock [HZ]] [--loop] [--ros-args ...]
    biped_bag reindex BAG

`info` prints the bag's files, size, duration, start and end, message count and each topic's
type, count and offered QoS (:mod:`biped_control.bag.info`). `play` publishes the messages
(as recorded, serialized) at their recorded pace times `--rate`, each topic with the QoS its
publisher offered when it was recorded; ``--clock`` also publishes the bag's time on `/clock`
(at HZ, default 40, as `ros2 bag play --clock`) and then does not replay the recorded
`/clock`; topics whose type has no Python message package here (tf2_msgs) are skipped with a
warning. `reindex` makes the bag of a killed recorder readable again
(:mod:`biped_control.bag.reindex`). Exit codes: 0 done, 1 failure, 2 bad usage, 130
interrupted.

A bag that cannot be used is one line and exit 1, never a traceback: a `metadata.yaml` that
is missing, not text, not YAML or lacks a field (:func:`~biped_control.bag.metadata.
read_metadata`), an MCAP file that is not finished (`play` refuses it; `info` prints what
metadata.yaml says and warns) or that the mcap reader cannot read. Each names
`biped_bag reindex`, which rebuilds the file's summary and metadata.yaml from its chunks.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path
from typing import Any

from biped_control.bag.info import format_info
from biped_control.bag.mcap_file import McapError, is_finished
from biped_control.bag.metadata import MetadataError, read_metadata
from biped_control.cli.support import OneLineParser, UsageError, run_tool
from biped_control.contracts.exit_codes import EXIT_INTERRUPTED, EXIT_OK

PROG = 'biped_bag'
CLOCK_TOPIC = '/clock'
#: Longest sleep of the playback loop before it looks at the stop request [s].
_POLL = 0.05


def _unfinished(path: Path) -> str:
    """Return the one line that says the bag's MCAP file `path` is not finished."""
    return (f'{path}: not a finished MCAP file (no footer: cut short, or its recorder was '
            f'killed); `biped_bag reindex {path.parent}` keeps its complete chunks and '
            'rewrites metadata.yaml')


def _info(args: Any) -> int:
    information = read_metadata(args.bag)
    print(format_info(args.bag, information))
    for name in information.get('relative_file_paths') or []:
        path = Path(args.bag) / name
        if path.suffix == '.mcap' and path.is_file() and not is_finished(path):
            print(f'{PROG}: warning: {_unfinished(path)}; the figures above are what '
                  'metadata.yaml says', file=sys.stderr)
    return EXIT_OK


def _reindex(args: Any) -> int:
    from biped_control.bag.reindex import reindex

    done = reindex(args.bag)
    print(f'{args.bag}: reindexed {done.path.name}: {done.messages} messages in '
          f'{done.chunks} chunks kept in place, the {done.cut_bytes} bytes after them '
          'replaced by a fresh summary; metadata.yaml written')
    return EXIT_OK


def _qos_profile(recorded: dict[str, Any]) -> Any:
    """Build the rclpy QoSProfile of a recorded profile (rosbag2 v9 keys)."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    history = HistoryPolicy.KEEP_ALL if recorded.get('history') == 'keep_all' else (
        HistoryPolicy.KEEP_LAST)
    reliability = (ReliabilityPolicy.BEST_EFFORT if recorded.get('reliability') ==
                   'best_effort' else ReliabilityPolicy.RELIABLE)
    durability = (DurabilityPolicy.TRANSIENT_LOCAL if recorded.get('durability') ==
                  'transient_local' else DurabilityPolicy.VOLATILE)
    return QoSProfile(history=history, depth=max(1, int(recorded.get('depth') or 10)),
                      reliability=reliability, durability=durability)


def _publishers(node: Any, topics: list[Any]) -> dict[str, Any]:
    from biped_control.ros.recorder_node import message_class

    publishers = {}
    for topic in topics:
        try:
            cls = message_class(topic.msgtype)
        except (ImportError, AttributeError):
            node.get_logger().warn(f'{topic.name}: no Python message package for '
                                   f'{topic.msgtype} here; not played')
            continue
        publishers[topic.name] = node.create_publisher(cls, topic.name, _qos_profile(topic.qos))
    return publishers


def _clock_thread(node: Any, hz: float, position: list[int], stop: threading.Event
                  ) -> threading.Thread:
    """Publish the playback's bag time on /clock at `hz` until `stop` (ros2 bag --clock)."""
    from rosgraph_msgs.msg import Clock

    from biped_control.ros.interface import CLOCK_QOS, time_from_ns

    publisher = node.create_publisher(Clock, CLOCK_TOPIC, CLOCK_QOS)

    def run() -> None:
        while not stop.wait(1.0 / hz):
            publisher.publish(Clock(clock=time_from_ns(position[0])))
    thread = threading.Thread(target=run, name='clock', daemon=True)
    thread.start()
    return thread


def _play(args: Any) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    from biped_control.bag.playback import Schedule, messages, recorded_topics
    from biped_control.bag.reindex import bag_file
    from biped_control.process.dds_profile import use_package_dds_profile
    from biped_control.process.graceful_stop import STOP
    from biped_control.ros.runner import flush_publishers

    if not args.rate > 0.0:
        raise UsageError(f'--rate: must be > 0, got {args.rate}')
    if not args.delay >= 0.0:
        raise UsageError(f'--delay: must be >= 0, got {args.delay}')
    information = read_metadata(args.bag)
    path = bag_file(args.bag)
    if not is_finished(path):
        raise McapError(_unfinished(path))
    topics = [t for t in recorded_topics(information)
              if (not args.topics or t.name in args.topics)
              and not (args.clock and t.name == CLOCK_TOPIC)]
    missing = set(args.topics or ()) - {t.name for t in recorded_topics(information)}
    if missing:
        raise UsageError(f"--topics: not in the bag: {', '.join(sorted(missing))}")
    use_package_dds_profile()
    rclpy.init(args=args.ros_args, signal_handler_options=SignalHandlerOptions.NO)
    STOP.install()
    node = rclpy.create_node('biped_bag_play')
    stop_clock = threading.Event()
    try:
        publishers = _publishers(node, topics)
        count = sum(t.count for t in topics if t.name in publishers)
        node.get_logger().info(f'playing {count} messages of {len(publishers)} topics from '
                               f'{path} at rate {args.rate:g}')
        start = information['starting_time']['nanoseconds_since_epoch']
        position = [start]
        if args.clock:
            _clock_thread(node, args.clock, position, stop_clock)
        played = 0
        while True:
            delay_end = time.monotonic() + args.delay
            while (left := delay_end - time.monotonic()) > 0:
                if STOP.is_set():
                    return EXIT_INTERRUPTED
                time.sleep(min(left, _POLL))
            schedule = Schedule(start, time.monotonic(), args.rate)
            for topic, log_time, data in messages(path, list(publishers)):
                while (wait := schedule.deadline(log_time) - time.monotonic()) > 0:
                    if STOP.is_set():
                        return EXIT_INTERRUPTED
                    position[0] = schedule.bag_time(time.monotonic())
                    time.sleep(min(wait, _POLL))
                if STOP.is_set():
                    return EXIT_INTERRUPTED
                position[0] = log_time
                publishers[topic].publish(data)
                played += 1
            if not args.loop or STOP.is_set():
                break
        flush_publishers(node, 3.0)
        node.get_logger().info(f'played {played} messages')
        return EXIT_OK
    finally:
        stop_clock.set()
        node.destroy_node()
        rclpy.try_shutdown()
        STOP.uninstall()


def build_parser() -> OneLineParser:
    """Build the `biped_bag` command line: one subcommand per job."""
    parser = OneLineParser(prog=PROG, description='Info, play and reindex of rosbag2 bags '
                           '(MCAP), like ros2 bag.')
    commands = parser.add_subparsers(dest='command', required=True, parser_class=OneLineParser)
    info = commands.add_parser('info', help='print what a bag holds, like ros2 bag info')
    info.add_argument('bag', type=Path, help='bag directory')
    info.set_defaults(run=_info)
    play = commands.add_parser('play', help='publish a bag back with its timing and QoS')
    play.add_argument('bag', type=Path, help='bag directory')
    play.add_argument('-r', '--rate', type=float, default=1.0,
                      help='playback speed factor (default 1.0)')
    play.add_argument('--topics', nargs='+', metavar='TOPIC', default=None,
                      help='play only these topics (absolute names, as in info)')
    play.add_argument('--clock', type=float, nargs='?', const=40.0, default=None,
                      metavar='HZ', help='publish the bag time on /clock at HZ (default 40) '
                      'instead of the recorded /clock')
    play.add_argument('-d', '--delay', type=float, default=0.0, metavar='S',
                      help='wait S seconds before playing (each loop), so that readers match '
                      'the new publishers first: a volatile reader gets nothing published '
                      'before (as ros2 bag play --delay; default 0)')
    play.add_argument('-l', '--loop', action='store_true', help='play the bag again and again')
    play.set_defaults(run=_play)
    reindex = commands.add_parser('reindex', help="make a killed recorder's bag readable: "
                                  'summary appended in place, metadata.yaml rebuilt')
    reindex.add_argument('bag', type=Path, help='bag directory')
    reindex.set_defaults(run=_reindex)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one `biped_bag` subcommand; errors are one line (exit 1, or 2 for usage)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args: list[str] = []
    if '--ros-args' in argv:
        cut = argv.index('--ros-args')
        argv, ros_args = argv[:cut], argv[cut:]

    def run(args: Any) -> int:
        args.ros_args = [PROG, *ros_args]
        return args.run(args)
    return run_tool(PROG, build_parser(), run, argv,
                    failures=(OSError, McapError, MetadataError))


if __name__ == '__main__':
    sys.exit(main())
