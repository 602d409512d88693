"""
The DH workspace: sampled toe clouds against reach bounds, mirror symmetry, plot and CLI.

Truths: the chain's geometry (every link is one straight segment of length l_i, the hip point
is fixed), the joint limits, the DESIGN.md mirror relation, and the 4x4 forward kinematics
of :mod:`biped_control.kinematics` for the fast 3-vector recursion.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

import matplotlib.image
import numpy as np
import pytest
import yaml

from biped_control.config import LEGS, load_config, read_parameter_file
from biped_control.kinematics import LegKinematics
from biped_control.workspace import (LEG_COLOURS, Workspace, plot_workspace, sample_workspace,
                                     toe_positions)
from biped_control.cli.workspace import main
from helpers import REPO

N = 100_000
SEED = 2019


@pytest.fixture(scope='module')
def description():
    return load_config().robot


@pytest.fixture(scope='module')
def workspaces(description):
    """10^5 samples per leg, the same joint samples for both legs."""
    return {leg: sample_workspace(description, leg, N, rng=SEED, keep_joints=True)
            for leg in LEGS}


def _hip(description, leg):
    """Return the hip point (DH frame 1 origin), l1 to the leg's side of the torso middle."""
    side = -1.0 if leg == 'right' else 1.0
    return np.array([0.0, side * description.link_lengths[0], 0.0])


def test_samples_cover_the_joint_limits(description, workspaces):
    lower, upper = description.lower_limits, description.upper_limits
    for workspace in workspaces.values():
        q = workspace.joints
        assert q.shape == (N, 5) and workspace.points.shape == (N, 3)
        assert np.all(q >= lower) and np.all(q <= upper)
        # Uniform: the mean is mid-range within 5 standard errors, the ends are reached.
        span = upper - lower
        np.testing.assert_array_less(np.abs(q.mean(axis=0) - (lower + upper) / 2),
                                     5 * span / np.sqrt(12 * N))
        np.testing.assert_array_less(q.min(axis=0) - lower, 1e-3 * span)
        np.testing.assert_array_less(upper - q.max(axis=0), 1e-3 * span)


@pytest.mark.parametrize('leg', LEGS)
@pytest.mark.parametrize('frame', ['torso', 'dh'])
def test_fast_recursion_equals_the_4x4_chain(description, workspaces, leg, frame):
    q = workspaces[leg].joints
    kinematics = LegKinematics(description, leg)
    np.testing.assert_allclose(toe_positions(kinematics, q, frame),
                               kinematics.toe_position(q, frame), atol=1e-15)
    if frame == 'torso':
        np.testing.assert_array_equal(workspaces[leg].points, toe_positions(kinematics, q))


def test_points_do_not_depend_on_the_chunk_size(description, workspaces):
    small = sample_workspace(description, 'right', N, rng=SEED, chunk=4099)
    np.testing.assert_array_equal(small.points, workspaces['right'].points)
    other = sample_workspace(description, 'right', N, rng=SEED + 1, chunk=4099)
    assert not np.array_equal(other.points, small.points)


@pytest.mark.parametrize('leg', LEGS)
def test_bounding_box_is_the_min_and_max_and_holds_the_zero_pose(description, workspaces, leg):
    workspace = workspaces[leg]
    low, high = workspace.bounding_box
    np.testing.assert_array_equal(low, workspace.points.min(axis=0))
    np.testing.assert_array_equal(high, workspace.points.max(axis=0))
    np.testing.assert_allclose(workspace.extent, high - low)
    np.testing.assert_allclose(workspace.hip, _hip(description, leg), atol=1e-15)
    # The straight zero pose is the lowest toe of all (z = -R, see the reach test), on the
    # boundary of the box: sampling approaches it from above, never passes it.
    reach = sum(description.link_lengths[1:])
    zero_toe = _hip(description, leg) - [0.0, 0.0, reach]
    assert np.all(low[:2] < zero_toe[:2]) and np.all(zero_toe[:2] < high[:2])
    assert zero_toe[2] - 1e-12 <= low[2] <= zero_toe[2] + 0.5e-3


@pytest.mark.parametrize('leg', LEGS)
def test_every_toe_is_within_the_reach_of_the_hip(description, workspaces, leg):
    # The hip (DH frame 1 origin) is on the axes of joints 1 and 2 and never moves; from it
    # the chain is four straight links l2..l5, so |toe - hip| <= R = l2 + l3 + l4 + l5.
    l1, l2, l3, l4, l5 = description.link_lengths
    reach = l2 + l3 + l4 + l5
    hip = _hip(description, leg)
    distance = np.linalg.norm(workspaces[leg].points - hip, axis=1)
    assert distance.max() <= reach + 1e-12
    assert distance.max() > 0.99 * reach          # the near-straight leg is sampled
    # So the box lies in the sphere's bounding cube (its corners, though, lie outside the
    # sphere: the cloud is round).
    low, high = workspaces[leg].bounding_box
    assert np.all(low >= hip - reach - 1e-12) and np.all(high <= hip + reach + 1e-12)
    # Tighter above the hip: the thigh l2 points down within |q1| <= q1_max.
    q1_max = max(abs(description.lower_limits[0]), abs(description.upper_limits[0]))
    assert high[2] <= hip[2] - l2 * np.cos(q1_max) + l3 + l4 + l5 + 1e-12


def test_left_cloud_is_the_mirror_image_of_the_right(workspaces):
    right, left = workspaces['right'], workspaces['left']
    np.testing.assert_allclose(left.points, right.points * [1.0, -1.0, 1.0], atol=1e-15)
    (r_low, r_high), (l_low, l_high) = right.bounding_box, left.bounding_box
    np.testing.assert_allclose([l_low[1], l_high[1]], [-r_high[1], -r_low[1]], atol=1e-15)
    np.testing.assert_allclose(l_low[[0, 2]], r_low[[0, 2]], atol=1e-15)
    np.testing.assert_allclose(l_high[[0, 2]], r_high[[0, 2]], atol=1e-15)


def test_a_million_samples_take_well_under_a_few_seconds(description):
    start = time.perf_counter()
    workspace = sample_workspace(description, 'right', 1_000_000, rng=0)
    elapsed = time.perf_counter() - start
    assert workspace.points.shape == (1_000_000, 3)
    assert elapsed < 5.0, f'10^6 samples took {elapsed:.2f} s'


@pytest.mark.parametrize('kwargs, error', [
    ({'leg': 'middle'}, ValueError), ({'n': 0}, ValueError), ({'n': 1.5}, ValueError),
    ({'n': True}, ValueError), ({'frame': 'world'}, ValueError), ({'chunk': 0}, ValueError),
    ({'robot_or_description': 'robot'}, TypeError)])
def test_sample_workspace_rejects_bad_arguments(description, kwargs, error):
    arguments = {'robot_or_description': description, 'leg': 'right', 'n': 10, **kwargs}
    with pytest.raises(error):
        sample_workspace(**arguments)


def test_workspace_checks_its_arrays():
    with pytest.raises(ValueError):
        Workspace(leg='right', frame='torso', points=np.zeros((3, 2)), hip=np.zeros(3))
    with pytest.raises(ValueError):
        Workspace(leg='right', frame='torso', points=np.zeros((3, 3)), hip=np.zeros(3),
                  joints=np.zeros((2, 5)))


def _leg_pixels(image, leg):
    """Count of pixels tinted with the leg's colour (shading over white keeps its hue)."""
    rgb = image[..., :3]
    red, blue = rgb[..., 0], rgb[..., 2]
    if leg == 'right':
        return int(np.sum((red - blue > 0.15) & (rgb.min(axis=-1) < 0.95)))
    return int(np.sum((blue - red > 0.15) & (rgb.min(axis=-1) < 0.95)))


def test_plot_is_a_png_of_the_expected_size_with_both_legs(workspaces, tmp_path):
    path = plot_workspace(workspaces, tmp_path / 'workspace.png')
    assert path == tmp_path / 'workspace.png'
    assert path.stat().st_size > 10_000
    assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
    image = matplotlib.image.imread(path)
    assert image.shape[:2] == (550, 1600)
    assert LEG_COLOURS['right'] != LEG_COLOURS['left']
    # Each leg's cloud covers a large area in its own colour (not an empty or one-colour plot).
    assert _leg_pixels(image, 'right') > 20_000
    assert _leg_pixels(image, 'left') > 20_000


def test_plot_size_and_bad_inputs(workspaces, description, tmp_path):
    path = plot_workspace({'right': workspaces['right']}, tmp_path / 'small.png',
                          size_px=(800, 300), title='right leg')
    assert matplotlib.image.imread(path).shape[:2] == (300, 800)
    with pytest.raises(ValueError):
        plot_workspace({}, tmp_path / 'empty.png')
    in_dh = sample_workspace(description, 'right', 100, frame='dh', rng=0)
    with pytest.raises(ValueError):
        plot_workspace({'right': in_dh}, tmp_path / 'dh.png')


def _table_rows(text):
    """{leg: the 9 numbers of its row} from the CLI's bounding-box table."""
    rows = {}
    for line in text.splitlines():
        fields = line.split()
        if fields and fields[0] in LEGS:
            rows[fields[0]] = np.array([float(f) for f in fields[1:]])
    return rows


def test_cli_prints_the_bounding_boxes_and_writes_the_png(description, tmp_path, capsys):
    output = tmp_path / 'cli.png'
    assert main(['--samples', '2e4', '--output', str(output), '--seed', '5']) == 0
    out = capsys.readouterr().out
    rows = _table_rows(out)
    assert set(rows) == set(LEGS)
    for leg in LEGS:
        truth = sample_workspace(description, leg, 20_000, rng=5)
        low, high = truth.bounding_box
        expected = np.concatenate([np.ravel(np.column_stack([low, high])), truth.extent])
        np.testing.assert_allclose(rows[leg], 1e3 * expected, atol=0.0051)   # mm, 2 decimals
    assert '[mm]' in out and f'wrote {output}' in out
    assert matplotlib.image.imread(output).shape[:2] == (550, 1600)


def test_cli_reads_the_params_file(tmp_path, capsys):
    sections = read_parameter_file()
    sections['/**']['link_lengths'] = [0.05, 0.04, 0.01, 0.03, 0.02]    # longer l2
    params = tmp_path / 'long.yaml'
    params.write_text(yaml.safe_dump({k: {'ros__parameters': v} for k, v in sections.items()}))
    assert main(['--params-file', str(params), '--samples', '5000',
                 '--output', str(tmp_path / 'long.png')]) == 0
    rows = _table_rows(capsys.readouterr().out)
    assert rows['right'][4] < -99.0       # z_min [mm] approaches -(l2 + l3 + l4 + l5) = -100


@pytest.mark.parametrize('argv, needle', [
    (['--samples', '0'], '--samples'),
    (['--samples', 'many'], '--samples'),
    (['--samples', '1.5'], '--samples'),
    (['--seed', 'x'], '--seed'),
    (['--bogus'], '--bogus'),
    (['--output', 'workspace.jpg'], '.png'),
    (['--output', '/nonexistent-dir/w.png'], 'does not exist'),
    (['--params-file', '/nonexistent.yaml'], 'cannot read'),
])
def test_cli_bad_arguments_exit_2_with_one_line(argv, needle, tmp_path, capsys):
    assert main(argv + (['--output', str(tmp_path / 'w.png')] if '--output' not in argv
                        else [])) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('biped_workspace: error:')
    assert needle in lines[0]
    assert not (tmp_path / 'w.png').exists()


def test_cli_bad_params_file_exits_2_naming_the_key(tmp_path, capsys):
    sections = read_parameter_file()
    sections['/**']['link_lengths'] = [0.05, -0.02, 0.01, 0.03, 0.02]
    params = tmp_path / 'bad.yaml'
    params.write_text(yaml.safe_dump({k: {'ros__parameters': v} for k, v in sections.items()}))
    assert main(['--params-file', str(params), '--output', str(tmp_path / 'w.png')]) == 2
    err = capsys.readouterr().err
    assert 'link_lengths[1]' in err and len(err.strip().splitlines()) == 1


def test_cli_runs_as_a_module(tmp_path):
    output = tmp_path / 'module.png'
    done = subprocess.run([sys.executable, '-m', 'biped_control.cli.workspace', '--samples',
                           '1000', '--output', str(output)], cwd=REPO, capture_output=True,
                          text=True, timeout=60, env={**os.environ, 'PYTHONPATH': str(REPO)})
    assert done.returncode == 0, done.stderr
    assert set(_table_rows(done.stdout)) == set(LEGS) and output.stat().st_size > 0
