"""ProMP: conditioning, fitting, marginals, likelihood and serialisation against ground truth."""

from __future__ import annotations

import json

import numpy as np
import pytest
from movement_primitives.promp import ProMP as PeerProMP
from scipy.stats import multivariate_normal

from alpromp.promp import ProMP, fit_weights
from conftest import random_spd


def raw_phi(z, n):
    """Normalised default basis written out from its definition (centres, width)."""
    z = np.atleast_1d(np.asarray(z, dtype=float))
    h = -1.0 / (8.0 * n**2 * np.log(0.7))
    b = np.exp(-((z[:, None] - np.linspace(0, 1, n)) ** 2) / (2 * h))
    return b / b.sum(axis=1, keepdims=True)


def psi_stack(z, n, d):
    """Stacked observation matrix ``(k d, d n)`` of the states at phases ``z`` (t-major rows)."""
    return np.vstack([np.kron(np.eye(d), row[None, :]) for row in raw_phi(z, n)])


def random_promp(rng, d=3, n=6, noise=1e-4) -> ProMP:
    dn = d * n
    mean, cov = rng.normal(0, 1, dn), random_spd(rng, dn, 0.5, 100.0)
    return ProMP(n_basis=n, noise=noise).set_distribution(mean, cov, d)


def brute_force_condition(mean, cov, psi, y, obs_cov):
    """Textbook conditional of w given y = Psi w + v, v ~ N(0, obs_cov), from the joint (w, y)."""
    joint_cov = np.block([[cov, cov @ psi.T], [psi @ cov, psi @ cov @ psi.T + obs_cov]])
    dn = len(mean)
    s_wy, s_yy = joint_cov[:dn, dn:], joint_cov[dn:, dn:]
    gain = s_wy @ np.linalg.inv(s_yy)
    return mean + gain @ (y - psi @ mean), joint_cov[:dn, :dn] - gain @ s_wy.T


@pytest.mark.parametrize("phases", [[0.3], [1.0], [0.0, 0.55], [0.1, 0.4, 0.9]])
def test_condition_equals_joint_gaussian_conditional(phases):
    rng = np.random.default_rng(len(phases))
    promp = random_promp(rng)
    k, d, n = len(phases), 3, 6
    y = rng.normal(0, 1, (k, d))
    covs = np.stack([random_spd(rng, d, 0.1) for _ in range(k)])
    cond = promp.condition(phases if k > 1 else phases[0], y if k > 1 else y[0], covs if k > 1 else covs[0])
    obs_cov = np.zeros((k * d, k * d))
    for i in range(k):
        obs_cov[i * d : (i + 1) * d, i * d : (i + 1) * d] = covs[i]
    mean, cov = brute_force_condition(promp.mean_, promp.cov_, psi_stack(phases, n, d), y.ravel(), obs_cov)
    np.testing.assert_allclose(cond.mean_, mean, rtol=1e-8, atol=1e-10)
    np.testing.assert_allclose(cond.cov_, cov, rtol=1e-7, atol=1e-10)
    assert cond is not promp and cond.n_dims_ == 3
    # the original is unchanged
    assert not np.allclose(promp.mean_, cond.mean_)


def test_exact_via_point_is_hit():
    rng = np.random.default_rng(3)
    promp = random_promp(rng, noise=0.0)
    y = np.array([0.3, -0.2, 0.8])
    cond = promp.condition(0.42, y)
    mean, cov = cond.marginal_at(0.42)
    np.testing.assert_allclose(mean, y, atol=1e-8)
    assert np.max(np.abs(cov)) < 1e-6
    ref = brute_force_condition(promp.mean_, promp.cov_, psi_stack([0.42], 6, 3), y, np.zeros((3, 3)))
    np.testing.assert_allclose(cond.mean_, ref[0], rtol=1e-6, atol=1e-8)


def peer_of(promp: ProMP) -> PeerProMP:
    peer = PeerProMP(promp.n_dims_, promp.n_basis)
    return peer.from_weight_distribution(promp.mean_.copy(), promp.cov_.copy())


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_condition_equals_movement_primitives(seed):
    rng = np.random.default_rng(seed)
    d, n = 3, 8
    promp = random_promp(rng, d, n)
    peer = peer_of(promp)
    t_max = 2.5
    via = [
        (0.4, rng.normal(0, 1, d), random_spd(rng, d, 0.05)),
        (2.5, rng.normal(0, 1, d), random_spd(rng, d, 0.01)),
    ]
    ours = promp
    for t, y, cov in via:
        ours = ours.condition(t / t_max, y, cov)
        peer = peer.condition_position(y, cov, t=t, t_max=t_max)
    np.testing.assert_allclose(ours.mean_, peer.weight_mean, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(ours.cov_, peer.weight_cov, rtol=1e-6, atol=1e-10)
    # conditioning on both at once equals the sequential conditioning
    phases, ys, covs = zip(*via, strict=True)
    both = promp.condition(np.array(phases) / t_max, np.stack(ys), np.stack(covs))
    np.testing.assert_allclose(both.mean_, ours.mean_, rtol=1e-7, atol=1e-9)
    np.testing.assert_allclose(both.cov_, ours.cov_, rtol=1e-6, atol=1e-10)


def test_marginal_trajectories_equal_movement_primitives():
    rng = np.random.default_rng(4)
    promp = random_promp(rng, 2, 10, noise=np.array([1e-3, 2e-3]))
    peer = peer_of(promp)
    times = np.linspace(0, 1, 30)
    np.testing.assert_allclose(promp.mean_trajectory(times), peer.mean_trajectory(times.copy()), rtol=1e-10)
    ours_var = promp.variance_trajectory(times) - np.diag(promp.noise_)
    np.testing.assert_allclose(ours_var, peer.var_trajectory(times.copy()), rtol=1e-9)
    mean, cov = promp.marginal_at(times)
    assert mean.shape == (30, 2) and cov.shape == (30, 2, 2)
    for t in (0, 13, 29):
        psi = psi_stack([times[t]], 10, 2)
        np.testing.assert_allclose(cov[t], psi @ promp.cov_ @ psi.T + promp.noise_, rtol=1e-10)
        np.testing.assert_allclose(mean[t], psi @ promp.mean_, rtol=1e-10)


def test_fit_recovers_known_distribution():
    """Noise-free samples of a known ProMP, of varied lengths and time spans, recover (mu, Sigma)."""
    rng = np.random.default_rng(5)
    d, n, n_demos = 2, 5, 4000
    mu = rng.normal(0, 1, d * n)
    sigma = random_spd(rng, d * n, 0.2, 20.0)
    weights = rng.multivariate_normal(mu, sigma, n_demos)
    demos, times = [], []
    for w in weights:
        t = np.sort(rng.uniform(0, 10, rng.integers(n + 2, 40)))
        phi = raw_phi((t - t[0]) / (t[-1] - t[0]), n)
        demos.append(phi @ w.reshape(d, n).T)
        times.append(t)
    promp = ProMP(n_basis=n, ridge=1e-12, cov_reg=0.0).fit(demos, times)
    se_mean = np.sqrt(np.diag(sigma) / n_demos)
    assert np.all(np.abs(promp.mean_ - mu) < 5 * se_mean)
    se_cov = np.sqrt((np.outer(np.diag(sigma), np.diag(sigma)) + sigma**2) / n_demos)
    assert np.all(np.abs(promp.cov_ - sigma) < 5 * se_cov)
    # and far from a wrong answer: the recovered covariance is not just its diagonal
    assert np.max(np.abs(promp.cov_ - np.diag(np.diag(sigma))) / se_cov) > 10


def test_fit_weights_is_ridge_regression():
    rng = np.random.default_rng(6)
    t = np.sort(rng.uniform(0, 3, 25))
    y = rng.normal(0, 1, (25, 3))
    lam = 0.1
    phi = raw_phi((t - t[0]) / (t[-1] - t[0]), 7)
    expected = np.linalg.solve(phi.T @ phi + lam * np.eye(7), phi.T @ y).T.ravel()
    from alpromp.basis import GaussianBasis

    np.testing.assert_allclose(fit_weights(GaussianBasis(7), y, t, ridge=lam), expected, rtol=1e-9)


def test_sampling_is_seeded_and_distributed():
    rng = np.random.default_rng(7)
    promp = random_promp(rng, 2, 4)
    a = promp.sample_weights(5, np.random.default_rng(1))
    b = promp.sample_weights(5, np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)
    w = promp.sample_weights(20000, 2)
    se = np.sqrt(np.diag(promp.cov_) / 20000)
    assert np.all(np.abs(w.mean(axis=0) - promp.mean_) < 5 * se)
    np.testing.assert_allclose(np.cov(w.T), promp.cov_, atol=0.05)
    traj = promp.sample_trajectories(np.linspace(0, 1, 9), 3, rng=4)
    assert traj.shape == (3, 9, 2)
    np.testing.assert_array_equal(traj, promp.sample_trajectories(np.linspace(0, 1, 9), 3, rng=4))


def test_log_likelihood_equals_stacked_gaussian():
    rng = np.random.default_rng(8)
    d, n, t_len = 2, 4, 6
    noise = random_spd(rng, d, 0.05)
    promp = ProMP(n_basis=n, noise=noise).set_distribution(rng.normal(0, 1, d * n), random_spd(rng, d * n), d)
    times = np.sort(rng.uniform(0, 2, t_len))
    z = (times - times[0]) / (times[-1] - times[0])
    psi = psi_stack(z, n, d)  # (T d, d n), t-major rows
    cov = psi @ promp.cov_ @ psi.T + np.kron(np.eye(t_len), noise)
    for _ in range(3):
        y = rng.normal(0, 1, (t_len, d))
        expected = multivariate_normal.logpdf(y.ravel(), psi @ promp.mean_, cov)
        assert promp.log_likelihood(y, times) == pytest.approx(expected, rel=1e-9)
    # evenly spaced samples when times are omitted
    y = rng.normal(0, 1, (t_len, d))
    psi = psi_stack(np.linspace(0, 1, t_len), n, d)
    cov = psi @ promp.cov_ @ psi.T + np.kron(np.eye(t_len), noise)
    expected = multivariate_normal.logpdf(y.ravel(), psi @ promp.mean_, cov)
    assert promp.log_likelihood(y) == pytest.approx(expected, rel=1e-9)


def test_serialisation_round_trip_is_exact():
    rng = np.random.default_rng(9)
    promp = ProMP(n_basis=5, width=0.01, ridge=1e-3, noise=np.array([1e-3, 2e-4]), cov_reg=1e-7)
    promp.set_distribution(rng.normal(0, 1, 10) / 3.0, random_spd(rng, 10) / 7.0, 2)
    back = ProMP.from_dict(json.loads(json.dumps(promp.to_dict())))
    np.testing.assert_array_equal(back.mean_, promp.mean_)
    np.testing.assert_array_equal(back.cov_, promp.cov_)
    np.testing.assert_array_equal(back.noise_, promp.noise_)
    assert back.get_params().keys() == promp.get_params().keys()
    assert (back.n_basis, back.width, back.ridge, back.cov_reg) == (5, 0.01, 1e-3, 1e-7)
    for a, b in zip(back.marginal_at(0.37), promp.marginal_at(0.37), strict=True):
        np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="not a serialised ProMP"):
        ProMP.from_dict({"mean": []})


def test_fit_does_not_mutate_and_accepts_any_lengths():
    rng = np.random.default_rng(10)
    demos = [rng.normal(0, 1, (m, 3)) for m in (2, 9, 51)]
    times = [np.cumsum(rng.uniform(0.1, 1, len(dm))) for dm in demos]
    copies = [dm.copy() for dm in demos], [t.copy() for t in times]
    promp = ProMP(n_basis=4).fit(demos, times)
    assert promp.mean_.shape == (12,)
    for a, b in zip(demos + times, copies[0] + copies[1], strict=True):
        np.testing.assert_array_equal(a, b)


def test_bad_input():
    rng = np.random.default_rng(11)
    good = rng.normal(0, 1, (10, 2))
    with pytest.raises(ValueError, match="at least two samples"):
        ProMP(4).fit([good[:1]])
    with pytest.raises(ValueError, match="shape"):
        ProMP(4).fit([rng.normal(0, 1, (3, 4, 2))])
    with pytest.raises(ValueError, match="NaN or inf"):
        ProMP(4).fit([np.where(np.eye(10, 2) > 0, np.nan, good)])
    with pytest.raises(ValueError, match="NaN or inf"):
        ProMP(4).fit([good], [np.r_[np.arange(9.0), np.inf]])
    with pytest.raises(ValueError, match="strictly increasing"):
        ProMP(4).fit([good], [np.r_[np.arange(9.0), 3.0]])
    with pytest.raises(ValueError, match="times has 9 entries"):
        ProMP(4).fit([good], [np.arange(9.0)])
    with pytest.raises(ValueError, match="same state dimension"):
        ProMP(4).fit([good, rng.normal(0, 1, (10, 3))])
    with pytest.raises(ValueError, match="at least one demonstration"):
        ProMP(4).fit([])
    with pytest.raises(ValueError, match="not fitted"):
        ProMP(4).marginal_at(0.5)
    promp = ProMP(4).fit([good, good + 0.1, good - 0.2])
    with pytest.raises(ValueError, match=r"y must have shape \(1, 2\)"):
        promp.condition(0.5, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="cov must have shape"):
        promp.condition(0.5, [1.0, 2.0], np.eye(3))
    with pytest.raises(ValueError, match="phase values"):
        promp.condition(1.5, [1.0, 2.0])
    with pytest.raises(ValueError, match="NaN or inf"):
        promp.condition(0.5, [1.0, np.nan])
    with pytest.raises(ValueError, match="2 columns"):
        promp.log_likelihood(rng.normal(0, 1, (5, 3)))
    with pytest.raises(ValueError, match="mean has 3 entries"):
        ProMP(4).set_distribution(np.zeros(3), np.eye(3), 1)
    with pytest.raises(ValueError, match="cov must have shape"):
        ProMP(4).set_distribution(np.zeros(8), np.eye(7), 2)
    with pytest.raises(ValueError, match="positive semi-definite"):
        ProMP(4, noise=-1.0).set_distribution(np.zeros(8), np.eye(8), 2)
    with pytest.raises(ValueError, match="weights must have 8 entries"):
        promp.mahalanobis(np.zeros(5))
