"""Context mapping g and the grasp-pose GMM (Sec. III-D): transforms checked by Monte Carlo and scipy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from alpromp.context import (
    GraspPoseGMM,
    context_affine,
    object_poses,
    to_base_frame,
    to_object_frame,
    wrap_yaw,
)
from conftest import build_gmm, random_contexts


def hamilton(q, p):
    """Scalar-first Hamilton product (vector form), broadcasting over leading axes."""
    a, u = q[..., :1], q[..., 1:]
    b, v = p[..., :1], p[..., 1:]
    return np.concatenate(
        [a * b - np.sum(u * v, axis=-1, keepdims=True), a * v + b * u + np.cross(u, v)], axis=-1
    )


def scipy_to_base(poses, context, height):
    """g(eta) applied to object-frame poses ``(N, 7)`` with scipy and the product above."""
    x, y, yaw = context
    rot = Rotation.from_euler("z", yaw)
    qz = rot.as_quat()
    pos = rot.apply(poses[:, :3]) + np.array([x, y, height])
    return np.concatenate([pos, hamilton(np.r_[qz[3], qz[:3]], poses[:, 3:])], axis=1)


def test_wrap_yaw():
    y = np.array([-np.pi, np.pi, 3 * np.pi / 2, -7.0, 0.3])
    w = wrap_yaw(y)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(y), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(y), atol=1e-12)


def test_base_and_object_frame_round_trip_and_scipy():
    rng = np.random.default_rng(0)
    ctx = random_contexts(rng, 20)
    q = Rotation.random(20, random_state=1).as_quat()
    ee = np.concatenate([rng.normal(0, 0.1, (20, 3)), q[:, 3:], q[:, :3]], axis=1)
    base = to_base_frame(ee, ctx, 0.05)
    for i in range(20):
        np.testing.assert_allclose(base[i], scipy_to_base(ee[i : i + 1], ctx[i], 0.05)[0], atol=1e-12)
    np.testing.assert_allclose(to_object_frame(base, ctx, 0.05), ee, atol=1e-12)
    obj = object_poses(ctx, 0.05)
    np.testing.assert_allclose(obj[:, :3], np.column_stack([ctx[:, :2], np.full(20, 0.05)]))


def test_context_affine_is_g():
    rng = np.random.default_rng(1)
    ctx = random_contexts(rng, 6)
    a, b = context_affine(ctx, 0.1)
    raw = rng.normal(size=(6, 7))  # affine map holds for any 7-vector, unit quaternion or not
    np.testing.assert_allclose(np.einsum("cij,cj->ci", a, raw) + b, to_base_frame(raw, ctx, 0.1), atol=1e-12)
    for i in range(6):
        np.testing.assert_allclose(a[i] @ a[i].T, np.eye(7), atol=1e-12)  # orthogonal


def test_transformed_gmm_matches_monte_carlo():
    """Covariances of transformed samples agree with A Sigma A^T within sampling error."""
    rng = np.random.default_rng(2)
    gmm = build_gmm(rng, 2, object_height=0.07)
    n = 40_000
    for ctx in random_contexts(rng, 3):
        means, covs = gmm.in_base_frame(ctx)
        assert means.shape == (1, 2, 7) and covs.shape == (1, 2, 7, 7)
        for r in range(2):
            samples = rng.multivariate_normal(gmm.means_[r], gmm.covariances_[r], n)
            moved = scipy_to_base(samples, ctx, 0.07)
            emp_mean, emp_cov = moved.mean(axis=0), np.cov(moved.T)
            sd = np.sqrt(np.diag(covs[0, r]))
            assert np.all(np.abs(emp_mean - means[0, r]) < 5 * sd / np.sqrt(n))
            tol = 5 * np.sqrt((np.outer(sd, sd) ** 2 + covs[0, r] ** 2) / n)
            assert np.all(np.abs(emp_cov - covs[0, r]) < tol)
            # and the untransformed covariance would fail (the test can fail)
            assert np.any(np.abs(emp_cov - gmm.covariances_[r]) > tol)


def test_base_frame_means_equals_in_base_frame():
    rng = np.random.default_rng(3)
    gmm = build_gmm(rng, 3)
    ctx = random_contexts(rng, 50)
    np.testing.assert_allclose(gmm.base_frame_means(ctx), gmm.in_base_frame(ctx)[0], atol=1e-14)


def make_grasps(rng, n_per, centres):
    """Object-frame grasp poses around given (position, rotation) centres, random signs."""
    out = []
    for pos, rot in centres:
        r = rot * Rotation.from_rotvec(rng.normal(0, 0.05, (n_per, 3)))
        q = r.as_quat()
        q = np.concatenate([q[:, 3:], q[:, :3]], axis=1) * np.where(rng.random(n_per) < 0.5, -1, 1)[:, None]
        out.append(np.concatenate([pos + rng.normal(0, 0.005, (n_per, 3)), q], axis=1))
    return np.vstack(out)


def test_gmm_bic_selects_components_and_aligns_signs():
    rng = np.random.default_rng(4)
    centres = [
        (np.array([0.0, 0.0, 0.1]), Rotation.from_euler("x", np.pi)),
        (np.array([0.08, 0.0, 0.03]), Rotation.from_euler("y", np.pi / 2)),
        (np.array([-0.08, 0.0, 0.03]), Rotation.from_euler("y", -np.pi / 2)),
    ]
    grasps = make_grasps(rng, 60, centres)
    ctx = random_contexts(rng, len(grasps))
    base = to_base_frame(grasps, ctx, 0.05)
    gmm = GraspPoseGMM(max_components=5, object_height=0.05).fit(base, ctx)
    assert gmm.n_components_ == 3
    found = sorted(np.round(gmm.means_[:, 0], 2).tolist())
    np.testing.assert_allclose(found, [-0.08, 0.0, 0.08], atol=0.01)
    np.testing.assert_allclose(gmm.weights_.sum(), 1.0)
    # one cluster with random quaternion signs is still one component
    single = GraspPoseGMM(max_components=4).fit_object_frame(make_grasps(rng, 80, centres[:1]))
    assert single.n_components_ == 1


def test_gmm_serialisation_round_trip_is_exact():
    rng = np.random.default_rng(5)
    gmm = GraspPoseGMM(max_components=3, reg_covar=1e-5, criterion="aic", object_height=0.02, seed=7)
    gmm.fit_object_frame(make_grasps(rng, 30, [(np.zeros(3), Rotation.identity())]))
    back = GraspPoseGMM.from_dict(json.loads(json.dumps(gmm.to_dict())))
    for name in ("weights_", "means_", "covariances_"):
        np.testing.assert_array_equal(getattr(back, name), getattr(gmm, name))
    assert back.n_components_ == gmm.n_components_
    assert (back.reg_covar, back.criterion, back.object_height, back.seed) == (1e-5, "aic", 0.02, 7)
    ctx = random_contexts(rng, 4)
    for a, b in zip(back.in_base_frame(ctx), gmm.in_base_frame(ctx), strict=True):
        np.testing.assert_array_equal(a, b)
    unfitted = GraspPoseGMM.from_dict(json.loads(json.dumps(GraspPoseGMM().to_dict())))
    assert not hasattr(unfitted, "means_")


def test_context_bad_input():
    gmm = build_gmm(np.random.default_rng(6), 1)
    with pytest.raises(ValueError, match=r"shape \(C, 3\)"):
        object_poses(np.zeros((2, 4)))
    with pytest.raises(ValueError, match="NaN or inf"):
        gmm.in_base_frame([0.5, np.inf, 0.0])
    with pytest.raises(ValueError, match="not fitted"):
        GraspPoseGMM().in_base_frame([0.5, 0.0, 0.0])
    with pytest.raises(ValueError, match="criterion"):
        GraspPoseGMM(criterion="x").fit_object_frame(np.tile([0, 0, 0, 1.0, 0, 0, 0], (4, 1)))
    with pytest.raises(ValueError, match="2 grasp poses but 3 contexts"):
        GraspPoseGMM().fit(np.tile([0, 0, 0, 1.0, 0, 0, 0], (2, 1)), np.zeros((3, 3)))
    with pytest.raises(ValueError, match="zero quaternion"):
        GraspPoseGMM().fit_object_frame(np.zeros((3, 7)))
    with pytest.raises(ValueError, match="not a unit quaternion"):
        to_object_frame([[0, 0, 0, 2.0, 0, 0, 0]], [[0.5, 0, 0]])


def test_start_pose_model_is_the_start_seen_from_each_object(rng):
    """Means: the exact pose composition; covariances: a Monte-Carlo estimate of the mapped spread."""
    from alpromp.context import StartPoseModel, object_poses
    from alpromp.poses import compose, invert

    start = np.array([0.45, 0.02, 0.25, 0.0, 0.0, 1.0, 0.0])
    noisy = np.tile(start, (400, 1))
    noisy[:, :3] += rng.normal(0, 0.01, (400, 3))
    noisy[:, 3:] += rng.normal(0, 0.01, (400, 4))
    noisy[:, 3:] /= np.linalg.norm(noisy[:, 3:], axis=1, keepdims=True)
    model = StartPoseModel(object_height=-0.1).fit(noisy)
    ctx = random_contexts(rng, 5)
    means, covs = model.condition_poses(ctx)
    assert means.shape == (5, 1, 7) and covs.shape == (5, 1, 7, 7)
    seen = compose(invert(object_poses(ctx, -0.1)), model.mean_[None])
    np.testing.assert_allclose(means[:, 0], seen, atol=1e-12)
    for c in range(5):  # every noisy start, moved into the object frame, has the mapped spread
        moved = compose(invert(object_poses(ctx[c : c + 1], -0.1)), noisy)
        empirical = np.cov(moved.T, bias=True) + model.reg_covar * np.eye(7)
        np.testing.assert_allclose(covs[c, 0], empirical, atol=2e-5)
    with pytest.raises(ValueError, match="not fitted"):
        StartPoseModel().condition_poses(ctx)
