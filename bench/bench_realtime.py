"""
Benchmark 3: the pipeline in realtime mode at 1 kHz: real-time factor, freshness, latency.

    python bench/bench_realtime.py [--quick] [--duration S] [--no-record] [--priority P]
                                   [--cpu-latency US] [--floating-repeats N]
                                   [--only fixed|floating]

The three nodes run as `biped_launch -p mode:=realtime` starts them, for 10 s of sim time
(1 s with ``--quick``), once alone and once with `bag_recorder` recording every pipeline
topic (the full mode). A probe in this process subscribes `joint_states`,
`effort_commands` and `desired_joint_states` raw (no decoding while the run goes on) and
keeps each message with its source timestamp, the writer's clock at the publish. After the
run it pairs them: the controller publishes `desired_joint_states` right after the command,
stamped like the state it answered, so the j-th command answered the state of the j-th
desired state's stamp. Figures:

- real-time factor: the plant's own (sim time over wall time from its first step);
- fresh: the share of steps k -> k+1 whose applied torque (the `effort` of the state at
  t_{k+1}) is exactly the command that answered the state at t_k, the immediately
  preceding one (a stale step applies an older command, a missing answer the safe torque);
- latency: the command's publish time minus the state's publish time, p50 and p99.

Goals: RTF >= 0.99, >= 99 % fresh, p99 < 1 ms. The probe is one more reader of the three
topics (as a recorder would be). ``--priority P`` runs the plant and the controller with
``realtime_priority:=P`` (SCHED_FIFO; needs root, CAP_SYS_NICE or an rtprio limit);
``--cpu-latency US`` with ``cpu_latency_us:=US`` (a PM QoS CPU wake-up latency bound held
while they run; 0 keeps idle CPUs polling; needs root).

The floating base (``base:=floating motion:=sway``, no probe, no recorder), run
``--floating-repeats`` times (5; 1 with ``--quick``): its whole-body controller answers in
about a step, so its answers are counted by age, from the plant's own summary line: the share
of steps that applied the answer to the state just published (age 0), to the one before (age
1), two before, older, and held. A controller at 500 Hz on the 1 kHz plant (every other state
answered within 2 ms) applies answers 1 or 2 steps old. Goal: >= 99 % of the steps with an
answer at most two steps old, RTF >= 0.99.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import threading
import time
from pathlib import Path

import common
import numpy as np
from bench_pipeline import isolate_dds, run_pipeline

GOAL_RTF = 0.99
GOAL_FRESH = 0.99
GOAL_P99 = 1e-3         # s
GOAL_FLOATING_IN_TIME = 0.99    # share of floating steps with an answer at most 2 steps old
FLOATING_REPEATS = 5
DURATION = 10.0         # s of sim time
QUICK_DURATION = 1.0    # s of sim time
_PROBE_PERIOD = 0.005   # s (wall) between the probe's takes
_PROBE_DEPTH = 20000    # messages per topic held by the probe's readers


class Probe:
    """Raw readers of the loop's topics in this process, taken by a thread of their own."""

    TOPICS = ('joint_states', 'effort_commands', 'desired_joint_states')

    def __init__(self) -> None:
        """Create the node and its readers (reliable, transient-local, deep)."""
        import rclpy
        from rclpy.context import Context
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray

        from biped_control.process.dds_profile import use_package_dds_profile
        use_package_dds_profile()
        self._context = Context()
        rclpy.init(context=self._context)
        self._node = rclpy.create_node('bench_realtime_probe', context=self._context)
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=_PROBE_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
        types = {'joint_states': JointState, 'effort_commands': Float64MultiArray,
                 'desired_joint_states': JointState}
        self.types = types
        self._subscriptions = {
            topic: self._node.create_subscription(types[topic], topic, lambda _m: None, qos,
                                                  raw=True) for topic in self.TOPICS}
        self.messages: dict[str, list[tuple[int, bytes]]] = {t: [] for t in self.TOPICS}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _take_all(self) -> None:
        for topic, subscription in self._subscriptions.items():
            out = self.messages[topic]
            with subscription.handle:
                while (taken := subscription.handle.take_message(subscription.msg_type,
                                                                 True)) is not None:
                    data, info = taken
                    out.append((info['source_timestamp'], data))

    def _run(self) -> None:
        while not self._stop.wait(_PROBE_PERIOD):
            self._take_all()

    def close(self) -> None:
        """Take what is left, then destroy the node and the context."""
        import rclpy
        self._stop.set()
        self._thread.join(5.0)
        self._take_all()
        self._node.destroy_node()
        rclpy.try_shutdown(context=self._context)


def analyse(probe: Probe) -> dict:
    """Pair states, commands and desired states; return the freshness and latency figures."""
    from rclpy.serialization import deserialize_message
    states = {}
    for source, data in probe.messages['joint_states']:
        msg = deserialize_message(data, probe.types['joint_states'])
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        states[stamp] = (source, np.array(msg.effort))
    answers = {}       # state stamp -> (command, publish time)
    commands = probe.messages['effort_commands']
    desired = probe.messages['desired_joint_states']
    for (source, data), (_, desired_data) in zip(commands, desired):
        msg = deserialize_message(desired_data, probe.types['desired_joint_states'])
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        command = np.array(deserialize_message(data, probe.types['effort_commands']).data)
        answers[stamp] = (command, source)
    stamps = sorted(states)
    steps = fresh = 0
    for before, after in zip(stamps, stamps[1:]):
        if before < min(answers, default=0):
            continue                    # before the controller's first answer
        steps += 1
        answer = answers.get(before)
        if answer is not None and np.array_equal(states[after][1], answer[0]):
            fresh += 1
    latencies = sorted((source - states[stamp][0]) / 1e9
                       for stamp, (_, source) in answers.items() if stamp in states)
    return {'states': len(states), 'commands': len(commands), 'desired': len(desired),
            'steps': steps, 'fresh': fresh / steps if steps else 0.0,
            'p50': common.percentile(latencies, 50) if latencies else float('nan'),
            'p99': common.percentile(latencies, 99) if latencies else float('nan'),
            'max': latencies[-1] if latencies else float('nan')}


def run_case(duration: float, record: bool, priority: int = 0, cpu_latency: int = -1) -> None:
    """One realtime run with the probe; print its figures and goal lines."""
    label = 'with bag_recorder' if record else 'without recorder'
    params = ('mode:=realtime',)
    if priority:
        label += f', SCHED_FIFO {priority}'
        params += (f'realtime_priority:={priority}',)
    if cpu_latency >= 0:
        label += f', CPU latency {cpu_latency} us'
        params += (f'cpu_latency_us:={cpu_latency}',)
    probe = Probe()
    try:
        with tempfile.TemporaryDirectory(prefix='bench_realtime_') as tmp:
            run = run_pipeline(duration, params=params,
                               record=Path(tmp) / 'bag' if record else None)
    finally:
        probe.close()
    figures = analyse(probe)
    print(f'\n### realtime, {duration:g} s of sim time, {label}')
    print(f"probe: {figures['states']} states, {figures['commands']} commands, "
          f"{figures['desired']} desired states; {figures['steps']} steps paired")
    print(f'plant: {run.steps} steps in {run.loop_wall:.3f} s; controller step '
          f'{run.callback_mean} us; CPU per step [us]: ' + ', '.join(
              f'{name} {1e6 * node.loop_cpu / max(run.steps, 1):.0f}'
              for name, node in run.nodes.items()))
    if record:
        dropped = run.recorder_dropped(lockstep=False)
        print(f"recorder: nothing dropped: {'met' if not dropped else 'MISSED; ' + dropped}")
    common.goal_line(f'real-time factor ({label})', run.rtf, GOAL_RTF, '',
                     higher_is_better=True)
    common.goal_line(f'fresh commands ({label})', 100 * figures['fresh'], 100 * GOAL_FRESH,
                     '%', higher_is_better=True)
    own = re.search(r'realtime commands: (.*)', run.logs.get('mujoco_plant', ''))
    print(f"the plant's own count: {own.group(1) if own else 'none (no realtime line)'}")
    print(f"latency state -> command ({label}): p50 {1e6 * figures['p50']:.0f} us, "
          f"max {1e6 * figures['max']:.0f} us")
    common.goal_line(f'latency p99 ({label})', 1e6 * figures['p99'], 1e6 * GOAL_P99, 'us')


_AGES = re.compile(r'realtime commands: ([\d.]+) % of (\d+) steps .*?, (\d+) held without a '
                   r'command; by the age of the state answered \(0, 1, 2, 3\+ steps\): '
                   r'([\d., ]+) %')
_ANSWERED = re.compile(r'answered (\d+) joint_states: mean (\d+) us, max (\d+) us')


def run_floating_cases(duration: float, repeats: int) -> None:
    """Run the floating base in realtime `repeats` times; print its answers by age, the goals."""
    rows, in_time, rtfs = [], [], []
    for repeat in range(repeats):
        run = run_pipeline(duration, params=('mode:=realtime', 'base:=floating',
                                             'motion:=sway'))
        ages = _AGES.search(run.logs.get('mujoco_plant', ''))
        answered = _ANSWERED.search(run.logs.get('computed_torque_controller', ''))
        if ages is None or answered is None:
            print(f'run {repeat + 1}: no realtime line or no answer count in the logs')
            continue
        steps, held = int(ages.group(2)), int(ages.group(3))
        by_age = [float(value) for value in ages.group(4).split(', ')]
        in_time.append(by_age[0] + by_age[1] + by_age[2])
        rtfs.append(run.rtf)
        rows.append((str(repeat + 1), f'{run.rtf:.3f}', str(steps),
                     *(f'{value:.1f}' for value in by_age), f'{100.0 * held / steps:.2f}',
                     f'{by_age[0] + by_age[1]:.1f}', f'{by_age[0] + by_age[1] + by_age[2]:.1f}',
                     f'{100.0 * int(answered.group(1)) / max(run.steps, 1):.1f}',
                     f'{answered.group(2)} / {answered.group(3)}',
                     ', '.join(f'{name} {1e6 * node.loop_cpu / max(run.steps, 1):.0f}'
                               for name, node in run.nodes.items())))
    print(f'\n### realtime, floating base (sway), {duration:g} s of sim time, {repeats} runs, '
          'no recorder')
    common.print_table(['run', 'RTF', 'steps', 'age 0 [%]', 'age 1 [%]', 'age 2 [%]',
                        'age 3+ [%]', 'held [%]', '<= 1 step old [%]', '<= 2 steps old [%]',
                        'states answered [%]', 'answer mean / max [us, wall]',
                        'CPU per step [us]'], rows)
    if not in_time:
        print('goal floating answers at most two steps old: no run counted: MISSED')
        return
    common.goal_line('floating real-time factor (worst run)', min(rtfs), GOAL_RTF, '',
                     higher_is_better=True)
    common.goal_line('floating steps with an answer at most two steps old (500 Hz, worst run)',
                     min(in_time), 100 * GOAL_FLOATING_IN_TIME, '%', higher_is_better=True)


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 3 and print its figures."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--duration', type=float, default=None,
                            help=f'sim time per run [s] (default {DURATION:g}, quick '
                                 f'{QUICK_DURATION:g})')
        parser.add_argument('--no-record', action='store_true',
                            help='skip the run with bag_recorder')
        parser.add_argument('--priority', type=int, default=0, metavar='P',
                            help='realtime_priority of plant and controller (SCHED_FIFO 1-98)')
        parser.add_argument('--cpu-latency', type=int, default=-1, metavar='US',
                            help='cpu_latency_us of plant and controller (PM QoS bound, us)')
        parser.add_argument('--floating-repeats', type=int, default=None, metavar='N',
                            help=f'runs of the floating base (default {FLOATING_REPEATS}, '
                                 'quick 1)')
        parser.add_argument('--only', choices=('fixed', 'floating'), default=None,
                            help='run only the fixed-base or the floating-base cases')
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), add, argv)
    isolate_dds()
    common.print_header('Benchmark 3: realtime pipeline at 1 kHz', args)
    print(f"dds: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    duration = args.duration or (QUICK_DURATION if args.quick else DURATION)
    start = time.monotonic()
    if args.only != 'floating':
        run_case(duration, record=False, priority=args.priority, cpu_latency=args.cpu_latency)
        if not (args.quick or args.no_record):
            run_case(duration, record=True, priority=args.priority,
                     cpu_latency=args.cpu_latency)
    if args.only != 'fixed':
        repeats = args.floating_repeats or (1 if args.quick else FLOATING_REPEATS)
        run_floating_cases(duration, repeats)
    print(f'\n(benchmark wall time {time.monotonic() - start:.1f} s)')
    return 0


if __name__ == '__main__':
    sys.exit(main())
