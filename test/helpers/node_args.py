"""
A node's command line from the package's parameter file, and its one-line refusal.

Every node reads ``config/biped.yaml`` then the `-p` overrides; a tuple becomes a ROS list
(``[1.0, 2.0]``). A node refusing a bad setting exits 2 with exactly one ``[FATAL]`` line on
stderr and no traceback: :func:`refusal` runs it and checks that.
"""

from __future__ import annotations

import subprocess
import sys

from helpers import REPO


def ros_args(**params: object) -> list[str]:
    """Return a node's `--ros-args`: the package's parameter file, then `-p` overrides."""
    args = ['--ros-args', '--params-file', str(REPO / 'config' / 'biped.yaml')]
    for name, value in params.items():
        text = '[' + ', '.join(map(repr, value)) + ']' if isinstance(value, tuple) else value
        args += ['-p', f'{name}:={text}']
    return args


def refusal(module: str, timeout: float = 60.0, **params: object) -> str:
    """Run node `module` with `params`; check it exits 2 in one [FATAL] line; return it."""
    proc = subprocess.run([sys.executable, '-m', module, *ros_args(**params)], cwd=REPO,
                          stdin=subprocess.DEVNULL, capture_output=True, text=True,
                          timeout=timeout)
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode == 2, proc.stderr
    assert len(lines) == 1 and lines[0].startswith('[FATAL] '), lines
    assert 'Traceback' not in proc.stdout + proc.stderr
    return lines[0]
