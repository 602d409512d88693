"""
The test suite's shared helpers: processes over DDS, the real ROS 2 tools, parameters, runs.

The test directory is on ``sys.path`` (``pythonpath`` in setup.cfg's ``[tool:pytest]``), so
a test imports these as ``helpers.<module>`` from whichever folder it sits in.
"""

from pathlib import Path

#: The repository root, for paths to its files and a working directory for its processes.
REPO = Path(__file__).resolve().parents[2]
