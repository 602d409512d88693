"""
A node stopped by SIGINT or SIGTERM first lets its readers catch up, then ends cleanly.

Real processes over Fast DDS: a publisher run by `run_node` sends a burst far larger than the
transport buffers (so that the reader needs repairs from the writer) and is signalled the
moment it has published; every message must still reach the reader in the test process.
Without the flush on stop (rclpy's default signal handling) about half of such a burst was
lost on this kind of machine, and recorded runs ended a few dozen steps early.
"""

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import UInt8MultiArray

from helpers import REPO
from helpers.ros_harness import probe_node, wait_until

HELPER = REPO / 'test' / 'helpers' / 'burst_publisher.py'
COUNT = 1000
SIZE = 100_000           # bytes per message: 100 MB in all
QOS = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_stopped_publisher_delivers_its_whole_burst(sig, tmp_path):
    received: set[int] = set()
    with probe_node('burst_reader') as node:
        node.create_subscription(UInt8MultiArray, 'burst',
                                 lambda msg: received.add(msg.layout.data_offset), QOS)
        log = open(tmp_path / 'burst_publisher.log', 'w+')
        proc = subprocess.Popen([sys.executable, '-u', str(HELPER), str(COUNT), str(SIZE)],
                                stdout=log, stderr=subprocess.STDOUT, text=True)
        try:
            wait_until(lambda: 'published' in Path(log.name).read_text(), 30.0,
                       'the burst to be published')
            proc.send_signal(sig)
            code = proc.wait(15.0)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
            log.close()
        output = Path(log.name).read_text()
        assert code == 0, output
        assert 'not every reader acknowledged' not in output
        # Acknowledged means in the reader's history: the executor takes it soon after.
        wait_until(lambda: len(received) == COUNT, 10.0, f'all {COUNT} messages (have '
                   f'{len(received)})')
    assert received == set(range(COUNT))


def test_first_signal_requests_the_stop_and_the_second_ends_the_process():
    """The stop request as a process sees it: flag first, exit 128 + signal on the second."""
    script = (
        'import os, signal, sys, time\n'
        'from biped_control.process.graceful_stop import STOP\n'
        'STOP.install()\n'
        'os.kill(os.getpid(), signal.SIGTERM)\n'
        'time.sleep(0.2)\n'
        'print("requested" if STOP.is_set() else "not requested", flush=True)\n'
        'os.kill(os.getpid(), signal.SIGINT)\n'
        'time.sleep(5.0)\n'
        'print("still running", flush=True)\n')
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=60)
    assert result.stdout.split() == ['requested'], result.stdout + result.stderr
    assert result.returncode == 128 + signal.SIGINT


def test_parent_death_signals_request_the_stop_however_often_they_come():
    """SIGHUP, once per thread of a dying launcher: a stop request, never "exit now"."""
    script = (
        'import os, signal, sys, time\n'
        'from biped_control.process.graceful_stop import PARENT_DEATH_SIGNAL, STOP\n'
        'STOP.install()\n'
        'for _ in range(5):\n'
        '    os.kill(os.getpid(), PARENT_DEATH_SIGNAL)\n'
        '    time.sleep(0.05)\n'
        'print("requested" if STOP.is_set() else "not requested", flush=True)\n'
        'print("still running", flush=True)\n')
    result = subprocess.run([sys.executable, '-c', script], capture_output=True, text=True,
                            timeout=60)
    assert result.stdout.split('\n')[:2] == ['requested', 'still running'], result.stderr
    assert result.returncode == 0


# A signal handler runs on top of whatever the main thread does, the previous handler
# included: the kernel delivers one SIGHUP per dying launcher thread. This child runs the
# handler as the first signal would, and on every function the handler calls it runs the
# handler again there, as a signal landing at that moment would.
_NESTED_SIGNALS = '''
import signal, sys
from biped_control.process.graceful_stop import STOP
STOP.install()
handler = signal.getsignal(signal.SIGHUP)
depth = [0]

def land_a_signal(frame, event, arg):
    if event == 'call' and depth[0] < 100:
        depth[0] += 1
        handler(signal.SIGHUP, None)

def first_signal():
    sys.setprofile(land_a_signal)
    try:
        handler(signal.SIGHUP, None)
    finally:
        sys.setprofile(None)

first_signal()
print('stopped' if STOP.is_set() else 'not stopped', flush=True)
'''


def test_signals_landing_inside_the_stop_handler_never_deadlock_it():
    # On a handler that takes a lock (threading.Event.set), a signal landing inside it
    # waited for that lock for good.
    try:
        result = subprocess.run([sys.executable, '-c', _NESTED_SIGNALS], capture_output=True,
                                text=True, timeout=30)
    except subprocess.TimeoutExpired:
        pytest.fail('the process hung: the stop handler deadlocked on a lock of its own')
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == 'stopped'
