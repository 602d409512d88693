"""
The freeze of a process's start-up objects (biped_control.process.collector), in this process.

What is alive is frozen and no longer tracked by the collector's generations; later garbage
cycles are still collected. test/ros/test_node_collector.py: a node process spins so.
"""

from __future__ import annotations

import gc

import pytest

from biped_control.process.collector import freeze_start_up_objects

pytestmark = pytest.mark.unit


class _Cycle:
    def __init__(self) -> None:
        self.me = self


def test_frozen_objects_leave_the_generations_and_new_cycles_are_still_collected():
    kept = [_Cycle() for _ in range(1000)]
    try:
        gc.collect()
        before = len(gc.get_objects())
        frozen = freeze_start_up_objects()
        assert frozen >= before                # everything alive
        assert len(gc.get_objects()) < 100     # the generations hold (nearly) nothing now
        assert not any(obj is kept[0] for obj in gc.get_objects())
        for _ in range(500):
            _Cycle()                           # garbage only a collection frees
        assert gc.collect() >= 500
    finally:
        gc.unfreeze()
