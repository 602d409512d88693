"""
bench/stress_lockstep.py tells false peer losses from a run's normal end (no DDS here).

The loaded runs themselves are the script's (``--runs 20 --busy 2``); this checks only how it
reads a launch's merged output: the loss lines before the plant's last step count, the
controller's silence after it does not.
"""

import sys

from helpers import REPO

sys.path.insert(0, str(REPO / 'bench'))
import stress_lockstep  # noqa: E402  (a script of bench/, not a package)

_START = ('[mujoco_plant] [INFO] [1.0] [mujoco_plant]: starting at the plan\'s first knot, '
          't = 0; controller matched after 0.21 s\n')
_END = ('[mujoco_plant] [INFO] [9.0] [mujoco_plant]: end_time reached at t = 3.000 s: '
        'real-time factor 0.53 (sim 3.000 s in wall 5.627 s, 3000 steps)\n')


def test_a_clean_run_has_no_loss_even_with_its_end():
    after = ('[computed_torque_controller] [WARN] [9.1] [computed_torque_controller]: plant '
             '/mujoco_plant lost: it left the graph\n')
    losses, holds, lines = stress_lockstep.classify(_START + _END + after)
    assert sum(losses.values()) == 0 and holds == 0 and lines == []


def test_losses_and_holds_before_the_end_are_counted():
    body = ('[mujoco_plant] [WARN] [2.0] [mujoco_plant]: controller /computed_torque_controller '
            'lost: its liveliness lease ran out\n'
            '[mujoco_plant] [WARN] [2.1] [mujoco_plant]: no command for 0.051 s: holding at '
            't = 0.500 s, sim time frozen, until the controller answers\n'
            '[mujoco_plant] [INFO] [2.2] [mujoco_plant]: no controller matched: passive '
            'dynamics (zero torque + damping) at real time x 1\n')
    summary = ('[mujoco_plant] [INFO] [9.1] [mujoco_plant]: run outages: holds 1 (0.051 s '
               'wall, sim time frozen; longest 0.051 s), controller losses 1\n')
    losses, holds, lines = stress_lockstep.classify(_START + body + _END + summary)
    assert losses['lost'] == 1 and losses['no controller matched'] == 1
    assert sum(losses.values()) == 2 and holds == 1 and len(lines) == 2
