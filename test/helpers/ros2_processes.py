"""
Commands of the real ROS 2 tools (`ros2 run`, `ros2 launch`) as processes of a test.

`ros2 run` starts the executable as its child and counts on the terminal to deliver Ctrl-C
to both, so every command here gets a process group of its own and is stopped by SIGINT to
that group (SIGKILL to the group after a grace period), also when the test fails.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from pathlib import Path
from typing import Callable, Iterator

from helpers.ros_harness import LoggedProcess, stopped_at_exit


class CommandProcess(LoggedProcess):
    """One command in its own process group, its output captured to a file."""

    stop_grace = 10.0

    def __init__(self, argv: list[str], log_path: Path, env: dict[str, str]) -> None:
        """Start `argv` with environment `env`, stdout and stderr into `log_path`."""
        self.argv = argv
        super().__init__(argv, ' '.join(argv), log_path, env, stdin=subprocess.DEVNULL,
                         start_new_session=True)

    def _signal(self, sig: int) -> None:
        """Send `sig` to the process group."""
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, sig)

    def _kill(self) -> None:
        """SIGKILL the process group, whether or not its leader still runs."""
        # Children of `ros2 run` may outlive it: whatever is left of the group goes.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.proc.pid, signal.SIGKILL)


@contextlib.contextmanager
def commands(tmp_path: Path, env: dict[str, str]) -> Iterator[Callable[..., CommandProcess]]:
    """Yield `start(*argv)`; every started command is stopped when the context exits."""
    def create(index: int, *argv: str) -> CommandProcess:
        name = '_'.join(Path(arg).name for arg in argv[:3])
        return CommandProcess(list(argv), tmp_path / f'{index}-{name}.log', env)

    with stopped_at_exit(create) as start:
        yield start
