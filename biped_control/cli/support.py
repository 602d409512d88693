"""Command-line plumbing shared by the package's tools (argument errors in one line)."""

from __future__ import annotations

import argparse
import math
from typing import NoReturn


class UsageError(Exception):
    """A bad command-line argument or parameter file (the tools exit with code 2)."""


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line (no usage block), raised as UsageError."""

    def error(self, message: str) -> NoReturn:
        raise UsageError(f'{message} (see --help)')


def sample_count(text: str) -> int:
    """Parse a sample count such as ``100000`` or ``1e6``: a whole number >= 1."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'expected a number, got {text!r}') from None
    if not math.isfinite(value) or value < 1 or value != int(value):
        raise argparse.ArgumentTypeError(f'expected a whole number >= 1, got {text!r}')
    return int(value)
