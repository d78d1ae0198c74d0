"""The snapshot: a cache of the learner's state, so that opening a session replays only the
events after it.

A snapshot is stored by content (:func:`alpromp._state.pack`): a JSON skeleton of the learner's
``to_state()`` (or ``to_dict()``) in which every array is a reference to its digest, in the
``snapshot`` table with the last event it includes (``n_events``, its seq, and
``last_checksum``, that event's checksum) and a ``digest`` over both; the arrays in NumPy's
``.npy`` format in ``snapshot_arrays``, each distinct one once. A new snapshot writes only the
arrays that are not stored yet and deletes those no longer referenced, so its cost follows what
changed rather than the session's size; every array's digest is checked when it is read.

The skeleton is sealed: whenever it is read, its digest must match and the log must still hold
its last event with the checksum recorded; otherwise :func:`read_snapshot` names the problem and
the session replays its log (an edit of the skeleton, or an event deleted from the log, cannot
change what the learner holds). One written by another alpromp version or learner class, or
of an old layout (:func:`alpromp.compat.is_old_snapshot`), is ignored quietly. It also keeps
the learner's ``status()``, which a session reports without loading the learner.
"""

from __future__ import annotations

import hashlib
import json
import sqlite3
from collections.abc import Callable, Mapping
from contextlib import AbstractContextManager
from typing import Any

from alpromp import __version__, compat
from alpromp._state import json_safe, pack, references, resolve, to_npy
from alpromp.store.database import SNAPSHOT_ARRAYS, checksum_of_event, now
from alpromp.store.registry import SessionLearner

__all__ = ["snapshot_n_events", "read_snapshot", "write_snapshot"]


def snapshot_n_events(conn: sqlite3.Connection) -> int:
    """The seq of the last event the stored snapshot includes (0: none, or a damaged count)."""
    row = conn.execute("SELECT n_events FROM snapshot WHERE id = 1").fetchone()
    return row[0] if row and isinstance(row[0], int) else 0


def _snapshot_row(conn: sqlite3.Connection) -> dict[str, Any] | None:
    """The snapshot's record by column name (a session that predates the sealing columns lacks
    them), or None if there is none."""
    cur = conn.execute("SELECT * FROM snapshot WHERE id = 1")
    row = cur.fetchone()
    return None if row is None else dict(zip((c[0] for c in cur.description), row, strict=True))


def _snapshot_digest(record: Mapping[str, Any]) -> str:
    """Hex BLAKE2b digest (128 bits) of a snapshot record: its skeleton (``learner``) and the
    last event it includes (``n_events``, its seq, and ``last_checksum``), with its ``version``."""
    head = json.dumps([record["n_events"], record["version"], record.get("last_checksum")])
    digest = hashlib.blake2b(head.encode(), digest_size=16)
    digest.update(b"\x00")
    digest.update(record["learner"].encode())
    return digest.hexdigest()


def read_snapshot(
    conn: sqlite3.Connection, learner_class: str, *, arrays: bool = True
) -> tuple[dict[str, Any] | None, int, str | None]:
    """The stored snapshot, in one read transaction of the caller's.

    Parameters
    ----------
    conn : sqlite3.Connection
        The session database, inside a read transaction (the skeleton and its arrays of one
        snapshot, whatever a writer commits meanwhile).
    learner_class : str
        The session's learner class: a snapshot of another is not used.
    arrays : bool
        Resolve the payload's array references (its ``status`` needs none).

    Returns
    -------
    payload : dict or None
        ``learner_class``, ``state`` and ``status``; None where there is none this code can use.
    n_events : int
        The seq of the last event it includes (0 without a payload).
    problem : str or None
        Why a snapshot was found unusable (unreadable, changed after it was written, or
        including an event the log no longer holds as it was), to report; None where there is
        none, or it is quietly stale (another version or learner class, an old layout).
    """
    try:  # the snapshot is only a cache: whatever is wrong with it, replay the log instead
        row = _snapshot_row(conn)
        if row is None or compat.is_old_snapshot(row):
            return None, 0, None
        n_events, skeleton = row["n_events"], row["learner"]
        if not isinstance(n_events, int) or not isinstance(skeleton, str):
            raise ValueError("not a snapshot record")
        if row["version"] != __version__:
            return None, 0, None
        if row["digest"] != _snapshot_digest(row):
            return None, 0, "was changed after it was written (its digest differs)"
        if checksum_of_event(conn, n_events) != row.get("last_checksum"):
            return None, 0, f"includes event {n_events}, which the log no longer holds as it was"
        payload = json.loads(skeleton)
        if not isinstance(payload, dict):
            raise ValueError("not a snapshot record")
        if payload.get("learner_class") != learner_class:
            return None, 0, None
        if arrays and references(payload):
            stored = dict(conn.execute("SELECT digest, data FROM snapshot_arrays"))
            payload = resolve(payload, stored)
    except (sqlite3.Error, ValueError, TypeError) as exc:  # e.g. bytes that are not UTF-8
        return None, 0, f"is unreadable ({exc})"
    return payload, n_events, None


def write_snapshot(
    transaction: Callable[[], AbstractContextManager[sqlite3.Connection]],
    learner: SessionLearner,
    learner_class: str,
    n_events: int,
) -> None:
    """Store ``learner``, which reflects the log up to event ``n_events``, as the snapshot, in
    one ``transaction()`` (the session's write transaction): only the arrays not stored yet are
    written (after a demonstration, one ProMP's), those no longer referenced deleted."""
    state = learner.to_state() if hasattr(learner, "to_state") else learner.to_dict()
    # the status too (a few ms): `status` then needs no learner until the next change
    try:
        status = json_safe(learner.status())
    except Exception:  # optional in the cache: `status` then asks the learner itself
        status = None
    skeleton, arrays = pack({"learner_class": learner_class, "state": state, "status": status})
    with transaction() as conn:
        conn.execute(SNAPSHOT_ARRAYS)  # a session made before the table existed
        compat.seal_snapshot_table(conn)
        stored = {digest for (digest,) in conn.execute("SELECT digest FROM snapshot_arrays")}
        conn.executemany(
            "INSERT INTO snapshot_arrays (digest, data) VALUES (?, ?)",
            ((digest, to_npy(a)) for digest, a in arrays.items() if digest not in stored),
        )
        conn.executemany(
            "DELETE FROM snapshot_arrays WHERE digest = ?", ((d,) for d in stored - arrays.keys())
        )
        record = {
            "n_events": n_events,  # the seq of the last event it includes
            "version": __version__,
            "last_checksum": checksum_of_event(conn, n_events),
            "learner": skeleton,
        }
        conn.execute(
            "INSERT OR REPLACE INTO snapshot (id, n_events, version, learner, created_at, "
            "last_checksum, digest) VALUES (1, :n_events, :version, :learner, :created_at, "
            ":last_checksum, :digest)",
            {**record, "created_at": now(), "digest": _snapshot_digest(record)},
        )
