"""
Bare rclpy ping-pong between two processes: the limit the lockstep pipeline is held against.

    python bench/pingpong.py [--round-trips N] [--dispatch executor|pump]

`ping` plays the plant without physics: it publishes a sensor_msgs/JointState (10 joints,
names, position, velocity, effort) and waits for the answer; `pong` plays the controller
without a law: it answers every state with a std_msgs/Float64MultiArray of 10 values. Same
message types, same QoS (``LOOP_PUB_QOS`` writers, ``LOOP_QOS`` readers) and the same Fast DDS
profile as the pipeline, each role in a process of its own; the next state goes out from the
answer's callback, as in the plant. One round trip is one lockstep step.

Two ways to dispatch the messages:

- ``executor`` (the reference of benchmark 2): what a bare rclpy program does, a callback
  per message spun by rclpy's SingleThreadedExecutor;
- ``pump``: the messages are taken directly from a prebuilt wait set
  (:class:`biped_control.ros.pump.SubscriptionPump`), as the pipeline's nodes do on their
  per-step path: the transport's own limit in rclpy.

The processes set ``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` and a ``ROS_DOMAIN_ID`` of their
own unless they are set, and end by themselves after the run (or are killed by
:func:`measure`).
"""

from __future__ import annotations

import argparse
import array
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

_REPO = Path(__file__).resolve().parent.parent
if str(_REPO) not in sys.path:
    sys.path.insert(0, str(_REPO))

DISPATCH = ('executor', 'pump', 'poll')
_STATE_TOPIC = 'pingpong/joint_states'
_ANSWER_TOPIC = 'pingpong/effort_commands'
_RESEND = 0.1          # s (wall): the first state is repeated until an answer arrives
_MATCH_TIMEOUT = 20.0  # s (wall) for discovery and the first answer
_QUIET = 2.0           # s (wall): the pong gives up once the ping is silent this long
_N = 10                # joints


def isolate_dds(default_domain: int) -> None:
    """Keep DDS on this machine and in a domain of its own (values already set win)."""
    os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
    os.environ.setdefault('ROS_DOMAIN_ID', str(default_domain))
    os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')


@dataclass(frozen=True)
class PingPongResult:
    """Figures of one ping-pong run."""

    dispatch: str
    round_trips: int
    wall: float          # s, of the measured round trips
    rtt_median: float    # s
    rtt_p99: float       # s
    ping_cpu: float      # s of CPU time (all threads of the ping process) per round trip

    @property
    def rate(self) -> float:
        """Round trips per second."""
        return self.round_trips / self.wall


class _Role:
    """One side: a node, its executor, and either callbacks or a pump on its subscription."""

    def __init__(self, name: str, dispatch: str) -> None:
        import rclpy
        from biped_control.process.dds_profile import use_package_dds_profile
        from biped_control.ros.runner import create_executor
        use_package_dds_profile()
        rclpy.init()
        self.rclpy = rclpy
        self.dispatch = dispatch
        self.node = rclpy.create_node(name)
        self.executor = create_executor()
        self.executor.add_node(self.node)
        self.pump = None

    def subscribe(self, msg_type: type, topic: str, callback) -> object:
        from biped_control.ros.pump import POLL, SubscriptionPump
        from biped_control.ros.interface import LOOP_QOS
        subscription = self.node.create_subscription(msg_type, topic, callback, LOOP_QOS)
        if self.dispatch in ('pump', 'poll'):
            self.pump = SubscriptionPump(self.node, subscription,
                                         poll=POLL if self.dispatch == 'poll' else 0.0)
        return subscription

    def spin_once(self, timeout: float, callback) -> None:
        """Handle at most one message: through the executor or taken by the pump."""
        if self.pump is None:
            self.executor.spin_once(timeout_sec=timeout)
            return
        msg = self.pump.take(timeout)
        if msg is not None:
            callback(msg)

    def close(self) -> None:
        if self.pump is not None:
            self.pump.destroy()
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def run_pong(dispatch: str, count: int) -> None:
    """
    Answer states until the ping has gone quiet (process body).

    `count` only bounds the run: a repeated first state is answered twice.
    """
    import numpy as np
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from biped_control.ros.interface import LOOP_PUB_QOS, effort_command
    role = _Role('pingpong_pong', dispatch)
    answer = effort_command(np.zeros(_N))
    publisher = role.node.create_publisher(Float64MultiArray, _ANSWER_TOPIC, LOOP_PUB_QOS)
    answered = [0]

    def on_state(msg: JointState) -> None:
        answer.data = array.array('d', msg.position.tobytes())
        publisher.publish(answer)
        answered[0] += 1

    role.subscribe(JointState, _STATE_TOPIC, on_state)
    deadline = time.monotonic() + _MATCH_TIMEOUT
    try:
        while (answered[0] < count + 100 and time.monotonic() < deadline
               and role.node.context.ok()):
            before = answered[0]
            role.spin_once(0.1, on_state)
            if answered[0] != before:
                deadline = time.monotonic() + _QUIET
    except KeyboardInterrupt:
        pass
    finally:
        role.close()


def run_ping(dispatch: str, round_trips: int, warmup: int) -> dict:
    """Run `warmup` + `round_trips` round trips against a pong; return the figures."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64MultiArray
    from biped_control.ros.interface import LOOP_PUB_QOS
    role = _Role('pingpong_ping', dispatch)
    state = JointState()
    state.name = [f'joint_{i}' for i in range(_N)]
    state.position = array.array('d', bytes(8 * _N))
    state.velocity = array.array('d', bytes(8 * _N))
    state.effort = array.array('d', bytes(8 * _N))
    position = state.position
    publisher = role.node.create_publisher(JointState, _STATE_TOPIC, LOOP_PUB_QOS)
    total = warmup + round_trips
    sent = [0.0] * (total + 1)
    received = [0.0] * (total + 1)
    k = [0]

    def publish() -> None:
        state.header.stamp.nanosec = k[0]
        position[0] = float(k[0])
        sent[k[0]] = time.perf_counter()
        publisher.publish(state)

    def on_answer(msg: Float64MultiArray) -> None:
        if int(msg.data[0]) != k[0]:
            return                      # a repeated first state, answered twice
        received[k[0]] = time.perf_counter()
        k[0] += 1
        if k[0] < total:
            publish()

    subscription = role.subscribe(Float64MultiArray, _ANSWER_TOPIC, on_answer)
    try:
        deadline = time.monotonic() + _MATCH_TIMEOUT
        while not (publisher.get_subscription_count() and subscription.get_publisher_count()):
            if time.monotonic() > deadline:
                raise RuntimeError('the pong did not match within '
                                   f'{_MATCH_TIMEOUT:g} s')
            role.executor.spin_once(timeout_sec=0.01)
        while k[0] == 0:                # until the pong's writer has matched our reader
            publish()
            end = time.monotonic() + _RESEND
            while k[0] == 0 and time.monotonic() < end:
                role.spin_once(0.01, on_answer)
            if time.monotonic() > deadline:
                raise RuntimeError('no answer from the pong')
        last = time.monotonic()
        cpu = None
        while k[0] < total:
            if cpu is None and k[0] >= warmup:
                cpu = time.process_time()
            before = k[0]
            role.spin_once(1.0, on_answer)
            if k[0] != before:
                last = time.monotonic()
            elif not role.node.context.ok():
                raise RuntimeError('interrupted')
            elif time.monotonic() - last > _QUIET:
                raise RuntimeError(f'no answer to state {k[0]} within {_QUIET:g} s')
        cpu = time.process_time() - cpu
    finally:
        role.close()
    rtt = sorted(received[i] - sent[i] for i in range(warmup, total))
    wall = received[total - 1] - sent[warmup]
    return {'dispatch': dispatch, 'round_trips': round_trips, 'wall': wall,
            'rtt_median': rtt[len(rtt) // 2], 'rtt_p99': rtt[int(0.99 * (len(rtt) - 1))],
            'ping_cpu': cpu / round_trips}


def measure(round_trips: int = 5000, dispatch: str = 'executor', warmup: int = 500,
            timeout: float = 120.0) -> PingPongResult:
    """Run ping and pong as two processes; return the ping's figures (both are ended)."""
    isolate_dds(default_domain=os.getpid() % 101 + 1)
    script = [sys.executable, str(Path(__file__).resolve())]
    pong = subprocess.Popen([*script, 'pong', '--dispatch', dispatch,
                             '--round-trips', str(round_trips + warmup)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        ping = subprocess.run([*script, 'ping', '--dispatch', dispatch, '--round-trips',
                               str(round_trips), '--warmup', str(warmup)],
                              capture_output=True, text=True, timeout=timeout)
        if ping.returncode != 0:
            raise RuntimeError(f'ping failed ({ping.returncode}): {ping.stderr[-2000:]}')
        line = [x for x in ping.stdout.splitlines() if x.startswith('{')][-1]
        return PingPongResult(**json.loads(line))
    finally:
        if pong.poll() is None:
            pong.terminate()
            try:
                pong.wait(5.0)
            except subprocess.TimeoutExpired:
                pong.kill()
                pong.wait()


def main(argv: list[str] | None = None) -> int:
    """Run the ping-pong (both roles) and print its figures, or run one role."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0].strip())
    parser.add_argument('role', nargs='?', choices=('both', 'ping', 'pong'), default='both')
    parser.add_argument('--round-trips', type=int, default=5000)
    parser.add_argument('--warmup', type=int, default=500)
    parser.add_argument('--dispatch', choices=DISPATCH, default='executor')
    args = parser.parse_args(argv)
    isolate_dds(default_domain=os.getppid() % 101 + 1)
    if args.role == 'pong':
        run_pong(args.dispatch, args.round_trips)
        return 0
    if args.role == 'ping':
        print(json.dumps(run_ping(args.dispatch, args.round_trips, args.warmup)))
        return 0
    result = measure(args.round_trips, args.dispatch, args.warmup)
    print(f'ping-pong ({result.dispatch}): {result.rate:.0f} round trips/s, rtt median '
          f'{1e6 * result.rtt_median:.0f} us, p99 {1e6 * result.rtt_p99:.0f} us; ping process '
          f'CPU {1e6 * result.ping_cpu:.0f} us per round trip')
    return 0


if __name__ == '__main__':
    sys.exit(main())
