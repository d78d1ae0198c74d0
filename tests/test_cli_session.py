"""The ``alpromp session`` CLI driven as a user would, via subprocess, through a small session."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from click.testing import CliRunner

from alpromp import display
from alpromp import formats as F
from alpromp.cli.session import group
from alpromp.store import Session
from test_store import synthetic_demo

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "task.yaml"


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(ROOT / "src"), env.get("PYTHONPATH", "")])
    env["MPLBACKEND"] = "Agg"
    return env


def alpromp(*args: str, check: bool = True) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [sys.executable, "-c", "from alpromp.cli import main; main()", *map(str, args)],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=300,
    )
    if check and proc.returncode != 0:
        raise AssertionError(f"alpromp {' '.join(map(str, args))} failed:\n{proc.stderr}")
    return proc


def one_json(proc: subprocess.CompletedProcess) -> dict:
    """The command printed exactly one JSON object on stdout."""
    lines = [ln for ln in proc.stdout.splitlines() if ln.strip()]
    assert len(lines) == 1, proc.stdout
    return json.loads(lines[0])


def test_help_on_every_command():
    runner = CliRunner()
    res = runner.invoke(group, ["--help"])
    assert res.exit_code == 0
    for cmd in ("new", "next", "add", "infeasible", "status", "plan", "export"):
        assert cmd in res.output
        sub = runner.invoke(group, [cmd, "--help"])
        assert sub.exit_code == 0 and "Usage" in sub.output, cmd
    assert "--quat-order" in runner.invoke(group, ["add", "--help"]).output


def _teach(out: Path, ctx: list[float], teacher: str) -> Path:
    if teacher == "sim":
        alpromp("sim", "demonstrate", f"--context={','.join(repr(v) for v in ctx)}", "--out", out)
    else:  # a teacher whose recorder writes ROS order (xyzw) and no context in the file
        times, poses = synthetic_demo(ctx)
        F.write_csv(out, F.Demonstration(times, poses, None), quat_order="xyzw")
    return out


def test_whole_session(tmp_path):
    """One small session; the simulated teacher (``alpromp sim demonstrate``) and a ROS-style
    recorder (xyzw, no context in the file, so ``--context`` is given) take turns."""
    sess = tmp_path / "sess"
    assert "created session" in alpromp("session", "new", sess, "--config", EXAMPLE).stdout
    # a second `new` on the same directory is a clean error
    proc = alpromp("session", "new", sess, "--config", EXAMPLE, check=False)
    assert proc.returncode != 0 and "already exists" in proc.stderr
    assert "Traceback" not in proc.stderr

    teachers = ["sim", "synthetic"]
    n_demos = len(teachers)
    for i, teacher in enumerate(teachers):
        png = tmp_path / f"next{i}.png"
        nxt = one_json(alpromp("session", "next", sess, "--json", "--png", png, "--grid", "12"))
        assert np.asarray(nxt["contexts"]).shape == (1, 3)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        ctx = nxt["contexts"][0]
        demo = _teach(tmp_path / f"demo{i}.csv", ctx, teacher)
        args = ["session", "add", sess, demo, "--json"]
        if teacher == "synthetic":  # the file carries no context
            args += ["--context", ",".join(repr(v) for v in ctx)]
        added = one_json(alpromp(*args))
        assert added["n_demos"] == i + 1
        assert isinstance(added["is_new"], bool) and isinstance(added["promp_index"], int)
        np.testing.assert_allclose(added["context"], F.parse_context(ctx))

    # batch proposals, prose output
    proc = alpromp("session", "next", sess, "--batch-size", "2", "--no-png")
    assert proc.stdout.count("demonstrate ") == 2

    # a bad file: clean message naming file, line and problem; nothing is written (checked by
    # the event count below)
    bad = tmp_path / "bad.csv"
    lines = (tmp_path / "demo0.csv").read_text().splitlines()
    header_at = next(k for k, ln in enumerate(lines) if ln.startswith("t,"))
    lines[header_at + 3] = lines[header_at + 3].replace(",", ",nan,", 1).rsplit(",", 1)[0]
    bad.write_text("\n".join(lines) + "\n")
    proc = alpromp("session", "add", sess, bad, "--context", "0.5,0,0", check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr
    assert f"bad.csv, line {header_at + 4}" in proc.stderr and "non-finite" in proc.stderr
    wrong = "xyzw" if lines[header_at].endswith("qw,qx,qy,qz") else "wxyz"  # contradicts header
    proc = alpromp("session", "add", sess, tmp_path / "demo0.csv", "--quat-order", wrong, check=False)
    assert proc.returncode != 0 and "Traceback" not in proc.stderr and "quat_order" in proc.stderr

    alpromp("session", "infeasible", sess, "--context", "0.78,0.24,3.0")
    proc = alpromp("session", "infeasible", sess, "--context", "0.78,oops", check=False)
    assert proc.returncode == 2 and "--context" in proc.stderr

    st = one_json(alpromp("session", "status", sess, "--json"))
    assert st["n_demos"] == n_demos and st["n_infeasible"] == 1 and st["n_proposals"] == n_demos + 1
    assert st["n_events"] == (n_demos + 1) + n_demos + 1  # the rejected files left no event
    assert {"n_promps", "max_greatest_mahalanobis", "coverage", "stop"} <= set(st)

    traj = tmp_path / "traj.csv"
    plan = one_json(alpromp("session", "plan", sess, "--context", "0.55,0.0,0.3", "--out", traj, "--json"))
    assert 0 <= plan["promp_index"] < st["n_promps"] and plan["out"] == str(traj)
    planned = F.read_csv(traj)
    assert planned.n_samples == plan["n_samples"] and planned.metadata["confidence"] == pytest.approx(
        plan["confidence"]
    )

    source = F.read_csv(tmp_path / "demo1.csv")
    for fmt, name in (("hdf5", "all.h5"), ("npz", "all.npz"), ("csv", "all_csv")):
        alpromp("session", "export", sess, "--format", fmt, tmp_path / name)
        demos = F.read_demos(tmp_path / name)
        assert len(demos) == n_demos
        np.testing.assert_allclose(demos[1].poses, source.poses, atol=1e-12)

    # No output onto the session's own files, none over an existing file without --force
    db_before = (sess / "session.sqlite").read_bytes()
    for args in (
        ("plan", sess, "--context", "0.55,0.0,0.3", "--out", sess / "session.sqlite"),
        ("export", sess, "--format", "hdf5", sess / "session.sqlite"),
        ("export", sess, "--format", "csv", sess),
    ):
        proc = alpromp("session", *args, check=False)
        assert proc.returncode == 1 and "inside the session folder" in proc.stderr, args
    assert (sess / "session.sqlite").read_bytes() == db_before
    proc = alpromp("session", "plan", sess, "--context", "0.55,0.0,0.3", "--out", traj, check=False)
    assert proc.returncode == 1 and "--force" in proc.stderr
    alpromp("session", "plan", sess, "--context", "0.55,0.0,0.3", "--out", traj, "--force")
    proc = alpromp("session", "export", sess, "--format", "npz", tmp_path / "all.npz", check=False)
    assert proc.returncode == 1 and "already exists" in proc.stderr

    # An unwritable picture is a warning; the logged proposal is still printed (exit 0)
    (tmp_path / "a_file").write_text("not a folder")
    proc = alpromp("session", "next", sess, "--png", tmp_path / "a_file" / "x.png")
    assert proc.stdout.count("demonstrate ") == 1 and "could not be written" in proc.stderr

    # The same file again is refused, unless --allow-duplicate
    proc = alpromp("session", "add", sess, tmp_path / "demo0.csv", check=False)
    assert proc.returncode == 1 and "--allow-duplicate" in proc.stderr
    alpromp("session", "add", sess, tmp_path / "demo0.csv", "--allow-duplicate")
    n_demos += 1

    # the session still opens and replays to the same state (prose status)
    out = alpromp("session", "status", sess).stdout
    assert f"demonstrations: {n_demos}\n" in out and "stopping criterion" in out


def test_errors_are_clean(tmp_path):
    proc = alpromp("session", "status", tmp_path / "nothing", check=False)
    assert proc.returncode != 0 and "not a session directory" in proc.stderr
    assert "Traceback" not in proc.stderr
    cfg = tmp_path / "bad.yaml"
    cfg.write_text("region: {x: [1, 0], y: [0, 1]}\n")
    proc = alpromp("session", "new", tmp_path / "s", "--config", cfg, check=False)
    assert proc.returncode != 0 and "lo < hi" in proc.stderr and "Traceback" not in proc.stderr


def test_example_config_matches_the_simulator():
    """examples/task.yaml describes the simulated task, so `alpromp sim demonstrate` can teach it."""
    from alpromp.sim import OBJECT_HEIGHT, TASK_REGION
    from alpromp.store import learner_kwargs_from_config, load_config

    kwargs, options = learner_kwargs_from_config(load_config(EXAMPLE))
    assert kwargs["region"] == TASK_REGION
    assert kwargs["object_height"] == OBJECT_HEIGHT
    assert "drill" in options["name"] and "drill" in options["description"]


def test_first_next_draws_region_and_proposal_without_warning(tmp_path):
    """Before any demonstration there is no acquisition heatmap to draw; that is no failure, so
    the first `next` warns of nothing and its picture shows the region and the proposal."""
    sess, png = tmp_path / "sess", tmp_path / "first.png"
    alpromp("session", "new", sess, "--config", EXAMPLE)
    proc = alpromp("session", "next", sess, "--png", png, "--grid", "12")
    assert proc.stdout.count("demonstrate ") == 1
    assert "warning" not in proc.stderr and "heatmap" not in proc.stderr, proc.stderr
    image = plt.imread(png)[..., :3]
    assert image.shape[0] > 300 and image.shape[1] > 300
    # the proposal is drawn: an orange star (and arrow)
    orange = np.all(np.abs(image - np.array([1.0, 0.647, 0.0])) < 0.08, axis=-1)
    assert orange.sum() > 50


def test_next_draws_in_process_without_matplotlib_and_an_unwritable_picture_is_a_warning(tmp_path):
    """`session next` draws its picture in its own process with Pillow, importing no matplotlib;
    a --png it cannot write (/proc takes no new folders) is a warning: the proposal is still
    logged and printed."""
    from alpromp.store import Session

    sess = tmp_path / "sess"
    alpromp("session", "new", sess, "--config", EXAMPLE)
    with Session.open(sess) as s:  # one demonstration: the picture has a heatmap
        ctx = s.next(1)[0]
        times, poses = synthetic_demo(ctx)
        s.add(times=times, poses=poses, context=ctx)
    code = (
        "import sys\n"
        "from alpromp.cli import main\n"
        "try:\n"
        "    main(sys.argv[1:])\n"
        "except SystemExit as exc:\n"
        "    print('exit', exc.code, 'matplotlib' in sys.modules)\n"
    )

    def next_(png: Path) -> subprocess.CompletedProcess:
        args = ["session", "next", str(sess), "--png", str(png), "--grid", "12"]
        return subprocess.run(
            [sys.executable, "-c", code, *args], capture_output=True, text=True, env=_env(), timeout=300
        )

    drawn = next_(tmp_path / "pictures" / "next.png")
    assert drawn.stdout.count("demonstrate ") == 1 and "warning" not in drawn.stderr, drawn.stderr
    assert drawn.stdout.splitlines()[-1] == "exit 0 False"
    image = plt.imread(tmp_path / "pictures" / "next.png")[..., :3]
    assert image.shape[1] == 660 and np.ptp(image) > 0.5
    proc = next_(Path("/proc/x/y.png"))
    assert proc.stdout.count("demonstrate ") == 1 and "picture:" not in proc.stdout
    assert proc.stdout.splitlines()[-1] == "exit 0 False"
    assert "warning: the picture could not be written" in proc.stderr and "No such file" in proc.stderr
    with Session.open(sess, read_only=True) as s:
        assert s.status()["n_proposals"] == 3  # the API's, the drawn one's and the unwritable one's


def test_config_shows_every_parameter_and_the_named_configuration(tmp_path):
    """``status`` never said which learner a session uses; ``config`` shows it all."""
    from alpromp.configurations import get_configuration
    from alpromp.store import load_config

    alpromp("session", "new", tmp_path / "default", "--config", EXAMPLE)
    shown = one_json(alpromp("session", "config", tmp_path / "default", "--json"))
    assert shown["configuration"] == "default" and shown["learner_params"]["frame"] == "object"
    assert shown["answer_tolerance"] == [0.02, 0.05]
    assert shown["learner_class"] == "alpromp.learner.ActiveLearner"
    assert "configuration:  default" in alpromp("session", "status", tmp_path / "default").stdout
    assert "learner_params:" in alpromp("session", "config", tmp_path / "default").stdout
    paper = get_configuration("paper")
    cfg = load_config(EXAMPLE)
    cfg["hyper"] = {**cfg["hyper"], **paper.learner_params, "library_params": paper.library_params}
    (tmp_path / "paper.json").write_text(json.dumps(cfg))
    alpromp("session", "new", tmp_path / "paper", "--config", tmp_path / "paper.json")
    assert one_json(alpromp("session", "config", tmp_path / "paper", "--json"))["configuration"] == "paper"
    assert one_json(alpromp("session", "status", tmp_path / "paper", "--json"))["configuration"] == "paper"


def _runner_session(tmp_path, n: int):
    """A small session (the real learner on a coarse grid) with ``n`` synthetic demonstrations."""
    from test_store import add_demos, new_session

    with new_session(tmp_path, "real") as s:
        add_demos(s, n)
    return tmp_path / "sess"


def test_retract_takes_an_event_back(tmp_path):
    sess = _runner_session(tmp_path, 3)
    runner = CliRunner()
    res = runner.invoke(group, ["retract", str(sess), "2"])
    assert res.exit_code == 0, res.output
    assert res.output.startswith("retracted event 2 (demonstration at x=") and "with event 4;" in res.output
    assert "2 demonstrations and 0 infeasible labels remain" in res.output
    st = json.loads(runner.invoke(group, ["status", str(sess), "--json"]).output)
    assert st["n_demos"] == 2 and st["n_events"] == 4 and st["n_retracted"] == 1
    res = runner.invoke(group, ["export", str(sess), "--format", "npz", str(tmp_path / "out.npz")])
    assert res.exit_code == 0 and len(F.read_demos(tmp_path / "out.npz")) == 2
    for event, message in (
        ("2", "already retracted (by event 4)"),
        ("4", "is a retraction"),
        ("9", "no event 9"),
    ):
        res = runner.invoke(group, ["retract", str(sess), event])
        assert res.exit_code == 1 and message in res.output and "Traceback" not in res.output


def test_add_reads_back_an_export_of_several_demonstrations(tmp_path):
    from test_store import new_session

    sess = _runner_session(tmp_path, 3)
    runner = CliRunner()
    for name in ("all.npz", "all.h5"):
        assert (
            runner.invoke(
                group, ["export", str(sess), "--format", name[4:].replace("h5", "hdf5"), str(tmp_path / name)]
            ).exit_code
            == 0
        )
    exported = F.read_demos(tmp_path / "all.npz")
    for k, (name, args, expected) in enumerate(
        [
            ("all.npz", [], [0, 1, 2]),
            ("all.h5", ["--index", "1"], [1]),
            ("all.npz", ["--index", "2,0", "--index", "2"], [2, 0]),
        ]
    ):
        new_session(tmp_path, "real", name=f"new{k}").close()
        res = runner.invoke(group, ["add", str(tmp_path / f"new{k}"), str(tmp_path / name), "--json", *args])
        assert res.exit_code == 0, res.output
        out = json.loads(res.output)
        rows = out["added"] if len(expected) > 1 else [out]
        assert [r["index"] for r in rows] == expected
        for r in rows:
            np.testing.assert_allclose(r["context"], exported[r["index"]].context)
        with Session.open(tmp_path / f"new{k}", read_only=True) as s:
            assert s.count("demonstration") == len(expected)
            assert [e.data["source"] for e in s.events(kind="demonstration")] == [
                f"{tmp_path / name}[{i}]" for i in expected
            ]
    new_session(tmp_path, "real", name="refused").close()
    for args, message in (
        (["--index", "3"], "holds 3 (give K from 0 to 2)"),
        (["--context", "0.5,0,0"], "--context applies to one demonstration"),
    ):
        res = runner.invoke(group, ["add", str(tmp_path / "refused"), str(tmp_path / "all.npz"), *args])
        assert res.exit_code == 2 and message in res.output, res.output


def test_add_trims_the_rest(tmp_path):
    from test_formats import resting_demo
    from test_store import new_session

    demo = F.write_csv(tmp_path / "resting.csv", resting_demo(1.5, 0.0))
    runner = CliRunner()
    new_session(tmp_path, "real", name="a").close()
    res = runner.invoke(group, ["add", str(tmp_path / "a"), str(demo), "--trim-rest"])
    assert res.exit_code == 0, res.output
    head = float(res.output.split("trimmed ")[1].split(" s")[0])
    assert head == pytest.approx(1.5, abs=0.2) and "at the start" in res.output
    # the session's trim_rest: true trims by default, --no-trim-rest keeps the rest
    new_session(tmp_path, "real", name="b", trim_rest=True).close()
    res = runner.invoke(group, ["add", str(tmp_path / "b"), str(demo), "--json"])
    assert json.loads(res.output)["trimmed"][0] == pytest.approx(head)
    res = runner.invoke(group, ["add", str(tmp_path / "b"), str(demo), "--no-trim-rest", "--json"])
    assert json.loads(res.output)["trimmed"] is None
    with pytest.raises(Exception, match="trim_rest must be true or false"):
        new_session(tmp_path, "real", name="c", trim_rest="yes")


def test_plan_rate_and_bag_frame_id(tmp_path):
    sess = _runner_session(tmp_path, 3)
    runner = CliRunner()
    ctx = ",".join(repr(float(v)) for v in np.array([0.55, 0.0, 0.3]))
    by_rate = {}
    for rate in ("100", "25"):
        out = tmp_path / f"plan{rate}.csv"
        res = runner.invoke(
            group, ["plan", str(sess), "--context", ctx, "--rate", rate, "--out", str(out), "--json"]
        )
        assert res.exit_code == 0, res.output
        by_rate[rate] = F.read_csv(out)
    assert np.median(np.diff(by_rate["100"].times)) == pytest.approx(0.01, rel=0.05)
    assert np.median(np.diff(by_rate["25"].times)) == pytest.approx(0.04, rel=0.05)
    assert by_rate["25"].times[-1] == pytest.approx(by_rate["100"].times[-1], abs=0.05)
    pytest.importorskip("rosbags")
    bag = tmp_path / "plan.bag"
    args = ["plan", str(sess), "--context", ctx, "--out", str(bag), "--frame-id", "world", "--rate", "50"]
    assert runner.invoke(group, args).exit_code == 0
    back = F.read_rosbag(bag, topic="/alpromp/plan")
    assert back.metadata["rosbag"]["frame_id"] == "world"
    assert np.median(np.diff(back.times)) == pytest.approx(0.02, rel=0.05)
    res = runner.invoke(group, ["plan", str(sess), "--context", ctx, "--frame-id", "world"])
    assert res.exit_code == 2 and "--frame-id need --out" in res.output
    res = runner.invoke(group, [*args[:-4], "--frame-id", "my frame", "--force"])
    assert res.exit_code == 1 and "no spaces" in res.output


def _approach(grasp_xy, n: int = 60, duration: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth top-down reach ending 10 cm above ``grasp_xy``: ``(times, poses)``, wxyz."""
    t = np.linspace(0.0, duration, n)
    s = t / duration
    s = (10 * s**3 - 15 * s**4 + 6 * s**5)[:, None]
    start, goal = np.array([0.45, 0.0, 0.5]), np.array([*grasp_xy, 0.1])
    return t, np.hstack([start + s * (goal - start), np.tile([0.0, 1.0, 0.0, 0.0], (n, 1))])


def test_add_refuses_a_grasp_far_from_the_object_unless_forced(tmp_path):
    """A grasp 50 cm from the context's object is refused, naming --force;
    --force adds it and the event records it; a normal one passes."""
    from alpromp.formats import Demonstration, write_csv

    sess = tmp_path / "sess"
    alpromp("session", "new", sess, "--config", EXAMPLE)
    far = write_csv(tmp_path / "far.csv", Demonstration(*_approach([0.5, 0.3]), context=[0.5, -0.2, 0.2]))
    near = write_csv(tmp_path / "near.csv", Demonstration(*_approach([0.5, -0.2]), context=[0.5, -0.2, 0.2]))
    proc = alpromp("session", "add", sess, far, check=False)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert (
        "0.500 m from the object" in proc.stderr and "0.319 m allowed" in proc.stderr
    )  # footprint's corner + 10 cm
    assert "x and y swapped" in proc.stderr and "--force" in proc.stderr
    out = one_json(alpromp("session", "add", sess, far, "--force", "--json"))
    assert "0.500 m from the object" in out["forced"]
    assert one_json(alpromp("session", "add", sess, near, "--json"))["forced"] is None
    with Session.open(sess, read_only=True) as s:
        metas = [d.metadata for d in s.demonstrations()]
    assert metas[0]["forced"] is True and "0.500 m" in metas[0]["forced_reason"]
    assert "forced" not in metas[1]
    assert "grasp_distance: 0.3186" in alpromp("session", "config", sess).stdout


def test_practice_and_the_predicted_success_in_status_next_and_plan(tmp_path):
    """``session practice`` records a trial (exactly one of --success / --failure);
    status, next and plan show the predicted chance of success and the configured stop rules."""
    from test_store import add_demos, config_for, context_of

    sess = tmp_path / "sess"
    with Session.create(sess, {**config_for("real"), "stop": {"success": 0.95}}) as s:
        add_demos(s, 2)
    runner = CliRunner()
    ctx = ",".join(repr(float(v)) for v in context_of(3))
    for flags, message in [
        ((), "exactly one of --success and --failure"),
        (("--success", "--failure"), "exactly one"),
    ]:
        res = runner.invoke(group, ["practice", str(sess), "--context", ctx, *flags])
        assert res.exit_code == 2 and message in res.output and "Traceback" not in res.output
    res = runner.invoke(group, ["practice", str(sess), "--context", "0.5,0.0,400", "--success"])
    assert res.exit_code == 2 and "--context" in res.output  # degrees refused as for the other commands
    res = runner.invoke(group, ["practice", str(sess), "--context", ctx, "--failure"])
    assert res.exit_code == 0, res.output
    assert "recorded practice trial 1 (event 3)" in res.output and "failure" in res.output
    assert "predicted success there" in res.output and "now" in res.output
    res = runner.invoke(group, ["practice", str(sess), "--context", ctx, "--success", "--json"])
    out = json.loads(res.output)
    assert out["event"] == 4 and out["success"] is True and out["n_practice"] == 2
    assert out["p_success"] > 0 and out["promp_index"] == 0
    with Session.open(sess, read_only=True) as s:
        expected = display.format_region_success(s.status()["success"])
        assert s.count("practice") == 2 and s.count("demonstration") == 2
    status = runner.invoke(group, ["status", str(sess)]).output
    assert "practice:       2 trials" in status
    assert f"predicted success over the region: {expected}" in status and "% interval" in status
    assert "stops when the predicted success reaches 95.0%" in status
    plan = runner.invoke(group, ["plan", str(sess), "--context", ctx]).output
    assert "predicted success " in plan and "%" in plan
    res = runner.invoke(group, ["next", str(sess), "--no-png"])
    assert res.exit_code == 0 and "predicted success " in res.output, res.output
    # retracting a practice trial removes it
    res = runner.invoke(group, ["retract", str(sess), "4"])
    assert res.exit_code == 0 and "practice at" in res.output, res.output
    assert "practice:       1 trial\n" in runner.invoke(group, ["status", str(sess)]).output


def test_a_confident_stop_rule_shows_its_bound_in_status(tmp_path):
    """``stop: {success, confidence}``: status gives the lower bound the rule compares and says
    the rule in words; without practice the bound is far below the estimate and it does not stop."""
    from test_store import add_demos, config_for

    sess = tmp_path / "sess"
    with Session.create(sess, {**config_for("real"), "stop": {"success": 0.9, "confidence": 0.8}}) as s:
        add_demos(s, 2)
        success = s.status()["success"]
    assert success["confidence"] == 0.8 and success["bound"] < success["estimate"]
    status = CliRunner().invoke(group, ["status", str(sess)]).output
    assert f"at least {display.format_success(success['bound'])} with 80% confidence" in status
    assert "stops when the predicted success is at least 90.0% with 80% confidence" in status
