"""
Command-line plumbing shared by the package's tools: errors in one line, one set of exit codes.

The exit codes are those of :mod:`biped_control.contracts.exit_codes`.
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Callable, NoReturn

from biped_control.config import ConfigError
from biped_control.contracts.exit_codes import EXIT_FAILURE, EXIT_INTERRUPTED, EXIT_USAGE


class UsageError(Exception):
    """A bad command-line argument or parameter file (the tools exit with code 2)."""


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line (no usage block), raised as UsageError."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f'{message} (see --help)')


def finite_float(text: str) -> float:
    """Parse a finite float (an argparse ``type``); refuse text, NaN and infinities."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f'expected a finite number, got {text!r}')
    return value


def sample_count(text: str) -> int:
    """Parse a sample count such as ``100000`` or ``1e6``: a whole number >= 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value) or value < 1 or value != int(value):
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}')
    return int(value)


def run_tool(prog: str, parser: argparse.ArgumentParser, run: Callable[[Any], int],
             argv: Any = None, failures: tuple[type[BaseException], ...] = (OSError,)) -> int:
    """
    Parse `argv` with `parser` and return ``run(args)``, turning errors into exit codes.

    A usage or configuration error is one line on stderr and exit 2, an exception of
    `failures` one line and exit 1, Ctrl-C exit 130, ``--help`` exit 0: never a traceback.
    """
    try:
        try:
            args = parser.parse_args(argv)
        except SystemExit as done:   # --help
            return int(done.code or 0)
        return run(args)
    except (UsageError, ConfigError) as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    except failures as err:
        print(f'{prog}: error: {err}', file=sys.stderr)
        return EXIT_FAILURE
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
