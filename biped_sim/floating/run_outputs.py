"""
What a floating-base run writes besides its summary: the push bisection, the videos, the page.

Shared by `biped_floating` (a run in process) and the floating bag report (a recorded run),
so that both bisect the largest survived push with the same progress bar, render the same
videos, write the same ``motion.html`` and end with the same one-line outcome.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

from tqdm import tqdm

from biped_control.config import BipedConfig, RobotDescription
from biped_sim.floating import report
from biped_sim.floating.loop import FloatingResult, Push
from biped_sim.floating.push_recovery import (
    DIRECTIONS, PUSH_DURATION, PUSH_START, PushBound, largest_survivable_push)
from biped_sim.render import RenderUnavailable, gl_backend


def _log(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def find_pushes(description: RobotDescription, config: BipedConfig, resolution: float,
                mass: float) -> tuple[dict[str, PushBound], dict[str, Any]]:
    """Bisect each direction with a progress bar; return the bounds and their summaries."""
    bounds, rows = {}, {}
    _log(f'bisecting the largest push survived while standing ({PUSH_DURATION:g} s at '
         f'the torso from t = {PUSH_START:g} s), forward and sideways, to {resolution:g} N')
    bar = tqdm(unit='run', desc='push bisection', file=sys.stderr,
               disable=not sys.stderr.isatty())
    try:
        for label, direction in DIRECTIONS.items():
            def on_run(force: float, run: FloatingResult, label: str = label) -> None:
                bar.set_postfix_str(f'{label} {force:.0f} N: '
                                    f"{'upright' if run.fall is None else 'fell'}")
                bar.update()
            bounds[label] = largest_survivable_push(description, direction,
                                                    resolution=resolution, config=config,
                                                    on_run=on_run)
            rows[label] = report.summarise_push(bounds[label], mass)
    finally:
        bar.close()
    return bounds, rows


def write_videos(out: Path, result: FloatingResult, config: BipedConfig, push: Push | None,
                 bounds: dict[str, PushBound]) -> dict[str, Any]:
    """Render the run's video (and each largest survived push's); say why if none."""
    files = []
    try:
        _log(f'rendering {report.VIDEO_FILE} offscreen (MUJOCO_GL={gl_backend()})')
        frames = report.write_floating_video(out / report.VIDEO_FILE, result, config,
                                             push=push, progress=True)
        files.append(report.VIDEO_FILE)
        for label, bound in bounds.items():
            name = report.PUSH_VIDEO_FILE.format(label)
            report.write_floating_video(out / name, bound.survived_run, config,
                                        push=_bound_push(bound), progress=True)
            files.append(name)
    except RenderUnavailable as err:
        _log(f'no video: {err}')
        return {'unavailable': str(err)}
    return {'files': files, 'frames': frames, 'fps': report.DEFAULT_FPS,
            'size_px': list(report.VIDEO_SIZE)}


def write_page(out: Path, result: FloatingResult, config: BipedConfig,
               push: Push | None) -> dict[str, Any]:
    """Write ``motion.html`` of the run (:mod:`biped_sim.floating.page`); say why if none."""
    from biped_control.report.motion_html import ViewerUnavailable
    from biped_sim.floating.page import HTML_FILE, write_floating_page

    _log(f'writing {HTML_FILE}')
    try:
        return write_floating_page(out / HTML_FILE, result, config, push=push)
    except ViewerUnavailable as err:
        _log(str(err))
        return {'unavailable': str(err)}


def _bound_push(bound: PushBound) -> Push:
    return Push(force=bound.survived * bound.direction, start=PUSH_START,
                duration=PUSH_DURATION)


def outcome_line(summary: dict[str, Any], path: Path) -> str:
    """Return the one line printed at the end: outcome and headline figures."""
    outcome = 'upright' if summary['upright'] else f"FELL ({summary['fall']})"
    margin = summary['min_zmp_margin_mm']
    line = (f"{summary['motion']}: {outcome}; CoM error rms {summary['com_error_mm']['rms']:.3f}"
            f" mm, min ZMP margin {'n/a' if margin is None else f'{margin:.2f}'} mm, max tilt "
            f"{summary['max_tilt_deg']:.2f} deg")
    for label, row in summary.get('push_recovery', {}).items():
        line += f"; largest {label} push {row['largest_survived_N']:.0f} N"
    return f'{line} -> {path}'
