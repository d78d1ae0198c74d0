"""The :class:`Session` API: create or open a teaching session, change it through its event
log, read it, plan and export (see :mod:`alpromp.store` for the layout, durability, replay and
concurrency).
"""

from __future__ import annotations

import contextlib
import difflib
import inspect
import json
import math
import os
import shutil
import sqlite3
import tempfile
import warnings
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from alpromp import __version__
from alpromp.config import DEFAULT_SNAPSHOT_EVERY, SESSION_KEYS, learner_kwargs_from_config
from alpromp.configurations import learner_configuration
from alpromp.context import REGION_TOLERANCE, OutsideRegionError, yaw_period
from alpromp.context_types import ContextType, region_from_dict, type_of, wrap
from alpromp.demonstration import (
    DemoFormatError,
    Demonstration,
    GraspDistanceError,
    check_grasp,
    check_metadata,
    check_motion,
    grasp_distance_limit,
    parse_context,
    validate_demonstration,
)
from alpromp.errors import (
    ContextOutsideRegionError,
    DuplicateDemonstrationError,
    MissingContextError,
    ReadOnlySessionError,
    ReplayWarning,
    SchemaVersionError,
    SessionError,
)
from alpromp.formats import read_demo, write_demos
from alpromp.store.database import (
    APPLICATION_ID,
    DB_NAME,
    LABEL_KINDS,
    MIGRATIONS,
    RETRACTED,
    SCHEMA,
    SCHEMA_VERSION,
    Event,
    array_to_blob,
    blob_to_array,
    connect_read_only,
    dumps,
    event_checksum,
    fsync_dir,
    migrate,
    now,
    verify_log,
    verify_row,
)
from alpromp.store.lock import LOCK_NAME, SessionLock
from alpromp.store.registry import (
    DEFAULT_LEARNER,
    PracticeLearner,
    SessionLearner,
    make_learner,
    region_of,
    register_learner,
    registered_learner,
    symmetry_of,
)
from alpromp.store.replay import PLAN_FIELDS, checked_add, replay_events
from alpromp.store.snapshot import read_snapshot, snapshot_n_events, write_snapshot

__all__ = ["AddRecord", "PracticeRecord", "Session"]


@dataclass(frozen=True)
class AddRecord:
    """What :meth:`Session.add` did.

    Attributes
    ----------
    event : int
        Sequence number of the logged demonstration event.
    promp_index : int
        Index of the ProMP that took the demonstration.
    is_new : bool
        Whether a new ProMP was created for it.
    distance : float
        Mahalanobis distance of the demonstration to the closest ProMP before the update (which
        need not be the ProMP that took it: a new ProMP is created when no threshold admits it).
    context : ndarray of shape (D,)
        The context recorded with it (of the session's context type).
    forced : str or None
        Why it would have been refused, where ``force`` added it anyway (else None).
    """

    event: int
    promp_index: int
    is_new: bool
    distance: float
    context: np.ndarray = field(repr=False)
    forced: str | None = None

    @property
    def outcome(self) -> str:
        """What the library did with it, in words (as ``session add`` prints it)."""
        if self.is_new:
            return f"created new ProMP {self.promp_index}"
        return f"ProMP {self.promp_index} took it (distance {self.distance:.3g})"


@dataclass(frozen=True)
class PracticeRecord:
    """What :meth:`Session.practice` did.

    Attributes
    ----------
    event : int
        Sequence number of the logged practice event.
    context : ndarray of shape (D,)
        The context the robot practised at.
    success : bool
        Whether the trial succeeded.
    plan : Plan
        The plan the robot executed (:meth:`Session.plan` at ``context``), with its predicted
        chance of success before the trial (``p_success``).
    p_success : float
        The predicted chance of success at ``context`` after the trial.
    """

    event: int
    context: np.ndarray = field(repr=False)
    success: bool
    plan: Any = field(repr=False)
    p_success: float


class Session:
    """A durable teaching session (see the module docstring).

    Use :meth:`create` or :meth:`open`, not the constructor. A session is a context manager;
    :meth:`close` writes a snapshot and releases the lock.

    Attributes
    ----------
    path : Path
        The session directory.
    config : dict
        The stored configuration (``learner_class``, ``learner_params``, ``name``, ...).
    """

    def __init__(
        self,
        path: Path,
        conn: sqlite3.Connection,
        lock: SessionLock | None,
        use_snapshot: bool,
        copy: tempfile.TemporaryDirectory | None = None,
    ):
        self.path = path
        self._conn: sqlite3.Connection | None = conn
        self._lock = lock
        self._copy = copy  # the private copy a read-only session reads, see connect_read_only
        self._use_snapshot = use_snapshot
        self.config = self._read_config()
        self._learner_cls: type | None = None
        self._learner: SessionLearner | None = None
        self._learner_events = 0  # number of events the in-memory learner reflects
        self._state_events = 0  # the last of them that changed it (not a proposal)
        self._snapshot_events = snapshot_n_events(conn)

    # ---------------------------------------------------------------- creation and opening

    @classmethod
    def create(
        cls,
        path: str | Path,
        config: Mapping[str, Any],
        *,
        learner_cls: type | str | None = None,
    ) -> Session:
        """Create a new session directory and open it.

        Parameters
        ----------
        path : str or Path
            Directory to create; it must not exist or be empty.
        config : mapping
            User configuration, see :func:`learner_kwargs_from_config` and
            ``examples/task.yaml``.
        learner_cls : type or str or None
            Learner class (registered for this process, see :func:`register_learner`) or the
            dotted path of a registered one; default :data:`DEFAULT_LEARNER`. Its path is
            recorded in the session; :meth:`open` accepts only registered paths.

        Returns
        -------
        Session

        Raises
        ------
        SessionError
            If the directory is not empty or the configuration is invalid.
        """
        path = Path(path)
        if path.exists() and (not path.is_dir() or any(path.iterdir())):
            raise SessionError(f"{path}: already exists and is not an empty directory")
        if isinstance(learner_cls, str):
            class_path = learner_cls
            lcls = registered_learner(class_path)
        elif learner_cls is None:
            class_path, lcls = DEFAULT_LEARNER, registered_learner(DEFAULT_LEARNER)
        else:  # a class handed over by the calling program: trusted, registered for this process
            class_path, lcls = register_learner(learner_cls), learner_cls
        kwargs, options = learner_kwargs_from_config(config)
        region = kwargs.pop("region")
        planar = "type" not in region
        kwargs["task_region"] = (
            {k: list(v) for k, v in region.items()} if planar else region_from_dict(region).to_dict()
        )
        try:
            signature = inspect.signature(lcls).parameters
        except (TypeError, ValueError):  # pragma: no cover - builtins
            signature = {}
        known = set(signature)
        unknown = sorted(set(kwargs) - known) if known else []
        if unknown:
            close = difflib.get_close_matches(unknown[0], sorted(known | set(SESSION_KEYS)), n=1)
            hint = f"; did you mean {close[0]!r}?" if close else ""
            raise SessionError(f"config: unknown parameter(s) {unknown}{hint}")
        # every parameter the configuration leaves out takes the class's default, written out:
        # ``from_params`` reads parameters without ``frame`` as a session from before ``frame``
        # existed (the paper's base-frame learner), which a new configuration is not
        for name, parameter in signature.items():
            if name not in kwargs and parameter.default is not inspect.Parameter.empty:
                kwargs[name] = parameter.default
        try:
            learner = make_learner(lcls, kwargs)
            params = learner.get_params()
            learner.status()  # learners validate their parameters lazily; fail now, not later
        except (TypeError, ValueError) as exc:
            raise SessionError(f"config: invalid learner parameters: {exc}") from None
        params = json.loads(dumps(params))
        values = {
            "schema_version": SCHEMA_VERSION,
            "created_at": now(),
            "alpromp_version": __version__,
            "learner_class": class_path,
            "learner_params": params,
            "name": options.get("name") or path.name,
            "description": options.get("description") or "",
            "snapshot_every": options["snapshot_every"],
            "footprint": options.get("footprint"),
            "answer_tolerance": options.get("answer_tolerance"),
            "trim_rest": options["trim_rest"],
            "grasp_distance": options.get("grasp_distance"),
            "robot": options.get("robot"),
            "user_config": json.loads(dumps(dict(config))),
        }
        path.parent.mkdir(parents=True, exist_ok=True)
        # Build in a temporary sibling directory and rename, so a crash never leaves a
        # half-initialised session at ``path``.
        tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.", dir=path.parent))
        try:
            conn = sqlite3.connect(tmp / DB_NAME, isolation_level=None)
            try:
                conn.execute("PRAGMA journal_mode=WAL")
                conn.execute("PRAGMA synchronous=FULL")
                conn.executescript(SCHEMA)
                conn.execute("BEGIN IMMEDIATE")
                conn.executemany(
                    "INSERT INTO config (key, value) VALUES (?, ?)",
                    [(k, dumps(v)) for k, v in values.items()],
                )
                conn.execute(f"PRAGMA application_id={APPLICATION_ID}")
                conn.execute(f"PRAGMA user_version={SCHEMA_VERSION}")
                conn.execute("COMMIT")
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
            finally:
                conn.close()
            (tmp / LOCK_NAME).touch()
            if path.exists():
                path.rmdir()
            os.rename(tmp, path)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        fsync_dir(path.parent)
        return cls.open(path)

    @classmethod
    def open(cls, path: str | Path, *, use_snapshot: bool = True, read_only: bool = False) -> Session:
        """Open an existing session, for reading and writing or only for reading.

        Parameters
        ----------
        path : str or Path
            The session directory.
        use_snapshot : bool
            Restore the learner from the cached snapshot when valid (otherwise replay the
            whole log).
        read_only : bool
            Open without the lock and without writing anything (no snapshot, no event): for
            ``status``, ``plan``, ``export`` and ``verify``, which then work on a folder you may
            not write and while another process has the session open for writing (SQLite's WAL
            lets readers see the last committed event). A change (``add``, ``next``, ...)
            raises :class:`SessionError`. Where the folder cannot be written and its ``-wal``
            file holds committed events (see :attr:`private_copy`), they are read from a
            private copy of the database.

        Returns
        -------
        Session

        Raises
        ------
        SessionError
            If ``path`` is not a session, or (``read_only``) committed events wait in a WAL that
            can be read neither in place nor from a private copy.
        SessionLockedError
            If the session is open elsewhere (not with ``read_only``).
        SchemaVersionError
            If the database has a newer or unknown schema version.
        """
        path = Path(path)
        db = path / DB_NAME
        if not db.is_file():
            raise SessionError(f"{path}: not a session directory (no {DB_NAME})")
        lock = None
        if not read_only:
            lock = SessionLock(path / LOCK_NAME)
            lock.acquire()
        conn = copy = None
        try:
            try:
                if read_only:
                    conn, copy = connect_read_only(db)
                else:
                    conn = sqlite3.connect(db, isolation_level=None, timeout=5.0)
                app_id = conn.execute("PRAGMA application_id").fetchone()[0]
                version = conn.execute("PRAGMA user_version").fetchone()[0]
            except sqlite3.DatabaseError as exc:
                raise SessionError(f"{db}: not an SQLite database ({exc})") from None
            if app_id != APPLICATION_ID:
                raise SessionError(f"{db}: not an alpromp session database")
            if version > SCHEMA_VERSION:
                raise SchemaVersionError(
                    f"{db}: session schema version {version} is newer than this alpromp "
                    f"({__version__}) supports (version {SCHEMA_VERSION}); upgrade alpromp"
                )
            if version != SCHEMA_VERSION and version not in MIGRATIONS:
                raise SchemaVersionError(
                    f"{db}: unknown session schema version {version} "
                    f"(this alpromp supports version {SCHEMA_VERSION})"
                )
            if not read_only:
                conn.execute("PRAGMA journal_mode=WAL")
                conn.execute("PRAGMA synchronous=FULL")
                if version != SCHEMA_VERSION:  # an older session: read-only opens read it as it is
                    migrate(conn, version)
            conn.execute("PRAGMA busy_timeout=5000")
            return cls(path, conn, lock, use_snapshot, copy)
        except BaseException:
            if conn is not None:
                conn.close()
            if copy is not None:
                copy.cleanup()
            if lock is not None:
                lock.release()
            raise

    @property
    def read_only(self) -> bool:
        """Whether the session was opened with ``read_only=True``."""
        return self._lock is None

    @property
    def private_copy(self) -> Path | None:
        """The folder of the private copy of the database this read-only session reads, or None
        when it reads the session's own file.

        A copy is made where the session folder cannot be written and its ``-wal`` file holds
        committed events: SQLite reads a WAL through a ``-shm`` file beside it, which that
        folder cannot hold (a writer was killed, and the folder was copied without its ``-shm``
        file). The copy holds every committed event; :meth:`close` deletes it.
        """
        return None if self._copy is None else Path(self._copy.name)

    # ------------------------------------------------------------------------ life cycle

    def close(self) -> None:
        """Write a snapshot (if there are new events), close the database, release the lock
        (or delete the :attr:`private_copy`)."""
        if self._conn is None:
            return
        try:
            if not self.read_only and self._state_changed:
                self._write_snapshot()
        except (OSError, sqlite3.Error) as exc:  # every event is committed: the cache can wait
            warnings.warn(f"could not write a snapshot (every event is saved): {exc}", stacklevel=2)
        finally:
            conn, self._conn = self._conn, None
            try:
                conn.close()
            finally:
                if self._copy is not None:
                    self._copy.cleanup()
                if self._lock is not None:
                    self._lock.release()

    @property
    def closed(self) -> bool:
        """Whether :meth:`close` has been called."""
        return self._conn is None

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"{self.n_events} events"
        return f"Session({str(self.path)!r}, {state})"

    # ----------------------------------------------------------------------------- access

    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise SessionError(f"session {self.path} is closed")
        return self._conn

    def _read_config(self) -> dict[str, Any]:
        rows = self.conn.execute("SELECT key, value FROM config").fetchall()
        cfg = {k: json.loads(v) for k, v in rows}
        version = self.conn.execute("PRAGMA user_version").fetchone()[0]
        if cfg.get("schema_version") != version:
            raise SchemaVersionError(
                f"{self.path}: configuration schema version {cfg.get('schema_version')!r} "
                f"does not match the database (version {version})"
            )
        return cfg

    @property
    def n_events(self) -> int:
        """Number of events in the log."""
        return int(self.conn.execute("SELECT COUNT(*) FROM events").fetchone()[0])

    def events(self, *, after: int = 0, until: int | None = None, kind: str | None = None) -> list[Event]:
        """The logged events in order, retracted ones and retractions included.

        Parameters
        ----------
        after : int
            Only events with ``seq > after``.
        until : int or None
            Only events with ``seq <= until``.
        kind : str or None
            Only events of this kind.

        Returns
        -------
        list of Event
        """
        sql = "SELECT seq, kind, created_at, context, data, times, poses FROM events WHERE seq > ?"
        args: list[Any] = [after]
        if until is not None:
            sql += " AND seq <= ?"
            args.append(until)
        if kind is not None:
            sql += " AND kind = ?"
            args.append(kind)
        out = []
        for seq, k, created, ctx, data, times, poses in self.conn.execute(sql + " ORDER BY seq", args):
            parsed, _, problem = verify_row(k, ctx, data, times, poses)
            try:
                times, poses = blob_to_array(times), blob_to_array(poses)
            except ValueError as exc:  # forged bytes whose checksum was forged too
                problem = problem or f"its arrays cannot be read ({exc})"
            if problem is not None:
                raise self._damaged(f"{seq} ({k})", problem)
            out.append(
                Event(
                    seq=seq,
                    kind=k,
                    created_at=created,
                    context=None if ctx is None else np.array(json.loads(ctx), dtype=float),
                    data=parsed,
                    times=times,
                    poses=poses,
                )
            )
        return out

    def count(self, kind: str | None = None) -> int:
        """Number of logged events, or of the events of one ``kind`` not retracted, without
        reading them."""
        if kind is None:
            return self.n_events
        sql = f"SELECT COUNT(*) FROM events WHERE kind = ? AND seq NOT IN ({RETRACTED})"
        return int(self.conn.execute(sql, (kind,)).fetchone()[0])

    def retractions(self) -> dict[int, int]:
        """``{retracted event: the retraction event}``, by sequence number."""
        sql = "SELECT json_extract(data, '$.retracts'), seq FROM events WHERE kind = 'retraction'"
        return {int(target): int(seq) for target, seq in self.conn.execute(sql)}

    def contexts(self, kind: str) -> np.ndarray:
        """Contexts ``(n, 3)`` of the events of ``kind`` not retracted, in order, without reading
        their arrays."""
        rows = self.conn.execute(
            f"SELECT context FROM events WHERE kind = ? AND seq NOT IN ({RETRACTED}) ORDER BY seq", (kind,)
        )
        dim = self.context_type.dim
        return np.array([json.loads(c) for (c,) in rows if c is not None], dtype=float).reshape(-1, dim)

    def _damaged(self, event: str, problem: str) -> SessionError:
        return SessionError(
            f"{self.path}: event {event} is damaged: {problem}; "
            "`alpromp session verify` lists every damaged event"
        )

    def verify(self) -> list[tuple[int, str]]:
        """Check the event log: every event's checksum, and that none was deleted.

        Sequence numbers are never reused (``AUTOINCREMENT``), so a gap in them, or a last
        number handed out (SQLite's ``sqlite_sequence``) beyond the last event, means events
        were deleted. A read-only session checks every committed event, those in a ``-wal`` file
        it read from a :attr:`private_copy` too.

        Returns
        -------
        list of (int, str)
            ``(seq, problem)`` for each damaged event and for the first event of each run of
            deleted ones, in order; empty for an intact log.
        """
        with self._reading() as conn:
            return verify_log(conn)

    def demonstrations(self) -> list[Demonstration]:
        """The logged demonstrations not retracted, with ``alpromp_event`` and ``recorded_at``
        metadata."""
        out = []
        retracted = self.retractions()
        for ev in self.events(kind="demonstration"):
            if ev.seq in retracted:
                continue
            meta = dict(ev.data.get("metadata") or {})
            meta["alpromp_event"] = ev.seq
            meta["recorded_at"] = ev.created_at
            out.append(Demonstration(ev.times, ev.poses, ev.context, meta))
        return out

    def infeasible_contexts(self) -> np.ndarray:
        """Contexts labelled infeasible (labels not retracted), shape ``(n, 3)``."""
        return self.contexts("infeasible")

    # ---------------------------------------------------------------------------- learner

    @property
    def learner_class(self) -> type:
        """The learner class recorded in the session."""
        if self._learner_cls is None:
            self._learner_cls = registered_learner(self.config["learner_class"])
        return self._learner_cls

    @property
    def region(self) -> dict[str, Any]:
        """The task region as a dict: ``{"x": [lo, hi], "y": [lo, hi], "yaw": [lo, hi]}`` for
        planar contexts, ``{"type": NAME, "bounds": {dimension: [lo, hi], ...}}`` for any other
        context type (:func:`alpromp.context_types.region_from_dict` reads both)."""
        return region_of(self.config["learner_params"])

    @property
    def context_type(self) -> ContextType:
        """The :class:`~alpromp.context_types.ContextType` of the session's contexts (``planar``
        unless the configuration names another)."""
        return type_of(region_from_dict(self.region))

    def parse_context(self, context: Any) -> np.ndarray:
        """A context typed or given for this session, parsed as its context type parses one
        (:func:`alpromp.demonstration.parse_context`)."""
        return parse_context(context, context_type=self.context_type.name)

    @property
    def symmetry(self) -> int:
        """The object's symmetry ``n`` (learner parameter ``symmetry``; 1 where the learner has
        none): contexts whose yaws differ by :math:`2\\pi / n` are one task instance."""
        return symmetry_of(self.config["learner_params"])

    @property
    def canonical_yaw_range(self) -> tuple[float, float] | None:
        """The yaws (the context type's heading) of one representative of every task instance
        (:meth:`TaskRegion.canonical_yaw_range <alpromp.context.TaskRegion.canonical_yaw_range>`):
        where proposals lie; None for a context type without a heading."""
        heading = self.context_type.heading
        if heading is None:
            return None
        region = region_from_dict(self.region).canonical_region(self.symmetry)
        return (region.low[heading], region.high[heading])

    @property
    def configuration_name(self) -> str:
        """The named configuration (:mod:`alpromp.configurations`) the session's learner
        parameters equal, ``"custom"`` if none, ``"-"`` for a learner class of the user's."""
        if self.config["learner_class"] != DEFAULT_LEARNER:
            return "-"
        return learner_configuration(self.config["learner_params"]) or "custom"

    def new_learner(self) -> SessionLearner:
        """A fresh learner with the session's parameters and no data."""
        return make_learner(self.learner_class, self.config["learner_params"])

    @property
    def learner(self) -> SessionLearner:
        """The learner reflecting the whole event log (rebuilt lazily)."""
        if self._learner is None:
            self._rebuild(use_snapshot=self._use_snapshot)
        return self._learner

    def rebuild(self, *, use_snapshot: bool = False) -> SessionLearner:
        """Rebuild the learner from the event log (by default ignoring the snapshot).

        Returns
        -------
        learner
        """
        self._learner = None
        self._rebuild(use_snapshot=use_snapshot)
        return self._learner

    def _rebuild(self, *, use_snapshot: bool, retracting: int | None = None) -> None:
        """Rebuild the learner from the snapshot (if usable) and the log, without the retracted
        events and (for :meth:`retract`, before it logs the retraction) event ``retracting``."""
        learner, start = None, 0
        retractions = self.retractions()
        if retracting is not None:
            retractions[retracting] = math.inf
        if use_snapshot:
            learner, start = self._load_snapshot()
            # a snapshot includes what was retracted after it: a learner cannot forget, replay
            if any(target <= start < seq for target, seq in retractions.items()):
                learner = None
            if learner is None:  # none this code can use: a writer's next snapshot replaces it
                self._snapshot_events = 0
        if learner is None:
            learner, start = self.new_learner(), 0
        events = self.events(after=start)
        replay_events(learner, events, retractions)
        self._learner = learner
        self._learner_events = events[-1].seq if events else start
        self._state_events = max([start, *(ev.seq for ev in events if ev.kind != "proposal")])

    def _snapshot_payload(self, *, arrays: bool = True, warn: bool = True) -> tuple[dict | None, int]:
        """The snapshot's payload and the seq of the last event it includes, or ``(None, 0)`` if
        there is none this code can use (:func:`~alpromp.store.snapshot.read_snapshot`); one
        found unusable is reported with a :class:`ReplayWarning` unless ``warn`` is false.
        Without ``arrays`` the payload's arrays stay unresolved references."""
        try:
            with self._reading() as conn:  # the skeleton and the arrays of one snapshot
                payload, n_events, problem = read_snapshot(conn, self.config["learner_class"], arrays=arrays)
        except sqlite3.Error as exc:  # the snapshot is only a cache: replay the log instead
            payload, n_events, problem = None, 0, f"is unreadable ({exc})"
        if problem is not None and warn:
            warnings.warn(
                f"{self.path}: the learner snapshot {problem}; replaying the log",
                ReplayWarning,
                stacklevel=4,
            )
        return payload, n_events

    def _load_snapshot(self) -> tuple[SessionLearner | None, int]:
        payload, n_events = self._snapshot_payload()
        if payload is None:
            return None, 0
        try:
            learner = self.learner_class.from_dict(payload["state"])
        except Exception as exc:  # a stale or foreign snapshot is only a cache
            warnings.warn(
                f"{self.path}: ignoring the learner snapshot ({exc}); replaying the log",
                ReplayWarning,
                stacklevel=3,
            )
            return None, 0
        return learner, n_events

    def _snapshot_status(self) -> dict | None:
        """The learner's ``status()`` kept with the snapshot, if the learner has not changed
        since (only proposals were logged after it), else None. It spares ``status`` loading
        the learner, and so importing its modules: a fifth of a second of start-up."""
        if self._learner is not None or not self._use_snapshot:
            return None
        payload, n_events = self._snapshot_payload(arrays=False, warn=False)
        if payload is None or not isinstance(payload.get("status"), dict):
            return None
        changed = self.conn.execute(
            "SELECT COUNT(*) FROM events WHERE seq > ? AND kind != 'proposal'", (n_events,)
        ).fetchone()[0]
        return dict(payload["status"]) if changed == 0 else None

    @contextlib.contextmanager
    def _reading(self) -> Iterator[sqlite3.Connection]:
        """A read transaction: its queries see one state of the database, whatever a writer
        commits meanwhile (a snapshot's skeleton and its arrays, which a new snapshot replaces)."""
        conn = self.conn
        if conn.in_transaction:
            yield conn
            return
        conn.execute("BEGIN")
        try:
            yield conn
        finally:
            conn.execute("COMMIT")

    @contextlib.contextmanager
    def _transaction(self) -> Iterator[sqlite3.Connection]:
        """``BEGIN IMMEDIATE`` ... ``COMMIT`` around the block; ``ROLLBACK`` if it fails."""
        if self.read_only:
            raise ReadOnlySessionError(self.path)
        conn = self.conn
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
            conn.execute("COMMIT")
        except BaseException:
            with contextlib.suppress(sqlite3.Error):
                conn.execute("ROLLBACK")
            raise

    def _write_snapshot(self) -> None:
        write_snapshot(self._transaction, self._learner, self.config["learner_class"], self._learner_events)
        self._snapshot_events = self._state_events = self._learner_events

    def snapshot(self) -> None:
        """Write the learner snapshot now (normally done every ``snapshot_every`` events)."""
        _ = self.learner
        self._write_snapshot()

    def _maybe_snapshot(self) -> None:
        every = int(self.config.get("snapshot_every", DEFAULT_SNAPSHOT_EVERY))
        if every > 0 and self._state_changed and self._learner_events - self._snapshot_events >= every:
            self._write_snapshot()

    @property
    def _state_changed(self) -> bool:
        """Whether the learner changed since the snapshot (a proposal changes nothing)."""
        return self._learner is not None and self._state_events > self._snapshot_events

    # ---------------------------------------------------------------------------- writing

    @contextlib.contextmanager
    def _updating_learner(self) -> Iterator[SessionLearner]:
        """Yield the learner for one change, which the block then logs with :meth:`_append`.

        If the change or its commit fails, the in-memory learner is discarded (it is rebuilt
        from the log on next use); after a successful block a snapshot may be written.
        """
        try:
            yield self.learner
        except BaseException:
            self._learner = None
            raise
        try:  # the event is committed: a failing cache write must not make it look lost
            self._maybe_snapshot()
        except (OSError, sqlite3.Error) as exc:
            warnings.warn(f"could not write a snapshot (the event itself is saved): {exc}", stacklevel=3)

    def _append(
        self,
        kind: str,
        *,
        context: np.ndarray | None = None,
        data: Mapping[str, Any] | None = None,
        times: np.ndarray | None = None,
        poses: np.ndarray | None = None,
    ) -> int:
        """Append one event in its own durable transaction; return its sequence number.

        The in-memory learner must already reflect the event (see :meth:`_updating_learner`).
        Writers are serialised by the database, not only by the lock file: inside the write
        transaction the log must still end at the last event this learner reflects; if another
        command appended meanwhile (say ``session.lock`` was deleted), nothing is logged.
        """
        with self._transaction() as conn:
            last = int(conn.execute("SELECT COALESCE(MAX(seq), 0) FROM events").fetchone()[0])
            if last != self._learner_events:
                raise SessionError(
                    f"{self.path}: another command changed the session meanwhile (event {last} is "
                    f"newer than this command's view, event {self._learner_events}); nothing was "
                    "logged, run the command again"
                )
            ctx_text = None if context is None else dumps([float(v) for v in context])
            payload = json.loads(dumps(dict(data or {})))  # as it will read back
            times_blob = None if times is None else array_to_blob(times)
            poses_blob = None if poses is None else array_to_blob(poses)
            payload["checksum"] = event_checksum(kind, ctx_text, dumps(payload), times_blob, poses_blob)
            cur = conn.execute(
                "INSERT INTO events (kind, created_at, context, data, times, poses) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (kind, now(), ctx_text, dumps(payload), times_blob, poses_blob),
            )
        seq = int(cur.lastrowid)
        self._learner_events = seq
        if kind != "proposal":
            self._state_events = seq
        return seq

    def next(self, batch_size: int = 1) -> np.ndarray:
        """Propose the next context(s) to demonstrate and log the proposal.

        Parameters
        ----------
        batch_size : int
            Number of contexts.

        Returns
        -------
        ndarray of shape (batch_size, 3)
        """
        if not isinstance(batch_size, int | np.integer) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive integer, got {batch_size!r}")
        k = int(batch_size)
        with self._updating_learner() as learner:
            contexts = np.asarray(learner.propose(batch_size=k), dtype=float).reshape(k, -1)
            self._append("proposal", data={"batch_size": k, "contexts": contexts.tolist()})
        return contexts

    def add(
        self,
        demo: Any = None,
        *,
        times: Any = None,
        poses: Any = None,
        context: Any = None,
        metadata: Mapping[str, Any] | None = None,
        quat_order: str = "wxyz",
        source: str | None = None,
        allow_outside: bool = False,
        allow_duplicate: bool = False,
        force: bool = False,
    ) -> AddRecord:
        """Validate a demonstration, give it to the learner and log it durably.

        Either pass ``demo`` (a :class:`~alpromp.demonstration.Demonstration`, recorded, read or the
        simulator's, or compatible) or ``times`` and ``poses``. When this returns,
        the demonstration is committed to disk.

        Parameters
        ----------
        demo : Demonstration or None
            The demonstration.
        times : array-like of shape (T,) or None
            Time stamps (when ``demo`` is not given).
        poses : array-like of shape (T, 7) or None
            Poses, quaternion in ``quat_order`` (when ``demo`` is not given).
        context : array-like of shape (3,), str or None
            Object context; overrides the demonstration's own. Required if it has none.
        metadata : mapping or None
            Extra metadata to store (merged over the demonstration's).
        quat_order : {"wxyz", "xyzw"}
            Quaternion order of ``poses`` (a ``demo`` object is always ``wxyz``).
        source : str or None
            Where it came from (e.g. the file name), stored with the event.
        allow_outside : bool
            Accept a context outside the task region (see :meth:`check_context`).
        allow_duplicate : bool
            Accept a demonstration whose times and poses equal a logged one's (by default a
            second ``add`` of the same file is refused: a retry must not count it twice).
        force : bool
            Accept a demonstration whose grasp lies farther from the object than
            :meth:`grasp_distance` (:func:`alpromp.demonstration.check_grasp`); its metadata then
            records ``forced: true`` and ``forced_reason``, the message it would have been
            refused with.

        Returns
        -------
        AddRecord

        Raises
        ------
        DemoFormatError
            If the demonstration fails validation, or its grasp lies too far from the object
            (a :class:`~alpromp.demonstration.GraspDistanceError`) without ``force`` (nothing is
            logged).
        MissingContextError
            If no context is known.
        ContextOutsideRegionError
            If the context lies outside the task region, without ``allow_outside``.
        DuplicateDemonstrationError
            If a logged demonstration (not retracted) has the same times and poses, without
            ``allow_duplicate`` (nothing is logged).
        """
        if demo is not None:
            if times is not None or poses is not None:
                raise TypeError("pass either demo or times/poses, not both")
            d = Demonstration.from_any(demo)
            d = validate_demonstration(
                d.times,
                d.poses,
                d.context,
                d.metadata,
                source=source or "demonstration",
                context_type=self.context_type.name,
            )
        else:
            if times is None or poses is None:
                raise TypeError("add() needs a demo or both times and poses")
            d = validate_demonstration(
                times, poses, None, None, quat_order=quat_order, source=source or "demonstration"
            )
        ctx = d.context
        if context is not None:
            ctx = self.parse_context(context)
        if ctx is None:
            raise MissingContextError(source or "the demonstration")
        self.check_context(ctx, allow_outside)
        forced = None
        try:
            check_grasp(
                d.poses[-1],
                ctx,
                self.grasp_distance,
                override="pass force=True to add it anyway",
                source=source or "demonstration",
                echo=context is not None,
                context_type=self.context_type.name,
            )
        except GraspDistanceError as exc:
            if not force:
                raise
            forced = exc.problem
        if not allow_duplicate:
            same = self.conn.execute(
                "SELECT seq FROM events WHERE kind = 'demonstration' AND times = ? AND poses = ? "
                f"AND seq NOT IN ({RETRACTED}) LIMIT 1",
                (array_to_blob(d.times), array_to_blob(d.poses)),
            ).fetchone()
            if same is not None:
                raise DuplicateDemonstrationError(same[0])
        meta = {**d.metadata, **dict(metadata or {})}
        if forced is not None:
            meta.update(forced=True, forced_reason=forced)
        meta = check_metadata(meta, source=source or "demonstration")
        with self._updating_learner() as learner:
            res = checked_add(learner.add_demonstration, d.times.copy(), d.poses.copy(), ctx.copy())
            promp_index, is_new, distance = int(res.promp_index), bool(res.is_new), float(res.distance)
            result = {"promp_index": promp_index, "is_new": is_new, "distance": distance}
            seq = self._append(
                "demonstration",
                context=ctx,
                data={"metadata": meta, "source": source, "result": result},
                times=d.times,
                poses=d.poses,
            )
        return AddRecord(seq, promp_index, is_new, distance, ctx, forced)

    def add_file(
        self,
        path: str | Path,
        *,
        context: Any = None,
        quat_order: str | None = None,
        min_length: int = 2,
        allow_outside: bool = False,
        allow_duplicate: bool = False,
        force: bool = False,
        bag_options: Mapping[str, Any] | None = None,
        source: str | None = None,
    ) -> AddRecord:
        """Read one demonstration file (CSV, NPZ, HDF5 or a ROS bag) and :meth:`add` it.

        Parameters
        ----------
        path : str or Path
            The file (or ROS 2 bag folder); it must hold exactly one demonstration.
        context : array-like, str or None
            Context, overriding the one in the file (a ROS bag has none).
        quat_order : {"wxyz", "xyzw"} or None
            Quaternion order, where the file does not say.
        min_length : int
            Minimum number of samples.
        allow_outside, allow_duplicate, force : bool
            See :meth:`add`.
        bag_options : mapping or None
            For a ROS bag: ``topic``, ``parent``, ``child``, ``start``, ``end`` of
            :func:`alpromp.rosbag.read_rosbag`.
        source : str or None
            Where the file came from, stored with the event; default ``path`` (the web page
            gives the uploaded file's name, not the temporary file it was saved to).

        Returns
        -------
        AddRecord

        Notes
        -----
        The file is read while this session holds the session's lock; ``alpromp session add``
        and the web page read it first (with :func:`alpromp.formats.read_demo`) and then
        :meth:`add` it, so a slow file keeps no other writer waiting.
        """
        d = read_demo(path, quat_order=quat_order, min_length=min_length, bag_options=bag_options)
        return self.add(
            d,
            context=context,
            source=str(path) if source is None else source,
            allow_outside=allow_outside,
            allow_duplicate=allow_duplicate,
            force=force,
        )

    @property
    def grasp_distance(self) -> float:
        """How far (m, horizontally) a demonstration's grasp may lie from the object (see
        :meth:`add`): the config's ``grasp_distance``, else
        :func:`alpromp.formats.grasp_distance_limit` of its ``footprint``."""
        limit = self.config.get("grasp_distance")
        return float(limit) if limit is not None else grasp_distance_limit(self.config.get("footprint"))

    def check_context(self, context: np.ndarray, allow_outside: bool = False) -> None:
        """Refuse a context outside the task region by more than :data:`REGION_TOLERANCE`.

        Raises
        ------
        ContextOutsideRegionError
            Naming the context and the region, unless ``allow_outside``.
        """
        if allow_outside:
            return
        try:
            region_from_dict(self.region).check(context, REGION_TOLERANCE)
        except OutsideRegionError as exc:
            raise ContextOutsideRegionError(exc.context, exc.region, exc.tolerance) from None

    def infeasible(self, context: Any, allow_outside: bool = False) -> int:
        """Label a context infeasible (the teacher cannot demonstrate it) and log it.

        Parameters
        ----------
        context : array-like of shape (3,) or str
            The context ``(x, y, yaw)`` the teacher cannot demonstrate.
        allow_outside : bool
            Accept a context outside the task region.

        Returns
        -------
        int
            Sequence number of the logged event.
        """
        ctx = self.parse_context(context)
        self.check_context(ctx, allow_outside)
        with self._updating_learner() as learner:
            checked_add(learner.add_infeasible, ctx.copy())
            return self._append("infeasible", context=ctx)

    def practice(self, context: Any, success: bool, allow_outside: bool = False) -> PracticeRecord:
        """Record a practice trial: the robot executed the session's plan at ``context`` and it
        succeeded or not; log it.

        The plan is :meth:`plan`'s at ``context`` (without a robot check: a session has none,
        so the plan counts as passed), handed to the learner's ``add_outcome``. A practice trial
        is not a demonstration: the library does not change, it answers no proposal and it is no
        label; it is evidence of the chance of success (``success_probability``). The event
        keeps the whole plan (its trajectory in the event's arrays), and replay hands that plan
        back to ``add_outcome`` rather than planning again: the outcome belongs to the plan that
        was executed, whatever the library becomes (a demonstration retracted later would change
        the plan, or leave none to make). It can be retracted (:meth:`retract`).

        Parameters
        ----------
        context : array-like of shape (3,) or str
            The object pose ``(x, y, yaw)`` the robot practised at.
        success : bool
            Whether the executed plan succeeded.
        allow_outside : bool
            Accept a context outside the task region.

        Returns
        -------
        PracticeRecord

        Raises
        ------
        SessionError
            If the context lies outside the task region, the plan is refused (see :meth:`plan`)
            or the session's learner records no practice trials (nothing is logged).
        ValueError
            If there is no demonstration to plan with, or ``success`` is not a bool.
        """
        if not isinstance(success, bool | np.bool_):
            raise ValueError(f"success must be True or False, got {success!r}")
        ctx = self.parse_context(context)
        if not hasattr(self.learner, "add_outcome"):
            raise SessionError(
                f"the session's learner ({self.config['learner_class']}) records no practice trials "
                "(it has no add_outcome)"
            )
        plan = self.plan(ctx, allow_outside)
        with self._updating_learner() as learner:
            checked_add(cast(PracticeLearner, learner).add_outcome, ctx.copy(), plan, bool(success))
            seq = self._append(
                "practice",
                context=ctx,
                data={"success": bool(success), "plan": {k: getattr(plan, k) for k in PLAN_FIELDS}},
                times=plan.times,
                poses=plan.poses,
            )
        p_success = float(cast(PracticeLearner, self.learner).success_probability(ctx)[0])
        return PracticeRecord(seq, ctx, bool(success), plan, p_success)

    def retract(self, event: int) -> int:
        """Take back a demonstration, an infeasible label or a practice trial: log a retraction
        naming it.

        The log stays append-only: the event stays in it, and replay skips it from then on. The
        learner is rebuilt from the remaining events (from the snapshot when it does not include
        the event, else from the start), so ``status``, ``next``, ``plan`` and ``export`` no
        longer see it; a proposal it answered is pending again.

        Parameters
        ----------
        event : int
            Sequence number of the event, as ``alpromp session status``, ``verify`` and the
            page's history show it.

        Returns
        -------
        int
            Sequence number of the logged retraction.

        Raises
        ------
        SessionError
            If there is no such event, or it is a proposal, a retraction or already retracted
            (nothing is logged).
        """
        if isinstance(event, bool) or not isinstance(event, int | np.integer):
            raise ValueError(f"event must be an event's sequence number (an integer), got {event!r}")
        seq = int(event)
        row = self.conn.execute("SELECT kind FROM events WHERE seq = ?", (seq,)).fetchone()
        if row is None:
            last = self.conn.execute("SELECT COALESCE(MAX(seq), 0) FROM events").fetchone()[0]
            held = f"events 1 to {last}" if last else "no events"
            raise SessionError(f"there is no event {seq}: the log holds {held}")
        if row[0] == "proposal":
            raise SessionError(
                f"event {seq} is a proposal, which changes nothing: retract a demonstration, an "
                "infeasible label or a practice trial"
            )
        if row[0] == "retraction":
            raise SessionError(
                f"event {seq} is a retraction, which cannot be taken back; add the demonstration "
                "(label the pose infeasible, record the practice trial) again"
            )
        if (by := self.retractions().get(seq)) is not None:
            raise SessionError(f"event {seq} was already retracted (by event {by})")
        if self.read_only:
            raise ReadOnlySessionError(self.path)
        self._learner = None  # rebuilt from the log without the event, never edited
        self._rebuild(use_snapshot=self._use_snapshot, retracting=seq)
        with self._updating_learner():
            return self._append("retraction", data={"retracts": seq})

    # ---------------------------------------------------------------------------- reading

    def pending(self) -> np.ndarray:
        """Proposed contexts not yet answered by a demonstration or infeasible label (a practice
        trial answers none).

        A later event answers the open proposal nearest to its context among those within the
        session's ``answer_tolerance`` (metres in x and y, radians in yaw, taken modulo 2 pi, or
        modulo :math:`2\\pi / n` for an object of ``symmetry`` :math:`n`; by default
        :data:`~alpromp.context.REGION_TOLERANCE`, 2 cm and 0.05 rad), so a teacher who measures
        where the object really stands still answers the proposal; that proposal proposed again
        meanwhile (an identical repeat) is answered with it. Returns an array of shape ``(n, 3)``.
        """
        kind = self.context_type
        tol = np.array(self.config.get("answer_tolerance") or REGION_TOLERANCE, dtype=float)
        # metres for positions, radians for angles; a zero tolerance: only the same pose
        tol = np.maximum(tol[[0 if unit == "m" else 1 for unit in kind.units]], 1e-9)
        periods = [yaw_period(self.symmetry) if i == kind.heading else p for i, p in enumerate(kind.periods)]
        open_ = np.zeros((0, kind.dim))
        retracted = self.retractions()  # a retracted demonstration or label answers nothing
        # contexts only: the demonstrations' arrays are not read (status stays cheap)
        for seq, event, ctx, data in self.conn.execute(
            "SELECT seq, kind, context, data FROM events ORDER BY seq"
        ):
            if seq in retracted:
                continue
            if event == "proposal":
                proposed = np.asarray(json.loads(data)["contexts"], dtype=float).reshape(-1, kind.dim)
                open_ = np.concatenate([open_, proposed])
            elif event in LABEL_KINDS and ctx is not None and len(open_):
                offset = open_ - np.array(json.loads(ctx), dtype=float)
                for i, period in enumerate(periods):
                    if period is not None:
                        offset[:, i] = wrap(offset[:, i], period)
                scaled = np.abs(offset) / tol
                within = np.flatnonzero(np.max(scaled, axis=1) <= 1.0)
                if within.size:
                    nearest = open_[within[np.argmin(np.sum(scaled[within] ** 2, axis=1))]]
                    open_ = open_[~np.all(np.abs(open_ - nearest) <= 1e-9, axis=1)]
        return open_

    def status(self) -> dict[str, Any]:
        """The learner's status plus session information.

        Returns
        -------
        dict
            The learner's ``status()`` (``n_demos``, ``n_promps``, ``n_infeasible``,
            ``max_greatest_mahalanobis``, ``coverage``, ``success``, ``stop``) and ``path``,
            ``name``, ``configuration`` (:attr:`configuration_name`), ``strategy``,
            ``context_type`` (the name of :attr:`context_type`), ``n_events``, ``n_proposals``,
            ``n_practice`` (practice trials not retracted), ``n_retracted``, ``pending``,
            ``created_at``, ``last_event_at``.
        """
        damaged = self.verify()  # hashes every event's bytes; parses none of the arrays
        if damaged:
            seq, problem = damaged[0]
            raise self._damaged(str(seq), problem)
        st = self._snapshot_status() or dict(self.learner.status())
        counts = dict(self.conn.execute("SELECT kind, COUNT(*) FROM events GROUP BY kind"))
        last = self.conn.execute("SELECT MAX(created_at) FROM events").fetchone()[0]
        params = self.config["learner_params"]
        st.update(
            path=str(self.path),
            name=self.config.get("name"),
            configuration=self.configuration_name,
            strategy=params.get("strategy"),
            context_type=self.context_type.name,
            n_events=sum(counts.values()),
            n_proposals=counts.get("proposal", 0),
            n_practice=self.count("practice"),
            n_retracted=counts.get("retraction", 0),
            pending=self.pending().tolist(),
            created_at=self.config.get("created_at"),
            last_event_at=last,
        )
        return st

    def plan(
        self,
        context: Any,
        allow_outside: bool = False,
        *,
        rate_hz: float | None = None,
        check: Callable[[np.ndarray, np.ndarray, np.ndarray], str | None] | None = None,
        max_tries: int = 5,
    ) -> Any:
        """The trajectory to execute for a new object pose (not logged).

        Parameters
        ----------
        context : array-like of shape (3,) or str
            The new object pose ``(x, y, yaw)``.
        allow_outside : bool
            Plan for a context outside the task region, where the library was not taught.
        rate_hz : float or None
            Samples per second of the plan (the learner's ``plan(rate_hz=...)``); None: the
            learner's default (100 Hz for ``ActiveLearner``).
        check : PlanCheck or None
            The robot's check of a plan (:data:`alpromp.planning.PlanCheck`, e.g. an
            :class:`alpromp.robot.RobotCheck`), passed to the learner's ``plan(check=...,
            max_tries=...)``: the first of the ranked plans that passes is returned, else the
            best-ranked one with ``passed`` False and the ``refusals``. None: no check.
        max_tries : int
            Most plans checked (with ``check``).

        Returns
        -------
        Plan
            ``times``, ``poses``, ``confidence``, ``promp_index``, ``component`` (and from an
            ``ActiveLearner`` ``passed``, ``refusals``, ``p_success``).

        Raises
        ------
        SessionError
            If the context lies outside the task region, or the plan's motion is beyond the
            plausibility limits of :func:`alpromp.demonstration.check_motion` (a robot must never be
            sent it; the CLI and the page write no file then).
        """
        ctx = self.parse_context(context)
        self.check_context(ctx, allow_outside)
        kwargs: dict[str, Any] = {}
        if check is not None:
            from alpromp.planning import check_max_tries  # late: `status` needs no learning modules

            if not callable(check):
                raise ValueError(
                    f"check must be a callable check(times, poses, context) or None, got {check!r}"
                )
            kwargs.update(check=check, max_tries=check_max_tries(max_tries))
        if rate_hz is None:
            plan = self.learner.plan(ctx, **kwargs)
        elif not (isinstance(rate_hz, int | float) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number of samples per second, got {rate_hz!r}")
        else:
            plan = self.learner.plan(ctx, rate_hz=float(rate_hz), **kwargs)
        try:
            check_motion(plan.times, plan.poses[:, :3], source="plan", what="plan")
        except DemoFormatError as exc:
            raise SessionError(f"{exc}; the plan is refused (check the demonstrations' units)") from None
        return plan

    def export(self, fmt: str, out: str | Path, *, quat_order: str = "wxyz") -> list[Path]:
        """Export all demonstrations (and infeasible contexts).

        Parameters
        ----------
        fmt : {"hdf5", "npz", "csv"}
            ``hdf5`` and ``npz`` write one file; ``csv`` writes a directory of
            ``demo_XXXX.csv`` files (plus ``infeasible.csv``).
        out : str or Path
            Output file or directory.
        quat_order : {"wxyz", "xyzw"}
            Quaternion order in the files.

        Returns
        -------
        list of Path
            The written files.
        """
        if fmt not in ("hdf5", "npz", "csv"):
            raise ValueError(f"unknown export format {fmt!r}; expected hdf5, npz or csv")
        return write_demos(
            out,
            self.demonstrations(),
            fmt=fmt,
            quat_order=quat_order,
            infeasible_contexts=self.infeasible_contexts(),
        )
