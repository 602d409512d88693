"""
Real-time scheduling of a whole process: SCHED_FIFO for every thread, as ros2_control does.

At 1 kHz on a shared machine the loop's worst steps are the ones where the plant or the
controller is not running when its message arrives. Under SCHED_FIFO a woken thread runs
at once, ahead of every normally scheduled process. All threads of the process get the
policy (the DDS receive threads deliver the messages; threads started later inherit it),
so that a polling thread that yields the core yields it to them. Linux grants it to root,
to CAP_SYS_NICE, or up to the RLIMIT_RTPRIO of the user (``ulimit -r``); otherwise the
process keeps normal scheduling and the caller is told why.
"""

from __future__ import annotations

import os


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
