"""
The parameters a report is made with: the run's parameter file, its overrides, the summary.

A bag records no parameters, so the report loads the parameter file the run used (named by
the run info, or given) and applies the run's ``name:=value`` overrides the way
``biped_launch -p`` gave them to the nodes.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import yaml

from biped_control.config import BipedConfig, default_config_path, load_config, with_changes
from biped_control.report.errors import ReportError


def apply_overrides(config: BipedConfig, overrides: Sequence[str]
                    ) -> tuple[BipedConfig, list[str], list[str]]:
    """
    Apply ``name:=value`` overrides (as given to ``biped_launch -p``) to `config`.

    Each name is looked up in the robot description and every node's settings; values are
    parsed as YAML, like ROS does. Returns (config, applied, ignored): names that no section
    knows (e.g. ``end_time``) are ignored and listed. A bad value raises ConfigError.
    """
    sections = {f.name: getattr(config, f.name) for f in dataclasses.fields(config)}
    applied, ignored = [], []
    for override in overrides:
        name, sep, text = str(override).partition(':=')
        if not sep:
            raise ReportError(f'override {override!r}: expected NAME:=VALUE')
        value = yaml.safe_load(text)
        owners = [key for key, section in sections.items()
                  if name in {f.name for f in dataclasses.fields(section)}]
        if not owners:
            ignored.append(str(override))
            continue
        for key in owners:
            sections[key] = with_changes(sections[key], **{name: value})
        applied.append(str(override))
    return BipedConfig(**sections), applied, ignored


def load_parameters(params_file: str | Path | None, info: dict | None, info_path: Path | None
                    ) -> tuple[Path, BipedConfig, list[str], list[str]]:
    """
    Find the parameter file and load it with the run info's ``overrides`` applied.

    The file is `params_file` if given, else the run info's ``params_file`` (relative to the
    run info's folder), else the package config. Returns (the file, the configuration, the
    overrides applied, the overrides ignored); raises ReportError or ConfigError.
    """
    if params_file is None and info is not None and info.get('params_file'):
        params_file = Path(info['params_file'])
        if not params_file.is_absolute() and info_path is not None:
            params_file = info_path.parent / params_file
    params_path = Path(params_file) if params_file is not None else default_config_path()
    config = load_config(params_path)
    overrides = info.get('overrides', []) if info is not None else []
    if not isinstance(overrides, list):
        raise ReportError(f'{info_path}: "overrides" must be a list of NAME:=VALUE strings')
    config, applied, ignored = apply_overrides(config, overrides)
    return params_path, config, applied, ignored


def _one_or_each(values: float | Sequence[float] | np.ndarray) -> float | list[float]:
    """Return a number as it is, a list (one value per joint) as floats; one-long: its value."""
    array = np.atleast_1d(np.asarray(values, dtype=float))
    return float(array[0]) if len(array) == 1 else [float(v) for v in array]


def parameters_summary(config: BipedConfig) -> dict[str, Any]:
    """Return the parameters a report states, units in the keys (SI; angles as named)."""
    # Imported here: the control law loads Pinocchio, which a report needs only once it runs.
    from biped_control.control import Gains

    robot, controller, plant, planner = (config.robot, config.controller, config.plant,
                                         config.planner)
    gains = Gains.from_natural_frequency(
        np.asarray(controller.natural_frequency_hz), np.asarray(controller.damping_ratio),
        n_joints=1)
    return {
        'link_lengths_m': list(robot.link_lengths),
        'link_masses_kg': list(robot.link_masses),
        'link_radius_m': robot.link_radius,
        'gravity_m_s2': robot.gravity,
        'joint_lower_limits_deg': list(robot.joint_lower_limits_deg),
        'joint_upper_limits_deg': list(robot.joint_upper_limits_deg),
        # One value for every joint, or a list of one per joint.
        'natural_frequency_hz': _one_or_each(controller.natural_frequency_hz),
        'damping_ratio': _one_or_each(controller.damping_ratio),
        'kp_1_s2': _one_or_each(gains.kp),
        'kv_1_s': _one_or_each(gains.kv),
        'integral_gain_1_s3': controller.integral_gain,
        'integral_limit_rad_s': controller.integral_limit,
        'torque_limit_Nm': controller.torque_limit,
        'model_mass_scale': controller.model_mass_scale,
        'mode': plant.mode,
        'timestep_s': plant.timestep,
        'real_time_factor_setting': plant.real_time_factor,
        'disturbance_amplitude_Nm': list(plant.disturbance_amplitude),
        'plant_mass_scale': plant.plant_mass_scale,
        # The paper's sweep runs every joint from its lower to its upper limit
        # (biped_control.scenarios.paper_sweep).
        'sweep_duration_s': planner.sweep_duration,
    }
