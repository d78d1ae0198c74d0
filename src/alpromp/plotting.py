"""Figures: top-down heatmaps of acquisition utilities over the table, learning curves, outcomes.

All functions draw on :class:`matplotlib.figure.Figure` objects, without pyplot (no window, no
global figure state), and write PNG files; matplotlib is imported only when a figure is drawn.
Heatmaps are drawn top-down in the robot base frame: x (away from the robot) upwards, y to the
left, as seen by someone standing behind the robot. The teacher's picture of a session (``alpromp
session next``, the web page) is drawn with Pillow by :mod:`alpromp.picture`, which uses this
module's :func:`xy_aggregate` and :func:`footprint_polygon`: this module imports neither matplotlib
nor scipy at import.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import numpy as np

from alpromp.context import PlanarContextMap

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure
    from matplotlib.image import AxesImage


def series_label(name: str) -> str:
    """A series' name in a figure: the strategy's label (``NAME+practice``: its label and
    "+ practice"), or ``name`` itself."""
    from alpromp.strategies import find_strategy  # imported when a figure is labelled

    base, plus, extra = name.partition("+")
    strategy = find_strategy(base)
    return name if strategy is None else strategy.label + (f" + {extra}" if plus else "")


def new_figure(nrows: int = 1, ncols: int = 1, **kwargs) -> tuple[Figure, object]:
    """A figure and its axes, like ``pyplot.subplots`` but not registered with pyplot."""
    from matplotlib.figure import Figure  # imported when a figure is drawn: 0.3 s of start-up

    squeeze = kwargs.pop("squeeze", True)
    fig = Figure(**kwargs)
    return fig, fig.subplots(nrows, ncols, squeeze=squeeze)


def save_figure(fig: Figure, path: str | Path | BinaryIO) -> Path | BinaryIO:
    """Write ``fig``, in a tight layout, as PNG to a file name (its folder created) or a binary
    file object."""
    fig.tight_layout()
    if hasattr(path, "write"):
        fig.savefig(path, dpi=110, format="png")
        return path
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


def xy_aggregate(contexts: np.ndarray, values: np.ndarray, how: str = "max") -> tuple:
    """Aggregate values over yaw (``max``, ``min`` or ``mean``) on the x-y grid of ``contexts``.

    Returns ``(xs, ys, image)`` with ``image[i, j]`` the aggregate at ``(xs[j], ys[i])``.
    """
    contexts = np.asarray(contexts, dtype=float)
    values = np.asarray(values, dtype=float)
    xs = np.unique(np.round(contexts[:, 0], 6))
    ys = np.unique(np.round(contexts[:, 1], 6))
    ix = np.searchsorted(xs, np.round(contexts[:, 0], 6))
    iy = np.searchsorted(ys, np.round(contexts[:, 1], 6))
    if how == "max":
        image = np.full((len(ys), len(xs)), -np.inf)
        np.maximum.at(image, (iy, ix), values)
    elif how == "min":
        image = np.full((len(ys), len(xs)), np.inf)
        np.minimum.at(image, (iy, ix), values)
    elif how == "mean":
        image = np.zeros((len(ys), len(xs)))
        np.add.at(image, (iy, ix), values)
        image /= np.maximum(np.bincount(iy * len(xs) + ix, minlength=image.size).reshape(image.shape), 1)
    else:
        raise ValueError("how must be 'max', 'min' or 'mean'")
    return xs, ys, image


def draw_heatmap(
    ax: Axes,
    contexts: np.ndarray,
    values: np.ndarray | None,
    demos: np.ndarray | None = None,
    infeasible: np.ndarray | None = None,
    proposals: np.ndarray | None = None,
    title: str = "",
    vmin: float | None = None,
    vmax: float | None = None,
    how: str = "max",
    footprint: Sequence[float] | None = None,
) -> AxesImage | None:
    """Top-down heatmap (``how`` over yaw) with demonstrated / infeasible / proposed contexts marked.

    A proposal is an orange star at the object frame's origin with, when the object's
    ``footprint`` ``(x_min, x_max, y_min, y_max)`` (object frame, m) is given, that box turned by
    the proposal's yaw and a black line from the origin towards the object's +x (its head), the
    view grown to show each box whole; without a footprint, an orange arrow along +x. Several
    proposals are numbered 1, 2, ...

    With ``values=None`` (no utilities yet, e.g. before the first demonstration) the region of
    ``contexts`` is drawn in plain grey with the marks, and None is returned (no colour scale).
    """
    xs, ys, image = xy_aggregate(contexts, np.zeros(len(contexts)) if values is None else values, how)
    step_x = xs[1] - xs[0] if len(xs) > 1 else 0.05
    step_y = ys[1] - ys[0] if len(ys) > 1 else 0.05
    # top-down: x upwards, y to the left (the horizontal axis is inverted after drawing)
    extent = (ys[0] - step_y / 2, ys[-1] + step_y / 2, xs[0] - step_x / 2, xs[-1] + step_x / 2)
    from matplotlib.colors import ListedColormap

    cmap = "viridis" if values is not None else ListedColormap(["0.85"])
    im = ax.imshow(image.T, origin="lower", extent=extent, cmap=cmap, vmin=vmin, vmax=vmax, aspect="equal")
    ax.set_xlim(extent[1], extent[0])
    for pts, style in (
        (demos, dict(marker="o", facecolors="none", edgecolors="white", s=28, label="demonstrated")),
        (infeasible, dict(marker="x", color="red", s=28, label="infeasible")),
        (proposals, dict(marker="*", color="orange", s=120, edgecolors="black", label="proposal", zorder=3)),
    ):
        if pts is not None and len(pts):
            pts = np.atleast_2d(pts)
            ax.scatter(pts[:, 1], pts[:, 0], **style)
    p = np.atleast_2d(proposals) if proposals is not None and len(proposals) else np.zeros((0, 3))
    if len(p) and footprint is not None:
        boxes = [footprint_polygon(c, footprint) for c in p]
        for c, box in zip(p, boxes, strict=True):
            face = (1.0, 0.647, 0.0, 0.4)  # orange, the heatmap showing through; an orange rim
            ax.fill(box[:, 1], box[:, 0], facecolor=face, edgecolor="orange", lw=2.5, zorder=2)
            head = footprint_polygon(c, (0.0, footprint[1], 0.0, 0.0))[:2]  # origin -> front edge
            ax.plot(head[:, 1], head[:, 0], color="black", lw=1.5, zorder=2)
        # the view: the region with a rim of table, grown to show every footprint whole
        rim = 0.06 * max(extent[1] - extent[0], extent[3] - extent[2])
        corners = np.concatenate(boxes)
        y_lo, y_hi = min(extent[0], corners[:, 1].min()) - rim, max(extent[1], corners[:, 1].max()) + rim
        x_lo, x_hi = min(extent[2], corners[:, 0].min()) - rim, max(extent[3], corners[:, 0].max()) + rim
        ax.set_facecolor("0.93")
        ax.set_xlim(y_hi, y_lo)
        ax.set_ylim(x_lo, x_hi)
    elif len(p):  # the object's +x axis: where its head points
        length = 0.08 * max(extent[1] - extent[0], extent[3] - extent[2])
        ax.quiver(
            p[:, 1],
            p[:, 0],
            length * np.sin(p[:, 2]),
            length * np.cos(p[:, 2]),
            color="orange",
            angles="xy",
            scale_units="xy",
            scale=1,
            width=0.006,
        )
    if len(p) > 1:
        for i, c in enumerate(p):
            ax.annotate(
                str(i + 1),
                (c[1], c[0]),
                xytext=(6, 6),
                textcoords="offset points",
                fontsize=9,
                fontweight="bold",
                color="black",
                bbox=dict(boxstyle="round,pad=0.15", fc="white", lw=0),
            )
    ax.set_xlabel("y [m]")
    ax.set_ylabel("x [m]")
    ax.set_title(title, fontsize=9)
    return None if values is None else im


def footprint_polygon(context: Sequence[float], footprint: Sequence[float]) -> np.ndarray:
    """Corners of an object's footprint box placed at a context, in the base frame.

    Parameters
    ----------
    context : sequence of 3 floats
        ``(x, y, yaw)`` of the object frame.
    footprint : sequence of 4 floats
        ``(x_min, x_max, y_min, y_max)`` of the box in the object frame (m).

    Returns
    -------
    ndarray of shape (4, 2)
        ``(x, y)`` of the corners (x_min, y_min), (x_max, y_min), (x_max, y_max), (x_min, y_max).
    """
    x, y, yaw = (float(v) for v in context)
    x0, x1, y0, y1 = (float(v) for v in footprint)
    corners = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
    rot = PlanarContextMap.rotation(yaw)[:2, :2]
    return corners @ rot.T + np.array([x, y])


def heatmap_figure(
    path: str | Path | BinaryIO,
    panels: Sequence[Mapping],
    ncols: int | None = None,
    suptitle: str = "",
    shared_scale: bool = False,
    panel_size: float = 3.0,
) -> Path | BinaryIO:
    """Write a figure of heatmap panels; each panel is a dict of :func:`draw_heatmap` arguments.

    ``path`` is a file name or a binary file object (PNG). Panels with ``values=None`` show the
    region only, without a colour bar.
    """
    n = len(panels)
    ncols = ncols or n
    nrows = int(np.ceil(n / ncols))
    fig, axes = new_figure(
        nrows, ncols, figsize=(panel_size * ncols, 1.1 * panel_size * nrows), squeeze=False
    )
    vmin = vmax = None
    if shared_scale:
        drawn = [np.asarray(p["values"], dtype=float) for p in panels if p["values"] is not None]
        finite = np.concatenate([v[np.isfinite(v)] for v in drawn])
        vmin, vmax = float(finite.min()), float(finite.max())
    for ax, panel in zip(axes.ravel(), panels, strict=False):
        im = draw_heatmap(ax, vmin=vmin, vmax=vmax, **panel)
        if im is not None:
            fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    if suptitle:
        fig.suptitle(suptitle)
    return save_figure(fig, path)


def learning_curves(path: str | Path, curves: Mapping[str, Mapping], ylabel: str, title: str = "") -> Path:
    """Line plot per strategy; ``curves[name]`` has lists ``x``, ``median``, optional ``low``/``high``."""
    fig, ax = new_figure(figsize=(6, 4))
    for name, c in curves.items():
        ax.plot(c["x"], c["median"], marker="o", label=series_label(name))
        if "low" in c:
            ax.fill_between(c["x"], c["low"], c["high"], alpha=0.15)
    ax.set_xlabel("number of demonstrations")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def outcome_bars(path: str | Path, counts: Mapping[str, Mapping[str, int]], title: str = "") -> Path:
    """Stacked bars of success / failure / infeasible counts per strategy."""
    names = list(counts)
    fig, ax = new_figure(figsize=(1.4 * len(names) + 2, 4))
    bottom = np.zeros(len(names))
    for status, color in (("success", "tab:green"), ("failure", "tab:orange"), ("infeasible", "tab:red")):
        vals = np.array([counts[n].get(status, 0) for n in names], dtype=float)
        ax.bar(range(len(names)), vals, bottom=bottom, color=color, label=status)
        bottom += vals
    ax.set_xticks(range(len(names)), [series_label(n) for n in names], rotation=20, fontsize=8)
    ax.set_ylabel("test episodes")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def spread_plot(
    path: str | Path, values: Mapping[str, Sequence[float]], ylabel: str, title: str = ""
) -> Path:
    """Box plot with the individual trials overlaid (trial-to-trial spread per strategy)."""
    names = list(values)
    fig, ax = new_figure(figsize=(1.4 * len(names) + 2, 4))
    data = [np.asarray(values[n], dtype=float) for n in names]
    ax.boxplot(data, positions=range(len(names)), widths=0.5)
    rng = np.random.default_rng(0)
    for i, d in enumerate(data):
        ax.scatter(i + rng.uniform(-0.12, 0.12, len(d)), d, s=14, alpha=0.7)
    ax.set_xticks(range(len(names)), [series_label(n) for n in names], rotation=20, fontsize=8)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3, axis="y")
    return save_figure(fig, path)
