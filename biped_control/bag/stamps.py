"""
Header stamps read from serialized messages, and the gaps in a stream of them.

The recorder subscribes raw (CDR bytes, never decoded), yet must notice a dropped
`joint_states` message: :func:`header_stamp_ns` reads the stamp straight from the bytes and
:class:`StampGaps` counts the steps between stamps that are too long. Pure: no rclpy.
"""

from __future__ import annotations

import struct
from collections import Counter

_NS_PER_S = 1_000_000_000
_STAMP_LE = struct.Struct('<iI')
_STAMP_BE = struct.Struct('>iI')


def header_stamp_ns(data: bytes | memoryview) -> int | None:
    """
    Read the header stamp [ns] of a serialized message that starts with a std_msgs/Header.

    CDR layout: a 4-byte encapsulation header (byte 1: 0 big-endian, 1 little-endian), then
    int32 sec, uint32 nanosec. None if `data` is too short.
    """
    if len(data) < 12:
        return None
    layout = _STAMP_BE if data[1] == 0 else _STAMP_LE
    sec, nanosec = layout.unpack_from(data, 4)
    return sec * _NS_PER_S + nanosec


class StampGaps:
    """
    Counts gaps in a stream of stamps [ns]: a step longer than 1.5x the typical one.

    The typical step is the smallest positive step seen so far. A gap found before a smaller
    step showed up is counted too (the counts are kept per step size and evaluated on read).
    Steps <= 0 (duplicate stamps, a plant reset) are no gaps; they are counted as `resets`.
    """

    _MAX_STEP_SIZES = 4096

    def __init__(self) -> None:
        self._steps: Counter[int] = Counter()
        self._last: int | None = None
        self.min_step: int | None = None
        self.resets = 0

    def add(self, stamp: int) -> int | None:
        """Take the next stamp; return the step [ns] if it is a gap now, else None."""
        last, self._last = self._last, stamp
        if last is None:
            return None
        step = stamp - last
        if step <= 0:
            self.resets += 1
            return None
        self._steps[step] += 1
        if self.min_step is None or step < self.min_step:
            self.min_step = step
        if len(self._steps) > self._MAX_STEP_SIZES:
            self._prune()
        return step if self._is_gap(step) else None

    def _is_gap(self, step: int) -> bool:
        return self.min_step is not None and 2 * step > 3 * self.min_step

    def _prune(self) -> None:
        # Keep memory bounded when steps jitter: merge the non-gap step sizes into one.
        assert self.min_step is not None
        regular = sum(n for s, n in self._steps.items() if not self._is_gap(s))
        self._steps = Counter({s: n for s, n in self._steps.items() if self._is_gap(s)})
        self._steps[self.min_step] += regular

    @property
    def gaps(self) -> int:
        """Number of steps longer than 1.5x the smallest step."""
        return sum(n for s, n in self._steps.items() if self._is_gap(s))

    @property
    def missing(self) -> int:
        """Estimated number of messages missing in the gaps (step / smallest step - 1 each)."""
        if self.min_step is None:
            return 0
        return sum(n * (round(s / self.min_step) - 1)
                   for s, n in self._steps.items() if self._is_gap(s))


class _Writer:
    """One writer's stream of stamps on a topic."""

    def __init__(self) -> None:
        self.gaps = StampGaps()
        self.last_sequence = 0
        self.messages = 0
        self.first_stamp: int | None = None
        self.last_stamp: int | None = None

    def add(self, stamp: int, sequence: int) -> int | None:
        self.messages += 1
        self.last_sequence = sequence
        if self.first_stamp is None:
            self.first_stamp = stamp
        self.last_stamp = stamp
        return self.gaps.add(stamp)


class WriterGaps:
    """
    Stamp gaps of one topic counted per writer, so a second publisher cannot fake gaps.

    Two writers of `joint_states` (a stray fake plant) interleave two unrelated stamp
    streams; counted as one, every switch looks like a gap. rclpy's message info carries no
    writer id, but each writer numbers its samples 1, 2, 3... (the DDS publication sequence
    number), so a sample continues the writer whose last number is the nearest below its
    own (exactly one below, unless a sample was lost; among equals, the one with the nearest
    stamp), and a sample numbered below every writer's last begins a new writer. Without
    sequence numbers (0) every sample is taken as one writer's.
    """

    #: Further above a writer's last number than this, a sample is a new writer's.
    _MAX_JUMP = 100_000

    def __init__(self) -> None:
        self.writers: list[_Writer] = []

    def add(self, stamp: int, sequence: int) -> tuple[int, int | None]:
        """Take a stamp [ns] with its sequence number; return (writer index, gap step)."""
        best = None
        if sequence > 0:
            below = [(sequence - w.last_sequence,
                      abs(stamp - (w.last_stamp if w.last_stamp is not None else stamp)), i)
                     for i, w in enumerate(self.writers) if 0 < sequence - w.last_sequence
                     <= self._MAX_JUMP]
            best = min(below)[2] if below else None
        elif self.writers:
            best = 0
        if best is None:
            self.writers.append(_Writer())
            best = len(self.writers) - 1
        return best, self.writers[best].add(stamp, sequence)

    @property
    def gaps(self) -> int:
        """Stamp gaps, summed over the writers."""
        return sum(w.gaps.gaps for w in self.writers)
