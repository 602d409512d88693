"""
`biped_launch --view`: a live 3-D view of the running pipeline, in a real headless Chromium.

The real pipeline runs (lockstep) with ``--view PORT``; while it runs, ``/state`` gives the
newest state, whose sim time advances, every thread of the view runs at SCHED_IDLE (it
yields the CPU to the run's nodes), and a screenshot of the page shows both legs over the
checker floor, drawn from states it fetched during the run (the DOM says how many and the
sim time of the last). The launcher and the view end cleanly (exit 0) with the run. Then a
real-time run keeps its pace with the view as without it (within TOLERANCE): the view reads
best effort the plant's copy for viewers and takes a state only when a page asks, so the
loop never waits for it. (A lockstep run, which takes every core it can get, loses what the
view costs the machine, 1.4 % of a core unwatched here; on two cores that is not
measurable to 5 % from one run to the next.) On the floating base, with a scheduled push, the
view's state carries the marks of the robot's balance, and the page draws them: the contact
forces carry the robot's weight, the ZMP and the CoM's foot lie in the support polygon, and
the push is drawn, labelled, in the states of the steps it acts in and in none other. A
robot from its URDF (UR5, `--robot`) is drawn by its meshes, each state's bodies where the
plant's MuJoCo model puts them at the state's joint positions.
"""

import json
import os
import re
import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import mujoco
import numpy as np
import pytest
from PIL import Image

from biped_control.any_robot import load_urdf
from biped_control.floating.contact import support_margin
from biped_control.report.balance_marks import PUSH_RGB
from biped_control.report.motion_html import LEG_RGB, _FLOOR_RGB
from biped_control.report.robot_page import MESH_RGB
from biped_sim.any_robot_mjcf import urdf_spec
from helpers.example_robots import EXAMPLES
from helpers.browser import browse
from helpers.ros_harness import NodeProcess
from helpers.view_pixels import floating_problems, hue_pixels, near, view_problems

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900)]

WINDOW = (1000, 700)        # px
RUN_S = 60.0                # s of sim time: long enough to look at while it runs
RATE_RUN_S = 5.0            # s of sim time (and of wall time: real time) per run
TOLERANCE = 0.05            # of the real-time factor
RTF = re.compile(r'run summary: real-time factor ([0-9.]+)')


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(('127.0.0.1', 0))
        return probe.getsockname()[1]


def _state(port: int) -> dict:
    with urllib.request.urlopen(f'http://127.0.0.1:{port}/state', timeout=5) as reply:
        return json.loads(reply.read())


def _wait_for_state(port: int, launch: NodeProcess, timeout: float = 90.0) -> dict:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        assert launch.proc.poll() is None, f'biped_launch ended:\n{launch.log()[-3000:]}'
        try:
            state = _state(port)
            if state.get('poses'):
                return state
        except OSError:
            pass
        time.sleep(0.2)
    raise AssertionError(f'no state on port {port} within {timeout} s:\n{launch.log()[-3000:]}')


def _view_threads(launcher: int) -> dict[int, int]:
    """Return the scheduling policy of each thread of the launcher's biped_view child."""
    for stat in Path('/proc').glob('[0-9]*/stat'):
        try:
            parent = int(stat.read_text().rsplit(')', 1)[1].split()[1])
            if parent == launcher and b'biped_control.cli.view' in (
                    stat.parent / 'cmdline').read_bytes():
                return {int(task.name): os.sched_getscheduler(int(task.name))
                        for task in (stat.parent / 'task').iterdir()}
        except (OSError, ValueError, IndexError):
            continue
    raise AssertionError(f'no biped_view child of process {launcher}')


def test_the_live_view_follows_the_running_pipeline(tmp_path):
    port = _free_port()
    launch = NodeProcess('biped_control.cli.launch',
                         ['--duration', str(RUN_S), '--view', str(port), '--quiet'],
                         tmp_path / 'launch.log')
    try:
        first = _wait_for_state(port, launch)
        shot = tmp_path / 'live.png'
        browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile', 1500, WINDOW,
               screenshot=shot)
        dom = browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile2', 1500, WINDOW)
        later = _state(port)
        policies = _view_threads(launch.proc.pid)
        running = launch.proc.poll() is None
    finally:
        code = launch.stop()
    assert running, 'the run ended before the view was looked at: make RUN_S longer'
    # Every thread of the view (rclpy's, DDS's, the server's) yields the CPU to the run.
    assert len(policies) > 3 and set(policies.values()) == {os.SCHED_IDLE}, policies
    assert later['t'] > first['t'], (first['t'], later['t'])
    assert len(later['poses']) == 7 * 10
    drawn = int(re.search(r'<body[^>]*data-drawn="(\d+)"', dom).group(1))
    stamp = float(re.search(r'<body[^>]*data-stamp="([0-9.]+)"', dom).group(1))
    assert drawn >= 10 and first['t'] < stamp, (drawn, stamp)
    with Image.open(shot) as image:
        pixels = np.asarray(image.convert('RGB'))
    view = pixels[60:-40]
    for leg in LEG_RGB:
        assert hue_pixels(view, LEG_RGB[leg]) > 300, f'the {leg} leg is not drawn'
    for rgb in _FLOOR_RGB:
        assert (np.linalg.norm(view.astype(float) - 255 * np.asarray(rgb), axis=-1)
                < 10.0).mean() > 0.02
    # Stopped by Ctrl-C (SIGINT) mid-run: the launcher and every child end cleanly.
    assert code == 0, launch.log()[-3000:]


#: The floating run's scheduled push: 10 N to the left from 3 s for 30 s of sim time, long
#: enough for a browser to start and draw it while it acts.
PUSH_START, PUSH_S, PUSH_N = 3.0, 30.0, 10.0
STEP_S = 0.001


def _pushed(t: float) -> bool | None:
    """Tell whether the state stamped `t` follows a pushed step (None: too near an edge)."""
    step = t - STEP_S                      # the state's marks are of the step that led to it
    if min(abs(step - PUSH_START), abs(step - PUSH_START - PUSH_S)) < 0.01:
        return None
    return PUSH_START <= step < PUSH_START + PUSH_S


def test_the_floating_live_view_draws_the_balance_and_the_push(tmp_path):
    port = _free_port()
    launch = NodeProcess('biped_control.cli.launch', [
        '--duration', str(PUSH_START + PUSH_S + 4.0), '--view', str(port), '--quiet',
        '-p', 'base:=floating', '-p', 'motion:=sway', '-p', f'push_force:=[0.0, {PUSH_N}, 0.0]',
        '-p', f'push_start:={PUSH_START}', '-p', f'push_duration:={PUSH_S}'],
        tmp_path / 'launch.log')
    states = []
    try:
        _wait_for_state(port, launch)
        while not states or states[-1]['t'] < PUSH_START + 1.0:
            assert launch.proc.poll() is None, launch.log()[-3000:]
            state = _state(port)
            if 'marks' in state:
                states.append(state)
            time.sleep(0.05)
        shot = tmp_path / 'live.png'
        browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile', 1500, WINDOW,
               screenshot=shot)
        states.append(_state(port))
        running = launch.proc.poll() is None
    finally:
        code = launch.stop()
    assert running and _pushed(states[-1]['t']), 'the push ended before the view was looked at'
    before = [s for s in states if _pushed(s['t']) is False]
    during = [s for s in states if _pushed(s['t'])]
    # The view runs on idle CPU only: under load it serves fewer states, never none.
    assert len(before) >= 3 and len(during) >= 3, ([s['t'] for s in states])
    assert all(s['marks']['push'] is None for s in before)
    assert all(s['marks']['push']['label'] == f'push {PUSH_N:.0f} N' for s in during)
    for state in states:
        marks = state['marks']
        if state['t'] == 0.0 and marks['forces'] == [[0.0, 0.0, 0.0]] * 2:
            # The first state follows no step: its wrenches measure nothing yet (zero), so it
            # has no ZMP. The view serves it when it looks early (with the next copy's
            # wrenches if that came between its takes: then as every other state).
            assert marks['zmp'] is None, marks
            continue
        weight = sum(force[2] for force in marks['forces'])
        assert 300.0 < weight < 370.0, (state['t'], marks['forces'])    # 34.1 kg standing
        polygon = np.asarray(marks['support'])
        assert len(polygon) >= 4, (state['t'], polygon)
        for point in (marks['zmp'], marks['com']):
            assert support_margin(np.asarray(point[:2]), polygon) > 0.0, (state['t'], point)
        base = np.asarray(state['base'])
        # The push's arrow points at the torso, from where the push comes (-y: pushed +y).
        if marks['push']:
            assert marks['push']['tip'][1] - marks['push']['tail'][1] > 0.0
            np.testing.assert_allclose(marks['push']['tip'][:1], base[:1], atol=1e-6)
    with Image.open(shot) as image:
        view = np.asarray(image.convert('RGB'))[60:-40]
    assert not view_problems(view) + floating_problems(view), \
        view_problems(view) + floating_problems(view)
    assert near(view, 255 * np.asarray(PUSH_RGB), 40.0).sum() > 150, 'no push arrow'
    assert code == 0, launch.log()[-3000:]


def test_the_live_view_draws_a_robot_from_its_urdf(tmp_path):
    robot = EXAMPLES[0]                                         # UR5
    loaded = load_urdf(robot.path)
    port = _free_port()
    launch = NodeProcess('biped_control.cli.launch',
                         ['--robot', str(robot.path), '--duration', '300', '--view', str(port),
                          '--quiet'], tmp_path / 'launch.log')
    try:
        first = _wait_for_state(port, launch)
        shot = tmp_path / 'live.png'
        browse(f'http://127.0.0.1:{port}/', tmp_path / 'profile', 1500, WINDOW,
               screenshot=shot)
        later = _state(port)
        running = launch.proc.poll() is None
    finally:
        code = launch.stop()
    assert running and later['t'] > first['t'], (first['t'], later['t'])
    # Each state's bodies are the plant model's at the state's joints (MuJoCo's placement).
    model = urdf_spec(loaded).compile()
    data = mujoco.MjData(model)
    bodies = [model.jnt_bodyid[model.joint(name).id] for name in loaded.joint_names]
    for state in (first, later):
        q = np.asarray(state['q'])
        assert all(j.lower - 0.1 <= x <= j.upper + 0.1 for j, x in zip(loaded.joints, q))
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        poses = np.asarray(state['poses']).reshape(len(bodies), 7)
        np.testing.assert_allclose(poses[:, :3], data.xpos[bodies], atol=2e-5)
    with Image.open(shot) as image:
        view = np.asarray(image.convert('RGB'))[60:-40]
    assert hue_pixels(view, MESH_RGB) > 2000, 'the robot\'s meshes are not drawn'
    assert code == 0, launch.log()[-3000:]


def _real_time_factor(view: bool) -> float:
    """Return the real-time factor of a real-time run of RATE_RUN_S (the plant's summary)."""
    args = ['--duration', str(RATE_RUN_S), '-p', 'mode:=realtime', '--quiet']
    if view:
        args += ['--view', str(_free_port())]
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.launch', *args],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    return float(RTF.findall(done.stdout + done.stderr)[-1])


@pytest.mark.serial
def test_a_real_time_run_keeps_its_pace_with_the_view():
    without, with_view = _real_time_factor(False), _real_time_factor(True)
    assert without == pytest.approx(1.0, abs=TOLERANCE), 'the machine cannot run in real time'
    assert with_view == pytest.approx(without, rel=TOLERANCE), (without, with_view)
