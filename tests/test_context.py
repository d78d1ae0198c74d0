"""Context mapping g and the grasp-pose GMM (Sec. III-D): transforms checked by Monte Carlo and scipy."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.via_points import GraspPoseGMM
from conftest import build_gmm, random_contexts, random_spd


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
    w = PlanarContextMap.wrap_yaw(y)
    assert np.all((w >= -np.pi) & (w < np.pi))
    np.testing.assert_allclose(np.cos(w), np.cos(y), atol=1e-12)
    np.testing.assert_allclose(np.sin(w), np.sin(y), atol=1e-12)


def test_object_poses_rotation_and_quaternion_are_scipys():
    rng = np.random.default_rng(10)
    ctx = random_contexts(rng, 30)
    g = PlanarContextMap(object_height=-0.1)
    rot = Rotation.from_euler("z", ctx[:, 2, None])
    np.testing.assert_allclose(g.rotation(ctx[:, 2]), rot.as_matrix(), atol=1e-15)
    np.testing.assert_allclose(g.rotation(ctx[0, 2]), rot[0].as_matrix(), atol=1e-15)  # a scalar yaw
    q = rot.as_quat()  # scalar-last, qw >= 0 for |yaw| <= pi as ours
    np.testing.assert_allclose(g.quaternion(ctx[:, 2]), np.c_[q[:, 3], q[:, :3]], atol=1e-15)
    poses = g.object_poses(ctx)
    np.testing.assert_allclose(poses[:, :3], np.c_[ctx[:, :2], np.full(30, -0.1)])
    np.testing.assert_array_equal(g.origins(ctx), poses[:, :3])
    np.testing.assert_allclose(poses[:, 3:], np.c_[q[:, 3], q[:, :3]], atol=1e-15)


def test_base_and_object_frame_round_trip_and_scipy():
    rng = np.random.default_rng(0)
    ctx = random_contexts(rng, 20)
    q = Rotation.random(20, random_state=1).as_quat()
    ee = np.concatenate([rng.normal(0, 0.1, (20, 3)), q[:, 3:], q[:, :3]], axis=1)
    g = PlanarContextMap(0.05)
    base = g.to_base_frame(ee, ctx)
    for i in range(20):
        np.testing.assert_allclose(base[i], scipy_to_base(ee[i : i + 1], ctx[i], 0.05)[0], atol=1e-12)
    np.testing.assert_allclose(g.to_object_frame(base, ctx), ee, atol=1e-12)
    # one context broadcasts over a trajectory
    traj = g.to_base_frame(ee, ctx[3])
    np.testing.assert_allclose(traj, scipy_to_base(ee, ctx[3], 0.05), atol=1e-12)
    # the height matters (the test can fail)
    assert not np.allclose(PlanarContextMap(0.0).to_base_frame(ee, ctx), base)


def test_context_affine_is_g():
    rng = np.random.default_rng(1)
    ctx = random_contexts(rng, 6)
    g = PlanarContextMap(0.1)
    a, b = g.affine(ctx)
    raw = rng.normal(size=(6, 7))  # affine map holds for any 7-vector, unit quaternion or not
    np.testing.assert_allclose(np.einsum("cij,cj->ci", a, raw) + b, g.to_base_frame(raw, ctx), atol=1e-12)
    for i in range(6):
        np.testing.assert_allclose(a[i] @ a[i].T, np.eye(7), atol=1e-12)  # orthogonal


def test_apply_affine_is_the_affine_form_for_every_pair():
    """The written-out products (the fast path's means) against A v + b and scipy's composition."""
    rng = np.random.default_rng(11)
    ctx = random_contexts(rng, 40)
    g = PlanarContextMap(-0.07)
    vectors = rng.normal(size=(5, 7))
    out = g.apply_affine(vectors, ctx)
    a, b = g.affine(ctx)
    assert out.shape == (40, 5, 7)
    np.testing.assert_allclose(out, np.einsum("cij,rj->cri", a, vectors) + b[:, None], atol=1e-15)
    unit = vectors.copy()
    unit[:, 3:] /= np.linalg.norm(unit[:, 3:], axis=1, keepdims=True)
    for c in range(40):
        np.testing.assert_allclose(
            g.apply_affine(unit, ctx[c])[0], scipy_to_base(unit, ctx[c], -0.07), atol=1e-12
        )


def test_quaternion_block_is_the_yaw_generator_expansion():
    rng = np.random.default_rng(12)
    yaws = rng.uniform(-np.pi, np.pi, 25)
    a, _ = PlanarContextMap().affine(np.c_[np.zeros((25, 2)), yaws])
    gen = PlanarContextMap.YAW_GENERATOR
    expected = np.cos(yaws / 2)[:, None, None] * np.eye(4) + np.sin(yaws / 2)[:, None, None] * gen
    np.testing.assert_allclose(a[:, 3:, 3:], expected, atol=1e-15)
    q = rng.normal(size=4)
    np.testing.assert_allclose(gen @ q, hamilton(np.array([0.0, 0.0, 0.0, 1.0]), q), atol=1e-15)
    with pytest.raises(ValueError):
        gen[0, 0] = 1.0  # a shared constant is read-only


def _trig_basis(theta, degree):
    cols = [np.ones_like(theta)]
    for m in range(1, degree + 1):
        cols += [np.cos(m * theta), np.sin(m * theta)]
    return np.stack(cols, axis=-1)


@pytest.mark.parametrize("which", ["entries", "det"])
def test_trigonometric_degrees_of_the_map(which):
    """What acquisition's fast paths assume: in theta = yaw / 2 the entries of A have degree
    max(PLANE_FREQUENCIES) = 2 and det(A Sigma A^T + S) degree 2 * sum(PLANE_FREQUENCIES) = 8 --
    exactly (fitted through more nodes, the fit reproduces other yaws; one degree less does not)."""
    rng = np.random.default_rng(13)
    freqs = PlanarContextMap.PLANE_FREQUENCIES
    degree = max(freqs) if which == "entries" else 2 * sum(freqs)
    sigma, s = random_spd(rng, 7, cond=1e3), random_spd(rng, 7, cond=1e3)  # anisotropic: all frequencies

    def values(theta):
        a, _ = PlanarContextMap().affine(np.c_[np.zeros((len(theta), 2)), 2.0 * theta])
        if which == "entries":
            return a.reshape(len(theta), -1)
        return np.linalg.det(a @ sigma @ np.swapaxes(a, 1, 2) + s)[:, None]

    nodes = np.linspace(0.0, 2 * np.pi, 4 * degree + 3, endpoint=False)
    test = rng.uniform(0.0, 2 * np.pi, 20)
    errors = []
    for d in (degree, degree - 1):
        coef = np.linalg.lstsq(_trig_basis(nodes, d), values(nodes), rcond=None)[0]
        errors.append(np.abs(_trig_basis(test, d) @ coef - values(test)).max() / np.abs(values(test)).max())
    assert errors[0] < 1e-10
    assert errors[1] > 1e-6


def test_parse_contexts():
    parse = PlanarContextMap.parse
    np.testing.assert_array_equal(parse("0.5, -0.1, 0.25"), [0.5, -0.1, 0.25])
    np.testing.assert_array_equal(parse("0.5 -0.1\t0.25"), [0.5, -0.1, 0.25])
    np.testing.assert_array_equal(parse([0.5, -0.1, 0.25]), [0.5, -0.1, 0.25])
    assert parse([0, 0, np.pi])[2] == -np.pi
    np.testing.assert_allclose(parse("0 0 4.0")[2], 4.0 - 2 * np.pi)
    assert parse([0, 0, 3.0])[2] == 3.0  # a yaw in [-pi, pi) is kept exactly
    with pytest.raises(ValueError, match=r"--context: cannot parse context '0\.5,x,0'"):
        parse("0.5,x,0", source="--context")
    with pytest.raises(ValueError, match="cannot parse context"):
        parse("0_0.25, 0, 0")
    with pytest.raises(ValueError, match=r"context must have 3 values \(x, y, yaw\), got 2"):
        parse("0.5, 0")
    with pytest.raises(ValueError, match="three numbers"):
        parse(["a", 0, 0])
    with pytest.raises(ValueError, match="non-finite"):
        parse([0.5, np.nan, 0.0])


def test_object_height_is_checked_and_the_map_is_a_value():
    assert PlanarContextMap(-0.1) == PlanarContextMap(object_height=-0.1)
    assert isinstance(PlanarContextMap(np.int64(1)).object_height, float)
    for bad in (float("nan"), np.inf, "0.1", True, None):
        with pytest.raises(ValueError, match="object_height must be a finite number"):
            PlanarContextMap(bad)
    with pytest.raises(AttributeError):
        PlanarContextMap().object_height = 1.0


def test_task_region_membership_with_tolerance_and_wrapping():
    full = TaskRegion(x=(0.4, 0.8), y=(-0.2, 0.2))
    part = TaskRegion(x=(0.4, 0.8), y=(-0.2, 0.2), yaw=(-0.5, 0.5))
    ctx = np.array(
        [[0.6, 0.0, 3.0], [0.81, 0.0, 0.0], [0.6, -0.21, 0.0], [0.6, 0.0, 0.52], [0.6, 0.0, 2 * np.pi]]
    )
    np.testing.assert_array_equal(full.contains(ctx), [True, False, False, True, True])
    np.testing.assert_array_equal(part.contains(ctx), [False, False, False, False, True])
    np.testing.assert_array_equal(part.contains(ctx, tolerance=(0.02, 0.05)), [False, True, True, True, True])
    grid = part.grid(0.1, 5)
    assert len(grid) == 5 * 5 * 5 and part.contains(grid).all()
    np.testing.assert_allclose(np.unique(grid[:, 2]), np.linspace(-0.5, 0.5, 5))
    yaws = np.unique(full.grid(0.1, 8)[:, 2])
    np.testing.assert_allclose(yaws, -np.pi + np.arange(8) * np.pi / 4)
    sample = full.sample(200, np.random.default_rng(0))
    assert full.contains(sample).all() and np.all((sample[:, 2] >= -np.pi) & (sample[:, 2] < np.pi))
    np.testing.assert_allclose(part.project([[0.9, 0.3, 0.6 + 2 * np.pi]]), [[0.8, 0.2, 0.5]])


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
    base = PlanarContextMap(0.05).to_base_frame(grasps, ctx)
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
        PlanarContextMap().object_poses(np.zeros((2, 4)))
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
        PlanarContextMap().to_object_frame([[0, 0, 0, 2.0, 0, 0, 0]], [[0.5, 0, 0]])


def test_start_pose_model_is_the_start_seen_from_each_object(rng):
    """Means: the exact pose composition; covariances: a Monte-Carlo estimate of the mapped spread."""
    from alpromp.poses import compose, invert
    from alpromp.via_points import StartPoseModel

    start = np.array([0.45, 0.02, 0.25, 0.0, 0.0, 1.0, 0.0])
    noisy = np.tile(start, (400, 1))
    noisy[:, :3] += rng.normal(0, 0.01, (400, 3))
    noisy[:, 3:] += rng.normal(0, 0.01, (400, 4))
    noisy[:, 3:] /= np.linalg.norm(noisy[:, 3:], axis=1, keepdims=True)
    model = StartPoseModel(object_height=-0.1).fit(noisy)
    ctx = random_contexts(rng, 5)
    means, covs = model.condition_poses(ctx)
    assert means.shape == (5, 1, 7) and covs.shape == (5, 1, 7, 7)
    seen = compose(invert(PlanarContextMap(-0.1).object_poses(ctx)), model.mean_[None])
    np.testing.assert_allclose(means[:, 0], seen, atol=1e-12)
    for c in range(5):  # every noisy start, moved into the object frame, has the mapped spread
        moved = compose(invert(PlanarContextMap(-0.1).object_poses(ctx[c : c + 1])), noisy)
        empirical = np.cov(moved.T, bias=True) + model.reg_covar * np.eye(7)
        np.testing.assert_allclose(covs[c, 0], empirical, atol=2e-5)
    with pytest.raises(ValueError, match="not fitted"):
        StartPoseModel().condition_poses(ctx)


def test_a_yaw_beyond_two_pi_is_refused_as_likely_degrees():
    """A yaw typed in degrees (34) was wrapped to 2.58 rad and learned; 6.0 rad is still a yaw."""
    from alpromp.formats import DemoFormatError, parse_context

    with pytest.raises(
        ValueError, match=r"typed: the yaw is beyond 2 pi.*degrees\? \(34 degrees are 0.5934 rad\)"
    ):
        PlanarContextMap.parse("0.5, 0.0, 34", source="typed")
    np.testing.assert_allclose(PlanarContextMap.parse([0.5, 0.0, 6.0]), [0.5, 0.0, 6.0 - 2 * np.pi])
    np.testing.assert_array_equal(PlanarContextMap.parse([0.5, 0.0, -2 * np.pi]), [0.5, 0.0, 0.0])
    # what a file holds is not quoted back
    with pytest.raises(DemoFormatError) as err:
        parse_context("0.5,0,123.25", source="file.csv, line 1", echo=False)
    assert "123.25" not in str(err.value) and "degrees" in str(err.value)
    with pytest.raises(DemoFormatError) as err:
        parse_context("0.5,oops,1", source="file.csv, line 1", echo=False)
    assert "oops" not in str(err.value)
