"""
Helpers for tests that run the pipeline's nodes as real processes over Fast DDS.

Every process started here is ended when its context exits, also when the test fails:
SIGINT first (a clean ROS shutdown), SIGKILL after a grace period. Processes inherit the
test run's `ROS_DOMAIN_ID` and `ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST` (conftest.py).
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Iterator, TypeVar

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from helpers import REPO


class LoggedProcess:
    """A process whose stdout and stderr go to a file that the test reads."""

    #: Seconds :meth:`stop` waits after its signal before it kills what is left.
    stop_grace = 8.0

    def __init__(self, argv: list[str], name: str, log_path: Path, env: dict[str, str],
                 **popen: object) -> None:
        """Start `argv` with environment `env`, output into `log_path`; `name` for errors."""
        self.name = name
        self.log_path = log_path
        self._log = open(log_path, 'wb')
        self.proc = subprocess.Popen(argv, stdout=self._log, stderr=subprocess.STDOUT,
                                     env=env, **popen)

    def log(self) -> str:
        """Everything the process printed so far."""
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors='replace')

    def wait_for_log(self, text: str, timeout: float = 20.0) -> str:
        """Wait until `text` appears in the output; fail with the output if it does not."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            out = self.log()
            if text in out:
                return out
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        raise AssertionError(f'{self.name}: {text!r} not seen within {timeout} s '
                             f'(exit code {self.proc.poll()}); output:\n{self.log()}')

    def stop(self, sig: int = signal.SIGINT, grace: float | None = None) -> int:
        """
        Signal the process, wait up to `grace` s, then kill what is left; return its exit code.

        `grace` defaults to :attr:`stop_grace`.
        """
        if self.proc.poll() is None:
            self._signal(sig)
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(self.stop_grace if grace is None else grace)
        self._kill()
        self.proc.wait()
        self._log.close()
        return self.proc.returncode

    def _signal(self, sig: int) -> None:
        """Send `sig` to the process."""
        self.proc.send_signal(sig)

    def _kill(self) -> None:
        """SIGKILL the process if it still runs."""
        if self.proc.poll() is None:
            self.proc.kill()


class NodeProcess(LoggedProcess):
    """A node or tool started with `python -m module`, its output captured to a file."""

    def __init__(self, module: str, args: list[str], log_path: Path,
                 env: dict[str, str] | None = None) -> None:
        """Start `python -m module args...`, stdout and stderr into `log_path`."""
        self.module = module
        super().__init__([sys.executable, '-u', '-m', module, *args], module, log_path,
                         {**os.environ, **(env or {})}, cwd=REPO)


Process = TypeVar('Process', bound=LoggedProcess)
T = TypeVar('T')


@contextlib.contextmanager
def stopped_at_exit(create: Callable[..., Process]) -> Iterator[Callable[..., Process]]:
    """
    Yield `start(*args, **kwargs)`, which returns ``create(index, *args, **kwargs)``.

    `index` counts the processes started before (for log names of their own). Every started
    process is stopped, the last one first, when the context exits, also when the test fails.
    """
    started: list[Process] = []

    def start(*args: Any, **kwargs: Any) -> Process:
        process = create(len(started), *args, **kwargs)
        started.append(process)
        return process

    try:
        yield start
    finally:
        for process in reversed(started):
            process.stop()


@contextlib.contextmanager
def processes(tmp_path: Path) -> Iterator[Callable[..., NodeProcess]]:
    """Yield `start(module, *args, env=None)`; every started process is stopped at exit."""
    def create(index: int, module: str, *args: str,
               env: dict[str, str] | None = None) -> NodeProcess:
        name = module.rsplit('.', 1)[-1]
        return NodeProcess(module, list(args), tmp_path / f'{name}-{index}.log', env)

    with stopped_at_exit(create) as start:
        yield start


@contextlib.contextmanager
def probe_node(name: str = 'test_probe', parameter_overrides: list | None = None
               ) -> Iterator[Node]:
    """Run an rclpy node of the test process on its own context, spun in a background thread."""
    context = Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context, parameter_overrides=parameter_overrides)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)

    thread = threading.Thread(target=spin, daemon=True)
    thread.start()
    try:
        yield node
    finally:
        # The spinning thread ends before the executor and the node go: Jazzy's
        # Executor.shutdown destroys its guard condition while a spinning thread may still
        # trigger it (InvalidHandle in that thread), and a node destroyed under a waiting
        # executor makes the thread raise.
        stop.set()
        thread.join(5.0)
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def on_executor(node: Node, call: Callable[[], T], timeout: float = 30.0) -> T:
    """
    Run `call` on the thread that spins `node` (a :func:`probe_node`) and return its result.

    Jazzy's rclpy ActionClient files a request's future only after the request is sent,
    without a lock: sent from the test's thread while the executor spins, the answer can be
    taken in between, dropped as "unexpected", and the future never completes (seen under
    load). On the executor's own thread the request is filed before anything is taken.
    """
    task = node.executor.create_task(call)
    wait_until(task.done, timeout, f'{getattr(call, "__name__", "a call")} on the executor')
    return task.result()


def wait_until(predicate: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll `predicate` every 10 ms; fail naming `what` when it stays false for `timeout` s."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.01)
    raise AssertionError(f'timed out after {timeout} s waiting for {what}')
