"""
One way to throttle repeated log lines in the nodes: per reason, on the wall clock.

rclpy's ``throttle_duration_sec`` keys its throttle by the call site, so one site that logs
several reasons (a refused message: wrong length, NaN, unknown names) lets the first reason
hide the others for the whole period; it also inspects the caller's frame on every call.
:class:`LogThrottle` keys by the reason instead (by default the text itself). Free of rclpy:
it wraps anything with a logger's ``info``, ``warning`` and ``error`` methods.
"""

from __future__ import annotations

import time
from typing import Any, Callable

#: Distinct reasons remembered; past that the memory starts afresh (a burst of new texts
#: then gets each logged once more, never lost).
MAX_KEYS = 64


class LogThrottle:
    """Log each reason at most once per `period` [s] (wall) through `logger`."""

    def __init__(self, logger: Any, period: float,
                 clock: Callable[[], float] = time.monotonic) -> None:
        """Throttle `logger`'s lines per reason over `period` [s] of `clock`."""
        self._logger, self._period, self._clock = logger, period, clock
        self._next: dict[str, float] = {}

    def due(self, key: str) -> bool:
        """Return True if `key` was not logged within the last period, and mark it logged."""
        now = self._clock()
        if now < self._next.get(key, -float('inf')):
            return False
        if len(self._next) >= MAX_KEYS:
            self._next.clear()
        self._next[key] = now + self._period
        return True

    def info(self, text: str, key: str | None = None) -> None:
        """Log `text` at info level unless its reason (`key`, default the text) is throttled."""
        if self.due(text if key is None else key):
            self._logger.info(text)

    def warning(self, text: str, key: str | None = None) -> None:
        """Log `text` as a warning unless its reason (`key`, default the text) is throttled."""
        if self.due(text if key is None else key):
            self._logger.warning(text)

    def error(self, text: str, key: str | None = None) -> None:
        """Log `text` as an error unless its reason (`key`, default the text) is throttled."""
        if self.due(text if key is None else key):
            self._logger.error(text)
