"""``alpromp session serve``: the teacher's web page.

API-level tests drive the app with Starlette's TestClient; one test drives the real page in
headless Chromium (Debian's package, via Playwright) through a small session with the simulated
teacher's demonstration files and compares the session's log with the same steps done with the
CLI.
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import re
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from click.testing import CliRunner
from starlette.testclient import TestClient

from alpromp import display
from alpromp import formats as F
from alpromp import serve as S
from alpromp.cli import session as C
from alpromp.cli.session import group
from alpromp.plotting import footprint_polygon
from alpromp.sim import Teacher
from alpromp.sim.tasks.drill import DRILL_FOOTPRINT
from alpromp.store import Session, SessionError, learner_kwargs_from_config, load_config

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "task.yaml"
CHROMIUM = os.environ.get("ALPROMP_CHROMIUM", "/usr/bin/chromium")  # Debian's; `make test` installs it
ORANGE = np.array([1.0, 0.647, 0.0])  # the proposal's star
ACTION = {"X-Alpromp-Request": "1"}


# --------------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------------


def small_config() -> dict:
    """examples/task.yaml on a coarse grid (fast), footprint and all."""
    cfg = load_config(EXAMPLE)
    cfg["hyper"] = {**cfg["hyper"], "grid_step": 0.1, "n_yaw": 4, "grasp_params": {"max_components": 2}}
    return cfg


def new_session(path: Path) -> Path:
    Session.create(path, small_config()).close()
    return path


def page_worded(message: str, form: str | None) -> str:
    """A CLI error as the page words it: each refusal's flag (``--allow-outside``,
    ``--allow-duplicate``, ``--force``, ``--context``) named by ``form``'s control instead."""
    page = S._hints(form)
    for kind, hint in C._HINTS.items():
        message = message.replace(hint, page[kind])
    return message


def client_for(session: Path, **kwargs) -> TestClient:
    return TestClient(S.create_app(session, **kwargs), base_url="http://127.0.0.1:8000")


def demo_file(path: Path, context) -> Path:
    """The simulated teacher's demonstration of ``context``, as a CSV file (context inside)."""
    return F.write_csv(path, Teacher(seed=0).demonstrate(np.asarray(context, dtype=float)))


def bad_copy(good: Path, bad: Path) -> Path:
    """``good`` with a non-finite value in its fourth data row."""
    lines = good.read_text().splitlines()
    header_at = next(k for k, ln in enumerate(lines) if ln.startswith("t,"))
    lines[header_at + 4] = lines[header_at + 4].replace(",", ",nan,", 1).rsplit(",", 1)[0]
    bad.write_text("\n".join(lines) + "\n")
    return bad


def cli(*args: str, ok: bool = True):
    """``alpromp session ARGS`` in this process (the CLI's own code, via click's runner)."""
    res = CliRunner().invoke(group, [str(a) for a in args])
    if ok and res.exit_code != 0:
        raise AssertionError(f"session {' '.join(map(str, args))}: {res.output}")
    return res


def cli_error(*args: str) -> str:
    """The message ``alpromp session ARGS`` fails with (after its ``Error:``)."""
    res = cli(*args, ok=False)
    assert res.exit_code == 1, res.output
    (line,) = [ln for ln in res.stderr.splitlines() if ln.startswith("Error: ")]
    return line[len("Error: ") :]


def n_events(session: Path) -> int:
    with Session.open(session, read_only=True) as s:
        return s.n_events


def orange_pixels(png: bytes) -> int:
    image = plt.imread(io.BytesIO(png), format="png")[..., :3]
    return int(np.all(np.abs(image - ORANGE) < 0.1, axis=-1).sum())


def log_of(session: Path) -> list[tuple]:
    """The event log as (kind, context, proposed contexts, source, result)."""
    with Session.open(session, read_only=True) as s:
        return [
            (
                e.kind,
                None if e.context is None else np.asarray(e.context),
                np.asarray(e.data.get("contexts", []), dtype=float),
                e.data.get("source"),
                e.data.get("result"),
            )
            for e in s.events()
        ]


def assert_same_log(a: list[tuple], b: list[tuple]) -> None:
    assert [e[0] for e in a] == [e[0] for e in b]
    for ea, eb in zip(a, b, strict=True):
        if ea[1] is None or eb[1] is None:
            assert ea[1] is None and eb[1] is None
        else:
            np.testing.assert_allclose(ea[1], eb[1], rtol=0, atol=1e-12)
        np.testing.assert_allclose(ea[2], eb[2], rtol=0, atol=1e-12)
        assert ea[3] == eb[3]  # the uploaded file's name, as `session add NAME` records it
        if ea[4] is not None or eb[4] is not None:
            assert ea[4]["promp_index"] == eb[4]["promp_index"] and ea[4]["is_new"] == eb[4]["is_new"]
            assert ea[4]["distance"] == pytest.approx(eb[4]["distance"], rel=1e-9)


@pytest.fixture
def session(tmp_path) -> Path:
    return new_session(tmp_path / "sess")


@pytest.fixture
def client(session) -> TestClient:
    with client_for(session) as c:
        yield c


# --------------------------------------------------------------------------------------------
# the picture: the object's footprint with its yaw
# --------------------------------------------------------------------------------------------


def test_example_task_footprint_is_the_simulated_drill():
    _, options = learner_kwargs_from_config(load_config(EXAMPLE))
    assert options["footprint"] == list(DRILL_FOOTPRINT)


@pytest.mark.parametrize("bad", ["big", [0, 1, 0], [1, 0, 0, 1], [0, 1, 0, "nan"], [0, 1, 0, "x"]])
def test_a_malformed_footprint_is_a_config_error(bad):
    cfg = {**small_config(), "footprint": bad}
    with pytest.raises(SessionError, match="footprint"):
        learner_kwargs_from_config(cfg)


def test_footprint_polygon_turns_with_yaw():
    # yaw pi/2: the object's +x (its head) points along the base's +y
    box = footprint_polygon([0.6, 0.1, math.pi / 2], (-0.05, 0.2, -0.04, 0.04))
    np.testing.assert_allclose(box[1], [0.6 + 0.04, 0.1 + 0.2], atol=1e-12)  # (x_max, y_min)
    np.testing.assert_allclose(box.mean(axis=0), [0.6, 0.1 + 0.075], atol=1e-12)


def test_map_shows_the_pending_proposal_only(client, session, tmp_path):
    before = client.get("/map.png")
    assert before.status_code == 200 and before.content[:8] == b"\x89PNG\r\n\x1a\n"
    assert orange_pixels(before.content) == 0
    (ctx,) = client.post("/api/next", data={"batch_size": "1"}, headers=ACTION).json()["contexts"]
    proposed = client.get("/map.png")
    assert proposed.headers["x-alpromp-version"] == "1"
    assert orange_pixels(proposed.content) > 40
    # answered by a demonstration: no proposal left to draw
    demo = demo_file(tmp_path / "demo0.csv", ctx)
    files = {"file": ("demo0.csv", demo.read_bytes(), "text/csv")}
    assert client.post("/api/add", files=files, headers=ACTION).status_code == 200
    assert orange_pixels(client.get("/map.png").content) == 0


# --------------------------------------------------------------------------------------------
# the page and each action
# --------------------------------------------------------------------------------------------


def test_page_parts_and_headers(client, session):
    page = client.get("/")
    assert page.status_code == 200 and "grasp-drill" in page.text
    assert "No proposal waiting" in page.text and "No events yet" in page.text
    csp = page.headers["content-security-policy"]
    assert "script-src 'self'" in csp and "frame-ancestors 'none'" in csp
    assert page.headers["x-content-type-options"] == "nosniff"
    for asset in ("/static/app.js", "/static/app.css"):
        assert client.get(asset).status_code == 200
    assert client.get("/api/version").json() == {"version": 0}
    parts = client.get("/api/parts").json()
    assert parts["version"] == 0 and set(parts) >= {"status", "pending", "history", "map_warning"}
    assert "Demonstrations" in parts["status"] and "not met" in parts["status"]


def test_each_action_goes_through_the_session(client, session, tmp_path):
    res = client.post("/api/next", data={"batch_size": "2"}, headers=ACTION)
    assert res.status_code == 200, res.text
    contexts = np.asarray(res.json()["contexts"])
    assert contexts.shape == (2, 3) and res.json()["message"].startswith("demonstrate 1: ")
    with Session.open(session, read_only=True) as s:
        np.testing.assert_array_equal(s.pending(), contexts)
    parts = client.get("/api/parts").json()
    assert parts["pending"].count("mark infeasible") == 2 and parts["version"] == 1

    demo = demo_file(tmp_path / "first.csv", contexts[0])
    res = client.post("/api/add", files={"file": ("first.csv", demo.read_bytes())}, headers=ACTION)
    assert res.status_code == 200, res.text
    assert res.json()["n_demos"] == 1 and res.json()["message"].startswith("added demonstration 1 (")

    exact = ",".join(repr(float(v)) for v in contexts[1])
    res = client.post("/api/infeasible", data={"context": exact}, headers=ACTION)
    assert res.status_code == 200 and "1 infeasible so far" in res.json()["message"]
    with Session.open(session, read_only=True) as s:
        assert len(s.pending()) == 0 and [e.kind for e in s.events()] == [
            "proposal",
            "demonstration",
            "infeasible",
        ]
        assert s.events(kind="demonstration")[0].data["source"] == "first.csv"
    history = client.get("/api/parts").json()["history"]
    assert history.count("<tr class=") == 3 and "first.csv" in history
    assert history.count('class="retract" data-event=') == 2  # the demonstration and the label

    # take the label back: a retraction is logged, the proposal it answered is pending again
    assert client.post("/api/retract", data={"event": "3"}).status_code == 403  # no cross-site forms
    res = client.post("/api/retract", data={"event": "3"}, headers=ACTION)
    assert res.status_code == 200, res.text
    assert res.json()["event"] == 4 and "0 infeasible labels remain" in res.json()["message"]
    with Session.open(session, read_only=True) as s:
        np.testing.assert_array_equal(s.pending(), contexts[1:])
        assert s.status()["n_infeasible"] == 0
    history = client.get("/api/parts").json()["history"]
    assert "taken back by event 4" in history and history.count('class="retract" data-event=') == 1
    for event, message in (("1", "is a proposal"), ("3", "already retracted"), ("x", "by its number")):
        res = client.post("/api/retract", data={"event": event}, headers=ACTION)
        assert res.status_code == 400 and message in res.json()["error"], res.text
    assert n_events(session) == 4
    res = client.post("/api/infeasible", data={"context": exact}, headers=ACTION)
    assert res.status_code == 200

    res = client.post("/api/plan", data={"x": "0.55", "y": "0", "yaw_deg": "45"}, headers=ACTION)
    assert res.status_code == 200, res.text
    plan = res.json()
    assert plan["n_samples"] > 10 and plan["download"].startswith("/api/plan.csv?")
    csv = client.get(plan["download"])
    assert csv.status_code == 200 and csv.headers["content-type"].startswith("text/csv")
    assert 'filename="plan_0.550_0.000_0.785.csv"' in csv.headers["content-disposition"]
    # the yaw is typed in degrees, as the page shows it, and planned in radians
    assert plan["context"] == pytest.approx([0.55, 0.0, math.radians(45)], abs=1e-12)
    # the same file as `session plan --out`, but for who planned it
    web = tmp_path / "web_plan.csv"
    web.write_bytes(csv.content)
    cli("plan", session, "--context", f"0.55,0,{math.radians(45)!r}", "--out", tmp_path / "cli_plan.csv")
    a, b = F.read_csv(web), F.read_csv(tmp_path / "cli_plan.csv")
    np.testing.assert_array_equal(a.times, b.times)
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.context, b.context)
    assert a.metadata["confidence"] == b.metadata["confidence"] == pytest.approx(plan["confidence"])
    assert a.metadata["planned_by"] == "alpromp session serve"
    # xyzw on request, as `--quat-order xyzw`
    xyzw = client.get(plan["download"].replace("quat_order=wxyz", "quat_order=xyzw"))
    assert "qx,qy,qz,qw" in xyzw.text
    assert n_events(session) == 5  # planning logs nothing


# --------------------------------------------------------------------------------------------
# errors: the CLI's message, nothing changed
# --------------------------------------------------------------------------------------------


def test_bad_files_show_the_cli_message_and_change_nothing(client, session, tmp_path, monkeypatch):
    (ctx,) = client.post("/api/next", data={"batch_size": "1"}, headers=ACTION).json()["contexts"]
    good = demo_file(tmp_path / "demo0.csv", ctx)
    bad_copy(good, tmp_path / "bad.csv")
    (tmp_path / "demo.json").write_text("{}")
    (tmp_path / "noext").write_bytes(good.read_bytes())
    (tmp_path / "broken.npz").write_bytes(b"not a zip file")
    (tmp_path / "broken.h5").write_bytes(b"not an HDF5 file")
    assert client.post(
        "/api/add", files={"file": ("demo0.csv", good.read_bytes())}, headers=ACTION
    ).is_success
    monkeypatch.chdir(tmp_path)  # the CLI is given bare file names, as the page shows them
    cases = [
        ("bad.csv", {}, []),
        ("demo.json", {}, []),
        ("noext", {}, []),
        ("broken.npz", {}, []),
        ("broken.h5", {}, []),
        ("demo0.csv", {}, []),  # a second time: a duplicate
        ("demo0.csv", {"quat_order": "xyzw"}, ["--quat-order", "xyzw"]),  # contradicts the header
        (
            "demo0.csv",
            {"context": "3,0,0", "allow_duplicate": "1"},
            ["--context", "3,0,0", "--allow-duplicate"],
        ),
    ]
    before = n_events(session)
    messages = {}
    for name, fields, flags in cases:
        files = {"file": (name, (tmp_path / name).read_bytes())}
        res = client.post("/api/add", files=files, data=fields, headers=ACTION)
        assert res.status_code == 400, (name, res.text)
        message = messages[name, *flags] = res.json()["error"]
        assert "Traceback" not in message and "alpromp-upload-" not in message, message
        # the CLI's message, with the page's control for --allow-outside
        assert message == page_worded(cli_error("add", session, name, *flags), "upload"), name
    assert "bad.csv, line" in messages["bad.csv",] and "non-finite" in messages["bad.csv",]
    assert "unknown demonstration file type '.json'" in messages["demo.json",]
    duplicate = messages["demo0.csv",]
    assert "identical to the one logged as event" in duplicate and "--allow-duplicate" not in duplicate
    assert "tick \u201caccept a copy of a logged demonstration\u201d under Options" in duplicate
    outside = messages["demo0.csv", "--context", "3,0,0", "--allow-duplicate"]
    assert "outside the task region" in outside and "--allow-outside" not in outside
    assert "Tick \u201caccept a context outside the task region\u201d under Options" in outside
    # a context the CLI's option parser would refuse (click words that its own way)
    files = {"file": ("demo0.csv", good.read_bytes())}
    res = client.post("/api/add", files=files, data={"context": "0.6,oops"}, headers=ACTION)
    assert res.json()["error"] == "context: cannot parse context '0.6,oops'; expected 'x,y,yaw'"
    assert n_events(session) == before


def test_the_upload_context_is_typed_in_degrees(client, session, tmp_path):
    """The upload's pose fields are x, y in metres and yaw in degrees, like the plan form's."""
    (ctx,) = client.post("/api/next", data={"batch_size": "1"}, headers=ACTION).json()["contexts"]
    demo = demo_file(tmp_path / "demo0.csv", ctx)
    files = {"file": ("demo0.csv", demo.read_bytes(), "text/csv")}
    typed = {"x": repr(ctx[0]), "y": repr(ctx[1]), "yaw_deg": "pi/2"}
    res = client.post("/api/add", files=files, data=typed, headers=ACTION)
    assert res.status_code == 400 and "yaw: give it in degrees" in res.json()["error"]
    typed["yaw_deg"] = repr(math.degrees(ctx[2]))
    res = client.post("/api/add", files=files, data=typed, headers=ACTION)
    assert res.status_code == 200, res.text
    np.testing.assert_allclose(res.json()["context"], ctx, atol=1e-12)
    page = client.get("/").text
    assert 'name="yaw_deg" id="upload-yaw"' in page and 'id="upload-context"' not in page


def test_an_upload_of_several_demonstrations_adds_them_all(client, session, tmp_path):
    """An export (NPZ) with several demonstrations reads back through the page like `session add`:
    all of them, each at its own pose; a typed pose is refused for such a file."""
    contexts = client.post("/api/next", data={"batch_size": "3"}, headers=ACTION).json()["contexts"]
    teacher = Teacher(seed=0)
    demos = [teacher.demonstrate(np.asarray(c, dtype=float)) for c in contexts]
    export = F.write_npz(tmp_path / "export.npz", demos)
    files = {"file": ("export.npz", export.read_bytes())}
    typed = {"x": repr(contexts[0][0]), "y": repr(contexts[0][1]), "yaw_deg": "0"}
    res = client.post("/api/add", files=files, data=typed, headers=ACTION)
    assert res.status_code == 400 and "leave the pose fields empty" in res.json()["error"]
    res = client.post("/api/add", files=files, headers=ACTION)
    assert res.status_code == 200, res.text
    assert res.json()["n_demos"] == 3 and "added the 3 demonstrations of export.npz" in res.json()["message"]
    with Session.open(session, read_only=True) as s:
        np.testing.assert_allclose(s.contexts("demonstration"), contexts, atol=1e-12)


def test_other_refusals(client, session):
    for batch in ("0", "x", "21", "-1"):
        res = client.post("/api/next", data={"batch_size": batch}, headers=ACTION)
        assert res.status_code == 400 and "batch size" in res.json()["error"]
    res = client.post("/api/infeasible", data={"context": "0.5,nope,0"}, headers=ACTION)
    assert res.status_code == 400 and "cannot parse context" in res.json()["error"]
    res = client.post("/api/infeasible", data={"context": "3,0,0"}, headers=ACTION)
    assert res.json()["error"] == page_worded(cli_error("infeasible", session, "--context", "3,0,0"), None)
    assert "The page marks only poses in the task region" in res.json()["error"]
    res = client.post("/api/plan", data={"x": "3", "y": "0", "yaw_deg": "0"}, headers=ACTION)
    assert "Tick \u201cplan outside the task region\u201d under Options" in res.json()["error"]
    res = client.post("/api/plan", data={"x": "0.6", "y": "0", "yaw_deg": "0"}, headers=ACTION)
    assert res.status_code == 400 and res.json()["error"] == cli_error(
        "plan", session, "--context", "0.6,0,0"
    )  # no demonstration yet
    res = client.post("/api/plan", data={"x": "0.6", "y": ""}, headers=ACTION)
    assert res.status_code == 400 and "give the object pose" in res.json()["error"]
    res = client.post("/api/plan", data={"x": "0.6", "y": "0", "yaw_deg": "pi/2"}, headers=ACTION)
    assert res.status_code == 400 and "yaw: give it in degrees" in res.json()["error"]
    res = client.get("/api/plan.csv", params={"context": "0.6,0,0", "quat_order": "zyxw"})
    assert res.status_code == 400 and "quaternion order" in res.json()["error"]
    res = client.post("/api/add", data={"context": "0.6,0,0"}, headers=ACTION)
    assert res.status_code == 400 and "choose a demonstration file" in res.json()["error"]
    assert n_events(session) == 0


def test_a_session_open_elsewhere_is_refused_with_the_cli_message(client, session):
    with Session.open(session):  # e.g. a long `alpromp session add` in progress
        res = client.post("/api/next", data={"batch_size": "1"}, headers=ACTION)
        message = cli_error("next", session, "--no-png")
        assert client.get("/api/version").json() == {"version": 0}  # reading still works
    assert res.status_code == 409 and res.json()["error"] == message and "already open" in message
    assert client.post("/api/next", data={"batch_size": "1"}, headers=ACTION).status_code == 200


def test_cli_changes_show_up(client, session):
    assert client.get("/api/version").json()["version"] == 0
    cli("next", session, "--no-png")
    assert client.get("/api/version").json()["version"] == 1
    assert "mark infeasible" in client.get("/api/parts").json()["pending"]


def test_not_a_session(tmp_path):
    with pytest.raises(SessionError, match="not a session directory"):
        S.create_app(tmp_path)
    assert "not a session directory" in cli_error("serve", tmp_path / "nothing", "--port", "0")


# --------------------------------------------------------------------------------------------
# safety
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("chunked", [False, True])
def test_oversize_upload_is_refused(client, session, monkeypatch, chunked):
    monkeypatch.setattr(S, "MAX_UPLOAD_BYTES", 4096)
    boundary = "x" * 16
    body = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="file"; filename="big.csv"\r\n\r\n'.encode()
        + b"0" * 10_000
        + f"\r\n--{boundary}--\r\n".encode()
    )
    content = iter([body[i : i + 1000] for i in range(0, len(body), 1000)]) if chunked else body
    headers = {**ACTION, "content-type": f"multipart/form-data; boundary={boundary}"}
    res = client.post("/api/add", content=content, headers=headers)
    assert res.status_code == 413 and "larger than" in res.json()["error"]
    assert n_events(session) == 0


def test_the_upload_limit_is_20_mib(client, session):
    assert S.MAX_UPLOAD_BYTES == 20 * 2**20
    files = {"file": ("big.csv", b"0" * S.MAX_UPLOAD_BYTES)}  # plus the form around it: too big
    res = client.post("/api/add", files=files, headers=ACTION)
    assert res.status_code == 413 and "larger than 20 MiB" in res.json()["error"]
    assert n_events(session) == 0


@pytest.mark.parametrize(
    "name",
    ["../../escape.csv", "/tmp/escape.csv", "..\\..\\escape.csv", "sub/dir/escape.csv", "escape.csv\x00.x"],
)
def test_a_path_like_file_name_writes_nowhere_else(session, tmp_path, monkeypatch, name):
    """Only the extension of the client's name is kept: the file is saved as upload.csv in a
    fresh temporary folder; the log records the name without folders."""
    scratch = tmp_path / "scratch"
    scratch.mkdir()
    monkeypatch.setattr("tempfile.tempdir", str(scratch))
    seen = []
    read_demos = F.read_demos

    def spy(path, **kwargs):
        seen.append(Path(path))
        return read_demos(path, **kwargs)

    monkeypatch.setattr(F, "read_demos", spy)
    with client_for(session) as c:
        (ctx,) = c.post("/api/next", data={"batch_size": "1"}, headers=ACTION).json()["contexts"]
        demo = demo_file(tmp_path / "demo.csv", ctx)
        res = c.post("/api/add", files={"file": (name, demo.read_bytes())}, headers=ACTION)
    if name.endswith(".csv"):
        assert res.status_code == 200, res.text
        (path,) = seen
        assert path.name == "upload.csv" and path.parent.parent == scratch
        with Session.open(session, read_only=True) as s:
            assert s.events(kind="demonstration")[0].data["source"] == "escape.csv"
    else:  # NUL and what follows: not a name `session add` reads; refused before writing
        assert res.status_code == 400 and "unknown demonstration file type" in res.json()["error"]
        assert seen == []
    assert list(scratch.iterdir()) == []  # the temporary folder is gone
    assert not (tmp_path / "escape.csv").exists() and not Path("/tmp/escape.csv").exists()


def test_a_token_is_required_when_given(session):
    with client_for(session, token="s3cret") as c:
        assert c.get("/").status_code == 401
        page = c.get("/", headers={"Accept": "text/html"})  # a browser: a page that says what to do
        assert page.status_code == 401 and "<p>This page needs its token" in page.text
        assert c.get("/api/version", headers={"Authorization": "Bearer wrong"}).status_code == 401
        assert c.get("/api/version", headers={"Authorization": "Bearer s3cret"}).status_code == 200
        assert c.post("/api/next", data={"batch_size": "1"}, headers=ACTION).status_code == 401
        res = c.get("/?token=s3cret", follow_redirects=False)
        assert res.status_code == 303 and res.headers["location"] == "/"  # out of the address bar
        assert (
            "httponly" in res.headers["set-cookie"].lower()
            and "samesite=lax" in res.headers["set-cookie"].lower()
        )
        assert c.get("/").status_code == 200  # the cookie now
        assert c.post("/api/next", data={"batch_size": "1"}).status_code == 403  # no cross-site forms
        assert c.post("/api/next", data={"batch_size": "1"}, headers=ACTION).status_code == 200
    with TestClient(S.create_app(session, token="s3cret"), base_url="http://192.168.1.20:8000") as c:
        assert c.get("/api/version", headers={"Authorization": "Bearer s3cret"}).status_code == 200


def test_without_a_token_only_loopback_hosts_are_answered(session):
    """No DNS rebinding: a web site that points its own name at 127.0.0.1 gets nothing."""
    for host in ("127.0.0.1:8000", "localhost:8000", "[::1]:8000"):
        with TestClient(S.create_app(session), base_url=f"http://{host}") as c:
            assert c.get("/api/version").status_code == 200, host
    with TestClient(S.create_app(session), base_url="http://attacker.example:8000") as c:
        assert c.get("/api/version").status_code == 400
        assert c.get("/").status_code == 400
    with client_for(session) as c:  # and changes need the page's own header
        assert c.post("/api/next", data={"batch_size": "1"}).status_code == 403
    assert n_events(session) == 0


def test_is_loopback():
    assert all(S.is_loopback(h) for h in ("127.0.0.1", "localhost", "::1", "[::1]", "127.1.2.3"))
    assert not any(S.is_loopback(h) for h in ("0.0.0.0", "::", "192.168.1.2", "example.org", ""))


def _start_serve(session: Path, *args: str) -> tuple[subprocess.Popen, list[str]]:
    """``alpromp session serve SESSION ARGS`` in a subprocess; returns it and its first lines."""
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT / "src"), os.environ.get("PYTHONPATH", "")])}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "from alpromp.cli import main; main()",
            "session",
            "serve",
            str(session),
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    lines = [proc.stdout.readline()]
    if "reachable from other machines" in lines[0]:
        lines += [proc.stdout.readline(), proc.stdout.readline()]
    if proc.poll() is not None:
        raise AssertionError(f"serve failed: {lines} {proc.stderr.read()}")
    return proc, lines


def _get(url: str, headers: dict | None = None) -> tuple[int, bytes]:
    """(status, body) of a GET to a live server."""
    try:
        with urllib.request.urlopen(urllib.request.Request(url, headers=headers or {}), timeout=10) as res:
            return res.status, res.read()
    except urllib.error.HTTPError as exc:
        return exc.code, exc.read()


def test_serve_on_another_interface_prints_a_token(session):
    proc, lines = _start_serve(session, "--host", "0.0.0.0", "--port", "0")
    try:
        link = re.search(r"open http://\S+:(\d+)/\?token=(\S+)", lines[1])
        assert link, lines
        port, token = link.groups()
        assert len(token) >= 24 and "anyone with this link" in lines[2]
        base = f"http://127.0.0.1:{port}"
        assert _get(base + "/api/version")[0] == 401
        status, body = _get(base + "/api/version", {"Authorization": f"Bearer {token}"})
        assert status == 200 and json.loads(body) == {"version": 0}
    finally:
        proc.terminate()
        proc.wait(timeout=10)


# --------------------------------------------------------------------------------------------
# the real page, in a real browser
# --------------------------------------------------------------------------------------------


@contextlib.contextmanager
def served_page(web: Path, **page_options):
    """The page of session ``web`` served by ``alpromp session serve`` on a free port, open in
    headless Chromium (dialogs accepted); the server's log must show no traceback at the end."""
    from playwright.sync_api import sync_playwright

    assert os.access(CHROMIUM, os.X_OK), f"{CHROMIUM}: no browser (apt-get install chromium)"
    proc, (line,) = _start_serve(web, "--port", "0")
    url = re.search(r"at (http://127\.0\.0\.1:\d+/)", line).group(1)
    try:
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
            page = browser.new_page(viewport={"width": 1280, "height": 900}, **page_options)
            page.on("dialog", lambda dialog: dialog.accept())  # "mark infeasible?" -> yes
            page.goto(url)
            yield page
            browser.close()
    finally:
        proc.terminate()
        proc.wait(timeout=10)
    assert "Traceback" not in proc.stderr.read()


def test_whole_session_in_a_browser_equals_the_cli(tmp_path, monkeypatch):
    """Propose, upload the simulated teacher's file (and a bad one), a proposal made with the
    CLI meanwhile shows up, mark it infeasible, plan and download; the log equals the same steps
    done with the CLI on a second session."""
    from playwright.sync_api import expect

    web, ref = new_session(tmp_path / "web"), new_session(tmp_path / "cli")
    monkeypatch.chdir(tmp_path)
    with served_page(web, accept_downloads=True) as page:
        expect(page.locator("#pending")).to_contain_text("No proposal waiting")

        def map_shown() -> bytes:  # the picture of the page's current version, as displayed
            # a function, not an expression: polling an expression evals it, which the page's
            # Content-Security-Policy forbids (the wait failed whenever it had to poll)
            page.wait_for_function(
                "() => document.getElementById('map').dataset.version === document.body.dataset.version"
                " && document.getElementById('map').complete"
            )
            return page.locator("#map").screenshot()

        assert orange_pixels(map_shown()) == 0

        # 1. propose: the proposal is listed and drawn
        page.click("#propose")
        expect(page.locator("#message")).to_contain_text("demonstrate 1: ")
        expect(page.locator("ol.pending li")).to_have_count(1)
        assert orange_pixels(map_shown()) > 40
        first = F.parse_context(page.locator("ol.pending li").get_attribute("data-context"))

        # 2. upload the teacher's demonstration of it
        demo = demo_file(tmp_path / "demo0.csv", first)
        page.set_input_files("#file", str(demo))
        page.click("#upload")
        expect(page.locator("#message")).to_contain_text("added demonstration 1 (")
        expect(page.locator("#pending")).to_contain_text("No proposal waiting")
        assert orange_pixels(map_shown()) == 0

        # 3. a bad file: the CLI's message, nothing changed
        bad = bad_copy(demo, tmp_path / "bad.csv")
        expected = cli_error("add", web, "bad.csv")  # not while the page's upload holds the lock
        page.set_input_files("#file", str(bad))
        page.click("#upload")
        expect(page.locator("#banner.error #message")).to_have_text(expected)
        assert page.evaluate("document.body.dataset.version") == "2" and n_events(web) == 2
        # the message covers nothing: scrolled to the map, the two do not overlap
        page.locator("#map").scroll_into_view_if_needed()
        banner, shown = page.locator("#banner").bounding_box(), page.locator("#map").bounding_box()
        assert banner["y"] + banner["height"] <= shown["y"] or shown["y"] + shown["height"] <= banner["y"]
        # the history's result column is wide enough to read, not cut off
        assert page.locator(".history td.result").first.bounding_box()["width"] >= 150

        # 4. the CLI proposes meanwhile: the page follows without being touched
        cli("next", web, "--no-png")
        expect(page.locator("ol.pending li")).to_have_count(1, timeout=10_000)
        second = F.parse_context(page.locator("ol.pending li").get_attribute("data-context"))
        assert orange_pixels(map_shown()) > 40
        page.screenshot(path=str(tmp_path / "page.png"), full_page=True)

        # 5. mark it infeasible
        page.click("ol.pending li button.mark-infeasible")
        expect(page.locator("#message")).to_contain_text("infeasible (1 infeasible so far)")
        expect(page.locator("#pending")).to_contain_text("No proposal waiting")

        # 6. take the label back with the history's button, then mark it again
        page.click("#history tr[data-seq='4'] button.retract")
        expect(page.locator("#message")).to_contain_text("took back event 4")
        expect(page.locator("#history tr[data-seq='4']")).to_have_class(re.compile("retracted"))
        expect(page.locator("#history tr[data-seq='4'] button.retract")).to_have_count(0)
        expect(page.locator(".status div", has_text="Infeasible").locator("dd")).to_have_text("0")
        expect(page.locator("ol.pending li")).to_have_count(1)
        page.click("ol.pending li button.mark-infeasible")
        expect(page.locator("#message")).to_contain_text("infeasible (1 infeasible so far)")

        # 7. plan for a typed pose and download the trajectory
        page.fill("#plan-x", "0.55")
        page.fill("#plan-y", "0")
        expect(page.locator("label", has=page.locator("#plan-yaw"))).to_contain_text("yaw [°]")
        page.fill("#plan-yaw", "45")
        page.click("#plan")
        expect(page.locator("#plan-result")).to_be_visible()
        with page.expect_download() as download:
            page.click("#download")
        download.value.save_as(tmp_path / "web_plan.csv")
        expect(page.locator("#history tbody tr")).to_have_count(6)
        expect(page.locator(".status div", has_text="Infeasible").locator("dd")).to_have_text("1")
        expect(page.locator(".status div", has_text="Demonstrations").locator("dd")).to_have_text("1")

    # the same steps with the CLI
    (proposed,) = json.loads(cli("next", ref, "--no-png", "--json").stdout)["contexts"]
    np.testing.assert_array_equal(proposed, first)  # same seed, same proposal
    cli("add", ref, "demo0.csv")
    cli_error("add", ref, "bad.csv")
    (again,) = json.loads(cli("next", ref, "--no-png", "--json").stdout)["contexts"]
    np.testing.assert_array_equal(again, second)
    cli("infeasible", ref, "--context", ",".join(repr(float(v)) for v in again))
    cli("retract", ref, "4")
    cli("infeasible", ref, "--context", ",".join(repr(float(v)) for v in again))
    cli("plan", ref, "--context", f"0.55,0,{math.radians(45)!r}", "--out", tmp_path / "cli_plan.csv")

    assert_same_log(log_of(web), log_of(ref))
    a, b = F.read_csv(tmp_path / "web_plan.csv"), F.read_csv(tmp_path / "cli_plan.csv")
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(a.times, b.times)


def test_a_ros_bag_file_is_uploaded_with_its_topic(client, session, tmp_path):
    """A bare MCAP file (a ROS 2 recording) goes in like `session add FILE --topic ...`; a wrong
    topic gets the reader's message (the bag's topics) and logs nothing."""
    from alpromp.rosbag import write_rosbag

    context = np.array([0.6, 0.05, 0.4])
    folder = write_rosbag(
        tmp_path / "rec", Teacher(seed=0).demonstrate(context), topic="/tool_pose", storage="mcap"
    )
    (mcap,) = folder.glob("*.mcap")
    upload = {"file": ("recording.mcap", mcap.read_bytes())}
    fields = {"context": "0.6,0.05,0.4", "topic": "/wrong"}
    res = client.post("/api/add", files=upload, data=fields, headers=ACTION)
    assert res.status_code == 400 and "/tool_pose" in res.json()["error"], res.text
    assert n_events(session) == 0
    res = client.post("/api/add", files=upload, data={**fields, "topic": "/tool_pose"}, headers=ACTION)
    assert res.status_code == 200, res.text
    with Session.open(session, read_only=True) as s:
        (ev,) = s.events(kind="demonstration")
        assert ev.data["source"] == "recording.mcap"
        np.testing.assert_allclose(ev.context, context)


# ------------------------------------------------------------- hostile uploads (review round 2)


def test_the_token_link_redirects_only_to_the_page_itself(session):
    """``//evil.example/login?token=...`` answered 303 to ``//evil.example/login``, which a
    browser reads as another site."""
    with client_for(session, token="s3cret") as c:
        for path in ("//evil.example/login", "/\\evil.example", "///evil.example", "/nowhere"):
            res = c.get(f"{path}?token=s3cret", follow_redirects=False)
            assert res.status_code == 303 and res.headers["location"] == "/", path
        res = c.get("/map.png?token=s3cret", follow_redirects=False)
        assert res.headers["location"] == "/map.png"


def test_hostile_uploads_get_a_400_naming_the_file_and_leak_nothing(client, session, tmp_path):
    """An HDF5 upload read other files of the server (external storage, links, virtual datasets)
    and quoted their bytes; bombs took the server to 1.2 GB; nested JSON and a forged .npy header
    answered 500. Each is a 400 naming the upload, the CLI says the same, and refusing the bombs
    takes almost no memory."""
    import tracemalloc

    import h5py

    from test_formats import hdf5_bomb, npz_bomb

    secret = tmp_path / "secret.env"
    secret.write_bytes(b"API_KEY=abcdefghijklmnopqrstuvwx" * 4)
    good = Teacher(seed=0).demonstrate(np.array([0.6, 0.0, 0.0]))
    n = good.n_samples
    leak = tmp_path / "leak.h5"
    with h5py.File(leak, "w") as f:
        g = f.create_group("demo_0000")
        g.create_dataset("time", data=good.times)
        g.create_dataset("poses", shape=(n, 7), dtype="<f8", external=[(str(secret), 0, 56 * n)])
        g["poses"].attrs["quat_order"] = "wxyz"
        g.attrs["context"] = [0.6, 0.0, 0.0]
    deep = tmp_path / "deep.csv"
    F.write_csv(deep, good)
    deep.write_text(f'# metadata: {{"a": {"[" * 50_000}{"]" * 50_000}}}\n' + deep.read_text())
    forged = tmp_path / "forged.npz"
    npz_bomb(forged, 10, declared_rows=10**13)
    cases = {
        leak: "dataset 'poses' keeps its data in external files",
        npz_bomb(tmp_path / "bomb.npz", 10_000_000): "unpacks to more than",
        hdf5_bomb(tmp_path / "bomb.h5", 10_000_000): "beyond the limits",
        deep: "metadata is nested deeper",
        forged: "beyond the limits",
    }
    before = n_events(session)
    for path, problem in cases.items():
        tracemalloc.start()
        try:
            res = client.post("/api/add", files={"file": (path.name, path.read_bytes())}, headers=ACTION)
            peak = tracemalloc.get_traced_memory()[1]
        finally:
            tracemalloc.stop()
        message = res.json()["error"]
        assert res.status_code == 400 and message.startswith(path.name) and problem in message, message
        assert "API_KEY" not in message and "abc" not in message
        assert peak < 3 * path.stat().st_size + 16 * 2**20, (path.name, peak)  # the upload, parsed
        assert cli_error("add", session, path).startswith(str(path)), path
    assert n_events(session) == before


def test_an_hdf5_upload_that_loops_the_hdf5_library_is_refused_in_time(client, session, monkeypatch):
    """Found by fuzzing: a damaged variable-length string makes the HDF5 C library (2.0) loop
    forever on reading the attribute, which would cost the server a thread. The page reads an
    HDF5 upload in a child process and gives up after ``HDF5_READ_SECONDS``."""
    import time

    monkeypatch.setattr(S, "HDF5_READ_SECONDS", 3.0)
    data = (Path(__file__).parent / "data" / "hdf5_library_loops.h5").read_bytes()
    start = time.monotonic()
    res = client.post("/api/add", files={"file": ("loops.h5", data)}, headers=ACTION)
    assert res.status_code == 400 and res.json()["error"].startswith("loops.h5"), res.text
    assert time.monotonic() - start < 30
    assert n_events(session) == 0


def test_the_page_refuses_a_grasp_far_from_the_object_unless_force_is_ticked(session, client, tmp_path):
    """On the page: the same refusal as ``session add``, naming the page's checkbox
    (not ``--force``); ticking it adds the demonstration and its event records it."""
    demo = Teacher(seed=0).demonstrate(np.array([0.5, 0.1, 0.3]))
    far = F.write_csv(
        tmp_path / "far.csv", F.Demonstration(demo.times, demo.poses, context=[0.75, -0.2, 0.3])
    )
    files = {"file": ("far.csv", far.read_bytes())}
    res = client.post("/api/add", files=files, headers=ACTION)
    assert res.status_code == 400
    message = res.json()["error"]
    assert "m from the object" in message and "0.319 m allowed" in message and "x and y swapped" in message
    assert "--force" not in message and "force: accept a grasp far from the object" in message
    assert "force: accept a grasp far from the object" in client.get("/").text  # the control it names
    res = client.post("/api/add", files=files, data={"force": "1"}, headers=ACTION)
    assert res.status_code == 200 and "forced" in res.json()["message"]
    with Session.open(session, read_only=True) as s:
        assert s.demonstrations()[-1].metadata["forced"] is True


def test_practice_on_the_page_history_status_and_success_map(client, session, tmp_path):
    """The Practice card posts to /api/practice (context in the page's units, the
    outcome from the button); the trial is listed, retractable, in the history; the status shows
    the predicted success with its interval and the stop rule; /success.png is the map of the
    chance of success, minimum over yaw, on a 0..1 colour bar."""
    from alpromp import picture

    ctx = [0.6, 0.0, 0.0]
    before = client.get("/success.png")
    assert before.status_code == 200 and before.content[:8] == b"\x89PNG\r\n\x1a\n"
    res = client.post(
        "/api/practice", data={"x": "0.6", "y": "0", "yaw_deg": "0", "outcome": "success"}, headers=ACTION
    )
    assert res.status_code == 400 and "no demonstrations yet" in res.json()["error"]
    demo = demo_file(tmp_path / "demo0.csv", ctx)
    assert (
        client.post("/api/add", files={"file": ("demo0.csv", demo.read_bytes())}, headers=ACTION).status_code
        == 200
    )
    for form, message in [
        ({"x": "0.6", "y": "0", "yaw_deg": "0"}, "press \u201cSucceeded\u201d or \u201cFailed\u201d"),
        ({"x": "0.6", "y": "0", "yaw_deg": "east", "outcome": "failure"}, "yaw: give it in degrees"),
        ({"x": "0.6", "y": "", "yaw_deg": "0", "outcome": "failure"}, "give the object pose"),
        ({"x": "9", "y": "0", "yaw_deg": "0", "outcome": "failure"}, "outside the task region"),
    ]:
        res = client.post("/api/practice", data=form, headers=ACTION)
        assert res.status_code == 400 and message in res.json()["error"], res.text
        assert "--" not in res.json()["error"]  # the page's controls, not the CLI's flags
    assert (
        client.post(
            "/api/practice", data={"x": "0.6", "y": "0", "yaw_deg": "0", "outcome": "failure"}
        ).status_code
        == 403
    )
    res = client.post(
        "/api/practice", data={"x": "0.6", "y": "0", "yaw_deg": "30", "outcome": "failure"}, headers=ACTION
    )
    assert res.status_code == 200, res.text
    assert res.json()["event"] == 2 and res.json()["success"] is False
    assert "recorded practice trial 1" in res.json()["message"] and "failed" in res.json()["message"]
    with Session.open(session, read_only=True) as s:
        (event,) = s.events(kind="practice")
        np.testing.assert_allclose(event.context, [0.6, 0.0, math.radians(30)])
        panel, warning = picture.success_panel(s, s.pending(), grid=S.MAP_GRID, n_yaw=S.MAP_N_YAW)
        expected = display.format_region_success(s.status()["success"])
    assert warning is None and panel["how"] == "min" and (panel["vmin"], panel["vmax"]) == (0.0, 1.0)
    assert "predicted chance of success" in panel["title"] and "minimum over yaw" in panel["title"]
    after = client.get("/success.png")
    assert after.headers["x-alpromp-version"] == "2" and after.content != before.content
    parts = client.get("/api/parts").json()
    assert parts["success_warning"] is None
    assert "Predicted success over the region" in parts["status"] and expected in parts["status"]
    assert "Practice trials" in parts["status"] and "stops when" in parts["status"]
    assert "practised" in parts["history"] and 'data-event="2"' in parts["history"]
    plan = client.post("/api/plan", data={"x": "0.6", "y": "0", "yaw_deg": "30"}, headers=ACTION).json()
    assert "predicted success" in plan["message"] and 0.0 <= plan["p_success"] <= 1.0
    page = client.get("/").text
    assert 'id="practice-form"' in page and 'value="success"' in page and 'src="/success.png' in page
    # retracted from the page: its effect is gone
    assert client.post("/api/retract", data={"event": "2"}, headers=ACTION).status_code == 200
    with Session.open(session, read_only=True) as s:
        assert s.count("practice") == 0 and s.learner.outcomes_ == []


def test_a_batch_of_a_symmetric_object_in_a_browser(tmp_path, monkeypatch):
    """A box (symmetry 2): the page shows the canonical yaw range; a batch of three proposals
    is listed, all in it; each answer (an upload whose pose a proposal's button filled in
    degrees, a pose marked infeasible) takes its own proposal off the list, and a retraction
    puts it back."""
    from playwright.sync_api import expect

    web = tmp_path / "box"
    Session.create(
        web, {**small_config(), "name": "box", "footprint": [-0.04, 0.04, -0.02, 0.02], "symmetry": 2}
    ).close()
    monkeypatch.chdir(tmp_path)
    with served_page(web) as page:
        yaw_row = page.locator(".status div", has_text="Object yaw")
        expect(yaw_row.locator("dd")).to_contain_text("-90\u00b0 to 90\u00b0")
        expect(yaw_row.locator("dd")).to_contain_text(
            "symmetry 2: the object is the same turned by 180\u00b0"
        )

        # a batch of three, listed and all in the canonical range
        page.fill("#propose-form input[name=batch_size]", "3")
        page.click("#propose")
        expect(page.locator("#message")).to_contain_text("3: ")
        items = page.locator("ol.pending li")
        expect(items).to_have_count(3)
        batch = [F.parse_context(items.nth(i).get_attribute("data-context")) for i in range(3)]
        assert all(-math.pi / 2 <= c[2] < math.pi / 2 for c in batch)

        def listed() -> list:
            return [F.parse_context(items.nth(i).get_attribute("data-context")) for i in range(items.count())]

        # the second: its button fills the upload's pose, yaw in degrees; the upload answers it
        items.nth(1).locator("button.use-context").click()
        assert float(page.input_value("#upload-yaw")) == pytest.approx(math.degrees(batch[1][2]), abs=1e-6)
        page.set_input_files("#file", str(demo_file(tmp_path / "demo1.csv", batch[1])))
        page.click("#upload")
        expect(page.locator("#message")).to_contain_text("added demonstration 1 (")
        expect(items).to_have_count(2)
        np.testing.assert_allclose(listed(), [batch[0], batch[2]])

        # the first marked infeasible: only the third is left; taken back: the first returns
        items.nth(0).locator("button.mark-infeasible").click()
        expect(page.locator("#message")).to_contain_text("infeasible (1 infeasible so far)")
        expect(items).to_have_count(1)
        np.testing.assert_allclose(listed(), [batch[2]])
        page.locator("#history tr[data-kind='infeasible'] button.retract").click()
        expect(page.locator("#message")).to_contain_text("took back event")
        expect(items).to_have_count(2)
        np.testing.assert_allclose(listed(), [batch[0], batch[2]])


def test_the_page_of_a_session_of_another_context_type(tmp_path):
    """A planar-height session (x, y, z, yaw) on the page: one pose field per dimension (angles
    in degrees), proposals and plans of four values, the map a projection that says so."""
    from test_context_types import SHELVES_CONFIG, _demo_csv

    cfg = tmp_path / "shelves.yaml"
    cfg.write_text(SHELVES_CONFIG)
    session = tmp_path / "shelves"
    Session.create(session, load_config(cfg)).close()
    client = client_for(session)
    page = client.get("/").text
    for field in ('name="x"', 'name="y"', 'name="z"', 'name="yaw_deg"', 'id="plan-z"'):
        assert field in page
    assert "planar-height" in client.get("/api/parts").json()["status"]
    res = client.post("/api/next", data={"batch_size": "1"}, headers=ACTION)
    contexts = np.asarray(res.json()["contexts"])
    assert contexts.shape == (1, 4) and " z " in res.json()["message"]
    demo = _demo_csv(tmp_path / "d.csv", contexts[0])
    exact = ",".join(repr(float(v)) for v in contexts[0])
    res = client.post(
        "/api/add", files={"file": ("d.csv", demo.read_bytes())}, data={"context": exact}, headers=ACTION
    )
    assert res.status_code == 200, res.text
    assert "z=" in res.json()["message"]
    res = client.post("/api/plan", data={"x": "0.55", "y": "0", "z": "0.15", "yaw_deg": "30"}, headers=ACTION)
    assert res.status_code == 200, res.text
    assert res.json()["context"] == pytest.approx([0.55, 0.0, 0.15, math.radians(30)], abs=1e-12)
    assert client.get(res.json()["download"]).status_code == 200
    res = client.post("/api/plan", data={"x": "0.55", "y": "0", "yaw_deg": "30"}, headers=ACTION)
    assert res.status_code == 400 and "x, y, z (metres) and yaw (degrees)" in res.json()["error"]
    with Session.open(session, read_only=True) as s:
        from alpromp import picture

        panel, _ = picture.success_panel(s, s.pending(), grid=6, n_yaw=2)
    assert panel["title"].endswith("the minimum over z, yaw")
    assert client.get("/map.png").status_code == 200
