"""
Real-time scheduling: SCHED_FIFO for every thread of a process, a CPU wake-up latency bound.

At 1 kHz on a shared machine the loop's worst steps are the ones where the plant or the
controller is not running when its message arrives. Under SCHED_FIFO a woken thread runs
at once, ahead of every normally scheduled process. All threads of the process get the
policy (the DDS receive threads deliver the messages; threads started later inherit it),
so that a polling thread that yields the core yields it to them. Linux grants it to root,
to CAP_SYS_NICE, or up to the RLIMIT_RTPRIO of the user (``ulimit -r``); otherwise the
process keeps normal scheduling and the caller is told why.

The second knob is the machine's idle behaviour. A process that sleeps between two 1 kHz
steps wakes on a CPU that idled: on a virtual machine the idle vCPU was handed back to the
host, and the process finds its caches cold, so its step takes several times longer
(bench/RESULTS.md, benchmark 4). A PM QoS request for a CPU wake-up latency (the kernel's
``/dev/cpu_dma_latency``, which cyclictest and real-time setups hold at 0) keeps idle CPUs
in shallow states: under KVM's haltpoll idle driver they poll instead of halting, and the
caches stay warm. It costs power (idle CPUs spin, for every process of the machine) while it
is held, and it is held as long as the file is open: until :meth:`CpuLatencyRequest.close`,
or the end of the process, however it ends.

:func:`use_realtime_priority` and :func:`use_cpu_latency` apply them for a node and log the
outcome; they take anything with rclpy's `get_logger()`, so this module needs no rclpy.
"""

from __future__ import annotations

import os
import struct
from typing import Any

#: The kernel's PM QoS interface for the CPU wake-up latency of the whole machine [us].
CPU_LATENCY_DEVICE = '/dev/cpu_dma_latency'


def use_fifo_priority(priority: int) -> str | None:
    """
    Put every thread of this process under SCHED_FIFO at `priority` (1-98).

    Returns None on success, or the reason it could not be done (nothing is changed then:
    threads already switched before the failure get their previous policy back).
    """
    if not 1 <= priority <= 98:
        raise ValueError(f'priority must be 1..98, got {priority}')
    switched: list[tuple[int, int, os.sched_param]] = []
    for tid in (int(name) for name in os.listdir('/proc/self/task')):
        try:
            previous = (tid, os.sched_getscheduler(tid), os.sched_getparam(tid))
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except ProcessLookupError:
            continue            # the thread ended meanwhile
        except PermissionError as err:
            for done, policy, param in switched:
                try:
                    os.sched_setscheduler(done, policy, param)
                except ProcessLookupError:
                    pass
            return (f'SCHED_FIFO priority {priority} not permitted ({err.strerror}); needs '
                    'root, CAP_SYS_NICE or an rtprio limit (ulimit -r)')
        switched.append(previous)
    return None


class CpuLatencyRequest:
    """A PM QoS request bounding every CPU's wake-up latency, held until :meth:`close`."""

    def __init__(self, microseconds: int, device: str = CPU_LATENCY_DEVICE) -> None:
        """
        Ask that no CPU take longer than `microseconds` to wake from idle.

        Raises OSError where the request is not permitted (the device is root's) or not
        supported, ValueError for a negative bound.
        """
        if microseconds < 0:
            raise ValueError(f'the latency bound must be >= 0 us, got {microseconds}')
        self.microseconds = microseconds
        self._fd: int | None = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        try:
            os.write(self._fd, struct.pack('=i', microseconds))
        except OSError:
            self.close()
            raise

    def close(self) -> None:
        """Withdraw the request (idempotent)."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


def current_cpu_latency(device: str = CPU_LATENCY_DEVICE) -> int:
    """Return the machine's effective CPU wake-up latency bound [us] (needs read access)."""
    fd = os.open(device, os.O_RDONLY | os.O_CLOEXEC)
    try:
        return struct.unpack('=i', os.read(fd, 4))[0]
    finally:
        os.close(fd)


def use_cpu_latency(node: Any, microseconds: int) -> CpuLatencyRequest | None:
    """Hold a CPU wake-up latency request for `node`; log the outcome, None if refused."""
    try:
        request = CpuLatencyRequest(microseconds)
    except OSError as err:
        node.get_logger().warning(
            f'cannot request a CPU wake-up latency of {microseconds} us ({CPU_LATENCY_DEVICE}: '
            f'{err.strerror}; needs root): CPUs idle as usual')
        return None
    node.get_logger().info(f'CPU wake-up latency bounded to {microseconds} us while this node '
                           f'runs ({CPU_LATENCY_DEVICE})')
    return request


def use_realtime_priority(node: Any, priority: int) -> bool:
    """Run `node`'s process under SCHED_FIFO at `priority`; log the outcome, True if done."""
    error = use_fifo_priority(priority)
    if error is None:
        node.get_logger().info(f'realtime scheduling: SCHED_FIFO priority {priority}')
    else:
        node.get_logger().warning(f'{error}: normal scheduling')
    return error is None
