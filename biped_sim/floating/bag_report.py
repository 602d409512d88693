"""
The report of a floating-base pipeline run from its bag: `biped_report` on ``base: floating``.

The bag is read into the in-process loop's result (:mod:`biped_sim.floating.bag`), and the
figures, numbers and markdown are :mod:`biped_sim.floating.report`'s, the ones
`biped_floating` writes: the ZMP path over the support polygon with its smallest margin,
the CoM planned against measured, the contact forces against m g, the torso's height and
tilt, the fall or not, and ``motion.mp4`` of the robot on its feet. Written into OUT as
``summary.json`` and ``report.md`` (the names of the fixed-base report). The fixed-base
sections (the paper's figs. 8-12 and the joint tracking, the workspace, the disturbance
study) describe the legs hanging from a fixed torso and are not made; the report says so.
The plant's outages (holds, passive dynamics, late commands: its `diagnostics`) are named
in a paragraph of report.md (:mod:`biped_control.report.outages`).
With `animation`, ``motion.html`` shows the run in a browser with its balance drawn
(:mod:`biped_sim.floating.page`). The push study is the largest push the standing robot
survives, bisected on the in-process loop with the run's parameters
(:mod:`biped_sim.floating.push_recovery`).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, Callable

from biped_control.config import BipedConfig
from biped_control.report.markdown import REPORT_FILE, SUMMARY_FILE
from biped_control.report.outages import outage_section
from biped_control.contracts.topics import PUSH
from biped_sim.floating import report
from biped_sim.floating.bag import FloatingRecording
from biped_sim.floating.run_outputs import find_pushes, write_page, write_videos
from biped_sim.floating.push_recovery import RESOLUTION, PushBound

#: Marks the summary.json of a floating run (the fixed-base report does not merge it).
SUMMARY_SCHEMA = 'biped_report/floating/1'
#: What the report of a floating run leaves out, and why (a paragraph of report.md).
FIXED_BASE_ONLY = ('The paper\'s figures 8-12 and the joint tracking, the workspace and the '
                   'disturbance study describe the legs hanging from a fixed torso: they apply '
                   'to the fixed base (`base: fixed`) and are not made for this run.')
NOT_IN_A_BAG = ('A bag holds what the nodes publish: the QP\'s planned ZMP and contact '
                'wrenches, its status and the controller\'s time per step are not in it. The '
                'ZMP and its margin are those of the `zmp` and `support_polygon` the '
                'controller published; the measured CoM is Pinocchio\'s of `base_state` and '
                '`joint_states`; a fall is the controller\'s thresholds (torso tilt, torso '
                'height against the plan) applied to the recorded states.')

PUSH_NOT_RECORDED = ('The `push` topic is not in the bag (`bag_recorder` records it when '
                     'named): a push sent on it is not in this report; the plant\'s '
                     '`push_force` parameters are.')
PUSH_IN_PROCESS = ('The push study is not of the recorded run: it bisects the push on the '
                   'in-process loop (MuJoCo and the whole-body QP, no ROS; the controller '
                   'node runs the same controller) with this run\'s parameters.')


def outage_note(outages: dict[str, Any]) -> str:
    """Return the paragraph of report.md that names the plant's outages (or says none)."""
    if not outages['recorded']:
        return ("Outages: not recorded (the bag has no `diagnostics`, the plant's status; "
                '`bag_recorder` records it by default).')
    if not outages['any']:
        return (f"Outages: none (the plant's status, `diagnostics`, {outages['statuses']} "
                'messages, counts no hold, passive step, late step, stale command or foreign '
                'writer).')
    return ('Outages (the plant\'s `diagnostics`): '
            + '; '.join(event['line'] for event in outages['events']) + '.')


def _log_default(message: str) -> None:
    print(message, file=sys.stderr, flush=True)


def pipeline_source(bag: Path) -> str:
    """Return where a bag's run comes from, as report.md's first paragraph says it."""
    return ('the ROS 2 pipeline: planner, whole-body controller and MuJoCo plant as processes '
            f'over DDS, read from the bag `{bag}`')


def build_floating_report(out: Path, recording: FloatingRecording, config: BipedConfig, *,
                          run_facts: dict[str, Any], find_push: bool = False,
                          push_resolution: float = RESOLUTION, video: bool = False,
                          animation: bool = False, skipped: tuple[str, ...] = (),
                          log: Callable[[str], None] = _log_default) -> dict[str, Any]:
    """
    Write the floating report of `recording` into `out` (created if missing); return its summary.

    `config` is the run's; `run_facts` (the run info, the parameter file, the overrides) go
    to the summary as they are. `find_push` bisects the largest push survived forward and
    sideways in process (``push_recovery.png``, and with `video` a video of each largest
    one); `video` renders ``motion.mp4`` (one line and no video without an OpenGL context),
    `animation` writes ``motion.html``.
    `skipped` names options asked for that do not apply to a floating run (said in the
    report). Raises OSError when a file cannot be written.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    description = report.floating_config(config).robot
    config = dataclasses.replace(config, robot=description)
    result, push = recording.result, recording.push
    mass = report.robot_mass(description)
    summary = report.summarise(result, mass, push)
    summary.update({
        'schema': SUMMARY_SCHEMA,
        'generated': time.strftime('%Y-%m-%d %H:%M:%S %Z'),
        'base': 'floating',
        'source': 'pipeline bag',
        'bag': str(recording.path),
        'message_counts': dict(sorted(recording.message_counts.items())),
        **run_facts,
        'fixed_base_sections': 'not made: they apply to the fixed base',
    })
    log(f'writing the floating figures of {recording.path} into {out}')
    summary['figures'] = report.write_run_figures(out, result, recording.motion, description,
                                                  mass, push)
    bounds: dict[str, PushBound] = {}
    if find_push:
        bounds, summary['push_recovery'] = find_pushes(description, config, push_resolution,
                                                       mass)
        report.save_push_figure(out / report.PUSH_FIGURE, bounds)
    if video:
        summary['video'] = write_videos(out, result, config, push, bounds)
    if animation:
        summary['animation'] = write_page(out, result, config, push)
    summary['outages'] = outages = outage_section(recording.status)
    notes = [outage_note(outages), NOT_IN_A_BAG,
             *([] if PUSH in recording.message_counts else [PUSH_NOT_RECORDED]),
             *([PUSH_IN_PROCESS] if find_push else []), FIXED_BASE_ONLY]
    if skipped:
        notes.append(f"Asked for and not made (fixed base only): {', '.join(skipped)}.")
    summary['notes'] = notes
    report.write_summary(out / SUMMARY_FILE, summary)
    report.write_markdown(out / REPORT_FILE, summary, source=pipeline_source(recording.path),
                          notes=notes)
    return summary
