"""
The run info: facts about a recorded run that the bag cannot hold, in a JSON file beside it.

`biped_launch --record` writes it into the bag folder with :func:`write_run_info`; the report
reads it with :func:`read_run_info` to state the run's mode and to load the parameters the
run used. The file is one JSON object::

    {"mode": "lockstep", "duration": 6.0, "params_file": "/path/biped.yaml",
     "overrides": ["name:=value", ...]}

``duration`` is null for a run stopped by hand. Other keys (in a file written by hand) are
kept in the report as they are.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

from biped_control.report.errors import ReportError
from biped_control.report.files import write_text_atomic

#: The run info's file name, in the bag folder (or beside it).
RUN_INFO_FILE = 'run.json'


def write_run_info(folder: Path, *, mode: str, duration: float | None, params_file: Path,
                   overrides: Sequence[str]) -> Path:
    """Write RUN_INFO_FILE into `folder` (atomically) and return its path."""
    info = {'mode': mode, 'duration': duration, 'params_file': str(params_file),
            'overrides': list(overrides)}
    return write_text_atomic(Path(folder) / RUN_INFO_FILE, json.dumps(info, indent=2) + '\n')


def read_run_info(bag: Path | None, path: Path | None = None) -> tuple[dict | None, Path | None]:
    """
    Read the run info: `path` if given, else BAG/RUN_INFO_FILE, else RUN_INFO_FILE beside BAG.

    Returns (info, the file read) or (None, None) when there is none; a file that is not a
    JSON object raises ReportError.
    """
    if path is None:
        candidates = [] if bag is None else [bag / RUN_INFO_FILE, bag.parent / RUN_INFO_FILE]
        path = next((c for c in candidates if c.is_file()), None)
        if path is None:
            return None, None
    try:
        info = json.loads(Path(path).read_text(encoding='utf-8'))
    except OSError as err:
        raise ReportError(f'{path}: cannot read the run info ({err.strerror})') from err
    except json.JSONDecodeError as err:
        raise ReportError(f'{path}: the run info is not valid JSON ({err})') from err
    if not isinstance(info, dict):
        raise ReportError(f'{path}: the run info must be a JSON object, got '
                          f'{type(info).__name__}')
    return info, Path(path)
