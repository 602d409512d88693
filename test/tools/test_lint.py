"""
Static checks with the ament_python conventions: flake8 and pep257 (pydocstyle).

Both read their settings from setup.cfg (`[flake8]`, `[pydocstyle]`), the same settings a
developer gets by running `flake8` or `pydocstyle` from the repository root.
"""

import subprocess
import sys

import pytest

from helpers import REPO

# What the linters check, relative to the repository root (missing ones are skipped).
LINTED = ('biped_control', 'biped_sim', 'test', 'bench', 'launch', 'tools', 'setup.py')


def _targets():
    return [name for name in LINTED if (REPO / name).exists()]


def _run(module, *args):
    proc = subprocess.run(
        [sys.executable, '-m', module, '--config', 'setup.cfg', *args, *_targets()],
        cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
        text=True, timeout=300)
    return proc.returncode, proc.stdout


@pytest.mark.linter
def test_flake8():
    rc, output = _run('flake8')
    assert rc == 0, f'flake8 found problems (config: setup.cfg [flake8]):\n{output}'


@pytest.mark.linter
def test_pep257():
    rc, output = _run('pydocstyle')
    assert rc == 0, f'pydocstyle found problems (config: setup.cfg [pydocstyle]):\n{output}'
