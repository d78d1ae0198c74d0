"""Durable teaching sessions: an SQLite event log, deterministic replay and the `Session` API.

One concept per module: :mod:`~alpromp.store.database` (the schema, its migrations and the
event checksums), :mod:`~alpromp.store.lock` (the file lock), :mod:`~alpromp.store.registry`
(the learner contract :class:`SessionLearner` and the registered learner classes),
:mod:`~alpromp.store.snapshot` (the learner cache), :mod:`~alpromp.store.replay` (events fed to
a learner) and :mod:`~alpromp.store.session` (the :class:`Session` API, export included).
Readers of old stored layouts live in :mod:`alpromp.compat`.

A session is a directory::

    my-session/
        session.sqlite    # the database (WAL mode; -wal/-shm files appear while it is open)
        session.lock      # lock file; an exclusive flock is held while a Session is open

The database holds

* ``config``: the schema version, the learner class, every learner parameter (the full
  ``ActiveLearner.get_params()``, so later changes of defaults do not change an old session),
  the task region, the strategy and the original user configuration;
* ``events``: an append-only log (updates and deletes are refused by triggers) of
  ``proposal`` (batch size and the proposed contexts), ``demonstration`` (context, the full
  ``times``/``poses`` arrays as ``np.save`` BLOBs, metadata and the learner's answer),
  ``infeasible`` (context), ``practice`` (context, the outcome of a practice trial and the plan
  the robot executed: its ``times``/``poses`` arrays and its other fields, see
  :meth:`Session.practice`) and ``retraction`` (the seq of the demonstration, infeasible label
  or practice trial it takes back, see :meth:`Session.retract`) events, each with a UTC
  timestamp and a checksum of its stored columns; sequence numbers are never reused (``AUTOINCREMENT``);
* ``snapshot``: an optional cache, the learner's state (a JSON skeleton, see *Replay*) with
  the last event it includes (``n_events``, its seq, and ``last_checksum``, that event's
  checksum) and a ``digest`` over both, and ``snapshot_arrays``: the arrays it refers to, one
  ``.npy`` BLOB per content digest. The first snapshot of a session adds the
  ``last_checksum`` and ``digest`` columns (``ALTER TABLE``), as it creates ``snapshot_arrays``
  for a session made before that table existed.

A learner class (registered, see :func:`register_learner`) follows ``ActiveLearner``'s
contract, the protocol :class:`SessionLearner` (and :class:`PracticeLearner` for
:meth:`Session.practice`).

Durability. Every event is written in its own ``BEGIN IMMEDIATE ... COMMIT`` transaction with
``journal_mode=WAL`` and ``synchronous=FULL``: once :meth:`Session.add` returns, the
demonstration is on disk and survives ``kill -9`` (or a power cut); a crash before the commit
leaves the previous state. The learner is applied *before* the event is committed, so an event
the learner refuses is never logged; if the learner or the commit fails, the in-memory learner
is discarded and rebuilt from the log on next use.

Replay. The learner is a pure function of its parameters and the event log: a new learner is
fed the events in order, those retracted skipped (a snapshot that includes an event retracted
after it is not used). A ``proposal`` event is replayed by calling ``propose(batch_size)``
again (``ActiveLearner`` keeps no random state: its proposals depend only on the labels so
far); the recomputed contexts are compared with the logged ones and a :class:`ReplayWarning`
is issued on mismatch (e.g. after the library code changed). A snapshot speeds this up: the
learner is restored with ``from_dict`` and only the later events are replayed. A snapshot is
stored by content (:func:`alpromp._state.pack`): a JSON skeleton of the learner's
``to_state()`` in which every array is a reference to its digest, and the arrays in NumPy's
``.npy`` format in ``snapshot_arrays``, each distinct one once. A new snapshot writes only the
arrays that are not stored yet (after a demonstration: those of the ProMP that took it, and the
learner's growing lists) and deletes those no longer referenced, in one transaction, so its
cost follows what changed rather than the session's size; every array's digest is checked when
it is read. The skeleton is sealed too: whenever the snapshot is read (for its cached status as
well), its digest must match and the log must still hold its last event with the checksum
recorded; otherwise it is ignored with a :class:`ReplayWarning` and the log replayed (an edit
of the skeleton, or an event deleted from the log, cannot change what the learner holds). It is
written every ``snapshot_every`` events and on :meth:`Session.close`, only when the learner
changed since the last one (a demonstration or an infeasible label; a proposal changes
nothing) or the snapshot was found unusable, never by a read-only session; it is ignored
quietly when it was written by a different alpromp version or learner class, and when it is
not sealed (written before snapshots were, or of the interim single-BLOB ``.npz`` format):
such a session replays its log until the next command that writes replaces it. It also keeps
the learner's ``status()``, which :meth:`Session.status` reports without loading the learner
(nor its arrays) while only proposals have been logged since.

Concurrency. Opening a session takes an exclusive, non-blocking ``fcntl.flock`` on
``session.lock`` for as long as the session is open; a second opener (another process or the
same one) gets :class:`SessionLockedError` naming the holder's pid. The kernel releases the
lock when the holder dies, so a crashed session can be reopened at once. SQLite's own locking
(``BEGIN IMMEDIATE`` with a busy timeout) is a second line of defence. ``Session.open(path,
read_only=True)`` takes no lock and writes nothing (no snapshot, no event): ``status``, ``plan``,
``export`` and ``verify`` use it, so they work on a folder you may not write and while another
process has the session open for writing. It sees every committed event or refuses: SQLite
reads a WAL through a ``-shm`` file beside it, which a folder you may not write cannot hold
(once no writer keeps one); there the database is read as immutable when its ``-wal`` file is
empty, and otherwise (a writer was killed, then the folder was copied without its ``-shm``
file) from a private temporary copy of the database and its WAL, deleted on close
(:attr:`Session.private_copy`); if no copy can be made, :class:`SessionError` says so.

Integrity. :meth:`Session.verify` (``alpromp session verify``) checks every event's checksum
and that none was deleted: a gap in the sequence numbers, or a last number handed out
(``sqlite_sequence``) beyond the last event. ``status`` refuses a log that fails it.

Errors. The session layer's refusals are typed (:mod:`alpromp.errors`) and carry their facts;
their messages name :class:`Session`'s keywords, which ``alpromp session`` and the web page
replace with their own flag or control.

Schema. ``PRAGMA application_id`` marks the file as an alpromp session and ``PRAGMA
user_version`` holds :data:`SCHEMA_VERSION`; a newer or unknown version raises
:class:`SchemaVersionError`. An older one is migrated when the session is opened for writing
(schema 1, before ``retraction`` events, and 2, before ``practice`` events, in one transaction);
a read-only open reads it as it is.
"""

from __future__ import annotations

from alpromp.config import learner_kwargs_from_config, load_config
from alpromp.errors import (
    ContextOutsideRegionError,
    DuplicateDemonstrationError,
    MissingContextError,
    ReadOnlySessionError,
    ReplayWarning,
    SchemaVersionError,
    SessionError,
    SessionLockedError,
)
from alpromp.store.database import SCHEMA_VERSION, Event, jsonable
from alpromp.store.registry import (
    DEFAULT_LEARNER,
    PracticeLearner,
    SessionLearner,
    register_learner,
    symmetry_of,
)
from alpromp.store.replay import replay_events
from alpromp.store.session import AddRecord, PracticeRecord, Session

__all__ = [
    "SCHEMA_VERSION",
    "DEFAULT_LEARNER",
    "SessionError",
    "SessionLockedError",
    "SchemaVersionError",
    "ReadOnlySessionError",
    "DuplicateDemonstrationError",
    "MissingContextError",
    "ContextOutsideRegionError",
    "ReplayWarning",
    "Event",
    "AddRecord",
    "PracticeRecord",
    "Session",
    "SessionLearner",
    "PracticeLearner",
    "register_learner",
    "replay_events",
    "symmetry_of",
    "jsonable",
    "load_config",
    "learner_kwargs_from_config",
]
