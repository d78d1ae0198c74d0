"""The session database: its schema and migrations, the event checksums, the stored arrays, and
the read-only connection.

The database (``session.sqlite``) holds ``config`` (key and JSON value), the append-only
``events`` log (updates and deletes are refused by triggers; sequence numbers are never reused,
``AUTOINCREMENT``), and the ``snapshot`` cache with its ``snapshot_arrays``
(:mod:`alpromp.store.snapshot`). ``PRAGMA application_id`` marks the file as an alpromp session
and ``PRAGMA user_version`` holds :data:`SCHEMA_VERSION`.

Every event stores a checksum of its stored columns (:func:`event_checksum`) in its ``data``;
:func:`verify_log` finds changed events and deleted ones (a gap in the sequence numbers, or a
last number handed out beyond the last event).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import hashlib
import io
import json
import math
import os
import shutil
import sqlite3
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from alpromp._state import from_npy
from alpromp.errors import SessionError

__all__ = [
    "SCHEMA_VERSION",
    "APPLICATION_ID",
    "DB_NAME",
    "EVENT_KINDS",
    "LABEL_KINDS",
    "RETRACTED",
    "SCHEMA",
    "SNAPSHOT_ARRAYS",
    "MIGRATIONS",
    "Event",
    "migrate",
    "now",
    "dumps",
    "jsonable",
    "event_checksum",
    "verify_row",
    "checksum_of_event",
    "verify_log",
    "array_to_blob",
    "blob_to_array",
    "connect_read_only",
    "fsync_dir",
]

#: Version of the database layout written by this module.
SCHEMA_VERSION = 3
#: ``PRAGMA application_id`` of session databases ("alpS").
APPLICATION_ID = 0x616C7053
DB_NAME = "session.sqlite"
EVENT_KINDS = ("proposal", "demonstration", "infeasible", "practice", "retraction")
#: The kinds that label a context and so answer a proposal (see :meth:`Session.pending`).
LABEL_KINDS = ("demonstration", "infeasible")

#: SQL: the sequence numbers of the retracted events (a condition ``seq NOT IN (...)`` keeps the rest)
RETRACTED = "SELECT json_extract(data, '$.retracts') FROM events WHERE kind = 'retraction'"

#: The snapshot's arrays; created by the first snapshot of a session made before it existed, too.
SNAPSHOT_ARRAYS = """
CREATE TABLE IF NOT EXISTS snapshot_arrays (
    digest TEXT PRIMARY KEY,
    data   BLOB NOT NULL
);
"""


def _events_table(name: str) -> str:
    """``CREATE TABLE`` of the event log under ``name`` (the current kinds)."""
    kinds = ", ".join(f"'{k}'" for k in EVENT_KINDS)
    return f"""
CREATE TABLE {name} (
    seq        INTEGER PRIMARY KEY AUTOINCREMENT,
    kind       TEXT NOT NULL CHECK (kind IN ({kinds})),
    created_at TEXT NOT NULL,
    context    TEXT,
    data       TEXT NOT NULL,
    times      BLOB,
    poses      BLOB
);
"""


_APPEND_ONLY = tuple(
    f"CREATE TRIGGER events_append_only_{op.lower()} BEFORE {op} ON events\n"
    "BEGIN SELECT RAISE(ABORT, 'the event log is append-only'); END;\n"
    for op in ("UPDATE", "DELETE")
)
#: The whole schema of a new session.
SCHEMA = (
    """
CREATE TABLE config (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
"""
    + _events_table("events")
    + "".join(_APPEND_ONLY)
    + """
CREATE TABLE snapshot (
    id         INTEGER PRIMARY KEY CHECK (id = 1),
    n_events   INTEGER NOT NULL,
    version    TEXT NOT NULL,
    learner    TEXT NOT NULL,
    created_at TEXT NOT NULL
);
"""
    + SNAPSHOT_ARRAYS
)


def _migrate_event_kinds(conn: sqlite3.Connection) -> None:
    """Schema 1 to 2 (``retraction`` events) and 2 to 3 (``practice`` events): the events table
    accepts the current :data:`EVENT_KINDS`. SQLite cannot change a
    ``CHECK`` constraint in place, so the table is copied into one with the new constraint, row
    by row as stored (sequence numbers, bytes and so checksums unchanged), and the last number
    handed out (``sqlite_sequence``, which :func:`verify_log` checks) is kept."""
    handed_out = conn.execute("SELECT seq FROM sqlite_sequence WHERE name = 'events'").fetchone()
    conn.execute(_events_table("events_migrated"))
    conn.execute(
        "INSERT INTO events_migrated SELECT seq, kind, created_at, context, data, times, poses FROM events"
    )
    conn.execute("DROP TABLE events")  # and its triggers (a DROP fires no DELETE trigger)
    conn.execute("ALTER TABLE events_migrated RENAME TO events")
    for trigger in _APPEND_ONLY:
        conn.execute(trigger)
    if handed_out is not None:
        conn.execute("DELETE FROM sqlite_sequence WHERE name IN ('events', 'events_migrated')")
        conn.execute("INSERT INTO sqlite_sequence (name, seq) VALUES ('events', ?)", handed_out)


#: ``{version: migration}``: the function that brings a session of schema ``version`` to
#: ``version + 1`` (inside the transaction :func:`migrate` opens).
MIGRATIONS = {1: _migrate_event_kinds, 2: _migrate_event_kinds}


def migrate(conn: sqlite3.Connection, version: int) -> None:
    """Bring a session database of schema ``version`` to :data:`SCHEMA_VERSION`, in one
    transaction (a crash leaves the old schema), the ``schema_version`` in ``config`` too."""
    conn.execute("BEGIN IMMEDIATE")
    try:
        for v in range(version, SCHEMA_VERSION):
            MIGRATIONS[v](conn)
        conn.execute("UPDATE config SET value = ? WHERE key = 'schema_version'", (dumps(SCHEMA_VERSION),))
        conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
        conn.execute("COMMIT")
    except BaseException:
        with contextlib.suppress(sqlite3.Error):
            conn.execute("ROLLBACK")
        raise


@dataclass(frozen=True)
class Event:
    """One entry of the event log.

    Attributes
    ----------
    seq : int
        Position in the log (1-based, increasing).
    kind : {"proposal", "demonstration", "infeasible", "practice", "retraction"}
    created_at : str
        UTC timestamp, ISO 8601.
    context : ndarray of shape (3,) or None
        Context of a demonstration, infeasible label or practice trial.
    data : dict
        Kind-specific data: ``batch_size`` and ``contexts`` for proposals; ``metadata``,
        ``source`` and ``result`` for demonstrations; ``success`` and ``plan`` (the executed
        plan's fields but its trajectory, see :meth:`Session.practice`) for practice trials;
        ``retracts`` (the seq of the event it takes back) for retractions.
    times, poses : ndarray or None
        The trajectory of a demonstration, or of the plan a practice trial executed.
    """

    seq: int
    kind: str
    created_at: str
    context: np.ndarray | None
    data: dict[str, Any]
    times: np.ndarray | None = None
    poses: np.ndarray | None = None


# --------------------------------------------------------------------------------------------
# values as stored
# --------------------------------------------------------------------------------------------


def now() -> str:
    """The current UTC time, ISO 8601 with microseconds (the events' ``created_at``)."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="microseconds")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, tuple | set):
        return list(obj)
    if hasattr(obj, "to_dict"):
        return obj.to_dict()
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def dumps(obj: Any) -> str:
    """JSON text of ``obj`` as the database stores it (numpy values as plain ones, keys sorted)."""
    return json.dumps(obj, default=_json_default, sort_keys=True)


def jsonable(obj: Any) -> Any:
    """Convert numpy values to plain Python and non-finite floats to ``None`` (for output)."""
    obj = json.loads(dumps(obj))

    def fix(o: Any) -> Any:
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, list):
            return [fix(v) for v in o]
        if isinstance(o, dict):
            return {k: fix(v) for k, v in o.items()}
        return o

    return fix(obj)


def array_to_blob(arr: np.ndarray) -> bytes:
    """An array as the log stores it: ``.npy`` bytes of float64."""
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(arr, dtype=np.float64), allow_pickle=False)
    return buf.getvalue()


def blob_to_array(blob: bytes | None) -> np.ndarray | None:
    """A stored array (``.npy`` bytes), its header checked before anything is allocated."""
    return None if blob is None else from_npy(blob)


# --------------------------------------------------------------------------------------------
# checksums
# --------------------------------------------------------------------------------------------


def event_checksum(
    kind: str, context: str | None, data: str, times: bytes | None, poses: bytes | None
) -> str:
    """SHA-256 (16 hex digits) over an event's stored columns, ``data`` without its checksum."""
    digest = hashlib.sha256()
    for part in (kind, context, data):
        digest.update(b"\x00" if part is None else part.encode())
        digest.update(b"\x1f")
    for blob in (times, poses):
        digest.update(b"\x00" if blob is None else blob)
        digest.update(b"\x1f")
    return digest.hexdigest()[:16]


def verify_row(
    kind: str, context: str | None, data: str, times: bytes | None, poses: bytes | None
) -> tuple[Any, str | None, str | None]:
    """``(parsed data, checksum, problem or None)`` for one stored event. The checksum is that of
    its stored columns as they are now (the one it was logged with, while it is intact; None if
    its data is not JSON); events logged before checksums existed (no ``checksum`` in their
    data) are accepted as they are."""
    try:
        parsed = json.loads(data)
        stored = parsed.pop("checksum", None) if isinstance(parsed, dict) else None
    except ValueError:
        return None, None, "its data is not JSON"
    checksum = event_checksum(kind, context, dumps(parsed), times, poses)
    if stored is not None and stored != checksum:
        return parsed, checksum, "checksum mismatch (the stored bytes changed after it was logged)"
    return parsed, checksum, None


def checksum_of_event(conn: sqlite3.Connection, seq: int) -> str | None:
    """The checksum (see :func:`verify_row`) of event ``seq``, or None if the log has no such
    event."""
    row = conn.execute(
        "SELECT kind, context, data, times, poses FROM events WHERE seq = ?", (seq,)
    ).fetchone()
    return None if row is None else verify_row(*row)[1]


def _log_gap(first: int, last: int) -> tuple[int, str]:
    """The ``(seq, problem)`` entry of :func:`verify_log` for events ``first..last`` missing."""
    if first == last:
        return first, "missing (deleted from the log)"
    return first, f"missing, as are the events up to {last} (deleted from the log)"


def verify_log(conn: sqlite3.Connection) -> list[tuple[int, str]]:
    """Check the event log: every event's checksum, and that none was deleted.

    Sequence numbers are never reused (``AUTOINCREMENT``), so a gap in them, or a last number
    handed out (SQLite's ``sqlite_sequence``) beyond the last event, means events were deleted.

    Returns
    -------
    list of (int, str)
        ``(seq, problem)`` for each damaged event and for the first event of each run of
        deleted ones, in order; empty for an intact log.
    """
    problems = []
    expected = 1
    for seq, *row in conn.execute("SELECT seq, kind, context, data, times, poses FROM events ORDER BY seq"):
        if seq > expected:
            problems.append(_log_gap(expected, seq - 1))
        if (problem := verify_row(*row)[2]) is not None:
            problems.append((seq, problem))
        expected = seq + 1
    handed_out = conn.execute("SELECT seq FROM sqlite_sequence WHERE name = 'events'").fetchone()
    if handed_out is not None and not isinstance(handed_out[0], int):
        problems.append((expected, "the log's last sequence number (sqlite_sequence) is damaged"))
    elif handed_out is not None and handed_out[0] >= expected:
        problems.append(_log_gap(expected, handed_out[0]))
    return problems


# --------------------------------------------------------------------------------------------
# files
# --------------------------------------------------------------------------------------------


def connect_read_only(db: Path) -> tuple[sqlite3.Connection, tempfile.TemporaryDirectory | None]:
    """A read-only connection that sees every committed event, and the private copy it reads
    (None when it reads ``db`` itself).

    A WAL database is read through its ``-shm`` file. A writer keeps one; after the last writer
    closed, a reader must create it, which a folder it may not write forbids: such a folder can
    have no writer either. With no committed event waiting in a ``-wal`` file SQLite may then
    read the file as immutable; otherwise (a writer was killed, then the folder was copied
    without its ``-shm`` file) the database and its WAL are copied to a private temporary
    folder, where SQLite recovers the WAL. If that copy cannot be made, :class:`SessionError`
    says so rather than showing the session without those events.
    """
    uri = f"{db.resolve().as_uri()}?mode=ro"
    conn = sqlite3.connect(uri, uri=True, isolation_level=None, timeout=5.0)
    try:
        conn.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()
        return conn, None
    except sqlite3.OperationalError:
        conn.close()
        if os.access(db.parent, os.W_OK):
            raise
    wal = db.with_name(f"{db.name}-wal")
    if not (wal.is_file() and wal.stat().st_size > 0):
        return sqlite3.connect(uri + "&immutable=1", uri=True, isolation_level=None), None
    copy = view = None
    try:
        copy = tempfile.TemporaryDirectory(prefix="alpromp-session-")
        for src in (db, wal):
            shutil.copyfile(src, Path(copy.name) / src.name)
        view = sqlite3.connect(
            f"{(Path(copy.name) / db.name).as_uri()}?mode=ro", uri=True, isolation_level=None
        )
        view.execute("SELECT COUNT(*) FROM sqlite_master").fetchone()  # recovers the WAL
    except (OSError, sqlite3.Error) as exc:
        if view is not None:
            view.close()
        if copy is not None:
            copy.cleanup()
        raise SessionError(
            f"{db.parent}: {wal.name} may hold committed events, and it cannot be read here: SQLite "
            f"reads it through a {db.name}-shm file this folder cannot hold, and a private copy "
            f"failed ({exc}); read it where its folder can be written (copy the whole folder to one), "
            f"or open it once for writing there, which folds the WAL into {db.name}"
        ) from None
    return view, copy


def fsync_dir(path: Path) -> None:
    """Flush a directory's entries to disk (a renamed folder survives a power cut), where the
    platform allows it."""
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
