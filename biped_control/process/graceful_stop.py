"""
Ctrl-C and SIGTERM as a request to stop that a node can finish on, before its context ends.

rclpy's own signal handlers shut the context down the moment the signal arrives. After that a
publisher can no longer wait for its readers to acknowledge what it sent, so the last samples
of a run that a slower reliable reader (`bag_recorder` on a busy machine) had not yet
acknowledged, or that needed a repair, die with the process: a recorded run then ends a few
dozen steps early. `run_node` therefore initialises rclpy without its handlers and installs
these instead:

- the first SIGINT or SIGTERM only sets :data:`STOP`; the main thread's waits are bounded
  (the executor is spun with a timeout, the subscription pumps take with one), so the node
  sees it within a fraction of a second, stops its work, lets its publishers wait (bounded)
  for their acknowledgements, and only then is destroyed and the context shut down;
- a second SIGINT or SIGTERM ends the process (exit status 128 + signal number), as a
  second Ctrl-C does in `ros2 launch`, except in a process that must finish what it closes
  (the recorder: ``install(repeat_ends=False)``): `ros2 launch` without a terminal sends
  SIGINT to its children on top of the one the process group got, and a recorder that took
  the second as "exit now" left a bag without `metadata.yaml`; there only SIGKILL ends it
  before it has closed (it then loses its open chunk, see DESIGN.md "Stopping");
- SIGHUP (:data:`PARENT_DEATH_SIGNAL`, which `biped_launch` asks the kernel to send its
  children when it dies) requests the stop too, but never ends the process at once, however
  often it comes: the kernel sends the parent-death signal once for every thread of the dying
  parent (prctl's PR_SET_PDEATHSIG follows the thread that forked the child), and a recorder
  that took the second one as "exit now" lost its bag's metadata.

Python runs signal handlers in the main thread between bytecodes, so the handler itself does
nothing but set the flag, and a second signal takes effect once the main thread is back in
Python: at the latest when the flush's wait (FLUSH_TIMEOUT) ends. The flag is a plain
attribute, not a `threading.Event`: a handler runs on top of whatever the main thread was
doing, including the previous handler, and `Event.set` takes a non-reentrant lock, so a
second SIGHUP arriving inside the first handler's `set` (a launcher's threads dying one after
another) deadlocked the process for good.
"""

from __future__ import annotations

import os
import signal
from types import FrameType
from typing import Any

#: The signal a launched node gets when its launcher dies: a request to stop, never repeated.
PARENT_DEATH_SIGNAL = signal.SIGHUP
_SIGNALS = (signal.SIGINT, signal.SIGTERM, PARENT_DEATH_SIGNAL)


class StopRequest:
    """The process-wide stop request, set by the first SIGINT, SIGTERM or SIGHUP once installed."""

    def __init__(self) -> None:
        """Create the request, not yet installed (the signals keep their handlers)."""
        self._set = False
        self._repeat_ends = True
        self._previous: dict[int, Any] = {}

    def install(self, repeat_ends: bool = True) -> None:
        """
        Take SIGINT, SIGTERM and SIGHUP in this process (call from the main thread).

        `repeat_ends`: a second SIGINT or SIGTERM ends the process at once (False: every
        one after the first is the same request again).
        """
        self._set = False
        self._repeat_ends = repeat_ends
        for signum in _SIGNALS:
            self._previous[signum] = signal.signal(signum, self._on_signal)

    def uninstall(self) -> None:
        """Give the signals back the handlers they had before :meth:`install`."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)
        self._previous.clear()

    def is_set(self) -> bool:
        """Return True once a stop was requested."""
        return self._set

    def _on_signal(self, signum: int, _frame: FrameType | None) -> None:
        # No lock here (see the module docstring): one assignment, or the exit.
        if self._set and self._repeat_ends and signum != PARENT_DEATH_SIGNAL:
            os._exit(128 + signum)
        self._set = True


#: The stop request of this process (installed by `run_node`).
STOP = StopRequest()
