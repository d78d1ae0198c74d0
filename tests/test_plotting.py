"""Figures: heatmap orientation (top-down, x up, y to the left) and files written."""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np

from alpromp.learner import TaskRegion
from alpromp.plotting import draw_heatmap, heatmap_figure, xy_aggregate


def _value_at(ax, im, x: float, y: float) -> float:
    """The image value drawn at data point (horizontal = y, vertical = x)."""
    left, right, bottom, top = im.get_extent()
    data = np.asarray(im.get_array())
    col = int((y - left) / (right - left) * data.shape[1])
    row = int((x - bottom) / (top - bottom) * data.shape[0])
    return float(data[row, col])


def test_heatmap_cells_sit_under_their_contexts_and_y_points_left():
    grid = TaskRegion((0.4, 0.8), (-0.2, 0.2)).grid(0.1, 2)
    fig, ax = plt.subplots()
    im = draw_heatmap(ax, grid, grid[:, 1] + 10 * grid[:, 0])  # value encodes (x, y)
    for x, y in ((0.4, 0.2), (0.8, -0.2), (0.6, 0.1)):
        assert np.isclose(_value_at(ax, im, x, y), y + 10 * x)
    lo, hi = ax.get_xlim()
    assert lo > hi  # +y on the left, as seen from behind the robot
    plt.close(fig)


def test_aggregate_over_yaw():
    grid = TaskRegion((0.4, 0.5), (0.0, 0.1)).grid(0.1, 4)
    values = np.arange(len(grid), dtype=float)
    xs, ys, image = xy_aggregate(grid, values, "max")
    assert image.shape == (2, 2) and image[0, 0] == values[:4].max()
    _, _, mean = xy_aggregate(grid, values, "mean")
    assert mean[0, 0] == values[:4].mean()


def test_heatmap_figure_writes_a_png(tmp_path):
    grid = TaskRegion((0.4, 0.8), (-0.2, 0.2)).grid(0.1, 2)
    path = heatmap_figure(
        tmp_path / "sub" / "h.png", [{"contexts": grid, "values": grid[:, 0], "title": "x"}]
    )
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_panel_without_values_shows_the_region_and_marks_only(tmp_path):
    """No utilities yet (before the first demonstration): a plain region, no colour bar."""
    grid = TaskRegion((0.4, 0.8), (-0.2, 0.2)).grid(0.1, 2)
    fig, ax = plt.subplots()
    assert draw_heatmap(ax, grid, None, proposals=np.array([[0.6, 0.1, 0.0]])) is None
    assert np.allclose(ax.get_ylim(), (0.35, 0.85)) and ax.get_xlim()[0] > ax.get_xlim()[1]
    (image,) = ax.get_images()
    assert np.ptp(np.asarray(image.get_array())) == 0  # one grey, no pattern
    plt.close(fig)
    panels = [{"contexts": grid, "values": None}, {"contexts": grid, "values": grid[:, 0]}]
    path = heatmap_figure(tmp_path / "h.png", panels, shared_scale=True)
    assert path.read_bytes()[:4] == b"\x89PNG"


def test_a_practising_strategy_is_labelled_by_its_strategy():
    from alpromp.plotting import series_label

    assert series_label("greatest_mahalanobis+practice") == "Greatest Mahalanobis + practice"
    assert series_label("greatest_mahalanobis") == "Greatest Mahalanobis"
    assert series_label("nobody+practice") == "nobody+practice"
