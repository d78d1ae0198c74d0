"""Baseline planners: nearest demonstration and movement_primitives' contextual ProMP (synthetic data)."""

from __future__ import annotations

import numpy as np
import pytest

from alpromp.context import PlanarContextMap
from alpromp.experiments.baselines import ContextualProMP, NearestDemonstration, context_features
from alpromp.poses import quat_multiply, yaw_quaternion
from conftest import smooth_pose_trajectory

pytest.importorskip("gmr")
pytest.importorskip("movement_primitives")

DOWN = np.array([0.0, 1.0, 0.0, 0.0])  # gripper pointing down (rotation by pi about x)
START = np.array([0.3, 0.0, 0.5])


def assert_poses_equal(a: np.ndarray, b: np.ndarray, atol: float = 1e-9) -> None:
    """Poses equal up to the sign of each quaternion."""
    assert a.shape == b.shape
    np.testing.assert_allclose(a[..., :3], b[..., :3], atol=atol)
    sign = np.where(np.sum(a[..., 3:] * b[..., 3:], axis=-1) < 0, -1.0, 1.0)
    np.testing.assert_allclose(a[..., 3:] * sign[..., None], b[..., 3:], atol=atol)


def assert_unit_continuous(poses: np.ndarray) -> None:
    np.testing.assert_allclose(np.linalg.norm(poses[:, 3:], axis=1), 1.0, atol=1e-12)
    assert np.all(np.sum(poses[1:, 3:] * poses[:-1, 3:], axis=1) >= 0)


def random_demos(rng: np.random.Generator, n: int) -> tuple[np.ndarray, list, list]:
    contexts = np.column_stack([rng.uniform(0.4, 0.7, n), rng.uniform(-0.2, 0.2, n), rng.uniform(-1, 1, n)])
    poses = [smooth_pose_trajectory(rng, int(rng.integers(30, 50))) for _ in range(n)]
    times = [np.linspace(0.0, rng.uniform(1.0, 2.0), len(p)) for p in poses]
    return contexts, times, poses


def line_demos(
    rng: np.random.Generator, contexts: np.ndarray, flip_every: int = 0
) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Straight lines from a fixed start to a goal ``(x, y, 0.1)`` with a fixed orientation."""
    times, poses = [], []
    for i, c in enumerate(contexts):
        duration = rng.uniform(1.4, 1.6)
        t = np.linspace(0.0, duration, int(rng.integers(60, 90)))
        s = (t / duration)[:, None]
        pos = START + (np.array([c[0], c[1], 0.1]) - START) * s
        q = np.tile(DOWN, (len(t), 1))
        if flip_every and i % flip_every == 1:
            q = -q  # the same rotation in the other hemisphere
        times.append(t)
        poses.append(np.hstack([pos, q]))
    return times, poses


# --------------------------------------------------------------------------- nearest demonstration
@pytest.fixture
def nearest_fitted() -> tuple[NearestDemonstration, np.ndarray, list, list]:
    rng = np.random.default_rng(3)
    contexts, times, poses = random_demos(rng, 5)
    return NearestDemonstration(object_height=0.02).fit(times, poses, contexts), contexts, times, poses


def test_nearest_at_demonstrated_context_returns_the_demonstration(nearest_fitted):
    model, contexts, times, poses = nearest_fitted
    for i in range(len(contexts)):
        t, p = model.plan(contexts[i])
        np.testing.assert_array_equal(t, times[i])
        assert_poses_equal(p, poses[i])
        assert_unit_continuous(p)


def test_nearest_translation_moves_the_end_and_keeps_the_start(nearest_fitted):
    model, contexts, times, poses = nearest_fitted
    dx, dy = 0.01, -0.015
    t, p = model.plan(contexts[2] + [dx, dy, 0.0])
    np.testing.assert_array_equal(t, times[2])
    assert_poses_equal(p[0], poses[2][0])
    expected_end = poses[2][-1].copy()
    expected_end[:2] += [dx, dy]
    assert_poses_equal(p[-1], expected_end)
    assert_unit_continuous(p)


def test_nearest_yaw_rotates_the_end_about_the_object(nearest_fitted):
    model, contexts, times, poses = nearest_fitted
    dyaw = 0.1
    new = contexts[1] + [0.0, 0.0, dyaw]
    t, p = model.plan(new)
    g = PlanarContextMap(0.02)
    end_obj = g.to_object_frame(poses[1][-1], contexts[1])
    assert_poses_equal(p[-1], g.to_base_frame(end_obj, new)[0])
    # the same, by hand: rotate the grasp offset and the orientation about the object's z axis
    offset = poses[1][-1, :2] - contexts[1, :2]
    rot = np.array([[np.cos(dyaw), -np.sin(dyaw)], [np.sin(dyaw), np.cos(dyaw)]])
    np.testing.assert_allclose(p[-1, :2], contexts[1, :2] + rot @ offset, atol=1e-9)
    np.testing.assert_allclose(p[-1, 2], poses[1][-1, 2], atol=1e-9)
    assert_poses_equal(p[-1:, 3:], quat_multiply(yaw_quaternion(dyaw), poses[1][-1, 3:])[None])
    assert_poses_equal(p[0], poses[1][0])
    assert_unit_continuous(p)


def test_nearest_picks_the_nearest_demonstration():
    rng = np.random.default_rng(4)
    contexts = np.array([[0.4, -0.1, 0.0], [0.6, 0.1, 0.5]])
    _, times, poses = random_demos(rng, 2)
    model = NearestDemonstration().fit(times, poses, contexts)
    query = np.array([0.58, 0.12, 0.4])
    assert model.nearest(query) == 1
    t, p = model.plan(query)
    np.testing.assert_array_equal(t, times[1])
    assert len(p) == len(poses[1])
    # yaw is wrapped: 2 pi + 0.5 is the second demonstration's yaw
    assert model.nearest([0.5, 0.0, 0.5 + 2 * np.pi]) == 1
    # with a large yaw weight, the yaw decides
    heavy = NearestDemonstration(yaw_weight=10.0).fit(times, poses, contexts)
    assert heavy.nearest([0.58, 0.12, 0.0]) == 0
    np.testing.assert_allclose(heavy.distances([0.4, -0.1, 0.0]), [0.0, np.sqrt(0.08 + 25.0)])


def test_nearest_blend_is_smooth_and_monotone(nearest_fitted):
    model, contexts, times, poses = nearest_fitted
    query = contexts[0] + [0.02, 0.0, 0.0]
    assert model.nearest(query) == 0
    t, p = model.plan(query)
    phase = (t - t[0]) / (t[-1] - t[0])
    dx = p[:, 0] - poses[0][:, 0]
    np.testing.assert_allclose(dx[phase <= 0.1], 0.0, atol=1e-12)
    np.testing.assert_allclose(dx[phase >= 0.6], 0.02, atol=1e-12)
    assert np.any((dx > 1e-4) & (dx < 0.02 - 1e-4))  # a gradual blend in between
    assert np.all(np.diff(dx) >= -1e-12)


def test_nearest_bad_input_raises():
    rng = np.random.default_rng(5)
    contexts, times, poses = random_demos(rng, 3)
    with pytest.raises(ValueError, match="not fitted"):
        NearestDemonstration().plan(contexts[0])
    with pytest.raises(ValueError, match="contexts"):
        NearestDemonstration().fit(times, poses, contexts[:, :2])
    with pytest.raises(ValueError, match=r"takes \(times, poses, contexts\).*earlier versions"):
        NearestDemonstration().fit(contexts, times, poses)
    with pytest.raises(ValueError, match="3 contexts"):
        NearestDemonstration().fit(times[:2], poses, contexts)
    with pytest.raises(ValueError, match="poses"):
        NearestDemonstration().fit(times, [p[:, :6] for p in poses], contexts)
    with pytest.raises(ValueError, match="times"):
        NearestDemonstration().fit([t[:-1] for t in times], poses, contexts)
    bad = [p.copy() for p in poses]
    bad[1][:, 3:] *= 2.0
    with pytest.raises(ValueError, match="unit quaternion"):
        NearestDemonstration().fit(times, bad, contexts)
    with pytest.raises(ValueError, match="blend"):
        NearestDemonstration(blend=(0.6, 0.1)).fit(times, poses, contexts)
    with pytest.raises(ValueError, match="yaw_weight"):
        NearestDemonstration(yaw_weight=-1.0).fit(times, poses, contexts)
    model = NearestDemonstration().fit(times, poses, contexts)
    with pytest.raises(ValueError, match="context"):
        model.plan([0.5, 0.0])
    with pytest.raises(ValueError, match="context"):
        model.plan(contexts[:2])


# --------------------------------------------------------------------------- contextual ProMP
def train_and_test_contexts(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    train = np.column_stack([rng.uniform(0.4, 0.7, n), rng.uniform(-0.2, 0.2, n), np.zeros(n)])
    test = np.column_stack([rng.uniform(0.45, 0.65, 5), rng.uniform(-0.15, 0.15, 5), np.zeros(5)])
    return train, test


def test_contextual_promp_generalises_linear_demonstrations():
    rng = np.random.default_rng(0)
    contexts, held_out = train_and_test_contexts(rng, 15)
    times, poses = line_demos(rng, contexts, flip_every=3)
    model = ContextualProMP().fit(times, poses, contexts)
    assert model.n_components_ == 3
    assert model.weights_.shape == (15, 140)
    mean_duration = np.mean([t[-1] for t in times])
    for c in held_out:
        t, p = model.plan(c)
        assert p.shape == (len(t), 7)
        np.testing.assert_allclose(t[-1], mean_duration)
        np.testing.assert_allclose(np.diff(t), 0.01, rtol=0.05)
        goal = np.array([c[0], c[1], 0.1])
        assert np.linalg.norm(p[-1, :3] - goal) < 3e-3
        assert np.linalg.norm(p[0, :3] - START) < 3e-3
        assert_unit_continuous(p)
        np.testing.assert_allclose(np.abs(p[:, 3:] @ DOWN), 1.0, atol=1e-6)


def test_contextual_promp_is_reproducible_and_reduces_components():
    rng = np.random.default_rng(1)
    contexts, held_out = train_and_test_contexts(rng, 10)
    times, poses = line_demos(rng, contexts)
    a = ContextualProMP(seed=7).fit(times, poses, contexts)
    b = ContextualProMP(seed=7).fit(times, poses, contexts)
    assert a.n_components_ == 2  # 10 demonstrations: at most 10 // 5 components
    np.testing.assert_array_equal(a.plan(held_out[0])[1], b.plan(held_out[0])[1])
    goal = np.array([held_out[0, 0], held_out[0, 1], 0.1])
    assert np.linalg.norm(a.plan(held_out[0])[1][-1, :3] - goal) < 3e-3
    few = ContextualProMP(n_basis=10).fit(times[:4], poses[:4], contexts[:4])
    assert few.n_components_ == 1
    assert few.n_iter_ == 0
    t, p = few.plan(held_out[0], rate_hz=50.0)
    np.testing.assert_allclose(np.diff(t), 0.02, rtol=0.05)
    assert_unit_continuous(p)


def test_context_features():
    f = context_features([[0.5, -0.1, np.pi / 2], [0.4, 0.2, -np.pi]])
    np.testing.assert_allclose(f, [[0.5, -0.1, 0.0, 1.0], [0.4, 0.2, -1.0, 0.0]], atol=1e-15)


def test_contextual_promp_bad_input_raises():
    rng = np.random.default_rng(2)
    contexts, _ = train_and_test_contexts(rng, 6)
    times, poses = line_demos(rng, contexts)
    with pytest.raises(ValueError, match="not fitted"):
        ContextualProMP().plan(contexts[0])
    with pytest.raises(ValueError, match="contexts"):
        ContextualProMP().fit(times, poses, contexts[:, :2])
    with pytest.raises(ValueError, match=r"takes \(times, poses, contexts\).*earlier versions"):
        ContextualProMP().fit(contexts, times, poses)
    with pytest.raises(ValueError, match="contexts"):
        ContextualProMP().fit([], [], np.zeros((0, 3)))
    with pytest.raises(ValueError, match="6 contexts"):
        ContextualProMP().fit(times, poses[:5], contexts)
    with pytest.raises(ValueError, match="poses"):
        ContextualProMP().fit(times, [p[:, :3] for p in poses], contexts)
    with pytest.raises(ValueError, match="times"):
        ContextualProMP().fit([t[::-1] for t in times], poses, contexts)
    with pytest.raises(ValueError, match="n_basis"):
        ContextualProMP(n_basis=0).fit(times, poses, contexts)
    with pytest.raises(ValueError, match="n_components"):
        ContextualProMP(n_components=0).fit(times, poses, contexts)
    with pytest.raises(ValueError, match="reg_covar"):
        ContextualProMP(reg_covar=0.0).fit(times, poses, contexts)
    model = ContextualProMP(n_basis=8).fit(times, poses, contexts)
    with pytest.raises(ValueError, match="context"):
        model.plan([0.5, 0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match="rate_hz"):
        model.plan(contexts[0], rate_hz=0.0)


def test_nearest_with_a_check_tries_the_next_nearest_demonstration(nearest_fitted):
    planner, contexts, times, poses = nearest_fitted
    c = contexts[2] + np.array([0.01, 0.0, 0.0])
    order = np.argsort(planner.distances(c))
    plans = [planner._moved_copy(int(i), c, planner.blend) for i in order]
    np.testing.assert_array_equal(planner.plan(c)[1], plans[0][1])
    refused = []

    def refuse_twice(t, p, ctx):
        refused.append(p)
        return "no" if len(refused) <= 2 else None

    np.testing.assert_array_equal(planner.plan(c, check=refuse_twice)[1], plans[2][1])
    np.testing.assert_array_equal(planner.plan(c, check=lambda *a: "no", max_tries=3)[1], plans[0][1])
    with pytest.raises(ValueError, match="max_tries"):
        planner.plan(c, check=lambda *a: None, max_tries=0)
