"""
An unstable integral gain is refused: at start-up (exit 2) and by `ros2 param set`.

Truths: Routh-Hurwitz on the PID error dynamics ``s^3 + K_v s^2 + K_p s + K_i`` (stable iff
K_i < K_v K_p, computed here from the gains and checked on the polynomial's roots), the
controller's exit status and stderr, the answer of its set_parameters service and the real
`ros2 param`. Fails on the controller that took ``integral_gain:=1000000.0`` (the run ended
in MuJoCo's NaN warning with the joints 1e5 degrees past their limits, exit 0).
"""

from __future__ import annotations

import math
import subprocess

import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from helpers.ros_harness import probe_node, processes, wait_until
from helpers.node_args import refusal, ros_args

from biped_control.control import GAIN_MARGIN, check_integral_gain, integral_gain_limit

CONTROLLER = 'biped_control.ros.controller_node'
NODE = 'computed_torque_controller'
#: K_v K_p at the defaults (f_n = 10 Hz, zeta = 1): 2 (2 pi 10)^3 [1/s^3].
DEFAULT_LIMIT = 2.0 * (2.0 * math.pi * 10.0) ** 3

pytestmark = pytest.mark.timeout(120)


def _max_real_pole(natural_frequency_hz: float, damping_ratio: float, ki: float) -> float:
    wn = 2.0 * math.pi * natural_frequency_hz
    return float(np.roots([1.0, 2.0 * damping_ratio * wn, wn ** 2, ki]).real.max())


@pytest.mark.parametrize('f_n, zeta', [(10.0, 1.0), (4.0, 0.7), (30.0, 2.0)])
def test_the_limit_is_where_the_pid_error_dynamics_lose_stability(f_n, zeta):
    limit = integral_gain_limit(f_n, zeta)
    assert _max_real_pole(f_n, zeta, 0.99 * limit) < 0.0
    assert _max_real_pole(f_n, zeta, 1.01 * limit) > 0.0
    check_integral_gain(0.0, f_n, zeta)
    check_integral_gain(0.99 * GAIN_MARGIN * limit, f_n, zeta)
    with pytest.raises(ValueError, match=r'^integral_gain: '):
        check_integral_gain(GAIN_MARGIN * limit, f_n, zeta)


def test_the_message_names_the_parameter_and_the_limit():
    assert integral_gain_limit(10.0, 1.0) == pytest.approx(DEFAULT_LIMIT, rel=1e-12)
    with pytest.raises(ValueError) as refused:
        check_integral_gain(1e6, 10.0, 1.0)
    assert str(refused.value) == (
        'integral_gain: 1e+06 1/s^3 is not below 2.481e+05 1/s^3, 0.5 of the stability limit '
        'K_v K_p = 4.961e+05 1/s^3 of the PID error dynamics at natural_frequency_hz 10 Hz '
        'and damping_ratio 1 (Routh-Hurwitz: K_i < K_v K_p)')


def test_an_unstable_integral_gain_ends_the_controller_at_start_up_in_one_line():
    assert refusal(CONTROLLER, integral_gain=1000000.0).startswith(
        '[FATAL] parameter error: integral_gain: 1e+06 1/s^3 is not below 2.481e+05 1/s^3')


def _value(value: float) -> ParameterValue:
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)


def _set(node, client, **values: float) -> list[tuple[bool, str]]:
    request = SetParameters.Request(parameters=[
        ParameterMsg(name=name, value=_value(value)) for name, value in values.items()])
    future = client.call_async(request)
    wait_until(future.done, 10.0, 'the set_parameters response')
    return [(r.successful, r.reason) for r in future.result().results]


def _get(node, client, name: str) -> float:
    future = client.call_async(GetParameters.Request(names=[name]))
    wait_until(future.done, 10.0, 'the get_parameters response')
    return future.result().values[0].double_value


def test_a_run_time_change_to_an_unstable_integral_gain_is_refused(tmp_path):
    """Refused with the reason, the gain kept; lowering f_n under a K_i is refused too."""
    with processes(tmp_path) as start, probe_node('probe_integral_gain') as node:
        controller = start(CONTROLLER, *ros_args(plan_timeout=0.0, integral_gain=100.0))
        controller.wait_for_log('ready', timeout=60)
        setter = node.create_client(SetParameters, f'/{NODE}/set_parameters')
        getter = node.create_client(GetParameters, f'/{NODE}/get_parameters')
        assert setter.wait_for_service(timeout_sec=20.0)
        assert getter.wait_for_service(timeout_sec=20.0)
        refused = _set(node, setter, integral_gain=1000000.0)
        kept = _get(node, getter, 'integral_gain')
        # 100 1/s^3 is stable at 10 Hz, not at 0.3 Hz (limit 0.5 x 2 (2 pi 0.3)^3 = 6.7).
        slower = _set(node, setter, natural_frequency_hz=0.3)
        taken = _set(node, setter, integral_gain=2.0e5)
        assert controller.proc.poll() is None, controller.log()
        log = controller.log()
    assert refused == [(False, refused[0][1])]
    assert refused[0][1].startswith('integral_gain: 1e+06 1/s^3 is not below 2.481e+05 1/s^3')
    assert kept == 100.0
    assert not slower[0][0] and 'natural_frequency_hz 0.3 Hz' in slower[0][1], slower
    assert taken == [(True, '')]
    assert log.count('refused parameter change: integral_gain') == 2, log


@pytest.mark.slow
def test_ros2_param_set_of_an_unstable_integral_gain_is_refused(ros2_env, tmp_path):
    """The real `ros2 param set`: 'Setting parameter failed' with the limit; the node runs on."""
    from helpers.ros2_processes import commands

    def ros2_param(*args: str) -> str:
        done = subprocess.run(['ros2', 'param', *args], env=ros2_env, capture_output=True,
                              text=True, timeout=60)
        return done.stdout + done.stderr

    with commands(tmp_path, ros2_env) as start:
        node = start('ros2', 'run', 'biped_control', NODE, '--ros-args', '-p',
                     'plan_timeout:=0.0')
        node.wait_for_log('ready', timeout=60)
        refused = ros2_param('set', f'/{NODE}', 'integral_gain', '1000000.0')
        kept = ros2_param('get', f'/{NODE}', 'integral_gain')
        running = node.proc.poll() is None
    assert 'Setting parameter failed' in refused, refused
    assert '2.481e+05 1/s^3' in refused and 'K_v K_p = 4.961e+05' in refused, refused
    assert 'Double value is: 0.0' in kept, kept
    assert running
