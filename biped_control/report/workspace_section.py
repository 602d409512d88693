"""
The report's workspace section (the paper's section II): both legs' toe workspaces sampled.

Writes ``workspace.png`` and returns the bounding boxes for the summary; the sampling itself
is :func:`biped_control.workspace.sample_workspace`.
"""

from __future__ import annotations

import time
from functools import partial
from pathlib import Path
from typing import Any

from biped_control.config import LEGS, BipedConfig
from biped_control.report.figures import WORKSPACE_FIGURE, save_workspace_figure
from biped_control.report.files import write_atomic
from biped_control.workspace import sample_workspace

#: Default number of joint samples per leg of the workspace.
DEFAULT_WORKSPACE_SAMPLES = 1_000_000


def write_workspace(config: BipedConfig, out: Path, samples: int = DEFAULT_WORKSPACE_SAMPLES,
                    seed: int = 0) -> dict[str, Any]:
    """Sample both legs' toe workspaces, write WORKSPACE_FIGURE and return the bounding boxes."""
    start = time.perf_counter()
    # The same joint samples for both legs: their clouds are exact mirror images.
    workspaces = {leg: sample_workspace(config.robot, leg, samples, rng=seed) for leg in LEGS}
    elapsed = time.perf_counter() - start
    write_atomic(out / WORKSPACE_FIGURE, partial(save_workspace_figure, workspaces))
    boxes = {}
    for leg, workspace in workspaces.items():
        low, high = workspace.bounding_box
        boxes[leg] = {'min_m': low.tolist(), 'max_m': high.tolist(),
                      'extent_m': workspace.extent.tolist(), 'hip_m': workspace.hip.tolist()}
    return {'frame': 'torso (x forward, y left, z up)', 'samples_per_leg': int(samples),
            'seed': int(seed), 'sampling_s': elapsed, 'bounding_box': boxes,
            'figure': WORKSPACE_FIGURE}
