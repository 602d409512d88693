"""
Where a node's parameters come from: every source, resolved in one documented order (no rclpy).

rcl merges parameter files so that a node's own section beats `/**` whatever the files'
order, and files plain `-p` rules under `/**`, where a file's node section beats them too: a
launch argument, a second `--params-file` or a `-p` next to a file was then silently lost.
The nodes therefore resolve their parameters themselves from their command line, later
sources winning:

1. the installed `config/biped.yaml`: `/**`, then the section of the node's kind (its default
   name), whatever the node is called or where it runs: a node started without a parameter
   file has the installed file's values;
2. every ``--params-file``, in command-line order; within a file, the sections whose name has
   a wildcard (`/**`, `*`) in file order, then the sections naming the node itself; a name
   without a leading slash is absolute (`mujoco_plant` is `/mujoco_plant`), as in rcl;
3. every ``-p [NODE:]NAME:=VALUE`` (the value in YAML, as rcl reads it), in command-line
   order; ``NODE`` is matched like a section name;
4. at run time, ``ros2 param set`` (the parameters a node declares dynamic).

Every name must be known: in a section or rule aimed at this node, a parameter of this node; in
a wildcard one, a parameter of some node of the package. A bad name, value or file is a
:class:`ParameterError` whose message is one line naming the parameter, the value, what is
expected and where it came from.
"""

from __future__ import annotations

import dataclasses
import difflib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator

import yaml

from biped_control.config import (
    NODE_SECTIONS, SHARED_SECTION, ConfigError, RobotDescription, build_section,
    default_config_path)
from biped_control.yaml_file import YamlFileError, read_yaml

#: Parameters every node has besides the schema's.
ROS_PARAMETERS = ('use_sim_time',)
_WRAPPER = 'ros__parameters'
_PARAM_FLAGS = ('-p', '--param')
_FILE_FLAG = '--params-file'
#: libyaml's loader where PyYAML has it: every node reads two files or more at start-up.
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


class ParameterError(ConfigError):
    """A node's parameter, parameter file or rule is invalid; reported in one line."""


@dataclass(frozen=True)
class Rule:
    """One ``-p [NODE:]NAME:=VALUE`` rule: `node` None aims it at every node."""

    node: str | None
    name: str
    value: Any
    text: str


@dataclass(frozen=True)
class CommandLine:
    """What a node's command line says about parameters, and what it leaves to rcl."""

    params_files: tuple[Path, ...] = ()
    rules: tuple[Rule, ...] = ()
    rcl_args: tuple[str, ...] = ()
    help: bool = False


def parse_command_line(argv: list[str]) -> CommandLine:
    """
    Split `argv` (``sys.argv`` shape) into parameter sources and the arguments rcl still gets.

    ``--params-file`` and ``-p`` inside ``--ros-args ... [--]`` are taken out (the node
    resolves them itself); remaps, log settings and the rest stay for rcl. ``-h`` or
    ``--help`` outside the ROS arguments asks for the usage.
    """
    files: list[Path] = []
    rules: list[Rule] = []
    rest: list[str] = argv[:1]
    wants_help = False
    in_ros_args = False
    args = iter(argv[1:])
    for arg in args:
        if arg == '--ros-args':
            in_ros_args = True
        elif arg == '--' and in_ros_args:
            in_ros_args = False
        elif in_ros_args and arg in (*_PARAM_FLAGS, _FILE_FLAG):
            value = next(args, None)
            if value is None:
                raise ParameterError(f'{arg}: expected a value after it')
            if arg == _FILE_FLAG:
                files.append(Path(value))
            else:
                rules.append(parse_rule(value))
            continue
        elif not in_ros_args and arg in ('-h', '--help'):
            wants_help = True
        rest.append(arg)
    return CommandLine(tuple(files), tuple(rules), tuple(rest), wants_help)


def parse_rule(text: str) -> Rule:
    """Parse ``[NODE:]NAME:=VALUE``; the value is YAML, as rcl reads a ``-p`` rule."""
    target, sep, raw = text.partition(':=')
    if not sep or not target:
        raise ParameterError(f'-p {text}: expected NAME:=VALUE')
    node, _, name = target.rpartition(':')
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError:
        raise ParameterError(f'-p {text}: the value is not valid YAML') from None
    if value is None:
        raise ParameterError(f'{name}: no value given (-p {text})')
    return Rule(node or None, name, value, text)


def read_params_file(path: Path) -> list[tuple[str, dict[str, Any]]]:
    """
    Read a ROS parameter file into its sections: [(node name, {parameter: value})].

    Nested namespaces (``r1: {ctc: {ros__parameters: ...}}``) become ``r1/ctc``. A missing,
    unreadable, binary or malformed file is a ParameterError naming the file and the problem
    (:func:`biped_control.yaml_file.read_yaml`).
    """
    try:
        raw = read_yaml(path, 'parameter file', _LOADER)
    except YamlFileError as err:
        raise ParameterError(str(err)) from None
    if not isinstance(raw, dict):
        raise ParameterError(f'{path}: expected a mapping of node names, got '
                             f'{type(raw).__name__}')
    return list(_sections(path, '', raw))


def _sections(path: Path, prefix: str, body: dict) -> Iterator[tuple[str, dict[str, Any]]]:
    for key, value in body.items():
        name = f'{prefix}/{key}' if prefix else str(key)
        if not isinstance(value, dict):
            raise ParameterError(f"{path}: section {name} must hold a '{_WRAPPER}' map")
        if _WRAPPER in value:
            if set(value) != {_WRAPPER} or not isinstance(value[_WRAPPER] or {}, dict):
                raise ParameterError(f"{path}: section {name} must hold exactly one "
                                     f"'{_WRAPPER}' map")
            yield name, dict(value[_WRAPPER] or {})
        else:
            yield from _sections(path, name, value)


def node_pattern(name: str) -> re.Pattern:
    """Return the regex of a node name in a parameter file: `/**` any depth, `*` one token."""
    tokens = name.strip('/').split('/')
    parts = []
    for token in tokens:
        if token == '**':
            parts.append('(?:/[^/]+)*')
        else:
            parts.append('/' + '[^/]+'.join(re.escape(p) for p in token.split('*')))
    return re.compile(''.join(parts))


def matches(name: str, fqn: str) -> bool:
    """Return whether section or rule target `name` applies to the node named `fqn`."""
    return node_pattern(name).fullmatch(fqn) is not None


def _fields(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


def node_parameter_names(kind: str) -> tuple[str, ...]:
    """Every parameter a node of `kind` (a key of NODE_SECTIONS) declares."""
    return (*ROS_PARAMETERS, *_fields(RobotDescription), *_fields(NODE_SECTIONS[kind]))


def package_parameter_names() -> set[str]:
    """Every parameter some node of the package declares."""
    return {name for kind in NODE_SECTIONS for name in node_parameter_names(kind)}


def _check_name(name: str, known: set[str], whose: str, source: str) -> None:
    if name in known:
        return
    close = difflib.get_close_matches(name, sorted(known), n=1)
    hint = f'; did you mean {close[0]}?' if close else ''
    raise ParameterError(f'{name}: unknown parameter of {whose} ({source}){hint}')


def describe_range(meta: dict[str, Any]) -> str:
    """Return the valid range of a schema field in words, e.g. ``> 0 and <= 1000``."""
    parts = []
    if meta['positive']:
        parts.append('> 0')
    elif meta['low'] is not None:
        parts.append(f">= {meta['low']:g}")
    if meta['high'] is not None:
        parts.append(f"<= {meta['high']:g}")
    if meta['choices']:
        parts.append(f"one of: {', '.join(meta['choices'])}")
    return ' and '.join(parts)


@dataclass
class Resolved:
    """A node's parameter values and, per name, the source its value came from."""

    values: dict[str, Any]
    sources: dict[str, str]
    #: The installed file's values of the shared section (the biped's joint_names).
    installed: dict[str, Any] = dataclasses.field(default_factory=dict)

    def set(self, name: str, value: Any, source: str) -> None:
        """Let `source` give parameter `name` its value (a later source wins)."""
        self.values[name] = value
        self.sources[name] = source


def resolve(command_line: CommandLine, kind: str, fqn: str,
            installed: Path | None = None) -> Resolved:
    """
    Resolve the parameters of the node `fqn` of `kind` from every source, in the order above.

    Returns the values of every parameter the node declares; the values are not yet checked
    against the schema (:func:`build_checked` does that, naming the source).
    """
    own = set(node_parameter_names(kind))
    everywhere = package_parameter_names()
    installed = installed or default_config_path()
    base = dict(read_params_file(installed))
    resolved = Resolved({}, {}, dict(base.get(SHARED_SECTION, {})))
    for section in (SHARED_SECTION, kind):
        for name, value in base.get(section, {}).items():
            resolved.set(name, value, f'{installed}')
    for path in command_line.params_files:
        sections = [(name, body) for name, body in read_params_file(path)
                    if matches(name, fqn)]
        sections.sort(key=lambda item: '*' not in item[0])   # stable: wildcards first
        for section, body in sections:
            wildcard = '*' in section
            for name, value in body.items():
                source = f'{path}, section {section}'
                _check_name(name, everywhere if wildcard else own,
                            'the package' if wildcard else fqn, source)
                if name in own:
                    resolved.set(name, value, source)
    for rule in command_line.rules:
        if rule.node is not None and not matches(rule.node, fqn):
            continue
        aimed = rule.node is not None and '*' not in rule.node
        source = f'-p {rule.text}'
        _check_name(rule.name, own if aimed else everywhere, fqn if aimed else 'the package',
                    source)
        if rule.name in own:
            resolved.set(rule.name, rule.value, source)
    missing = sorted(own - set(resolved.values))
    if missing:
        raise ParameterError(f'{missing[0]}: no value in {installed} nor anywhere else')
    return resolved


def build_checked(cls: type, section: str, resolved: Resolved) -> Any:
    """Validate the fields of config dataclass `cls` from `resolved`, naming the source."""
    names = _fields(cls)
    try:
        return build_section(cls, {name: resolved.values[name] for name in names}, section)
    except ConfigError as err:
        key = re.split(r'[\[:]', str(err), maxsplit=1)[0]
        source = resolved.sources.get(key)
        raise ParameterError(f'{err} (from {source})' if source else str(err)) from None


def build_robot(resolved: Resolved) -> RobotDescription:
    """
    Validate the shared robot description of `resolved`: the biped's, or its URDF robot's.

    With ``robot_description_file`` set, the URDF is read and its moving joints become the
    ``joint_names`` (:func:`biped_control.any_robot.selection.described`: the one place that
    says which robot runs); a ``joint_names`` other than the installed file's (the biped's,
    which a copy of that file carries too) must be those. A URDF the pipeline cannot drive
    is a ParameterError in one line.
    """
    description = build_checked(RobotDescription, SHARED_SECTION, resolved)
    if not (description.from_urdf or description.robot_joints or description.robot_hold):
        return description              # the paper's biped: no URDF to read
    from biped_control.any_robot.selection import UrdfError, described
    try:
        return described(description, joint_names_given=(
            list(description.joint_names) != list(resolved.installed.get('joint_names', ()))))
    except UrdfError as err:
        raise ParameterError(str(err)) from None


def check_ros_parameters(resolved: Resolved) -> None:
    """Validate the parameters every ROS node has (``use_sim_time``: a boolean)."""
    value = resolved.values['use_sim_time']
    if not isinstance(value, bool):
        raise ParameterError(f"use_sim_time: expected true or false, got {value!r} "
                             f"(from {resolved.sources['use_sim_time']})")
