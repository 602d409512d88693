"""
The exit codes of every executable of the package: nodes, launchers and tools alike.

0 done, 1 failure at run time, 2 bad usage or configuration, 130 interrupted (Ctrl-C), the
conventions of ros2cli and of POSIX shells, so that scripts can tell a bad setting from a run
that failed.
"""

EXIT_OK = 0
EXIT_FAILURE = 1
EXIT_USAGE = 2
EXIT_INTERRUPTED = 130
