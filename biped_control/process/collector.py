"""
Keep the garbage collector's full passes short in a node process.

A node's start-up makes a few hundred thousand container objects that live as long as the
process (modules, messages' classes, the models, the executor). CPython's cyclic collector
scans all of them in every full (generation 2) pass: in a pipeline process such a pass took
66-88 ms, once in a ten-second realtime run, and stopped the process's 1 kHz loop for as long
(``python bench/bench_gc.py``). :func:`freeze_start_up_objects` collects once and moves what
is alive then to the permanent generation (:func:`gc.freeze`), which the collector never
scans: a full pass then sees only what the loop made since. The cost: a reference cycle among
start-up objects that becomes garbage later is never freed (reference counting still frees
everything else). Pure Python: no rclpy.
"""

from __future__ import annotations

import gc


def freeze_start_up_objects() -> int:
    """Collect, then freeze every object alive; return how many the collector now skips."""
    gc.collect()
    gc.freeze()
    return gc.get_freeze_count()
