"""
The figures spend no panel on rounding noise, and frames.png's labels stay apart and readable.

A left − right difference of 1e-13 of the values becomes a one-line note of its largest value
(in the SI unit); a real difference keeps its panel. A floating-base axis along which neither
the plan nor the robot moves gets a note instead of a panel of noise. frames.png's labels,
drawn, overlap neither one another nor leave the figure, and stay at least 8 px tall at the
README's width.
"""

import numpy as np

from biped_control.config import load_config
from biped_control.report.figures import _joint_lines_figure, _total_torque_figure
from biped_control.report.frames_figure import FRAMES_SIZE_PX, frames_figure
from biped_sim.floating.report import still_axes

NAMES = [f'{leg}_{joint}' for leg in ('right', 'left')
         for joint in ('hip_pitch', 'hip_yaw', 'hip_roll', 'knee', 'ankle')]
README_WIDTH = 900          # px, tools/readme_figures.py's WIDTH


def _legs(difference: float) -> tuple[np.ndarray, np.ndarray]:
    t = np.linspace(0.0, 5.0, 501)
    right = np.stack([np.sin(t + k) for k in range(5)], axis=1)
    return t, np.hstack([right, right + difference * np.cos(3.0 * t)[:, None]])


def test_rounding_between_the_legs_is_a_note_and_a_real_difference_a_panel():
    t, noisy = _legs(1e-13)
    fig = _joint_lines_figure(t, noisy, NAMES, 'rounding', 'torque [N·m]', diff=(1e3, 'mN·m'))
    assert len(fig.axes) == 1
    note = fig.get_supxlabel()
    assert 'max |left − right| = 1e-13 N·m (rounding)' in note
    t, apart = _legs(1e-3)
    fig = _joint_lines_figure(t, apart, NAMES, 'apart', 'torque [N·m]', diff=(1e3, 'mN·m'))
    assert len(fig.axes) == 2 and 'left − right' in fig.axes[1].get_title()
    assert fig.get_supxlabel() == ''


def test_equal_legs_say_zero_and_fig11_keeps_its_two_panels():
    t, equal = _legs(0.0)
    fig = _total_torque_figure(t, equal, 0.5 * equal, NAMES, None, ())
    assert len(fig.axes) == 2
    assert fig.get_supxlabel().endswith('max |left − right| = 0 N·m')


def test_an_axis_where_nothing_moves_is_left_out():
    n = 200
    offsets = np.zeros((n, 2, 3))
    offsets[:, 0, 1] = np.linspace(0.0, 2e-3, n)           # planned y: 2 mm
    offsets[:, 1, 1] = np.linspace(0.0, 1.5e-3, n)         # measured y
    offsets[:, 1, 0] = 1e-11 * np.sin(np.arange(n))        # x: rounding
    offsets[:, 1, 2] = -5e-4                               # z: the measured sinks 0.5 mm
    offsets[0, 1, 0] = np.nan                              # no contact force yet
    assert still_axes(offsets) == [0]


def test_frames_labels_do_not_overlap_and_read_at_the_readmes_width():
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.text import Text

    fig = frames_figure(load_config().robot)
    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    renderer = canvas.get_renderer()
    scale = README_WIDTH / FRAMES_SIZE_PX[0]
    bounds = fig.bbox
    for ax in fig.axes:
        labels = [text for text in ax.texts if text.get_text()]
        assert len(labels) == 11, [text.get_text() for text in labels]  # 6 frames, 5 links
        # The text's own box (an annotation's box would take in its leader line too).
        boxes = [Text.get_window_extent(text, renderer) for text in labels]
        for i, a in enumerate(boxes):
            assert a.height * scale >= 8.0, labels[i].get_text()
            assert bounds.x0 <= a.x0 and a.x1 <= bounds.x1 and bounds.y0 <= a.y0 <= bounds.y1
            for j in range(i + 1, len(boxes)):
                assert not a.overlaps(boxes[j]), (labels[i].get_text(), labels[j].get_text())
