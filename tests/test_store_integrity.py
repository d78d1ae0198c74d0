"""Tests of alpromp.store's integrity checks: a read-only view sees every committed event (or
refuses), `verify` finds deleted events, and a snapshot that does not match its digest or the
log is not used."""

from __future__ import annotations

import errno
import json
import shutil
import sqlite3
import subprocess
import sys
import tempfile
import warnings
from pathlib import Path

import pytest

from alpromp import formats as F
from alpromp.store import ReplayWarning, Session, SessionError
from test_store import (
    _child_env,
    _folder_state,
    _unwritable,
    add_demos,
    context_of,
    new_session,
    run_sql,
    state,
    synthetic_demo,
)


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "alpromp.cli", "session", *args],
        capture_output=True,
        text=True,
        env=_child_env(),
    )


# --------------------------------------------------------------------------------------------
# a read-only view of a folder copied without its -shm file
# --------------------------------------------------------------------------------------------


def _copy_with_events_in_its_wal(tmp_path: Path) -> Path:
    """A session folder copied while a writer had committed demonstrations 3 and 4 to its WAL
    only (as a writer killed after committing leaves it), without the ``-shm`` file."""
    path, copy = tmp_path / "sess", tmp_path / "copy"
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 2)  # closing checkpoints them (and the snapshot) into session.sqlite
    copy.mkdir()
    with Session.open(path) as writer:
        for i in (2, 3):
            times, poses = synthetic_demo(context_of(i))
            writer.add(times=times, poses=poses, context=context_of(i))
        for name in ("session.sqlite", "session.sqlite-wal", "session.lock"):
            shutil.copyfile(path / name, copy / name)
    assert (copy / "session.sqlite-wal").stat().st_size > 0
    return copy


@pytest.fixture
def private_tmp(tmp_path, monkeypatch) -> Path:
    """The folder the store's private copies go to (``tempfile``'s default), to inspect."""
    folder = tmp_path / "private"
    folder.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(folder))
    return folder


def test_a_copy_without_its_shm_file_shows_the_events_in_its_wal(tmp_path, private_tmp):
    """A read-only open of an unwritable copy whose -wal holds committed events showed 2 of 4
    demonstrations (status, export and verify alike): it read the file as immutable, which
    ignores the WAL. It now reads a private copy, which it deletes on close."""
    copy = _copy_with_events_in_its_wal(tmp_path)
    before = _folder_state(copy)
    with _unwritable(copy):
        with Session.open(copy, read_only=True) as r:
            assert r.status()["n_demos"] == 4 and r.n_events == 4
            assert r.private_copy is not None and r.private_copy.parent == private_tmp
            r.export("npz", tmp_path / "out.npz")
            assert r.verify() == []
            with pytest.raises(SessionError, match="read-only"):
                r.next()
        assert not any(private_tmp.iterdir())
        verify = _cli("verify", str(copy))
    assert len(F.read_npz(tmp_path / "out.npz")) == 4
    assert verify.returncode == 0, verify.stderr
    assert "checked a private copy" in verify.stdout and "all 4 events intact" in verify.stdout
    assert _folder_state(copy) == before
    with Session.open(copy) as s:  # a writer, where it may write, agrees
        assert s.status()["n_demos"] == 4


def test_a_wal_that_cannot_be_copied_is_refused_not_ignored(tmp_path, private_tmp, monkeypatch):
    """Where no private copy can be made (a full disk), opening refuses, naming the WAL."""
    copy = _copy_with_events_in_its_wal(tmp_path)

    def disk_full(src, dst):
        raise OSError(errno.ENOSPC, "No space left on device")

    with _unwritable(copy):
        monkeypatch.setattr(shutil, "copyfile", disk_full)
        with pytest.raises(
            SessionError,
            match=r"session\.sqlite-wal may hold committed events.*cannot be read.*No space left",
        ):
            Session.open(copy, read_only=True)
    assert not any(private_tmp.iterdir())


def test_an_unwritable_folder_with_an_empty_wal_is_read_in_place(tmp_path, private_tmp):
    """With no committed event waiting in a WAL nothing is copied: the file is read as it is."""
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 2)
    path = tmp_path / "sess"
    (path / "session.sqlite-wal").touch()
    with _unwritable(path), Session.open(path, read_only=True) as r:
        assert r.private_copy is None and r.status()["n_demos"] == 2
    assert not any(private_tmp.iterdir())


# --------------------------------------------------------------------------------------------
# events deleted from the log
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("deleted", "problem"),
    [
        ((1,), "missing (deleted from the log)"),
        ((3,), "missing (deleted from the log)"),
        ((2, 3), "missing, as are the events up to 3 (deleted from the log)"),
        ((5,), "missing (deleted from the log)"),  # the last one: sqlite_sequence remembers it
    ],
)
def test_verify_reports_events_deleted_from_the_log(tmp_path, deleted, problem):
    """Deleting events (behind the append-only triggers) left `verify` saying every event was
    intact; a gap in the sequence numbers, or the last one handed out, now shows them."""
    path = tmp_path / "sess"
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        s.next()
        add_demos(s, 4)
        assert s.verify() == []
    run_sql(
        path / "session.sqlite",
        "DROP TRIGGER events_append_only_delete",
        f"DELETE FROM events WHERE seq IN ({', '.join(map(str, deleted))})",
    )
    with Session.open(path, read_only=True, use_snapshot=False) as s:
        assert s.verify() == [(deleted[0], problem)]
    with (
        pytest.raises(SessionError, match=rf"event {deleted[0]} is damaged: missing"),
        Session.open(path, read_only=True) as s,
    ):
        s.status()
    cli = _cli("verify", str(path))
    assert cli.returncode == 1
    assert f"event {deleted[0]}: {problem}" in cli.stderr and "1 problem(s)" in cli.stderr


# --------------------------------------------------------------------------------------------
# the snapshot's skeleton and its last event
# --------------------------------------------------------------------------------------------


def _edit_skeleton(db: Path, edit) -> None:
    con = sqlite3.connect(db)
    skeleton = json.loads(con.execute("SELECT learner FROM snapshot").fetchone()[0])
    edit(skeleton)
    con.execute("UPDATE snapshot SET learner = ?", (json.dumps(skeleton),))
    con.commit()
    con.close()


def test_an_edited_cached_status_is_not_shown(tmp_path):
    """A status of 999 demonstrations and "stop" written into the snapshot's skeleton was what
    `status` showed; the skeleton's digest now gives it away and the log is replayed."""
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 3)
        expected = s.status()
    _edit_skeleton(
        tmp_path / "sess" / "session.sqlite", lambda sk: sk["status"].update(n_demos=999, stop=True)
    )
    with (
        pytest.warns(ReplayWarning, match="snapshot was changed after it was written"),
        Session.open(tmp_path / "sess", read_only=True) as s,
    ):
        st = s.status()
    assert (st["n_demos"], st["stop"]) == (expected["n_demos"], expected["stop"]) == (3, False)


def test_edited_durations_do_not_change_plans(tmp_path):
    """Durations scaled by 0.001 in the snapshot's skeleton changed the planned trajectory."""
    with new_session(tmp_path, "real") as s:
        add_demos(s, 3)
        plan = s.plan(context_of(5))

    def faster(skeleton):
        skeleton["state"]["durations"] = [d * 0.001 for d in skeleton["state"]["durations"]]

    _edit_skeleton(tmp_path / "sess" / "session.sqlite", faster)
    with (
        pytest.warns(ReplayWarning, match="digest differs"),
        Session.open(tmp_path / "sess", read_only=True) as s,
    ):
        again = s.plan(context_of(5))
    assert again.times[-1] == pytest.approx(plan.times[-1]) and again.times[-1] > 1.0


@pytest.mark.parametrize("change", ["deleted", "replaced"])
def test_a_snapshot_whose_last_event_left_the_log_is_not_used(tmp_path, change):
    """The last demonstration deleted from the log, its number reset (so the log looks whole) or
    taken by a copy of another event: the snapshot still held it, and `status` counted it. The
    snapshot's recorded last event gives it away; the next command that writes replaces it."""
    path = tmp_path / "sess"
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        s.infeasible(context_of(9))
        add_demos(s, 3)  # events 2 to 4; the snapshot on closing includes event 4
    then = {
        "deleted": "UPDATE sqlite_sequence SET seq = 3 WHERE name = 'events'",
        "replaced": "INSERT INTO events SELECT 4, kind, created_at, context, data, times, poses "
        "FROM events WHERE seq = 1",
    }[change]
    run_sql(
        path / "session.sqlite",
        "DROP TRIGGER events_append_only_delete",
        "DELETE FROM events WHERE seq = 4",
        then,
    )
    truth = {"deleted": (2, 1), "replaced": (2, 2)}[change]  # demonstrations, infeasible
    with Session.open(path, read_only=True, use_snapshot=False) as full:
        assert full.verify() == []  # the log itself shows no trace
        replayed = state(full.learner)
    with (
        pytest.warns(ReplayWarning, match="includes event 4, which the log no longer holds"),
        Session.open(path, read_only=True) as s,
    ):
        st = s.status()
        assert (st["n_demos"], st["n_infeasible"]) == truth
        assert state(s.learner) == replayed
    with pytest.warns(ReplayWarning, match="includes event 4"), Session.open(path) as s:
        s.next()  # a proposal: the learner's labels did not change, but the snapshot is replaced
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with (
            Session.open(path, read_only=True) as s,
            Session.open(path, read_only=True, use_snapshot=False) as full,
        ):
            st = s.status()
            assert (st["n_demos"], st["n_infeasible"]) == truth and s._learner is None  # cached
            assert state(s.learner) == state(full.learner)


def test_a_snapshot_from_before_the_seal_replays_quietly_and_is_replaced(tmp_path):
    """A session whose snapshot table has no ``digest`` and ``last_checksum`` columns (every
    session of an earlier alpromp): read-only commands replay its log without a warning, and
    the next command that writes adds the columns and a sealed snapshot."""
    path = tmp_path / "sess"
    with new_session(tmp_path, "real") as s:
        add_demos(s, 3)
        live = state(s.learner)
    db = path / "session.sqlite"
    run_sql(db, "ALTER TABLE snapshot DROP COLUMN digest", "ALTER TABLE snapshot DROP COLUMN last_checksum")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an older format is not damage
        with Session.open(path, read_only=True) as s:
            assert s.status()["n_demos"] == 3 and s._load_snapshot() == (None, 0)
            assert state(s.learner) == live
        with Session.open(path) as s:
            s.next()
        with Session.open(path, read_only=True) as s:
            assert s._load_snapshot()[1] == 4 and state(s.learner) == live
    con = sqlite3.connect(db)
    sealed = con.execute("SELECT digest, last_checksum FROM snapshot").fetchone()
    con.close()
    assert all(isinstance(v, str) for v in sealed)


def test_a_damaged_last_sequence_number_is_a_problem_not_a_crash(tmp_path):
    path = tmp_path / "sess"
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 2)
    run_sql(path / "session.sqlite", "UPDATE sqlite_sequence SET seq = 'many' WHERE name = 'events'")
    with Session.open(path, read_only=True) as s:
        assert s.verify() == [(3, "the log's last sequence number (sqlite_sequence) is damaged")]


def test_a_forged_array_header_is_refused_before_anything_is_allocated(tmp_path):
    """An event whose poses BLOB declares 10^12 samples, with its checksum forged to match: the
    header is checked against the BLOB's size before NumPy allocates the array."""
    import io
    import tracemalloc

    import numpy as np

    from alpromp.store.database import dumps, event_checksum

    path = tmp_path / "sess"
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 1)
    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(buf, {"descr": "<f8", "fortran_order": False, "shape": (10**12, 7)})
    forged = buf.getvalue() + bytes(56)
    con = sqlite3.connect(path / "session.sqlite")
    kind, ctx, data, times = con.execute(
        "SELECT kind, context, data, times FROM events WHERE seq = 1"
    ).fetchone()
    payload = json.loads(data)
    payload.pop("checksum")
    payload["checksum"] = event_checksum(kind, ctx, dumps(payload), times, forged)
    con.execute("DROP TRIGGER events_append_only_update")
    con.execute("UPDATE events SET poses = ?, data = ? WHERE seq = 1", (forged, dumps(payload)))
    con.commit()
    con.close()
    tracemalloc.start()
    try:
        damaged = r"event 1 \(demonstration\) is damaged: its arrays cannot be read"
        with Session.open(path, read_only=True) as s, pytest.raises(SessionError, match=damaged):
            s.events()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 2**20, peak
