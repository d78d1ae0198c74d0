"""ROS bags: demonstrations from recordings, plans to a robot stack; no ROS installation needed.

Reading and writing use the pure-Python `rosbags <https://ernw.gitlab.io/rosbags/>`_ library
(``pip install 'alpromp[ros]'``), imported only when a bag is read or written, so importing
:mod:`alpromp.rosbag` (and :mod:`alpromp.formats`, which reads bags through it) stays fast.

Reading (:func:`read_rosbag`)
    ROS 1 ``.bag`` files and ROS 2 bags (a folder with ``metadata.yaml``, SQLite ``.db3`` or
    MCAP storage, or a bare ``.mcap``/``.db3`` file). Two kinds of topic give the end-effector
    pose:

    ``geometry_msgs/msg/PoseStamped``
        One sample per message; all messages must share one ``header.frame_id`` (the base
        frame, recorded in the metadata).
    ``tf2_msgs/msg/TFMessage`` (``/tf``)
        ``parent`` and ``child`` name the frames (e.g. ``base`` and ``tool0``); the pose of
        ``child`` in ``parent`` is composed from the chain of transforms that links them (e.g.
        ``base -> link1 -> tool0``, any edge may also be traversed from child to parent),
        taking fixed parts from ``/tf_static``. Sample times are the stamps of the moving
        (``/tf``) transform of the chain with the fewest samples; the other moving transforms
        are interpolated at those stamps (linear in position, slerp in orientation), never
        extrapolated: stamps outside their recorded span are dropped.

        The transforms read (the topic's within the cut, and ``/tf_static``) must form a tree
        of frames, as tf2 requires, whichever frames are asked for: each frame has at most one
        parent frame, counting every transform read, static and moving, at any stamp; and going
        from frame to parent never comes back to a frame (no loop). A moving transform sent
        more than once with the same stamp must give the same pose each time: position within
        :data:`REPEAT_TOL` metres and each quaternion component within :data:`REPEAT_TOL`
        (``q`` and ``-q`` are the same rotation); such a repeat is dropped (the first one is
        kept), so every stamp is one sample, and a repeat with another pose is refused. Static
        transforms are not looked up by stamp: the latest one of each pair of frames wins, as
        in tf2.

    Times are the messages' **header stamps** in seconds, made relative to the first kept
    sample (so the demonstration starts at ``t = 0``); that sample's absolute stamp is kept in
    the metadata (``rosbag.stamp0_ns``, nanoseconds). ``start`` and ``end`` cut a
    demonstration out of a longer recording: seconds on the bag's clock (the time each message
    was recorded, as ``ros2 bag info`` and ``rqt_bag`` show) after the first message of the
    recording on any topic; messages recorded outside ``[start, end]`` are ignored (static
    transforms are always used). Quaternions are converted from ROS's scalar-last ``xyzw``
    to the package's scalar-first ``wxyz`` here. The result goes through
    :func:`alpromp.demonstration.validate_demonstration`, so all the usual checks apply; a bag
    carries no object context (give one with ``context``). Bags are often large (camera
    images, ...): only the chosen topic's messages (and ``/tf_static``) are read, so the size
    limit of demonstration files does not apply, but :data:`~alpromp.demonstration.MAX_SAMPLES` does.

Writing (:func:`write_rosbag`, :func:`write_joint_rosbag`)
    A ROS 2 bag folder (SQLite storage by default, or MCAP; rosbag2 format version 8) with one
    ``geometry_msgs/msg/PoseStamped`` message per sample on :data:`PLAN_TOPIC` and
    ``header.frame_id`` :data:`PLAN_FRAME`; header stamps and record times are the
    trajectory's times (seconds from ``t = 0``, offset by ``start_ns``). The context and the
    metadata are stored as JSON in the bag's ``custom_data`` under ``alpromp``. A joint-space
    plan (:func:`write_joint_rosbag`) is one ``trajectory_msgs/msg/JointTrajectory`` message
    with every point, on :data:`JOINT_PLAN_TOPIC`.

Every problem raises :class:`~alpromp.demonstration.DemoFormatError` naming the bag: unreadable or
truncated bags, a topic that is missing (the message lists the topics and their types), of
another message type or without messages in the cut, a frame that never appears (the message
lists the frames seen), frames not linked by transforms, transforms that are not a tree (the
message names the frame with two parents and its parents, or the frames of the loop), a stamp
repeated with another pose (the message names the transform's frames; it quotes no values read
from the bag, only the tolerance).
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from alpromp.demonstration import (
    MAX_SAMPLES,
    QUAT_TOL,
    DemoFormatError,
    Demonstration,
    validate_demonstration,
)
from alpromp.poses import compose, invert, slerp, wxyz_to_xyzw, xyzw_to_wxyz

__all__ = [
    "POSE_STAMPED",
    "TF_MESSAGE",
    "TF_TOPIC",
    "TF_STATIC_TOPIC",
    "PLAN_TOPIC",
    "PLAN_FRAME",
    "JOINT_PLAN_TOPIC",
    "JOINT_TRAJECTORY",
    "BAG_SUFFIXES",
    "REPEAT_TOL",
    "MAX_CHUNK_BYTES",
    "is_rosbag",
    "read_rosbag",
    "write_rosbag",
    "write_joint_rosbag",
]

POSE_STAMPED = "geometry_msgs/msg/PoseStamped"
TF_MESSAGE = "tf2_msgs/msg/TFMessage"
TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
#: Topic and frame of a plan written by :func:`write_rosbag` (and ``alpromp session plan``).
PLAN_TOPIC = "/alpromp/plan"
PLAN_FRAME = "base"
#: Topic of a joint-space plan written by :func:`write_joint_rosbag` (``session plan --space joint``).
JOINT_PLAN_TOPIC = "/alpromp/joint_plan"
JOINT_TRAJECTORY = "trajectory_msgs/msg/JointTrajectory"
JOINT_TRAJECTORY_POINT = "trajectory_msgs/msg/JointTrajectoryPoint"
#: Largest compressed chunk of a bag unpacked (bytes); ROS 1 and MCAP writers make chunks of
#: about 1 MiB by default.
MAX_CHUNK_BYTES = 64 * 2**20
#: File suffixes read as bags: ROS 1 bag, ROS 2 MCAP or SQLite storage file.
BAG_SUFFIXES = (".bag", ".mcap", ".db3")
#: Largest difference (metres in position, and in each quaternion component) between two
#: poses of one moving transform at one stamp that still counts as the same pose, sent twice.
REPEAT_TOL = 1e-9

_ROSBAG2_VERSION = 8
_INSTALL_HINT = "reading and writing ROS bags needs the 'rosbags' package: pip install 'alpromp[ros]'"


def is_rosbag(path: str | Path) -> bool:
    """Whether ``path`` is read as a ROS bag: a ``.bag``, ``.mcap`` or ``.db3`` file, or a
    folder holding ``metadata.yaml`` (a ROS 2 bag, whatever its name)."""
    path = Path(path)
    if path.is_dir():
        return (path / "metadata.yaml").is_file()
    return path.suffix.lower() in BAG_SUFFIXES


# --------------------------------------------------------------------------------------------
# opening a bag
# --------------------------------------------------------------------------------------------


def _rosbags() -> Any:
    """The ``rosbags.highlevel`` module, imported on first use, with bounded decompression."""
    try:
        from rosbags import highlevel
    except ImportError as exc:
        raise ImportError(_INSTALL_HINT) from exc
    _bound_decompression()
    return highlevel


def _unpacked_size_checked(size: int, name: str) -> None:
    if size > MAX_CHUNK_BYTES:  # a ValueError: _bag_errors names the bag
        raise ValueError(f"a {name}-compressed chunk unpacks to more than {MAX_CHUNK_BYTES // 2**20} MiB")


def _bounded(decompressor_type: Callable[[], Any], name: str) -> Callable[..., bytes]:
    """A one-shot decompression that stops beyond :data:`MAX_CHUNK_BYTES` and refuses."""

    def decompress(data: bytes, *_: Any) -> bytes:
        out = decompressor_type().decompress(data, max_length=MAX_CHUNK_BYTES + 1)
        _unpacked_size_checked(len(out), name)
        return out

    return decompress


def _bound_decompression() -> None:
    """Replace the decompressors that ``rosbags`` looks up (ROS 1 bz2 and lz4 chunks, MCAP lz4
    and zstd chunks) by bounded ones, so that a small bag cannot unpack to gigabytes: rosbags
    decompresses a whole chunk at once and checks its declared size only afterwards.
    Idempotent."""
    import bz2

    from rosbags.rosbag1 import reader as ros1
    from rosbags.rosbag2 import storage_mcap as mcap

    if getattr(ros1, "_alpromp_bounded", False):
        return
    ros1.decompressors["bz2"] = _bounded(bz2.BZ2Decompressor, "bz2")
    with contextlib.suppress(ImportError):  # without lz4, rosbags reads no lz4 chunk either
        from lz4.frame import LZ4FrameDecompressor

        ros1.decompressors["lz4"] = mcap.DECOMPRESSORS["lz4"] = _bounded(LZ4FrameDecompressor, "lz4")
    zstd = mcap.DECOMPRESSORS.get("zstd")
    if zstd is not None:

        def zstd_checked(data: bytes, size: int) -> bytes:
            _unpacked_size_checked(size, "zstd")  # MCAP declares it; rosbags checks it after
            return zstd(data, size)

        mcap.DECOMPRESSORS["zstd"] = zstd_checked
    ros1._alpromp_bounded = True


class _Folder:
    """A ROS 2 bag folder for rosbags' path protocol, reporting no suffix.

    ``AnyReader`` takes every path ending in ``.bag`` for a ROS 1 bag file, but a ROS 2 bag
    folder may be named ``plan.bag`` as well; everything else is the wrapped path's.
    """

    suffix = ""

    def __init__(self, path: Path) -> None:
        self._path = path

    def __getattr__(self, name: str) -> Any:
        return getattr(self._path, name)

    def __truediv__(self, key: Any) -> Path:
        return self._path / key

    def __fspath__(self) -> str:
        return os.fspath(self._path)

    def __str__(self) -> str:
        return str(self._path)

    def __repr__(self) -> str:
        return repr(self._path)


@contextlib.contextmanager
def _bag_errors(source: str) -> Iterator[None]:
    """Report any failure of the bag library as a :class:`DemoFormatError` naming the bag.

    Wraps only calls into ``rosbags`` (open, iterate, deserialise): a damaged file can make a
    parser fail in many ways, and none of them should surface as a traceback.
    """
    try:
        yield
    except DemoFormatError:
        raise
    except Exception as exc:
        detail = str(exc) or type(exc).__name__
        raise DemoFormatError(f"{source}: not a readable ROS bag ({detail})") from None


@contextlib.contextmanager
def _open_bag(path: Path, source: str) -> Iterator[Any]:
    """An open ``rosbags.highlevel.AnyReader`` on one bag file or folder."""
    highlevel = _rosbags()
    if not path.exists():
        raise DemoFormatError(f"{source}: no such file or folder")
    if path.is_dir() and not (path / "metadata.yaml").is_file():
        raise DemoFormatError(f"{source}: a folder without metadata.yaml is not a ROS 2 bag")
    target: Any = _Folder(path) if path.is_dir() else path
    with _bag_errors(source):
        from rosbags.typesys import Stores, get_typestore

        # Only used for ROS 2 bags that embed no message definitions (as ROS 2 Humble writes
        # them); PoseStamped and TFMessage are the same in every ROS 2 distribution.
        reader = highlevel.AnyReader([target], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    try:
        yield reader
    finally:
        with contextlib.suppress(Exception):
            reader.close()


def _messages(reader: Any, connections: list[Any], source: str, window: tuple[int, int] | None) -> Iterator:
    """``(connection, record_time_ns, message)`` of ``connections``, recorded within ``window``."""
    if not connections:  # rosbags reads every connection when given none
        return
    start, stop = window if window is not None else (None, None)
    with _bag_errors(source):
        it = reader.messages(connections=connections, start=start, stop=stop)
    while True:
        with _bag_errors(source):
            try:
                conn, t, raw = next(it)
            except StopIteration:
                return
            msg = reader.deserialize(raw, conn.msgtype)
        yield conn, t, msg


def _topics_text(reader: Any) -> str:
    items = sorted({(c.topic, c.msgtype) for c in reader.connections})
    return ", ".join(f"{t} ({m})" for t, m in items) or "none"


def _frame(name: str | None) -> str | None:
    """A tf frame id without the leading '/' that ROS 1 allowed."""
    return None if name is None else name.strip().lstrip("/")


def _stamp_ns(stamp: Any) -> int:
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def _window(reader: Any, start: float | None, end: float | None, source: str) -> tuple[int, int] | None:
    """The record-time window ``[start, end]`` (seconds after the first message) in bag nanoseconds."""
    if start is None and end is None:
        return None
    for name, v in (("start", start), ("end", end)):
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise DemoFormatError(f"{source}: {name} must be a time >= 0 s, got {v!r}")
    if start is not None and end is not None and end <= start:
        raise DemoFormatError(f"{source}: end ({end:g} s) must be later than start ({start:g} s)")
    with _bag_errors(source):
        t0, t1 = int(reader.start_time), int(reader.end_time)
    lo = t0 + (0 if start is None else round(start * 1e9))
    hi = t1 + 1 if end is None else t0 + round(end * 1e9) + 1  # messages.stop is exclusive
    return lo, hi


def _describe_cut(reader: Any, start: float | None, end: float | None) -> str:
    if start is None and end is None:
        return ""
    length = (int(reader.end_time) - int(reader.start_time)) * 1e-9
    if end is None:
        when = f"after {start:g} s"
    elif start is None:
        when = f"in the first {end:g} s"
    else:
        when = f"between {start:g} and {end:g} s"
    return f" {when} of the recording ({length:.3f} s long)"


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------


def read_rosbag(
    path: str | Path,
    *,
    topic: str | None = None,
    parent: str | None = None,
    child: str | None = None,
    start: float | None = None,
    end: float | None = None,
    context: Any = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
    context_type: str = "planar",
) -> Demonstration:
    """Read one demonstration from a ROS 1 or ROS 2 bag (conventions in the module docstring).

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag`` file, a ROS 2 bag folder (``metadata.yaml`` and its storage files) or
        a bare ``.mcap``/``.db3`` storage file.
    topic : str or None
        Topic of ``geometry_msgs/msg/PoseStamped`` or ``tf2_msgs/msg/TFMessage`` messages;
        ``None`` means ``/tf`` when ``parent`` and ``child`` are given (and is an error
        otherwise: the message lists the topics in the bag).
    parent, child : str or None
        Frames of a tf topic: the pose of ``child`` in ``parent`` (both or neither).
    start, end : float or None
        Keep messages recorded in ``[start, end]``, seconds after the first message of the
        recording (bag clock, not header stamps).
    context : array-like, str or None
        Object context ``(x, y, yaw)``; a bag carries none.
    min_length : int
        Minimum number of samples.
    quat_tol : float
        Renormalisation tolerance, see :func:`~alpromp.demonstration.validate_demonstration`.

    Returns
    -------
    Demonstration
        Times from 0 (header stamps minus the first one), poses ``(x, y, z, qw, qx, qy, qz)``,
        and metadata ``{"rosbag": {...}}`` naming the topic, frames and first stamp.

    Raises
    ------
    DemoFormatError
        If the bag cannot be read, the topic or a frame is missing, the topic carries another
        message type or no messages, or the result fails validation.
    ImportError
        If ``rosbags`` is not installed.
    """
    path = Path(path)
    source = str(path)
    parent, child = _frame(parent), _frame(child)
    if (parent is None) != (child is None) or parent == "" or child == "":
        raise DemoFormatError(
            f"{source}: give both a parent and a child frame (e.g. base and tool0), or neither"
        )
    if topic is None and parent is not None:
        topic = TF_TOPIC
    with _open_bag(path, source) as reader:
        topics = {c.topic for c in reader.connections}
        if topic is None:
            raise DemoFormatError(
                f"{source}: name the topic to read (--topic); topics in the bag: {_topics_text(reader)}"
            )
        if topic not in topics and "/" + topic.lstrip("/") in topics:
            topic = "/" + topic.lstrip("/")
        conns = [c for c in reader.connections if c.topic == topic]
        if not conns:
            raise DemoFormatError(f"{source}: no topic {topic!r}; topics in the bag: {_topics_text(reader)}")
        types = sorted({c.msgtype for c in conns})
        if types == [POSE_STAMPED]:
            if parent is not None:
                raise DemoFormatError(
                    f"{source}: topic {topic} carries {POSE_STAMPED}, whose poses are in their header's "
                    f"frame; parent and child frames select a transform on a {TF_MESSAGE} topic (/tf)"
                )
            window = _window(reader, start, end, source)
            stamps, poses, meta = _read_pose_stamped(reader, conns, window, source)
        elif types == [TF_MESSAGE]:
            if parent is None:
                raise DemoFormatError(
                    f"{source}: topic {topic} carries {TF_MESSAGE}; give the parent and child frames "
                    f"(--parent, --child) of the transform to read; frames seen: "
                    f"{', '.join(_tf_frames(reader, conns, source)) or 'none'}"
                )
            window = _window(reader, start, end, source)
            stamps, poses, meta = _read_tf(
                reader, conns, parent, child, window, source, _describe_cut(reader, start, end)
            )
        else:
            raise DemoFormatError(
                f"{source}: topic {topic} carries {' and '.join(types)}; expected {POSE_STAMPED} or "
                f"{TF_MESSAGE}; topics in the bag: {_topics_text(reader)}"
            )
        if not len(stamps):
            raise DemoFormatError(
                f"{source}: no messages on {topic}{_describe_cut(reader, start, end)}; "
                f"topics in the bag: {_topics_text(reader)}"
            )
    stamps = np.asarray(stamps, dtype=np.int64)
    if len(stamps) > 1 and not np.any(stamps):
        raise DemoFormatError(
            f"{source}: all header stamps on {topic} are zero (the publisher did not set them)"
        )
    meta = {"topic": topic, **meta, "stamp0_ns": int(stamps[0])}
    if start is not None or end is not None:
        meta.update(start=start, end=end)
    times = (stamps - stamps[0]) * 1e-9  # integer nanoseconds first: exact differences
    row = "message" if meta["msgtype"] == POSE_STAMPED else "sample"
    return validate_demonstration(
        times,
        poses,
        context,
        {"rosbag": meta},
        quat_order="wxyz",
        source=f"{source}, topic {topic}",
        row_name=lambda i: f"{row} {i} (stamp {int(stamps[i])} ns)",
        min_length=min_length,
        quat_tol=quat_tol,
        context_type=context_type,
    )


def _too_many(source: str, topic: str) -> DemoFormatError:
    return DemoFormatError(
        f"{source}: more than {MAX_SAMPLES} samples on {topic}; cut the demonstration out with start and end"
    )


def _read_pose_stamped(
    reader: Any, conns: list[Any], window: tuple[int, int] | None, source: str
) -> tuple[list[int], np.ndarray, dict[str, Any]]:
    stamps: list[int] = []
    rows: list[tuple[float, ...]] = []
    frame: str | None = None
    for conn, _, msg in _messages(reader, conns, source, window):
        fid = _frame(msg.header.frame_id)
        if frame is None:
            frame = fid
        elif fid != frame:
            raise DemoFormatError(
                f"{source}: topic {conn.topic} mixes frames {frame!r} and {fid!r} (message {len(stamps)}); "
                "a demonstration's poses must share one base frame"
            )
        p, q = msg.pose.position, msg.pose.orientation
        stamps.append(_stamp_ns(msg.header.stamp))
        rows.append((p.x, p.y, p.z, q.x, q.y, q.z, q.w))
        if len(stamps) > MAX_SAMPLES:
            raise _too_many(source, conn.topic)
    poses = np.array(rows, dtype=float).reshape(-1, 7)
    poses = np.concatenate([poses[:, :3], xyzw_to_wxyz(poses[:, 3:])], axis=1)
    return stamps, poses, {"msgtype": POSE_STAMPED, "frame_id": frame}


@dataclass
class _Edge:
    """One transform ``parent -> child``: the pose of ``child`` in ``parent`` over time."""

    parent: str
    child: str
    stamps: np.ndarray  # (n,) int64 ns, strictly increasing; one entry (0) for a static edge
    poses: np.ndarray  # (n, 7) wxyz
    static: bool

    @property
    def name(self) -> str:
        return _arrow(self.parent, self.child)


def _arrow(*frames: str) -> str:
    """Frames as a chain of transforms: ``base -> link1 -> tool0``."""
    return " -> ".join(frames)


def _tf_frames(reader: Any, conns: list[Any], source: str) -> list[str]:
    """All frames named by the transforms of ``conns`` and ``/tf_static``."""
    frames: set[str] = set()
    static = [c for c in reader.connections if c.topic == TF_STATIC_TOPIC and c.msgtype == TF_MESSAGE]
    for _, _, msg in _messages(reader, list(conns) + [c for c in static if c not in conns], source, None):
        for tr in msg.transforms:
            frames.update((_frame(tr.header.frame_id), _frame(tr.child_frame_id)))
    return sorted(frames)


def _collect_edges(
    reader: Any, conns: list[Any], window: tuple[int, int] | None, source: str
) -> tuple[dict[tuple[str, str], _Edge], int]:
    """The transforms on ``conns`` (moving, within ``window``) and on ``/tf_static`` (fixed),
    and the number of messages read from ``conns``.

    Values must be finite. A moving transform repeated at one stamp keeps its first pose if the
    repeat is the same pose (:func:`_same_pose`) and is refused otherwise; a static one takes
    the latest message.
    """
    moving: dict[tuple[str, str], dict[int, tuple[float, ...]]] = {}
    fixed: dict[tuple[str, str], tuple[float, ...]] = {}
    static_conns = [
        c
        for c in reader.connections
        if c.topic == TF_STATIC_TOPIC and c.msgtype == TF_MESSAGE and c not in conns
    ]
    topic = conns[0].topic
    n_messages = 0
    for group, win, is_static in ((conns, window, topic == TF_STATIC_TOPIC), (static_conns, None, True)):
        for conn, _, msg in _messages(reader, group, source, win):
            n_messages += conn in conns
            for tr in msg.transforms:
                key = (_frame(tr.header.frame_id), _frame(tr.child_frame_id))
                p, q = tr.transform.translation, tr.transform.rotation
                row = (p.x, p.y, p.z, q.x, q.y, q.z, q.w)
                if not all(math.isfinite(v) for v in row):
                    raise DemoFormatError(f"{source}: transform {_arrow(*key)} has non-finite values")
                if is_static:
                    fixed[key] = row  # the latest static transform wins, as in tf2
                    continue
                series = moving.setdefault(key, {})
                first = series.setdefault(_stamp_ns(tr.header.stamp), row)
                if first is not row and not _same_pose(first, row):
                    raise DemoFormatError(
                        f"{source}: transform {_arrow(*key)} on {topic} repeats a stamp with another pose "
                        f"(more than {REPEAT_TOL:g} m apart, or {REPEAT_TOL:g} in a quaternion component); "
                        "a stamp must give one pose"
                    )
                if len(series) > MAX_SAMPLES:
                    raise _too_many(source, topic)
    edges: dict[tuple[str, str], _Edge] = {}
    for key, row in fixed.items():
        edges[key] = _edge(key, [0], [row], True, source)
    for key, series in moving.items():  # a moving transform overrides a static one of the same frames
        stamps = sorted(series)
        edges[key] = _edge(key, stamps, [series[s] for s in stamps], False, source)
    return edges, n_messages


def _same_pose(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    """Whether two transforms of one frame pair at one stamp are the same pose, sent twice.

    Parameters
    ----------
    a, b : tuple of float
        Finite transforms ``(x, y, z, qx, qy, qz, qw)`` as recorded (ROS order).

    Returns
    -------
    bool
        True if the positions agree within :data:`REPEAT_TOL` metres in each coordinate and the
        quaternions within :data:`REPEAT_TOL` in each component, ``q`` or ``-q`` (one rotation).
    """

    def close(u: tuple[float, ...], v: tuple[float, ...], sign: float = 1.0) -> bool:
        return all(abs(x - sign * y) <= REPEAT_TOL for x, y in zip(u, v, strict=True))

    return close(a[:3], b[:3]) and (close(a[3:], b[3:]) or close(a[3:], b[3:], -1.0))


def _check_tree(edges: dict[tuple[str, str], _Edge], source: str, where: str) -> None:
    """Refuse transforms that are not a tree of frames: a frame with two parents, or a loop.

    Once every frame has at most one parent (``edges`` holds each ``(parent, child)`` pair
    once), any loop of transforms, whichever way each is traversed, is a loop of parents: it is
    found by going from frame to parent until a frame of the same walk comes back, and named in
    the direction of the transforms from its first frame in sorted order.

    Parameters
    ----------
    edges : dict
        Every transform read, static and moving, keyed by ``(parent, child)``.
    source : str
        The bag, for the messages.
    where : str
        The topics read, for the messages.

    Raises
    ------
    DemoFormatError
        Naming the frame with more than one parent and its parents, or the frames of a loop.
    """
    parents: dict[str, list[str]] = {}
    for p, c in sorted(edges):
        parents.setdefault(c, []).append(p)
    for frame, ps in sorted(parents.items()):
        if len(ps) > 1:
            names = ", ".join(repr(p) for p in ps[:-1]) + f" and {ps[-1]!r}"
            raise DemoFormatError(
                f"{source}: frame {frame!r} has {len(ps)} parents, {names}, in the transforms on {where}; "
                "tf2 needs one parent per frame (a tree of frames)"
            )
    done: set[str] = set()  # frames known to lead to a root
    for start in sorted(parents):
        walk: dict[str, int] = {}  # frames of this walk, child to parent, in order
        frame = start
        while frame in parents and frame not in done:
            if frame in walk:
                loop = list(walk)[walk[frame] :][::-1]  # parent to child
                first = loop.index(min(loop))
                loop = loop[first:] + loop[:first]
                raise DemoFormatError(
                    f"{source}: the transforms on {where} form a loop, {_arrow(*loop, loop[0])}; "
                    "tf2 needs a tree of frames"
                )
            walk[frame] = len(walk)
            frame = parents[frame][0]
        done.update(walk)


def _edge(
    key: tuple[str, str], stamps: list[int], rows: list[tuple[float, ...]], static: bool, source: str
) -> _Edge:
    arr = np.array(rows, dtype=float).reshape(-1, 7)
    poses = np.concatenate([arr[:, :3], xyzw_to_wxyz(arr[:, 3:])], axis=1)
    edge = _Edge(key[0], key[1], np.array(stamps, dtype=np.int64), poses, static)
    norms = np.linalg.norm(poses[:, 3:], axis=1)
    bad = np.flatnonzero(np.abs(norms - 1.0) > QUAT_TOL)
    if bad.size:
        raise DemoFormatError(
            f"{source}: transform {edge.name}, message {int(bad[0]) + 1}: the quaternion is not a unit "
            f"quaternion (its norm deviates from 1 by more than {QUAT_TOL:g})"
        )
    fix = np.abs(norms - 1.0) > 1e-12
    poses[fix, 3:] /= norms[fix, None]
    return edge


def _chain(edges: dict[tuple[str, str], _Edge], parent: str, child: str) -> list[tuple[_Edge, bool]]:
    """Edges linking ``parent`` to ``child`` (breadth-first, fewest links) and whether each is
    traversed backwards (from its child to its parent); empty if they are not linked."""
    links: dict[str, list[tuple[str, _Edge, bool]]] = {}
    for e in edges.values():
        links.setdefault(e.parent, []).append((e.child, e, False))
        links.setdefault(e.child, []).append((e.parent, e, True))
    came: dict[str, tuple[str, _Edge, bool] | None] = {parent: None}
    queue = [parent]
    for frame in queue:
        if frame == child:
            break
        for nxt, e, back in links.get(frame, []):
            if nxt not in came:
                came[nxt] = (frame, e, back)
                queue.append(nxt)
    if child not in came:
        return []
    path: list[tuple[_Edge, bool]] = []
    frame = child
    while (step := came[frame]) is not None:
        frame, e, back = step
        path.append((e, back))
    return path[::-1]


def _sample(edge: _Edge, stamps: np.ndarray) -> np.ndarray:
    """Poses of ``edge`` at ``stamps`` (inside its span): exact at its own stamps, else interpolated."""
    if edge.static:
        return np.repeat(edge.poses, len(stamps), axis=0)
    hi = np.clip(np.searchsorted(edge.stamps, stamps, side="left"), 0, len(edge.stamps) - 1)
    out = edge.poses[hi].copy()
    between = edge.stamps[hi] != stamps
    if np.any(between):
        i1 = hi[between]
        i0 = i1 - 1
        t0, t1 = edge.stamps[i0], edge.stamps[i1]
        w = (stamps[between] - t0) / (t1 - t0).astype(float)
        p0, p1 = edge.poses[i0], edge.poses[i1]
        out[between, :3] = p0[:, :3] + w[:, None] * (p1[:, :3] - p0[:, :3])
        out[between, 3:] = slerp(p0[:, 3:], p1[:, 3:], w)
    return out


def _read_tf(
    reader: Any,
    conns: list[Any],
    parent: str,
    child: str,
    window: tuple[int, int] | None,
    source: str,
    cut: str,
) -> tuple[np.ndarray, np.ndarray, dict[str, Any]]:
    """Stamps and poses of ``child`` in ``parent`` from the transforms on ``conns`` (see the
    module docstring), and the metadata naming the chain."""
    topic = conns[0].topic
    edges, n_messages = _collect_edges(reader, conns, window, source)
    if not n_messages:
        raise DemoFormatError(
            f"{source}: no messages on {topic}{cut}; topics in the bag: {_topics_text(reader)}"
        )
    where = topic + ("" if topic == TF_STATIC_TOPIC else f" and {TF_STATIC_TOPIC}")
    _check_tree(edges, source, where)
    frames = sorted({f for e in edges.values() for f in (e.parent, e.child)})
    seen = f"frames seen: {', '.join(frames) or 'none'}"
    missing = [f for f in (parent, child) if f not in frames]
    if missing:
        raise DemoFormatError(
            f"{source}: frame {missing[0]!r} never appears in the transforms on {where}{cut}; {seen}"
        )
    if parent == child:
        raise DemoFormatError(f"{source}: parent and child are the same frame {parent!r}")
    chain = _chain(edges, parent, child)
    if not chain:
        names = ", ".join(sorted(e.name for e in edges.values()))
        raise DemoFormatError(
            f"{source}: no chain of transforms links {parent} to {child}; transforms seen: {names}"
        )
    names = [parent] + [e.parent if back else e.child for e, back in chain]
    moving = [e for e, _ in chain if not e.static]
    meta = {"msgtype": TF_MESSAGE, "parent": parent, "child": child, "chain": names}
    if not moving:
        raise DemoFormatError(
            f"{source}: the transform {parent} -> {child} is fixed (only static transforms link them: "
            f"{_arrow(*names)}); it does not record a motion"
        )
    ref = min(moving, key=lambda e: len(e.stamps))
    stamps = ref.stamps
    keep = np.ones(len(stamps), dtype=bool)
    for e in moving:
        keep &= (stamps >= e.stamps[0]) & (stamps <= e.stamps[-1])
    stamps = stamps[keep]
    if not len(stamps):
        raise DemoFormatError(
            f"{source}: the moving transforms of {_arrow(*names)} ({', '.join(e.name for e in moving)}) "
            "never overlap in time"
        )
    pose = None
    for e, back in chain:
        step = _sample(e, stamps)
        if back:
            step = invert(step)
        pose = step if pose is None else compose(pose, step)
    return stamps, pose, meta


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------


def _check_bag_options(storage: str, frame_id: object) -> None:
    """Refuse an unknown storage or a frame id that is not a frame's name (a bag writer's)."""
    if storage not in ("sqlite3", "mcap"):
        raise ValueError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if (
        not isinstance(frame_id, str)
        or not frame_id
        or not all(ch.isprintable() and not ch.isspace() for ch in frame_id)
    ):
        raise ValueError(
            f"the frame id must be a frame's name (no spaces), e.g. 'base_link'; got {frame_id!r}"
        )


def write_rosbag(
    path: str | Path,
    demo: Any,
    *,
    topic: str = PLAN_TOPIC,
    frame_id: str = PLAN_FRAME,
    storage: str = "sqlite3",
    start_ns: int = 0,
    overwrite: bool = False,
) -> Path:
    """Write a trajectory as a ROS 2 bag folder of ``geometry_msgs/msg/PoseStamped`` messages.

    Parameters
    ----------
    path : str or Path
        The bag folder to create (it holds ``metadata.yaml`` and one storage file).
    demo : Demonstration or compatible (e.g. a plan with ``times`` and ``poses``)
        The trajectory; poses in the package convention (``wxyz``).
    topic : str
        Topic of the messages.
    frame_id : str
        ``header.frame_id`` of every message (the robot's base frame).
    storage : {"sqlite3", "mcap"}
        rosbag2 storage plugin.
    start_ns : int
        Stamp (nanoseconds) of ``t = 0``; every header stamp and record time is
        ``start_ns + round(t * 1e9)``.
    overwrite : bool
        Replace an existing ROS 2 bag folder, empty folder or file at ``path`` (never another
        folder).

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DemoFormatError
        If the trajectory fails validation or its stamps would be negative or not increasing.
    FileExistsError
        If ``path`` exists (and may not, or cannot safely, be replaced).
    ImportError
        If ``rosbags`` is not installed.
    ValueError
        If ``storage`` is unknown or ``frame_id`` is not a frame's name (empty, or with spaces).
    """
    path = Path(path)
    d = Demonstration.from_any(demo)
    d = validate_demonstration(d.times, d.poses, d.context, d.metadata, source=str(path))
    _check_bag_options(storage, frame_id)
    stamps = int(start_ns) + np.round(d.times * 1e9).astype(np.int64)
    if stamps[0] < 0:
        raise DemoFormatError(f"{path}: time {d.times[0]!r} s gives a negative stamp; pass start_ns")
    if np.any(np.diff(stamps) <= 0):
        raise DemoFormatError(f"{path}: samples closer than 1 ns cannot have distinct stamps")
    _check_replaceable(path, overwrite)
    xyzw = wxyz_to_xyzw(d.poses[:, 3:])
    custom = {"context": None if d.context is None else d.context.tolist(), "metadata": d.metadata}

    def messages(T: Any) -> Iterator[tuple[int, Any]]:
        for ns, pose, q in zip(stamps.tolist(), d.poses, xyzw, strict=True):
            yield (
                ns,
                T[POSE_STAMPED](
                    header=_header(T, ns, frame_id),
                    pose=T["geometry_msgs/msg/Pose"](
                        position=T["geometry_msgs/msg/Point"](x=pose[0], y=pose[1], z=pose[2]),
                        orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3]),
                    ),
                ),
            )

    _write_bag(path, storage, custom, topic, POSE_STAMPED, messages)
    return path


def _header(T: Any, ns: int, frame_id: str) -> Any:
    return T["std_msgs/msg/Header"](
        stamp=T["builtin_interfaces/msg/Time"](sec=ns // 10**9, nanosec=ns % 10**9), frame_id=frame_id
    )


def _write_bag(
    path: Path,
    storage: str,
    custom: dict[str, Any],
    topic: str,
    msgtype: str,
    messages: Callable[[Any], Iterator[tuple[int, Any]]],
) -> None:
    """Write one topic's ``messages(types)`` (``(record time ns, message)``) as a ROS 2 bag
    folder at ``path``, built beside it and renamed into place (``path`` checked replaceable)."""
    _rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp_parent = path.parent / f".{path.name}.tmp"
    shutil.rmtree(tmp_parent, ignore_errors=True)
    tmp_parent.mkdir()
    tmp = tmp_parent / path.name  # the storage file is named after the folder
    try:
        with Writer(tmp, version=_ROSBAG2_VERSION, storage_plugin=plugin) as w:
            w.set_custom_data("alpromp", json.dumps(custom, sort_keys=True))
            conn = w.add_connection(topic, msgtype, typestore=store)
            for ns, msg in messages(store.types):
                w.write(conn, ns, store.serialize_cdr(msg, msgtype))
        if path.is_dir() and not path.is_symlink():
            shutil.rmtree(path)
        elif path.exists() or path.is_symlink():
            path.unlink()  # a file, or a link (replaced, not followed)
        tmp.rename(path)
    finally:
        shutil.rmtree(tmp_parent, ignore_errors=True)


def write_joint_rosbag(
    path: str | Path,
    trajectory: Any,
    *,
    topic: str = JOINT_PLAN_TOPIC,
    frame_id: str = PLAN_FRAME,
    storage: str = "sqlite3",
    start_ns: int = 0,
    metadata: dict[str, Any] | None = None,
    context: Any = None,
    overwrite: bool = False,
) -> Path:
    """Write a joint-space plan as a ROS 2 bag folder: one ``trajectory_msgs/msg/JointTrajectory``
    message holding every point (what a ``joint_trajectory_controller`` takes as one goal).

    Parameters
    ----------
    path : str or Path
        The bag folder to create.
    trajectory : JointTrajectory or compatible
        ``times`` ``(T,)``, ``positions`` ``(T, n)``, ``joint_names`` (n) and optionally
        ``velocities`` ``(T, n)`` (:class:`alpromp.robot.JointTrajectory`).
    topic, frame_id : str
        The message's topic and ``header.frame_id``.
    storage : {"sqlite3", "mcap"}
    start_ns : int
        The header stamp and record time (nanoseconds); each point's ``time_from_start`` is its
        time minus the first (seconds from the plan's start).
    metadata, context : optional
        Stored as JSON in the bag's ``custom_data`` under ``alpromp``.
    overwrite : bool
        Replace an existing ROS 2 bag folder, empty folder or file at ``path``.

    Raises
    ------
    ValueError
        On shapes that do not match, non-finite values, times not increasing, no joint names,
        an unknown ``storage`` or a bad ``frame_id``.
    FileExistsError, ImportError
        As :func:`write_rosbag`.
    """
    path = Path(path)
    times = np.asarray(trajectory.times, dtype=float)
    positions = np.asarray(trajectory.positions, dtype=float)
    names = [str(n) for n in trajectory.joint_names]
    velocities = getattr(trajectory, "velocities", None)
    velocities = None if velocities is None else np.asarray(velocities, dtype=float)
    if times.ndim != 1 or len(times) < 1 or positions.shape != (len(times), len(names)) or not names:
        raise ValueError(
            f"a joint trajectory needs times (T,) and positions (T, n_joints) with n_joints names; got "
            f"times {times.shape}, positions {positions.shape} and {len(names)} names"
        )
    if velocities is not None and velocities.shape != positions.shape:
        raise ValueError(
            f"velocities must have the shape of positions {positions.shape}, got {velocities.shape}"
        )
    for what, arr in (("times", times), ("positions", positions), ("velocities", velocities)):
        if arr is not None and not np.all(np.isfinite(arr)):
            raise ValueError(f"the joint trajectory's {what} hold NaN or inf")
    offsets = np.round((times - times[0]) * 1e9).astype(np.int64)
    if np.any(np.diff(offsets) <= 0):
        raise ValueError("the joint trajectory's times must increase by at least 1 ns")
    _check_bag_options(storage, frame_id)
    if int(start_ns) < 0:
        raise ValueError(f"start_ns must be >= 0, got {start_ns!r}")
    _check_replaceable(path, overwrite)
    ctx = None if context is None else np.asarray(context, dtype=float).tolist()
    custom = {"context": ctx, "metadata": metadata or {}}

    def messages(T: Any) -> Iterator[tuple[int, Any]]:
        points = []
        for k, ns in enumerate(offsets.tolist()):
            points.append(
                T[JOINT_TRAJECTORY_POINT](
                    positions=positions[k].copy(),
                    velocities=np.empty(0) if velocities is None else velocities[k].copy(),
                    accelerations=np.empty(0),
                    effort=np.empty(0),
                    time_from_start=T["builtin_interfaces/msg/Duration"](sec=ns // 10**9, nanosec=ns % 10**9),
                )
            )
        msg = T[JOINT_TRAJECTORY](
            header=_header(T, int(start_ns), frame_id), joint_names=names, points=points
        )
        yield int(start_ns), msg

    _write_bag(path, storage, custom, topic, JOINT_TRAJECTORY, messages)
    return path


def _check_replaceable(path: Path, overwrite: bool) -> None:
    if not path.exists() and not path.is_symlink():
        return
    if not overwrite:
        raise FileExistsError(f"{path} already exists")
    real_dir = path.is_dir() and not path.is_symlink()
    if real_dir and not (path / "metadata.yaml").is_file() and any(path.iterdir()):
        raise FileExistsError(f"{path} is a folder that is not a ROS 2 bag; not replacing it")
