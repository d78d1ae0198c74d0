"""The teacher's top-down picture of a session, drawn with Pillow.

``alpromp session next`` and the web page of ``alpromp session serve`` show the table seen from
above in the robot base frame, x (away from the robot) upwards and y to the left, as seen by
someone standing behind the robot: the acquisition heatmap over the task region (its maximum over
yaw, in viridis, with a colour bar), the demonstrated (white circles) and infeasible (red crosses)
object poses (a demonstration's circle has a tick along the object's heading), and the proposals
(orange stars) with the object's footprint or an arrow along its heading. The page also shows
the predicted chance of success over the region (its minimum over yaw, on a fixed 0..1 colour
bar, see :func:`success_panel`). The teacher waits for
this picture after every proposal, so it is drawn with Pillow, in a few milliseconds and without
importing matplotlib (a third of a second) or scipy; the experiments' figures stay in
:mod:`alpromp.plotting`.

The drawing (all but the text) is done at twice the picture's size and reduced, which smooths
its edges; the text is drawn afterwards at the picture's own size, where the font is hinted.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from alpromp.context_types import ContextType, region_from_dict
from alpromp.plotting import footprint_polygon, xy_aggregate

__all__ = [
    "VIRIDIS",
    "Layout",
    "layout",
    "nice_ticks",
    "session_figure",
    "session_map",
    "session_panel",
    "success_panel",
]

# matplotlib's viridis colour map (CC0, public domain), its 256 colours as RGB bytes: the
# picture's colours equal those of matplotlib's figures, with no matplotlib import
_VIRIDIS_HEX = (
    "44015444025544035745055845065a45085b46095c460b5e460c5f460e61470f62471163471265471466471567471669"
    "47186a48196b481a6c481c6e481d6f481e70482071482172482273482374472575472676472777472878472a79472b7a"
    "472c7b462d7c462f7c46307d46317e45327f45347f453580453681443781443982433a83433b83433c84423d84423e85"
    "4240854141864142864043874044873f45873f47883e48883e49893d4a893d4b893d4c893c4d8a3c4e8a3b508a3b518a"
    "3a528b3a538b39548b39558b38568b38578c37588c37598c365a8c365b8c355c8c355d8c345e8d345f8d33608d33618d"
    "32628d32638d31648d31658d31668d30678d30688d2f698d2f6a8d2e6b8e2e6c8e2e6d8e2d6e8e2d6f8e2c708e2c718e"
    "2c728e2b738e2b748e2a758e2a768e2a778e29788e29798e287a8e287a8e287b8e277c8e277d8e277e8e267f8e26808e"
    "26818e25828e25838d24848d24858d24868d23878d23888d23898d22898d228a8d228b8d218c8d218d8c218e8c208f8c"
    "20908c20918c1f928c1f938b1f948b1f958b1f968b1e978a1e988a1e998a1e998a1e9a891e9b891e9c891e9d881e9e88"
    "1e9f881ea0871fa1871fa2861fa38620a48520a58521a68521a78422a78423a88323a98224aa8225ab8126ac8127ad80"
    "28ae7f29af7f2ab07e2bb17d2cb17d2eb27c2fb37b30b47a32b57a33b67935b77836b87738b97639b9763bba753dbb74"
    "3ebc7340bd7242be7144be7045bf6f47c06e49c16d4bc26c4dc26b4fc36951c46853c56755c66657c66559c7645bc862"
    "5ec96160c96062ca5f64cb5d67cc5c69cc5b6bcd596dce5870ce5672cf5574d05477d05279d1517cd24f7ed24e81d34c"
    "83d34b86d44988d5478bd5468dd64490d64392d74195d73f97d83e9ad83c9dd93a9fd938a2da37a5da35a7db33aadb32"
    "addc30afdc2eb2dd2cb5dd2bb7dd29bade27bdde26bfdf24c2df22c5df21c7e01fcae01ecde01dcfe11cd2e11bd4e11a"
    "d7e219dae218dce218dfe318e1e318e4e318e7e419e9e419ece41aeee51bf1e51cf3e51ef6e61ff8e621fae622fde724"
)
VIRIDIS: np.ndarray = np.frombuffer(bytes.fromhex(_VIRIDIS_HEX), dtype=np.uint8).reshape(256, 3)
"""The viridis colour map: 256 RGB colours (uint8), from dark blue (low) to yellow (high)."""

_WHITE, _BLACK, _RED = (255, 255, 255), (0, 0, 0), (255, 0, 0)
_ORANGE = (255, 165, 0)  # matplotlib's "orange"
_REGION_GREY = (217, 217, 217)  # the region without a heatmap (matplotlib's "0.85")
_TABLE_GREY = (237, 237, 237)  # the view around the region (matplotlib's "0.93")

_SUPER = 2  # the marks are drawn at this multiple of the picture's size, then reduced
# margins around the plot, the colour bar, tick marks (px of the picture)
_LEFT, _RIGHT, _TOP, _BOTTOM = 82, 26, 70, 58
_BAR_GAP, _BAR_WIDTH, _BAR_LABELS = 16, 16, 58
_TICK = 5
_ASPECT = (0.3, 1.6)  # the plot's height / width: a view beyond these is widened (or heightened)
_TEXT, _TITLE_TEXT = 14, 13  # font sizes (px)


@dataclass(frozen=True)
class Layout:
    """Where a panel lies in its picture: the view on the table and the pixels that show it.

    Attributes
    ----------
    size : tuple of 2 ints
        Width and height of the picture (px).
    box : tuple of 4 ints
        Left, top, right and bottom edge of the plot (px): it covers the columns
        ``left .. right - 1`` and the rows ``top .. bottom - 1``.
    view : tuple of 4 floats
        ``(x_lo, x_hi, y_lo, y_hi)``: the part of the table shown (m, base frame).
    scale : float
        Pixels per metre, the same along x and y.
    colour_bar : bool
        Whether the picture has a colour bar (a heatmap is shown).
    """

    size: tuple[int, int]
    box: tuple[int, int, int, int]
    view: tuple[float, float, float, float]
    scale: float
    colour_bar: bool

    def pixel(self, x: Any, y: Any) -> tuple[np.ndarray, np.ndarray]:
        """Column and row (px, fractional) of base-frame points: x upwards, y to the left.

        Parameters
        ----------
        x, y : array_like
            Coordinates in the base frame (m), broadcast against each other.

        Returns
        -------
        col, row : ndarray
            Pixel coordinates, from the picture's top-left corner.
        """
        x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
        return self.box[0] + (self.view[3] - y) * self.scale, self.box[1] + (self.view[1] - x) * self.scale


@dataclass(frozen=True)
class _Scene:
    """What a panel shows, ready to draw: the cells' colours and the marks' positions."""

    extent: tuple[float, float, float, float]  # the region: x_lo, x_hi, y_lo, y_hi (m)
    cells: np.ndarray  # (n_x, n_y, 3) uint8, seen from above: rows x descending, columns y descending
    known: np.ndarray  # (n_x, n_y) bool: the cells that have a value
    limits: tuple[float, float] | None  # the colour scale, None without a heatmap
    demos: np.ndarray
    infeasible: np.ndarray
    proposals: np.ndarray
    footprints: np.ndarray | None  # (k, 4, 2): each proposal's footprint box, corners (x, y)
    head_length: float  # the object's head: from the origin to its footprint's front edge (m)


def _points(pts: Any) -> np.ndarray:
    """Contexts as an ``(n, 3)`` float array (``(0, 3)`` for None or none)."""
    if pts is None or len(pts) == 0:
        return np.zeros((0, 3))
    return np.atleast_2d(np.asarray(pts, dtype=float))


def _scene(panel: Mapping) -> _Scene:
    contexts = np.asarray(panel["contexts"], dtype=float)
    values = panel.get("values")
    how = panel.get("how", "max")
    xs, ys, image = xy_aggregate(contexts, np.zeros(len(contexts)) if values is None else values, how)
    step_x = xs[1] - xs[0] if len(xs) > 1 else 0.05
    step_y = ys[1] - ys[0] if len(ys) > 1 else 0.05
    extent = (xs[0] - step_x / 2, xs[-1] + step_x / 2, ys[0] - step_y / 2, ys[-1] + step_y / 2)
    seen = image.T[::-1, ::-1]  # image[i, j] is at (xs[j], ys[i]): x from the top, y from the left
    known = np.isfinite(seen)  # the cells with a context (and, with values, a finite value)
    if values is not None and not known.any():  # nothing to show: the region without a heatmap
        values = None
        known = np.isfinite(xy_aggregate(contexts, np.zeros(len(contexts)), how)[2].T[::-1, ::-1])
    limits = None
    if values is None:
        cells = np.broadcast_to(np.array(_REGION_GREY, dtype=np.uint8), (*seen.shape, 3))
    else:
        lo = float(np.min(seen[known])) if panel.get("vmin") is None else float(panel["vmin"])
        hi = float(np.max(seen[known])) if panel.get("vmax") is None else float(panel["vmax"])
        if not hi > lo:  # one value everywhere: the scale around it
            half = max(0.05 * abs(lo), 0.05)
            lo, hi = lo - half, hi + half
        limits = (lo, hi)
        cells = VIRIDIS[_colour_index(np.where(known, seen, lo), lo, hi)]
    proposals = _points(panel.get("proposals"))
    footprint = panel.get("footprint")
    footprints = None
    if footprint is not None and len(proposals):
        footprints = np.stack([footprint_polygon(c, footprint) for c in proposals])
    return _Scene(
        extent=extent,
        cells=cells,
        known=known,
        limits=limits,
        demos=_points(panel.get("demos")),
        infeasible=_points(panel.get("infeasible")),
        proposals=proposals,
        footprints=footprints,
        head_length=0.0 if footprint is None else float(footprint[1]),
    )


def _colour_index(values: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Index into :data:`VIRIDIS` of each value on the scale ``[lo, hi]`` (as matplotlib's)."""
    return np.clip(np.floor((values - lo) / (hi - lo) * 256), 0, 255).astype(np.intp)


def _view(scene: _Scene) -> tuple[float, float, float, float]:
    """The part of the table to show: the region, grown to show every footprint whole."""
    x_lo, x_hi, y_lo, y_hi = scene.extent
    if scene.footprints is not None:  # the boxes with a rim of table around them
        rim = 0.06 * max(x_hi - x_lo, y_hi - y_lo)
        corners = scene.footprints.reshape(-1, 2)
        x_lo, x_hi = min(x_lo, corners[:, 0].min()) - rim, max(x_hi, corners[:, 0].max()) + rim
        y_lo, y_hi = min(y_lo, corners[:, 1].min()) - rim, max(y_hi, corners[:, 1].max()) + rim
    return x_lo, x_hi, y_lo, y_hi


def _layout(scene: _Scene, width: int) -> Layout:
    x_lo, x_hi, y_lo, y_hi = _view(scene)
    bar = scene.limits is not None
    plot_w = width - _LEFT - _RIGHT - (_BAR_GAP + _BAR_WIDTH + _BAR_LABELS if bar else 0)
    if plot_w < 50:
        raise ValueError(f"width {width}: too narrow for the picture")
    # a very narrow or very wide view is widened to keep the picture's height reasonable
    aspect = (x_hi - x_lo) / (y_hi - y_lo)
    if aspect > _ASPECT[1]:
        grow = ((x_hi - x_lo) / _ASPECT[1] - (y_hi - y_lo)) / 2
        y_lo, y_hi = y_lo - grow, y_hi + grow
    elif aspect < _ASPECT[0]:
        grow = ((y_hi - y_lo) * _ASPECT[0] - (x_hi - x_lo)) / 2
        x_lo, x_hi = x_lo - grow, x_hi + grow
    scale = plot_w / (y_hi - y_lo)
    plot_h = max(1, round((x_hi - x_lo) * scale))
    grow = (plot_h / scale - (x_hi - x_lo)) / 2  # under half a pixel: the same scale on both axes
    view = (x_lo - grow, x_hi + grow, y_lo, y_hi)
    box = (_LEFT, _TOP, _LEFT + plot_w, _TOP + plot_h)
    return Layout((width, plot_h + _TOP + _BOTTOM), box, view, scale, bar)


def layout(panel: Mapping, width: int = 660) -> Layout:
    """Where :func:`session_figure` draws ``panel``: the picture's size, the plot and its view.

    Parameters
    ----------
    panel : mapping
        A picture's panel (see :func:`session_panel`).
    width : int
        Width of the picture (px).

    Returns
    -------
    Layout
        With :meth:`Layout.pixel` mapping base-frame points to the picture's pixels.
    """
    return _layout(_scene(panel), width)


def nice_ticks(lo: float, hi: float, max_ticks: int = 6) -> np.ndarray:
    """Round tick values in ``[lo, hi]``: multiples of a step of 1, 2, 2.5 or 5 times a power of 10.

    The step is the smallest giving at most ``max_ticks`` ticks; there are at least two.

    Parameters
    ----------
    lo, hi : float
        The axis' range, finite, ``lo < hi``.
    max_ticks : int
        The most ticks wanted, at least 4.

    Returns
    -------
    ndarray
        The ticks, ascending, each rounded to the step's decimals.

    Raises
    ------
    ValueError
        For a range that is empty or not finite, or ``max_ticks < 4`` (a range may hold fewer
        than two multiples of the steps that give at most 3).
    """
    lo, hi = float(lo), float(hi)
    if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
        raise ValueError(f"nice_ticks: the range [{lo}, {hi}] is empty or not finite")
    if max_ticks < 4:
        raise ValueError(f"nice_ticks: max_ticks must be at least 4, not {max_ticks}")
    power = math.floor(math.log10((hi - lo) / max_ticks)) - 1  # a step giving too many ticks
    while True:
        for mantissa in (1.0, 2.0, 2.5, 5.0):
            step = mantissa * 10.0**power
            decimals = max(0, -power) + (mantissa == 2.5)
            k = np.arange(math.ceil(lo / step), math.floor(hi / step) + 1)
            ticks = np.round(k * step, decimals)
            ticks = ticks[(ticks >= lo) & (ticks <= hi)]
            if len(ticks) <= max_ticks:
                return ticks + 0.0  # no -0.0
        power += 1


def _tick_labels(ticks: np.ndarray) -> list[str]:
    """The ticks as text, with the decimals of their step (the font has no minus sign: a hyphen)."""
    if len(ticks) < 2:
        return [f"{t:g}" for t in ticks]
    step = float(ticks[1] - ticks[0])
    biggest = float(np.max(np.abs(ticks)))
    if biggest >= 1e5 or step < 1e-4:
        digits = max(1, math.floor(math.log10(biggest or step)) - math.floor(math.log10(step)) + 2)
        return [f"{t:.{digits}g}" for t in ticks]
    decimals = next(d for d in range(10) if abs(round(step, d) - step) <= 1e-9 * step)
    return [f"{t:.{decimals}f}" for t in ticks]


@functools.cache
def _font(size: int) -> ImageFont.FreeTypeFont | ImageFont.ImageFont:
    return ImageFont.load_default(size=size)


def _star(col: float, row: float, radius: float) -> list[tuple[float, float]]:
    """The corners of a five-pointed star pointing up (matplotlib's ``*`` marker)."""
    angles = math.pi / 2 + np.arange(10) * math.pi / 5
    radii = np.where(np.arange(10) % 2 == 0, radius, 0.381966 * radius)
    return list(zip(col + radii * np.cos(angles), row - radii * np.sin(angles), strict=True))


def _arrow(col: float, row: float, yaw: float, length: float, shaft: float) -> list[tuple[float, float]]:
    """The outline of an arrow (matplotlib's quiver arrow) from (col, row) along the object's +x."""
    head = min(5 * shaft, length)
    u = np.array([0.0, length - 0.9 * head, length - head, length, length - head, length - 0.9 * head, 0.0])
    v = np.array([-0.5, -0.5, -1.5, 0.0, 1.5, 0.5, 0.5]) * shaft
    along, across = np.array([-math.sin(yaw), -math.cos(yaw)]), np.array([math.cos(yaw), -math.sin(yaw)])
    corners = np.array([col, row]) + u[:, None] * along + v[:, None] * across
    return [tuple(p) for p in corners]


def _draw_marks(canvas: Image.Image, lay: Layout, scene: _Scene) -> None:
    """The heatmap and the marks, at :data:`_SUPER` times the picture's size, clipped to the plot."""
    s = _SUPER
    draw = ImageDraw.Draw(canvas, "RGBA")  # RGBA colours are blended

    def pixels(xy: np.ndarray) -> np.ndarray:  # (n, >= 2) base-frame (x, y, ...) -> (n, 2) canvas px
        col, row = lay.pixel(xy[:, 0], xy[:, 1])
        return s * np.stack([col, row], axis=1)

    left, top, right, bottom = (s * v for v in lay.box)
    draw.rectangle((left, top, right - 1, bottom - 1), fill=_TABLE_GREY)
    x_lo, x_hi, y_lo, y_hi = scene.extent
    (c0, r0), (c1, r1) = np.rint(pixels(np.array([[x_hi, y_hi], [x_lo, y_lo]]))).astype(int)
    size = (max(1, c1 - c0), max(1, r1 - r0))
    cells = Image.fromarray(np.ascontiguousarray(scene.cells)).resize(size, Image.Resampling.NEAREST)
    mask = None if scene.known.all() else Image.fromarray(scene.known).resize(size, Image.Resampling.NEAREST)
    canvas.paste(cells, (c0, r0), mask)

    r = 4.0 * s  # demonstrated: hollow white circles with a tick along the object's heading (+x)
    w = round(1.5 * s)
    centres = pixels(scene.demos)
    ahead = pixels(
        scene.demos[:, :2] + 1e-3 * np.column_stack([np.cos(scene.demos[:, 2]), np.sin(scene.demos[:, 2])])
    )
    heading = (ahead - centres) / np.maximum(np.linalg.norm(ahead - centres, axis=1, keepdims=True), 1e-12)
    for (c, rr), (dc, dr) in zip(centres, heading, strict=True):
        draw.ellipse((c - r - w / 2, rr - r - w / 2, c + r + w / 2, rr + r + w / 2), outline=_WHITE, width=w)
        draw.line(((c + r * dc, rr + r * dr), (c + 2.2 * r * dc, rr + 2.2 * r * dr)), fill=_WHITE, width=w)
    r = 3.5 * s  # infeasible: red crosses
    for c, rr in pixels(scene.infeasible):
        draw.line(((c - r, rr - r), (c + r, rr + r)), fill=_RED, width=2 * s)
        draw.line(((c - r, rr + r), (c + r, rr - r)), fill=_RED, width=2 * s)
    at = pixels(scene.proposals)
    if scene.footprints is not None:  # each box, the heatmap showing through; the object's head
        for c, box in zip(scene.proposals, scene.footprints, strict=True):
            corners = [tuple(p) for p in pixels(box)]
            draw.polygon(corners, fill=(*_ORANGE, 102))
            draw.line([*corners, corners[0]], fill=_ORANGE, width=round(2.5 * s), joint="curve")
            head = pixels(footprint_polygon(c, (0.0, scene.head_length, 0.0, 0.0))[:2])
            draw.line([tuple(p) for p in head], fill=_BLACK, width=2 * s)
    else:  # an arrow along the object's +x: where its head points
        x_lo, x_hi, y_lo, y_hi = scene.extent
        length = 0.08 * max(x_hi - x_lo, y_hi - y_lo) * lay.scale * s
        for (c, rr), ctx in zip(at, scene.proposals, strict=True):
            draw.polygon(_arrow(c, rr, ctx[2], length, 0.006 * (lay.box[2] - lay.box[0]) * s), fill=_ORANGE)
    for c, rr in at:  # the proposals: orange stars, a black edge
        star = _star(c, rr, 8.5 * s)
        draw.polygon(star, fill=_ORANGE)
        draw.line([*star, star[0]], fill=_BLACK, width=round(1.25 * s), joint="curve")
    # clip to the plot: what lies outside is painted over
    width, height = canvas.size
    for rect in (
        (0, 0, width - 1, top - 1),
        (0, bottom, width - 1, height - 1),
        (0, top, left - 1, bottom - 1),
        (right, top, width - 1, bottom - 1),
    ):
        draw.rectangle(rect, fill=_WHITE)


def _draw_frame(canvas: Image.Image, box: tuple[int, int, int, int]) -> None:
    """A one-pixel black frame just outside ``box`` (px of the picture), on the large canvas."""
    s = _SUPER
    left, top, right, bottom = (s * v for v in box)
    ImageDraw.Draw(canvas).rectangle(
        (left - s, top - s, right + s - 1, bottom + s - 1), outline=_BLACK, width=s
    )


def _tick_marks(canvas: Image.Image, starts: np.ndarray, direction: tuple[int, int]) -> None:
    """Tick marks from the points ``starts`` (``(n, 2)`` column, row; px of the picture) along
    ``direction`` (e.g. ``(0, 1)``: down), on the large canvas."""
    s = _SUPER
    draw = ImageDraw.Draw(canvas)
    for start in s * np.asarray(starts):
        end = start + s * _TICK * np.asarray(direction)
        draw.line((tuple(start), tuple(end)), fill=_BLACK, width=s)


def _colour_bar(canvas: Image.Image, box: tuple[int, int, int, int]) -> None:
    """The colour bar's gradient in ``box`` (px of the picture), the highest value at the top,
    with its frame, on the large canvas."""
    s = _SUPER
    left, top, right, bottom = box
    n = s * (bottom - top)
    fraction = (n - 1 - np.arange(n) + 0.5) / n  # top row: the highest value
    colours = VIRIDIS[_colour_index(fraction, 0.0, 1.0)]
    gradient = np.ascontiguousarray(np.broadcast_to(colours[:, None, :], (n, s * (right - left), 3)))
    canvas.paste(Image.fromarray(gradient), (s * left, s * top))
    _draw_frame(canvas, box)


@dataclass(frozen=True)
class _Axes:
    """The ticks of a picture and where they are (px of the picture)."""

    y: np.ndarray  # along the bottom edge
    cols: np.ndarray
    x: np.ndarray  # along the left edge
    rows: np.ndarray
    bar: np.ndarray  # along the colour bar (empty without one)
    bar_rows: np.ndarray
    bar_box: tuple[int, int, int, int]


def _axes(lay: Layout, limits: tuple[float, float] | None) -> _Axes:
    left, top, right, bottom = lay.box
    y = nice_ticks(lay.view[2], lay.view[3], int(np.clip((right - left) // 50, 4, 9)))
    x = nice_ticks(lay.view[0], lay.view[1], int(np.clip((bottom - top) // 45, 4, 8)))
    bar, bar_rows = np.zeros(0), np.zeros(0)
    if limits is not None:
        lo, hi = limits
        bar = nice_ticks(lo, hi, int(np.clip((bottom - top) // 40, 4, 6)))
        bar_rows = bottom - (bar - lo) / (hi - lo) * (bottom - top)
    bar_left = right + _BAR_GAP
    return _Axes(
        y,
        lay.pixel(0.0, y)[0],
        x,
        lay.pixel(x, 0.0)[1],
        bar,
        bar_rows,
        (bar_left, top, bar_left + _BAR_WIDTH, bottom),
    )


def _draw_axes(canvas: Image.Image, lay: Layout, axes: _Axes) -> None:
    """The plot's frame and tick marks, and the colour bar, on the large canvas."""
    left, top, right, bottom = lay.box
    _draw_frame(canvas, lay.box)
    _tick_marks(canvas, np.stack([axes.cols, np.full(len(axes.cols), bottom + 1)], axis=1), (0, 1))
    _tick_marks(canvas, np.stack([np.full(len(axes.rows), left - 1), axes.rows], axis=1), (-1, 0))
    if lay.colour_bar:
        _colour_bar(canvas, axes.bar_box)
        bar_right = axes.bar_box[2] + 1
        _tick_marks(canvas, np.stack([np.full(len(axes.bar), bar_right), axes.bar_rows], axis=1), (1, 0))


def _draw_text(image: Image.Image, lay: Layout, axes: _Axes, title: str, proposals: np.ndarray) -> None:
    """The tick labels, the axes' names, the title and the proposals' numbers, at the picture's size."""
    left, top, right, bottom = lay.box
    draw = ImageDraw.Draw(image)
    font = _font(_TEXT)
    for col, text in zip(axes.cols, _tick_labels(axes.y), strict=True):
        draw.text((col, bottom + _TICK + 4), text, fill=_BLACK, font=font, anchor="mt")
    for row, text in zip(axes.rows, _tick_labels(axes.x), strict=True):
        draw.text((left - _TICK - 5, row), text, fill=_BLACK, font=font, anchor="rm")
    for row, text in zip(axes.bar_rows, _tick_labels(axes.bar), strict=True):
        draw.text((axes.bar_box[2] + _TICK + 5, row), text, fill=_BLACK, font=font, anchor="lm")
    draw.text(((left + right) / 2, bottom + _TICK + 24), "y [m]", fill=_BLACK, font=font, anchor="mt")
    widest = max((draw.textlength(text, font=font) for text in _tick_labels(axes.x)), default=0.0)
    label = _text_image("x [m]", font).rotate(90, expand=True)  # read from the bottom up
    at = (round(left - _TICK - 12 - widest - label.width), round((top + bottom - label.height) / 2))
    image.paste(_BLACK, (*at, at[0] + label.width, at[1] + label.height), label)
    if title:
        draw.multiline_text(
            ((left + right) / 2, top - 8),
            title,
            fill=_BLACK,
            font=_font(_TITLE_TEXT),
            anchor="md",
            align="center",
        )
    if len(proposals) > 1:  # numbered 1, 2, ...: a bold number on a white box, up right of the star
        cols, rows = lay.pixel(proposals[:, 0], proposals[:, 1])
        bold = {"font": font, "anchor": "ls", "stroke_width": 0.5}
        for i, (col, row) in enumerate(zip(cols, rows, strict=True)):
            x0, y0, x1, y1 = draw.textbbox((col + 9, row - 9), str(i + 1), **bold)
            draw.rounded_rectangle((x0 - 2, y0 - 2, x1 + 2, y1 + 2), radius=2, fill=_WHITE)
            draw.text((col + 9, row - 9), str(i + 1), fill=_BLACK, stroke_fill=_BLACK, **bold)


def _render(panel: Mapping, width: int) -> Image.Image:
    """The picture of ``panel`` as an RGB image ``width`` pixels wide."""
    scene = _scene(panel)
    lay = _layout(scene, width)
    axes = _axes(lay, scene.limits)
    canvas = Image.new("RGB", (_SUPER * lay.size[0], _SUPER * lay.size[1]), _WHITE)
    _draw_marks(canvas, lay, scene)
    _draw_axes(canvas, lay, axes)
    image = canvas.reduce(_SUPER)
    _draw_text(image, lay, axes, str(panel.get("title") or ""), scene.proposals)
    return image


def _text_image(text: str, font: ImageFont.FreeTypeFont | ImageFont.ImageFont) -> Image.Image:
    """``text`` as a mask (mode L, white on black) just large enough for it."""
    x0, y0, x1, y1 = font.getbbox(text)
    mask = Image.new("L", (x1 + 2, y1 + 2), 0)
    ImageDraw.Draw(mask).text((1, 1), text, fill=255, font=font)
    return mask


def session_figure(out: str | Path | BinaryIO, panel: Mapping, width: int = 660) -> Path | BinaryIO:
    """Write one :func:`session_panel` as the teacher's picture (PNG), ``width`` pixels wide.

    The plot shows x and y at the same scale, so the picture's height follows the view's
    aspect ratio (see :func:`layout`).

    Parameters
    ----------
    out : str, Path or binary file object
        A file name (its folder is created) or a binary file object open for writing.
    panel : mapping
        The picture's panel: ``contexts`` and ``values`` (None: the region in grey, no colour
        bar), optional ``demos``, ``infeasible``, ``proposals``, ``title``, ``footprint``,
        ``vmin``, ``vmax`` and ``how`` (``"max"``, ``"min"`` or ``"mean"`` over yaw).
    width : int
        Width of the picture (px).

    Returns
    -------
    Path or binary file object
        Where the picture was written.
    """
    image = _render(panel, width)
    if hasattr(out, "write"):
        image.save(out, format="PNG", compress_level=1)
        return out
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    image.save(out, format="PNG", compress_level=1)
    return out


def session_panel(
    session: Any, proposals: np.ndarray, *, grid: int = 40, n_yaw: int = 8
) -> tuple[dict, str | None]:
    """The picture of a teaching session as a panel for :func:`session_figure`, and a warning.

    The heatmap shows, for each ``(x, y)`` cell of a ``grid`` x ``grid`` raster of the task
    region, the maximum of ``session.learner.utilities`` over ``n_yaw`` yaw values. Before the
    first demonstration a model-based strategy has no utilities yet (the first proposals are
    random): the panel then shows the task region and the proposals without a heatmap, and that
    is no warning. Demonstrated and infeasible contexts are marked; the proposals are drawn with
    the session's ``footprint`` if it has one.

    Parameters
    ----------
    session : alpromp.store.Session
        An open session (read-only is enough).
    proposals : ndarray of shape (k, 3)
        The contexts to draw as proposals (e.g. the latest proposal, or ``session.pending()``).
    grid, n_yaw : int
        Heatmap resolution in x and y, and yaw values per cell.

    Returns
    -------
    panel : dict
        The panel (also keyword arguments of :func:`alpromp.plotting.draw_heatmap`).
    warning : str or None
        Set when the heatmap could not be computed (the panel then has no values).
    """
    cand = _region_grid(session, grid, n_yaw)
    strategy = session.config["learner_params"].get("strategy")
    demos = session.contexts("demonstration")  # contexts only: no demonstration's arrays are read
    values, warning = None, None
    title = f"{session.config.get('name')}: next object pose(s)\n"
    from alpromp.strategies import find_strategy  # imported when a panel is drawn

    chosen = find_strategy(strategy)
    if len(demos) == 0 and (chosen is None or chosen.needs_model):
        title += "(no heatmap before the first demonstration)"
    else:
        try:
            values = np.asarray(session.learner.utilities(cand), dtype=float)
            title += f"heatmap: {strategy} utility, the maximum over {_hidden(session.context_type)}"
        except Exception as exc:  # the picture is a convenience; never fail the proposal on it
            warning = f"no acquisition heatmap ({type(exc).__name__}: {exc})"
            title += "(no heatmap)"
    return _panel(session, cand, values, demos, proposals, title), warning


def _panel(session: Any, cand: np.ndarray, values: np.ndarray | None, demos: np.ndarray,
           proposals: np.ndarray, title: str, **drawing: Any) -> dict:  # fmt: skip
    """A session picture's panel: its raster and values, the session's marks, ``drawing``'s
    further keyword arguments of :func:`alpromp.plotting.draw_heatmap`; every context seen from
    above (:func:`top_down`)."""
    kind = session.context_type
    return {
        "contexts": top_down(kind, cand),
        "values": values,
        **drawing,
        "demos": top_down(kind, demos),
        "infeasible": top_down(kind, session.contexts("infeasible")),
        "proposals": top_down(kind, proposals),
        "title": title,
        "footprint": session.config.get("footprint"),
    }


def top_down(kind: ContextType, contexts: Any) -> np.ndarray:
    """Contexts ``(n, D)`` of ``kind`` as a top-down picture draws them, ``(n, 3)``: the two
    dimensions of its ``plane`` and its heading (0 for a type without one); the planar
    ``(x, y, yaw)`` as they are. A picture of more than two dimensions is a projection: its cells
    aggregate over the other dimensions (:func:`_hidden` names them in the title)."""
    c = np.asarray(contexts, dtype=float).reshape(-1, kind.dim)
    i, j = kind.plane
    heading = c[:, kind.heading] if kind.heading is not None else np.zeros(len(c))
    return np.column_stack([c[:, i], c[:, j], heading])


def _hidden(kind: ContextType) -> str:
    """The dimensions a top-down picture aggregates over (``yaw`` for the planar type)."""
    hidden = [d for k, d in enumerate(kind.dimensions) if k not in kind.plane]
    return ", ".join(hidden) if hidden else "nothing"


def _region_grid(session: Any, grid: int, n_yaw: int) -> np.ndarray:
    """The contexts ``(grid * grid * n_yaw, D)`` of a picture's raster of the session's task
    region (:meth:`TaskRegion.raster <alpromp.context.TaskRegion.raster>`,
    :meth:`BoxRegion.raster <alpromp.context_types.BoxRegion.raster>`), its yaws in the
    canonical range of the object's symmetry (all of them without symmetry)."""
    return region_from_dict(session.region).raster(grid, n_yaw, session.symmetry)


def success_panel(
    session: Any, proposals: np.ndarray, *, grid: int = 40, n_yaw: int = 8
) -> tuple[dict, str | None]:
    """The map of the predicted chance of success of a teaching session, as a panel for
    :func:`session_figure`, and a warning.

    Each ``(x, y)`` cell of a ``grid`` x ``grid`` raster of the task region shows the minimum of
    ``session.learner.success_probability`` over ``n_yaw`` yaw values (the worst yaw there), on
    a colour bar from 0 to 1. Before the first demonstration there is no plan to succeed: the
    panel shows the region without values, and that is no warning. The marks are those of
    :func:`session_panel`.

    Parameters
    ----------
    session : alpromp.store.Session
        An open session (read-only is enough).
    proposals : ndarray of shape (k, 3)
        The contexts to draw as proposals.
    grid, n_yaw : int
        Resolution in x and y, and yaw values per cell.

    Returns
    -------
    panel : dict
    warning : str or None
        Set when the chance of success could not be computed (the panel then has no values).
    """
    cand = _region_grid(session, grid, n_yaw)
    demos = session.contexts("demonstration")
    values, warning = None, None
    title = f"{session.config.get('name')}: predicted chance of success\n"
    if len(demos) == 0:
        title += "(none before the first demonstration)"
    else:
        try:
            values = np.asarray(session.learner.success_probability(cand), dtype=float)
            title += f"the minimum over {_hidden(session.context_type)}"
        except Exception as exc:  # the picture is a convenience; never fail the page on it
            warning = f"no map of the chance of success ({type(exc).__name__}: {exc})"
            title += "(not available)"
    return _panel(session, cand, values, demos, proposals, title, how="min", vmin=0.0, vmax=1.0), warning


#: The pictures :func:`session_map` draws: the acquisition heatmap and the chance of success.
PANELS = {"acquisition": session_panel, "success": success_panel}


def session_map(
    session: Any,
    proposals: np.ndarray,
    out: str | Path | BinaryIO,
    *,
    grid: int = 40,
    n_yaw: int = 8,
    width: int = 660,
    what: str = "acquisition",
) -> str | None:
    """Write a top-down picture of a teaching session (PNG): values, marks and proposals.

    The panel of ``what`` (``"acquisition"``: :func:`session_panel`, ``"success"``:
    :func:`success_panel`) drawn by :func:`session_figure` to ``out`` (a file name or a binary
    file object), ``width`` pixels wide. Returns the panel's warning.
    """
    if what not in PANELS:
        raise ValueError(f"what must be one of {', '.join(PANELS)}, got {what!r}")
    panel, warning = PANELS[what](session, proposals, grid=grid, n_yaw=n_yaw)
    session_figure(out, panel, width)
    return warning
