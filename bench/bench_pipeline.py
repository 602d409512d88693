"""
Benchmarks 2 and 7: the lockstep pipeline across processes, and its growth with sim time.

    python bench/bench_pipeline.py [--quick] [--repeats N] [--only 2|7]

2. The three nodes (`trajectory_planner`, `computed_torque_controller`, `mujoco_plant`) in
   processes of their own, started as `biped_launch` starts them, on the paper's sweep (5 s
   of sim time): steps/s of the loop (the plant's own count and wall time from its first to
   its last step), without and with `bag_recorder` recording every pipeline topic. The limit
   is a bare rclpy ping-pong (:mod:`pingpong`) of the same message types and QoS between two
   processes, a callback per message on rclpy's SingleThreadedExecutor; it alternates with
   the pipeline in every repeat, and the ratio is the median of the per-repeat ratios. Also
   printed: the ping-pong with the pipeline's own dispatch (direct takes with polling, the
   transport's limit), the wall time of the 5 s sweep, the CPU time each process spends per
   step, and what the recorder wrote (messages, stamp gaps, losses). Goals: >= 3000 steps/s
   and >= 0.8 of the ping-pong; recorded, >= 1500 steps/s and nothing dropped. The pipeline
   also runs with ``publish_tf: false`` (no live /tf): the ratio of the rates is what the
   plant's /tf costs the loop.
7. Lockstep runs of 1, 5 and 25 s of sim time (the sweep, then its final hold): the loop's
   wall time and each node's peak RSS against the sim duration, with a least-squares line:
   its slope (wall s per sim s; MB per sim s) and the largest relative deviation of a run
   from the line. Linear means the deviation is small and the memory slope ~0.

The module also holds :func:`run_pipeline`, the launcher that benchmarks 3 and 6 use: every
process it starts is ended (SIGINT, then SIGKILL), also on failure; DDS stays on this machine
(``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``, a ``ROS_DOMAIN_ID`` of the run's own unless set).
"""

from __future__ import annotations

import argparse
import os
import re
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import common
import pingpong

from biped_control.config import default_config_path

NODES = (
    ('trajectory_planner', 'biped_control.ros.planner_node'),
    ('computed_torque_controller', 'biped_control.ros.controller_node'),
    ('mujoco_plant', 'biped_sim.plant_node'),
)
RECORDER = ('bag_recorder', 'biped_control.cli.bag_recorder')
SWEEP = 5.0                  # s of sim time: the paper's sweep
GOAL_RATE = 3000.0           # steps/s, unrecorded
GOAL_RATIO = 0.8             # of the executor ping-pong
GOAL_RECORDED_RATE = 1500.0  # steps/s, recorded
GROWTH_DURATIONS = (1.0, 5.0, 25.0)       # s of sim time
QUICK_GROWTH_DURATIONS = (0.25, 0.5)      # s of sim time
_END = re.compile(r'end_time reached at t = [\d.]+ s: real-time factor ([\d.]+) \(sim ([\d.]+) s '
                  r'in wall ([\d.]+) s, (\d+) steps\)')
_CALLBACK = re.compile(r'callback mean ([\d.]+) us')
_STOP_GRACE = 8.0            # s, SIGINT -> SIGKILL
_TICK = os.sysconf('SC_CLK_TCK')


def isolate_dds() -> None:
    """Keep DDS on this machine and in a domain of this run's own (values already set win)."""
    pingpong.isolate_dds(default_domain=os.getpid() % 101 + 1)


@dataclass
class NodeFigures:
    """What one process of a run cost."""

    name: str
    loop_cpu: float = 0.0     # s of CPU time (all threads) from the first to the last step
    peak_rss: int = 0         # bytes, VmHWM at the end of the run
    rss: list[tuple[float, int]] = field(default_factory=list)  # (wall s, VmRSS bytes)


@dataclass
class PipelineRun:
    """Figures of one run of the pipeline."""

    steps: int
    loop_wall: float          # s, the plant's wall time from its first to its last step
    rtf: float
    total_wall: float         # s, from the first process started to the last one ended
    loop_start: float         # s after the first process started: the plant's first step
    nodes: dict[str, NodeFigures]
    callback_mean: float | None   # us, the controller's control step
    recorder_lines: list[str]
    logs: dict[str, str]

    @property
    def rate(self) -> float:
        """Steps per second of the loop."""
        return self.steps / self.loop_wall

    def recorder_counts(self) -> dict[str, int]:
        """Messages written per topic, from the recorder's summary."""
        counts = {}
        for line in self.recorder_lines:
            match = re.search(r'(/\S+) \(\S+\): (\d+) messages', line)
            if match:
                counts[match.group(1)] = int(match.group(2))
        return counts

    def recorder_dropped(self, lockstep: bool = True) -> str:
        """
        '' if the recorder reports nothing dropped, else what it reports.

        Lockstep: every state must be answered, so the controller's topics must hold a
        message per step too (in realtime the controller skips stale states by design).
        """
        problems = []
        for line in self.recorder_lines:
            if re.search(r'\b[1-9]\d* stamp gaps|reported lost|\(received \d+\)', line):
                problems.append(line.strip())
        gaps = [line for line in self.recorder_lines if line.strip().startswith('gaps:')]
        if not gaps:
            problems.append('no summary')
        elif gaps[-1].split(':')[1].strip() != '0':
            problems.append(gaps[-1].strip())
        counts = self.recorder_counts()
        states = counts.get('/joint_states', 0)
        if states < self.steps + 1:
            problems.append(f'/joint_states: {states} of {self.steps + 1} states')
        for topic in ('/desired_joint_states', '/torque_terms', '/effort_commands'):
            if lockstep and counts.get(topic, 0) < self.steps:
                problems.append(f'{topic}: {counts.get(topic, 0)} messages')
        return '; '.join(problems)


def _proc_cpu(pid: int) -> float:
    """CPU time [s] of process `pid`, all threads (utime + stime)."""
    with open(f'/proc/{pid}/stat') as stat:
        fields = stat.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def _proc_memory(pid: int) -> tuple[int, int]:
    """(VmRSS, VmHWM) [bytes] of process `pid`."""
    values = {}
    with open(f'/proc/{pid}/status') as status:
        for line in status:
            if line.startswith(('VmRSS:', 'VmHWM:')):
                name, value = line.split(':')
                values[name] = int(value.split()[0]) * 1024
    return values.get('VmRSS', 0), values.get('VmHWM', 0)


class _Process:
    """A node started with `python -u -m module`, its output in a file."""

    def __init__(self, name: str, module: str, args: list[str], log: Path) -> None:
        self.name = name
        self.log_path = log
        self._log = open(log, 'wb')
        self.proc = subprocess.Popen([sys.executable, '-u', '-m', module, *args],
                                     stdout=self._log, stderr=subprocess.STDOUT,
                                     cwd=common.REPO)

    def log(self) -> str:
        self._log.flush()
        return self.log_path.read_text(errors='replace')

    def stop(self, grace: float = _STOP_GRACE) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(grace)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


def _wait_for(process: _Process, text: str, timeout: float, others: list[_Process]) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        out = process.log()
        if text in out:
            return out
        dead = next((p for p in others if p.proc.poll() is not None), None)
        if dead is not None:
            raise RuntimeError(f'{dead.name} died (exit code {dead.proc.returncode}):\n'
                               f'{dead.log()[-2000:]}')
        time.sleep(0.01)
    raise RuntimeError(f'{process.name}: {text!r} not seen within {timeout:g} s:\n'
                       f'{process.log()[-2000:]}')


def run_pipeline(duration: float, *, record: Path | None = None,
                 params: tuple[str, ...] = (), rss_period: float | None = None,
                 timeout: float | None = None) -> PipelineRun:
    """
    Run planner, controller and plant (and the recorder into `record`) for `duration` s sim.

    The processes are started as `biped_launch` starts them (recorder first and ready, then
    planner, controller, plant, with the package's parameter file, ``-p end_time:=duration``
    and `params`), and stopped when the plant reports ``end_time reached`` (nodes in reverse
    order, the recorder 0.5 s later). With `rss_period`, each process's RSS is sampled that
    often.
    """
    isolate_dds()
    ros_args = ['--ros-args', '--params-file', str(default_config_path()),
                '-p', f'end_time:={duration!r}']
    for param in params:
        ros_args += ['-p', param]
    timeout = timeout if timeout is not None else 60.0 + 4.0 * duration
    started: list[_Process] = []
    sampler_stop = threading.Event()
    figures: dict[str, NodeFigures] = {}
    begin = time.monotonic()
    with tempfile.TemporaryDirectory(prefix='bench_pipeline_') as tmp:
        try:
            if record is not None:
                recorder = _Process(RECORDER[0], RECORDER[1], ['-o', str(record)],
                                    Path(tmp) / 'bag_recorder.log')
                started.append(recorder)
                _wait_for(recorder, 'recording', 30.0, started)
            for name, module in NODES:
                started.append(_Process(name, module, ros_args, Path(tmp) / f'{name}.log'))
            plant = started[-1]
            figures = {p.name: NodeFigures(p.name) for p in started}

            def sample() -> None:
                while not sampler_stop.wait(rss_period):
                    now = time.monotonic() - begin
                    for process in started:
                        try:
                            figures[process.name].rss.append(
                                (now, _proc_memory(process.proc.pid)[0]))
                        except OSError:
                            pass
            if rss_period:
                threading.Thread(target=sample, daemon=True).start()
            _wait_for(plant, 'starting at', 60.0, started)
            loop_start = time.monotonic() - begin
            cpu0 = {p.name: _proc_cpu(p.proc.pid) for p in started}
            out = _wait_for(plant, 'end_time reached', timeout, started)
            for process in started:
                figures[process.name].loop_cpu = _proc_cpu(process.proc.pid) - cpu0[process.name]
                figures[process.name].peak_rss = _proc_memory(process.proc.pid)[1]
        finally:
            sampler_stop.set()
            nodes = [p for p in started if p.name != RECORDER[0]]
            for process in reversed(nodes):
                process.stop()
            if len(nodes) != len(started):
                time.sleep(0.5)
                started[0].stop(grace=15.0)
        total_wall = time.monotonic() - begin
        logs = {p.name: p.log_path.read_text(errors='replace') for p in started}
    match = _END.search(out)
    if match is None:
        raise RuntimeError(f'no end_time line in the plant log:\n{out[-2000:]}')
    callback = _CALLBACK.search(logs.get(NODES[1][0], ''))
    recorder_lines = [line.split(']: ', 1)[-1] for line in logs.get(RECORDER[0], '').splitlines()
                      if 'bag_recorder' in line and ('messages' in line or 'gaps:' in line)]
    return PipelineRun(steps=int(match.group(4)), loop_wall=float(match.group(3)),
                       rtf=float(match.group(1)), total_wall=total_wall,
                       loop_start=loop_start, nodes=figures,
                       callback_mean=float(callback.group(1)) if callback else None,
                       recorder_lines=recorder_lines, logs=logs)


def _cpu_line(run: PipelineRun) -> str:
    parts = [f'{name.split("_")[-1] if name != RECORDER[0] else "recorder"} '
             f'{1e6 * node.loop_cpu / run.steps:.0f}' for name, node in run.nodes.items()]
    return 'CPU per step [us]: ' + ', '.join(parts)


# -- benchmark 2 ---------------------------------------------------------------------------
def benchmark_2(args: argparse.Namespace) -> None:
    """Lockstep steps/s against the ping-pong, unrecorded and recorded."""
    duration = 0.5 if args.quick else SWEEP
    round_trips = 500 if args.quick else 5000
    repeats = args.repeats or (1 if args.quick else 3)
    print(f'\n## 2. Lockstep pipeline, {duration:g} s of sim time (paper sweep), three '
          f'processes; ping-pong of {round_trips} round trips; {repeats} interleaved repeats')
    runs: dict[str, list] = {'pipeline': [], 'no_tf': [], 'recorded': [], 'pingpong': [],
                             'pump': []}
    bags = tempfile.TemporaryDirectory(prefix='bench_bags_')

    def pipeline() -> float:
        run = run_pipeline(duration)
        runs['pipeline'].append(run)
        return run.rate

    def no_tf() -> float:
        run = run_pipeline(duration, params=('publish_tf:=false',))
        runs['no_tf'].append(run)
        return run.rate

    def recorded() -> float:
        run = run_pipeline(duration, record=Path(bags.name) / f'bag{len(runs["recorded"])}')
        runs['recorded'].append(run)
        return run.rate

    def ping() -> float:
        result = pingpong.measure(round_trips, 'executor', warmup=round_trips // 10)
        runs['pingpong'].append(result)
        return result.rate

    def pump() -> float:
        result = pingpong.measure(round_trips, 'poll', warmup=round_trips // 10)
        runs['pump'].append(result)
        return result.rate

    with bags:
        rates = common.interleave({'pingpong': ping, 'pipeline': pipeline, 'no_tf': no_tf,
                                   'recorded': recorded, 'pump': pump}, repeats, warmup=0)
    rows = []
    for name, label in (('pingpong', 'ping-pong, executor (the limit)'),
                        ('pump', 'ping-pong, direct takes + polling'),
                        ('pipeline', 'pipeline'), ('no_tf', 'pipeline, publish_tf: false'),
                        ('recorded', 'pipeline + bag_recorder')):
        rows.append([label, f'{common.median(rates[name]):.0f}', common.spread(rates[name])])
    common.print_table(['case', 'median [steps/s]', 'range'], rows)
    for result in runs['pingpong'][-1:] + runs['pump'][-1:]:
        print(f'ping-pong ({result.dispatch}): rtt median {1e6 * result.rtt_median:.0f} us, '
              f'p99 {1e6 * result.rtt_p99:.0f} us, ping process CPU '
              f'{1e6 * result.ping_cpu:.0f} us per round trip')
    for name in ('pipeline', 'no_tf', 'recorded'):
        run = runs[name][-1]
        print(f'{name} (last repeat): {run.steps} steps in {run.loop_wall:.3f} s '
              f'(real-time factor {run.rtf:.2f}), {run.total_wall:.1f} s with start-up and '
              f'stop; controller step {run.callback_mean} us; {_cpu_line(run)}')
    sweep_wall = common.median([r.loop_wall for r in runs['pipeline']])
    print(f'wall time of the {duration:g} s sweep in lockstep (loop): {sweep_wall:.2f} s; '
          f'(median over repeats)')
    common.goal_line('lockstep rate', common.median(rates['pipeline']), GOAL_RATE, 'steps/s',
                     higher_is_better=True)
    common.ratio_line('pipeline / ping-pong (executor)', common.median(
        common.paired_ratios(rates['pipeline'], rates['pingpong'])), goal=GOAL_RATIO)
    common.ratio_line('pipeline / ping-pong (direct takes + polling)', common.median(
        common.paired_ratios(rates['pipeline'], rates['pump'])))
    common.ratio_line('pipeline / pipeline without live /tf', common.median(
        common.paired_ratios(rates['pipeline'], rates['no_tf'])))
    common.goal_line('recorded lockstep rate', common.median(rates['recorded']),
                     GOAL_RECORDED_RATE, 'steps/s', higher_is_better=True)
    common.ratio_line('recorded / ping-pong (executor)', common.median(
        common.paired_ratios(rates['recorded'], rates['pingpong'])))
    dropped = [run.recorder_dropped() for run in runs['recorded']]
    for line in runs['recorded'][-1].recorder_lines:
        print(f'recorder: {line.strip()}')
    print(f"recorded: nothing dropped: {'met' if not any(dropped) else 'MISSED'}"
          + ''.join(f'; {d}' for d in dropped if d))
    sys.stdout.flush()


# -- benchmark 7 ---------------------------------------------------------------------------
def _fit(xs: list[float], ys: list[float]) -> tuple[float, float, float]:
    """Least-squares line y = a + b x: (a, b, largest |y - line| / line over the points)."""
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx if sxx else 0.0
    a = my - b * mx
    deviation = max(abs(y - (a + b * x)) / abs(a + b * x) for x, y in zip(xs, ys))
    return a, b, deviation


def benchmark_7(args: argparse.Namespace) -> None:
    """Wall time and memory of lockstep runs against their sim duration."""
    durations = QUICK_GROWTH_DURATIONS if args.quick else GROWTH_DURATIONS
    print(f'\n## 7. Growth: lockstep runs of {", ".join(f"{d:g}" for d in durations)} s '
          'of sim time (unrecorded)')
    runs = [run_pipeline(d) for d in durations]
    names = list(runs[0].nodes)
    rows = []
    for d, run in zip(durations, runs):
        rows.append([f'{d:g}', str(run.steps), f'{run.loop_wall:.3f}', f'{run.rate:.0f}',
                     f'{run.total_wall:.1f}',
                     *(f'{run.nodes[n].peak_rss / 2**20:.1f}' for n in names)])
    common.print_table(['sim [s]', 'steps', 'loop wall [s]', 'steps/s', 'total wall [s]',
                        *(f'{n} peak RSS [MB]' for n in names)], rows)
    a, b, deviation = _fit(list(durations), [r.loop_wall for r in runs])
    steps_per_s = runs[-1].steps / durations[-1]
    print(f'loop wall = {a:.3f} s + {b:.4f} s per sim s (that is {steps_per_s / b:.0f} steps/s '
          f'at the margin); largest deviation from the line {100 * deviation:.1f} %')
    for n in names:
        a, b, deviation = _fit(list(durations), [r.nodes[n].peak_rss / 2**20 for r in runs])
        print(f'{n} peak RSS = {a:.1f} MB + {b:.3f} MB per sim s; largest deviation '
              f'{100 * deviation:.1f} %')
    sys.stdout.flush()


def main(argv: list[str] | None = None) -> int:
    """Run benchmarks 2 and 7 (or one of them) and print their figures."""
    def add(parser: argparse.ArgumentParser) -> None:
        parser.add_argument('--only', choices=('2', '7'), default=None,
                            help='run only this benchmark')
    args = common.parse_args(__doc__.split('\n\n')[0].strip(), add, argv)
    isolate_dds()
    common.print_header('Benchmarks 2 and 7: the lockstep pipeline across processes', args)
    print(f"dds: ROS_DOMAIN_ID={os.environ['ROS_DOMAIN_ID']}, ROS_AUTOMATIC_DISCOVERY_RANGE="
          f"{os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE']}")
    if args.only in (None, '2'):
        benchmark_2(args)
    if args.only in (None, '7'):
        benchmark_7(args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
