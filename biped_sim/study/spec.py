"""
A study's SPEC.yaml, validated and expanded into its list of trials (pure: no Ray, no MuJoCo).

A study sweeps settings of the closed loop. Every numeric field of the controller and plant
sections of the parameter file is a candidate axis (``natural_frequency_hz``,
``damping_ratio``, ``integral_gain``, ``model_mass_scale``, ``plant_mass_scale``,
``disturbance_amplitude`` — one amplitude on every joint —, ``timestep`` — the plant's and the
controller's —, ``torque_limit``, ...), and so is ``initial_error``, the half-width [rad] of
the uniform random offset of every joint's start from the plan. An axis is a list (a grid:
every combination of the grid axes is run), a range with a count ``{low, high, num, log}``
(a grid of num evenly or, with log, geometrically spaced values), or a range ``{low, high,
log}`` drawn ``samples`` times, as Ray Tune's ``grid_search`` and its random search: the grid
is repeated ``samples`` times with fresh draws of the drawn axes. Every trial is then
repeated for each of ``seeds``.

Reproducibility follows Drake's MonteCarloSimulation: the whole trial list — the drawn values
and each trial's seed — is made here, in the driver, from ``sampler_seed``, before anything
runs; a trial's own randomness (its initial offset) comes from a generator of its seed only.
So the same spec gives the same trials, and the same table, whatever runs them.

A bad spec is a :class:`SpecError` (a ConfigError: the tools exit 2) whose one line names the
field.
"""

from __future__ import annotations

import dataclasses
import difflib
import hashlib
import itertools
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from biped_control.config import (
    BipedConfig, ConfigError, ControllerConfig, PlantConfig, load_config, with_changes)

#: Engines a study can run its trials on.
ENGINES = ('closed_loop', 'pipeline')
#: The axis that is not a field of a section: half-width [rad] of the random start offset.
INITIAL_ERROR = 'initial_error'
#: Hold after the sweep in the default duration, as the discussion study's [s].
DEFAULT_HOLD = 2.0
#: Largest initial offset an axis may ask for [rad].
MAX_INITIAL_ERROR = 0.5

#: Top-level keys of a spec with their meaning (the error for an unknown key lists them).
SPEC_KEYS = {
    'name': 'a short name (default: the file name)',
    'description': 'one sentence for study.md',
    'params_file': 'ROS parameter file the trials start from (default: the package biped.yaml)',
    'engine': "closed_loop (in process, default) or pipeline (the three ROS nodes)",
    'axes': 'mapping axis -> list of values, {low, high, num, log} or {low, high, log}',
    'samples': 'draws of the range axes (default 1)',
    'seeds': 'number of seeds 0..N-1, or a list of seeds (default 1)',
    'sampler_seed': 'seed of the draws of the range axes (default 0)',
    'duration': 'simulated seconds per trial (default: the sweep + 2 s hold)',
    'max_retries': 'retries of a trial that raised or timed out (default 1)',
    'timeout': 'wall seconds a trial may take (default 120)',
    'batch_size': 'trials per Ray task, 0: chosen from the trial count (default 0)',
    'settle_window': 'the last seconds, after the sweep, in which a stable run has settled '
                     '(default 0.5)',
    'settle_tolerance': 'peak-to-peak error [rad] a settled joint stays within (default 1e-3)',
}


class SpecError(ConfigError):
    """A study spec is invalid; the message is one line naming the field."""


def _sections() -> dict[str, tuple[str, ...]]:
    """Axis name -> the sections ('controller', 'plant') whose numeric field it sets."""
    axes: dict[str, list[str]] = {}
    for section, cls in (('controller', ControllerConfig), ('plant', PlantConfig)):
        for f in dataclasses.fields(cls):
            if f.metadata['kind'] in ('float', 'int', 'float_list', 'float_per_joint'):
                axes.setdefault(f.name, []).append(section)
    return {name: tuple(sections) for name, sections in axes.items()}


#: Every axis a spec may name, and the sections each one sets (``timestep`` sets both).
AXIS_SECTIONS = _sections()
AXIS_NAMES = (*AXIS_SECTIONS, INITIAL_ERROR)


@dataclass(frozen=True)
class Axis:
    """One swept setting: a list of values (grid) or a range drawn at random."""

    name: str
    values: tuple[float, ...] = ()     # the grid, when a list
    low: float = math.nan              # the range, when drawn
    high: float = math.nan
    log: bool = False

    @property
    def is_grid(self) -> bool:
        """Whether the axis is a list of values (otherwise a range)."""
        return bool(self.values)


@dataclass(frozen=True)
class Trial:
    """One closed-loop run of a study: its number, its axis values (spec order), its seed."""

    index: int
    values: tuple[tuple[str, float], ...]
    seed: int

    def value(self, name: str) -> float:
        """Return the value of axis `name`."""
        return dict(self.values)[name]


@dataclass(frozen=True)
class StudySpec:
    """A validated study: its settings, its base configuration and every trial."""

    name: str
    description: str
    engine: str
    axes: tuple[Axis, ...]
    samples: int
    seeds: tuple[int, ...]
    sampler_seed: int
    duration: float
    max_retries: int
    timeout: float
    batch_size: int
    settle_window: float
    settle_tolerance: float
    params_file: Path | None
    config: BipedConfig
    trials: tuple[Trial, ...]

    @property
    def axis_names(self) -> tuple[str, ...]:
        """The axes in spec order (the columns of the results after `trial`)."""
        return tuple(axis.name for axis in self.axes)

    def digest(self) -> str:
        """SHA-256 of what decides the results: settings, configuration and every trial."""
        text = json.dumps({
            'engine': self.engine, 'duration': self.duration,
            'settle': [self.settle_window, self.settle_tolerance],
            'config': repr(self.config),
            'trials': [[t.index, [[n, float(v).hex()] for n, v in t.values], t.seed]
                       for t in self.trials]}, sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()


def trial_config(config: BipedConfig, trial: Trial) -> BipedConfig:
    """Return `config` with the trial's section values applied (validated as a file's)."""
    changes: dict[str, dict[str, Any]] = {'controller': {}, 'plant': {}}
    for name, value in trial.values:
        for section in AXIS_SECTIONS.get(name, ()):
            changes[section][name] = _field_value(section, name, value)
    return dataclasses.replace(
        config, controller=with_changes(config.controller, **changes['controller']),
        plant=with_changes(config.plant, **changes['plant']))


def initial_error(trial: Trial) -> float:
    """Return the trial's half-width [rad] of the random start offset (0: on the plan)."""
    return dict(trial.values).get(INITIAL_ERROR, 0.0)


def _field_value(section: str, name: str, value: float) -> Any:
    """Return the section field's value for an axis value (an amplitude: every joint)."""
    cls = ControllerConfig if section == 'controller' else PlantConfig
    f = next(f for f in dataclasses.fields(cls) if f.name == name)
    if f.metadata['kind'] == 'float_list':
        return (float(value),) * f.metadata['length']
    if f.metadata['kind'] == 'int':
        return int(value)
    return float(value)


def _number(field: str, value: Any) -> float:
    if isinstance(value, str):      # YAML 1.1 (PyYAML) reads 1e5 as a string: take it
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f'{field}: expected a number, got {value!r}')
    if not math.isfinite(value):
        raise SpecError(f'{field}: must be finite, got {value}')
    return float(value)


def _integer(field: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SpecError(f'{field}: expected a whole number, got {value!r}')
    if value < low:
        raise SpecError(f'{field}: must be >= {low}, got {value}')
    return value


def _positive(field: str, value: Any) -> float:
    number = _number(field, value)
    if not number > 0.0:
        raise SpecError(f'{field}: must be > 0, got {value}')
    return number


def _check_value(config: BipedConfig, field: str, name: str, value: float) -> None:
    """Refuse an axis value its section would refuse, with the spec's field name."""
    if name == INITIAL_ERROR:
        if not 0.0 <= value <= MAX_INITIAL_ERROR:
            raise SpecError(f'{field}: must be within 0..{MAX_INITIAL_ERROR} rad, got {value}')
        return
    probe = Trial(0, ((name, value),), 0)
    try:
        trial_config(config, probe)
    except ConfigError as err:
        raise SpecError(f'{field}: {str(err).split(": ", 1)[-1]}') from None


def _integer_axis(name: str) -> bool:
    return any(f.name == name and f.metadata['kind'] == 'int'
               for cls in (ControllerConfig, PlantConfig) for f in dataclasses.fields(cls))


def _axis(config: BipedConfig, name: str, body: Any) -> Axis:
    """Validate one entry of `axes`."""
    field = f'axes.{name}'
    if name not in AXIS_NAMES:
        close = difflib.get_close_matches(name, AXIS_NAMES, n=1)
        hint = f'; did you mean {close[0]}?' if close else ''
        raise SpecError(f'{field}: not a numeric setting of the controller or plant section'
                        f'{hint}')
    if isinstance(body, list):
        if not body:
            raise SpecError(f'{field}: the list of values is empty')
        values = []
        for i, item in enumerate(body):
            value = _number(f'{field}[{i}]', item)
            if _integer_axis(name) and value != int(value):
                raise SpecError(f'{field}[{i}]: expected a whole number, got {item!r}')
            _check_value(config, f'{field}[{i}]', name, value)
            values.append(value)
        if len(set(values)) != len(values):
            raise SpecError(f'{field}: a value is repeated')
        return Axis(name, values=tuple(values))
    if isinstance(body, dict):
        unknown = sorted(set(body) - {'low', 'high', 'log', 'num'})
        if unknown:
            raise SpecError(f'{field}.{unknown[0]}: unknown key (a range has low, high, log, '
                            'num)')
        for key in ('low', 'high'):
            if key not in body:
                raise SpecError(f'{field}.{key}: missing (a range needs low and high)')
        low, high = _number(f'{field}.low', body['low']), _number(f'{field}.high', body['high'])
        log = body.get('log', False)
        if not isinstance(log, bool):
            raise SpecError(f'{field}.log: expected true or false, got {log!r}')
        if not low < high:
            raise SpecError(f'{field}.high: must be above low ({low:g}), got {high:g}')
        if log and not low > 0.0:
            raise SpecError(f'{field}.low: must be > 0 for a log range, got {low:g}')
        _check_value(config, f'{field}.low', name, low)
        _check_value(config, f'{field}.high', name, high)
        if 'num' in body:       # num evenly spaced values from low to high: a grid
            num = _integer(f'{field}.num', body['num'], 2)
            space = np.geomspace if log else np.linspace
            # To 12 digits: 1.0 and 0.85 rather than 0.9999999999999999 and 0.8500000000000001.
            values = tuple(float(f'{v:.12g}') for v in space(low, high, num))
            if _integer_axis(name):
                values = tuple(sorted({float(round(v)) for v in values}))
            return Axis(name, values=values)
        if _integer_axis(name):
            raise SpecError(f'{field}: a whole-number setting takes a list or a range with num')
        return Axis(name, low=low, high=high, log=log)
    raise SpecError(f'{field}: expected a list of values or a range {{low, high, log}}, got '
                    f'{body!r}')


def _draw(axis: Axis, rng: np.random.Generator) -> float:
    """One value of a range axis: uniform, or log-uniform."""
    if axis.log:
        return float(math.exp(rng.uniform(math.log(axis.low), math.log(axis.high))))
    return float(rng.uniform(axis.low, axis.high))


def expand_trials(axes: tuple[Axis, ...], samples: int, seeds: tuple[int, ...],
                  sampler_seed: int) -> tuple[Trial, ...]:
    """
    Return every trial: for each sample, each grid point, each seed, numbered from 0.

    The range axes are drawn once per sample and grid point, in that order, from one
    generator seeded by `sampler_seed`; the grid runs through its lists in spec order (the
    last axis fastest), as itertools.product.
    """
    rng = np.random.Generator(np.random.PCG64(sampler_seed))
    grid = [axis for axis in axes if axis.is_grid]
    drawn = [axis for axis in axes if not axis.is_grid]
    trials = []
    for _ in range(samples):
        for point in itertools.product(*(axis.values for axis in grid)):
            values = dict(zip((axis.name for axis in grid), point))
            values.update({axis.name: _draw(axis, rng) for axis in drawn})
            ordered = tuple((axis.name, values[axis.name]) for axis in axes)
            first = len(trials)
            trials.extend(Trial(first + k, ordered, seed) for k, seed in enumerate(seeds))
    return tuple(trials)


def _seeds(value: Any) -> tuple[int, ...]:
    if isinstance(value, list):
        if not value:
            raise SpecError('seeds: the list is empty')
        seeds = tuple(_integer(f'seeds[{i}]', s, 0) for i, s in enumerate(value))
        if len(set(seeds)) != len(seeds):
            raise SpecError('seeds: a seed is repeated')
        return seeds
    return tuple(range(_integer('seeds', value, 1)))


def parse_spec(data: Any, *, name: str = 'study', base_dir: Path | None = None) -> StudySpec:
    """
    Validate a spec (the parsed YAML mapping) and expand it into its trials.

    `name` is the default name; a relative ``params_file`` is relative to `base_dir`.
    """
    if not isinstance(data, dict):
        raise SpecError(f'spec: expected a mapping of settings, got {type(data).__name__}')
    for key in data:
        if key not in SPEC_KEYS:
            close = difflib.get_close_matches(str(key), SPEC_KEYS, n=1)
            hint = f'; did you mean {close[0]}?' if close else \
                f" (known: {', '.join(SPEC_KEYS)})"
            raise SpecError(f'{key}: unknown setting of a study spec{hint}')
    params_file = data.get('params_file')
    if params_file is not None:
        if not isinstance(params_file, str):
            raise SpecError(f'params_file: expected a path, got {params_file!r}')
        params_file = Path(params_file)
        if not params_file.is_absolute() and base_dir is not None:
            params_file = base_dir / params_file
    try:
        config = load_config(params_file)
    except ConfigError as err:
        raise SpecError(f'params_file: {err}') from None
    if config.controller.per_joint_gains:
        raise SpecError('params_file: natural_frequency_hz and damping_ratio are given per '
                        'joint; a study and its stability limits take one value for every '
                        'joint')
    engine = data.get('engine', 'closed_loop')
    if engine not in ENGINES:
        raise SpecError(f"engine: must be one of {', '.join(ENGINES)}, got {engine!r}")
    body = data.get('axes')
    if not isinstance(body, dict) or not body:
        raise SpecError('axes: expected a mapping of at least one axis to its values')
    axes = tuple(_axis(config, str(axis), values) for axis, values in body.items())
    for axis in axes:
        if engine == 'pipeline' and axis.name == INITIAL_ERROR \
                and (not axis.is_grid or any(axis.values)):
            raise SpecError(f'axes.{INITIAL_ERROR}: the pipeline engine starts every trial on '
                            'the plan')
    has_range = any(not axis.is_grid for axis in axes)
    samples = _integer('samples', data.get('samples', 1), 1)
    if samples > 1 and not has_range:
        raise SpecError('samples: needs a range axis {low, high} to draw (the axes are lists)')
    sweep_end = config.planner.sweep_start_time + config.planner.sweep_duration
    duration = _positive('duration', data.get('duration', sweep_end + DEFAULT_HOLD))
    settle_window = _positive('settle_window', data.get('settle_window', 0.5))
    # Stability is judged in the hold after the sweep: the error of a moving plan varies.
    if duration < sweep_end + settle_window:
        raise SpecError(f'duration: must hold the end of the sweep ({sweep_end:g} s) for the '
                        f'settle_window ({settle_window:g} s), got {duration:g}')
    description = data.get('description', '')
    if not isinstance(description, str):
        raise SpecError(f'description: expected a sentence, got {description!r}')
    study_name = data.get('name', name)
    if not isinstance(study_name, str) or not study_name:
        raise SpecError(f'name: expected a name, got {study_name!r}')
    seeds = _seeds(data.get('seeds', 1))
    sampler_seed = _integer('sampler_seed', data.get('sampler_seed', 0), 0)
    return StudySpec(
        name=study_name, description=description, engine=engine, axes=axes, samples=samples,
        seeds=seeds, sampler_seed=sampler_seed, duration=duration,
        max_retries=_integer('max_retries', data.get('max_retries', 1), 0),
        timeout=_positive('timeout', data.get('timeout', 120.0)),
        batch_size=_integer('batch_size', data.get('batch_size', 0), 0),
        settle_window=settle_window,
        settle_tolerance=_positive('settle_tolerance', data.get('settle_tolerance', 1e-3)),
        params_file=params_file, config=config,
        trials=expand_trials(axes, samples, seeds, sampler_seed))


def load_spec(path: str | Path, overrides: Mapping[str, Any] | None = None) -> StudySpec:
    """Read and validate SPEC.yaml (`overrides` replace its top-level settings)."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise SpecError(f'{path}: cannot read the spec ({err.strerror})') from None
    except yaml.YAMLError as err:
        raise SpecError(f'{path}: not valid YAML ({" ".join(str(err).split())})') from None
    if isinstance(data, dict) and overrides:
        data = {**data, **overrides}
    return parse_spec(data, name=path.stem, base_dir=path.parent)
