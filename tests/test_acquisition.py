"""Acquisition utilities against a slow, independent per-candidate reference (Secs. III-C, III-D).

The reference loops over candidates, ProMPs and grasp components; it maps each component to the
base frame with scipy's ``Rotation`` and a quaternion product written here, builds the
covariance transform column by column from the affine map, flips quaternion hemispheres
explicitly, conditions in *weight space* with :meth:`ProMP.condition` and evaluates densities
with :func:`scipy.stats.multivariate_normal.logpdf`.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from alpromp import acquisition as acq
from alpromp import planning, strategies
from alpromp.library import ProMPLibrary
from conftest import build_gmm, build_library, random_contexts

FLIP = np.diag([1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0])


def hamilton(q: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Scalar-first Hamilton product via the vector form ``(a b - u.v, a v + b u + u x v)``."""
    a, u = q[0], q[1:]
    b, v = p[0], p[1:]
    return np.concatenate([[a * b - u @ v], a * v + b * u + np.cross(u, v)])


def ref_frame(context: np.ndarray, height: float, kind: str = "planar") -> tuple[Rotation, np.ndarray]:
    """The object frame of a context of each built-in type, built with scipy's Euler angles:
    rotation and origin."""
    if kind == "planar":
        x, y, yaw = context
        return Rotation.from_euler("z", yaw), np.array([x, y, height])
    if kind == "planar-height":
        x, y, z, yaw = context
        return Rotation.from_euler("z", yaw), np.array([x, y, z + height])
    assert kind == "pose"  # roll, pitch, yaw about the fixed x, y, z axes
    return Rotation.from_euler("xyz", context[3:6]), context[:3] + np.array([0.0, 0.0, height])


def ref_map(context: np.ndarray, pose: np.ndarray, height: float, kind: str = "planar") -> np.ndarray:
    """g(eta) applied to a (not necessarily unit) object-frame pose."""
    rot, origin = ref_frame(context, height, kind)
    q = rot.as_quat()  # scalar-last
    pos = rot.apply(pose[:3]) + origin
    return np.concatenate([pos, hamilton(np.r_[q[3], q[:3]], pose[3:])])


def ref_components(gmm, context):
    """Base-frame means and covariances of every GMM component for one context."""
    h, kind = gmm.object_height, gmm.context_type
    out = []
    for mu, cov in zip(gmm.means_, gmm.covariances_, strict=True):
        origin = ref_map(context, np.zeros(7), h, kind)
        jac = np.column_stack([ref_map(context, e, h, kind) - origin for e in np.eye(7)])
        out.append((ref_map(context, mu, h, kind), jac @ cov @ jac.T))
    return out


def ref_scores(lib, gmm, contexts, marginal=False):
    """Reference log p(eta | z=j) ``(C, J)`` (Eq. p_feasible, or with ``marginal`` the ProMP's
    marginal density) and Mahalanobis distances ``(C, J, R)``."""
    n_c, n_j, n_r = len(contexts), lib.n_promps, gmm.n_components_
    loglik = np.empty((n_c, n_j))
    dist = np.empty((n_c, n_j, n_r))
    for c, ctx in enumerate(contexts):
        comps = ref_components(gmm, ctx)
        for j, promp in enumerate(lib.promps_):
            m, s = promp.marginal_at(1.0)
            terms = []
            for r, (y, cov) in enumerate(comps):
                if y[3:] @ m[3:] < 0:
                    y, cov = FLIP @ y, FLIP @ cov @ FLIP
                diff = y - m
                dist[c, j, r] = np.sqrt(diff @ np.linalg.solve(s, diff))
                cm, cs = (m, s + cov) if marginal else promp.condition(1.0, y, cov).marginal_at(1.0)
                terms.append(np.log(gmm.weights_[r]) + multivariate_normal.logpdf(y, cm, cs))
            loglik[c, j] = logsumexp(terms)
    return loglik, dist


def ref_utilities(loglik):
    post = np.exp(loglik - logsumexp(loglik, axis=1, keepdims=True))
    srt = np.sort(post, axis=1)[:, ::-1]
    second = srt[:, 1] if post.shape[1] > 1 else np.zeros(len(post))
    with np.errstate(divide="ignore", invalid="ignore"):
        plogp = np.where(post > 0, post * np.log(post), 0.0)
    return {
        "posteriors": post,
        "least_confident": 1.0 - srt[:, 0],
        "min_margin": second - srt[:, 0],
        "max_entropy": -plogp.sum(axis=1),
    }


# (ProMPs, GMM components, seed, demos per ProMP, gamma): single-demo ProMPs with a broad gamma
# give soft posteriors (entropies well inside (0, log J)); multi-demo ones give sharp posteriors
CASES = [
    (1, 1, 0, 2, 1e-2),
    (2, 3, 1, 1, 0.05),
    (5, 2, 2, 2, 1e-2),
    (9, 3, 3, 1, 0.05),
    (20, 1, 4, 1, 0.05),
    (20, 3, 5, 2, 1e-2),
    (14, 3, 6, 1, 0.01),
]


@pytest.fixture(scope="module", params=CASES, ids=[f"J{c[0]}-R{c[1]}-n{c[3]}" for c in CASES])
def case(request):
    n_promps, n_comp, seed, per_cluster, gamma = request.param
    rng = np.random.default_rng(100 + seed)
    lib = build_library(rng, n_promps, per_cluster=per_cluster, gamma=gamma)
    assert lib.n_promps == n_promps
    # broad grasp covariances so that posteriors are not all saturated at 0 / 1
    gmm = build_gmm(rng, n_comp)
    gmm.covariances_ = gmm.covariances_ * 20.0
    ctx = random_contexts(rng, 12)
    ctx[0, 2] = -np.pi  # edge of the yaw interval
    loglik, dist = ref_scores(lib, gmm, ctx)
    return lib, gmm, ctx, loglik, dist


def test_log_likelihoods_match_reference(case):
    lib, gmm, ctx, loglik, _ = case
    got = acq.log_likelihoods(lib, gmm, ctx)
    assert got.shape == loglik.shape
    assert np.all(np.isfinite(got))
    np.testing.assert_allclose(got, loglik, rtol=1e-7, atol=1e-6)


def test_posteriors_and_uncertainty_utilities_match_reference(case):
    lib, gmm, ctx, loglik, _ = case
    ref = ref_utilities(loglik)
    post = acq.class_posteriors(acq.log_likelihoods(lib, gmm, ctx))
    np.testing.assert_allclose(post, ref["posteriors"], atol=1e-7)
    np.testing.assert_allclose(post.sum(axis=1), 1.0, atol=1e-12)
    for name in ("least_confident", "min_margin", "max_entropy"):
        got = strategies.utilities(name, lib, gmm, ctx)
        np.testing.assert_allclose(got, ref[name], atol=1e-6, err_msg=name)
        np.testing.assert_allclose(getattr(acq, name)(post), ref[name], atol=1e-6, err_msg=name)


def test_mahalanobis_distances_match_reference(case):
    lib, gmm, ctx, _, dist = case
    got = acq.mahalanobis_distances(lib, gmm, ctx)
    np.testing.assert_allclose(got, dist, rtol=1e-8)
    gm = acq.greatest_mahalanobis(lib, gmm, ctx)
    np.testing.assert_allclose(gm, dist.reshape(len(ctx), -1).min(axis=1), rtol=1e-8)
    np.testing.assert_allclose(strategies.utilities("greatest_mahalanobis", lib, gmm, ctx), gm, rtol=1e-12)


def test_polynomial_greatest_mahalanobis_matches_reference(case):
    """The large-batch (polynomial in yaw) form of greatest_mahalanobis, asked for on a small batch."""
    lib, gmm, ctx, _, dist = case
    expected = dist.reshape(len(ctx), -1).min(axis=1)
    for method in ("polynomial", "exact", "auto"):
        np.testing.assert_allclose(
            acq.greatest_mahalanobis(lib, gmm, ctx, method=method), expected, rtol=1e-8
        )


def test_large_batch_paths_agree():
    """Thousands of candidates: polynomial paths against the exact per-candidate factorisations."""
    rng = np.random.default_rng(14)
    lib, gmm = build_library(rng, 6, per_cluster=2), build_gmm(rng, 3)
    ctx = random_contexts(rng, 3000)
    exact = acq.mahalanobis_distances(lib, gmm, ctx).reshape(len(ctx), -1).min(axis=1)
    np.testing.assert_allclose(acq.greatest_mahalanobis(lib, gmm, ctx), exact, rtol=1e-9)
    sub = rng.choice(len(ctx), 5, replace=False)
    np.testing.assert_allclose(
        acq.log_likelihoods(lib, gmm, ctx)[sub], ref_scores(lib, gmm, ctx[sub])[0], rtol=1e-7, atol=1e-6
    )


def test_the_fast_paths_expansions_of_g_are_the_context_maps():
    """The yaw-polynomial path writes g out itself: the hemisphere dots as a trigonometric
    polynomial in yaw / 2 (from ``PlanarContextMap.YAW_GENERATOR``) and its features as powers
    of exp(i yaw / 2) (from the map's yaw quaternion). Both against the map's composition."""
    rng = np.random.default_rng(15)
    lib, gmm = build_library(rng, 4, per_cluster=2), build_gmm(rng, 3)
    ctx = random_contexts(rng, 40)
    marg = acq.ViaPointMarginals.of(lib)
    mapped = np.stack([gmm.context_map.to_base_frame(gmm.means_, c) for c in ctx])  # (C, R, 7)
    exact = mapped[..., 3:] @ marg.means[:, 3:].T  # (C, R, J) quaternion dots
    feats = acq._Features(ctx, acq._centre(ctx))
    coef = acq._sign_coefficients(marg, gmm)
    np.testing.assert_allclose((feats.cos_sin @ coef).reshape(exact.shape), exact, atol=1e-14)
    np.testing.assert_array_equal(feats.signs(coef, exact.shape[1:]), np.where(exact < 0, -1.0, 1.0))
    half = ctx[:, 2] / 2
    even, odd = feats.get((acq._MAX_DEGREE,))  # 1, cos 2t, sin 2t, ... and cos t, sin t, cos 3t, ...
    trig = [np.column_stack([np.cos(m * half), np.sin(m * half)]) for m in range(1, acq._MAX_DEGREE + 1)]
    np.testing.assert_allclose(even, np.column_stack([np.ones(len(ctx)), *trig[1::2]]), atol=1e-13)
    np.testing.assert_allclose(odd, np.column_stack(trig[0::2]), atol=1e-13)


def test_every_method_matches_reference(case, monkeypatch):
    """Each form of Eq. (17), the direct batched reference included, in small blocks too."""
    lib, gmm, ctx, loglik, _ = case
    for chunk in (acq._CHUNK_MATRICES, 50):
        monkeypatch.setattr(acq, "_CHUNK_MATRICES", chunk)
        for method in acq.METHODS:
            np.testing.assert_allclose(
                acq.log_likelihoods(lib, gmm, ctx, method=method),
                loglik,
                rtol=1e-7,
                atol=1e-6,
                err_msg=method,
            )


def test_the_polynomial_form_falls_back_where_its_determinants_are_unreliable(case, monkeypatch):
    lib, gmm, ctx, loglik, _ = case
    monkeypatch.setattr(acq, "_DET_RANGE", 2.0)  # never trust the interpolants
    calls = []
    per_yaw = acq._log_lik_per_yaw
    monkeypatch.setattr(acq, "_log_lik_per_yaw", lambda *a: calls.append(1) or per_yaw(*a))
    np.testing.assert_allclose(acq.log_likelihoods(lib, gmm, ctx, method="polynomial"), loglik, rtol=1e-7)
    assert calls == [1]


def test_methods_that_do_not_apply_are_refused(case):
    lib, gmm, ctx, _, _ = case
    with pytest.raises(ValueError, match="method must be one of"):
        acq.log_likelihoods(lib, gmm, ctx, method="fast")
    with pytest.raises(
        ValueError, match="needs a GraspPoseGMM of planar contexts and likelihood='conditioned'"
    ):
        acq.log_likelihoods(lib, gmm, ctx, likelihood="marginal", method="per_yaw")
    with pytest.raises(ValueError, match="method must be"):
        acq.greatest_mahalanobis(lib, gmm, ctx, method="per_yaw")


def test_degenerate_models_give_finite_scores():
    """Near-singular ProMP and grasp covariances: no NaN or inf escapes."""
    rng = np.random.default_rng(15)
    lib = build_library(rng, 3, per_cluster=1, gamma=1e-12)
    gmm = build_gmm(rng, 2)
    gmm.covariances_ = gmm.covariances_ * 1e-9
    gmm.covariances_[0, :, 3] = gmm.covariances_[0, 3, :] = 0.0  # singular component
    for ctx in (random_contexts(rng, 40), np.repeat(random_contexts(rng, 3), 20, axis=0)):
        ll = acq.log_likelihoods(lib, gmm, ctx)
        assert np.all(np.isfinite(ll))
        for name in ("least_confident", "min_margin", "max_entropy", "greatest_mahalanobis"):
            assert np.all(np.isfinite(strategies.utilities(name, lib, gmm, ctx))), name


def test_hemisphere_flip_is_invisible():
    """Negating the GMM quaternions must not change any score (q and -q are the same rotation)."""
    rng = np.random.default_rng(7)
    lib, gmm = build_library(rng, 4, per_cluster=2), build_gmm(rng, 2)
    ctx = random_contexts(rng, 30)
    before = acq.log_likelihoods(lib, gmm, ctx), acq.mahalanobis_distances(lib, gmm, ctx)
    gmm.means_ = gmm.means_ @ FLIP
    gmm.covariances_ = FLIP @ gmm.covariances_ @ FLIP
    after = acq.log_likelihoods(lib, gmm, ctx), acq.mahalanobis_distances(lib, gmm, ctx)
    np.testing.assert_allclose(after[0], before[0], rtol=1e-10)
    np.testing.assert_allclose(after[1], before[1], rtol=1e-10)


def test_chunked_evaluation_matches_single_block(monkeypatch):
    rng = np.random.default_rng(8)
    lib, gmm = build_library(rng, 3, per_cluster=2), build_gmm(rng, 3)
    ctx = random_contexts(rng, 50)
    full = acq.log_likelihoods(lib, gmm, ctx)
    gm = acq.greatest_mahalanobis(lib, gmm, ctx)
    monkeypatch.setattr(acq, "_CHUNK_MATRICES", 7)
    np.testing.assert_allclose(acq.log_likelihoods(lib, gmm, ctx), full, rtol=1e-12)
    np.testing.assert_allclose(acq.greatest_mahalanobis(lib, gmm, ctx), gm, rtol=1e-12)


def test_repeated_yaws_match_distinct_evaluation():
    """A grid with few distinct yaws (shared factorisations) scores like each context alone."""
    rng = np.random.default_rng(9)
    lib, gmm = build_library(rng, 3, per_cluster=2), build_gmm(rng, 2)
    xs, ys, yaws = np.meshgrid(np.linspace(0.4, 0.7, 4), np.linspace(-0.2, 0.2, 3), [-np.pi, 0.3, 2.0])
    grid = np.column_stack([xs.ravel(), ys.ravel(), yaws.ravel()])
    together = acq.log_likelihoods(lib, gmm, grid)
    alone = np.vstack([acq.log_likelihoods(lib, gmm, g) for g in grid])
    np.testing.assert_allclose(together, alone, rtol=1e-10)


def test_query_returns_top_indices(case):
    lib, gmm, ctx, loglik, dist = case
    gm = dist.reshape(len(ctx), -1).min(axis=1)
    idx = strategies.query(ctx, "greatest_mahalanobis", lib, gmm)
    assert idx.shape == (1,) and idx[0] == int(np.argmax(gm))
    idx3, u = strategies.query(ctx, "greatest_mahalanobis", lib, gmm, batch_size=3, return_utilities=True)
    np.testing.assert_array_equal(idx3, np.argsort(-gm)[:3])
    np.testing.assert_allclose(u, gm, rtol=1e-8)
    me = ref_utilities(loglik)["max_entropy"]
    idx_me, u_me = strategies.query(ctx, "max_entropy", lib, gmm, batch_size=4, return_utilities=True)
    assert np.all(np.diff(u_me[idx_me]) <= 0)
    assert set(idx_me.tolist()) <= set(np.flatnonzero(me >= np.sort(me)[-4] - 1e-6).tolist())


def test_query_ties_broken_by_candidate_order():
    rng = np.random.default_rng(10)
    lib, gmm = build_library(rng, 2, per_cluster=2), build_gmm(rng, 1)
    ctx = np.tile(random_contexts(rng, 1), (5, 1))
    np.testing.assert_array_equal(
        strategies.query(ctx, "greatest_mahalanobis", lib, gmm, batch_size=3), [0, 1, 2]
    )


def test_random_strategy_seeded():
    rng = np.random.default_rng(11)
    lib, gmm = build_library(rng, 2, per_cluster=2), build_gmm(rng, 1)
    ctx = random_contexts(rng, 40)
    a = strategies.query(ctx, "random", lib, gmm, batch_size=5, rng=3)
    b = strategies.query(ctx, "random", lib, gmm, batch_size=5, rng=3)
    c = strategies.query(ctx, "random", lib, gmm, batch_size=5, rng=4)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    assert len(set(a.tolist())) == 5 and a.min() >= 0 and a.max() < 40
    np.testing.assert_array_equal(a, np.argsort(-np.random.default_rng(3).random(40), kind="stable")[:5])


def test_best_match_consistent_with_distances():
    rng = np.random.default_rng(12)
    lib, gmm = build_library(rng, 5, per_cluster=2), build_gmm(rng, 3)
    for ctx in random_contexts(rng, 4):
        d = acq.mahalanobis_distances(lib, gmm, ctx)[0]
        m = planning.best_match(lib, gmm, ctx)
        assert (m.promp_index, m.component) == np.unravel_index(np.argmin(d), d.shape)
        assert m.distance == pytest.approx(d.min(), rel=1e-12)
        assert 0.0 <= m.confidence <= 1.0
        # the conditioned ProMP passes through the (hemisphere-aligned) component mean
        y, cov = ref_components(gmm, ctx)[m.component]
        mean_j = lib.promps_[m.promp_index].marginal_at(1.0)[0]
        if y[3:] @ mean_j[3:] < 0:
            y, cov = FLIP @ y, FLIP @ cov @ FLIP
        ref = lib.promps_[m.promp_index].condition(1.0, y, cov)
        np.testing.assert_allclose(m.promp.mean_, ref.mean_, rtol=1e-10, atol=1e-12)


def test_bad_inputs():
    rng = np.random.default_rng(13)
    lib, gmm = build_library(rng, 2, per_cluster=2), build_gmm(rng, 1)
    with pytest.raises(ValueError, match="empty"):
        acq.log_likelihoods(ProMPLibrary(), gmm, [[0.5, 0.0, 0.0]])
    with pytest.raises(ValueError, match="empty"):
        acq.greatest_mahalanobis(ProMPLibrary(), gmm, [[0.5, 0.0, 0.0]])
    with pytest.raises(ValueError, match=r"shape \(C, 3\)"):
        acq.greatest_mahalanobis(lib, gmm, np.zeros((4, 2)))
    with pytest.raises(ValueError, match="NaN or inf"):
        acq.log_likelihoods(lib, gmm, [[0.5, np.nan, 0.0]])
    with pytest.raises(ValueError, match="unknown strategy"):
        strategies.query(random_contexts(rng, 3), "nope", lib, gmm)
    with pytest.raises(ValueError, match="batch_size"):
        strategies.query(random_contexts(rng, 3), "random", lib, gmm, batch_size=4)
    with pytest.raises(ValueError, match="exactly one context"):
        planning.best_match(lib, gmm, random_contexts(rng, 2))
    with pytest.raises(ValueError, match="not fitted"):
        acq.greatest_mahalanobis(lib, type(gmm)(), random_contexts(rng, 2))


def ref_start_components(model, context):
    """The start pose seen from the object at ``context``: inverse of ``ref_map``, Jacobian columns."""
    x, y, yaw = context
    rot = Rotation.from_euler("z", yaw)
    qz = rot.as_quat()
    conj = np.r_[qz[3], -qz[:3]]

    def seen(pose):
        return np.concatenate(
            [rot.inv().apply(pose[:3] - np.array([x, y, model.object_height])), hamilton(conj, pose[3:])]
        )

    origin = seen(np.zeros(7))
    jac = np.column_stack([seen(e) - origin for e in np.eye(7)])
    return [(seen(model.mean_), jac @ model.covariance_ @ jac.T)]


def ref_start_scores(lib, model, contexts):
    """Reference log-likelihoods ``(C, J)`` and distances ``(C, J)`` of the start at phase 0."""
    loglik = np.empty((len(contexts), lib.n_promps))
    dist = np.empty((len(contexts), lib.n_promps))
    for c, ctx in enumerate(contexts):
        ((y0, cov0),) = ref_start_components(model, ctx)
        for j, promp in enumerate(lib.promps_):
            m, s = promp.marginal_at(0.0)
            y, cov = (FLIP @ y0, FLIP @ cov0 @ FLIP) if y0[3:] @ m[3:] < 0 else (y0, cov0)
            dist[c, j] = np.sqrt((y - m) @ np.linalg.solve(s, y - m))
            cm, cs = promp.condition(0.0, y, cov).marginal_at(0.0)
            loglik[c, j] = multivariate_normal.logpdf(y, cm, cs)
    return loglik, dist


def test_object_frame_via_points_match_the_reference(rng):
    """Acquisition with the start-pose model (object-frame ProMPs, phase 0) against the reference."""
    from alpromp.via_points import StartPoseModel

    lib = build_library(rng, 4, per_cluster=3)
    starts = np.tile([0.45, 0.0, 0.25, 0.0, 0.0, 1.0, 0.0], (6, 1))
    starts[:, :3] += rng.normal(0, 0.02, (6, 3))
    model = StartPoseModel(reg_covar=1e-4, object_height=-0.1).fit(starts)
    ctx = random_contexts(rng, 40)
    ref_ll, ref_d = ref_start_scores(lib, model, ctx)
    np.testing.assert_allclose(acq.log_likelihoods(lib, model, ctx, 0.0), ref_ll, rtol=1e-7, atol=1e-6)
    np.testing.assert_allclose(acq.mahalanobis_distances(lib, model, ctx, 0.0)[..., 0], ref_d, rtol=1e-8)
    np.testing.assert_allclose(acq.greatest_mahalanobis(lib, model, ctx, 0.0), ref_d.min(axis=1), rtol=1e-8)
    expected = ref_utilities(ref_ll)
    for name in ("least_confident", "min_margin", "max_entropy"):
        np.testing.assert_allclose(
            strategies.utilities(name, lib, model, ctx, 0.0), expected[name], atol=1e-8
        )


def test_batched_log_likelihoods_equal_the_fast_grasp_path(rng):
    """The plain batched evaluation used for other via-point models agrees with the fast paths."""
    lib = build_library(rng, 3, per_cluster=2)
    gmm = build_gmm(rng, 3)
    ctx = random_contexts(rng, 60)
    marg = acq.ViaPointMarginals.of(lib, 1.0)
    np.testing.assert_allclose(
        acq._batched_log_likelihoods(marg, gmm, ctx), acq.log_likelihoods(lib, gmm, ctx), rtol=1e-8, atol=1e-7
    )


def test_best_match_with_a_support_prior_prefers_the_supported_promp(rng):
    """d^2 - 2 log pi: a slightly closer ProMP of one demonstration loses to a well-supported one."""
    lib = build_library(rng, 2, per_cluster=1)
    gmm = build_gmm(rng, 1)
    ctx = random_contexts(rng, 30)
    d = acq.mahalanobis_distances(lib, gmm, ctx)[:, :, 0]
    c = int(np.argmin(np.abs(d[:, 0] ** 2 - d[:, 1] ** 2)))  # nearly tied distances
    close, far = (0, 1) if d[c, 0] < d[c, 1] else (1, 0)
    assert planning.best_match(lib, gmm, ctx[c]).promp_index == close
    gap = d[c, far] ** 2 - d[c, close] ** 2
    prior = np.zeros(2)
    prior[far] = gap / 2 + 0.1  # enough support to outweigh the gap
    assert planning.best_match(lib, gmm, ctx[c], log_prior=prior).promp_index == far
    with pytest.raises(ValueError, match="log_prior"):
        planning.best_match(lib, gmm, ctx[c], log_prior=np.zeros(3))


def test_marginal_likelihood_matches_the_reference_and_the_conditioned_one_degenerates(rng):
    """likelihood="marginal": sum_r beta_r N(y_r | m_j, S_j + Sigma_r + Sigma_y) (reference with
    scipy). For an exact via-point (the start pose of object-frame ProMPs) the paper's conditioned
    density is nearly the same for every ProMP, while the marginal one separates them."""
    from alpromp.via_points import StartPoseModel

    lib = build_library(rng, 4, per_cluster=3)
    gmm = build_gmm(rng, 2)
    ctx = random_contexts(rng, 25)
    expected = ref_scores(lib, gmm, ctx, marginal=True)[0]
    got = acq.log_likelihoods(lib, gmm, ctx, 1.0, likelihood="marginal")
    np.testing.assert_allclose(got, expected, rtol=1e-8, atol=1e-7)
    exact = StartPoseModel(reg_covar=1e-8, object_height=-0.1).fit([[0.45, 0.0, 0.25, 0.0, 0.0, 1.0, 0.0]])
    cond = acq.log_likelihoods(lib, exact, ctx, 0.0, likelihood="conditioned")
    marg = acq.log_likelihoods(lib, exact, ctx, 0.0, likelihood="marginal")
    assert np.ptp(cond, axis=1).max() < 1e-2 < np.ptp(marg, axis=1).min()
    with pytest.raises(ValueError, match="likelihood"):
        acq.log_likelihoods(lib, gmm, ctx, 1.0, likelihood="posterior")


def test_ranked_matches_sort_every_pair_by_its_score_best_match_is_the_first():
    rng = np.random.default_rng(21)
    lib, gmm = build_library(rng, 4, per_cluster=2), build_gmm(rng, 3)
    prior = np.log(rng.dirichlet(np.ones(lib.n_promps)))
    for ctx in random_contexts(rng, 3):
        d = acq.mahalanobis_distances(lib, gmm, ctx)[0]
        for log_prior in (None, prior):
            ranked = planning.ranked_matches(lib, gmm, ctx, log_prior=log_prior)
            score = d**2 if log_prior is None else d**2 - 2.0 * prior[:, None]
            brute = sorted(
                ((score[j, r], j, r) for j in range(d.shape[0]) for r in range(d.shape[1])),
                key=lambda t: t[0],
            )
            assert [(j, r) for j, r, _ in ranked] == [(j, r) for _, j, r in brute]
            assert all(dist == pytest.approx(d[j, r], rel=1e-12) for j, r, dist in ranked)
            best = planning.best_match(lib, gmm, ctx, log_prior=log_prior)
            assert (best.promp_index, best.component) == ranked[0][:2]
            second = planning.condition_match(lib, gmm, ctx, ranked[1])
            assert (second.promp_index, second.component) == ranked[1][:2]
    with pytest.raises(ValueError, match="exactly one context"):
        planning.ranked_matches(lib, gmm, random_contexts(rng, 2))


def test_select_takes_the_highest_utilities_and_breaks_ties_by_order_or_at_random():
    u = np.array([0.2, 0.9, 0.5, 0.9, 0.9, 0.1])
    np.testing.assert_array_equal(acq.select(u, 4), [1, 3, 4, 2])
    firsts = {int(acq.select(u, 1, tie_breaking=np.random.default_rng(s))[0]) for s in range(40)}
    assert firsts == {1, 3, 4}  # each tied maximum is chosen by some generator, nothing else is
    picks = acq.select(u, 3, tie_breaking=np.random.default_rng(0))
    assert sorted(picks.tolist()) == [1, 3, 4]


def _grid_batch_case():
    """A region grid and a smooth utility peaked at one context (top-k takes its neighbours)."""
    from alpromp.context import TaskRegion

    region = TaskRegion(x=(0.35, 0.80), y=(-0.25, 0.25))
    grid = region.grid(0.05, 8)
    u = -((grid[:, 0] - 0.6) ** 2) - (grid[:, 1] - 0.05) ** 2 - 0.01 * (1 - np.cos(grid[:, 2] - 1.0))
    return region, grid, u, acq.context_length_scales(region)


def _min_pairwise(contexts, scales):
    d2 = acq.scaled_sq_distances(contexts, contexts, scales)
    return float(np.sqrt(d2[~np.eye(len(contexts), dtype=bool)].min()))


def test_scaled_distances_wrap_yaw_in_a_full_region_only():
    from alpromp.context import TaskRegion

    a = np.array([[0.5, 0.0, np.pi - 0.1]])
    b = np.array([[0.5, 0.1, -np.pi + 0.1]])
    scales = np.array([0.1, 0.1, 0.2])
    np.testing.assert_allclose(acq.scaled_sq_distances(a, b, scales), [[1.0 + 1.0]])
    np.testing.assert_allclose(
        acq.scaled_sq_distances(a, b, scales, False), [[1.0 + (2 * np.pi - 0.2) ** 2 / 0.04]]
    )
    np.testing.assert_allclose(
        acq.context_length_scales(TaskRegion(x=(0.0, 0.4), y=(0.0, 0.2)), 0.5), [0.2, 0.1, np.pi]
    )
    np.testing.assert_allclose(
        acq.context_length_scales(TaskRegion(x=(0.0, 0.4), y=(0.0, 0.2), yaw=(0.0, 1.0)), 0.5),
        [0.2, 0.1, 0.5],
    )
    with pytest.raises(ValueError, match="length_scales"):
        acq.scaled_sq_distances(a, b, [0.1, 0.0, 0.1])
    with pytest.raises(ValueError, match="fraction"):
        acq.context_length_scales(TaskRegion(x=(0.0, 0.4), y=(0.0, 0.2)), -1.0)


def test_a_spread_batch_is_farther_apart_than_the_top_k():
    _, grid, u, scales = _grid_batch_case()
    top = acq.select(u, 5)
    spread = acq.select_spread(u, grid, 5, scales)
    assert spread[0] == top[0] and len(set(spread.tolist())) == 5
    assert _min_pairwise(grid[spread], scales) > 1.0 > _min_pairwise(grid[top], scales)


def test_a_spread_batch_keeps_away_from_the_avoided_contexts():
    _, grid, u, scales = _grid_batch_case()
    avoid = grid[acq.select(u, 3)[1:]] + [0.01, 0.0, 0.0]  # infeasible next to the best candidate
    spread = acq.select_spread(u, grid, 6, scales, avoid=avoid)
    assert spread[0] == acq.select(u, 1)[0]  # the first pick is the best, as ever
    assert acq.scaled_sq_distances(grid[spread[1:]], avoid, scales).min() >= 1.0
    # once every candidate is near a blocker, the batch still fills up with distinct candidates
    few = grid[:4]
    picks = acq.select_spread(u[:4], few, 4, scales, avoid=few)
    assert sorted(picks.tolist()) == [0, 1, 2, 3]


def test_a_spread_batch_of_one_is_the_top_candidate_ties_included():
    _, grid, u, scales = _grid_batch_case()
    tied = np.round(u, 2)  # many ties
    for utilities in (u, tied, np.zeros(len(grid))):
        assert acq.select_spread(utilities, grid, 1, scales, avoid=grid[:3]) == acq.select(utilities, 1)
        for seed in range(5):
            spread = acq.select_spread(utilities, grid, 1, scales, tie_breaking=np.random.default_rng(seed))
            np.testing.assert_array_equal(spread, acq.select(utilities, 1, np.random.default_rng(seed)))


def test_a_spread_batch_is_deterministic():
    _, grid, u, scales = _grid_batch_case()
    tied = np.round(u, 2)
    a = acq.select_spread(tied, grid, 7, scales, avoid=grid[:2], tie_breaking=np.random.default_rng(3))
    b = acq.select_spread(tied, grid, 7, scales, avoid=grid[:2], tie_breaking=np.random.default_rng(3))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(
        acq.select_spread(tied, grid, 7, scales), acq.select_spread(tied, grid, 7, scales)
    )


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"utilities": np.ones(3)}, "utilities must be"),
        ({"utilities": np.array([1.0, np.inf, 0.0, 0.0])}, "finite"),
        ({"k": 0}, "k must be"),
        ({"k": 5}, "k must be"),
        ({"k": 2.0}, "k must be"),
        ({"length_scales": [1.0, 1.0]}, "length_scales"),
        ({"avoid": [[0.0, 0.0]]}, "avoid"),
    ],
)
def test_select_spread_refuses_bad_input(kwargs, match):
    args = {"utilities": np.arange(4.0), "contexts": np.zeros((4, 3)), "k": 2, "length_scales": np.ones(3)}
    with pytest.raises(ValueError, match=match):
        acq.select_spread(**{**args, **kwargs})


# the context types' contexts: the exact path of Eq. (17) for any map g
TYPE_CONTEXTS = {
    "planar-height": lambda rng, n: np.column_stack(
        [
            rng.uniform(0.35, 0.8, n),
            rng.uniform(-0.25, 0.25, n),
            rng.uniform(0.0, 0.3, n),
            rng.uniform(-3, 3, n),
        ]
    ),
    "pose": lambda rng, n: np.column_stack(
        [
            rng.uniform(0.35, 0.8, n),
            rng.uniform(-0.25, 0.25, n),
            rng.uniform(0.0, 0.3, n),
            rng.uniform(-0.5, 0.5, (n, 2)),
            rng.uniform(-3, 3, n),
        ]
    ),
}


@pytest.mark.parametrize("kind", sorted(TYPE_CONTEXTS))
def test_every_context_type_matches_the_reference(kind):
    """Eq. (17), the posteriors, the uncertainty measures and Greatest Mahalanobis for contexts of
    every built-in type other than the planar one, against the per-candidate reference with the
    object frame built from scipy's Euler angles."""
    rng = np.random.default_rng(7)
    lib = build_library(rng, 4, per_cluster=1, gamma=0.05)
    gmm = build_gmm(rng, 2)
    gmm.context_type = kind
    gmm.covariances_ = gmm.covariances_ * 20.0
    ctx = TYPE_CONTEXTS[kind](rng, 9)
    loglik, dist = ref_scores(lib, gmm, ctx)
    np.testing.assert_allclose(acq.log_likelihoods(lib, gmm, ctx), loglik, rtol=1e-7, atol=1e-7)
    np.testing.assert_allclose(acq.mahalanobis_distances(lib, gmm, ctx), dist, rtol=1e-8, atol=1e-9)
    np.testing.assert_allclose(
        acq.greatest_mahalanobis(lib, gmm, ctx), dist.reshape(9, -1).min(axis=1), rtol=1e-8
    )
    ref = ref_utilities(loglik)
    post = acq.class_posteriors(acq.log_likelihoods(lib, gmm, ctx))
    for name in ("least_confident", "min_margin", "max_entropy"):
        np.testing.assert_allclose(getattr(acq, name)(post), ref[name], atol=1e-7)
    with pytest.raises(ValueError, match="of planar contexts"):
        acq.log_likelihoods(lib, gmm, ctx, method="polynomial")
