"""
The command-line tools on the simulator, one module per executable (its `main`).

`biped_closed_loop`, `biped_floating`, `biped_report` and `biped_study` (their entry points
in setup.py).
"""
