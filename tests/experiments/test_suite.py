"""The suite runner end to end on a tiny suite: paired trials, resumable records, the last line."""

from __future__ import annotations

import json
import re

import mujoco
import numpy as np
import pytest
from click.testing import CliRunner

from alpromp.cli import main
from alpromp.experiments import suite
from alpromp.experiments.suite_success import STOP_CONFIDENCE

LINE = re.compile(
    r"^suite: tasks=(\d+) seed=(\d+) trials=(\d+) check_auc=(\S+) physical_failures=(\S+) random_n90=(\S+) "
    r"gmd_n90=(\S+) best=(\S+) best_n90=(\S+) ece=(\S+) stop_error=(\S+) practice_best_n90=(\S+) "
    r"practice_trials=(\S+) wall_s=(\S+)$"
)
TINY = ["--tasks", "drill", "--trials", "2", "--test-poses", "3", "--sizes", "1,2", "--grid-step", "0.2"]
TINY += ["--yaws", "2", "--jobs", "1", "--quiet", "--paper-strategies", ""]


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The CLI on a 3 x 3 x 2 grid (18 contexts), 2 trials, 3 test poses, sizes 1 and 2."""
    out = tmp_path_factory.mktemp("suite")
    return out, CliRunner().invoke(main, ["experiment", "suite", *TINY, "--out", str(out)])


def test_last_line_is_machine_readable(tiny):
    out, result = tiny
    assert result.exit_code == 0, result.output
    last = result.output.strip().splitlines()[-1]
    m = LINE.match(last)
    assert m, last
    assert m.group(1) == "1" and m.group(2) == "0" and m.group(3) == "2"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["line"] == last
    model = summary["success_model"]
    assert float(m.group(11)) == model["stop"]["median_error"]
    # every trial that stopped knows its test poses, so the report can weigh their noise
    stopped = [t for t in model["stop"]["trials"] if t["stop"] is not None]
    assert all(t["n_test"] == 3 and 0 <= t["successes"] <= 3 for t in stopped)
    assert (model["stop"]["noise_floor"] is None) == (not stopped)
    # the confident rule beside the mean's, on the evidence every size records
    confident = model["stop_confident"]
    assert confident["confidence"] == STOP_CONFIDENCE and len(confident["trials"]) == len(
        model["stop"]["trials"]
    )
    sizes = [s for r in json.loads((out / "episodes.json").read_text())["trials"] for s in r["sizes"]]
    assert all(s["evidence"] >= 0 for s in sizes)
    assert "The confident rule (stop once the one-sided" in (out / "suite.md").read_text()
    # sizes 1 and 2 only: no size from 4 on, so no headline calibration error
    assert m.group(10) == "nan" and set(model["calibration"]["per_size"]) == {"1", "2"}
    assert "## The predicted chance of success" in (out / "suite.md").read_text()
    # the simulator's version is part of the result: a new MuJoCo can end a grasp otherwise
    assert summary["mujoco_version"] == mujoco.__version__
    # and so are the numerical libraries' builds, recorded beside it
    from importlib.metadata import version

    assert summary["versions"] == {k: version(k) for k in ("mujoco", "numpy", "scipy", "scikit-learn")}
    assert (
        f"Simulated with MuJoCo {mujoco.__version__} (numpy {version('numpy')}, scipy {version('scipy')}, "
        f"scikit-learn {version('scikit-learn')})." in (out / "suite.md").read_text()
    )
    assert (out / "reliability.png").stat().st_size > 0
    assert (out / "suite.md").read_text().count("## Task `drill`") == 1


def test_trials_of_one_index_share_their_first_demonstration_and_test_poses(tiny):
    out, _ = tiny
    data = json.loads((out / "episodes.json").read_text())
    first = {(r["strategy"], r["trial"]): r["selected"][0]["context"] for r in data["trials"]}
    for k in (0, 1):
        assert first[("random", k)] == first[("greatest_mahalanobis", k)]
    assert first[("random", 0)] != first[("random", 1)]
    for r in data["trials"]:
        assert [s["n_demos"] for s in r["sizes"]] == [1, 2]
        assert all(len(s["status"]) == 3 for s in r["sizes"])
    assert np.asarray(data["tests"]["drill"]["contexts"]).shape == (3, 3)


def test_a_practising_learner_practises_before_each_evaluation_and_is_reported_apart(tiny):
    out, result = tiny
    data = json.loads((out / "episodes.json").read_text())
    by = {(r["strategy"], r["trial"]): r for r in data["trials"]}
    practising, plain = by[("greatest_mahalanobis+practice", 0)], by[("greatest_mahalanobis", 0)]
    assert [s["n_practice"] for s in practising["sizes"]] == [5, 10]
    assert len(practising["practice"]) == 10 and all(
        isinstance(p["success"], bool) for p in practising["practice"]
    )
    # a refused plan was not executed, so it cannot have succeeded; the executed ones are q's evidence
    assert all(p["passed"] or not p["success"] for p in practising["practice"])
    executed = sum(p["passed"] for p in practising["practice"])
    assert practising["sizes"][-1]["evidence"] == executed
    # outcomes are not demonstrations: the same proposals, so the same plans and outcomes
    assert practising["selected"] == plain["selected"]
    assert [s["status"] for s in practising["sizes"]] == [s["status"] for s in plain["sizes"]]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["best"]["strategy"] in ("random", "greatest_mahalanobis")
    assert summary["practice_best"]["strategy"] == "greatest_mahalanobis+practice"
    assert LINE.match(result.output.strip().splitlines()[-1]).group(13) != "nan"


def test_a_rerun_reuses_the_finished_trials(tiny, monkeypatch):
    out, _ = tiny

    def never(job, shared=None):
        raise AssertionError(f"trial {job.strategy} {job.trial} ran again")

    monkeypatch.setattr(suite, "run_suite_trial", never)
    summary = suite.run_suite(
        out, "quick", 0, 1, None, None, False, tasks=("drill",), n_trials=2, n_test=3, sizes=(1, 2),
        paper_strategies=(), grid_step=0.2, n_yaw=2,
    )  # fmt: skip
    assert LINE.match(summary["line"])


def test_a_group_of_trials_records_what_each_trial_records_alone(tiny):
    """Trials sharing their world, check and outcomes (run_trial_group) record exactly what each
    records on its own."""
    from alpromp.experiments.pool import pool_key
    from alpromp.sim.tasks import get_task

    out, _ = tiny
    data = json.loads((out / "episodes.json").read_text())
    settings = dict(tasks=("drill",), n_trials=2, n_test=3, sizes=(1, 2), paper_strategies=())
    p = suite._checked_preset("quick", dict(settings, grid_step=0.2, n_yaw=2))
    key, _ = pool_key(get_task("drill").task_region(), 0.2, 2, 0, "drill")
    pools = {"drill": (str(out / "cache" / f"pool-{key}.h5"), key)}
    jobs = suite._jobs(p, 0, pools, data["tests"], out / "cache" / "suite-trials")
    grouped = {(r["strategy"], r["trial"]): r for r in data["trials"]}
    for job in jobs[:1] + jobs[-1:]:
        assert suite.run_suite_trial(job) == grouped[(job.label, job.trial)]


def test_a_trial_with_another_number_of_practice_trials_is_not_a_cached_one(tiny):
    """The record of a trial is keyed by everything that decides it, --practice-per-size too."""
    from dataclasses import replace

    out, _ = tiny
    data = json.loads((out / "episodes.json").read_text())
    p = suite._checked_preset("quick", dict(tasks=("drill",), n_trials=1, n_test=3, sizes=(1, 2)))
    pools = {"drill": ("pool.h5", "key")}
    job = next(j for j in suite._jobs(p, 0, pools, data["tests"], out / "records") if j.practice)
    assert suite._record_path(out, replace(job, practice=job.practice + 1), "key") != suite._record_path(
        out, job, "key"
    )


def test_the_memoised_check_runs_once_per_plan_and_context():
    from alpromp.experiments.trials import MemoisedCheck

    calls = []

    def check(times, poses, context):
        calls.append(1)
        return None if context[0] > 0 else "refused"

    memo = MemoisedCheck(check)
    times, poses = np.linspace(0, 1, 3), np.zeros((3, 7))
    for ctx in ([0.5, 0, 0], [-0.5, 0, 0], [0.5, 0, 0], [-0.5, 0, 0]):
        memo(times, poses, np.array(ctx))
    assert memo(times, poses, np.array([-0.5, 0, 0])) == "refused" and len(calls) == 2
    assert memo(times, poses + 1e-9, np.array([0.5, 0, 0])) is None and len(calls) == 3


def test_bad_settings_are_clear_errors(tmp_path):
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        suite.run_suite(tmp_path, tasks=("nope",))
    with pytest.raises(ValueError, match="at least 1"):
        suite.run_suite(tmp_path, tasks=("drill",), n_trials=0)
    with pytest.raises(ValueError, match="at least two sizes"):
        suite.run_suite(tmp_path, tasks=("drill",), sizes=(4, 4))
    result = CliRunner().invoke(main, ["experiment", "suite", "--quick", "--full"])
    assert result.exit_code != 0 and "exclude each other" in result.output


def test_a_task_of_planar_height_contexts_runs_through_pool_and_suite(tmp_path):
    """The shelves task (x, y, z, yaw) on a 3 x 2 x 2 x 2 grid, 1 trial, 2 test poses."""
    from alpromp.experiments.pool import DemoPool, build_pool
    from alpromp.sim.tasks import get_task

    region = get_task("shelves").task_region()
    pool = build_pool(region, 0.2, 2, 0, tmp_path, n_jobs=1, progress=False, task="shelves")
    assert pool.context_type == "planar-height" and pool.contexts.shape == (24, 4)
    (path,) = tmp_path.glob("pool-*.h5")
    loaded = DemoPool.load(path)
    assert loaded.context_type == "planar-height" and np.array_equal(loaded.contexts, pool.contexts)
    assert loaded.feasible.tolist() == pool.feasible.tolist() and 0 < pool.feasible.sum() < 24
    shifted = pool.contexts[5] + [0.0, 0.0, 0.0, 2 * np.pi]
    assert loaded.index_of(shifted) == 5
    summary = suite.run_suite(
        tmp_path / "suite", tasks=("shelves",), n_trials=1, n_test=2, sizes=(1, 2), grid_step=0.2, n_yaw=2,
        paper_strategies=(), practice_strategies=(), n_jobs=1, progress=False, cache_dir=tmp_path,
    )  # fmt: skip
    assert summary["line"].startswith("suite: tasks=1 seed=0 trials=1 ")
    assert summary["task_info"]["shelves"]["pool"] == {"contexts": 24, "feasible": int(pool.feasible.sum())}
    episodes = json.loads((tmp_path / "suite" / "episodes.json").read_text())
    assert np.shape(episodes["tests"]["shelves"]["contexts"]) == (2, 4)
    assert all(len(s["context"]) == 4 for r in episodes["trials"] for s in r["selected"])
    assert "## Task `shelves`" in (tmp_path / "suite" / "suite.md").read_text()


def test_the_failure_analysis_counts_executed_plans_and_what_predicts_them():
    """`alpromp experiment failures`: executed plans only (check passed, an outcome), their
    failure share, an AUC of 1 for a score that separates them, and per-pose failure rates."""
    from alpromp.experiments.suite_failures import failure_predictability, failure_table

    tests = [[0.5, 0.0, 0.0], [0.6, 0.1, 1.0], [0.7, -0.1, 2.0], [0.55, 0.05, -1.0]]
    size = {
        "n_demos": 4,
        "status": ["success", "failure", "success", "infeasible"],
        "check_passed": [True, True, True, False],
        "confidence": [0.9, 0.1, 0.8, 0.0],
        "p_success": [0.9, 0.2, 0.95, 0.0],
    }
    trial = {
        "task": "drill",
        "configuration": "default",
        "practice": False,
        "selected": [{"context": c, "demonstrated": True} for c in tests],
        "sizes": [size, {**size, "n_demos": 6}],
    }
    practised = {**trial, "practice": True}
    rows = failure_predictability({"trials": [trial, practised], "tests": {"drill": {"contexts": tests}}})
    band = next(r for r in rows if r["task"] == "drill" and r["demos"] == "4-8")
    assert band["executed"] == 6 and band["failure_share"] == pytest.approx(1 / 3)
    assert band["auc_confidence"] == band["auc_p_success"] == 1.0
    assert band["auc_distance"] == 0.5  # every test pose is a demonstrated one: distance 0
    # the pose that failed failed in its other attempt too: the oracle of its rate separates them
    assert band["auc_pose_rate"] == 1.0
    assert band["pose_rate_max"] == 1.0 and band["worst10_share"] == 1.0
    assert [r["demos"] for r in rows if r["task"] == "all"] == ["4-8"]
    assert failure_table(rows)[0].startswith("| task | demos | executed | physical failures |")


def test_the_pose_error_is_the_runs_own_from_the_teacher_to_every_episode(tmp_path, monkeypatch):
    """``pose_error``: the teacher's placements, the ceiling's replays and the trials' episodes all
    meet it; the default's pool key is unchanged."""
    from alpromp.experiments import pool as pool_module
    from alpromp.sim.tasks import get_task

    exact = suite.teacher_test_poses("drill", 3, 0, n_jobs=1, progress=False, pose_error=(0.0, 0.0))
    assert exact["ceiling"] == 1.0  # a replay on the object exactly where the teacher had it
    far = suite.teacher_test_poses("drill", 3, 0, n_jobs=1, progress=False, pose_error=(0.03, 0.3))
    assert far["ceiling"] < 1.0  # the same poses, replayed 3 cm and 17 deg off
    region = get_task("drill").task_region()
    default_key = pool_module.pool_key(region, 0.2, 2, 0, "drill")[0]
    assert pool_module.pool_key(region, 0.2, 2, 0, "drill", None)[0] == default_key
    assert pool_module.pool_key(region, 0.2, 2, 0, "drill", (0.0, 0.0))[0] != default_key

    errors = []
    real = suite.run_episode

    def recording(times, poses, context, seed, index, world, executor=None):
        errors.append((executor or {}).get("pose_error"))
        return real(times, poses, context, seed, index, world, executor)

    monkeypatch.setattr(suite, "run_episode", recording)
    summary = suite.run_suite(
        tmp_path / "suite", tasks=("drill",), n_trials=1, n_test=2, sizes=(1, 2), grid_step=0.2, n_yaw=2,
        paper_strategies=(), practice_strategies=("greatest_mahalanobis",), practice_per_size=1,
        n_jobs=1, progress=False, cache_dir=tmp_path, pose_error=(0.0, 0.0),
    )  # fmt: skip
    assert errors and set(errors) == {(0.0, 0.0)}  # test poses' replays, test episodes, practice
    assert list(summary["settings"]["pose_error"]) == [0.0, 0.0]
    report = (tmp_path / "suite" / "suite.md").read_text()
    assert "Pose error (`--pose-error`): 0 mm per axis, 0 deg" in report
    with pytest.raises(ValueError, match="pose_error is two standard deviations"):
        suite.run_suite(tmp_path, tasks=("drill",), pose_error=(0.004, -1.0))


def test_the_command_reads_the_pose_error_in_millimetres_and_degrees(monkeypatch, tmp_path):
    seen = {}

    def fake_run_suite(out_dir, preset, seed, n_jobs, scheduler, cache_dir, progress, fresh, **overrides):
        seen.update(overrides)
        return {"line": "suite: ..."}

    monkeypatch.setattr(suite, "run_suite", fake_run_suite)
    ok = CliRunner().invoke(main, ["experiment", "suite", "--pose-error", "8,3", "--out", str(tmp_path)])
    assert ok.exit_code == 0, ok.output
    assert seen["pose_error"] == pytest.approx((0.008, np.deg2rad(3.0)))
    for bad in ("8", "8,x", "8,-3"):
        args = ["experiment", "suite", "--pose-error", bad, "--out", str(tmp_path)]
        result = CliRunner().invoke(main, args)
        assert result.exit_code == 2 and "--pose-error" in result.output
