"""The generalisation study: purity and grasp modes exactly, and a tiny end-to-end run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from alpromp.experiments.generalisation import Settings, grasp_modes, purity, run_generalisation
from alpromp.experiments.trials import run_episode


def test_purity_counts_the_majority_label_of_each_promp():
    assert purity([0, 0, 1, 1, 1], ["a", "b", "c", "c", "c"]) == pytest.approx(4 / 5)
    assert purity([0, 1, 2], ["a", "a", "a"]) == 1.0
    assert purity([0, 0, 0, 0], ["a", "b", "a", "b"]) == 0.5


def test_grasp_modes_split_by_family_and_object_frame_orientation():
    from alpromp.experiments.pool import DemoPool
    from alpromp.formats import Demonstration
    from alpromp.poses import yaw_quaternion

    down = np.array([0.0, 1.0, 0.0, 0.0])  # pointing down, in the object frame
    contexts = np.array([[0.5, 0.0, 0.0], [0.6, 0.1, 1.0], [0.7, 0.0, 0.0], [0.5, 0.1, 0.0]])

    def grasp(ctx, q_obj):  # the same object-frame grasp, seen from the base
        from alpromp.poses import quat_multiply

        pose = np.zeros((2, 7))
        pose[:, :3] = [ctx[0], ctx[1], 0.1]
        pose[:, 3:] = quat_multiply(yaw_quaternion(ctx[2]), q_obj)
        return pose

    turned = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # 90 degrees about z
    from alpromp.poses import quat_multiply

    poses = [
        grasp(contexts[0], down),
        grasp(contexts[1], down),
        grasp(contexts[2], quat_multiply(turned, down)),
    ]
    demos = [
        Demonstration(np.arange(2.0), p, c, grasp_family="top")
        for p, c in zip(poses, contexts[:3], strict=True)
    ]
    pool = DemoPool(contexts, [*demos, None], ["", "", "", "unreachable"])
    labels = grasp_modes(pool, 0.0)
    assert labels[0] == labels[1] != labels[2] and labels[3] == ""


def test_tiny_study_writes_tables_and_headline(tmp_path, monkeypatch):
    """The study's outcome counts are recounted from the episodes themselves: every simulated
    episode's outcome is recorded as it happens (in process, in job order: the curve rows, then
    the active trials, each of n_test episodes with indices 0..n_test-1)."""
    from alpromp.experiments import trials

    episodes = []

    def recorded_episode(*args, **kwargs):
        outcome = run_episode(*args, **kwargs)
        episodes.append((args[4], outcome.status))  # (episode index, status)
        return outcome

    monkeypatch.setattr(trials, "run_episode", recorded_episode)  # the evaluation loop's (run_episodes)
    settings = Settings(
        pool_seed=0,
        test_seed=1,
        grid_step=0.15,
        n_yaw=2,
        n_test=3,
        n_orders=1,
        curve=(4, 0),
        ablation_at=(0,),
        gmd_demos=4,
    )
    summary = run_generalisation(tmp_path, settings, n_jobs=1, progress=False)
    h = summary["headline"]
    assert set(h) == {"all_demos_success", "gmd25_success", "paper_all_demos_success", "n_promps_all"}
    assert all(0.0 <= h[k] <= 1.0 for k in ("all_demos_success", "gmd25_success", "paper_all_demos_success"))
    n_all = summary["pool"]["feasible"]
    for name in ("paper-first-executor", "paper", "fixed-prior", "object-frame", "default"):
        entry = summary["ablation"][name][str(n_all)]
        assert 1 <= entry["n_promps"]["median"] <= n_all
        assert 0.0 < entry["mode_purity"]["median"] <= 1.0
    runs = summary["rows"] + summary["active_trials"]
    assert len(episodes) == len(runs) * settings.n_test
    for k, run in enumerate(runs):
        mine = episodes[k * settings.n_test : (k + 1) * settings.n_test]
        assert [i for i, _ in mine] == list(range(settings.n_test)), run["name"]
        statuses = [status for _, status in mine]
        assert {s: run[s] for s in ("success", "failure", "infeasible")} == {
            s: statuses.count(s) for s in ("success", "failure", "infeasible")
        }, run["name"]
        assert run["success_rate"] == statuses.count("success") / settings.n_test
        assert sum(run["reasons"].values()) == settings.n_test - statuses.count("success")
    on_disk = json.loads((tmp_path / "generalisation.json").read_text())
    assert on_disk["headline"] == h
    report = (tmp_path / "generalisation.md").read_text()
    assert "contextual-promp" in report and "nearest-demonstration" in report
    assert (tmp_path / "generalisation_curves.png").read_bytes()[:4] == b"\x89PNG"
