"""Tests of alpromp.store: durable sessions, replay, crash safety and concurrency.

The store is tested with a small contract-following ``FakeLearner`` (fast, no numerics) and
with the real ``ActiveLearner``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import random
import re
import signal
import sqlite3
import subprocess
import sys
import textwrap
import threading
import time
import warnings
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from alpromp import formats as F
from alpromp._state import array_digest, references
from alpromp.context import TaskRegion
from alpromp.formats import DemoFormatError
from alpromp.poses import quat_multiply, yaw_quaternion
from alpromp.store import (
    SCHEMA_VERSION,
    ReplayWarning,
    SchemaVersionError,
    Session,
    SessionError,
    SessionLockedError,
    replay_events,
)

TESTS_DIR = Path(__file__).resolve().parent
SRC_DIR = TESTS_DIR.parent / "src"


# --------------------------------------------------------------------------------------------
# synthetic teacher: smooth min-jerk approach ending at a grasp pose given by the context
# --------------------------------------------------------------------------------------------

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # gripper pointing down (pi about x), scalar-first


def synthetic_demo(context, n: int = 40, object_height: float = 0.0, duration: float = 2.0):
    """``(times, poses)`` of a min-jerk approach to the top-down grasp of ``context``."""
    x, y, yaw = (float(v) for v in context)
    times = np.linspace(0.0, duration, n)
    tau = times / duration
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    p0 = np.array([0.45, 0.0, 0.55])
    p1 = np.array([x, y, object_height + 0.12])
    q0 = DOWN
    q1 = quat_multiply(yaw_quaternion(np.array(yaw)), DOWN)
    if np.dot(q0, q1) < 0:
        q1 = -q1
    pos = p0 + s[:, None] * (p1 - p0)
    quat = (1 - s)[:, None] * q0 + s[:, None] * q1
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    return times, np.concatenate([pos, quat], axis=1)


def context_of(i: int) -> np.ndarray:
    """Deterministic context number ``i`` inside the test region."""
    rng = np.random.default_rng(1000 + i)
    return np.array([rng.uniform(0.4, 0.7), rng.uniform(-0.2, 0.2), rng.uniform(-3.0, 3.0)])


def add_demos(session, n: int) -> None:
    """Add the synthetic demonstrations of contexts ``0 .. n - 1`` to an open session."""
    for i in range(n):
        times, poses = synthetic_demo(context_of(i))
        session.add(times=times, poses=poses, context=context_of(i))


# --------------------------------------------------------------------------------------------
# a fake learner that follows the ActiveLearner contract
# --------------------------------------------------------------------------------------------


class FakeLearner:
    """Deterministic stand-in: one 'ProMP' per cluster of grasp end points."""

    def __init__(
        self, task_region, strategy="random", seed=0, object_height=0.0, n_initial=3, threshold=0.15
    ):
        self.task_region = task_region
        self.strategy = strategy
        self.seed = seed
        self.object_height = object_height
        self.n_initial = n_initial
        self.threshold = threshold

    def get_params(self) -> dict:
        return {
            "task_region": self.task_region.to_dict(),
            "strategy": self.strategy,
            "seed": self.seed,
            "object_height": self.object_height,
            "n_initial": self.n_initial,
            "threshold": self.threshold,
        }

    def _state(self):
        if not hasattr(self, "rng_"):
            self.rng_ = np.random.default_rng(self.seed)
            self.means_, self.counts_, self.contexts_, self.infeasible_ = [], [], [], []
            self.checksum_ = 0.0
        return self

    def propose(self, batch_size=1):
        self._state()
        region = self.task_region
        lo = [region.x[0], region.y[0], region.yaw[0]]
        hi = [region.x[1], region.y[1], region.yaw[1]]
        return self.rng_.uniform(lo, hi, size=(batch_size, 3))

    def add_demonstration(self, times, poses, context):
        self._state()
        context = np.asarray(context, float)
        if context[0] > 100:
            raise ValueError("context outside the world")
        end = np.asarray(poses, float)[-1, :3]
        self.checksum_ += float(np.sum(poses)) + float(np.sum(times))
        d = [float(np.linalg.norm(end - m)) for m in self.means_]
        self.contexts_.append(context.tolist())
        if d and min(d) < self.threshold:
            j = int(np.argmin(d))
            self.counts_[j] += 1
            self.means_[j] = self.means_[j] + (end - self.means_[j]) / self.counts_[j]
            return SimpleNamespace(promp_index=j, is_new=False, distance=d[j])
        self.means_.append(end)
        self.counts_.append(1)
        return SimpleNamespace(promp_index=len(self.means_) - 1, is_new=True, distance=math.inf)

    def add_infeasible(self, context):
        self._state().infeasible_.append(np.asarray(context, float).tolist())

    def utilities(self, contexts):
        self._state()
        contexts = np.asarray(contexts, float).reshape(-1, 3)
        if not self.contexts_:
            return np.ones(len(contexts))
        c = np.asarray(self.contexts_)[:, :2]
        return np.min(np.linalg.norm(contexts[:, None, :2] - c[None], axis=-1), axis=1)

    def status(self):
        self._state()
        return {
            "n_demos": len(self.contexts_),
            "n_promps": len(self.means_),
            "n_infeasible": len(self.infeasible_),
            "max_greatest_mahalanobis": 1.0 / (1 + len(self.contexts_)),
            "coverage": min(1.0, len(self.contexts_) / 10),
            "stop": len(self.contexts_) >= 10,
        }

    def plan(self, context):
        self._state()
        if not self.means_:
            raise RuntimeError("no demonstrations yet")
        times, poses = synthetic_demo(context, n=20)
        return SimpleNamespace(times=times, poses=poses, confidence=0.5, promp_index=0, component=0)

    def to_dict(self) -> dict:
        self._state()
        return {
            "params": self.get_params(),
            "rng": self.rng_.bit_generator.state,
            "means": [m.tolist() for m in self.means_],
            "counts": list(self.counts_),
            "contexts": self.contexts_,
            "infeasible": self.infeasible_,
            "checksum": self.checksum_,
        }

    @classmethod
    def from_params(cls, params: dict) -> FakeLearner:
        """The store's contract: build from get_params() output (the region as a dict)."""
        p = dict(params)
        if isinstance(p["task_region"], dict):
            p["task_region"] = TaskRegion.from_dict(p["task_region"])
        return cls(**p)

    @classmethod
    def from_dict(cls, d: dict) -> FakeLearner:
        obj = cls.from_params(d["params"])._state()
        obj.rng_.bit_generator.state = d["rng"]
        obj.means_ = [np.asarray(m) for m in d["means"]]
        obj.counts_ = list(d["counts"])
        obj.contexts_ = [list(c) for c in d["contexts"]]
        obj.infeasible_ = [list(c) for c in d["infeasible"]]
        obj.checksum_ = d["checksum"]
        return obj


CONFIG = {
    "name": "test",
    "region": {"x": [0.35, 0.8], "y": [-0.25, 0.25], "yaw": ["-pi", "pi"]},
    "strategy": "greatest_mahalanobis",
    "seed": 0,
    "snapshot_every": 5,
}


@pytest.fixture(params=["fake", "real"])
def kind(request):
    return request.param


def learner_cls_for(kind: str):
    if kind == "fake":
        return FakeLearner
    from alpromp.learner import ActiveLearner

    return ActiveLearner


def config_for(kind: str) -> dict:
    cfg = dict(CONFIG)
    if kind == "fake":
        cfg["strategy"] = "random"
    else:  # cheaper learner: the store's guarantees do not depend on the grid or the GMM size
        cfg["hyper"] = {"grid_step": 0.1, "n_yaw": 4, "grasp_params": {"max_components": 2}}
    return cfg


def new_session(tmp_path, kind, name="sess", **overrides):
    cfg = {**config_for(kind), **overrides}
    return Session.create(tmp_path / name, cfg, learner_cls=learner_cls_for(kind))


def state(learner) -> str:
    return json.dumps(learner.to_dict(), sort_keys=True, default=str)


def run_sql(db: Path, *statements: str) -> None:
    """Change a session database behind the store's back."""
    con = sqlite3.connect(db)
    for sql in statements:
        con.execute(sql)
    con.commit()
    con.close()


def direct_learner(session, events):
    """A learner built from the events directly (not through the store's replay)."""
    al = session.new_learner()
    for kind_, payload in events:
        if kind_ == "propose":
            al.propose(batch_size=payload)
        elif kind_ == "demo":
            times, poses = synthetic_demo(payload)
            al.add_demonstration(times, poses, F.parse_context(payload))
        else:
            al.add_infeasible(F.parse_context(payload))
    return al


# --------------------------------------------------------------------------------------------
# basic API
# --------------------------------------------------------------------------------------------


def test_create_open_and_config(tmp_path, kind):
    with new_session(tmp_path, kind) as s:
        assert s.n_events == 0
        assert s.region["yaw"] == pytest.approx([-math.pi, math.pi])
        assert s.config["name"] == "test"
    with Session.open(tmp_path / "sess") as s:
        assert s.config["schema_version"] == SCHEMA_VERSION == 3
        con = s.conn
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert con.execute("PRAGMA synchronous").fetchone()[0] == 2  # FULL
    with pytest.raises(SessionError, match="already exists"):
        new_session(tmp_path, kind)


def test_a_configuration_of_the_earlier_spelling_task_region_reads_as_region():
    """``task_region`` (the earlier spelling of ``region``), at the top level or under ``hyper``,
    gives the configuration's ``region``; both spellings in one configuration are refused."""
    from alpromp.config import learner_kwargs_from_config

    region = {"x": [0.3, 0.7], "y": [-0.3, 0.3], "yaw": ["-pi", "pi"]}
    today = learner_kwargs_from_config({"region": region, "seed": 1})
    assert learner_kwargs_from_config({"task_region": region, "seed": 1}) == today
    assert learner_kwargs_from_config({"hyper": {"task_region": region}, "seed": 1}) == today
    with pytest.raises(SessionError, match="either 'region' or 'task_region'"):
        learner_kwargs_from_config({"region": region, "task_region": region})
    with pytest.raises(SessionError, match="given twice"):
        learner_kwargs_from_config({"region": region, "hyper": {"task_region": region}})


def test_bad_config(tmp_path):
    with pytest.raises(SessionError, match="region"):
        Session.create(tmp_path / "a", {"strategy": "x"}, learner_cls=FakeLearner)
    with pytest.raises(SessionError, match="lo < hi"):
        Session.create(tmp_path / "b", {"region": {"x": [1, 0], "y": [0, 1]}}, learner_cls=FakeLearner)
    with pytest.raises(SessionError, match="unknown parameter"):
        Session.create(tmp_path / "c", {**CONFIG, "bogus_param": 1}, learner_cls=FakeLearner)
    assert not (tmp_path / "c").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_session_loop_and_replay(tmp_path, kind):
    log = []
    with new_session(tmp_path, kind) as s:
        for i in range(6):
            ctx = s.next(batch_size=2)
            assert ctx.shape == (2, 3)
            log.append(("propose", 2))
            if i == 3:
                s.infeasible(ctx[1])
                log.append(("infeasible", ctx[1]))
            times, poses = synthetic_demo(ctx[0])
            rec = s.add(times=times, poses=poses, context=ctx[0], metadata={"i": i})
            log.append(("demo", ctx[0]))
            assert rec.event == s.n_events
        live = state(s.learner)
        st = s.status()
        assert st["n_demos"] == 6 and st["n_infeasible"] == 1 and st["n_proposals"] == 6
        # each batch's unanswered second context (one was labelled infeasible); the real
        # learner may propose a context again, which then counts as answered too
        assert len(st["pending"]) == 5 if kind == "fake" else len(st["pending"]) <= 5
    with Session.open(tmp_path / "sess", use_snapshot=False) as s:
        assert state(s.learner) == live
        assert state(direct_learner(s, log)) == live
        assert state(s.rebuild()) == live
    with Session.open(tmp_path / "sess") as s:  # from the snapshot
        assert s._snapshot_events == s.n_events
        assert state(s.learner) == live
        # continuing after a snapshot restore equals continuing after a full replay
        a = s.next()
        s2_state = state(s.learner)
    with Session.open(tmp_path / "sess", use_snapshot=False) as s:
        assert state(s.learner) == s2_state
        np.testing.assert_array_equal(s.events()[-1].data["contexts"], a)


def test_add_demo_object_and_file(tmp_path, kind):
    with new_session(tmp_path, kind) as s:
        ctx = context_of(0)
        times, poses = synthetic_demo(ctx)
        demo = F.Demonstration(times, poses, ctx, {"operator": "bob"})
        r1 = s.add(demo)
        assert r1.is_new
        path = F.write_csv(tmp_path / "d.csv", F.Demonstration(times, poses, None), quat_order="xyzw")
        with pytest.raises(ValueError, match="no context"):
            s.add_file(path)
        with pytest.raises(SessionError, match="identical"):  # the same demonstration again
            s.add_file(path, context=",".join(map(str, ctx)))
        r2 = s.add_file(path, context=",".join(map(str, ctx)), allow_duplicate=True)
        ev = s.events(kind="demonstration")
        assert [e.seq for e in ev] == [r1.event, r2.event]
        np.testing.assert_array_equal(ev[1].poses, poses)
        assert ev[0].data["metadata"] == {"operator": "bob"}
        assert ev[1].data["source"] == str(path)


def test_bad_files_leave_session_unchanged(tmp_path, kind):
    with new_session(tmp_path, kind) as s:
        times, poses = synthetic_demo(context_of(0))
        s.add(times=times, poses=poses, context=context_of(0))
        before_events, before_state = s.n_events, state(s.learner)
        bad = []
        p = tmp_path / "cols.csv"
        F.write_csv(p, F.Demonstration(times, poses, context_of(1)))
        lines = p.read_text().splitlines()
        lines[5] = lines[5].rsplit(",", 1)[0]
        p.write_text("\n".join(lines))
        bad.append((p, r"cols\.csv, line 6: expected 8 columns"))
        p = tmp_path / "time.npz"
        t2 = times.copy()
        t2[3] = t2[2]
        np.savez(p, times=t2, poses=poses, context=context_of(1), quat_order="wxyz")
        bad.append((p, r"time\.npz, sample 3: the time is not greater"))
        p = tmp_path / "quat.h5"
        pz = poses.copy()
        pz[7, 3:] *= 0.5
        F.write_hdf5(p, [F.Demonstration(times, poses, context_of(1))])
        import h5py

        with h5py.File(p, "a") as f:
            f["demo_0000/poses"][...] = pz
        bad.append((p, r"quat\.h5, group /demo_0000, sample 7: the quaternion is not a unit"))
        p = tmp_path / "short.csv"
        F.write_csv(p, F.Demonstration(times[:1], poses[:1], context_of(1)))
        bad.append((p, r"short\.csv: too few samples: 1"))
        for path, pattern in bad:
            with pytest.raises(DemoFormatError, match=pattern):
                s.add_file(path)
            assert s.n_events == before_events
            assert state(s.learner) == before_state
        # a demonstration the learner refuses is not logged either
        with pytest.raises(ValueError):
            s.add(
                times=times, poses=poses, context=[1e3, 0, 0], allow_outside=True, allow_duplicate=True
            ) if kind == "fake" else (
                s.add(times=times, poses=np.full_like(poses, np.nan), context=[0.5, 0, 0])
            )
        assert s.n_events == before_events
        assert state(s.learner) == before_state
    with Session.open(tmp_path / "sess", use_snapshot=False) as s:
        assert s.n_events == before_events


def test_event_log_is_append_only(tmp_path):
    with new_session(tmp_path, "fake") as s:
        s.next()
        with pytest.raises(sqlite3.IntegrityError, match="append-only"):
            s.conn.execute("UPDATE events SET kind = 'infeasible'")
        with pytest.raises(sqlite3.IntegrityError, match="append-only"):
            s.conn.execute("DELETE FROM events")
        assert s.n_events == 1


@pytest.mark.parametrize("fmt", ["hdf5", "npz", "csv"])
def test_export_round_trip(tmp_path, kind, fmt):
    with new_session(tmp_path, kind) as s:
        for i in range(3):
            times, poses = synthetic_demo(context_of(i))
            s.add(times=times, poses=poses, context=context_of(i), metadata={"i": i})
        s.infeasible([0.5, 0.1, 0.2])
        s.infeasible([0.6, -0.1, -1.0])
        out = tmp_path / {"hdf5": "out.h5", "npz": "out.npz", "csv": "out"}[fmt]
        files = s.export(fmt, out)
        assert files
        stored = s.demonstrations()
    back = F.read_demos(out)
    assert len(back) == 3
    for a, b in zip(back, stored, strict=True):
        assert a.equals(b)
        assert a.metadata["i"] == b.metadata["i"] and "alpromp_event" in a.metadata
    np.testing.assert_array_equal(F.read_infeasible_contexts(out), [[0.5, 0.1, 0.2], [0.6, -0.1, -1.0]])


def test_schema_version_checks(tmp_path):
    new_session(tmp_path, "fake").close()
    db = tmp_path / "sess" / "session.sqlite"
    run_sql(db, "PRAGMA user_version=99")
    with pytest.raises(SchemaVersionError, match="version 99 is newer"):
        Session.open(tmp_path / "sess")
    run_sql(db, "PRAGMA user_version=0")
    with pytest.raises(SchemaVersionError, match="unknown session schema version 0"):
        Session.open(tmp_path / "sess")
    run_sql(db, "PRAGMA application_id=1")
    with pytest.raises(SessionError, match="not an alpromp session"):
        Session.open(tmp_path / "sess")
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "session.sqlite").write_text("hello, not a database" * 100)
    with pytest.raises(SessionError, match="not an SQLite database"):
        Session.open(tmp_path / "junk")
    with pytest.raises(SessionError, match="not a session directory"):
        Session.open(tmp_path / "nowhere")
    # after a failed open the lock is released again
    run_sql(db, f"PRAGMA application_id={0x616C7053}", f"PRAGMA user_version={SCHEMA_VERSION}")
    Session.open(tmp_path / "sess").close()


def test_stale_snapshot_is_ignored(tmp_path):
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 6)
        live = state(s.learner)
    db = tmp_path / "sess" / "session.sqlite"
    run_sql(db, "UPDATE snapshot SET version = '0.0.0-other'")
    with Session.open(tmp_path / "sess") as s:
        assert state(s.learner) == live
    run_sql(
        db,
        "UPDATE snapshot SET version = (SELECT json_extract(value, '$') FROM config "
        "WHERE key = 'alpromp_version'), learner = '{\"learner_class\": "
        '"test_store.FakeLearner", "state": {}}\'',
    )
    with Session.open(tmp_path / "sess") as s, pytest.warns(UserWarning, match="snapshot"):
        assert state(s.learner) == live


# --------------------------------------------------------------------------------------------
# concurrency
# --------------------------------------------------------------------------------------------


def _child_env() -> dict:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(SRC_DIR), str(TESTS_DIR), env.get("PYTHONPATH", "")])
    return env


def _watched_child(code: str, *args: object) -> tuple[subprocess.Popen, threading.Timer]:
    """``python -c code args...`` with stdin and stdout piped as text, killed after 120 s at the latest
    (the timer is returned: cancel it once the child is done)."""
    child = subprocess.Popen(
        [sys.executable, "-c", code, *map(str, args)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_child_env(),
    )
    watchdog = threading.Timer(120, child.kill)
    watchdog.start()
    return child, watchdog


def test_second_open_in_same_process_is_refused(tmp_path):
    s = new_session(tmp_path, "fake")
    with pytest.raises(SessionLockedError, match=rf"already open in another process \(pid {os.getpid()}\)"):
        Session.open(tmp_path / "sess")
    s.close()
    Session.open(tmp_path / "sess").close()


def test_second_process_is_refused_until_holder_dies(tmp_path):
    new_session(tmp_path, "fake").close()
    code = textwrap.dedent(
        f"""
        import sys
        from alpromp.store import Session
        s = Session.open({str(tmp_path / "sess")!r})
        print("READY", flush=True)
        sys.stdin.read()
        """
    )
    child = subprocess.Popen(
        [sys.executable, "-c", code],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=_child_env(),
    )
    try:
        assert child.stdout.readline().strip() == "READY"
        with pytest.raises(SessionLockedError, match=rf"pid {child.pid}"):
            Session.open(tmp_path / "sess")
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait()
    with Session.open(tmp_path / "sess") as s:
        s.next()


# --------------------------------------------------------------------------------------------
# crash safety
# --------------------------------------------------------------------------------------------

CHILD = textwrap.dedent(
    """
    import sys
    from alpromp.store import Session, register_learner
    from test_store import FakeLearner, context_of, synthetic_demo
    register_learner(FakeLearner)  # the test stand-in, as the creating process registered it
    s = Session.open(sys.argv[1])
    n = len(s.events(kind="demonstration"))
    print("OPEN", n, flush=True)
    for i in range(n, int(sys.argv[2])):
        ctx = context_of(i)
        times, poses = synthetic_demo(ctx)
        s.add(times=times, poses=poses, context=ctx)
        print("ACK", i, flush=True)
    s.close()
    print("DONE", flush=True)
    """
)


def test_kill9_never_loses_an_acknowledged_demo(tmp_path, kind):
    total = 100_000  # never reached: every child is killed
    # Kill points are random but tied to the child's progress (machines under load vary a
    # lot in speed): now and then during start-up/open/replay, usually after a random number
    # of acknowledgements plus a random fraction of one demonstration's write time.
    if kind == "fake":  # ~1 ms per demonstration: many kills
        n_runs, max_acks, add_time, every = 20, 30, 0.01, 7
    else:  # ~0.1-0.2 s per demonstration and ~2 s to start and restore the learner: a few kills
        n_runs, max_acks, add_time, every = 3, 3, 0.3, 2
    new_session(tmp_path, kind, snapshot_every=every).close()
    path = tmp_path / "sess"
    rng = random.Random(12345)
    acked: set[int] = set()
    kills = 0
    for _ in range(n_runs):
        child, watchdog = _watched_child(CHILD, path, total)
        lines = []
        if rng.random() < 0.2:
            time.sleep(rng.uniform(0.0, 0.5))
        else:
            target = rng.randint(0, max_acks)
            while (line := child.stdout.readline()) and (sum(ln.startswith("ACK") for ln in lines) < target):
                lines.append(line)
            lines.append(line)
            time.sleep(rng.uniform(0.0, add_time))
        if child.poll() is None:
            child.send_signal(signal.SIGKILL)
            kills += 1
        out, _ = child.communicate()
        watchdog.cancel()
        out = "".join(lines) + out
        acked |= {int(m) for m in re.findall(r"^ACK (\d+)$", out, flags=re.M)}
        assert "DONE" not in out
    assert kills >= n_runs // 2, "the children finished before they could be killed"
    assert acked, "no demonstration was acknowledged"
    with Session.open(path, use_snapshot=False) as s:
        assert s.conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
        demos = s.demonstrations()
        n = len(demos)
        # every acknowledged demo is there; at most one more (committed, killed before the ack)
        assert set(range(n)) >= acked
        assert max(acked) + 1 <= n <= max(acked) + 2
        for i, d in enumerate(demos):
            times, poses = synthetic_demo(context_of(i))
            np.testing.assert_array_equal(d.times, times)
            np.testing.assert_array_equal(d.poses, poses)
        replayed = state(s.learner)
        direct = state(direct_learner(s, [("demo", context_of(i)) for i in range(n)]))
        assert replayed == direct
    with Session.open(path) as s:  # snapshot (written by killed children) + replay
        assert state(s.learner) == direct


def test_replay_warns_when_a_demonstration_lands_elsewhere_than_logged(tmp_path):
    with new_session(tmp_path, "real") as s:
        times, poses = synthetic_demo([0.5, 0.0, 0.0])
        s.add(times=times, poses=poses, context=[0.5, 0.0, 0.0])
        (event,) = s.events(kind="demonstration")
        learner_params = s.learner.get_params()
    from alpromp.learner import ActiveLearner

    tampered = replace(event, data={**event.data, "result": {**event.data["result"], "promp_index": 7}})
    with pytest.warns(ReplayWarning, match="the log says 7"):
        replay_events(ActiveLearner.from_params(learner_params), [tampered])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        replay_events(ActiveLearner.from_params(learner_params), [event])


def test_a_crafted_session_file_cannot_run_code(tmp_path):
    """A session naming ``os.system`` as its learner, with a command as parameters,
    must be refused without running anything, by the API and by the CLI."""
    new_session(tmp_path, "real").close()
    db = tmp_path / "sess" / "session.sqlite"
    marker = tmp_path / "pwned"
    run_sql(
        db,
        "UPDATE config SET value = json_quote('os.system') WHERE key = 'learner_class'",
        f"UPDATE config SET value = json_object('command', 'touch {marker}') WHERE key = 'learner_params'",
        "DELETE FROM snapshot",
    )
    with pytest.raises(SessionError, match="not a registered learner"), Session.open(tmp_path / "sess") as s:
        s.status()
    cli = subprocess.run(
        [sys.executable, "-m", "alpromp.cli", "session", "status", str(tmp_path / "sess")],
        capture_output=True,
        text=True,
        env={**os.environ, "MUJOCO_GL": "egl"},
    )
    assert cli.returncode != 0 and "not a registered learner" in cli.stderr
    assert not marker.exists()


def test_contexts_outside_the_task_region_are_refused(tmp_path):
    """Cm typed as m, or a pose far off the table, is refused with the region named;
    nothing is logged; --allow-outside (allow_outside=True) overrides."""
    with new_session(tmp_path, "fake") as s:
        n_events = len(s.events())
        times, poses = synthetic_demo(context_of(0))
        for call in (
            lambda: s.add(times=times, poses=poses, context=[60.0, 10.0, 0.3]),
            lambda: s.infeasible([0.6, 5.0, 0.0]),
            lambda: s.plan([100.0, 100.0, 0.0]),
        ):
            with pytest.raises(SessionError, match="outside the task region x"):
                call()
        assert len(s.events()) == n_events
        x1 = s.region["x"][1]
        s.infeasible([x1 + 0.01, 0.0, 0.0])  # within the stated tolerance
        s.infeasible([x1 + 0.5, 0.0, 0.0], allow_outside=True)
        assert len(s.events()) == n_events + 2


@pytest.mark.parametrize(
    "damage",
    [
        "UPDATE snapshot SET learner = CAST(X'7B2280FF22' AS TEXT)",  # not UTF-8
        "UPDATE snapshot SET learner = '{\"learner_class\": '",  # truncated JSON
        "UPDATE snapshot SET learner = '[1, 2]'",  # JSON, not a record
        "UPDATE snapshot SET n_events = 'many'",
    ],
)
def test_a_corrupt_snapshot_falls_back_to_replay(tmp_path, damage):
    """The snapshot is a cache; damage to it warns and replays, never blocks."""
    with new_session(tmp_path, "fake", snapshot_every=2) as s:
        add_demos(s, 3)
        s.snapshot()
        live = state(s.learner)
    run_sql(tmp_path / "sess" / "session.sqlite", damage)
    with pytest.warns(UserWarning, match="snapshot"), Session.open(tmp_path / "sess") as s:
        assert state(s.learner) == live
        s.status()


@pytest.mark.parametrize(
    ("change", "match"),
    [
        ({"region": {"x": [0.4, 0.8], "y": [-0.2, 0.2], "yaww": [0, 1]}}, "did you mean 'yaw'"),
        ({"seed": -1}, "seed"),
        ({"seed": "abc"}, "seed"),
        ({"object_height": float("nan")}, "object_height"),
        ({"straetgy": "random"}, "did you mean 'strategy'"),
    ],
)
def test_new_refuses_configurations_that_would_break_later_commands(tmp_path, change, match):
    """Such configurations are refused by `session new`, and nothing is created."""
    with pytest.raises(SessionError, match=match):
        Session.create(tmp_path / "s", {**CONFIG, **change})
    assert not (tmp_path / "s" / "session.sqlite").exists()


def test_the_same_demonstration_twice_is_refused(tmp_path):
    """Adding the same file again (a retry) does not count it twice, unless asked."""
    with new_session(tmp_path, "fake") as s:
        times, poses = synthetic_demo(context_of(0))
        first = s.add(times=times, poses=poses, context=context_of(0))
        n_events = s.n_events
        with pytest.raises(SessionError, match=f"identical to the one logged as event {first.event}"):
            s.add(times=times, poses=poses, context=context_of(0))
        assert s.n_events == n_events
        s.add(times=times, poses=poses, context=context_of(0), allow_duplicate=True)
        assert s.n_events == n_events + 1
        poses2 = poses.copy()
        poses2[3, 0] += 1e-9  # any difference is a new demonstration
        s.add(times=times, poses=poses2, context=context_of(0))


def test_a_second_writer_behind_a_deleted_lock_cannot_write_a_stale_view(tmp_path):
    """With session.lock deleted, a second writer gets in; the first writer's next
    write is refused by the database check, and status and export agree afterwards."""
    path = tmp_path / "sess"
    new_session(tmp_path, "fake", snapshot_every=1).close()
    first = Session.open(path)
    try:
        times, poses = synthetic_demo(context_of(0))
        first.add(times=times, poses=poses, context=context_of(0))
        (path / "session.lock").unlink()
        with Session.open(path) as second:
            times, poses = synthetic_demo(context_of(1))
            second.add(times=times, poses=poses, context=context_of(1))
        times, poses = synthetic_demo(context_of(2))
        with pytest.raises(SessionError, match="another command changed the session"):
            first.add(times=times, poses=poses, context=context_of(2))
    finally:
        first.close()
    with Session.open(path) as s:
        assert s.status()["n_demos"] == len(s.demonstrations()) == 2


def test_bit_rot_in_a_stored_demonstration_is_detected(tmp_path):
    """A z of 0.13 that became 2.4e307 in the stored poses is caught on opening and by
    `session verify`, which names the event; an intact session verifies clean."""
    from alpromp.store.database import array_to_blob, blob_to_array

    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 3)
        assert s.verify() == []
        target = s.events(kind="demonstration")[1].seq
    db = tmp_path / "sess" / "session.sqlite"
    con = sqlite3.connect(db)
    poses = blob_to_array(con.execute("SELECT poses FROM events WHERE seq = ?", (target,)).fetchone()[0])
    poses[5, 2] = 2.4e307
    con.execute("DROP TRIGGER events_append_only_update")  # bit rot does not ask the triggers
    con.execute("UPDATE events SET poses = ? WHERE seq = ?", (array_to_blob(poses), target))
    con.commit()
    con.close()
    with (
        pytest.raises(SessionError, match=f"event {target} .* damaged"),
        Session.open(tmp_path / "sess") as s,
    ):
        s.status()
    with Session.open(tmp_path / "sess", use_snapshot=False) as s:
        assert [seq for seq, _ in s.verify()] == [target]
    cli = subprocess.run(
        [sys.executable, "-m", "alpromp.cli", "session", "verify", str(tmp_path / "sess")],
        capture_output=True,
        text=True,
        env=_child_env(),
    )
    assert cli.returncode == 1 and f"event {target}: checksum mismatch" in cli.stderr


def test_a_failing_snapshot_on_close_does_not_fail_a_committed_add(tmp_path, monkeypatch):
    """On a full disk the snapshot written on close failed and `add` exited 1 although
    the demonstration was committed (so a retry duplicated it). Now it is a warning."""

    def disk_full(self):
        raise sqlite3.OperationalError("disk I/O error")

    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        times, poses = synthetic_demo(context_of(0))
        s.add(times=times, poses=poses, context=context_of(0))
        monkeypatch.setattr(Session, "_write_snapshot", disk_full)
        with pytest.warns(UserWarning, match="every event is saved"):
            s.close()
    monkeypatch.undo()
    with Session.open(tmp_path / "sess") as s:
        assert len(s.demonstrations()) == 1


def _folder_state(path: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(path.iterdir())}


@contextlib.contextmanager
def _unwritable(path: Path):
    """Make a folder and its files unwritable, for root too (the immutable attribute)."""
    items = [path, *path.iterdir()]
    if os.geteuid() != 0:
        modes = {p: p.stat().st_mode for p in items}
        for p in items:
            p.chmod(0o555 if p.is_dir() else 0o444)
        try:
            yield
        finally:
            for p, m in modes.items():
                p.chmod(m)
        return
    subprocess.run(["chattr", "+i", *map(str, items)], check=True)
    try:
        yield
    finally:
        subprocess.run(["chattr", "-i", *map(str, items)], check=True)


def test_read_only_commands_work_on_an_unwritable_folder_and_change_nothing(tmp_path):
    """Status, plan and export on a folder nobody may write; a change is refused."""
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 3)
        s.next()
        expected = s.status()
        plan = s.plan(context_of(5))
    path = tmp_path / "sess"
    before = _folder_state(path)
    with _unwritable(path):
        with pytest.raises((PermissionError, OSError)):
            (path / "probe").write_text("x")
        with pytest.raises(OSError):
            Session.open(path)  # a writer needs the lock file and the WAL files
        with Session.open(path, read_only=True) as r:
            assert r.read_only
            st = r.status()
            assert {k: st[k] for k in ("n_demos", "n_events", "pending")} == {
                k: expected[k] for k in ("n_demos", "n_events", "pending")
            }
            np.testing.assert_array_equal(r.plan(context_of(5)).poses, plan.poses)
            r.export("npz", tmp_path / "out.npz")
            assert r.verify() == []
            times, poses = synthetic_demo(context_of(4))
            with pytest.raises(SessionError, match="read-only"):
                r.add(times=times, poses=poses, context=context_of(4))
            with pytest.raises(SessionError, match="read-only"):
                r.next()
    assert len(F.read_npz(tmp_path / "out.npz")) == 3
    assert _folder_state(path) == before


def test_read_only_access_while_another_command_holds_the_session(tmp_path):
    """Status and export are not refused while a writer has the session open; they
    see every committed event, and closing them leaves the writer's lock in place."""
    path = tmp_path / "sess"
    writer = new_session(tmp_path, "real")
    try:
        times, poses = synthetic_demo(context_of(0))
        writer.add(times=times, poses=poses, context=context_of(0))
        with Session.open(path, read_only=True) as r:
            assert r.status()["n_demos"] == 1
        times, poses = synthetic_demo(context_of(1))
        writer.add(times=times, poses=poses, context=context_of(1))
        with Session.open(path, read_only=True) as r:
            assert r.status()["n_demos"] == 2 and len(r.demonstrations()) == 2
        with pytest.raises(SessionLockedError):
            Session.open(path)
        proc = subprocess.run(
            [sys.executable, "-m", "alpromp.cli", "session", "status", str(path), "--json"],
            capture_output=True,
            text=True,
            env=_child_env(),
        )
        assert proc.returncode == 0, proc.stderr
        assert json.loads(proc.stdout)["n_demos"] == 2
    finally:
        writer.close()


def test_snapshots_store_arrays_by_content_and_are_written_only_when_the_learner_changed(tmp_path):
    """The snapshot is a JSON skeleton whose arrays are ``.npy`` records keyed by their
    digest (not JSON text), exactly the ones it refers to; a proposal or a read-only command
    writes nothing; a demonstration rewrites only the arrays that changed (not the ProMPs it
    did not join); it restores the learner that a full replay builds."""
    path = tmp_path / "sess"
    with new_session(tmp_path, "real", snapshot_every=0) as s:
        add_demos(s, 6)
        n_promps = len(s.learner.library_.promps_)
    assert n_promps >= 2

    def snapshot_rows():
        con = sqlite3.connect(path / "session.sqlite")
        row = con.execute("SELECT n_events, learner, created_at FROM snapshot").fetchone()
        arrays = {d: (rowid, data) for rowid, d, data in con.execute("SELECT rowid, * FROM snapshot_arrays")}
        con.close()
        return row, arrays

    (n_events, skeleton, created), arrays = snapshot_rows()
    assert n_events == 6 and isinstance(skeleton, str)
    assert references(json.loads(skeleton)) == set(arrays)
    assert all(data.startswith(b"\x93NUMPY") for _, data in arrays.values())
    assert sum(len(data) for _, data in arrays.values()) > 20 * len(skeleton)  # the bulk is binary
    with Session.open(path) as s:
        s.next()
        s.next(batch_size=2)
    with Session.open(path, read_only=True) as s:
        s.status()
        s.plan(context_of(7))
    assert snapshot_rows() == ((n_events, skeleton, created), arrays)
    with Session.open(path) as s, Session.open(path, read_only=True, use_snapshot=False) as full:
        assert s.n_events == 8
        assert state(s.learner) == state(full.learner)
        before = [p.cov_.copy() for p in s.learner.library_.promps_]
        times, poses = synthetic_demo(context_of(5))
        took = s.add(times=times * 1.01, poses=poses, context=context_of(5)).promp_index
        unchanged = [j for j, p in enumerate(s.learner.library_.promps_[: len(before)]) if j != took]
    (n_events, skeleton, _), after = snapshot_rows()
    assert n_events == 9 and references(json.loads(skeleton)) == set(after)
    kept = {d for d in after if d in arrays and after[d] == arrays[d]}  # same row: not rewritten
    for j in unchanged:
        assert array_digest(before[j]) in kept
    assert set(arrays) - set(after)  # what the new snapshot no longer refers to is deleted
    with (
        Session.open(path, read_only=True) as s,
        Session.open(path, read_only=True, use_snapshot=False) as full,
    ):
        assert state(s.learner) == state(full.learner)


def test_a_session_with_the_interim_one_blob_snapshot_replays_and_is_upgraded(tmp_path):
    """A session whose snapshot is one ``.npz`` BLOB (and which has no ``snapshot_arrays``
    table), as the previous version wrote it: read-only commands replay the log quietly, and
    the first command that writes stores a snapshot of the current kind."""
    with new_session(tmp_path, "real") as s:
        add_demos(s, 3)
        live = state(s.learner)
    db = tmp_path / "sess" / "session.sqlite"
    run_sql(db, "DROP TABLE snapshot_arrays", "UPDATE snapshot SET learner = X'504B0304'")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning: an old format is not damage
        with Session.open(tmp_path / "sess", read_only=True) as s:
            assert s.status()["n_demos"] == 3 and state(s.learner) == live
        with Session.open(tmp_path / "sess") as s:
            times, poses = synthetic_demo(context_of(3))
            s.add(times=times, poses=poses, context=context_of(3))
            live = state(s.learner)
    con = sqlite3.connect(db)
    skeleton = con.execute("SELECT learner FROM snapshot").fetchone()[0]
    assert isinstance(skeleton, str) and con.execute("SELECT COUNT(*) FROM snapshot_arrays").fetchone()[0]
    con.close()
    with Session.open(tmp_path / "sess", read_only=True) as s:
        assert s._load_snapshot()[1] == 4 and state(s.learner) == live


def test_a_reader_sees_one_snapshot_while_a_writer_replaces_it(tmp_path):
    """A snapshot's skeleton and its arrays are read in one transaction: a writer that replaces
    the snapshot (deleting arrays the old one referred to) in between changes neither."""
    with new_session(tmp_path, "real", snapshot_every=0) as s:
        add_demos(s, 3)
    with Session.open(tmp_path / "sess", read_only=True) as reader, reader._reading() as conn:
        skeleton = conn.execute("SELECT learner FROM snapshot").fetchone()[0]
        with Session.open(tmp_path / "sess") as writer:
            times, poses = synthetic_demo(context_of(3))
            writer.add(times=times, poses=poses, context=context_of(3))
        stored = dict(conn.execute("SELECT digest, data FROM snapshot_arrays"))
    assert references(json.loads(skeleton)) <= set(stored)
    with Session.open(tmp_path / "sess", read_only=True) as s:
        assert references(json.loads(s.conn.execute("SELECT learner FROM snapshot").fetchone()[0])) - set(
            stored
        )  # the writer's new snapshot did change the arrays, after the reader's transaction


@pytest.mark.parametrize("damage", ["flip", "delete"])
def test_a_damaged_or_missing_snapshot_array_falls_back_to_replay(tmp_path, damage):
    """Every array's digest is checked when the snapshot is read: damage warns and replays."""
    with new_session(tmp_path, "real") as s:
        add_demos(s, 3)
        live = state(s.learner)
    db = tmp_path / "sess" / "session.sqlite"
    con = sqlite3.connect(db)
    rowid, data = con.execute("SELECT rowid, data FROM snapshot_arrays ORDER BY length(data) DESC").fetchone()
    if damage == "flip":
        flipped = bytearray(data)
        flipped[-3] ^= 0x01
        con.execute("UPDATE snapshot_arrays SET data = ? WHERE rowid = ?", (bytes(flipped), rowid))
    else:
        con.execute("DELETE FROM snapshot_arrays WHERE rowid = ?", (rowid,))
    con.commit()
    con.close()
    warns = pytest.warns(UserWarning, match="snapshot is unreadable.*(damaged|missing)")
    with warns, Session.open(tmp_path / "sess", read_only=True) as s:
        assert state(s.learner) == live


def test_the_teaching_commands_import_no_scipy(tmp_path):
    """``session add`` and ``session next`` in a fresh process update and query the
    learner without importing SciPy (0.13 s of start-up); the learner they leave equals a full
    replay's. (In the object frame, as ``examples/task.yaml``: the paper's base-frame method refits
    its grasp mixture with scikit-learn on every demonstration.)"""
    path = tmp_path / "sess"
    hyper = {"grid_step": 0.1, "n_yaw": 4, "frame": "object", "plan_selection": "weighted_mahalanobis"}
    with new_session(tmp_path, "real", hyper=hyper) as s:
        add_demos(s, 4)
    demo = F.write_csv(tmp_path / "demo.csv", F.Demonstration(*synthetic_demo(context_of(4)), context_of(4)))
    code = (
        "import sys; from alpromp.cli import main\n"
        "for args in (['add', sys.argv[1], sys.argv[2]], ['next', sys.argv[1], '--no-png']):\n"
        "    main(['session', *args], standalone_mode=False)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] == 'scipy'))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code, str(path), str(demo)], capture_output=True, text=True, env=_child_env()
    )
    assert out.returncode == 0, out.stderr
    assert "added demonstration 5" in out.stdout
    assert out.stdout.strip().splitlines()[-1] == "[]"
    with Session.open(path) as s, Session.open(path, read_only=True, use_snapshot=False) as full:
        assert s.count("demonstration") == 5 and s.count("proposal") == 1
        assert state(s.learner) == state(full.learner)


def _status_without_time(s: Session) -> dict:
    st = s.status()
    assert st.pop("path") == str(s.path)
    return st


def test_status_comes_from_the_snapshot_while_the_learner_is_unchanged(tmp_path):
    """The snapshot keeps the learner's status, so `status` need not load the learner
    (nor import its modules) until a demonstration or an infeasible label changes it; what it
    reports equals a full replay's status at every step, and a snapshot that is behind the log
    is not used for it."""
    path = tmp_path / "sess"
    with new_session(tmp_path, "real") as s:
        add_demos(s, 3)
    db = path / "session.sqlite"
    con = sqlite3.connect(db)
    behind = con.execute("SELECT n_events, learner, last_checksum, digest FROM snapshot").fetchone()
    behind_arrays = con.execute("SELECT digest, data FROM snapshot_arrays").fetchall()
    con.close()

    def check(cached: bool) -> None:
        with (
            Session.open(path, read_only=True) as s,
            Session.open(path, use_snapshot=False, read_only=True) as full,
        ):
            assert _status_without_time(s) == _status_without_time(full)
            assert (s._learner is None) == cached  # the learner was loaded only without a usable status

    check(cached=True)
    with Session.open(path) as s:
        s.next(batch_size=2)  # proposals do not change the learner
    check(cached=True)
    with Session.open(path) as s:
        s.infeasible(s.pending()[0])
        times, poses = synthetic_demo(context_of(4))
        s.add(times=times, poses=poses, context=context_of(4))
    check(cached=True)
    con = sqlite3.connect(db)  # the snapshot of 3 demonstrations back in place: behind the log
    con.execute("UPDATE snapshot SET n_events = ?, learner = ?, last_checksum = ?, digest = ?", behind)
    con.executemany("INSERT OR IGNORE INTO snapshot_arrays VALUES (?, ?)", behind_arrays)
    con.commit()
    con.close()
    check(cached=False)
    with Session.open(path, read_only=True) as s:
        assert s.status()["n_demos"] == 4 and s.status()["n_infeasible"] == 1
    with Session.open(path) as s:
        s.snapshot()  # current again
    code = (
        "import sys; from alpromp.store import Session\n"
        f"with Session.open({str(path)!r}, read_only=True) as s: n = s.status()['n_demos']\n"
        "heavy = ('alpromp.learner', 'alpromp.acquisition', 'scipy.linalg')\n"
        "print(n, [m for m in heavy if m in sys.modules])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=_child_env())
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "4 []"


def test_a_plan_beyond_the_motion_limits_is_refused(tmp_path, monkeypatch):
    """A plan is checked before anything can write it (the CLI and the page write what
    ``Session.plan`` returns): one timed 15 times too fast would move at 6 m/s."""
    from alpromp.learner import ActiveLearner

    with new_session(tmp_path, "real") as s:
        ctx = context_of(0)
        s.add(times=synthetic_demo(ctx)[0], poses=synthetic_demo(ctx)[1], context=ctx)
        plan = s.plan(ctx)
        assert plan.times[-1] == pytest.approx(2.0, rel=0.01)
        fast = ActiveLearner.plan

        def too_fast(self, context, **kwargs):
            p = fast(self, context, **kwargs)
            return replace(p, times=p.times / 15.0)

        monkeypatch.setattr(ActiveLearner, "plan", too_fast)
        with pytest.raises(SessionError, match="plan.*faster than 5 m/s.*the plan is refused"):
            s.plan(ctx)


def test_add_reads_a_fifo_without_waiting_or_taking_the_session(tmp_path):
    """A FIFO given as the demonstration file hung ``session add`` forever, with the session's
    lock held: it is refused at once, and the session stays free."""
    from test_cli_session import alpromp

    new_session(tmp_path, "real").close()
    fifo = tmp_path / "demo.csv"
    os.mkfifo(fifo)
    proc = alpromp("session", "add", tmp_path / "sess", fifo, "--context", "0.5,0,0", check=False)
    assert proc.returncode == 1 and f"{fifo}: not a regular file" in proc.stderr, proc.stderr
    with Session.open(tmp_path / "sess") as s:
        assert s.n_events == 0


def test_a_configuration_whose_aliases_explode_is_refused(tmp_path):
    """Nine levels of YAML aliases, each repeating the last nine times, made a 500-byte
    configuration expand to 387 million strings: ``session new`` ran out of memory. Aliases that
    expand modestly still work."""
    from alpromp.store import load_config

    levels = ['  - &l0 ["lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol", "lol"]']
    levels += [f"  - &l{k} [{', '.join([f'*l{k - 1}'] * 9)}]" for k in range(1, 9)]
    bomb = tmp_path / "bomb.yaml"
    bomb.write_text("name: x\ndescription:\n" + "\n".join(levels) + "\n")
    assert bomb.stat().st_size < 1000
    with pytest.raises(SessionError, match="bomb.yaml: the configuration expands to more than 100000"):
        load_config(bomb)
    recursive = tmp_path / "recursive.yaml"
    recursive.write_text("description: &d [a, *d]\n")
    with pytest.raises(SessionError, match="expands to more than"):
        load_config(recursive)
    modest = tmp_path / "modest.yaml"
    modest.write_text("region: &r {x: [0.3, 0.6], y: [-0.2, 0.2]}\ndescription: [*r, *r]\n")
    assert load_config(modest)["description"][1]["x"] == [0.3, 0.6]


def test_a_proposal_is_answered_by_a_measured_pose_near_it(tmp_path):
    """A proposal counted as answered only by a context equal within 1e-6, with no yaw wrap: a
    teacher who measured where the object really stood never cleared any. Now the nearest open
    proposal within the answer tolerance (2 cm, 0.05 rad by default, yaw modulo 2 pi) is."""
    with new_session(tmp_path, "fake") as s:
        # the log alone decides what is pending: proposals and labels written directly
        def propose(*contexts):
            s._append("proposal", data={"batch_size": len(contexts), "contexts": [list(c) for c in contexts]})

        def label(context):
            s._append("infeasible", context=np.array(context, dtype=float))

        propose([0.50, 0.00, 1.00], [0.55, 0.00, -math.pi])
        label([0.512, 0.008, 1.03])  # measured 1.4 cm and 0.03 rad away: answers the first
        np.testing.assert_array_equal(s.pending(), [[0.55, 0.0, -math.pi]])
        label([0.55, 0.0, math.pi - 0.01])  # +pi is -pi
        assert s.pending().shape == (0, 3)
        propose([0.40, 0.10, 0.0], [0.415, 0.10, 0.0])  # neighbours 1.5 cm apart
        label([0.412, 0.10, 0.0])  # nearer the second: only that one is answered
        np.testing.assert_array_equal(s.pending(), [[0.40, 0.10, 0.0]])
        propose([0.40, 0.10, 0.0])  # the same proposal again, as `next` twice gives
        label([0.43, 0.10, 0.0])  # 3 cm away: answers nothing
        assert len(s.pending()) == 2
        label([0.40, 0.10, 0.0])  # answers the proposal and its repeat
        assert s.pending().shape == (0, 3)


def test_the_answer_tolerance_is_a_checked_session_option(tmp_path):
    with new_session(tmp_path, "fake", answer_tolerance=[0.0, 0.0]) as s:
        s._append("proposal", data={"batch_size": 1, "contexts": [[0.5, 0.0, 0.2]]})
        s._append("infeasible", context=np.array([0.5, 0.001, 0.2]))
        assert len(s.pending()) == 1  # only the same pose answers now
        s._append("infeasible", context=np.array([0.5, 0.0, 0.2]))
        assert len(s.pending()) == 0
    for bad in ([0.02], [-0.01, 0.05], "0.02,0.05", [0.02, float("nan")]):
        with pytest.raises(SessionError, match="answer_tolerance must be"):
            new_session(tmp_path, "fake", name="bad", answer_tolerance=bad)


def test_printed_contexts_read_back_to_the_same_pose_and_pi_is_accepted(tmp_path):
    """``next`` printed ``--context ...,-3.14159265359``, which reads back as +pi."""
    from alpromp.context import exact_context
    from alpromp.formats import parse_context

    for c in ([0.55, -0.1, -math.pi], [0.1 + 0.2, 1 / 3, math.pi - 1e-15]):
        np.testing.assert_array_equal(parse_context(exact_context(c)), c)
    np.testing.assert_array_equal(parse_context("0.5, 0, -pi"), [0.5, 0.0, -math.pi])
    np.testing.assert_array_equal(parse_context("0.5 0 pi/2"), [0.5, 0.0, math.pi / 2])
    with pytest.raises(ValueError, match="cannot parse context"):
        parse_context("pi, 0, 0")  # an angle is a yaw, not a position


def test_a_configuration_without_frame_gets_the_default_learner(tmp_path):
    """A configuration that left out ``frame`` silently got the paper's base-frame learner (the
    rule for sessions from before ``frame`` existed): a new session writes every default out."""
    from alpromp.context import TaskRegion
    from alpromp.learner import ActiveLearner

    region = {"x": [0.35, 0.8], "y": [-0.25, 0.25]}
    with Session.create(tmp_path / "s", {"region": region}) as s:
        stored = s.config["learner_params"]
        expected = ActiveLearner(TaskRegion(x=(0.35, 0.8), y=(-0.25, 0.25))).get_params()
        assert stored["frame"] == "object" == s.learner.frame
        assert stored.keys() == expected.keys()
        assert {k: stored[k] for k in ("plan_selection", "likelihood", "grasp_source")} == {
            k: expected[k] for k in ("plan_selection", "likelihood", "grasp_source")
        }


# --------------------------------------------------------------------------------------------
# retraction (undo) and the schema migration it needed
# --------------------------------------------------------------------------------------------


def test_retract_rebuilds_the_learner_from_the_remaining_events(tmp_path, kind):
    contexts = [context_of(i) for i in range(4)]
    with new_session(tmp_path, kind, snapshot_every=2) as s:
        s.next(1)  # event 1
        for c in contexts:  # events 2-5
            s.add(times=synthetic_demo(c)[0], poses=synthetic_demo(c)[1], context=c)
        bad = s.infeasible([0.5, 0.1, 0.2])  # event 6
        s.next(1)  # event 7: proposed while event 3 was there
        answered = s.next(1)[0]  # event 8
        times, poses = synthetic_demo(answered)
        answer = s.add(times=times, poses=poses, context=answered).event  # event 9
        assert not np.any(np.all(np.isclose(s.pending(), answered), axis=1))
        before = len(s.pending())
        assert s.retract(3) == 10
        assert s.retract(bad) == 11
        assert s.retract(answer) == 12  # proposal 8 is open again
        assert s.n_events == 12 and s.count("demonstration") == 3 and s.count("infeasible") == 0
        assert len(s.pending()) > before
        np.testing.assert_allclose(s.pending()[-1], answered)
        kept = [("propose", 1), *[("demo", c) for i, c in enumerate(contexts) if i != 1]]
        expected = state(direct_learner(s, [*kept, ("propose", 1), ("propose", 1)]))
        assert state(s.learner) == expected
        assert s.status()["n_demos"] == 3 and s.status()["n_retracted"] == 3
        assert [d.metadata["alpromp_event"] for d in s.demonstrations()] == [2, 4, 5]
        assert s.infeasible_contexts().shape == (0, 3)
        # nothing was deleted: the retracted events are still in the (intact) log
        assert [e.seq for e in s.events(kind="retraction")] == [10, 11, 12]
        assert s.verify() == []
        for event, message in [
            (1, "event 1 is a proposal"),
            (10, "event 10 is a retraction"),
            (3, r"event 3 was already retracted \(by event 10\)"),
            (99, "there is no event 99: the log holds events 1 to 12"),
        ]:
            with pytest.raises(SessionError, match=message):
                s.retract(event)
        with pytest.raises(ValueError, match="sequence number"):
            s.retract("3")
        assert s.n_events == 12
        # a demonstration retracted may be added again (it is no duplicate of a live one)
        c = contexts[1]
        s.add(times=synthetic_demo(c)[0], poses=synthetic_demo(c)[1], context=c)
        assert s.count("demonstration") == 4
    # the snapshot (written every 2 events and on close) and a replay from scratch agree, and
    # replaying proposals made before a retraction raises no mismatch warning
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReplayWarning)
        with Session.open(tmp_path / "sess") as s:
            from_snapshot = state(s.learner)
            assert from_snapshot == state(s.rebuild(use_snapshot=False))


def test_retraction_bypasses_a_snapshot_that_includes_the_event(tmp_path):
    with new_session(tmp_path, "fake", snapshot_every=0) as s:
        add_demos(s, 3)
        s.snapshot()  # includes event 2
        assert s.retract(2) == 4
        retracted = state(s.learner)
    with Session.open(tmp_path / "sess") as s:
        assert state(s.learner) == retracted
        assert len(s.learner.contexts_) == 2
    db = tmp_path / "sess" / "session.sqlite"
    with sqlite3.connect(db) as con:  # the snapshot written on close is after the retraction
        assert con.execute("SELECT n_events FROM snapshot").fetchone()[0] == 4
    with Session.open(tmp_path / "sess", read_only=True) as s:
        assert s.status()["n_demos"] == 2


def _downgrade_to_schema_1(db: Path) -> None:
    """Rewrite a session database as alpromp wrote it before retractions (schema 1)."""
    con = sqlite3.connect(db, isolation_level=None)
    con.execute("BEGIN")
    con.execute(
        "CREATE TABLE events_old (seq INTEGER PRIMARY KEY AUTOINCREMENT, kind TEXT NOT NULL "
        "CHECK (kind IN ('proposal', 'demonstration', 'infeasible')), created_at TEXT NOT NULL, "
        "context TEXT, data TEXT NOT NULL, times BLOB, poses BLOB)"
    )
    con.execute("INSERT INTO events_old SELECT * FROM events")
    con.execute("DROP TABLE events")
    con.execute("ALTER TABLE events_old RENAME TO events")
    for op in ("UPDATE", "DELETE"):
        con.execute(
            f"CREATE TRIGGER events_append_only_{op.lower()} BEFORE {op} ON events "
            "BEGIN SELECT RAISE(ABORT, 'the event log is append-only'); END"
        )
    con.execute("UPDATE config SET value = '1' WHERE key = 'schema_version'")
    con.execute("PRAGMA user_version=1")
    con.execute("COMMIT")
    con.close()


def test_a_schema_1_session_is_migrated_to_take_retractions(tmp_path):
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 3)
        s.next(1)
        live = state(s.learner)
    db = tmp_path / "sess" / "session.sqlite"
    _downgrade_to_schema_1(db)
    with sqlite3.connect(db) as con, pytest.raises(sqlite3.IntegrityError, match="CHECK"):
        con.execute("INSERT INTO events (kind, created_at, data) VALUES ('retraction', 'now', '{}')")
    with Session.open(tmp_path / "sess", read_only=True) as s:  # read as it is, not migrated
        assert s.status()["n_demos"] == 3 and state(s.learner) == live
    assert sqlite3.connect(db).execute("PRAGMA user_version").fetchone()[0] == 1
    with Session.open(tmp_path / "sess") as s:
        assert s.config["schema_version"] == SCHEMA_VERSION
        assert s.verify() == [] and s.n_events == 4
        assert state(s.learner) == live
        s.retract(2)
        assert s.status()["n_demos"] == 2
    con = sqlite3.connect(db)
    assert con.execute("PRAGMA user_version").fetchone()[0] == SCHEMA_VERSION
    assert con.execute("SELECT seq FROM sqlite_sequence WHERE name = 'events'").fetchone()[0] == 5
    with pytest.raises(sqlite3.IntegrityError, match="append-only"):
        con.execute("DELETE FROM events WHERE seq = 1")
    con.close()


def test_migration_keeps_the_record_of_deleted_events(tmp_path):
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 3)
    db = tmp_path / "sess" / "session.sqlite"
    _downgrade_to_schema_1(db)
    run_sql(db, "DROP TRIGGER events_append_only_delete", "DELETE FROM events WHERE seq = 3")
    with Session.open(tmp_path / "sess") as s:
        assert s.verify() == [(3, "missing (deleted from the log)")]


def test_a_grasp_far_from_the_object_is_refused_unless_forced_and_logged(tmp_path):
    """The grasp (last pose) 50 cm from the object of its context is refused with
    what looks wrong; ``force=True`` adds it, its metadata records why; replay keeps it."""
    ctx = np.array([0.5, -0.2, 0.2])
    times, far = synthetic_demo([0.5, 0.3, 0.2])
    with new_session(tmp_path, "real") as s:
        assert s.grasp_distance == pytest.approx(0.25)
        with pytest.raises(DemoFormatError, match=r"0\.500 m from the object at x=0\.5000.*0\.250 m allowed"):
            s.add(times=times, poses=far, context=ctx)
        assert s.count("demonstration") == 0
        rec = s.add(times=times, poses=far, context=ctx, force=True)
        assert "0.500 m from the object" in rec.forced and "--force" not in rec.forced
        s.add(times=times, poses=synthetic_demo(ctx)[1], context=ctx)
        expected = state(s.learner)
    with Session.open(tmp_path / "sess") as s:
        meta = s.demonstrations()[0].metadata
        assert meta["forced"] is True and "0.500 m from the object" in meta["forced_reason"]
        assert "forced" not in s.demonstrations()[1].metadata
        assert state(s.learner) == expected  # the forced demonstration replays
    # the config option changes the limit; a footprint widens the default
    with new_session(tmp_path, "fake", name="wide", grasp_distance=0.6) as s:
        s.add(times=times, poses=far, context=ctx)
    with new_session(tmp_path, "fake", name="box", footprint=[-0.3, 0.3, -0.4, 0.4]) as s:
        assert s.grasp_distance == pytest.approx(0.6)
    for bad in (0, -0.1, "far", [0.3], float("nan")):
        with pytest.raises(SessionError, match="grasp_distance must be"):
            new_session(tmp_path, "fake", name="bad", grasp_distance=bad)


# --------------------------------------------------------------------------------------------
# Practice trials
# --------------------------------------------------------------------------------------------

PRACTICE_CHILD = textwrap.dedent(
    """
    import sys
    import numpy as np
    from alpromp.store import Session
    from test_store import context_of
    s = Session.open(sys.argv[1])
    for i in range(5):
        print("ACK", s.practice(context_of(10 + i), i % 2 == 0).event, flush=True)
    np.save(sys.argv[2], s.learner.success_probability(s.learner.grid_))
    print("READY", flush=True)
    sys.stdin.readline()  # killed here, the session open: no snapshot on close
    """
)


def test_practice_trials_survive_kill9_with_the_same_success_map(tmp_path):
    """A session whose process is killed (SIGKILL) after practice trials is reopened
    with the same success map, bit for bit, from its snapshot and from its log alone."""
    with new_session(tmp_path, "real", snapshot_every=3) as s:
        add_demos(s, 2)
    path, saved = tmp_path / "sess", tmp_path / "map.npy"
    child, watchdog = _watched_child(PRACTICE_CHILD, path, saved)
    lines = []
    while (line := child.stdout.readline()) and not line.startswith("READY"):
        lines.append(line)
    child.send_signal(signal.SIGKILL)
    child.communicate()
    watchdog.cancel()
    assert [ln.split()[1] for ln in lines] == ["3", "4", "5", "6", "7"]
    before = np.load(saved)
    with Session.open(path) as s:  # the snapshot (written at event 5) and the events after it
        assert s.count("practice") == 5 and len(s.learner.outcomes_) == 5
        np.testing.assert_array_equal(s.learner.success_probability(s.learner.grid_), before)
        replayed = s.rebuild(use_snapshot=False)
        np.testing.assert_array_equal(replayed.success_probability(replayed.grid_), before)


def test_practice_replays_from_the_log_answers_no_proposal_and_can_be_retracted(tmp_path):
    """Replay of the log (no snapshot) equals the live learner; a practice trial is no label
    (the proposal it was made at stays pending, no demonstration is counted); a retraction
    removes its effect."""
    with new_session(tmp_path, "real", snapshot_every=0) as s:
        add_demos(s, 2)
        with pytest.raises(SessionError, match="outside the task region"):
            s.practice([2.0, 0.0, 0.0], True)
        with pytest.raises(ValueError, match="success must be True or False"):
            s.practice(context_of(3), "yes")
        proposed = s.next(1)[0]
        grid = s.learner.grid_
        without = s.learner.success_probability(grid)
        rec = s.practice(proposed, False)
        assert rec.event == 4 and not rec.success and rec.plan.passed
        assert rec.p_success < rec.plan.p_success  # a failure there lowers the chance
        np.testing.assert_allclose(s.pending(), [proposed])  # still to be demonstrated
        assert s.count("demonstration") == 2 and s.status()["n_demos"] == 2
        assert s.status()["n_practice"] == 1
        s.practice(context_of(4), True)
        live = state(s.learner)
        with_practice = s.learner.success_probability(grid)
        (event,) = s.events(after=3, until=4)
        assert event.kind == "practice" and event.data["success"] is False
        np.testing.assert_array_equal(event.poses, rec.plan.poses)  # the executed plan is logged
    with warnings.catch_warnings():
        warnings.simplefilter("error", ReplayWarning)
        with Session.open(tmp_path / "sess", use_snapshot=False) as s:
            assert state(s.learner) == live
            np.testing.assert_array_equal(s.learner.success_probability(grid), with_practice)
            s.retract(4)
            s.retract(5)
            np.testing.assert_array_equal(s.learner.success_probability(grid), without)
            assert s.status()["n_practice"] == 0 and s.learner.outcomes_ == []
            with pytest.raises(SessionError, match="already retracted"):
                s.retract(4)


def test_a_learner_without_add_outcome_records_no_practice(tmp_path):
    with new_session(tmp_path, "fake") as s:
        add_demos(s, 1)
        with pytest.raises(SessionError, match="records no practice trials"):
            s.practice(context_of(1), True)
        assert s.n_events == 1


def test_a_schema_2_session_is_migrated_to_take_practice_trials(tmp_path):
    with new_session(tmp_path, "real") as s:
        add_demos(s, 2)
    db = tmp_path / "sess" / "session.sqlite"
    _downgrade_to_schema_1(db)  # schema 1 -> 3 goes through 2
    with Session.open(tmp_path / "sess") as s:
        assert s.config["schema_version"] == SCHEMA_VERSION == 3
        s.practice(context_of(3), True)
        assert s.verify() == [] and s.count("practice") == 1
