"""
Real-time settings of the plant (realtime mode) and the controller, on real processes.

`realtime_priority`: the truth is the kernel's own record of each thread's policy
(`os.sched_getscheduler` on every thread in /proc/PID/task). Whether this machine grants
SCHED_FIFO at all is found out first in a throwaway process: if it does, every thread of the
node must be FIFO; if not, the node must say so and keep normal scheduling.

`cpu_latency_us`: the truth is the kernel's effective PM QoS CPU latency bound, read back
from /dev/cpu_dma_latency: the node's bound while it runs, the previous value once it ended.
Where the device cannot be written, the node must say so and run on.
"""

import os
import subprocess
import sys

import pytest
from helpers.ros_harness import processes

from biped_control.process.scheduling import CPU_LATENCY_DEVICE, current_cpu_latency

PRIORITY = 5
DISCOVERY = 10.0       # s (wall), start-up of a node on a loaded machine

# Serial: realtime runs whose deadlines a test beside them would stretch.
pytestmark = [pytest.mark.timeout(60), pytest.mark.serial]


def _fifo_permitted() -> bool:
    probe = subprocess.run(
        [sys.executable, '-c', 'import os; os.sched_setscheduler(0, os.SCHED_FIFO, '
         f'os.sched_param({PRIORITY}))'], capture_output=True, timeout=30)
    return probe.returncode == 0


def _policies(pid: int) -> set[int]:
    return {os.sched_getscheduler(int(tid)) for tid in os.listdir(f'/proc/{pid}/task')}


def _rules(**params: object) -> list[str]:
    args = ['--ros-args', '--params-file', 'config/biped.yaml']
    for name, value in params.items():
        args += ['-p', f'{name}:={value}']
    return args


@pytest.mark.parametrize('module, params', [
    ('biped_sim.plant_node', {'mode': 'realtime', 'controller_wait': 0.0}),
    ('biped_control.ros.controller_node', {'plan_timeout': 0.0}),
], ids=['plant', 'controller'])
def test_node_runs_under_sched_fifo_when_permitted(module, params, tmp_path):
    permitted = _fifo_permitted()
    with processes(tmp_path) as start:
        node = start(module, *_rules(realtime_priority=PRIORITY, **params))
        if permitted:
            node.wait_for_log(f'SCHED_FIFO priority {PRIORITY}', DISCOVERY)
            assert _policies(node.proc.pid) == {os.SCHED_FIFO}
            assert os.sched_getparam(node.proc.pid).sched_priority == PRIORITY
        else:
            node.wait_for_log('not permitted', DISCOVERY)
            assert _policies(node.proc.pid) == {os.SCHED_OTHER}


def test_lockstep_plant_keeps_normal_scheduling(tmp_path):
    with processes(tmp_path) as start:
        plant = start('biped_sim.plant_node', *_rules(realtime_priority=PRIORITY))
        plant.wait_for_log('realtime mode only', DISCOVERY)
        assert _policies(plant.proc.pid) == {os.SCHED_OTHER}


def _cpu_latency_permitted() -> bool:
    return os.access(CPU_LATENCY_DEVICE, os.W_OK | os.R_OK)


@pytest.mark.parametrize('module, params', [
    ('biped_sim.plant_node', {'mode': 'realtime', 'controller_wait': 0.0}),
    ('biped_control.ros.controller_node', {'plan_timeout': 0.0}),
], ids=['plant', 'controller'])
def test_node_holds_its_cpu_latency_bound_while_it_runs(module, params, tmp_path):
    bound = 7              # us: not a value the machine holds by itself
    permitted = _cpu_latency_permitted()
    before = current_cpu_latency() if permitted else None
    with processes(tmp_path) as start:
        node = start(module, *_rules(cpu_latency_us=bound, **params))
        if permitted:
            node.wait_for_log(f'bounded to {bound} us', DISCOVERY)
            assert current_cpu_latency() == min(bound, before)
            assert node.stop() == 0
            assert current_cpu_latency() == before
        else:
            node.wait_for_log('cannot request a CPU wake-up latency', DISCOVERY)


def test_lockstep_plant_makes_no_cpu_latency_request(tmp_path):
    with processes(tmp_path) as start:
        plant = start('biped_sim.plant_node', *_rules(cpu_latency_us=7))
        plant.wait_for_log('cpu_latency_us applies to realtime mode only', DISCOVERY)


def test_cpu_latency_request_refuses_a_negative_bound():
    from biped_control.process.scheduling import CpuLatencyRequest
    with pytest.raises(ValueError, match='>= 0'):
        CpuLatencyRequest(-1)
