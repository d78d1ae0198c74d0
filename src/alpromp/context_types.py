"""Context types: what a task instance :math:`\\eta` is, one registered object each.

The paper's method needs of a context only the map ``g`` of its Eq. (15), from the context to the
object frame in the robot base frame; nothing in it is planar. A :class:`ContextType` owns, for one
kind of task instance:

* its dimensions, their units (``"m"`` or ``"rad"``) and which of them wrap around (a period);
* its map ``g``: the object pose :math:`{}^0T_{obj}(\\eta)` of every context (``pose_of``), from
  which :class:`FrameMap` gives the map's exact affine form on end-effector poses (below);
* its region, a box over the dimensions with periodic ones wrapping (:class:`BoxRegion`);
* its parser and its text (``"x,y,z,yaw"``) and which two dimensions a top-down picture shows
  (``plane``) and which angle it draws as a heading arrow (``heading``).

Built in: ``planar`` (``(x, y, yaw)``, the paper's and the default; its map and region are
:class:`~alpromp.context.PlanarContextMap` and :class:`~alpromp.context.TaskRegion`, registered by
:mod:`alpromp.context`), ``planar-height`` (``(x, y, z, yaw)``: an object on shelves of different
heights) and ``pose`` (``(x, y, z, roll, pitch, yaw)``: a full object pose). A user's own type
is one :func:`register_context_type` call (see ``examples/custom_context_type.py``).

The affine form of any ``g``: with the object pose :math:`(t, q)`, an end-effector pose
:math:`y = (p, r)` in the object frame maps to :math:`(R(q) p + t, L(q) r)` in the base frame
(:func:`alpromp.poses.compose`), i.e. :math:`A_\\eta y + b_\\eta` with
:math:`A_\\eta = \\mathrm{diag}(R(q), L(q))` and :math:`b_\\eta = (t, 0)`. A Gaussian over
object-frame poses therefore maps exactly, for every context type; the acquisition functions use
this form (their exact path), and the planar type's trigonometric fast paths where they apply.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from alpromp._validation import check_contexts
from alpromp.context import (
    REGION_TOLERANCE,
    OutsideRegionError,
    PlanarContextMap,
    TaskRegion,
    parse_values,
    product_grid,
)
from alpromp.poses import compose, invert, quat_left_matrix, quat_multiply, quat_to_matrix, yaw_quaternion

__all__ = [
    "BoxRegion",
    "ContextType",
    "FrameMap",
    "OutsideRegionError",
    "context_type_names",
    "get_context_type",
    "region_from_dict",
    "register_context_type",
    "type_of",
]

UNITS = ("m", "rad")


wrap = PlanarContextMap.wrap_yaw


@dataclass(frozen=True)
class ContextType:
    """One kind of task instance: its dimensions, its map ``g`` (Eq. (15)), region and text.

    Parameters
    ----------
    name : str
        The type's name in configurations (``context: {type: NAME}``) and the CLI.
    dimensions : tuple of str
        The names of the context's dimensions, in order (``("x", "y", "yaw")``).
    units : tuple of str
        Each dimension's unit: ``"m"`` (a position) or ``"rad"`` (an angle).
    pose_of : callable
        The map ``g``: contexts ``(C, D)`` to object poses ``(C, 7)`` in the base frame (pose
        convention of :mod:`alpromp.poses`), before ``object_height`` is added to ``z``.
    periods : tuple of (float or None)
        Each dimension's period (``2 pi`` for a yaw that wraps around), None where it does not
        wrap. Default: ``2 pi`` for the dimension ``heading``, None for the others.
    heading : int or None
        The dimension of the object's yaw about the vertical (the picture's arrow, the axis of an
        object's rotational symmetry), None where there is none.
    plane : tuple of int
        The two dimensions a top-down picture shows (default the first two).
    heading_turns_object : bool
        Whether changing the heading turns the object about its own vertical axis (so that an
        object of rotational symmetry ``n`` is the same at headings :math:`2\\pi / n` apart:
        ``symmetry`` applies). False for ``pose``, whose yaw turns a tilted object about the
        base's vertical.
    label : str
        A description for documents and the page.
    map_factory, region_factory : callable, optional
        Give the type's own map and region classes (the planar type's fast ones); default
        :class:`FrameMap` and :class:`BoxRegion`.
    """

    name: str
    dimensions: tuple[str, ...]
    units: tuple[str, ...]
    pose_of: Callable[[np.ndarray], np.ndarray]
    periods: tuple[float | None, ...] | None = None
    heading: int | None = None
    plane: tuple[int, int] = (0, 1)
    label: str = ""
    heading_turns_object: bool = True
    map_factory: Callable[[ContextType, float], Any] | None = field(default=None, repr=False)
    region_factory: Callable[[ContextType, dict], Any] | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"a context type needs a non-empty name, got {self.name!r}")
        dims, units = tuple(self.dimensions), tuple(self.units)
        if not dims or len(set(dims)) != len(dims) or not all(isinstance(d, str) and d for d in dims):
            raise ValueError(f"context type {self.name!r}: dimensions must be distinct names, got {dims!r}")
        if len(units) != len(dims) or any(u not in UNITS for u in units):
            raise ValueError(
                f"context type {self.name!r}: units must give 'm' or 'rad' for each of {dims}, got {units!r}"
            )
        if self.heading is not None and not (0 <= self.heading < len(dims) and units[self.heading] == "rad"):
            raise ValueError(
                f"context type {self.name!r}: heading must be the index of an angle, got {self.heading!r}"
            )
        periods = self.periods
        if periods is None:
            periods = tuple(2.0 * np.pi if i == self.heading else None for i in range(len(dims)))
        periods = tuple(None if p is None else float(p) for p in periods)
        if len(periods) != len(dims) or any(p is not None and not p > 0 for p in periods):
            raise ValueError(
                f"context type {self.name!r}: periods must be positive or None for each dimension"
            )
        plane = tuple(int(i) for i in self.plane)
        if len(plane) != 2 or len(set(plane)) != 2 or any(not 0 <= i < len(dims) for i in plane):
            raise ValueError(
                f"context type {self.name!r}: plane must name two dimensions, got {self.plane!r}"
            )
        if not callable(self.pose_of):
            raise ValueError(f"context type {self.name!r}: pose_of must be callable")
        for name, value in (("dimensions", dims), ("units", units), ("periods", periods), ("plane", plane)):
            object.__setattr__(self, name, value)

    @property
    def dim(self) -> int:
        """The number of dimensions ``D``."""
        return len(self.dimensions)

    def check(self, contexts: object, name: str = "contexts") -> np.ndarray:
        """Contexts as a float array ``(C, D)`` (one context is promoted); a ``ValueError``
        naming the dimensions for any other shape or a non-finite value."""
        return check_contexts(contexts, name, self.dim, self.dimensions)

    def context_map(self, object_height: float = 0.0) -> Any:
        """The map ``g`` of this type (:class:`FrameMap`, or the type's own)."""
        factory = self.map_factory or FrameMap
        return factory(self, object_height)

    def region(self, bounds: dict) -> Any:
        """The region of ``bounds`` (``{dimension: (low, high)}``; a periodic dimension left out
        spans its whole period)."""
        factory = self.region_factory or BoxRegion.from_bounds
        return factory(self, bounds)

    def parse(self, value: Any, *, source: str = "context", echo: bool = True) -> np.ndarray:
        """One context ``(D,)`` from text (``"0.5,0,0.3,pi/2"``: commas and/or spaces, angles may
        be multiples of pi) or numbers; periodic dimensions wrapped into one period.

        Raises
        ------
        ValueError
            Naming ``source`` and the dimensions, for anything but ``D`` finite numbers, or an
            angle beyond 2 pi (almost surely degrees).
        """
        return parse_values(value, self.dimensions, self.units, self.periods, source, echo)

    def format(self, context: object) -> str:
        """``x=... y=... z=... yaw=...`` (4 decimals): how the CLI and the page name a context."""
        c = self.check(context, "context")[0]
        return " ".join(f"{d}={v:.4f}" for d, v in zip(self.dimensions, c, strict=True))

    def exact(self, context: object) -> str:
        """The context as comma-separated text that :meth:`parse` reads back to the same floats."""
        return ",".join(repr(float(v)) for v in self.check(context, "context")[0])


_REGISTRY: dict[str, ContextType] = {}


def register_context_type(context_type: ContextType) -> ContextType:
    """Register ``context_type`` under its name (for this process) and return it.

    Raises
    ------
    ValueError
        If it is not a :class:`ContextType`, or its name is taken.
    """
    if not isinstance(context_type, ContextType):
        raise ValueError(f"a context type must be a ContextType, got {context_type!r}")
    if context_type.name in _REGISTRY:
        raise ValueError(f"context type {context_type.name!r} is already registered")
    _REGISTRY[context_type.name] = context_type
    return context_type


def get_context_type(name: str | ContextType) -> ContextType:
    """The context type registered as ``name`` (a type is returned as it is); a ``ValueError``
    listing the names if there is none."""
    if isinstance(name, ContextType):
        return name
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(
            f"unknown context type {name!r}; choose one of {', '.join(context_type_names())} (a type of "
            "your own is registered with alpromp.context_types.register_context_type, for the "
            "command by `alpromp --plugin FILE.py`)"
        )
    return _REGISTRY[name]


def context_type_names() -> tuple[str, ...]:
    """Names of the registered context types, in registration order."""
    return tuple(_REGISTRY)


def type_of(region: Any) -> ContextType:
    """The context type of a region (:class:`BoxRegion` or :class:`~alpromp.context.TaskRegion`)."""
    return get_context_type(getattr(region, "context_type", "planar"))


def region_from_dict(data: dict) -> Any:
    """A region from its dictionary (:meth:`BoxRegion.to_dict`, or the planar ``{x, y, yaw}``)."""
    if not isinstance(data, dict):
        raise ValueError(f"a region must be a mapping, got {data!r}")
    name = data.get("type", "planar")
    kind = get_context_type(name)
    bounds = data.get("bounds", {k: v for k, v in data.items() if k != "type"})
    return kind.region(bounds)


class FrameMap:
    """The map ``g`` (Eq. (15)) of a context type, from its object poses (module docstring).

    ``object_height`` is added to the object frame's ``z`` (the height of the object's frame above
    the point the context names).
    """

    def __init__(self, context_type: ContextType | str, object_height: float = 0.0) -> None:
        self.context_type = get_context_type(context_type)
        h = object_height
        if (
            isinstance(h, bool)
            or not isinstance(h, (int, float, np.integer, np.floating))
            or not np.isfinite(h)
        ):
            raise ValueError(f"object_height must be a finite number (metres), got {h!r}")
        self.object_height = float(h)

    def object_poses(self, contexts: object) -> np.ndarray:
        """Object poses :math:`{}^0T_{obj}(\\eta)` ``(C, 7)`` in the base frame of contexts ``(C, D)``."""
        c = self.context_type.check(contexts)
        poses = np.array(self.context_type.pose_of(c), dtype=float).reshape(len(c), 7)
        poses[:, 2] += self.object_height
        poses[:, 3:] /= np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        return poses

    def affine(self, contexts: object) -> tuple[np.ndarray, np.ndarray]:
        """The affine form ``(A, b)`` of ``g``: ``A`` ``(C, 7, 7)``, ``b`` ``(C, 7)``."""
        poses = self.object_poses(contexts)
        a = np.zeros((len(poses), 7, 7))
        a[:, :3, :3] = quat_to_matrix(poses[:, 3:])
        a[:, 3:, 3:] = quat_left_matrix(poses[:, 3:])
        b = np.zeros((len(poses), 7))
        b[:, :3] = poses[:, :3]
        return a, b

    def apply_affine(self, vectors: object, contexts: object) -> np.ndarray:
        """:math:`A_\\eta v + b_\\eta` for every context ``(C, D)`` and vector ``(R, 7)``: ``(C, R, 7)``."""
        a, b = self.affine(contexts)
        return np.einsum("cij,rj->cri", a, np.asarray(vectors, dtype=float)) + b[:, None]

    def to_base_frame(self, poses: object, contexts: object) -> np.ndarray:
        """Object-frame poses expressed in the base frame (the map ``g``)."""
        return compose(self.object_poses(contexts), np.asarray(poses, dtype=float))

    def to_object_frame(self, poses: object, contexts: object) -> np.ndarray:
        """Base-frame poses expressed in the object frames of ``contexts``."""
        return compose(invert(self.object_poses(contexts)), np.atleast_2d(np.asarray(poses, dtype=float)))


@dataclass(frozen=True)
class BoxRegion:
    """A box of contexts of one type: bounds ``(low, high)`` per dimension; a periodic dimension
    whose range spans its period covers all values and wraps around.

    Parameters
    ----------
    context_type : str
        The registered name of the contexts' type.
    low, high : tuple of float
        The bounds, one per dimension, ``low < high``.
    """

    context_type: str
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        kind = get_context_type(self.context_type)
        object.__setattr__(self, "context_type", kind.name)
        low, high = (
            tuple(float(v) for v in np.asarray(b, dtype=float).reshape(-1)) for b in (self.low, self.high)
        )
        if len(low) != kind.dim or len(high) != kind.dim:
            raise ValueError(f"a {kind.name} region needs bounds for each of {', '.join(kind.dimensions)}")
        for d, lo, hi, period in zip(kind.dimensions, low, high, kind.periods, strict=True):
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"region bound {d} must be finite with low < high, got {(lo, hi)}")
            if period is not None and hi - lo > period + 1e-9:
                raise ValueError(f"region bound {d} cannot be wider than its period {period:.4g}")
        object.__setattr__(self, "low", low)
        object.__setattr__(self, "high", high)

    @classmethod
    def from_bounds(cls, context_type: ContextType | str, bounds: dict) -> BoxRegion:
        """The region of ``{dimension: (low, high)}``; a periodic dimension left out spans its
        whole period, centred on 0."""
        kind = get_context_type(context_type)
        if not isinstance(bounds, dict):
            raise ValueError(
                f"a region must be a mapping of the dimensions {kind.dimensions}, got {bounds!r}"
            )
        _refuse_unknown_keys(kind, bounds)
        low, high = [], []
        for d, period in zip(kind.dimensions, kind.periods, strict=True):
            if d in bounds:
                try:
                    lo, hi = (float(v) for v in bounds[d])
                except (TypeError, ValueError):
                    raise ValueError(f"region bound {d} must be two numbers, got {bounds[d]!r}") from None
            elif period is not None:
                lo, hi = -0.5 * period, 0.5 * period
            else:
                raise ValueError(f"a {kind.name} region needs bounds for {d}")
            low.append(lo)
            high.append(hi)
        return cls(kind.name, tuple(low), tuple(high))

    # ------------------------------------------------------------------ shape
    @property
    def kind(self) -> ContextType:
        """The :class:`ContextType` of the contexts."""
        return get_context_type(self.context_type)

    @property
    def dim(self) -> int:
        """The number of dimensions ``D``."""
        return len(self.low)

    def _wraps(self, i: int) -> bool:
        period = self.kind.periods[i]
        return period is not None and self.high[i] - self.low[i] >= period - 1e-9

    @property
    def extents(self) -> np.ndarray:
        """The width ``(D,)`` of every dimension (a wrapping one: its period)."""
        kind = self.kind
        return np.array(
            [kind.periods[i] if self._wraps(i) else self.high[i] - self.low[i] for i in range(self.dim)]
        )

    @property
    def periods(self) -> tuple[float | None, ...]:
        """The period of each dimension where its range wraps around, else None."""
        return tuple(self.kind.periods[i] if self._wraps(i) else None for i in range(self.dim))

    @property
    def area(self) -> float:
        """Area of the box over the type's picture plane (square metres for positions)."""
        i, j = self.kind.plane
        return (self.high[i] - self.low[i]) * (self.high[j] - self.low[j])

    # ------------------------------------------------------------------ membership
    def _tolerances(self, tolerance: tuple[float, float]) -> np.ndarray:
        tol_m, tol_rad = (float(t) for t in tolerance)
        return np.array([tol_m if u == "m" else tol_rad for u in self.kind.units])

    def contains(self, contexts: object, tolerance: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Boolean mask ``(C,)``: which contexts lie in the box, widened by ``tolerance``
        ``(metres, radians)`` on every side (angles of a wrapping dimension always do)."""
        c = self.kind.check(contexts)
        tol = self._tolerances(tolerance)
        inside = np.ones(len(c), dtype=bool)
        for i, period in enumerate(self.kind.periods):
            if self._wraps(i):
                continue
            if period is None:
                inside &= (c[:, i] >= self.low[i] - tol[i]) & (c[:, i] <= self.high[i] + tol[i])
            else:
                offset = (c[:, i] - self.low[i] + tol[i]) % period
                inside &= offset <= self.high[i] - self.low[i] + 2 * tol[i] + 1e-12
        return inside

    def check(self, context: object, tolerance: tuple[float, float] = REGION_TOLERANCE) -> None:
        """Refuse a context outside the box by more than ``tolerance`` (:class:`OutsideRegionError`)."""
        ctx = self.kind.check(context, "context")[0]
        if not self.contains(ctx, tolerance)[0]:
            raise OutsideRegionError(ctx, self, tolerance)

    def outside_problem(self, context: np.ndarray, tolerance: tuple[float, float]) -> str:
        """The words of :class:`OutsideRegionError` for ``context``."""
        kind = self.kind
        values = ", ".join(f"{v:.4g}" for v in context)
        bounds = ", ".join(
            f"{d} [{lo:.4g}, {hi:.4g}] {u}"
            for d, lo, hi, u in zip(kind.dimensions, self.low, self.high, kind.units, strict=True)
        )
        return (
            f"context ({values}) lies outside the region {bounds} (tolerance {tolerance[0]:g} m, "
            f"{tolerance[1]:g} rad); units are metres and radians"
        )

    def project(self, contexts: object) -> np.ndarray:
        """Clip into the box, wrapping periodic dimensions; a new ``(C, D)`` array."""
        c = self.kind.check(contexts).copy()
        for i, period in enumerate(self.kind.periods):
            if period is None:
                c[:, i] = np.clip(c[:, i], self.low[i], self.high[i])
            elif self._wraps(i):
                c[:, i] = wrap(c[:, i], period)
            else:
                mid = 0.5 * (self.low[i] + self.high[i])
                c[:, i] = np.clip(mid + wrap(c[:, i] - mid, period), self.low[i], self.high[i])
        return c

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` contexts drawn uniformly from the box."""
        lo, hi = np.array(self.low), np.array(self.high)
        return self.project(lo + rng.random((int(n), self.dim)) * (hi - lo))

    # ------------------------------------------------------------------ symmetry
    def _symmetry_axis(self, symmetry: int) -> int | None:
        if symmetry == 1:
            return None
        axis = self.kind.heading
        if axis is None or not self.kind.heading_turns_object:
            raise ValueError(
                f"object symmetry needs a context type whose yaw turns the object about its own "
                f"vertical axis; {self.kind.name!r} has none"
            )
        return axis

    def _fold(self, symmetry: int) -> tuple[int, float, float] | None:
        """``(heading, centre, period)`` where an object of symmetry ``n`` folds the heading into
        one period :math:`P = 2\\pi / n` about ``centre`` (0 for a heading of all values, else
        its range's middle), None where it does not (``n = 1``, a range narrower than ``P``)."""
        axis = self._symmetry_axis(symmetry)
        if axis is None:
            return None
        period = 2.0 * np.pi / symmetry
        wraps = self._wraps(axis)
        if not wraps and self.high[axis] - self.low[axis] < period:
            return None
        return axis, 0.0 if wraps else 0.5 * (self.low[axis] + self.high[axis]), period

    def canonical(self, contexts: object, symmetry: int = 1) -> np.ndarray:
        """Contexts ``(C, D)`` with the heading taken modulo :math:`2\\pi / n` for an object of
        symmetry ``n`` (as :meth:`alpromp.context.TaskRegion.canonical` for the yaw)."""
        c = self.kind.check(contexts).copy()
        fold = self._fold(symmetry)
        if fold is not None:
            axis, centre, period = fold
            c[:, axis] = centre + wrap(c[:, axis] - centre, period)
        return c

    def canonical_region(self, symmetry: int = 1) -> BoxRegion:
        """The box of canonical contexts (:meth:`canonical`): this box for ``symmetry=1``."""
        fold = self._fold(symmetry)
        if fold is None:
            return self
        axis, centre, period = fold
        low, high = list(self.low), list(self.high)
        low[axis], high[axis] = centre - 0.5 * period, centre + 0.5 * period
        return BoxRegion(self.context_type, tuple(low), tuple(high))

    def canonical_periods(self, symmetry: int = 1) -> tuple[float | None, ...]:
        """The periods of the canonical box's dimensions (:attr:`periods` with the heading's
        period :math:`2\\pi / n` where the object's symmetry folds it)."""
        periods = list(self.canonical_region(symmetry).periods)
        fold = self._fold(symmetry)
        if fold is not None:
            periods[fold[0]] = fold[2]
        return tuple(periods)

    # ------------------------------------------------------------------ grids
    def grid(self, step: float = 0.05, n_yaw: int = 8, symmetry: int = 1) -> np.ndarray:
        """Candidate grid: positions every ``step`` metres; a wrapping angle at ``n_yaw`` values a
        period apart divided by ``n_yaw``; a bounded angle at about as many per radian, end to end
        (at least its two ends). The last dimension varies fastest."""
        region, periods = self.canonical_region(symmetry), self.canonical_periods(symmetry)
        axes = []
        for lo, hi, unit, period in zip(region.low, region.high, self.kind.units, periods, strict=True):
            if unit == "m":
                axes.append(np.arange(lo, hi + 1e-9, step))
            elif period is not None:
                axes.append(wrap(lo + np.arange(n_yaw) * period / n_yaw))
            else:
                axes.append(np.linspace(lo, hi, max(2, int(round(n_yaw * (hi - lo) / (2 * np.pi))) + 1)))
        return product_grid(axes)

    def raster(self, n: int = 40, n_yaw: int = 8, symmetry: int = 1) -> np.ndarray:
        """A picture's raster: ``n`` values of each dimension of the type's ``plane`` from edge to
        edge, the other dimensions as in :meth:`grid` at ``n_yaw`` angles (positions at 3 values),
        ``(n * n * M, D)`` with the plane dimensions slowest (a picture reduces over the rest)."""
        region = self.canonical_region(symmetry)
        i, j = self.kind.plane
        rest = [k for k in range(self.dim) if k not in (i, j)]
        axes = [np.linspace(region.low[i], region.high[i], n), np.linspace(region.low[j], region.high[j], n)]
        for k in rest:
            if self.kind.units[k] == "m":
                axes.append(np.linspace(region.low[k], region.high[k], 3))
            else:
                axes.append(np.linspace(region.low[k], region.high[k], n_yaw, endpoint=False))
        grid = product_grid(axes)
        order = [i, j, *rest]
        out = np.empty_like(grid)
        out[:, order] = grid
        return out

    def to_dict(self) -> dict:
        """JSON-safe dictionary (:func:`region_from_dict` reads it back)."""
        kind = self.kind
        return {
            "type": kind.name,
            "bounds": {d: [lo, hi] for d, lo, hi in zip(kind.dimensions, self.low, self.high, strict=True)},
        }

    @classmethod
    def from_dict(cls, data: dict) -> BoxRegion:
        """Inverse of :meth:`to_dict`."""
        return region_from_dict(data)


# ---------------------------------------------------------------------- built-in types
def _refuse_unknown_keys(kind: ContextType, bounds: dict) -> None:
    """Refuse a region bound of a dimension ``kind`` does not have."""
    unknown = set(bounds) - set(kind.dimensions)
    if unknown:
        raise ValueError(
            f"unknown region key(s) {sorted(unknown)} for context type {kind.name!r} "
            f"(the keys are {', '.join(kind.dimensions)})"
        )


def _planar_region(context_type: ContextType, bounds: dict) -> TaskRegion:
    _refuse_unknown_keys(context_type, bounds)
    return TaskRegion.from_dict(bounds)


PLANAR = register_context_type(
    ContextType(
        name="planar",
        dimensions=("x", "y", "yaw"),
        units=("m", "m", "rad"),
        pose_of=PlanarContextMap().object_poses,
        heading=2,
        label="an object on the table at (x, y), turned by yaw (the paper's)",
        map_factory=lambda _, height: PlanarContextMap(height),
        region_factory=_planar_region,
    )
)


def _planar_height_poses(contexts: np.ndarray) -> np.ndarray:
    half = 0.5 * contexts[:, 3]
    zeros = np.zeros(len(contexts))
    return np.column_stack([contexts[:, :3], np.cos(half), zeros, zeros, np.sin(half)])


def _axis_quaternion(angles: np.ndarray, axis: int) -> np.ndarray:
    """Quaternions ``(C, 4)`` of turns by ``angles`` about the base axis ``axis`` (0: x, 1: y)."""
    q = np.zeros((len(angles), 4))
    q[:, 0], q[:, 1 + axis] = np.cos(0.5 * angles), np.sin(0.5 * angles)
    return q


def _pose_poses(contexts: np.ndarray) -> np.ndarray:
    # R = Rz(yaw) Ry(pitch) Rx(roll): roll about x, then pitch about y, then yaw about z (fixed axes)
    roll, pitch = _axis_quaternion(contexts[:, 3], 0), _axis_quaternion(contexts[:, 4], 1)
    quats = quat_multiply(yaw_quaternion(contexts[:, 5]), quat_multiply(pitch, roll))
    return np.column_stack([contexts[:, :3], quats])


PLANAR_HEIGHT = register_context_type(
    ContextType(
        name="planar-height",
        dimensions=("x", "y", "z", "yaw"),
        units=("m", "m", "m", "rad"),
        pose_of=_planar_height_poses,
        heading=3,
        label="an upright object at (x, y, z) turned by yaw about the vertical (shelves)",
    )
)

POSE = register_context_type(
    ContextType(
        name="pose",
        dimensions=("x", "y", "z", "roll", "pitch", "yaw"),
        units=("m", "m", "m", "rad", "rad", "rad"),
        pose_of=_pose_poses,
        heading=5,
        periods=(None, None, None, 2 * np.pi, None, 2 * np.pi),
        heading_turns_object=False,
        label="a full object pose: position, then R = Rz(yaw) Ry(pitch) Rx(roll) (fixed axes)",
    )
)
