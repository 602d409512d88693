"""
Benchmark 10: accepting a long `joint_trajectory`, in process and across the pipeline.

    python bench/bench_trajectory.py [--quick] [--repeats N] [--only a|b] [--points N ...]

a. In process, no DDS: each step a trajectory of N points takes on its way to the plan the
   controller samples, for N = 10^3, 10^4 (the default `max_trajectory_points`) and 10^5
   (refused by the planner: timed for the record): the planner's `plan_trajectory` (the
   points checked, the knot table, its motion checked against every limit), `plan_message`,
   the controller's `plan_table` (decode and knot table) and `check_plan`. The limit is
   rclpy's own decoding of the same JointTrajectory (`deserialize_message`), which the
   planner pays before any of its code runs. Also printed: the knot table's memory per knot
   (tracemalloc: kept, and the peak while it is built). The trajectory moves all ten joints
   from their upper limits down by 0.2 rad and back (a cosine), a point every millisecond,
   with positions, velocities and accelerations.
b. Over DDS: planner, controller and plant in lockstep processes, as `biped_launch` starts
   them. Once the sweep is over a probe publishes trajectories of 10^3 and 10^4 points (each
   once the one before has ended) and one of 10^5: the wall time from the publication to
   the planner's plan on `joint_reference` and to the controller's line taking it, the
   planner's CPU time meanwhile (the loop's two processes take the cores, so the planner's
   wall time is mostly waiting), and each process's peak RSS (VmHWM; VmRSS in brackets)
   before the first trajectory, after the longest accepted one and after the refused one.
"""

from __future__ import annotations

import argparse
import math
import tempfile
import threading
import time
import tracemalloc
from pathlib import Path

import numpy as np

import common
from bench_pipeline import NODES, _proc_cpu, _proc_memory, _Process, _wait_for, isolate_dds

from biped_control.config import default_config_path, load_config
from biped_control.control import check_plan
from biped_control.plan_requests import JointSpace, plan_trajectory
from biped_control.scenarios import paper_sweep
from biped_control.trajectory import KnotTable

POINTS = (1_000, 10_000, 100_000)
QUICK_POINTS = (1_000, 2_000)   # fewer points: a period too short for the speed limits
SPACING = 1e-3          # s between points
AMPLITUDE = 0.2         # rad, down from the upper limits and back
_MB = 2 ** 20


def trajectory_message(config, points: int, stamp_ns: int = 0):
    """Return a JointTrajectory of `points` points: each joint down from its upper limit, back."""
    from builtin_interfaces.msg import Duration, Time
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    upper = np.tile(config.robot.upper_limits, 2)
    period = points * SPACING
    omega = 2.0 * math.pi / period
    t = SPACING * np.arange(1, points + 1)
    phase = omega * t[:, None]
    q = upper - AMPLITUDE * (1.0 - np.cos(phase)) * np.ones_like(upper)
    qd = -AMPLITUDE * omega * np.sin(phase) * np.ones_like(upper)
    qdd = -AMPLITUDE * omega ** 2 * np.cos(phase) * np.ones_like(upper)
    msg = JointTrajectory(joint_names=list(config.robot.joint_names))
    msg.header.stamp = Time(sec=stamp_ns // 10 ** 9, nanosec=stamp_ns % 10 ** 9)
    for k in range(points):
        ns = round(t[k] * 1e9)
        msg.points.append(JointTrajectoryPoint(
            positions=q[k].tolist(), velocities=qd[k].tolist(), accelerations=qdd[k].tolist(),
            time_from_start=Duration(sec=ns // 10 ** 9, nanosec=ns % 10 ** 9)))
    return msg


def in_process(args: argparse.Namespace) -> None:
    """Benchmark a: the steps of accepting a trajectory, timed in this process."""
    from rclpy.serialization import deserialize_message, serialize_message
    from trajectory_msgs.msg import JointTrajectory

    from biped_control.ros.messages import plan_message, plan_table

    config = load_config()
    robot = config.robot
    space = JointSpace(tuple(robot.joint_names), np.tile(robot.lower_limits, 2),
                       np.tile(robot.upper_limits, 2), robot.joint_velocity_limit,
                       robot.joint_acceleration_limit)
    sweep = paper_sweep(robot, config.planner).to_knots()
    now = sweep.end_time + 1.0
    repeats = args.repeats or (1 if args.quick else 3)
    rows = []
    for points in args.points or (QUICK_POINTS if args.quick else POINTS):
        msg = trajectory_message(config, points)
        data = serialize_message(msg)
        table, _ = plan_trajectory(space, sweep, now, msg)
        plan = plan_message(table)
        steps = {
            'decode (rclpy)': lambda: deserialize_message(data, JointTrajectory),
            'plan_trajectory': lambda: plan_trajectory(space, sweep, now, msg),
            'plan_message': lambda: plan_message(table),
            'plan_table': lambda: plan_table(plan, len(robot.joint_names)),
            'check_plan': lambda: check_plan(table, robot),
        }
        times = {name: common.median(common.time_once(step) for _ in range(repeats))
                 for name, step in steps.items()}
        ours = sum(value for name, value in times.items() if name != 'decode (rclpy)')
        rows.append([f'{points:,}', *(f'{1e3 * times[name]:.1f}' for name in steps),
                     f'{1e3 * ours:.1f}', f'{ours / times["decode (rclpy)"]:.2f}'])
    print(f'\n## 10a. Accepting a trajectory in process (median of {repeats}, '
          f'{common.clock_name} time, ms)')
    common.print_table(['points', *steps, 'accept (sum but decode)', 'accept / decode'], rows)
    tracemalloc.start()
    knots = 10_000
    KnotTable(SPACING * np.arange(knots), np.zeros((knots, 10)), np.zeros((knots, 10)),
              np.zeros((knots, 10)))
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.reset_peak()
    kept = KnotTable(SPACING * np.arange(knots), np.zeros((knots, 10)), np.zeros((knots, 10)),
                     np.zeros((knots, 10)))
    current, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    print(f'knot table of {knots:,} knots ({kept.n_joints} joints): {current / knots:.0f} B per '
          f'knot kept, {peak / knots:.0f} B per knot at the peak of its construction')


class _Probe:
    """A probe node: publishes trajectories, notes when each plan and state arrives."""

    def __init__(self, node) -> None:
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        from biped_control.ros.interface import (
            GOAL_QOS, JOINT_REFERENCE, JOINT_STATES, JOINT_TRAJECTORY, PLAN_QOS, ns_from_time)

        self._ns_from_time = ns_from_time
        self.lock = threading.Lock()
        self.plans: list[tuple[float, int]] = []     # (wall arrival, knots)
        self.stamp = -1
        self.publisher = node.create_publisher(JointTrajectory, JOINT_TRAJECTORY, GOAL_QOS)
        node.create_subscription(Float64MultiArray, JOINT_REFERENCE, self._on_plan, PLAN_QOS)
        node.create_subscription(JointState, JOINT_STATES, self._on_state,
                                 QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT))

    def _on_plan(self, msg) -> None:
        with self.lock:
            self.plans.append((time.monotonic(), msg.layout.dim[0].size))

    def _on_state(self, msg) -> None:
        with self.lock:
            self.stamp = self._ns_from_time(msg.header.stamp)

    def wait(self, predicate, timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return
            time.sleep(0.005)
        raise RuntimeError(f'timed out after {timeout:g} s waiting for {what}')


def _rss(started: list[_Process]) -> dict[str, str]:
    """Return every process's peak RSS (VmHWM) and its RSS now (VmRSS), in MB."""
    figures = {}
    for process in started:
        now, peak = _proc_memory(process.proc.pid)
        figures[process.name] = f'{peak / _MB:.1f} ({now / _MB:.1f})'
    return figures


def _send(probe: _Probe, msg, points: int, started: list[_Process], accepted: bool,
          timeout: float) -> list[str]:
    """Publish `msg`; return [to the plan, to the controller's line] (or the refusal) [s]."""
    planner, controller = started[0], started[1]
    plans = len(probe.plans)
    before_planner, before_controller = len(planner.log()), len(controller.log())
    cpu = _proc_cpu(planner.proc.pid)
    sent = time.monotonic()
    probe.publisher.publish(msg)
    published = f'{time.monotonic() - sent:.2f}'
    if not accepted:
        _wait_for_new(planner, before_planner, 'refused joint_trajectory', timeout, started)
        return [published, f'refused after {time.monotonic() - sent:.2f}', '-',
                f'{_proc_cpu(planner.proc.pid) - cpu:.2f}']
    probe.wait(lambda: len(probe.plans) > plans, timeout, f'the plan of {points} points')
    to_plan = probe.plans[plans][0] - sent
    planner_cpu = _proc_cpu(planner.proc.pid) - cpu
    _wait_for_new(controller, before_controller, f'new plan received: {points + 1} knots',
                  timeout, started)
    return [published, f'{to_plan:.2f}', f'{time.monotonic() - sent:.2f}', f'{planner_cpu:.2f}']


def _wait_for_new(process: _Process, offset: int, text: str, timeout: float,
                  started: list[_Process]) -> None:
    """Wait for `text` in `process`'s output after `offset`; fail if a process died."""
    deadline = time.monotonic() + timeout
    while text not in process.log()[offset:]:
        dead = next((p for p in started if p.proc.poll() is not None), None)
        if dead is not None:
            raise RuntimeError(f'{dead.name} died (exit code {dead.proc.returncode})')
        if time.monotonic() > deadline:
            raise RuntimeError(f'{process.name}: {text!r} not seen within {timeout:g} s')
        time.sleep(0.01)


def over_dds(args: argparse.Namespace) -> None:
    """Benchmark b: the pipeline takes trajectories; time to the plan, peak RSS."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    isolate_dds()
    config = load_config()
    accepted = args.points or (QUICK_POINTS if args.quick else POINTS[:2])
    refused = None if args.quick or args.points else POINTS[2]
    messages = {points: trajectory_message(config, points) for points in accepted}
    if refused is not None:
        messages[refused] = trajectory_message(config, refused)
    ros_args = ['--ros-args', '--params-file', str(default_config_path())]
    started: list[_Process] = []
    rclpy.init()
    node = rclpy.create_node('bench_trajectory_probe')
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()
    rows, rss = [], {}
    try:
        with tempfile.TemporaryDirectory(prefix='bench_trajectory_') as tmp:
            try:
                probe = _Probe(node)
                for name, module in NODES:
                    started.append(_Process(name, module, ros_args, Path(tmp) / f'{name}.log'))
                _wait_for(started[2], 'starting at', 60.0, started)
                sweep_end = paper_sweep(config.robot, config.planner).end_time
                probe.wait(lambda: probe.stamp > (sweep_end + 0.5) * 1e9, 120.0,
                           'the end of the sweep')
                rss['before'] = _rss(started)
                for points in accepted:
                    figures = _send(probe, messages[points], points, started, True, 120.0)
                    rows.append([f'{points:,}', *figures])
                    end = probe.stamp + (points * SPACING + 0.2) * 1e9
                    probe.wait(lambda: probe.stamp > end, 300.0, 'the trajectory to end')
                rss[f'after {accepted[-1]:,} points'] = _rss(started)
                if refused is not None:
                    figures = _send(probe, messages[refused], refused, started, False, 120.0)
                    rows.append([f'{refused:,}', *figures])
                    rss[f'after {refused:,} points (refused)'] = _rss(started)
            finally:
                for process in reversed(started):
                    process.stop()
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print('\n## 10b. Accepting a trajectory across the pipeline (lockstep, wall s from the '
          'publication)')
    common.print_table(['points', "the probe's publish call", 'to the plan on joint_reference',
                        "to the controller's line", "the planner's CPU time"], rows)
    names = [name for name, _ in NODES]
    common.print_table(['peak RSS (RSS now) [MB]', *names],
                       [[when, *(figures[name] for name in names)]
                        for when, figures in rss.items()])


def main(argv: list[str] | None = None) -> int:
    """Run benchmark 10a and 10b (or the one of --only)."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--only', choices=('a', 'b'), default=None)
        parser.add_argument('--points', type=int, nargs='+', default=None,
                            help='trajectory lengths instead of the defaults (b: all accepted)')

    args = common.parse_args(__doc__.splitlines()[1].strip(), add, argv)
    common.print_header('Benchmark 10: accepting a long joint_trajectory', args)
    if args.only in (None, 'a'):
        in_process(args)
    if args.only in (None, 'b'):
        over_dds(args)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
