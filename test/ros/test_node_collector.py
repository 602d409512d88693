"""
A node process spins with its start-up objects frozen (biped_control.process.collector).

A node run by :func:`biped_control.ros.runner.run_node`, as every node of the package is,
reports from its first timer callback how many objects the collector skips, then is stopped
with Ctrl-C.
"""

from __future__ import annotations

import subprocess
import sys

from helpers import REPO

_NODE = '''
import gc, os, signal, sys
import rclpy.node
from biped_control.ros.runner import run_node

class Probe(rclpy.node.Node):
    def __init__(self):
        super().__init__('collector_probe')
        self.create_timer(0.05, self.report)

    def report(self):
        print('frozen', gc.get_freeze_count(), flush=True)
        os.kill(os.getpid(), signal.SIGINT)        # Ctrl-C: the node's graceful stop

sys.exit(run_node(Probe, 'collector_probe', ['collector_probe']))
'''


def test_a_node_process_spins_with_its_start_up_objects_frozen():
    done = subprocess.run([sys.executable, '-c', _NODE], cwd=REPO, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 0, done.stdout + done.stderr
    frozen = int(done.stdout.split('frozen ')[1].split()[0])
    assert frozen > 10_000, done.stdout        # rclpy, numpy and the package's modules
