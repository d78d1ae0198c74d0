"""The demonstration record and its validation: what every entry point accepts.

A demonstration (:class:`Demonstration`, the package's one record of it) is a trajectory of
end-effector poses in the robot base frame, ``times`` of shape ``(T,)`` (seconds, strictly
increasing) and ``poses`` of shape ``(T, 7)``, plus an optional planar object context
``(x, y, yaw)``, a JSON-safe metadata dict and, from the simulated teacher, joint positions, a
grasp family and the execution that verified it. In memory poses always follow the package
convention (``docs/architecture.md``): position ``(x, y, z)`` then a unit quaternion in
**scalar-first** order ``(qw, qx, qy, qz)``.

:func:`validate_demonstration` is the one validation of every entry point (the file readers of
:mod:`alpromp.formats` and :mod:`alpromp.rosbag`, ``ActiveLearner.add_demonstration``,
``Session.add``, the CLI and the web page): shapes, values, units (:func:`check_motion`: the
plausibility limits), metadata (:func:`check_metadata`, :func:`parse_metadata`), the context
(:func:`parse_context`); :func:`check_grasp` refuses a grasp far from the object of its
context. Errors are :class:`DemoFormatError` (a ``ValueError``) naming where and which limit,
never the values read. The files themselves (CSV, NPZ, HDF5) are :mod:`alpromp.formats`'s, ROS
bags :mod:`alpromp.rosbag`'s.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from typing import Any, Protocol

import numpy as np

from alpromp.context_types import get_context_type
from alpromp.poses import xyzw_to_wxyz

__all__ = [
    "COLUMNS",
    "QUAT_ORDERS",
    "QUAT_TOL",
    "DemoFormatError",
    "Demonstration",
    "GraspDistanceError",
    "Outcome",
    "check_grasp",
    "check_metadata",
    "check_motion",
    "check_quat_order",
    "grasp_distance_limit",
    "parse_context",
    "parse_metadata",
    "trim_rest",
    "validate_demonstration",
]

#: The two quaternion orders a file may use.
QUAT_ORDERS = ("wxyz", "xyzw")

#: Default tolerance on ``| ||q|| - 1 |`` below which a quaternion is renormalised.
QUAT_TOL = 1e-2
#: Largest accepted position coordinate (m): anything farther is not a robot arm's pose in metres.
MAX_POSITION = 100.0
#: Most samples in one demonstration (over 3 minutes at 1 kHz); longer recordings are refused.
MAX_SAMPLES = 200_000
#: Most joint positions per sample (columns of ``joint_positions``).
MAX_JOINTS = 32
#: Longest metadata JSON text (bytes) and deepest nesting of its objects and arrays.
MAX_METADATA_BYTES = 2**20
MAX_METADATA_DEPTH = 32


#: Plausibility limits on a demonstration's (and a plan's) motion, applied at every entry point
#: (:func:`check_motion`). Generous for a person guiding an arm or a teleoperated robot (the
#: fastest human reaching movements peak near 2-3 m/s and 20-30 m/s^2; industrial arms' tool
#: speeds are of the same order): a recording beyond them is almost surely a unit mistake
#: (positions in cm or mm, times in ms or ns).
MIN_DURATION = 0.1
MAX_DURATION = 600.0
#: Shortest median interval between samples (s): 10 kHz.
MIN_SAMPLE_INTERVAL = 1e-4
#: Largest end-effector speed (m/s) and acceleration (m/s^2), each measured between samples at
#: least :data:`MOTION_WINDOW` seconds apart (so that sensor noise at high rates does not count).
MAX_SPEED = 5.0
MAX_ACCELERATION = 50.0
MOTION_WINDOW = 0.05
#: Speed of the tool (m/s) below which :func:`trim_rest` counts a demonstration as at rest, 1 cm/s,
#: measured between samples :data:`REST_WINDOW` seconds apart (a quarter of a second: a
#: millimetre of sensor noise is 0.4 cm/s over it, a reach's start is not hidden).
REST_SPEED = 0.01
REST_WINDOW = 0.25
#: How far (m, horizontally in the base frame) a demonstration's grasp may lie from the object
#: frame origin of its context by default (:func:`check_grasp`): the teacher's grasps of the
#: benchmark's objects lie within 10 cm of it; a context with x and y swapped, a yaw in degrees
#: or a recording in another frame puts the grasp far beyond.
DEFAULT_GRASP_DISTANCE = 0.25
#: What :func:`grasp_distance_limit` adds to the farthest corner of an object's footprint.
GRASP_MARGIN = 0.10


#: Column names of a sample (time, position, quaternion) in each quaternion order: the CSV
#: header, and how messages name a value.
COLUMNS = {
    "wxyz": ("t", "x", "y", "z", "qw", "qx", "qy", "qz"),
    "xyzw": ("t", "x", "y", "z", "qx", "qy", "qz", "qw"),
}


class DemoFormatError(ValueError):
    """A demonstration file (or array) is malformed or fails validation.

    The message names the file, the row or demonstration where applicable, and the problem.
    """


class GraspDistanceError(DemoFormatError):
    """A demonstration's grasp lies too far from the object of its context (:func:`check_grasp`).

    Attributes
    ----------
    problem : str
        What looks wrong and its likely causes, without the way to override the check (each
        entry point names its own: a CLI flag, a control of the page, a keyword).
    """

    def __init__(self, problem: str, override: str) -> None:
        super().__init__(f"{problem}; {override}")
        self.problem = problem


class Outcome(Protocol):
    """What :attr:`Demonstration.outcome` holds: the verdict of the execution that verified a
    demonstration (:class:`alpromp.sim.Outcome` is one; this module needs no simulator)."""

    status: str
    reason: str


@dataclass
class Demonstration:
    """One demonstration in the package convention: the package's one demonstration record.

    The readers return it, the writers and :meth:`alpromp.store.Session.add` take it, and the
    simulated teacher's :meth:`alpromp.sim.Teacher.demonstrate` returns it, with the simulator's
    fields filled in; the experiments' demonstration pool
    holds it. The simulator's fields (``joint_positions``, ``grasp_family``, ``outcome``) are
    ``None`` for a recorded demonstration.

    Parameters
    ----------
    times : ndarray of shape (T,)
        Strictly increasing time stamps in seconds.
    poses : ndarray of shape (T, 7)
        End-effector poses in the base frame, ``(x, y, z, qw, qx, qy, qz)``.
    context : ndarray of shape (3,) or None
        Object context ``(x, y, yaw)`` or ``None`` when unknown.
    metadata : dict
        JSON-safe free-form information (operator, robot, source file, ...).
    joint_positions : ndarray of shape (T, n_joints) or None
        Arm joint positions at each sample (the simulated teacher's IK solution).
    grasp_family : str or None
        The kind of grasp demonstrated (the simulated teacher's ``"top"`` or ``"side"``).
    outcome : Outcome or None
        The execution that verified the demonstration (simulated teacher only). Kept in memory,
        never written to a file, and not compared by :meth:`equals`.
    """

    times: np.ndarray
    poses: np.ndarray
    context: np.ndarray | None = None
    metadata: dict[str, Any] = field(default_factory=dict)
    joint_positions: np.ndarray | None = None
    grasp_family: str | None = None
    outcome: Outcome | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        self.times = np.asarray(self.times, dtype=float)
        self.poses = np.asarray(self.poses, dtype=float)
        if self.context is not None:
            self.context = np.asarray(self.context, dtype=float)
        self.metadata = dict(self.metadata or {})
        if self.joint_positions is not None:
            self.joint_positions = np.asarray(self.joint_positions, dtype=float)
        if self.grasp_family is not None:
            self.grasp_family = str(self.grasp_family)

    @property
    def n_samples(self) -> int:
        """Number of samples ``T``."""
        return int(self.times.shape[0])

    @classmethod
    def from_any(cls, demo: Any) -> Demonstration:
        """Build from any object with ``times``, ``poses`` and optionally ``context``/``metadata``.

        Parameters
        ----------
        demo : object
            A :class:`Demonstration` (recorded, read or the simulator's) or anything duck-typed alike.

        Returns
        -------
        Demonstration
        """
        if isinstance(demo, cls):
            return demo
        try:
            times, poses = demo.times, demo.poses
        except AttributeError as exc:
            raise TypeError(
                f"expected a demonstration with 'times' and 'poses', got {type(demo).__name__}"
            ) from exc
        context = getattr(demo, "context", None)
        metadata = getattr(demo, "metadata", None)
        if not isinstance(metadata, Mapping):
            metadata = {}
        return cls(times, poses, context, dict(metadata))

    def equals(self, other: Demonstration, *, atol: float = 0.0) -> bool:
        """Whether two demonstrations hold the same data (within ``atol``): times, poses,
        context, metadata, joint positions and grasp family (not the ``outcome``)."""
        other = Demonstration.from_any(other)

        def close(a: np.ndarray | None, b: np.ndarray | None) -> bool:
            if a is None or b is None:
                return a is None and b is None
            return a.shape == b.shape and np.allclose(a, b, atol=atol, rtol=0)

        return bool(
            close(self.times, other.times)
            and close(self.poses, other.poses)
            and close(self.context, other.context)
            and close(self.joint_positions, other.joint_positions)
            and self.grasp_family == other.grasp_family
            and self.metadata == other.metadata
        )


# --------------------------------------------------------------------------------------------
# validation
# --------------------------------------------------------------------------------------------


def check_quat_order(quat_order: str | None, *, allow_none: bool = False) -> str | None:
    """``quat_order`` checked: one of :data:`QUAT_ORDERS` (bytes decoded), or None where
    ``allow_none``; a ``ValueError`` otherwise."""
    if quat_order is None and allow_none:
        return None
    if isinstance(quat_order, bytes):
        quat_order = quat_order.decode()
    if quat_order not in QUAT_ORDERS:
        raise ValueError(f"quat_order must be one of {QUAT_ORDERS}, got {quat_order!r}")
    return quat_order


def _to_wxyz(poses: np.ndarray, quat_order: str) -> np.ndarray:
    if quat_order == "wxyz":
        return poses
    return np.concatenate([poses[:, :3], xyzw_to_wxyz(poses[:, 3:])], axis=1)


def parse_context(
    value: Any, *, source: str = "context", echo: bool = True, context_type: str = "planar"
) -> np.ndarray:
    """Parse and validate a context of ``context_type`` (default the planar ``(x, y, yaw)``):
    :meth:`ContextType.parse <alpromp.context_types.ContextType.parse>` (for the planar type
    :meth:`PlanarContextMap.parse <alpromp.context.PlanarContextMap.parse>`) with its errors
    raised as :class:`DemoFormatError`.

    Raises
    ------
    DemoFormatError
        If the value is not three finite numbers or its yaw lies beyond 2 pi (degrees?);
        ``echo=False`` (for what a file holds) keeps the value out of the message.
    """
    try:
        return get_context_type(context_type).parse(value, source=source, echo=echo)
    except ValueError as exc:
        raise DemoFormatError(str(exc)) from None


def validate_demonstration(
    times: Any,
    poses: Any,
    context: Any = None,
    metadata: Mapping[str, Any] | None = None,
    *,
    joint_positions: Any = None,
    grasp_family: str | None = None,
    quat_order: str = "wxyz",
    source: str = "<array>",
    row_name: Callable[[int], str] | None = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
    context_type: str = "planar",
) -> Demonstration:
    """Validate raw arrays and return a :class:`Demonstration` in the package convention.

    Parameters
    ----------
    times : array-like of shape (T,)
        Time stamps in seconds; must be finite and strictly increasing.
    poses : array-like of shape (T, 7)
        Positions and quaternions, quaternion in ``quat_order``.
    context : array-like of shape (D,), str or None
        Object context (planar: ``(x, y, yaw)``), of ``context_type``.
    metadata : mapping or None
        JSON-safe metadata.
    joint_positions : array-like of shape (T, n_joints) or None
        Joint positions at each sample; must be finite.
    grasp_family : str or None
        The kind of grasp demonstrated.
    quat_order : {"wxyz", "xyzw"}
        Quaternion order of ``poses``; the result is always ``wxyz``.
    source : str
        Name of the file or object, used in error messages.
    row_name : callable or None
        Maps a sample index to a description for messages (e.g. ``"line 7"``); default
        ``"sample i"``.
    min_length : int
        Minimum number of samples.
    quat_tol : float
        Quaternions with ``| ||q|| - 1 | <= quat_tol`` are renormalised; larger deviations
        (and zero quaternions) are rejected.
    context_type : str
        The registered type of ``context`` (:mod:`alpromp.context_types`; default ``planar``).

    Returns
    -------
    Demonstration

    Raises
    ------
    DemoFormatError
        On any validation failure; the message names ``source``, the row and the problem.
    """
    quat_order = check_quat_order(quat_order)
    row = row_name or (lambda i: f"sample {i}")
    for name, value in (("times", times), ("poses", poses)):
        if np.iscomplexobj(value):
            raise DemoFormatError(f"{source}: {name} are complex numbers; expected real values")
    try:
        times = np.array(times, dtype=float)
        poses = np.array(poses, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DemoFormatError(f"{source}: values are not numeric ({exc})") from None
    if times.ndim == 2 and times.shape[1] == 1:
        times = times[:, 0]
    if times.ndim != 1:
        raise DemoFormatError(f"{source}: times must have shape (T,), got {times.shape}")
    if poses.ndim != 2 or poses.shape[1] != 7:
        raise DemoFormatError(
            f"{source}: poses must have shape (T, 7) (x, y, z and a quaternion), got {poses.shape}"
        )
    if poses.shape[0] != times.shape[0]:
        raise DemoFormatError(f"{source}: {times.shape[0]} time stamps but {poses.shape[0]} poses")
    n = times.shape[0]
    if n < min_length:
        raise DemoFormatError(f"{source}: too few samples: {n} (at least {min_length} required)")
    if n > MAX_SAMPLES:
        raise DemoFormatError(f"{source}: {n} samples, more than {MAX_SAMPLES}; cut the recording first")
    bad_t = np.flatnonzero(~np.isfinite(times))
    if bad_t.size:
        raise DemoFormatError(f"{source}, {row(int(bad_t[0]))}: the time is not a finite number")
    bad_p = np.argwhere(~np.isfinite(poses))
    if bad_p.size:
        i, j = (int(v) for v in bad_p[0])
        name = COLUMNS[quat_order][1 + j]
        raise DemoFormatError(f"{source}, {row(i)}: non-finite value in column {name}")
    far = np.flatnonzero(np.max(np.abs(poses[:, :3]), axis=1) > MAX_POSITION)
    if far.size:
        i = int(far[0])
        raise DemoFormatError(
            f"{source}, {row(i)}: the position is more than {MAX_POSITION:g} m from the robot base "
            "(positions are in metres)"
        )
    dt = np.diff(times)
    bad_dt = np.flatnonzero(dt <= 0)
    if bad_dt.size:
        i = int(bad_dt[0]) + 1
        raise DemoFormatError(
            f"{source}, {row(i)}: the time is not greater than the previous sample's "
            "(time must be strictly increasing)"
        )
    check_motion(times, poses[:, :3], source=source, row_name=row)
    poses = _to_wxyz(poses, quat_order).copy()
    with np.errstate(over="ignore"):  # a huge component: an infinite norm, refused below
        norms = np.linalg.norm(poses[:, 3:], axis=1)
    zero = np.flatnonzero(norms < 1e-12)
    if zero.size:
        raise DemoFormatError(f"{source}, {row(int(zero[0]))}: zero quaternion")
    drift = np.abs(norms - 1.0)
    big = np.flatnonzero(drift > quat_tol)
    if big.size:
        i = int(big[0])
        raise DemoFormatError(
            f"{source}, {row(i)}: the quaternion is not a unit quaternion (its norm deviates from 1 "
            f"by more than the tolerance {quat_tol:g})"
        )
    # Renormalise only rows that drift measurably, so already-unit data round-trips exactly.
    fix = drift > 1e-12
    poses[fix, 3:] /= norms[fix, None]
    if context is not None:
        context = parse_context(context, source=f"{source}: context", echo=False, context_type=context_type)
    meta = check_metadata(metadata, source=source)
    if joint_positions is not None:
        joint_positions = _checked_joint_positions(joint_positions, n, source)
    if grasp_family is not None and not isinstance(grasp_family, str):
        raise DemoFormatError(f"{source}: grasp_family must be a string, got {type(grasp_family).__name__}")
    return Demonstration(times, poses, context, meta, joint_positions, grasp_family)


def _windowed_rates(t: np.ndarray, x: np.ndarray, window: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Finite-difference rates of ``x`` between samples at least ``window`` seconds apart.

    For every sample ``i`` the partner ``j`` is the first sample with ``t[j] >= t[i] + window``
    (the last one for a recording shorter than the window). Returns the midpoint times
    ``(t[i] + t[j]) / 2`` (strictly increasing), the rates ``(x[j] - x[i]) / (t[j] - t[i])`` and
    the indices ``i``.
    """
    j = np.searchsorted(t, t + window, side="left")
    i = np.flatnonzero(j < len(t))
    if i.size == 0:
        i, j = np.array([0]), np.array([len(t) - 1])
    else:
        j = j[i]
    return 0.5 * (t[i] + t[j]), (x[j] - x[i]) / (t[j] - t[i])[:, None], i


def trim_rest(
    demo: Any, *, speed: float = REST_SPEED, source: str = "demonstration"
) -> tuple[Demonstration, tuple[float, float]]:
    """Cut the rest at the start and the end of a demonstration.

    The tool's speed is measured between samples :data:`REST_WINDOW` seconds apart (so that
    sensor noise does not count as motion); the demonstration is kept from the start of the
    first such interval at or above ``speed`` to the end of the last one, and its times start
    at 0 again.

    Parameters
    ----------
    demo : Demonstration or compatible
        The demonstration (positions in metres, times in seconds).
    speed : float
        Speed (m/s) below which the tool is at rest; default :data:`REST_SPEED`, 1 cm/s.
    source : str
        Name for messages (e.g. the file).

    Returns
    -------
    demo : Demonstration
        The trimmed demonstration (the same samples, fewer of them).
    trimmed : (float, float)
        Seconds cut at the start and at the end.

    Raises
    ------
    DemoFormatError
        If the tool never moves at ``speed`` (nothing would be left).
    """
    d = Demonstration.from_any(demo)
    t, pos = d.times, d.poses[:, :3]
    _, rates, i = _windowed_rates(t, pos, REST_WINDOW)
    j = np.minimum(np.searchsorted(t, t[i] + REST_WINDOW), len(t) - 1)  # the partners of i
    moving = np.flatnonzero(np.linalg.norm(rates, axis=1) >= speed)
    if moving.size == 0:
        raise DemoFormatError(
            f"{source}: the tool never moves faster than {100 * speed:g} cm/s, so trimming its rest "
            "would leave nothing; are the positions in metres?"
        )
    first, last = int(i[moving[0]]), int(j[moving[-1]])
    keep = slice(first, last + 1)
    trimmed = replace(
        d,
        times=t[keep] - t[first],
        poses=d.poses[keep],
        joint_positions=None if d.joint_positions is None else d.joint_positions[keep],
    )
    return trimmed, (float(t[first] - t[0]), float(t[-1] - t[last]))


def check_motion(
    times: np.ndarray,
    positions: np.ndarray,
    *,
    source: str = "<array>",
    what: str = "demonstration",
    row_name: Callable[[int], str] | None = None,
) -> None:
    """Refuse a motion no arm makes: the plausibility limits, with the likely unit mistake named.

    ``times`` (strictly increasing, seconds) and ``positions`` ``(T, 3)`` (metres) must satisfy

    * duration :math:`t_{T-1} - t_0` in [:data:`MIN_DURATION`, :data:`MAX_DURATION`],
    * median sample interval at least :data:`MIN_SAMPLE_INTERVAL`,
    * speed ``|p_j - p_i| / (t_j - t_i) <=`` :data:`MAX_SPEED` and acceleration (the same
      difference of those velocities) ``<=`` :data:`MAX_ACCELERATION`, where each pair of
      samples is at least :data:`MOTION_WINDOW` apart.

    The messages describe the problem by the limit, never by values read from the input.

    Raises
    ------
    DemoFormatError
        Naming ``source`` and the first sample beyond a limit.
    """
    row = row_name or (lambda i: f"sample {i}")
    units = "positions must be in metres (not cm or mm) and times in seconds (not ms)"
    duration = float(times[-1] - times[0])
    if duration < MIN_DURATION:
        raise DemoFormatError(
            f"{source}: the {what} lasts less than {MIN_DURATION:g} s; times must be in seconds "
            "(are they in minutes, or are the stamps of a recording wrong?)"
        )
    if duration > MAX_DURATION:
        raise DemoFormatError(
            f"{source}: the {what} lasts longer than {MAX_DURATION:g} s; times must be in seconds "
            "(are they in milliseconds or nanoseconds?) and a recording cut to the motion"
        )
    if len(times) > 1 and float(np.median(np.diff(times))) < MIN_SAMPLE_INTERVAL:
        raise DemoFormatError(
            f"{source}: its samples are less than {MIN_SAMPLE_INTERVAL * 1e3:g} ms apart (median), "
            f"faster than {1 / MIN_SAMPLE_INTERVAL / 1e3:g} kHz; times must be in seconds"
        )
    # velocities between samples a window apart, then accelerations between those velocities
    at, rate, first = times, positions, np.arange(len(times))
    for limit, does in (
        (MAX_SPEED, "moves faster than {:g} m/s"),
        (MAX_ACCELERATION, "accelerates faster than {:g} m/s^2"),
    ):
        if len(at) < 2:
            break
        at, rate, pairs = _windowed_rates(at, rate, MOTION_WINDOW)
        first = first[pairs]
        beyond = np.flatnonzero(np.linalg.norm(rate, axis=1) > limit)
        if beyond.size:
            raise DemoFormatError(
                f"{source}, {row(int(first[beyond[0]]))}: the end effector {does.format(limit)}; {units}"
            )


def grasp_distance_limit(footprint: Sequence[float] | None = None) -> float:
    """The default of :func:`check_grasp`'s ``limit`` for an object (metres).

    :data:`DEFAULT_GRASP_DISTANCE` without a footprint; with one (``[x_min, x_max, y_min,
    y_max]`` in the object's frame) the larger of that and the distance of its farthest corner
    from the object frame origin (the half-diagonal, for a footprint centred on it) plus
    :data:`GRASP_MARGIN`: a large object may be grasped anywhere on it.
    """
    if footprint is None:
        return DEFAULT_GRASP_DISTANCE
    x0, x1, y0, y1 = (float(v) for v in footprint)
    corner = max(math.hypot(x, y) for x in (x0, x1) for y in (y0, y1))
    return max(DEFAULT_GRASP_DISTANCE, corner + GRASP_MARGIN)


def check_grasp(
    grasp: Any,
    context: Any,
    limit: float,
    *,
    override: str,
    source: str = "demonstration",
    echo: bool = True,
    context_type: str = "planar",
) -> float:
    """Refuse a grasp farther than ``limit`` from the object of its context.

    The grasp is the demonstration's pose at the grasp phase, its last pose (the package's
    convention, see ``docs/architecture.md``); its distance is the horizontal one, in the base
    frame, from the object frame origin that the map ``g`` gives the context
    (the ``(x, y)`` of :meth:`FrameMap.object_poses <alpromp.context_types.FrameMap.object_poses>`;
    :meth:`~alpromp.context.PlanarContextMap.origins` for the planar type). The object's height
    is not checked: the configuration says where the object frame's origin is, not where the
    table is.

    Parameters
    ----------
    grasp : array-like
        The grasp pose (or position): its first three values are x, y, z in metres.
    context : array-like of shape (D,)
        The demonstration's context (planar: ``(x, y, yaw)``).
    limit : float
        The largest distance allowed (metres); ``inf`` accepts any.
    override : str
        How to add it anyway, appended to the message (e.g. ``"pass --force to add it anyway"``).
    source : str
        What the message names.
    echo : bool
        Whether the message shows the context (one typed by the teacher); the distance found and
        the limit are shown always, nothing else read from a file.
    context_type : str
        The registered type of ``context`` (:mod:`alpromp.context_types`).

    Returns
    -------
    float
        The distance found.

    Raises
    ------
    GraspDistanceError
        Naming the distance found, the limit and the likely causes.
    ValueError
        If ``limit`` is not a number >= 0.
    """
    if (
        isinstance(limit, bool)
        or not isinstance(limit, int | float | np.integer | np.floating)
        or not limit >= 0
    ):
        raise ValueError(f"grasp_distance must be a number of metres >= 0 (inf: unchecked), got {limit!r}")
    kind = get_context_type(context_type)
    origin = kind.context_map().object_poses(context)[0, :2]
    distance = float(np.hypot(*(np.asarray(grasp, dtype=float)[:2] - origin)))
    if distance > limit:
        at = f" at {kind.format(context)}" if echo else ""
        raise GraspDistanceError(
            f"{source}: its grasp (the last pose) lies {distance:.3f} m from the object{at} "
            f"(horizontally), farther than the {limit:.3f} m allowed (grasp_distance); are the "
            "context's x and y swapped, the demonstration recorded in another frame (positions "
            "must be in the robot's base frame), or is it the wrong context?",
            override,
        )
    return distance


def _depth(tree: Any) -> int:
    """Nesting depth of a parsed JSON value (iterative: any depth is measured safely)."""
    deepest, stack = 0, [(tree, 1)]
    while stack:
        node, d = stack.pop()
        if isinstance(node, dict | list):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in (node.values() if isinstance(node, dict) else node))
    return deepest


def parse_metadata(text: str | bytes, *, source: str = "metadata") -> dict[str, Any]:
    """A demonstration's metadata from JSON text: an object within the size and depth limits.

    Raises
    ------
    DemoFormatError
        If the text is longer than :data:`MAX_METADATA_BYTES`, not JSON, not an object, or
        nested deeper than :data:`MAX_METADATA_DEPTH`.
    """
    _metadata_size_checked(len(text), source)
    try:
        value = json.loads(text)
    except RecursionError:  # nested beyond Python's own recursion limit
        raise _too_deep(source) from None
    except (json.JSONDecodeError, UnicodeDecodeError, ValueError) as exc:
        where = f" ({exc.msg}, position {exc.pos})" if isinstance(exc, json.JSONDecodeError) else ""
        raise DemoFormatError(f"{source}: metadata is not valid JSON{where}") from None
    if _depth(value) > MAX_METADATA_DEPTH:
        raise _too_deep(source)
    if not isinstance(value, dict):
        raise DemoFormatError(f"{source}: metadata must be a JSON object")
    return value


def _metadata_size_checked(n_chars: int, source: str) -> None:
    if n_chars > MAX_METADATA_BYTES:
        raise DemoFormatError(f"{source}: metadata is longer than {MAX_METADATA_BYTES // 2**10} KiB")


def _too_deep(source: str) -> DemoFormatError:
    return DemoFormatError(f"{source}: metadata is nested deeper than {MAX_METADATA_DEPTH} levels")


def check_metadata(metadata: Mapping[str, Any] | None, *, source: str = "metadata") -> dict[str, Any]:
    """A copy of ``metadata`` once it is JSON-safe and within the limits of :func:`parse_metadata`.

    Raises
    ------
    DemoFormatError
        If it cannot be written as JSON (NaN included) or exceeds the limits.
    """
    meta = dict(metadata or {})
    try:
        text = json.dumps(meta, allow_nan=False)
    except (TypeError, ValueError, RecursionError) as exc:
        raise DemoFormatError(f"{source}: metadata is not JSON-serialisable ({exc})") from None
    _metadata_size_checked(len(text), source)  # the same limits as metadata read from a file
    if _depth(meta) > MAX_METADATA_DEPTH:
        raise _too_deep(source)
    return meta


def _checked_joint_positions(values: Any, n: int, source: str) -> np.ndarray:
    """Joint positions as a finite ``(n, n_joints)`` float array, or :class:`DemoFormatError`."""
    if np.iscomplexobj(values):
        raise DemoFormatError(f"{source}: joint positions are complex numbers; expected real values")
    try:
        q = np.array(values, dtype=float)
    except (TypeError, ValueError) as exc:
        raise DemoFormatError(f"{source}: joint positions are not numeric ({exc})") from None
    if q.ndim != 2 or q.shape[0] != n or q.shape[1] > MAX_JOINTS:
        raise DemoFormatError(
            f"{source}: joint positions must have shape ({n}, n_joints) with at most {MAX_JOINTS} "
            f"joints, got {q.shape}"
        )
    if not np.all(np.isfinite(q)):
        raise DemoFormatError(f"{source}: joint positions have non-finite values")
    return q
