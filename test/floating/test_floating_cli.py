"""
Tests of `biped_floating`: the files it writes, its numbers against the loop's, falls, usage.

The tool runs in this process (its ``main``), on short runs of the in-process floating loop.
The video tests render with EGL and skip, saying why, where no OpenGL context can be made.
"""

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from biped_control.config import load_config
from biped_control.floating.motions import MOTION_NAMES, make_motion
from biped_control.report.motion_frames import DEFAULT_FPS, frame_times
from biped_sim.floating import report
from biped_sim.cli.floating import main
from biped_sim.floating.loop import Push, run_floating
from biped_sim.floating.push_recovery import pushed_stand
from biped_sim.render import MotionRenderer, RenderUnavailable

SHORT = 0.3                 # s of simulated time of the short runs
HARD_PUSH = 400.0           # N forward for 0.1 s: above the largest survivable push
HARD_PUSH_AT = 0.05         # s


def _description():
    return dataclasses.replace(load_config().robot, base='floating')


def _summary(out):
    return json.loads((out / report.SUMMARY_FILE).read_text())


def _read_video(path):
    import imageio_ffmpeg
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta['size']
    return [np.frombuffer(f, np.uint8).reshape(height, width, 3) for f in reader]


def _cause(fall):
    """Return the first words of what a fall line says after its time ('torso height')."""
    return fall.split(': ', 1)[1].split(' ')[:2]


@pytest.fixture(scope='module')
def gl():
    """Skip where no OpenGL context can be made (the reason is the renderer's)."""
    config = load_config()
    try:
        MotionRenderer(config, (64, 48)).close()
    except RenderUnavailable as err:
        pytest.skip(str(err))


def test_a_short_stand_writes_every_file_with_the_loops_numbers(tmp_path, capsys):
    out = tmp_path / 'stand'
    assert main(['stand', '-o', str(out), '--duration', str(SHORT)]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert len(printed) == 1 and printed[0].startswith('stand: upright;'), printed
    for name in (report.SUMMARY_FILE, report.REPORT_FILE, *report.RUN_FIGURES):
        assert (out / name).stat().st_size > 0, name
    for name in report.RUN_FIGURES:
        with Image.open(out / name) as image:
            assert image.format == 'PNG' and image.size == (1400, 800), name
    summary = _summary(out)
    run = run_floating(make_motion('stand', _description()), duration=SHORT)
    error = np.linalg.norm(run.com_ref - run.com, axis=1)
    loaded = run.t >= report.LOADED
    normal = run.wrenches[loaded, :, 2]
    assert summary['steps'] == len(run.t) == round(SHORT / 0.001)
    assert summary['simulated_s'] == pytest.approx(SHORT)
    np.testing.assert_array_equal(run.qpos[:, :3], run.base_position)
    assert summary['upright'] and summary['fall'] is None and run.fall is None
    np.testing.assert_allclose(summary['com_error_mm']['rms'],
                               np.sqrt(np.mean(error ** 2)) * 1e3, rtol=1e-12)
    np.testing.assert_allclose(summary['com_error_mm']['max'], error.max() * 1e3, rtol=1e-12)
    np.testing.assert_allclose(summary['min_zmp_margin_mm'], np.nanmin(run.margin[1:]) * 1e3,
                               rtol=1e-12)
    forces = summary['contact_normal_force_N']
    np.testing.assert_allclose([forces['per_foot_min'], forces['per_foot_max'],
                                forces['total_min'], forces['total_max']],
                               [normal.min(), normal.max(), normal.sum(axis=1).min(),
                                normal.sum(axis=1).max()], rtol=1e-12)
    np.testing.assert_allclose(summary['max_tilt_deg'], np.degrees(run.tilt.max()), atol=1e-12)
    # At rest the feet carry the weight: the total normal force ends near m g.
    np.testing.assert_allclose(normal[-1].sum(), forces['weight'], rtol=0.02)
    cost = summary['step_cost_us']
    assert 0.0 < cost['median'] <= cost['p99']
    text = (out / report.REPORT_FILE).read_text()
    assert f"{summary['com_error_mm']['rms']:.3f}" in text and '**upright**' in text
    assert all(f']({name})' in text for name in report.RUN_FIGURES)


def test_a_push_above_the_bound_is_a_fall_reported_in_one_line_exit_0(tmp_path, capsys):
    out = tmp_path / 'pushed'
    code = main(['stand', '-o', str(out), '--duration', '1.0', '--push-forward',
                 str(HARD_PUSH), '--push-at', str(HARD_PUSH_AT)])
    printed = capsys.readouterr().out.splitlines()
    assert code == 0
    summary = _summary(out)
    run = run_floating(make_motion('stand', _description()), duration=1.0,
                       push=Push(force=np.array([HARD_PUSH, 0.0, 0.0]), start=HARD_PUSH_AT))
    # The same fall, within a few steps: ProxQP's answers differ in their last bits with the
    # alignment of the arrays it is given (seen 1e-13 apart after a few hundred steps; the
    # same process gives 0.089 s, PRIMAL_INFEASIBLE, and after an EGL context was made
    # 0.095 s, MAX_ITER_REACHED), which moves the step the fall is detected at by 6 ms here.
    assert run.fall is not None and not summary['upright']
    assert _cause(summary['fall']) == _cause(run.fall)
    assert summary['fall_time_s'] == pytest.approx(run.t[-1], abs=10e-3)
    assert summary['push']['force_N'] == [HARD_PUSH, 0.0, 0.0]
    assert len(printed) == 1 and f"stand: FELL ({summary['fall']});" in printed[0], printed
    assert f"**fell ({summary['fall']})**" in (out / report.REPORT_FILE).read_text()


@pytest.mark.parametrize('argv, says', [
    (['walk'], 'valid motions are ' + ', '.join(MOTION_NAMES)),
    (['stand', '--push-forward', 'nan'], 'expected a finite number'),
    (['stand', '--push-sideways', 'ten'], 'expected a number'),
    (['stand', '--push-forward', '10', '--push-at', '-1'], 'expected a number >= 0'),
    (['stand', '--push-forward', '10', '--push-at', '5'], 'the run ends at 2 s'),
    (['stand', '--duration', '0'], 'expected a number > 0'),
    (['stand', '--find-push', '--push-resolution', '-5'], 'expected a number > 0'),
])
def test_bad_arguments_are_refused_in_one_line_with_exit_2(tmp_path, capsys, argv, says):
    out = tmp_path / 'refused'
    assert main([*argv, '-o', str(out)]) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('biped_floating: error: '), lines
    assert says in lines[0] and captured.out == ''
    assert not out.exists()


def test_an_output_that_cannot_be_made_is_exit_1_in_one_line(tmp_path, capsys):
    taken = tmp_path / 'a-file'
    taken.write_text('')
    assert main(['stand', '-o', str(taken / 'out'), '--duration', '0.01']) == 1
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('biped_floating: error: '), lines


def test_without_an_opengl_context_the_rest_is_written_and_the_reason_given(
        tmp_path, capsys, monkeypatch):
    monkeypatch.setenv('MUJOCO_GL', 'no-such-backend')
    out = tmp_path / 'no-gl'
    assert main(['stand', '-o', str(out), '--duration', '0.05', '--video']) == 0
    reason = _summary(out)['video']['unavailable']
    assert reason.startswith('no OpenGL context') and 'no-such-backend' in reason
    assert f'no video: {reason}' in capsys.readouterr().err.splitlines()
    assert not (out / report.VIDEO_FILE).exists() and (out / report.ZMP_FIGURE).exists()
    assert f'No video: {reason}' in (out / report.REPORT_FILE).read_text()


def test_the_console_script_is_installed():
    script = Path(sys.executable).parent / 'biped_floating'
    assert script.exists(), 'the package is not installed (pip install -e .)'
    proc = subprocess.run([str(script), '--help'], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0 and 'MOTION' in proc.stdout and '--find-push' in proc.stdout


def test_find_push_brackets_the_largest_survivable_push(tmp_path, capsys):
    out = tmp_path / 'find'
    resolution = 200.0
    assert main(['stand', '-o', str(out), '--duration', '0.1', '--find-push',
                 '--push-resolution', str(resolution)]) == 0
    summary = _summary(out)
    assert (out / report.PUSH_FIGURE).stat().st_size > 0
    rows = summary['push_recovery']
    assert set(rows) == {'forward', 'sideways'}
    for row in rows.values():
        assert 0.0 < row['smallest_fatal_N'] - row['largest_survived_N'] <= resolution
        assert row['fall'] and row['runs'] >= 2
    forward = rows['forward']
    description = _description()
    # The bracket's ends are what they say: one survived, the other not. (Not the fall line's
    # last digits: a run's last bits depend on the process's memory layout, which a falling
    # robot amplifies; the coarse bracket's ends are far from the bound.)
    assert pushed_stand(description, [forward['largest_survived_N'], 0.0, 0.0]).fall is None
    fatal = pushed_stand(description, [forward['smallest_fatal_N'], 0.0, 0.0])
    assert fatal.fall is not None and forward['fall'].startswith('fall at t = ')
    text = (out / report.REPORT_FILE).read_text()
    assert '## Largest survivable push while standing' in text
    assert f"| forward | {forward['largest_survived_N']:.0f} |" in text
    assert 'largest forward push' in capsys.readouterr().out


def test_the_video_has_a_frame_per_step_of_the_fps_and_shows_the_push(tmp_path, gl):
    still, pushed = tmp_path / 'still', tmp_path / 'pushed'
    assert main(['stand', '-o', str(still), '--duration', '0.5', '--video']) == 0
    assert main(['stand', '-o', str(pushed), '--duration', '0.5', '--video',
                 '--push-forward', str(HARD_PUSH), '--push-at', str(HARD_PUSH_AT)]) == 0
    videos = {}
    for out in (still, pushed):
        summary = _summary(out)
        frames = _read_video(out / report.VIDEO_FILE)
        expected = len(frame_times(0.0, summary['last_step_s'], DEFAULT_FPS))
        assert summary['video']['frames'] == len(frames) == expected
        assert frames[0].shape == (480, 640, 3)
        videos[out.name] = frames
    count = min(len(v) for v in videos.values())
    difference = [np.abs(videos['still'][k].astype(int) - videos['pushed'][k]).mean()
                  for k in range(count)]
    # Before the push the two runs are the same state; after it the torso has moved.
    assert difference[0] < 0.5
    assert max(difference[-3:]) > 5.0 * max(difference[0], 0.1), difference
    # The unpushed robot stands still: its last frame is its frame at 0.1 s (encoding noise
    # aside), once the soles carry its weight (from then on its contact forces are drawn).
    still_frames = videos['still']
    loaded = round(0.1 * DEFAULT_FPS)
    assert np.abs(still_frames[-1].astype(int) - still_frames[loaded]).mean() < 0.5
