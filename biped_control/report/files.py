"""
Atomic file writes: a report never leaves a half-written file behind.

Each file is written to a temporary file beside its target and renamed over it, so a failure
midway keeps whatever was there before; a folder of reports stays consistent file by file.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable


def write_atomic(path: Path, write: Callable[[Path], None]) -> Path:
    """
    Write `path` by calling ``write(tmp)`` on a temporary file beside it, then renaming it.

    A failure in `write` removes the temporary file and leaves any existing `path` as it was.
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        write(tmp)
        os.chmod(tmp, 0o644)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def write_text_atomic(path: Path, text: str) -> Path:
    """Write `text` (UTF-8) to `path` atomically."""
    return write_atomic(path, lambda tmp: tmp.write_text(text, encoding='utf-8'))
