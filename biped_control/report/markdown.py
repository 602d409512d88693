"""
The report.md text of a report summary: Markdown tables, embedded figures, the paper's claims.

:func:`render_markdown` turns the summary :func:`biped_control.report.build.build_report`
writes to summary.json into report.md: one section per part of the report (a part the
summary does not hold is named with the command that adds it), the figures linked by
relative file name, and one paragraph per paper claim with the measured numbers that bear on
it. It reads only the summary, so a report.md can be rendered again from any summary.json.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Sequence

import numpy as np

from biped_control.contracts.topics import TERM_NAMES
from biped_control.report.figures import (
    FIG08, FIG09, FIG10, FIG11, FIG12, INERTIAL_FIGURE, TRACKING_ERROR_FIGURE)
from biped_control.report.outages import outage_lines

#: The Markdown report, written next to the summary it is rendered from.
REPORT_FILE = 'report.md'
#: The summary (every number, SI units) that report.md is rendered from and points to.
SUMMARY_FILE = 'summary.json'


# -- formatting -----------------------------------------------------------------------------
def _table(header: Sequence[str], rows: Sequence[Sequence[Any]],
           align: Sequence[str] | None = None) -> str:
    """Return a Markdown table; `align` per column, default: first left, the rest right."""
    align = align or ['---'] + ['---:'] * (len(header) - 1)
    lines = ['| ' + ' | '.join(header) + ' |', '|' + '|'.join(align) + '|']
    lines += ['| ' + ' | '.join(str(c) for c in row) + ' |' for row in rows]
    return '\n'.join(lines)


def _nums(value: float | list[float]) -> str:
    """Format a gain: one number for every joint, or a list of one per joint."""
    if isinstance(value, list):
        return 'per joint: ' + ', '.join(_num(v) for v in value)
    return _num(value)


def _num(value: float | None, digits: int = 4) -> str:
    """Format `value` to `digits` significant digits; None (NaN/Inf in the summary) as '–'."""
    if value is None:
        return '–'
    if value == 0.0:
        return '0'
    if abs(value) < 1e-9:
        return f'{value:.1e}'
    return f'{value:.{digits}g}'


def _fixed(value: float, decimals: int = 4) -> str:
    """Format `value` with `decimals` decimals, a value that rounds to zero as unsigned 0."""
    if abs(value) < 0.5 * 10.0 ** -decimals:
        value = 0.0   # no '-0.0000'
    return f'{value:.{decimals}f}'


def _image(name: str, alt: str) -> str:
    """Embed the figure file `name` (relative to report.md) with the alt text `alt`."""
    return f'![{alt}]({name})'


def _worst(values: Sequence[float], names: Sequence[str]) -> tuple[str, float]:
    """Return (name, value) of the largest of `values` (one per name)."""
    j = int(np.argmax(values))
    return names[j], float(values[j])


# -- sections -------------------------------------------------------------------------------
def _parameters_md(params: Mapping[str, Any]) -> str:
    """Return the table of the report's parameters (the summary's ``parameters``)."""
    rows = [
        ('link lengths l1..l5', ', '.join(_num(v) for v in params['link_lengths_m']), 'm'),
        ('link masses m1..m5', ', '.join(_num(v) for v in params['link_masses_kg']), 'kg'),
        ('link radius', _num(params['link_radius_m']), 'm'),
        ('gravity', _num(params['gravity_m_s2']), 'm/s²'),
        ('joint limits j1..j5', ', '.join(
            f'[{_num(lo)}, {_num(hi)}]' for lo, hi in zip(params['joint_lower_limits_deg'],
                                                          params['joint_upper_limits_deg'])),
         'deg'),
        ('natural frequency f_n', _nums(params['natural_frequency_hz']), 'Hz'),
        ('damping ratio ζ', _nums(params['damping_ratio']), '–'),
        ('K_p = ω_n²', _nums(params['kp_1_s2']), '1/s²'),
        ('K_v = 2ζω_n', _nums(params['kv_1_s']), '1/s'),
        ('integral gain K_i', _num(params['integral_gain_1_s3']), '1/s³'),
        ('torque limit', _num(params['torque_limit_Nm']), 'N·m'),
        ("controller model mass scale", _num(params['model_mass_scale']), '–'),
        ('plant mode', params['mode'], ''),
        ('timestep', _num(params['timestep_s']), 's'),
        ('real-time factor setting (realtime mode)', _num(params['real_time_factor_setting']),
         '–'),
        ('disturbance amplitude', ', '.join(_num(v) for v in
                                            params['disturbance_amplitude_Nm']), 'N·m'),
        ('sweep duration', _num(params['sweep_duration_s']), 's'),
    ]
    return _table(('parameter', 'value', 'unit'), rows, ('---', '---', '---'))


def _run_md(run: Mapping[str, Any], paper: bool = True) -> list[str]:
    """
    Return the lines of the recorded-run section: facts, errors, peaks, claims, figures.

    `paper`: the paper's biped, its claims and its legs' mirror images; otherwise a robot from
    its URDF, each joint saturating at its own effort limit.
    """
    info = run['run_info']
    rtf = run['real_time_factor']
    # None stands for NaN/Inf in summary.json (a run that went unstable).
    joints = [{key: math.nan if value is None else value for key, value in j.items()}
              for j in run['tracking_error']['joints']]
    names = [j['name'] for j in joints]
    peaks = {term: {name: math.nan if value is None else value
                    for name, value in values.items()}
             for term, values in run['peak_torque_Nm'].items()}
    duration = run['sim_time_s']
    lines = ['## Recorded run (paper §VI, figs. 8–12)' if paper else '## Recorded run', '',
             f"Bag `{run['bag']}`: {run['matched_samples']} control steps matched by stamp, "
             f"sim time {_fixed(duration['start'], 3)}–{_fixed(duration['end'], 3)} s "
             f"({_num(duration['duration'])} s). Messages: "
             + ', '.join(f'{topic} {count}' for topic, count in run['message_counts'].items())
             + '.', '']
    facts = [('plant mode', f"{run['mode']['value']} — {run['mode']['source']}"),
             ('duration (sim time spanned by the matched stamps)',
              f"{_num(duration['duration'])} s"),
             ('real-time factor, measured from the bag', f"{_num(rtf['value'])} "
              f"({_num(rtf['sim_span_s'])} s sim in {_num(rtf['wall_span_s'])} s wall)")]
    if info is not None:
        for key in ('mode', 'real_time_factor', 'duration'):
            if key in info:
                facts.append((f'{key} stated by the caller ({run["run_info_file"]})',
                              str(info[key])))
        if run.get('overrides_applied'):
            facts.append(('parameter overrides applied', ', '.join(
                f'`{o}`' for o in run['overrides_applied'])))
        if run.get('overrides_ignored'):
            facts.append(('overrides that are no model/controller/plant parameter',
                          ', '.join(f'`{o}`' for o in run['overrides_ignored'])))
    lines += [_table(('fact', 'value'), facts, ('---', '---')), '',
              f"The real-time factor is computed from the bag itself: {rtf['method']}.", '']
    if 'outages' in run:
        lines += ['### Outages (holds, passive dynamics, late commands)', '',
                  *outage_lines(run['outages'])]
    lines += ['### Tracking error and peak torques', '']
    if run.get('tracking_scope'):
        lines += [f"Tracking {run['tracking_scope']}.", '']
    header = ('joint', 'RMS error [mrad]', 'max error [mrad]', 'final error [mrad]',
              *(f'peak {t.replace("_", "/")} [N·m]' for t in TERM_NAMES))
    rows = [(j['name'], _num(1e3 * j['rms_rad']), _num(1e3 * j['max_rad']),
             _num(1e3 * j['final_rad']),
             *(_num(peaks[t][j['name']]) for t in TERM_NAMES)) for j in joints]
    lines += [_table(header, rows), '',
              'Error e = q_desired − q_measured (1 mrad = 0.0573°); peaks are max |τ| over '
              'every `torque_terms` message; "total" is the applied torque after saturation.',
              '']
    worst_joint, worst = _worst([j['max_rad'] for j in joints], names)
    worst_rms_joint, worst_rms = _worst([j['rms_rad'] for j in joints], names)
    gravity_joint, gravity_peak = _worst([peaks['gravity'][n] for n in names], names)
    coriolis_joint, coriolis_peak = _worst([peaks['coriolis_centrifugal'][n] for n in names],
                                           names)
    total_joint, total_peak = _worst([peaks['total'][n] for n in names], names)
    limits = run['torque_limit_Nm']
    limit = (f'the torque limit ({_num(limits)} N·m)' if not isinstance(limits, Mapping)
             else "each joint's effort limit (its URDF's, the robot section)")
    saturation = (f"{limit} was reached in {run['saturated_samples']} joint samples"
                  if run['saturated_samples'] else f'{limit} was never reached')
    tracking, torques = (
        ('**Claim (fig. 12): the actual trajectory follows the desired one.**',
         '**Claim (figs. 9–11): gravity varies with the pose and Coriolis/centrifugal terms '
         'resist the motion, so the torque changes throughout.**') if paper else
        ('**Tracking (fig. 12).**', '**Torques (figs. 9–11).**'))
    lines += [
        f'{tracking} Measured: the '
        f'largest tracking error of any joint is {_num(1e3 * worst)} mrad '
        f'({_num(math.degrees(worst))}°, {worst_joint}); the largest RMS error '
        f'{_num(1e3 * worst_rms)} mrad ({worst_rms_joint}).', '',
        f'{torques} Measured: the gravity torque '
        f'peaks at {_num(gravity_peak)} N·m ({gravity_joint}), the Coriolis/centrifugal torque '
        f'at {_num(coriolis_peak)} N·m ({coriolis_joint}), the total applied torque at '
        f'{_num(total_peak)} N·m ({total_joint}); {saturation}.', '']
    if paper:
        lines += [
            *_dynamic_part_md(peaks, names),
            '**Both legs are mirror images** (the same joint vector gives mirror-image poses) '
            'and the sweep moves them alike, so their curves coincide: each figure shows the '
            'right leg and, where the left leg would be, the left − right difference with its '
            'largest value. Largest |left − right| tracking error: '
            f"{_num(1e6 * _mirror_gap([j['max_rad'] for j in joints], names))} µrad.", '']
    lines += [
        _image(FIG08, 'Fig. 8: desired joint positions'), '',
        _image(FIG09, 'Fig. 9: gravity torque'), '',
        _image(FIG10, 'Fig. 10: Coriolis and centrifugal torque [mN·m]'), '',
        _image(INERTIAL_FIGURE, 'inertial torque M(q)v [mN·m]'), '',
        _image(FIG11, 'Fig. 11: total torque and its dynamic part τ − G [mN·m]'), '',
        _image(FIG12, 'Fig. 12: desired and measured joint positions, one panel per joint, '
                      'error on a twin axis'), '',
        _image(TRACKING_ERROR_FIGURE, 'tracking error'), '',
        f"Time axis of figs. 9–11: {run['torque_time_base']} (torque_terms carry no stamp).",
        '']
    return lines


def _mirror_gap(values: Sequence[float], names: Sequence[str]) -> float:
    """Largest |left − right| of per-joint `values` over the joints both legs have."""
    by_name = dict(zip(names, values))
    gaps = [abs(by_name[f'left_{n[6:]}'] - v) for n, v in by_name.items()
            if n.startswith('right_') and f'left_{n[6:]}' in by_name]
    return max(gaps, default=0.0)


def _dynamic_part_md(peaks: Mapping[str, Mapping[str, float]],
                     names: Sequence[str]) -> list[str]:
    """Return the paragraph that puts the inertial and Coriolis peaks against gravity's."""
    gravity_joint, gravity = _worst([peaks['gravity'][n] for n in names], names)
    inertial_joint, inertial = _worst([peaks['inertial'][n] for n in names], names)
    coriolis_joint, coriolis = _worst([peaks['coriolis_centrifugal'][n] for n in names],
                                      names)
    return [
        '**Why fig. 11 looks like fig. 9.** The links are light and short and the sweep is '
        f'slow: the inertial term M(q)v peaks at {_num(1e3 * inertial)} mN·m '
        f'({inertial_joint}) and the Coriolis/centrifugal term at {_num(1e3 * coriolis)} mN·m '
        f'({coriolis_joint}), against {_num(gravity)} N·m of gravity ({gravity_joint}): '
        f'{_num(100 * max(inertial, coriolis) / gravity, 2)} % of it. That is the physics, '
        'not a plotting slip, so the dynamic part τ − G is drawn on its own axis in mN·m next '
        'to the total, fig. 10 is in mN·m and M(q)v has a figure of its own.', '']


def _static_md(static: Mapping[str, Any]) -> list[str]:
    """Return the lines of the static holding torque section (poses and two torque tables)."""
    names = static['joint_names']
    force = static['toe_force']
    poses = static['poses']
    lines = ['## Static joint torques to hold a pose', '',
             'Holding torque τ = G(q) − J_toe(q)ᵀ F: the torque each actuator applies to '
             'hold the pose still [N·m]. Toe force F: '
             f"{_num(force['value_N'])} N along +z of the {force['frame']} — {force['applied']}."
             ' Both legs take the same joint angles (mirror-image poses).', '']
    rows = [(p['name'], *(_num(v) for v in p['q_deg']),
             ', '.join(_fixed(1e3 * c, 1) for c in p['toe_position_m']['right']))
            for p in poses]
    lines += [_table(('pose', 'j1 hip pitch [deg]', 'j2 hip yaw [deg]', 'j3 hip roll [deg]',
                      'j4 knee [deg]', 'j5 ankle [deg]', 'right toe x, y, z [mm]'), rows), '']
    for key, caption in (('gravity_only_Nm', 'gravity only (F = 0)'),
                         ('with_toe_force_Nm', f"with F = {_num(force['value_N'])} N upward on "
                                               'each toe')):
        lines += [f'Holding torque [N·m], {caption}:', '']
        rows = [(name, *(_fixed(p[key][j]) for p in poses)) for j, name in enumerate(names)]
        lines += [_table(('joint', *(p['name'] for p in poses)), rows), '']
    for label, key in (('gravity only', 'gravity_only_Nm'),
                       ('with the toe force', 'with_toe_force_Nm')):
        values = np.array([p[key] for p in poses])                  # (poses, n) N m
        pose_index, joint = np.unravel_index(np.argmax(np.abs(values)), values.shape)
        lines.append(f'Largest holding torque {label}: {_num(values[pose_index, joint])} N·m '
                     f"({names[joint]}, pose \u201c{poses[pose_index]['name']}\u201d).")
    lines.append('')
    return lines


def _robot_md(ranges: Mapping[str, Any]) -> list[str]:
    """Return the lines of the robot section: its DH frames and Table 2 against the limits."""
    lines = ['## The robot, its DH frames and its joint ranges (paper Fig. 4, Table 2)', '',
             _image(ranges['figure'], 'both legs with every DH frame at the zero pose and '
                                      'mid-sweep'), '',
             'Table 2 labels its rows "joint 1 roll, joint 2 pitch, joint 3 yaw", but the DH '
             'table makes joint 1 hip pitch, joint 2 hip yaw and joint 3 hip roll; the limits '
             "take Table 2's robot ranges in the order that keeps the paper's sweep inside "
             'them. Each DH joint, the Table 2 row its range comes from and that row\'s human '
             'range:', '']

    def span(values: Sequence[float] | None) -> str:
        return '–' if values is None else f'{_num(values[0])} … {_num(values[1])}'

    rows = [(f"{j['dh_joint']} {j['role']}", span(j['limits_deg']), j['table2_row'] or '–',
             span(j['human_deg']),
             {True: 'yes', False: 'no', None: '–'}[j['inside_human_range']])
            for j in ranges['joints']]
    lines += [_table(('DH joint', 'limits [deg]', 'Table 2 row', 'human leg [deg]',
                      'within the human range'), rows), '']
    toe = [1e3 * v for v in ranges['goal_toe_minus_hip_m']]
    yaw = next(j for j in ranges['joints'] if j['role'] == 'hip yaw')
    lines += [
        '**Side effects of the reconciled rows.** The hip-yaw joint gets the flexion-like '
        f"range {span(yaw['limits_deg'])}° of Table 2's \u201c{yaw['table2_row']}\u201d row, "
        f"so the sweep yaws the hip by {_num(ranges['hip_yaw_travel_deg'])}°; at the goal pose "
        '(every joint on its upper limit, '
        + ', '.join(_num(v) for v in ranges['goal_pose_deg'])
        + "°) the right toe is at x, y, z = " + ', '.join(_fixed(v, 1) for v in toe)
        + f' mm from the hip (DH frame 1), {_fixed(abs(toe[2]), 1)} mm '
        + ('above' if toe[2] > 0 else 'below') + ' it: a pose no human leg takes, though '
        'every joint stays within its human range.', '']
    return lines


def _workspace_md(workspace: Mapping[str, Any]) -> list[str]:
    """Return the lines of the workspace section: each leg's bounding box and the figure."""
    lines = ['## Workspace of each leg (paper §II, DH workspace)', '',
             f"{workspace['samples_per_leg']:,} joint vectors per leg drawn uniformly within "
             f"the joint limits (seed {workspace['seed']}); toe positions in the "
             f"{workspace['frame']} frame.", '']
    rows = [(leg, *(f'{_fixed(1e3 * lo, 1)} … {_fixed(1e3 * hi, 1)}'
                    for lo, hi in zip(box['min_m'], box['max_m'])),
             ' × '.join(_fixed(1e3 * e, 1) for e in box['extent_m']))
            for leg, box in workspace['bounding_box'].items()]
    lines += [_table(('leg', 'x [mm]', 'y [mm]', 'z [mm]', 'extent x × y × z [mm]'), rows),
              '', _image(workspace['figure'], 'toe workspace of each leg'), '']
    return lines


def _motion_md(motion: Mapping[str, Any]) -> list[str]:
    """Return the lines of the replay section: the still, the video and the browser page."""
    times = motion['sim_time_s']
    lines = ['## The run, replayed', '',
             f"{motion['frames']} frames at {motion['fps']:g} fps over sim time "
             f"{times['start']:.3f} … {times['end']:.3f} s (the recorded `joint_states` by "
             f"stamp, at the run's pace; phases: {', '.join(motion['phases'])}).", '']
    video = motion.get('video')
    if video and 'unavailable' in video:
        lines += [f"No video or still: {video['unavailable']}.", '']
    elif video:
        lines += [_image(video['still'], 'the robot half-way through the sweep'), '',
                  f"[`{video['video']}`]({video['video']}): rendered offscreen by MuJoCo "
                  'from the generated MJCF, sim time and phase in the corner.', '']
    animation = motion.get('animation')
    if animation and 'unavailable' in animation:
        lines += [f"No animation: {animation['unavailable']}.", '']
    elif animation:
        lines += [f"[`{animation['file']}`]({animation['file']}): the run in 3-D in a browser, "
                  'one self-contained file (play / pause, scrub, sim time; turn the view with '
                  'the mouse).', '']
    return lines


def _count_misses(values: Sequence[float], threshold: float) -> int:
    """Count the `values` (final |error| per joint [rad]) above `threshold` [rad]."""
    return int(np.sum(np.asarray(values) > threshold))


def _study_md(study: Mapping[str, Any]) -> list[str]:
    """Return the lines of the study section: error tables, the claims, the gain limit."""
    names = study['joint_names']
    scenarios = {s['name']: s for s in study['scenarios']}
    threshold = study['miss_threshold_rad']
    n = len(names)
    lines = ['## The discussion, measured (paper §VII–VIII)', '',
             f"The paper's sweep plus a {_num(study['hold_after_sweep_s'])} s hold, in the "
             f"in-process closed loop (same plant and law as the pipeline). Disturbance: "
             f"{study['disturbance']}. Model mismatch: the controller's link masses scaled, "
             'the plant keeps the true ones.', '']
    header = ('joint', *scenarios)
    for key, caption in (('final_rad', 'Final |error| [mrad] (end of the hold)'),
                         ('max_rad', 'Max |error| over the run [mrad]')):
        lines += [f'{caption}:', '']
        rows = [(name, *(_num(1e3 * s[key][j], 3) for s in scenarios.values()))
                for j, name in enumerate(names)]
        lines += [_table(header, rows), '']
    lines += [_image(study['figure'], 'final and max error per scenario'), '']

    def finals(name: str) -> list[float] | None:
        return scenarios[name]['final_rad'] if name in scenarios else None

    t_mrad = _num(1e3 * threshold)
    pd, pid = finals('disturbance, PD'), finals('disturbance, PID')
    if pd is not None and pid is not None:
        missed = _count_misses(pd, threshold)
        worst_joint, worst = _worst(pd, names)
        pid_missed = _count_misses(pid, threshold)
        lines.append(
            '**Claim: under a nonlinear disturbance some joints do not reach the desired '
            f'position with PD.** Measured: with PD, {missed} of {n} joints end more than '
            f'{t_mrad} mrad from their target under the disturbance (largest '
            f'{_num(1e3 * worst)} mrad, {worst_joint}).')
        pd_max = scenarios['disturbance, PD']['max_rad']
        pid_max = scenarios['disturbance, PID']['max_rad']
        lines += ['', '**Claim: the integral term of PID brings them back.** Measured: with PID '
                  f'{pid_missed} of {n} joints miss by more than {t_mrad} mrad; the largest '
                  f'final error is {_num(1e3 * max(pid))} mrad '
                  f'(PD: {_num(1e3 * max(pd))} mrad). While the sweep runs the integral acts '
                  f'only partly: the largest error during the run is '
                  f'{_num(1e3 * max(pid_max))} mrad with PID against '
                  f'{_num(1e3 * max(pd_max))} mrad with PD.', '']
    mismatch = []
    for label in ('masses x0.8', 'masses x1.2'):
        pd, pid = finals(f'{label}, PD'), finals(f'{label}, PID')
        if pd is not None and pid is not None:
            mismatch.append(f'controller {label}: PD leaves {_count_misses(pd, threshold)} of '
                            f'{n} joints beyond {t_mrad} mrad (largest {_num(1e3 * max(pd))} '
                            f'mrad), PID {_count_misses(pid, threshold)} (largest '
                            f'{_num(1e3 * max(pid))} mrad)')
    if mismatch:
        lines += ['**Model mismatch (the same claims with a wrong model).** Measured: '
                  + '; '.join(mismatch) + '.', '']
    exact = finals('exact model, PD')
    if exact is not None:
        lines += [f'With the exact model and no disturbance, PD ends within '
                  f'{_num(1e3 * max(exact))} mrad on every joint.', '']
    gain = study['gain_limit']
    ratio = gain['simulated_hz'] / gain['configured_hz']
    lines += [
        '### Gain limit', '',
        _table(('quantity', 'value'), [
            ('timestep (control and physics)', f"{_num(gain['timestep_s'] * 1e3)} ms "
                                               f"({_num(1 / gain['timestep_s'])} Hz)"),
            ('damping ratio ζ', _num(gain['damping_ratio'])),
            ('stability limit f_n, analytic (Jury test)', f"{_fixed(gain['analytic_hz'], 2)} Hz"),
            ('stability limit f_n, simulated (bisection)',
             f"{_fixed(gain['simulated_hz'], 2)} Hz"),
            ('configured f_n', f"{_num(gain['configured_hz'])} Hz"),
        ], ('---', '---:')), '',
        '**Claim: if the gain increases, the system becomes unstable, so the gain must stay '
        'within a limit.** Measured: the sampled loop at '
        f"{_num(1 / gain['timestep_s'])} Hz goes unstable above f_n = "
        f"{_fixed(gain['simulated_hz'], 1)} Hz (K_p = "
        f"{_num((2 * math.pi * gain['simulated_hz']) ** 2)} 1/s²) in simulation; the analytic "
        f"limit is {_fixed(gain['analytic_hz'], 1)} Hz (difference "
        f"{_num(abs(gain['simulated_hz'] - gain['analytic_hz']), 2)} Hz). The configured "
        f"f_n = {_num(gain['configured_hz'])} Hz is {_num(ratio, 3)}× below the limit.", '',
        f"Method: {gain['method']}. MuJoCo instability warnings of the unstable trial runs, "
        f"collected and not printed: {gain['mujoco_warnings']}.", '']
    return lines


def _gain_rule_md(rule: Mapping[str, Any]) -> list[str]:
    """Return the lines of the gain-rule section: the table, the figure and the answer."""
    ratios = rule['ratios']
    cases = rule['cases']
    lines = ['## The paper\'s gain rule, measured (excitation ≤ 0.5 f_n)', '',
             f"Method: {rule['method']}. f_n = {_num(rule['natural_frequency_hz'])} Hz, "
             f"timestep {_num(1e3 * rule['timestep_s'])} ms.", '',
             'Error gain |E / A| (worst joint), measured [linearised model]:', '']
    rows = [(_num(r, 3), *(_num(c['measured_gain'][k], 3)
                           + ('' if c['model_mass_scale'] == 1.0
                              else f" [{_num(c['analytic_gain'][k], 3)}]") for c in cases))
            for k, r in enumerate(ratios)]
    lines += [_table(('f / f_n', *(f"{c['name']}, ζ = {_num(c['damping_ratio'])}"
                                   for c in cases)), rows), '',
              _image(rule['figure'], 'error gain against excitation / natural frequency'), '']
    if 0.5 in ratios and 1.0 in ratios:
        half, one = ratios.index(0.5), ratios.index(1.0)
        configured = [c for c in cases if c['damping_ratio'] == rule['damping_ratio']]
        resonant = [c for c in cases if c['resonance']]
        exact = next((c for c in configured if c['model_mass_scale'] == 1.0), None)
        answer = ['**Does the paper\'s ½ hold for this plant and controller?** Measured: '
                  + ('with the configured ζ = ' + _num(rule['damping_ratio']) + ' no case has '
                     'a resonance peak. '
                     if not any(c in resonant for c in configured) else
                     'the configured gains resonate. ')]
        if exact is not None:
            answer.append(f"With the exact model the error grows smoothly with f: "
                          f"{_num(exact['measured_gain'][half], 3)} of the amplitude at "
                          f"0.5 f_n, {_num(exact['measured_gain'][one], 3)} at f_n (the "
                          'sampling\'s error; the continuous loop has none). ')
        wrong = [c for c in configured if c['model_mass_scale'] != 1.0]
        if wrong:
            answer.append('With a wrong model the error is ' + '; '.join(
                f"{_num(c['measured_gain'][0], 3)} at {_num(ratios[0])} f_n, "
                f"{_num(c['measured_gain'][half], 3)} at 0.5 f_n and "
                f"{_num(c['measured_gain'][one], 3)} at f_n ({c['name']})" for c in wrong)
                + ': gravity sets it at low frequencies, inertia above. ')
        for case in resonant:
            peak = case['measured_gain'][ratios.index(case['peak_ratio'])]
            answer.append(f"Underdamped (ζ = {_num(case['damping_ratio'])}, model masses "
                          f"×{_num(case['model_mass_scale'])}) the error peaks at f = "
                          f"{_num(case['peak_ratio'])} f_n ({_num(peak, 3)} of the amplitude, "
                          f"{_num(case['measured_gain'][half], 3)} at 0.5 f_n): there the "
                          'rule keeps the excitation off the resonance. ')
        answer.append('So ½ is not a stability or resonance limit of this critically damped '
                      'computed-torque loop (its stability limit is the sampling\'s, see the '
                      'gain limit); it bounds the error only for underdamped gains.')
        lines += [''.join(answer), '']
    return lines


def _urdf_robot_md(summary: Mapping[str, Any]) -> str:
    """Return report.md of a robot from its URDF: the robot, its run, its joints' limits."""
    robot = summary['robot']
    name = robot['name'] or 'a robot'
    held = ', '.join(robot['held_joints']) or 'none'
    rows = [(j['name'], j['type'], _num(j['lower']), _num(j['upper']),
             _num(j['velocity_limit']), _num(j['effort_limit'])) for j in robot['joints']]
    return '\n'.join([
        f'# biped_control report: {name}', '',
        f"A run of {name}, a robot from its URDF ({robot['source']}), on the pipeline's "
        'planner, computed-torque controller and MuJoCo plant. Every number is in '
        f"`{SUMMARY_FILE}` (SI units). The paper's sections (DH frames, Table 2, static "
        'torques, workspace, studies) are of its biped and are not in this report.', '',
        f"Generated {summary['generated']}.", '',
        *_run_md(summary['run'], paper=False),
        *(_motion_md(summary['motion']) if 'motion' in summary else []),
        '## The robot', '',
        f'{len(rows)} joints that move (held fixed: {held}), as the bag\'s '
        'robot_description gives them:', '',
        _table(('joint', 'type', 'lower [rad or m]', 'upper [rad or m]',
                'velocity limit [rad/s or m/s]', 'effort limit [N·m or N]'), rows), ''])


def render_markdown(summary: Mapping[str, Any]) -> str:
    """Return the report.md text of a summary (as written to summary.json)."""
    if 'robot' in summary:
        return _urdf_robot_md(summary)
    lines = ['# biped_control report', '',
             'Reproduction of Bharadwaj & Prateek (2019), "Kinematics and Dynamics of Lower Body '
             'of Autonomous Humanoid Biped Robot": the recorded run (figs. 8–12), static '
             'holding torques, the workspace and the discussion measured. Every number is '
             f'in `{SUMMARY_FILE}` (SI units).', '',
             f"Generated {summary['generated']} from the parameters in "
             f"`{summary['params_file']}`.", '']
    if 'run' in summary:
        lines += _run_md(summary['run'])
    else:
        lines += ['## Recorded run (paper §VI, figs. 8–12)', '',
                  'Not in this report: run `biped_report BAG -o OUT` on a bag written by '
                  '`bag_recorder`.', '']
    if 'motion' in summary:
        lines += _motion_md(summary['motion'])
    if 'joint_ranges' in summary:
        lines += _robot_md(summary['joint_ranges'])
    lines += _static_md(summary['static_torques'])
    if 'workspace' in summary:
        lines += _workspace_md(summary['workspace'])
    else:
        lines += ['## Workspace of each leg', '', 'Not in this report: run '
                  '`biped_report --workspace -o OUT`.', '']
    if 'study' in summary:
        lines += _study_md(summary['study'])
    else:
        lines += ['## The discussion, measured (paper §VII–VIII)', '',
                  'Not in this report: run `biped_report --study -o OUT`.', '']
    if 'gain_rule' in summary:
        lines += _gain_rule_md(summary['gain_rule'])
    lines += ['## Parameters', '', f"From `{summary['params_file']}`"
              + (' with the run\'s overrides' if summary.get('overrides_applied') else '')
              + '.', '', _parameters_md(summary['parameters']), '']
    return '\n'.join(lines)
