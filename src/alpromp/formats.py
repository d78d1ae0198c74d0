"""Demonstration files: CSV, NumPy ``.npz`` and HDF5 import/export with validation.

A demonstration is the package's one record of it, :class:`~alpromp.demonstration.Demonstration`
(times, poses, optional context, metadata and, from the simulated teacher, joint positions and
a grasp family; kept by the NPZ and HDF5 layouts, not by CSV), validated on the way in by
:func:`~alpromp.demonstration.validate_demonstration`; both live in :mod:`alpromp.demonstration`
and are importable from here too. In memory poses always follow the package convention
(``docs/architecture.md``): position ``(x, y, z)`` then a unit quaternion in **scalar-first**
order ``(qw, qx, qy, qz)``. Files may store the quaternion scalar-last (``xyzw``, as ROS tf
does); every format records which order it uses, and the readers convert at the boundary.

Formats
-------
CSV (one file per demonstration)
    Optional comment lines starting with ``#`` before the data::

        # context: 0.55,-0.10,1.5708
        # metadata: {"operator": "alice", "robot": "iiwa7"}
        t,x,y,z,qw,qx,qy,qz
        0.0,0.40,0.00,0.50,0.0,1.0,0.0,0.0
        0.1,0.41,0.00,0.49,0.0,1.0,0.0,0.0
        ...

    The header names the eight columns; ``t`` (or ``time``) is the time stamp in seconds,
    ``x, y, z`` the position in metres and ``qw, qx, qy, qz`` the quaternion components. The
    columns may appear in any order, so the quaternion order is explicit in the header:
    ``t,x,y,z,qw,qx,qy,qz`` is scalar-first, ``t,x,y,z,qx,qy,qz,qw`` is scalar-last (ROS).
    A file without a header is accepted only when ``quat_order`` is given; its columns are then
    ``t, x, y, z`` followed by the quaternion in that order. ``# context: x,y,yaw`` gives the
    object context (metres, radians), ``# metadata: {...}`` a JSON object. Other comment lines
    are ignored. Values are written with ``repr`` precision, so a round trip is exact.

NumPy ``.npz``
    Per demonstration, under the prefixes ``demo_0000/``, ``demo_0001/``, ... (e.g.
    ``demo_0003/poses``): arrays ``times`` ``(T,)``, ``poses`` ``(T, 7)``, ``quat_order`` (a
    string, ``"wxyz"`` or ``"xyzw"``), optionally ``context`` ``(3,)``, ``metadata`` (a JSON
    string), ``joint_positions`` ``(T, n_joints)`` and ``grasp_family`` (a string). At the top
    level ``format_version`` and, optionally, ``infeasible_contexts`` ``(n, 3)``. One
    demonstration is written the same way (``demo_0000/`` only). Earlier versions wrote a
    single demonstration's arrays without prefix (``times``, ``poses``, ``quat_order``, ...);
    such files are still read. Files are read with ``allow_pickle=False``.

HDF5 (via h5py), the layout common in robot-learning datasets
    One group per demonstration, ``demo_0000``, ``demo_0001``, ... (at the root or inside a
    ``data`` group), each with datasets ``time`` ``(T,)`` and ``poses`` ``(T, 7)``; the
    ``poses`` dataset carries the attribute ``quat_order``; optionally a dataset
    ``joint_positions`` ``(T, n_joints)``. Group attributes: ``context`` ``(3,)`` (absent when
    unknown), ``metadata`` (a JSON string), ``num_samples`` and, optionally, ``grasp_family``.
    The file attributes ``format = "alpromp-demos"`` and ``format_version`` identify the
    layout, and a root dataset ``infeasible_contexts`` ``(n, 3)`` may list contexts labelled
    infeasible (in every layout, :func:`read_infeasible_contexts` reads them back; earlier
    versions stored them as a file attribute, which HDF5 limits to about 2 700 contexts, and
    such files are still read); further file attributes are the writer's caller's
    (``write_hdf5(attrs=...)``, e.g. the experiments' pool).

ROS bags (via the pure-Python ``rosbags`` package: ``pip install 'alpromp[ros]'``)
    A ROS 1 ``.bag`` file or a ROS 2 bag (a folder with ``metadata.yaml``, SQLite or MCAP
    storage, or a bare ``.mcap``/``.db3`` file) holds one demonstration on a topic of
    ``geometry_msgs/msg/PoseStamped`` or ``tf2_msgs/msg/TFMessage`` (``/tf``, with a parent
    and a child frame; chains of transforms and ``/tf_static`` are composed). Bags are read and
    written by :mod:`alpromp.rosbag` (:func:`~alpromp.rosbag.read_rosbag`,
    :func:`~alpromp.rosbag.write_rosbag`); :func:`read_demos` reads one with
    ``bag_options={"topic": ...}`` through it. Bags carry no context.

The writers number the demonstrations (groups, prefixes, CSV files) ``demo_0000``, ...; with more
than 10 000 of them, with as many digits as the last number needs, so that the readers' name
order is the written order.

Validation on import
--------------------
Every reader validates what it loads with :func:`validate_demonstration`, the one validation
of every entry point (``ActiveLearner.add_demonstration``, ``Session.add``, the CLI and the web
page use it too), and raises :class:`DemoFormatError` (a ``ValueError``) whose message names
the file, the row or demonstration and the problem: wrong column count or shape, unparsable,
complex or non-finite values, time not strictly increasing, fewer than ``min_length`` samples,
a zero quaternion or one whose norm deviates from 1 by more than ``quat_tol`` (smaller drift is
renormalised), a position more than :data:`MAX_POSITION` from the base, a motion beyond the
plausibility limits of :func:`check_motion` (duration, sample rate, speed, acceleration: the
message names the likely unit mistake), metadata beyond :func:`parse_metadata`'s limits, a
malformed context. Yaw is wrapped to ``[-pi, pi)``. Messages say where and which limit, never
the values read from the file.

Hostile files. Only regular files are read (:func:`check_regular_file`). What a file declares
is checked before any array is read: NPZ members' sizes and ``.npy`` headers, HDF5 datasets'
and attributes' shapes, against :data:`MAX_SAMPLES`, :data:`MAX_JOINTS` and
:data:`MAX_READ_BYTES`; a file read for one demonstration (:func:`read_demo`) that holds more
is refused before any is read. HDF5 files are read only from themselves: external links, soft
links out of a group, virtual datasets, external storage and datasets not stored contiguously
in the file are refused. Whatever else goes wrong while reading a file is a
:class:`DemoFormatError` naming it. See ``SECURITY.md``.
"""

from __future__ import annotations

import contextlib
import json
import math
import posixpath
import stat
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from alpromp import rosbag
from alpromp._state import read_npy_header
from alpromp._validation import parse_number
from alpromp.compat import is_flat_npz, old_hdf5_infeasible
from alpromp.demonstration import (
    COLUMNS,
    DEFAULT_GRASP_DISTANCE,
    MAX_JOINTS,
    MAX_METADATA_BYTES,
    MAX_SAMPLES,
    QUAT_ORDERS,
    QUAT_TOL,
    DemoFormatError,
    Demonstration,
    GraspDistanceError,
    check_grasp,
    check_metadata,
    check_motion,
    check_quat_order,
    grasp_distance_limit,
    parse_context,
    parse_metadata,
    trim_rest,
    validate_demonstration,
)
from alpromp.poses import wxyz_to_xyzw

#: :func:`alpromp.rosbag.read_rosbag` (the same function), which :func:`read_demos` reads bags with.
read_rosbag = rosbag.read_rosbag

__all__ = [
    # the demonstration record and its validation (alpromp.demonstration), used by every reader
    "QUAT_ORDERS",
    "DemoFormatError",
    "Demonstration",
    "validate_demonstration",
    "check_motion",
    "GraspDistanceError",
    "check_grasp",
    "grasp_distance_limit",
    "DEFAULT_GRASP_DISTANCE",
    "trim_rest",
    "check_metadata",
    "parse_metadata",
    "parse_context",
    "parse_number",
    # files
    "check_regular_file",
    "read_csv",
    "write_csv",
    "read_npz",
    "write_npz",
    "read_hdf5",
    "write_hdf5",
    "read_demos",
    "read_infeasible_contexts",
    "read_demo",
    "write_demos",
    "write_demo",
    "guess_format",
]

#: Largest demonstration file read (bytes).
MAX_FILE_BYTES = 256 * 2**20
#: Most array data one read may declare (bytes): the shapes an NPZ or HDF5 file declares are
#: checked against it (and against :data:`MAX_SAMPLES`) *before* any array is read, so what a
#: read holds is bounded by the limits, not by what a file claims.
MAX_READ_BYTES = MAX_FILE_BYTES
#: Longest line of a CSV file (characters): a metadata comment line and its prefix.
MAX_LINE_CHARS = MAX_METADATA_BYTES + 64

HDF5_FORMAT = "alpromp-demos"
FORMAT_VERSION = 1


_CSV_TIME = ("t", "time")
_CSV_COLUMNS = COLUMNS  # a CSV file's header: the columns of a sample


def _from_wxyz(poses: np.ndarray, quat_order: str) -> np.ndarray:
    if quat_order == "wxyz":
        return poses
    return np.concatenate([poses[:, :3], wxyz_to_xyzw(poses[:, 3:])], axis=1)


def _reader_setup(path: str | Path, quat_order: str | None) -> tuple[Path, str | None, str]:
    """What every reader starts with: the path, the checked (optional) order, the source name."""
    path = Path(path)
    check_regular_file(path)
    try:
        size = path.stat().st_size
    except OSError:
        size = 0  # the reader itself reports a missing or unreadable file
    if size > MAX_FILE_BYTES:
        raise DemoFormatError(
            f"{path}: {size / 2**20:.0f} MiB, larger than a demonstration file may be "
            f"({MAX_FILE_BYTES / 2**20:.0f} MiB)"
        )
    return path, check_quat_order(quat_order, allow_none=True), str(path)


def _writer_setup(path: str | Path, quat_order: str) -> tuple[Path, str]:
    """What every writer starts with: the checked order and the path, its directory created."""
    quat_order = check_quat_order(quat_order)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    return path, quat_order


@contextlib.contextmanager
def _atomic_output(path: Path, suffix: str = "") -> Iterator[Path]:
    """Yield a temporary sibling of ``path`` to write; it replaces ``path`` on success."""
    tmp = path.with_name(f".{path.name}.tmp{suffix}")
    yield tmp
    tmp.replace(path)


def _infeasible_array(contexts: Any) -> np.ndarray | None:
    """Infeasible contexts as an ``(n, 3)`` array, or ``None`` when there are none."""
    if contexts is None or not len(contexts):
        return None
    return np.asarray(contexts, dtype=float).reshape(-1, 3)


def check_regular_file(path: Path) -> None:
    """Refuse anything but a regular file (or a link to one): a FIFO, a device or a socket
    would block the read or never end. A missing path passes (the reader reports it).

    Raises
    ------
    DemoFormatError
        If ``path`` exists and is not a regular file.
    """
    try:
        mode = path.stat().st_mode
    except OSError:
        return
    if not stat.S_ISREG(mode):
        kind = "a folder" if stat.S_ISDIR(mode) else "a FIFO, device or socket"
        raise DemoFormatError(f"{path}: not a regular file ({kind})")


# --------------------------------------------------------------------------------------------
# CSV
# --------------------------------------------------------------------------------------------


def _parse_header(cells: list[str], source: str, lineno: int) -> tuple[list[int], str]:
    """Map header cells to a permutation into (t, x, y, z, q*) and the quaternion order."""
    names = [c.strip().lower() for c in cells]
    names = ["t" if n in _CSV_TIME else n for n in names]
    expected = set(_CSV_COLUMNS["wxyz"])
    if len(names) != 8:
        raise DemoFormatError(
            f"{source}, line {lineno}: header has {len(names)} columns, expected 8 "
            f"(t,x,y,z,qw,qx,qy,qz or t,x,y,z,qx,qy,qz,qw)"
        )
    unknown = [str(k + 1) for k, n in enumerate(names) if n not in expected]
    if unknown or len(set(names)) != 8:
        raise DemoFormatError(
            f"{source}, line {lineno}: the header must name the columns "
            f"t, x, y, z, qw, qx, qy, qz exactly once each"
            + (f" (unknown names in column {', '.join(unknown)})" if unknown else "")
        )
    q_seen = [n for n in names if n.startswith("q")]
    if q_seen == ["qw", "qx", "qy", "qz"]:
        order = "wxyz"
    elif q_seen == ["qx", "qy", "qz", "qw"]:
        order = "xyzw"
    else:
        raise DemoFormatError(
            f"{source}, line {lineno}: quaternion columns must appear in the order "
            f"qw,qx,qy,qz or qx,qy,qz,qw, got {','.join(q_seen)}"
        )
    # Permutation to the canonical (t, x, y, z, qw, qx, qy, qz) columns.
    perm = [names.index(c) for c in _CSV_COLUMNS["wxyz"]]
    return perm, order


def read_csv(
    path: str | Path,
    *,
    quat_order: str | None = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
) -> Demonstration:
    """Read one demonstration from a CSV file (format in the module docstring).

    Parameters
    ----------
    path : str or Path
        The CSV file.
    quat_order : {"wxyz", "xyzw"} or None
        Quaternion order. Required for a file without a header; for a file with a header the
        header decides, and a conflicting value raises.
    min_length : int
        Minimum number of samples.
    quat_tol : float
        Renormalisation tolerance, see :func:`validate_demonstration`.

    Returns
    -------
    Demonstration
        In the package convention (quaternion ``wxyz``).

    Raises
    ------
    DemoFormatError
        If the file is malformed or fails validation.
    """
    path, quat_order, source = _reader_setup(path, quat_order)
    try:
        with open(path, encoding="utf-8-sig") as f:  # line by line: memory bounded by the limits
            return _parse_csv(_bounded_lines(f, source), source, quat_order, min_length, quat_tol)
    except FileNotFoundError:
        raise DemoFormatError(f"{source}: no such file") from None
    except UnicodeDecodeError:
        raise DemoFormatError(f"{source}: not a UTF-8 text file") from None
    except OSError as exc:
        raise DemoFormatError(f"{source}: cannot read ({exc.strerror})") from None


def _bounded_lines(f: Any, source: str) -> Iterator[str]:
    """The lines of a text file, refusing one longer than :data:`MAX_LINE_CHARS` (a file with
    no line breaks would otherwise be read whole into one string)."""
    for lineno, line in enumerate(iter(lambda: f.readline(MAX_LINE_CHARS + 1), ""), start=1):
        if len(line) > MAX_LINE_CHARS:
            raise DemoFormatError(f"{source}, line {lineno}: longer than {MAX_LINE_CHARS} characters")
        yield line


def _parse_csv(
    lines: Iterable[str], source: str, quat_order: str | None, min_length: int, quat_tol: float
) -> Demonstration:
    context = None
    metadata: dict[str, Any] = {}
    perm: list[int] | None = None
    file_order: str | None = None
    rows: list[list[float]] = []
    linenos: list[int] = []
    for lineno, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        if line.startswith("#"):
            body = line[1:].strip()
            key, sep, value = body.partition(":")
            key = key.strip().lower()
            if not sep:
                continue
            if key == "context":
                context = parse_context(value.strip(), source=f"{source}, line {lineno}", echo=False)
            elif key == "metadata":
                metadata = parse_metadata(value, source=f"{source}, line {lineno}")
            continue
        cells = [c.strip() for c in line.split(",")]
        if perm is None and not all(_is_float(c) for c in cells):
            perm, file_order = _parse_header(cells, source, lineno)
            if quat_order is not None and quat_order != file_order:
                raise DemoFormatError(
                    f"{source}, line {lineno}: header gives quaternion order {file_order} "
                    f"but quat_order={quat_order} was requested"
                )
            continue
        if perm is None:
            if quat_order is None:
                raise DemoFormatError(
                    f"{source}, line {lineno}: no header line; the quaternion order is "
                    f"ambiguous; add a header (t,x,y,z,qw,qx,qy,qz or t,x,y,z,qx,qy,qz,qw) "
                    f"or pass quat_order"
                )
            file_order = quat_order
            perm = list(range(8)) if quat_order == "wxyz" else [0, 1, 2, 3, 7, 4, 5, 6]
        if len(cells) != 8:
            raise DemoFormatError(f"{source}, line {lineno}: expected 8 columns, got {len(cells)}")
        try:
            values = [parse_number(c) for c in cells]
        except ValueError:
            bad = next(k for k, c in enumerate(cells) if not _is_float(c))
            raise DemoFormatError(f"{source}, line {lineno}, column {bad + 1}: not a number") from None
        rows.append([values[k] for k in perm])
        linenos.append(lineno)
        if len(rows) > MAX_SAMPLES:
            raise DemoFormatError(f"{source}: more than {MAX_SAMPLES} samples; cut the recording first")
    if perm is None:
        raise DemoFormatError(f"{source}: no data rows")
    data = np.array(rows, dtype=float).reshape(-1, 8)
    return validate_demonstration(
        data[:, 0],
        data[:, 1:],
        context,
        metadata,
        quat_order="wxyz",  # already permuted to canonical order
        source=source,
        row_name=lambda i: f"line {linenos[i]}",
        min_length=min_length,
        quat_tol=quat_tol,
    )


def _is_float(s: str) -> bool:
    try:
        parse_number(s)
    except ValueError:
        return False
    return True


def _fmt(v: float) -> str:
    return repr(float(v))


def write_csv(path: str | Path, demo: Any, *, quat_order: str = "wxyz") -> Path:
    """Write one demonstration as CSV (format in the module docstring).

    Parameters
    ----------
    path : str or Path
        Output file (parent directories are created).
    demo : Demonstration or compatible
        The demonstration (poses in the package ``wxyz`` convention).
    quat_order : {"wxyz", "xyzw"}
        Quaternion order to write; the header records it.

    Returns
    -------
    Path
        The written file.
    """
    path, quat_order = _writer_setup(path, quat_order)
    demo = Demonstration.from_any(demo)
    poses = _from_wxyz(np.asarray(demo.poses, dtype=float), quat_order)
    lines = []
    if demo.context is not None:
        lines.append("# context: " + ",".join(_fmt(v) for v in demo.context))
    if demo.metadata:
        lines.append("# metadata: " + json.dumps(demo.metadata, sort_keys=True))
    lines.append(",".join(_CSV_COLUMNS[quat_order]))
    for t, p in zip(demo.times, poses, strict=True):
        lines.append(",".join([_fmt(t), *(_fmt(v) for v in p)]))
    _atomic_write_text(path, "\n".join(lines) + "\n")
    return path


def _atomic_write_text(path: Path, text: str) -> None:
    with _atomic_output(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


# --------------------------------------------------------------------------------------------
# NPZ
# --------------------------------------------------------------------------------------------


def _str_value(arr: np.ndarray, what: str) -> str:
    if isinstance(arr, np.ndarray) and arr.size != 1:
        raise DemoFormatError(f"{what} must be one string, got an array of shape {arr.shape}")
    val = arr.item() if isinstance(arr, np.ndarray) else arr
    return val.decode() if isinstance(val, bytes) else str(val)


def _demo_from_mapping(
    get: Callable[[str], Any],
    has: Callable[[str], bool],
    *,
    source: str,
    quat_order: str | None,
    min_length: int,
    quat_tol: float,
    context_type: str = "planar",
) -> Demonstration:
    tkey = "times" if has("times") else ("time" if has("time") else None)
    if tkey is None or not has("poses"):
        raise DemoFormatError(f"{source}: missing 'times' or 'poses' array")
    order = quat_order
    if has("quat_order"):
        stored = _str_value(get("quat_order"), f"{source}: quat_order")
        if stored not in QUAT_ORDERS:
            raise DemoFormatError(f"{source}: the recorded quat_order is neither 'wxyz' nor 'xyzw'")
        if quat_order is not None and quat_order != stored:
            raise DemoFormatError(
                f"{source}: file gives quaternion order {stored} but quat_order={quat_order} was requested"
            )
        order = stored
    if order is None:
        raise DemoFormatError(f"{source}: the quaternion order is not recorded in the file; pass quat_order")
    context = get("context") if has("context") else None
    metadata: dict[str, Any] = {}
    if has("metadata"):
        metadata = parse_metadata(_str_value(get("metadata"), f"{source}: metadata"), source=source)
    family = _str_value(get("grasp_family"), f"{source}: grasp_family") if has("grasp_family") else None
    return validate_demonstration(
        get(tkey),
        get("poses"),
        context,
        metadata,
        joint_positions=get("joint_positions") if has("joint_positions") else None,
        grasp_family=family,
        quat_order=order,
        source=source,
        min_length=min_length,
        quat_tol=quat_tol,
        context_type=context_type,
    )


def _too_many(source: str, max_demos: int, found: int) -> DemoFormatError:
    expected = "one demonstration" if max_demos == 1 else f"at most {max_demos} demonstrations"
    return DemoFormatError(f"{source}: expected {expected}, found {found}")


def _npz_checked_members(path: Path, source: str) -> set[str]:
    """The array names of an ``.npz`` archive, after checking, without reading any array, that
    it is a ZIP archive whose members' declared sizes total at most :data:`MAX_READ_BYTES` and
    whose ``.npy`` headers declare arrays within the limits and no larger than the member."""
    if not path.exists():
        raise DemoFormatError(f"{source}: no such file")
    if not zipfile.is_zipfile(path):
        raise DemoFormatError(
            f"{source}: not a readable .npz archive (a ZIP file of .npy arrays): truncated or corrupt, "
            "or another kind of file"
        )
    try:
        with zipfile.ZipFile(path) as zf:
            members = zf.infolist()
            if sum(m.file_size for m in members) > MAX_READ_BYTES:
                raise DemoFormatError(
                    f"{source}: the archive unpacks to more than {MAX_READ_BYTES // 2**20} MiB"
                )
            for m in members:
                with zf.open(m) as member:
                    _npy_header_checked(member, m.file_size, f"{source}: array {m.filename!r}")
    except (OSError, EOFError, zipfile.BadZipFile, zlib.error, NotImplementedError):
        raise DemoFormatError(f"{source}: not a readable .npz archive, truncated or corrupt") from None
    return {m.filename.removesuffix(".npy") for m in members}


def _npy_header_checked(stream: Any, size: int, what: str) -> None:
    """Read an ``.npy`` header from ``stream`` and refuse the array it declares if it holds
    objects, exceeds the limits or needs more bytes than the ``size`` it is stored in."""
    try:
        shape, dtype = read_npy_header(stream)
    except ValueError as exc:
        raise DemoFormatError(f"{what} is {exc}") from None
    if dtype.hasobject:
        raise DemoFormatError(f"{what} holds Python objects, which are never read")
    _declared_size_checked(shape, dtype.itemsize, what)
    if math.prod(shape) * dtype.itemsize > size:
        raise DemoFormatError(f"{what} declares more data than it holds (truncated or forged)")


def read_npz(
    path: str | Path,
    *,
    quat_order: str | None = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
    max_demos: int | None = None,
) -> list[Demonstration]:
    """Read the demonstrations of a ``.npz`` archive (layout in the module docstring).

    Reads the layout :func:`write_npz` writes and the flat one-demonstration layout that
    earlier versions wrote for a single demonstration (``times``, ``poses``, ... at the top
    level). ``quat_order`` is needed only when the file does not record its quaternion order;
    ``min_length`` and ``quat_tol`` are those of :func:`validate_demonstration`. Returns a list
    of :class:`Demonstration`; raises :class:`DemoFormatError` if the file is not a valid
    archive or a demonstration fails validation. Before any array is read, every member's
    declared size and ``.npy`` header (shape and type) are checked against the limits, and a
    file with more than ``max_demos`` demonstrations is refused.
    """
    path, quat_order, source = _reader_setup(path, quat_order)
    names = _npz_checked_members(path, source)
    prefixes = sorted({k.split("/", 1)[0] for k in names if "/" in k})
    if max_demos is not None and not is_flat_npz(names) and len(prefixes) > max_demos:
        raise _too_many(source, max_demos, len(prefixes))
    try:
        archive = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        raise DemoFormatError(f"{source}: not a readable .npz archive, truncated or corrupt") from None
    opts = dict(quat_order=quat_order, min_length=min_length, quat_tol=quat_tol)
    with archive:
        keys = set(archive.files)

        def load(key: str) -> Any:
            try:
                return archive[key]
            except (ValueError, OSError, EOFError, zipfile.BadZipFile, zlib.error):
                raise DemoFormatError(f"{source}: array {key!r} is truncated or corrupt") from None

        if is_flat_npz(keys):
            return [_demo_from_mapping(load, keys.__contains__, source=source, **opts)]
        if not prefixes:
            raise DemoFormatError(
                f"{source}: no demonstrations found (expected 'times'/'poses' arrays or "
                f"'demo_0000/...' groups)"
            )
        return [
            _demo_from_mapping(
                lambda k, p=prefix: load(f"{p}/{k}"),
                lambda k, p=prefix: f"{p}/{k}" in keys,
                source=f"{source}, {prefix}",
                **opts,
            )
            for prefix in prefixes
        ]


def _named_demos(demos: Any) -> list[tuple[str, Demonstration]]:
    """The writers' ``demos`` (one demonstration or a sequence) with their names ``demo_0000``,
    ... (more digits beyond 10 000, so that the readers' name order is the written order)."""
    demos = [Demonstration.from_any(d) for d in (demos if isinstance(demos, Sequence) else [demos])]
    width = max(4, len(str(len(demos) - 1)))
    return [(f"demo_{i:0{width}d}", d) for i, d in enumerate(demos)]


def _npz_arrays(demo: Demonstration, quat_order: str) -> dict[str, np.ndarray]:
    out = {
        "times": np.asarray(demo.times, dtype=float),
        "poses": _from_wxyz(np.asarray(demo.poses, dtype=float), quat_order),
        "quat_order": np.array(quat_order),
    }
    if demo.context is not None:
        out["context"] = np.asarray(demo.context, dtype=float)
    if demo.metadata:
        out["metadata"] = np.array(json.dumps(demo.metadata, sort_keys=True))
    if demo.joint_positions is not None:
        out["joint_positions"] = np.asarray(demo.joint_positions, dtype=float)
    if demo.grasp_family is not None:
        out["grasp_family"] = np.array(demo.grasp_family)
    return out


def write_npz(
    path: str | Path,
    demos: Any,
    *,
    quat_order: str = "wxyz",
    infeasible_contexts: Any = None,
) -> Path:
    """Write demonstrations to a ``.npz`` archive, ``demo_XXXX/`` arrays per demonstration.

    Parameters
    ----------
    path : str or Path
        Output file (replaced atomically).
    demos : Demonstration or sequence of Demonstration
        The demonstrations (one is written as a sequence of one).
    quat_order : {"wxyz", "xyzw"}
        Quaternion order to write (recorded in the file).
    infeasible_contexts : array-like of shape (n, 3) or None
        Contexts labelled infeasible.

    Returns
    -------
    Path
    """
    path, quat_order = _writer_setup(path, quat_order)
    arrays = {"format_version": np.array(FORMAT_VERSION)}
    for name, d in _named_demos(demos):
        for k, v in _npz_arrays(d, quat_order).items():
            arrays[f"{name}/{k}"] = v
    infeasible = _infeasible_array(infeasible_contexts)
    if infeasible is not None:
        arrays["infeasible_contexts"] = infeasible
    with _atomic_output(path, ".npz") as tmp:
        np.savez(tmp, **arrays)
    return path


# --------------------------------------------------------------------------------------------
# HDF5
# --------------------------------------------------------------------------------------------


#: What an HDF5 demonstration group stores as attributes (everything else is a dataset).
_HDF5_GROUP_ATTRS = ("context", "metadata", "grasp_family")
#: The file attributes of the layout itself, which ``write_hdf5(attrs=...)`` may not replace.
_HDF5_FILE_ATTRS = ("format", "format_version", "infeasible_contexts")


def _declared_size_checked(shape: tuple[int, ...], itemsize: int, what: str) -> None:
    """Refuse an array, from the shape and item size its file declares, before it is read: at
    most :data:`MAX_SAMPLES` rows of at most :data:`MAX_JOINTS` columns."""
    rows = shape[0] if shape else 1
    columns = math.prod(shape[1:])
    if rows > MAX_SAMPLES or columns > MAX_JOINTS or rows * columns * itemsize > MAX_READ_BYTES:
        raise DemoFormatError(
            f"{what} declares a shape beyond the limits ({MAX_SAMPLES} samples of at most "
            f"{MAX_JOINTS} values)"
        )


def _hdf5_member(group: Any, key: str, src: str) -> Any:
    """The object ``key`` of an HDF5 ``group`` if it is stored in the group itself: a hard link,
    or a soft link to a hard link inside the group. External links, links out of the group and
    chains of links are refused, so a file can make the reader open no other file or object."""
    import h5py

    link = group.get(key, getlink=True)
    if isinstance(link, h5py.ExternalLink):
        raise DemoFormatError(f"{src}: {key!r} is an external link to another file, which is never followed")
    if isinstance(link, h5py.SoftLink):
        inside = group.name.rstrip("/") + "/"
        target = posixpath.normpath(posixpath.join(inside, link.path))
        if not target.startswith(inside) or not isinstance(
            group.get(target[len(inside) :], getlink=True), h5py.HardLink
        ):
            raise DemoFormatError(f"{src}: {key!r} is a soft link out of its group, which is never followed")
    return group[key]


def _hdf5_array(group: Any, key: str, src: str, file_size: int) -> np.ndarray:
    """Read dataset ``key`` of ``group`` only if its data lie contiguously in this file, within
    its bounds, and its declared shape is within the limits (checked before reading)."""
    import h5py

    ds = _hdf5_member(group, key, src)
    what = f"{src}: dataset {key!r}"
    if not isinstance(ds, h5py.Dataset):
        raise DemoFormatError(f"{what} is not a dataset")
    plist = ds.id.get_create_plist()
    layout = plist.get_layout()
    if layout == h5py.h5d.VIRTUAL:
        raise DemoFormatError(f"{what} is a virtual dataset (it maps other files), which is never read")
    if plist.get_external_count():
        raise DemoFormatError(f"{what} keeps its data in external files, which are never read")
    if layout == h5py.h5d.CHUNKED:
        raise DemoFormatError(
            f"{what} is chunked (or compressed); alpromp reads contiguous datasets only: rewrite the "
            "file with `h5repack -l CONTI IN OUT`"
        )
    if ds.dtype.kind not in "fiu":
        raise DemoFormatError(f"{what} is not numeric")
    _declared_size_checked(ds.shape, ds.dtype.itemsize, what)
    if layout == h5py.h5d.CONTIGUOUS and ds.size:
        offset = ds.id.get_offset()
        if offset is None:
            raise DemoFormatError(f"{what} was never written")
        if offset + ds.id.get_storage_size() > file_size:
            raise DemoFormatError(f"{what} lies beyond the end of the file (truncated?)")
    return ds[()]


def _hdf5_attr(obj: Any, key: str, src: str) -> Any:
    """Attribute ``key`` of an HDF5 object, its declared size checked before it is read (a
    variable-length string counts by its pointer: its text lies in the file, so the file's size
    bounds it)."""
    aid = obj.attrs.get_id(key)
    _declared_size_checked(aid.shape or (), aid.dtype.itemsize, f"{src}: attribute {key!r}")
    return obj.attrs[key]


@contextlib.contextmanager
def _damaged_hdf5(source: str) -> Iterator[None]:
    """HDF5's own errors on a damaged file (an object header, a B-tree) as a DemoFormatError."""
    try:
        yield
    except DemoFormatError:
        raise
    except (KeyError, RuntimeError, OSError, ValueError, TypeError):  # UnicodeDecodeError too
        raise DemoFormatError(f"{source}: a damaged HDF5 file (one of its objects cannot be read)") from None


def _open_hdf5(path: Path, source: str) -> Any:
    import h5py

    if not path.exists():
        raise DemoFormatError(f"{source}: no such file")
    try:
        return h5py.File(path, "r")
    except OSError:
        raise DemoFormatError(f"{source}: not a readable HDF5 file") from None


def read_hdf5(
    path: str | Path,
    *,
    quat_order: str | None = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
    max_demos: int | None = None,
    context_type: str = "planar",
) -> list[Demonstration]:
    """Read demonstrations from an HDF5 file (layout in the module docstring).

    ``context_type``: the registered type (:mod:`alpromp.context_types`) of the groups'
    ``context`` attributes (the planar ``(x, y, yaw)`` by default).

    ``quat_order`` is needed only when a ``poses`` dataset has no ``quat_order`` attribute;
    ``min_length`` and ``quat_tol`` are those of :func:`validate_demonstration`; a file with
    more than ``max_demos`` groups is refused before any is read. Returns a list of
    :class:`Demonstration` ordered by group name; raises :class:`DemoFormatError` if the file
    is not HDF5, has no demonstration groups, or a demonstration fails validation.

    Only what the file itself stores is read: external links, soft links out of a group,
    virtual datasets, external storage and datasets that are not contiguous in the file
    (chunked, compressed or never written) are refused, and every dataset's declared shape is
    checked against the limits before it is read.
    """
    import h5py

    path, quat_order, source = _reader_setup(path, quat_order)
    f = _open_hdf5(path, source)
    file_size = path.stat().st_size
    opts = dict(quat_order=quat_order, min_length=min_length, quat_tol=quat_tol, context_type=context_type)
    with f, _damaged_hdf5(source):
        data = f.get("data", getlink=True)
        root = _hdf5_member(f, "data", source) if data is not None else f
        if not isinstance(root, h5py.Group):
            root = f
        groups = []
        for k in sorted(root):
            if not isinstance(root.get(k, getlink=True), h5py.HardLink):
                if root is f and k == "data":
                    continue
                _hdf5_member(root, k, source)  # refuses links to other files or out of the group
            elif isinstance(root[k], h5py.Group):  # a soft link inside the file is not a second demo
                groups.append(root[k])
        if not groups:
            raise DemoFormatError(f"{source}: no demonstration groups (expected demo_0000, ...)")
        if max_demos is not None and len(groups) > max_demos:
            raise _too_many(source, max_demos, len(groups))
        demos = []
        for g in groups:
            src = f"{source}, group {g.name}"

            def get(key: str, g: h5py.Group = g, src: str = src) -> Any:
                if key == "quat_order":
                    return _hdf5_attr(_hdf5_member(g, "poses", src), "quat_order", src)
                if key in _HDF5_GROUP_ATTRS:
                    return _hdf5_attr(g, key, src)
                return _hdf5_array(g, key, src, file_size)

            def has(key: str, g: h5py.Group = g, src: str = src) -> bool:
                if key == "quat_order":
                    return has("poses") and "quat_order" in _hdf5_member(g, "poses", src).attrs
                if key in _HDF5_GROUP_ATTRS:
                    return key in g.attrs
                return g.get(key, getlink=True) is not None

            demos.append(_demo_from_mapping(get, has, source=src, **opts))
        return demos


def write_hdf5(
    path: str | Path,
    demos: Any,
    *,
    quat_order: str = "wxyz",
    infeasible_contexts: Any = None,
    attrs: Mapping[str, Any] | None = None,
) -> Path:
    """Write demonstrations to an HDF5 file, one group ``demo_XXXX`` per demonstration.

    Parameters
    ----------
    path : str or Path
        Output file (replaced atomically).
    demos : Demonstration or sequence of Demonstration
        The demonstrations.
    quat_order : {"wxyz", "xyzw"}
        Quaternion order of the ``poses`` datasets (recorded as their attribute).
    infeasible_contexts : array-like of shape (n, 3) or None
        Contexts labelled infeasible, stored as the root dataset ``infeasible_contexts``.
    attrs : mapping or None
        Further file attributes (strings, numbers or arrays) that the writer's caller records
        about the file, e.g. the experiments' pool its settings; not the layout's own
        ``format``, ``format_version`` or ``infeasible_contexts``.

    Returns
    -------
    Path

    Raises
    ------
    ValueError
        If ``attrs`` names one of the layout's own attributes.
    """
    import h5py

    path, quat_order = _writer_setup(path, quat_order)
    extra = dict(attrs or {})
    clash = sorted(set(extra) & set(_HDF5_FILE_ATTRS))
    if clash:
        raise ValueError(f"attrs may not replace the layout's own attributes {clash}")
    infeasible = _infeasible_array(infeasible_contexts)
    with _atomic_output(path) as tmp, h5py.File(tmp, "w") as f:
        f.attrs["format"] = HDF5_FORMAT
        f.attrs["format_version"] = FORMAT_VERSION
        if infeasible is not None:
            f.create_dataset("infeasible_contexts", data=infeasible)
        f.attrs.update(extra)
        for name, d in _named_demos(demos):
            g = f.create_group(name)
            g.create_dataset("time", data=np.asarray(d.times, dtype=float))
            ds = g.create_dataset("poses", data=_from_wxyz(np.asarray(d.poses, float), quat_order))
            ds.attrs["quat_order"] = quat_order
            if d.joint_positions is not None:
                g.create_dataset("joint_positions", data=np.asarray(d.joint_positions, dtype=float))
            g.attrs["num_samples"] = d.n_samples
            if d.context is not None:
                g.attrs["context"] = np.asarray(d.context, dtype=float)
            g.attrs["metadata"] = json.dumps(d.metadata, sort_keys=True)
            if d.grasp_family is not None:
                g.attrs["grasp_family"] = d.grasp_family
    return path


# --------------------------------------------------------------------------------------------
# dispatch
# --------------------------------------------------------------------------------------------

_EXTENSIONS = {
    ".csv": "csv",
    ".txt": "csv",
    ".npz": "npz",
    ".h5": "hdf5",
    ".hdf5": "hdf5",
    ".hdf": "hdf5",
}


def guess_format(path: str | Path) -> str:
    """Format name (``"csv"``, ``"npz"``, ``"hdf5"`` or ``"rosbag"``) from a file extension or
    directory (a directory with ``metadata.yaml`` is a ROS 2 bag, any other one holds CSV files).

    Raises
    ------
    DemoFormatError
        If the extension is unknown.
    """
    path = Path(path)
    if rosbag.is_rosbag(path):
        return "rosbag"
    if path.is_dir():
        return "csv"
    fmt = _EXTENSIONS.get(path.suffix.lower())
    if fmt is None:
        raise DemoFormatError(
            f"{path}: unknown demonstration file type {path.suffix!r} "
            "(use .csv, .npz, .h5/.hdf5, or a ROS bag: .bag, .mcap, .db3 or a folder with metadata.yaml)"
        )
    return fmt


def _output_format(path: Path, fmt: str | None) -> str:
    """The format to write: ``fmt``, else from the extension (none means ``csv``)."""
    if fmt is None:
        fmt = "csv" if path.suffix == "" else guess_format(path)
    if fmt == "rosbag":
        raise ValueError(f"{path}: write ROS bags with alpromp.rosbag.write_rosbag")
    if fmt not in ("csv", "npz", "hdf5"):
        raise ValueError(f"unknown format {fmt!r}; expected 'csv', 'npz' or 'hdf5'")
    return fmt


#: The formats :func:`read_demos` reads.
_READERS = ("csv", "npz", "hdf5", "rosbag")


def read_demos(
    path: str | Path,
    *,
    fmt: str | None = None,
    quat_order: str | None = None,
    min_length: int = 2,
    quat_tol: float = QUAT_TOL,
    bag_options: Mapping[str, Any] | None = None,
    max_demos: int | None = None,
) -> list[Demonstration]:
    """Read all demonstrations from a file (or a directory of ``demo_*.csv`` files).

    Parameters
    ----------
    path : str or Path
        File or directory (a directory with ``metadata.yaml`` is a ROS 2 bag).
    fmt : {"csv", "npz", "hdf5", "rosbag"} or None
        Format; guessed from the extension when ``None``.
    quat_order, min_length, quat_tol
        See the format readers. A ROS bag always stores ``xyzw``; ``quat_order="wxyz"`` is
        refused for one.
    bag_options : mapping or None
        Keyword arguments of :func:`alpromp.rosbag.read_rosbag` (``topic``, ``parent``, ``child``,
        ``start``, ``end``) for a ROS bag; refused for other formats.
    max_demos : int or None
        Refuse a file holding more demonstrations, before reading their arrays.

    Returns
    -------
    list of Demonstration

    Raises
    ------
    DemoFormatError
        For every problem with the file, naming it: also for one no check foresaw (reported by
        its kind, e.g. ``MemoryError``), so that bad input never escapes as another error.
    """
    path = Path(path)
    check_quat_order(quat_order, allow_none=True)  # what the caller typed: its own errors
    if fmt not in (None, *_READERS):
        raise ValueError(f"unknown format {fmt!r}; expected one of {', '.join(map(repr, _READERS))}")
    try:
        return _read_demos(path, fmt, quat_order, min_length, quat_tol, bag_options, max_demos)
    except DemoFormatError:
        raise
    except Exception as exc:  # input no check foresaw: still the file's problem, named as such
        raise DemoFormatError(f"{path}: cannot be read ({type(exc).__name__})") from None


def _read_demos(
    path: Path,
    fmt: str | None,
    quat_order: str | None,
    min_length: int,
    quat_tol: float,
    bag_options: Mapping[str, Any] | None,
    max_demos: int | None,
) -> list[Demonstration]:
    fmt = fmt or guess_format(path)
    bag_options = {k: v for k, v in (bag_options or {}).items() if v is not None}
    if fmt == "rosbag":
        if quat_order == "wxyz":
            raise DemoFormatError(
                f"{path}: ROS bags store quaternions as xyzw, not quat_order {quat_order!r}"
            )
        for part in [path, *(sorted(path.iterdir()) if path.is_dir() else [])]:
            if not part.is_dir():
                check_regular_file(part)
        return [rosbag.read_rosbag(path, min_length=min_length, quat_tol=quat_tol, **bag_options)]
    if bag_options:
        raise DemoFormatError(
            f"{path}: {', '.join(sorted(bag_options))} apply to ROS bags only "
            "(.bag, .mcap, .db3 or a folder with metadata.yaml)"
        )
    opts = dict(quat_order=quat_order, min_length=min_length, quat_tol=quat_tol)
    if fmt == "npz":
        return read_npz(path, max_demos=max_demos, **opts)
    if fmt == "hdf5":
        return read_hdf5(path, max_demos=max_demos, **opts)
    if not path.is_dir():
        return [read_csv(path, **opts)]
    files = sorted(path.glob("demo_*.csv"))
    if not files:
        raise DemoFormatError(f"{path}: directory holds no demo_*.csv files")
    if max_demos is not None and len(files) > max_demos:
        raise _too_many(str(path), max_demos, len(files))
    return [read_csv(p, **opts) for p in files]


def read_demo(path: str | Path, **kwargs: Any) -> Demonstration:
    """Read exactly one demonstration; see :func:`read_demos` for the parameters.

    Raises
    ------
    DemoFormatError
        If the file holds zero or several demonstrations.
    """
    demos = read_demos(path, max_demos=1, **kwargs)
    if len(demos) != 1:
        raise DemoFormatError(f"{path}: expected one demonstration, found {len(demos)}")
    return demos[0]


def write_demos(
    path: str | Path,
    demos: Iterable[Any],
    *,
    fmt: str | None = None,
    quat_order: str = "wxyz",
    infeasible_contexts: Any = None,
) -> list[Path]:
    """Write demonstrations in the given format.

    Parameters
    ----------
    path : str or Path
        Output file (``npz``, ``hdf5``) or directory (``csv``: ``demo_0000.csv``, ... and
        ``infeasible.csv`` when there are infeasible contexts).
    demos : iterable of Demonstration
        The demonstrations.
    fmt : {"csv", "npz", "hdf5"} or None
        Format; guessed from the extension when ``None`` (no extension means ``csv``).
    quat_order : {"wxyz", "xyzw"}
        Quaternion order in the written files.
    infeasible_contexts : array-like of shape (n, 3) or None
        Contexts labelled infeasible.

    Returns
    -------
    list of Path
        The written files.
    """
    path = Path(path)
    demos = list(demos)
    fmt = _output_format(path, fmt)
    if fmt != "csv":
        writer = write_npz if fmt == "npz" else write_hdf5
        return [writer(path, demos, quat_order=quat_order, infeasible_contexts=infeasible_contexts)]
    path.mkdir(parents=True, exist_ok=True)
    out = [write_csv(path / f"{name}.csv", d, quat_order=quat_order) for name, d in _named_demos(demos)]
    infeasible = _infeasible_array(infeasible_contexts)
    if infeasible is not None:
        text = "x,y,yaw\n" + "".join(",".join(_fmt(v) for v in c) + "\n" for c in infeasible)
        _atomic_write_text(path / "infeasible.csv", text)
        out.append(path / "infeasible.csv")
    return out


def read_infeasible_contexts(path: str | Path, *, fmt: str | None = None) -> np.ndarray:
    """The contexts labelled infeasible in a file written by :func:`write_demos`, ``(n, 3)``.

    ``.npz``: the array ``infeasible_contexts``; HDF5: the root dataset of that name (in earlier
    files, the file attribute); a CSV directory: its ``infeasible.csv`` (columns ``x,y,yaw``).
    A file without any gives ``(0, 3)``,
    so ``write_demos`` then ``read_demos`` and this function round-trip a session's export.

    Raises
    ------
    DemoFormatError
        If the stored contexts are malformed (each is checked like a demonstration's context).
    """
    path = Path(path)
    if not path.is_dir():
        check_regular_file(path)
    fmt = fmt or guess_format(path)
    source = str(path)
    raw: Any = None
    if fmt == "npz":
        names = _npz_checked_members(path, source)
        try:
            with np.load(path, allow_pickle=False) as archive:
                raw = archive["infeasible_contexts"] if "infeasible_contexts" in names else None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile, zlib.error):
            raise DemoFormatError(f"{source}: not a readable .npz archive") from None
    elif fmt == "hdf5":
        with _open_hdf5(path, source) as f, _damaged_hdf5(source):  # a dataset; an attribute before
            if f.get("infeasible_contexts", getlink=True) is not None:
                raw = _hdf5_array(f, "infeasible_contexts", source, path.stat().st_size)
            elif (old := old_hdf5_infeasible(f)) is not None:
                raw = _hdf5_attr(f, old, source)
    elif fmt == "csv":
        table = path / "infeasible.csv" if path.is_dir() else None
        if table is not None and table.is_file():
            lines = [ln.strip() for ln in table.read_text(encoding="utf-8").splitlines() if ln.strip()]
            if lines and lines[0].replace(" ", "") == "x,y,yaw":
                lines = lines[1:]
            rows = [
                parse_context(ln, source=f"{table}, row {i + 1}", echo=False) for i, ln in enumerate(lines)
            ]
            return np.array(rows, dtype=float).reshape(-1, 3)
    else:
        raise ValueError(f"unknown format {fmt!r}; expected 'csv', 'npz' or 'hdf5'")
    if raw is None or not len(raw):
        return np.zeros((0, 3))
    try:
        rows = np.asarray(raw, dtype=float).reshape(-1, 3)
    except ValueError:
        raise DemoFormatError(f"{source}: infeasible_contexts must be an (n, 3) array") from None
    return np.array(
        [parse_context(c, source=f"{source}: infeasible context {i}", echo=False) for i, c in enumerate(rows)]
    )


def write_demo(path: str | Path, demo: Any, *, fmt: str | None = None, quat_order: str = "wxyz") -> Path:
    """Write one demonstration to a file whose format follows its extension (CSV by default).

    Parameters
    ----------
    path : str or Path
        ``.csv`` (also the default without extension), ``.npz`` or ``.h5``/``.hdf5``.
    demo : Demonstration or compatible
        The demonstration.
    fmt : {"csv", "npz", "hdf5"} or None
        Format; from the extension when ``None``.
    quat_order : {"wxyz", "xyzw"}
        Quaternion order in the file.

    Returns
    -------
    Path
    """
    path = Path(path)
    fmt = _output_format(path, fmt)
    if fmt == "csv":
        return write_csv(path, demo, quat_order=quat_order)
    return write_demos(path, [demo], fmt=fmt, quat_order=quat_order)[0]
