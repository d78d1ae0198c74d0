"""Planar object contexts: the context map ``g`` (Eq. (15)) and the task region of the paper's
context type, ``planar``.

:class:`PlanarContextMap` is the one owner of the planar ``g``: a context :math:`\\eta = (x, y, \\psi)`
places the object frame at ``(x, y, object_height)`` in the robot base frame, rotated by the yaw
:math:`\\psi` about the base z axis. It maps poses between the object and the base frame, gives
the map's affine form (below), wraps yaws and parses contexts typed by a person.
:class:`TaskRegion` is the box :math:`C_d` of planar contexts (grid, sampling, membership);
``alpromp.learner.TaskRegion`` is the same class. Other kinds of contexts (an object on shelves, a
full pose, a user's own) are context types (:mod:`alpromp.context_types`), which registers this
one as ``planar``; the via-point models that map through a context type are in
:mod:`alpromp.via_points`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from typing import Any, ClassVar

import numpy as np

from alpromp._validation import check_contexts, parse_angle, parse_number
from alpromp.poses import check_poses, compose, invert, quat_left_matrix, yaw_quaternion

_COUNTS = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine")


def check_angle(value: float, name: str = "yaw", source: str = "context", *, echo: bool = True) -> None:
    """Refuse an angle ``name`` beyond 2 pi in magnitude: almost surely degrees (34 is 34 degrees,
    not 34 rad wrapped to 2.58 rad); ``echo``: whether the message may show the value.

    Raises
    ------
    ValueError
        Naming ``source`` and, with ``echo``, what the value is in radians.
    """
    if abs(value) > 2 * math.pi + 1e-9:
        hint = f" ({value:g} degrees are {math.radians(value):.4g} rad)" if echo else ""
        raise ValueError(
            f"{source}: the {name} is beyond 2 pi; {name} is in radians: is it in degrees?{hint}"
        )


def parse_values(
    value: Any,
    dimensions: tuple[str, ...],
    units: tuple[str, ...],
    periods: tuple[float | None, ...],
    source: str = "context",
    echo: bool = True,
) -> np.ndarray:
    """One context of the given dimensions, typed by a person or read from a file, checked.

    The one parser of contexts (:meth:`PlanarContextMap.parse`,
    :meth:`alpromp.context_types.ContextType.parse`).

    Parameters
    ----------
    value : str or array-like
        Comma- and/or space-separated text (an angle, ``units`` ``"rad"``, may be a multiple of
        pi such as ``pi/2``: :func:`alpromp._validation.parse_angle`) or ``D`` numbers.
    dimensions, units, periods : tuple
        Names, units (``"m"`` or ``"rad"``) and periods (None: no wrap) of the ``D`` dimensions.
    source : str
        Where the value came from, for error messages.
    echo : bool
        Whether messages may quote the value: yes for what a person typed, no for what a file holds.

    Returns
    -------
    ndarray of shape (D,)
        The context, each periodic dimension wrapped into ``[-period / 2, period / 2)`` (a value
        already there is kept exactly).

    Raises
    ------
    ValueError
        Unless it is ``D`` finite numbers with no angle beyond 2 pi (:func:`check_angle`), naming
        ``source``.
    """
    n, names = len(dimensions), ",".join(dimensions)
    if isinstance(value, str):
        parts = [p for p in value.replace(",", " ").split() if p]
        try:  # a part beyond the last dimension is read in its unit, then counted
            arr = np.array(
                [
                    parse_angle(p) if units[min(i, n - 1)] == "rad" else parse_number(p)
                    for i, p in enumerate(parts)
                ],
                dtype=float,
            )
        except ValueError:
            shown = f" {value!r}" if echo else ""
            raise ValueError(f"{source}: cannot parse context{shown}; expected '{names}'") from None
    else:
        try:
            arr = np.asarray(value, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            count = _COUNTS[n - 1] if n <= len(_COUNTS) else str(n)
            raise ValueError(f"{source}: context must be {count} numbers {names}") from None
    if arr.shape != (n,):
        raise ValueError(f"{source}: context must have {n} values ({', '.join(dimensions)}), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        shown = f" {arr.tolist()}" if echo else ""
        raise ValueError(f"{source}: context has non-finite values{shown}")
    out = arr.copy()
    for i, (name, unit, period) in enumerate(zip(dimensions, units, periods, strict=True)):
        if unit == "rad":
            check_angle(float(arr[i]), name, source, echo=echo)
        if period is not None and not -0.5 * period <= arr[i] < 0.5 * period:
            out[i] = float(PlanarContextMap.wrap_yaw(arr[i], period))
    return out


_YAW_GENERATOR = quat_left_matrix(np.array([0.0, 0.0, 0.0, 1.0]))
_YAW_GENERATOR.flags.writeable = False


@dataclass(frozen=True)
class PlanarContextMap:
    """The map ``g`` of Eq. (15) from a planar context to the object frame in the base frame.

    The object frame of :math:`\\eta = (x, y, \\psi)` has origin :math:`(x, y, h)` (``h`` =
    ``object_height``) and rotation :math:`R_z(\\psi)`, i.e. the pose
    :math:`{}^0T_{obj}(\\eta) = (x, y, h, q_\\psi)` with
    :math:`q_\\psi = (\\cos\\frac\\psi2, 0, 0, \\sin\\frac\\psi2)`. An end-effector pose in the
    object frame maps to the base frame by composition,
    :math:`{}^0T_{ee} = {}^0T_{obj}(\\eta) \\cdot {}^{obj}T_{ee}` (:meth:`to_base_frame`; the
    inverse is :meth:`to_object_frame`).

    For the pose convention of :mod:`alpromp.poses` this composition is *affine* in the
    object-frame pose :math:`y = (p, q)` (:meth:`affine`, :meth:`apply_affine`):

    .. math::
        g_\\eta(y) = A_\\eta y + b_\\eta, \\quad
        A_\\eta = \\begin{pmatrix} R_z(\\psi) & 0 \\\\ 0 & L(q_\\psi) \\end{pmatrix}, \\quad
        b_\\eta = (x, y, h, 0, 0, 0, 0)

    with :math:`L(q_\\psi) = \\cos\\frac\\psi2 I + \\sin\\frac\\psi2 L(k)` the quaternion
    left-multiplication matrix (:attr:`YAW_GENERATOR` is :math:`L(k)`, :math:`k = (0, 0, 0, 1)`).
    A Gaussian :math:`N(\\mu, \\Sigma)` over poses in the object frame is therefore mapped
    *exactly* to :math:`N(A_\\eta \\mu + b_\\eta, A_\\eta \\Sigma A_\\eta^T)` in the base frame.

    Trigonometric structure (what the fast paths of :mod:`alpromp.acquisition` rely on): in
    :math:`\\theta = \\psi / 2`, :math:`A_\\eta` rotates three orthogonal planes of
    :math:`\\mathbb{R}^7` by multiples :math:`k\\theta` (:attr:`PLANE_FREQUENCIES`: the position's
    x-y plane by :math:`2\\theta = \\psi`, the quaternion planes :math:`(q_w, q_z)` and
    :math:`(q_x, q_y)` by :math:`\\theta`) and leaves ``z`` fixed. Its entries are therefore
    trigonometric polynomials of degree ``max(PLANE_FREQUENCIES)`` in :math:`\\theta`, and the
    determinant and adjugate of :math:`A_\\eta \\Sigma A_\\eta^T + S` (any :math:`\\Sigma, S`)
    of degree ``2 * sum(PLANE_FREQUENCIES)`` (the largest frequency a product of its entries can
    reach, with :math:`A_\\eta` diagonalised by :math:`e^{\\pm i k \\theta}`).

    Parameters
    ----------
    object_height : float
        Height ``h`` of the object frame origin in the base frame (metres).

    Examples
    --------
    >>> g = PlanarContextMap(object_height=-0.1)
    >>> g.object_poses([0.5, 0.0, np.pi / 2]).round(4)
    array([[ 0.5   ,  0.    , -0.1   ,  0.7071,  0.    ,  0.    ,  0.7071]])
    """

    object_height: float = 0.0

    #: Multiples of :math:`\\theta = \\psi / 2` by which :math:`A_\\eta` rotates its planes.
    PLANE_FREQUENCIES: ClassVar[tuple[int, ...]] = (2, 1, 1)
    #: :math:`L(k)`, :math:`k = (0, 0, 0, 1)`, with
    #: :math:`L(q_\\psi) = \\cos\\frac\\psi2 I + \\sin\\frac\\psi2 L(k)`.
    YAW_GENERATOR: ClassVar[np.ndarray] = _YAW_GENERATOR

    def __post_init__(self) -> None:
        h = self.object_height
        real = isinstance(h, (int, float, np.integer, np.floating)) and not isinstance(h, bool)
        if not (real and np.isfinite(h)):
            raise ValueError(f"object_height must be a finite number (metres), got {h!r}")
        object.__setattr__(self, "object_height", float(h))

    # ------------------------------------------------------------------ contexts
    @staticmethod
    def wrap_yaw(yaw: object, period: float = 2.0 * np.pi) -> np.ndarray:
        """Angles wrapped to ``[-period / 2, period / 2)`` (default ``[-pi, pi)``).

        With ``period`` :math:`2\\pi / n` (:func:`yaw_period`) this is the yaw of an object that
        looks the same turned by :math:`2\\pi / n` taken modulo its symmetry.
        """
        half = 0.5 * period
        return (np.asarray(yaw, dtype=float) + half) % period - half

    @classmethod
    def parse(cls, value: Any, *, source: str = "context", echo: bool = True) -> np.ndarray:
        """Parse and validate one context ``(x, y, yaw)`` typed by a person or read from a file.

        Parameters
        ----------
        value : str or array-like
            ``"x,y,yaw"`` (commas and/or whitespace; the yaw may be a multiple of pi such as
            ``pi/2``, see :func:`alpromp._validation.parse_angle`) or three numbers.
        source : str
            Where the value came from, for error messages.
        echo : bool
            Whether messages may quote the value: yes for what a person typed, no for what a
            file holds.

        Returns
        -------
        ndarray of shape (3,)
            The context with yaw wrapped to ``[-pi, pi)`` (a yaw already there is kept exactly).

        Raises
        ------
        ValueError
            If the value is not three finite numbers, or its yaw lies beyond 2 pi (see
            :meth:`check_radians`), naming ``source``.
        """
        return parse_values(
            value, ("x", "y", "yaw"), ("m", "m", "rad"), (None, None, 2.0 * np.pi), source, echo
        )

    @staticmethod
    def check_radians(yaw: float, source: str = "context", *, echo: bool = True) -> None:
        """Refuse a yaw beyond 2 pi in magnitude: almost surely degrees (34 is 34 degrees, not
        34 rad wrapped to 2.58 rad); ``echo`` as in :meth:`parse` (:func:`check_angle`).

        Raises
        ------
        ValueError
            Naming ``source`` and, with ``echo``, what the value is in radians.
        """
        check_angle(yaw, "yaw", source, echo=echo)

    # ------------------------------------------------------------------ the map g
    @staticmethod
    def rotation(yaw: object) -> np.ndarray:
        """Rotation matrices :math:`R_z(\\psi)` of yaws ``(...)``, shape ``(..., 3, 3)``."""
        yaw = np.asarray(yaw, dtype=float)
        cos, sin = np.cos(yaw), np.sin(yaw)
        zero, one = np.zeros_like(yaw), np.ones_like(yaw)
        rows = [[cos, -sin, zero], [sin, cos, zero], [zero, zero, one]]
        return np.stack([np.stack(r, axis=-1) for r in rows], axis=-2)

    @staticmethod
    def quaternion(yaw: object) -> np.ndarray:
        """Scalar-first quaternions :math:`q_\\psi` of the rotations :math:`R_z(\\psi)`: ``(..., 4)``."""
        return yaw_quaternion(yaw)

    def origins(self, contexts: object) -> np.ndarray:
        """Object frame origins ``(x, y, object_height)`` of contexts ``(C, 3)``; shape ``(C, 3)``."""
        c = check_contexts(contexts)
        return np.column_stack([c[:, 0], c[:, 1], np.full(len(c), self.object_height)])

    def object_poses(self, contexts: object) -> np.ndarray:
        """Object poses :math:`{}^0T_{obj}(\\eta)` ``(C, 7)`` in the base frame for contexts ``(C, 3)``."""
        c = check_contexts(contexts)
        return np.concatenate([self.origins(c), self.quaternion(c[:, 2])], axis=1)

    def affine(self, contexts: object) -> tuple[np.ndarray, np.ndarray]:
        """The affine form ``(A, b)`` of ``g`` for each context: ``A`` ``(C, 7, 7)``, ``b`` ``(C, 7)``."""
        c = check_contexts(contexts)
        a = np.zeros((len(c), 7, 7))
        a[:, :3, :3] = self.rotation(c[:, 2])
        a[:, 3:, 3:] = quat_left_matrix(self.quaternion(c[:, 2]))
        b = np.zeros((len(c), 7))
        b[:, :3] = self.origins(c)
        return a, b

    def apply_affine(self, vectors: object, contexts: object) -> np.ndarray:
        """:math:`A_\\eta v + b_\\eta` for every context ``(C, 3)`` and vector ``(R, 7)``: ``(C, R, 7)``.

        Equal to ``einsum("cij,rj->cri", A, v) + b[:, None]`` of :meth:`affine` at a fraction of
        its cost (the products of the block structure written out), for any 7-vectors (e.g.
        Gaussian means; their quaternion parts need not be unit).
        """
        c = check_contexts(contexts)
        v = np.asarray(vectors, dtype=float)
        cos, sin = np.cos(c[:, 2])[:, None], np.sin(c[:, 2])[:, None]
        ch, sh = np.cos(0.5 * c[:, 2])[:, None], np.sin(0.5 * c[:, 2])[:, None]
        out = np.empty((len(c), len(v), 7))
        out[..., 0] = cos * v[:, 0] - sin * v[:, 1] + c[:, :1]
        out[..., 1] = sin * v[:, 0] + cos * v[:, 1] + c[:, 1:2]
        out[..., 2] = v[:, 2] + self.object_height
        # rows of L(q_psi) = ch I + sh YAW_GENERATOR
        out[..., 3] = ch * v[:, 3] - sh * v[:, 6]
        out[..., 4] = ch * v[:, 4] - sh * v[:, 5]
        out[..., 5] = ch * v[:, 5] + sh * v[:, 4]
        out[..., 6] = ch * v[:, 6] + sh * v[:, 3]
        return out

    def to_base_frame(self, poses: object, contexts: object) -> np.ndarray:
        """Object-frame poses expressed in the base frame (the map ``g``), broadcasting against
        the contexts' object poses ``(C, 7)``."""
        return compose(self.object_poses(contexts), np.asarray(poses, dtype=float))

    def to_object_frame(self, poses: object, contexts: object) -> np.ndarray:
        """Base-frame poses ``(C, 7)`` (or ``(7,)``) expressed in the object frames of contexts ``(C, 3)``."""
        poses = check_poses(np.atleast_2d(poses), "poses")
        return compose(invert(self.object_poses(contexts)), poses)


def format_context(context: Any) -> str:
    """``x=... y=... yaw=...`` (4 decimals): how the CLI and the web page name a context."""
    x, y, yaw = (float(v) for v in np.asarray(context, dtype=float).reshape(3))
    return f"x={x:.4f} y={y:.4f} yaw={yaw:.4f}"


def exact_context(context: Any) -> str:
    """A context as ``x,y,yaw`` text that :meth:`PlanarContextMap.parse` reads back to the same floats
    (``repr`` precision: a yaw of -pi stays -pi, where 12 digits would read back as +pi)."""
    return ",".join(repr(float(v)) for v in np.asarray(context, dtype=float).reshape(3))


def check_symmetry(symmetry: object) -> int:
    """The order ``n`` of an object's rotational symmetry about its vertical axis, checked.

    An object of symmetry ``n`` looks the same turned by :math:`2\\pi / n` (a box: 2; a square
    block: 4; 1: no symmetry), so contexts whose yaws differ by a multiple of :math:`2\\pi / n`
    are the same task instance.

    Raises
    ------
    ValueError
        Unless ``symmetry`` is an integer >= 1.
    """
    if isinstance(symmetry, bool) or not isinstance(symmetry, (int, np.integer)) or symmetry < 1:
        raise ValueError(
            "symmetry must be an integer >= 1 (the object looks the same turned by 2 pi / symmetry; "
            f"1: no symmetry, 2: a box), got {symmetry!r}"
        )
    return int(symmetry)


def yaw_period(symmetry: int = 1) -> float:
    """The yaw period :math:`2\\pi / n` of an object of symmetry ``n`` (:func:`check_symmetry`)."""
    return 2.0 * np.pi / check_symmetry(symmetry)


#: How far (m in x, y; rad in yaw) a context may lie outside the task region before the learner
#: and the session refuse it (``add``, ``infeasible``, ``plan``): a typo such as cm for m, or
#: degrees for radians, is far outside.
REGION_TOLERANCE = (0.02, 0.05)


class OutsideRegionError(ValueError):
    """A context lies outside its region by more than the tolerance (:meth:`TaskRegion.check`,
    :meth:`alpromp.context_types.BoxRegion.check`).

    Attributes
    ----------
    context : ndarray of shape (D,)
        The context (``(x, y, yaw)`` for the planar type).
    region : TaskRegion or BoxRegion
        The region it lies outside.
    tolerance : tuple of float
        How far outside is accepted, ``(metres, radians)``.
    problem : str
        What is wrong, in words, without the way to accept it anyway (each entry point names
        its own: a keyword, a CLI flag, a control of the page).
    """

    def __init__(self, context: Any, region: Any, tolerance: tuple[float, float]) -> None:
        self.context = np.array(context, dtype=float)
        self.region, self.tolerance = region, tolerance
        self.problem = region.outside_problem(self.context, tolerance)
        super().__init__(f"{self.problem}. Pass allow_outside=True if it is meant")


@dataclass(frozen=True)
class TaskRegion:
    """Box of planar contexts :math:`C_d`: bounds on x, y (metres) and yaw (radians).

    A yaw range of width :math:`2\\pi` (the default) covers all orientations and wraps around
    (yaws wrapped by :meth:`PlanarContextMap.wrap_yaw`).
    """

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (-np.pi, np.pi)

    #: The registered name of its contexts' type (:mod:`alpromp.context_types`).
    context_type: ClassVar[str] = "planar"
    #: The number of dimensions of a context.
    dim: ClassVar[int] = 3

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            try:
                lo, hi = (float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(
                    f"task region bound {name} must be two numbers, got {getattr(self, name)!r}"
                ) from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"task region bound {name} must be finite with low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (float(lo), float(hi)))
        if self.yaw[1] - self.yaw[0] > 2 * np.pi + 1e-9:
            raise ValueError("the yaw range cannot be wider than 2 pi")

    @property
    def full_yaw(self) -> bool:
        """Whether all orientations are included."""
        return self.yaw[1] - self.yaw[0] >= 2 * np.pi - 1e-9

    @property
    def low(self) -> tuple[float, float, float]:
        """The lower bounds of ``(x, y, yaw)`` (as :attr:`BoxRegion.low
        <alpromp.context_types.BoxRegion.low>`)."""
        return (self.x[0], self.y[0], self.yaw[0])

    @property
    def high(self) -> tuple[float, float, float]:
        """The upper bounds of ``(x, y, yaw)``."""
        return (self.x[1], self.y[1], self.yaw[1])

    @property
    def extents(self) -> np.ndarray:
        """The widths ``(3,)`` of x, y and yaw (:math:`2\\pi` for all orientations)."""
        yaw = 2.0 * np.pi if self.full_yaw else self.yaw[1] - self.yaw[0]
        return np.array([self.x[1] - self.x[0], self.y[1] - self.y[0], yaw])

    @property
    def periods(self) -> tuple[float | None, float | None, float | None]:
        """The period of each dimension, None where it does not wrap: :math:`2\\pi` for a yaw of
        all orientations."""
        return (None, None, 2.0 * np.pi if self.full_yaw else None)

    def canonical_periods(self, symmetry: int = 1) -> tuple[float | None, ...]:
        """The period of each dimension of the canonical contexts (:meth:`canonical_period` for
        the yaw), None where it does not wrap."""
        return (None, None, self.canonical_period(symmetry))

    def outside_problem(self, context: np.ndarray, tolerance: tuple[float, float]) -> str:
        """The words of :class:`OutsideRegionError` for ``context``."""
        x, y, yaw = (float(v) for v in context)
        (x0, x1), (y0, y1), (yaw0, yaw1) = self.x, self.y, self.yaw
        return (
            f"context ({x:.4g}, {y:.4g}, {yaw:.4g}) lies outside the task region x [{x0:g}, {x1:g}], "
            f"y [{y0:g}, {y1:g}] m, yaw [{yaw0:.4g}, {yaw1:.4g}] rad (tolerance {tolerance[0]:g} m, "
            f"{tolerance[1]:g} rad); units are metres and radians"
        )

    def contains(self, contexts: object, tolerance: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Boolean mask ``(C,)``: which contexts lie in the region (yaw taken modulo 2 pi).

        ``tolerance`` ``(metres, radians)`` widens the box by that much on every side (a
        restricted yaw range at both ends).
        """
        tol_xy, tol_yaw = (float(t) for t in tolerance)
        c = check_contexts(contexts)
        inside = (
            (c[:, 0] >= self.x[0] - tol_xy)
            & (c[:, 0] <= self.x[1] + tol_xy)
            & (c[:, 1] >= self.y[0] - tol_xy)
            & (c[:, 1] <= self.y[1] + tol_xy)
        )
        if not self.full_yaw:
            offset = (c[:, 2] - self.yaw[0] + tol_yaw) % (2 * np.pi)
            inside &= offset <= self.yaw[1] - self.yaw[0] + 2 * tol_yaw + 1e-12
        return inside

    def check(self, context: object, tolerance: tuple[float, float] = REGION_TOLERANCE) -> None:
        """Refuse a context outside the region by more than ``tolerance`` (metres, radians).

        Raises
        ------
        OutsideRegionError
            Naming the context and the region, and the units (a context typed in cm or in
            degrees is far outside).
        """
        ctx = check_contexts(context)[0]
        if not self.contains(ctx, tolerance)[0]:
            raise OutsideRegionError(ctx, self, tolerance)

    def project(self, contexts: object) -> np.ndarray:
        """Clip positions into the box and wrap (or clip) yaw; returns a new ``(C, 3)`` array."""
        c = check_contexts(contexts).copy()
        c[:, 0] = np.clip(c[:, 0], *self.x)
        c[:, 1] = np.clip(c[:, 1], *self.y)
        if self.full_yaw:
            c[:, 2] = PlanarContextMap.wrap_yaw(c[:, 2])
        else:
            mid = 0.5 * (self.yaw[0] + self.yaw[1])
            c[:, 2] = np.clip(mid + PlanarContextMap.wrap_yaw(c[:, 2] - mid), *self.yaw)
        return c

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` contexts drawn uniformly from the region."""
        u = rng.random((int(n), 3))
        lo = np.array([self.x[0], self.y[0], self.yaw[0]])
        hi = np.array([self.x[1], self.y[1], self.yaw[1]])
        return self.project(lo + u * (hi - lo))

    def canonical_yaw_range(self, symmetry: int = 1) -> tuple[float, float]:
        """The yaws ``(low, high)`` of one representative of every task instance of an object of
        symmetry ``n`` (:func:`check_symmetry`): the region's yaw range intersected with one
        period :math:`P = 2\\pi / n`.

        With ``n = 1`` that is the region's own range. Otherwise, for a region of all
        orientations the range :math:`[-\\pi / n, \\pi / n)`; for a restricted range
        :math:`[\\psi_0, \\psi_1]` of width at least :math:`P` the period centred on it,
        :math:`[c - P/2, c + P/2)` with :math:`c = (\\psi_0 + \\psi_1) / 2`; for a narrower one
        the range itself (no two of its yaws are then the same instance). :meth:`canonical`
        maps every yaw into it.
        """
        period = yaw_period(symmetry)
        if symmetry == 1 or (not self.full_yaw and self.yaw[1] - self.yaw[0] < period):
            return self.yaw
        centre = self._yaw_centre
        return (centre - 0.5 * period, centre + 0.5 * period)

    @property
    def _yaw_centre(self) -> float:
        """The centre of the canonical yaws: 0 for all orientations, else the range's middle."""
        return 0.0 if self.full_yaw else 0.5 * (self.yaw[0] + self.yaw[1])

    def canonical(self, contexts: object, symmetry: int = 1) -> np.ndarray:
        """Contexts ``(C, 3)`` with their yaws taken modulo the period :math:`P = 2\\pi / n` of an
        object of symmetry ``n``: :math:`\\psi \\mapsto c + w_P(\\psi - c)`, with :math:`w_P`
        the wrap to :math:`[-P/2, P/2)` (:meth:`PlanarContextMap.wrap_yaw`) and ``c`` the centre
        of :meth:`canonical_yaw_range` (0 for a region of all orientations, so
        :math:`[-\\pi/n, \\pi/n)`). A yaw of a restricted range narrower than :math:`P` is
        kept; ``n = 1`` returns the contexts unchanged (a copy).
        """
        c = check_contexts(contexts).copy()
        if check_symmetry(symmetry) > 1:
            centre = self._yaw_centre
            c[:, 2] = centre + PlanarContextMap.wrap_yaw(c[:, 2] - centre, yaw_period(symmetry))
        return c

    def canonical_period(self, symmetry: int = 1) -> float | None:
        """The period :math:`P = 2\\pi / n` in which the canonical yaws (:meth:`canonical_yaw_range`)
        wrap around, None where they are narrower than a period (a restricted range)."""
        low, high = self.canonical_yaw_range(symmetry)
        period = yaw_period(symmetry)
        return period if high - low >= period - 1e-9 else None

    def canonical_region(self, symmetry: int = 1) -> TaskRegion:
        """The region of canonical contexts (:meth:`canonical_yaw_range`): this region for
        ``n = 1``."""
        yaw = self.canonical_yaw_range(symmetry)
        return self if yaw == self.yaw else TaskRegion(self.x, self.y, yaw)

    def grid(self, step: float = 0.05, n_yaw: int = 8, symmetry: int = 1) -> np.ndarray:
        """The paper's candidate grid: x, y every ``step`` metres, ``n_yaw`` evenly spaced yaws.

        For an object of symmetry ``n`` (:func:`check_symmetry`) the yaws cover only the
        canonical range (:meth:`canonical_yaw_range`): ``n_yaw`` yaws a period :math:`P` apart
        divided by ``n_yaw`` where the range is a whole period (a period's two ends are one
        instance), else evenly from end to end.
        """
        xs = np.arange(self.x[0], self.x[1] + 1e-9, step)
        ys = np.arange(self.y[0], self.y[1] + 1e-9, step)
        low, high = self.canonical_yaw_range(symmetry)
        period = self.canonical_period(symmetry)
        if period is not None:
            yaws = PlanarContextMap.wrap_yaw(low + np.arange(n_yaw) * period / n_yaw)
        else:
            yaws = np.linspace(low, high, n_yaw)
        return product_grid([xs, ys, yaws])

    def raster(self, n: int = 40, n_yaw: int = 8, symmetry: int = 1) -> np.ndarray:
        """A picture's raster of the region, ``(n * n * n_yaw, 3)``: ``n`` values of x and of y
        from edge to edge, ``n_yaw`` yaws evenly over the canonical range
        (:meth:`canonical_yaw_range`) from its low end, the high end excluded."""
        low, high = self.canonical_yaw_range(symmetry)
        return product_grid(
            [
                np.linspace(self.x[0], self.x[1], n),
                np.linspace(self.y[0], self.y[1], n),
                np.linspace(low, high, n_yaw, endpoint=False),
            ]
        )

    @property
    def area(self) -> float:
        """Area of the x-y box in square metres."""
        return (self.x[1] - self.x[0]) * (self.y[1] - self.y[0])

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {k: list(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> TaskRegion:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(x=tuple(data["x"]), y=tuple(data["y"]), yaw=tuple(data.get("yaw", (-np.pi, np.pi))))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"a task region needs x and y bounds: {exc}") from None


def product_grid(axes: Sequence[np.ndarray]) -> np.ndarray:
    """Every combination of the axes' values, ``(prod(len), len(axes))``, the first axis slowest
    and the last fastest (a region's grid and raster: for the planar ``(x, y, yaw)``, x slowest)."""
    mesh = np.meshgrid(*axes, indexing="ij")
    return np.column_stack([m.ravel() for m in mesh])
