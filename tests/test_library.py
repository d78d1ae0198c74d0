"""Incremental ProMP library (Sec. III-B): assignment, MAD thresholds, MAP update, serialisation."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from scipy import optimize, stats

from alpromp.library import ProMPLibrary, _median, mad_threshold
from alpromp.promp import ProMP
from conftest import smooth_pose_trajectory


def ridge_weights(y, n_basis, ridge):
    """Dimension-major ridge weights of evenly spaced samples, from the normal equations."""
    z = np.linspace(0, 1, len(y))
    h = -1.0 / (8.0 * n_basis**2 * np.log(0.7))
    b = np.exp(-((z[:, None] - np.linspace(0, 1, n_basis)) ** 2) / (2 * h))
    phi = b / b.sum(axis=1, keepdims=True)
    return np.linalg.solve(phi.T @ phi + ridge * np.eye(n_basis), phi.T @ y).T.ravel()


def curve(rng, offset=0.0, n_steps=30, d=2):
    s = np.linspace(0, 1, n_steps)[:, None]
    return np.hstack([np.sin(np.pi * s + k) for k in range(d)]) + offset + rng.normal(0, 1e-4, (n_steps, d))


def chi_median_mad(df):
    """Median and median absolute deviation of the chi distribution, computed numerically."""
    dist = stats.chi(df)
    med = dist.median()
    mad = optimize.brentq(lambda a: dist.cdf(med + a) - dist.cdf(max(med - a, 0.0)) - 0.5, 1e-9, 10 * med)
    return med, mad


@given(arrays(np.float64, st.integers(1, 50), elements=st.floats(-1e6, 1e6, allow_nan=False)))
def test_median_is_numpys_bit_for_bit(values):
    """The MAD rule's median (which spares ``session add`` the import of ``numpy.ma``)."""
    assert _median(values) == np.median(values)


@pytest.mark.parametrize(("df", "beta"), [(10, 3.0), (10, 2.0), (42, 3.0)])
def test_mad_threshold_matches_chi_distribution(df, beta):
    med, mad = chi_median_mad(df)
    samples = stats.chi(df).rvs(size=50_000, random_state=df)
    delta = mad_threshold(samples, beta)
    # analytic: M + beta MAD of chi(df), within the sampling error of median and MAD (~0.015)
    assert delta == pytest.approx(min(med + beta * mad, samples.max()), abs=0.05)
    # and exactly the sample rule of Eq. mad_filter
    m_s = np.median(samples)
    mad_s = np.median(np.abs(samples - m_s))
    assert delta == samples[(samples - m_s) / mad_s < beta].max()
    assert delta < samples.max()


def test_library_threshold_is_mad_of_own_samples():
    """delta_j of a ProMP agrees with the analytic chi(dn) median + beta MAD."""
    rng = np.random.default_rng(0)
    n_basis, d = 5, 2
    lib = ProMPLibrary(n_basis=n_basis, n_threshold_samples=40_000, beta=3.0, seed=3)
    lib.add_demo(curve(rng))
    med, mad = chi_median_mad(n_basis * d)
    assert lib.thresholds_[0] == pytest.approx(med + 3.0 * mad, abs=0.05)
    # the ProMP's own samples have chi(dn)-distributed Mahalanobis distances
    promp = lib.promps_[0]
    dist = promp.mahalanobis(promp.sample_weights(5000, 1))
    assert stats.kstest(dist, stats.chi(n_basis * d).cdf).pvalue > 1e-3
    assert stats.kstest(dist, stats.chi(n_basis * d + 2).cdf).pvalue < 1e-6


def test_close_demo_joins_and_far_demo_creates():
    rng = np.random.default_rng(1)
    lib = ProMPLibrary(n_basis=5, gamma=1e-2, seed=0)
    first = lib.add_demo(curve(rng))
    assert (first.promp_index, first.is_new, first.distance) == (0, True, np.inf)
    threshold = lib.thresholds_[0]
    close = lib.add_demo(curve(rng, offset=0.01))
    assert (close.promp_index, close.is_new) == (0, False)
    assert 0.0 < close.distance <= threshold
    threshold = lib.thresholds_[0]
    far = lib.add_demo(curve(rng, offset=2.0))
    assert (far.promp_index, far.is_new) == (1, True)
    assert far.distance > threshold
    near_second = lib.add_demo(curve(rng, offset=2.005))
    assert (near_second.promp_index, near_second.is_new) == (1, False)
    assert lib.assignments_ == [0, 0, 1, 1]
    assert lib.n_promps == 2 and lib.n_demos == 4


def test_fixed_threshold_option():
    rng = np.random.default_rng(2)
    demos = [curve(rng, offset=0.05 * k) for k in range(4)]
    strict = ProMPLibrary(n_basis=5, threshold=1e-9).fit(demos)
    assert strict.n_promps == 4 and strict.thresholds_ == [1e-9] * 4
    loose = ProMPLibrary(n_basis=5, threshold=1e9).fit(demos)
    assert loose.n_promps == 1 and loose.assignments_ == [0, 0, 0, 0]


@pytest.mark.parametrize("prior_update", ["previous", "fixed"])
def test_map_update_is_the_papers_estimate_for_one_two_and_three_demos(prior_update):
    """The MLE mean and MAP covariance of Sec. III-B (Eqs. 8 and 9 of the paper), written out in
    closed form for N = 1, 2, 3 members, with no recursion over the library's state.

    mu_N = (1/N) sum_i w_i and Sigma_N = lambda Sigma_0 + (1 - lambda) S_N, with the MLE sample
    covariance S_N = (1/N) sum_i (w_i - mu_N)(w_i - mu_N)^T, used here in its pairwise form
    S_N = (1/N^2) sum_{i<k} (w_i - w_k)(w_i - w_k)^T (a 1/(N-1), or lambda on the wrong term,
    would differ). The first demonstration founds the ProMP with Sigma_1 = gamma I. For the paper
    ("previous"), Sigma_0 is the estimate of the previous iteration, sigma I before the first
    update: Sigma_2 = lambda sigma I + (1 - lambda) S_2 and
    Sigma_3 = lambda Sigma_2 + (1 - lambda) S_3
            = lambda^2 sigma I + lambda (1 - lambda) S_2 + (1 - lambda) S_3.
    For "fixed", Sigma_0 = gamma I at every update: Sigma_N = lambda gamma I + (1 - lambda) S_N.
    """
    rng = np.random.default_rng(3)
    n_basis, ridge, lam, sigma, gamma = 5, 1e-4, 0.3, 2e-3, 5e-2
    lib = ProMPLibrary(
        n_basis=n_basis,
        ridge=ridge,
        map_weight=lam,
        sigma=sigma,
        gamma=gamma,
        threshold=1e6,  # every demonstration joins the first ProMP
        prior_update=prior_update,
    )
    # members that differ in offset and in shape, so that S_2 and S_3 have different spans
    demos = [curve(rng, 0.0), 1.3 * curve(rng, 0.1), curve(rng, -0.15) ** 2]
    w1, w2, w3 = (ridge_weights(dm, n_basis, ridge) for dm in demos)
    eye = np.eye(len(w1))

    def outer(a):
        return np.outer(a, a)

    s2 = outer(w1 - w2) / 4
    s3 = (outer(w1 - w2) + outer(w1 - w3) + outer(w2 - w3)) / 9
    if prior_update == "previous":
        expected_covs = [
            gamma * eye,
            lam * sigma * eye + (1 - lam) * s2,
            lam**2 * sigma * eye + lam * (1 - lam) * s2 + (1 - lam) * s3,
        ]
    else:
        expected_covs = [gamma * eye, lam * gamma * eye + (1 - lam) * s2, lam * gamma * eye + (1 - lam) * s3]
    expected_means = [w1, (w1 + w2) / 2, (w1 + w2 + w3) / 3]
    for demo, mean, cov in zip(demos, expected_means, expected_covs, strict=True):
        lib.add_demo(demo)
        assert lib.n_promps == 1
        np.testing.assert_allclose(lib.promps_[0].mean_, mean, rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(lib.promps_[0].cov_, cov, rtol=1e-7, atol=1e-12)
    np.testing.assert_allclose(lib.weights_[0], np.stack([w1, w2, w3]), rtol=1e-8, atol=1e-10)


def test_fixed_prior_does_not_fragment_one_family():
    """Demonstrations drawn from one ProMP stay in one ProMP under the non-decaying prior, while
    the paper's decaying prior splits them (its covariance collapses onto the members' span).
    The prior is twice the family's variance: a ProMP founded by one member must reach the others."""
    rng = np.random.default_rng(11)
    n_basis = 8
    true = ProMPLibrary(n_basis=n_basis, gamma=1e-2)._new_promp()
    true.set_distribution(np.zeros(n_basis), 1e-2 * np.eye(n_basis), 1)
    phase = np.linspace(0, 1, 60)
    demos = list(true.sample_trajectories(phase, 30, rng, noise=False))
    fixed = ProMPLibrary(n_basis=n_basis, gamma=2e-2, seed=0).fit(demos)
    paper = ProMPLibrary(n_basis=n_basis, gamma=2e-2, seed=0, prior_update="previous").fit(demos)
    assert fixed.n_promps == 1
    assert paper.n_promps > 3


def test_pose_demos_align_quaternion_signs():
    rng = np.random.default_rng(4)
    demo = smooth_pose_trajectory(rng)
    lib = ProMPLibrary(n_basis=6, seed=1)
    lib.add_demo(demo)
    flipped = demo.copy()
    flipped[:, 3:] *= -1.0
    flipped[10:, 3:] *= -1.0  # a sign discontinuity inside the demonstration as well
    res = lib.add_demo(flipped)
    assert (res.promp_index, res.is_new) == (0, False)
    assert res.distance < 1e-3
    np.testing.assert_allclose(lib.weights_[0][1], lib.weights_[0][0], atol=1e-6)


def test_fit_starts_afresh():
    """fit() on a used library equals fit() on a new one (no stale quaternion reference)."""
    rng = np.random.default_rng(8)
    first, second = smooth_pose_trajectory(rng), smooth_pose_trajectory(rng)
    second[:, 3:] *= np.sign(second[0, 3:] @ first[0, 3:]) * -1.0  # opposite hemispheres
    used = ProMPLibrary(n_basis=6, seed=2)
    used.add_demo(first)
    used.fit([second])
    fresh = ProMPLibrary(n_basis=6, seed=2).fit([second])
    np.testing.assert_array_equal(used.reference_quat_, fresh.reference_quat_)
    np.testing.assert_array_equal(used.promps_[0].mean_, fresh.promps_[0].mean_)
    assert used.n_promps == 1 and used.assignments_ == [0]


def test_serialisation_round_trip_is_exact():
    rng = np.random.default_rng(5)
    lib = ProMPLibrary(n_basis=6, seed=4, n_threshold_samples=200)
    for k in range(5):
        demo = smooth_pose_trajectory(np.random.default_rng(k % 2))
        demo[:, :3] += rng.normal(0, 1e-3, 3)
        lib.add_demo(demo)
    back = ProMPLibrary.from_dict(json.loads(json.dumps(lib.to_dict())))
    assert back.get_params() == lib.get_params()
    assert back.assignments_ == lib.assignments_ and back.thresholds_ == lib.thresholds_
    for a, b in zip(back.promps_, lib.promps_, strict=True):
        np.testing.assert_array_equal(a.mean_, b.mean_)
        np.testing.assert_array_equal(a.cov_, b.cov_)
    for a, b in zip(back.weights_ + back.prior_covs_, lib.weights_ + lib.prior_covs_, strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(back.reference_quat_, lib.reference_quat_)
    nxt = smooth_pose_trajectory(np.random.default_rng(9))
    assert back.add_demo(nxt) == lib.add_demo(nxt)
    np.testing.assert_array_equal(back.promps_[-1].cov_, lib.promps_[-1].cov_)
    empty = ProMPLibrary.from_dict(json.loads(json.dumps(ProMPLibrary(n_basis=3).to_dict())))
    assert empty.n_promps == 0 and empty.n_basis == 3


def test_add_demo_does_not_mutate_and_accepts_times():
    rng = np.random.default_rng(6)
    demo = smooth_pose_trajectory(rng, 25)
    demo[:, 3:] *= 1.001  # slightly non-unit: renormalised internally, not in the caller's array
    times = np.cumsum(rng.uniform(0.01, 0.1, 25))
    before = demo.copy(), times.copy()
    lib = ProMPLibrary(n_basis=6)
    lib.add_demo(demo, times)
    np.testing.assert_array_equal(demo, before[0])
    np.testing.assert_array_equal(times, before[1])
    assert isinstance(lib.promps_[0], ProMP)


def test_library_bad_input():
    rng = np.random.default_rng(7)
    demo = smooth_pose_trajectory(rng, 20)
    lib = ProMPLibrary(n_basis=5)
    with pytest.raises(ValueError, match="at least two samples"):
        lib.add_demo(demo[:1])
    bad = demo.copy()
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match="NaN or inf"):
        lib.add_demo(bad)
    bad = demo.copy()
    bad[5, 3:] = 0.0
    with pytest.raises(ValueError, match="zero quaternion"):
        lib.add_demo(bad)
    bad = demo.copy()
    bad[5, 3:] *= 3.0
    with pytest.raises(ValueError, match="not a unit quaternion"):
        lib.add_demo(bad)
    with pytest.raises(ValueError, match="strictly increasing"):
        lib.add_demo(demo, np.r_[np.arange(19.0), 5.0])
    with pytest.raises(ValueError, match="shape"):
        lib.add_demo(np.zeros((3, 4, 7)))
    lib.add_demo(demo)
    with pytest.raises(ValueError, match="3 state dimensions, library has 7"):
        lib.add_demo(np.zeros((10, 3)))
    with pytest.raises(ValueError, match="gamma must be positive"):
        ProMPLibrary(gamma=0.0).add_demo(demo)
    with pytest.raises(ValueError, match="map_weight"):
        ProMPLibrary(map_weight=1.5).add_demo(demo)
    with pytest.raises(ValueError, match="n_threshold_samples"):
        ProMPLibrary(n_threshold_samples=3).add_demo(demo)
