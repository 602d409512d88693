"""
The results table of a study: one row per trial, appended to results.csv as trials finish.

Rows are appended and flushed as they come, so an interrupted study keeps every row it had;
:func:`finish_table` then rewrites the file sorted by trial (atomically) and writes
results.parquet beside it where pyarrow is installed. Floats are written in Python's shortest
round-trip form, so a table read back has the very numbers that were computed, and two
studies of the same spec give the same file whatever order their trials finished in (the
wall time apart).
"""

from __future__ import annotations

import csv
import os
from pathlib import Path
from typing import Any, Iterable

from biped_control.config import ConfigError
from biped_sim.study.spec import StudySpec

RESULTS_CSV = 'results.csv'
RESULTS_PARQUET = 'results.parquet'
#: Columns after the per-joint RMS; the wall time is the one that differs between runs.
TAIL_COLUMNS = ('peak_torque_Nm', 'wall_s', 'attempts', 'error')


class ResultsError(ConfigError):
    """results.csv cannot be resumed (another spec's, or not a study's table): exit 2."""


def columns(spec: StudySpec) -> list[str]:
    """Every column of the study's table, in order."""
    joints = spec.config.robot.joint_names
    return ['trial', *spec.axis_names, 'seed', 'status', 'stable', 'worst_final_mrad',
            'worst_max_mrad', *(f'rms_mrad_{name}' for name in joints), *TAIL_COLUMNS]


def _text(value: Any) -> str:
    """Format a cell: floats in shortest round-trip form, booleans true/false, None empty."""
    if value is None:
        return ''
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _value(column: str, text: str) -> Any:
    """Parse a cell read back into the type of its column."""
    if text == '':
        return None
    if column in ('trial', 'seed', 'attempts'):
        return int(text)
    if column == 'stable':
        return text == 'true'
    if column in ('status', 'error'):
        return text
    return float(text)


def _drop_cut_line(path: Path) -> None:
    """Cut a last line that a kill left without its newline, so that new rows start clean."""
    with open(path, 'rb+') as stream:
        data = stream.read()
        if data and not data.endswith(b'\n'):
            stream.truncate(data.rfind(b'\n') + 1)


class ResultsWriter:
    """Appends rows to results.csv, writing the header first when the file is new."""

    def __init__(self, path: Path, header: list[str]) -> None:
        """Open `path` for appending rows with the columns `header`."""
        self.path = path
        self.header = header
        new = not path.exists() or path.stat().st_size == 0
        if not new:
            _drop_cut_line(path)
        self._file = open(path, 'a', newline='', encoding='utf-8')
        self._csv = csv.writer(self._file)
        if new:
            self._csv.writerow(header)
            self._file.flush()

    def write(self, rows: Iterable[dict[str, Any]]) -> None:
        """Append `rows` (dicts by column; missing cells empty) and flush them to disk."""
        for row in rows:
            self._csv.writerow([_text(row.get(column)) for column in self.header])
        self._file.flush()
        os.fsync(self._file.fileno())

    def close(self) -> None:
        """Close the file."""
        self._file.close()


def read_table(path: Path, header: list[str] | None = None) -> list[dict[str, Any]]:
    """
    Read results.csv into rows; with `header`, refuse a table with other columns.

    A last line cut short by a kill (fewer cells than the header) is dropped.
    """
    with open(path, newline='', encoding='utf-8') as stream:
        lines = list(csv.reader(stream))
    if not lines:
        return []
    found = lines[0]
    if header is not None and found != header:
        raise ResultsError(f'{path}: its columns are not this spec\'s (was it made by another '
                           'spec?)')
    return [{column: _value(column, text) for column, text in zip(found, line)}
            for line in lines[1:] if len(line) == len(found)]


def finish_table(path: Path, header: list[str]) -> list[dict[str, Any]]:
    """
    Rewrite results.csv sorted by trial, one row per trial (the last written wins).

    Also writes results.parquet beside it where pyarrow is installed. Returns the rows.
    """
    by_trial = {row['trial']: row for row in read_table(path, header)}
    rows = [by_trial[index] for index in sorted(by_trial)]
    partial = path.with_suffix('.csv.tmp')
    with open(partial, 'w', newline='', encoding='utf-8') as stream:
        writer = csv.writer(stream)
        writer.writerow(header)
        for row in rows:
            writer.writerow([_text(row.get(column)) for column in header])
        stream.flush()
        os.fsync(stream.fileno())
    os.replace(partial, path)
    write_parquet(path.with_name(RESULTS_PARQUET), header, rows)
    return rows


def write_parquet(path: Path, header: list[str], rows: list[dict[str, Any]]) -> bool:
    """Write the rows as Parquet where pyarrow is installed; return whether it was written."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    types = {'trial': pa.int64(), 'seed': pa.int64(), 'attempts': pa.int64(),
             'stable': pa.bool_(), 'status': pa.string(), 'error': pa.string()}
    table = pa.table({column: pa.array([row.get(column) for row in rows],
                                       type=types.get(column, pa.float64()))
                      for column in header})
    pq.write_table(table, path)
    return True
