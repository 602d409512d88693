"""
A YAML file a user names, read so that every way it can be bad is one line naming the file.

Parameter files, a bag's `metadata.yaml`: the tools and nodes report a file they cannot use in
one line and exit, never with a traceback. A file can be unreadable (missing, a directory, no
permission), not text (binary or another encoding: YAML is UTF-8 here, as in rcl), or not
YAML; :func:`read_yaml` raises :class:`YamlFileError` for each, saying which and where.
Pure: no rclpy.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml


class YamlFileError(ValueError):
    """A YAML file cannot be read or parsed; the message is one line naming the file."""


def _yaml_problem(err: yaml.YAMLError) -> str:
    """Return where and what a YAML error is, in one line (` at line 3 (...)`)."""
    mark = getattr(err, 'problem_mark', None)
    if mark is not None:
        where = f' at line {mark.line + 1}'
    elif getattr(err, 'position', None) is not None:     # a ReaderError: a bad character
        where = f' at character {err.position}'
    else:
        where = ''
    problem = getattr(err, 'problem', None) or getattr(err, 'reason', None) or 'syntax error'
    return f'{where} ({" ".join(str(problem).split())})'


def read_yaml(path: str | Path, what: str, loader: type = yaml.SafeLoader) -> Any:
    """
    Return the YAML document of the file `path`, parsed with `loader`.

    `what` names the kind of file in the messages (``'parameter file'``). Raises
    :class:`YamlFileError`: ``PATH: cannot read parameter file (No such file or directory)``,
    ``PATH: not a parameter file: not UTF-8 text (byte 0xa9 at offset 0)`` or ``PATH: not
    valid YAML at line 2 (...)``.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as err:
        raise YamlFileError(f'{path}: cannot read {what} ({err.strerror})') from None
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as err:
        raise YamlFileError(f'{path}: not a {what}: not UTF-8 text (byte '
                            f'0x{data[err.start]:02x} at offset {err.start})') from None
    try:
        return yaml.load(text, Loader=loader)
    except yaml.YAMLError as err:
        raise YamlFileError(f'{path}: not valid YAML{_yaml_problem(err)}') from None
