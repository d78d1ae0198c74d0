"""Acquisition functions for active learning of a ProMP library (Secs. III-C and III-D).

Every utility scores candidate contexts :math:`\\eta` (shape ``(C, 3)``): **higher = more
informative**. All are vectorised over candidates, ProMPs and grasp-GMM components.

For candidate :math:`\\eta`, grasp component :math:`r` (weight :math:`\\beta_r`, mapped to the
base frame as :math:`\\tilde y_r = \\tilde\\mu_r`, :math:`\\tilde\\Sigma_r`, see
:mod:`alpromp.context`) and ProMP :math:`j` with marginal :math:`N(m_j, S_j + \\Sigma_y)` at the
grasp phase :math:`z_g`:

* **Likelihood** (Eq. ``p_feasible``). Condition ProMP :math:`j` on :math:`(\\tilde y_r,
  \\tilde\\Sigma_r)` at :math:`z_g`; its marginal there becomes
  :math:`m' = m_j + S_j M^{-1} (\\tilde y_r - m_j)`, :math:`S' = S_j - S_j M^{-1} S_j` with
  :math:`M = \\tilde\\Sigma_r + S_j`. Then
  :math:`p(\\eta \\mid z=j) = \\sum_r \\beta_r N(\\tilde y_r \\mid m', S' + \\Sigma_y)`.
  (Conditioning in weight space and projecting with :math:`\\Psi_{z_g}` gives exactly these
  :math:`d \\times d` expressions, which is why no :math:`dn \\times dn` algebra is needed here.)
* **Posterior** with a uniform prior: :math:`p(z=j \\mid \\eta) \\propto p(\\eta \\mid z=j)`.
* **Least Confident** (Eq. ``least_confident``): :math:`1 - p(z_1 \\mid \\eta)`.
* **Minimum Margin** (Eq. ``min_margin``): :math:`p(z_2 \\mid \\eta) - p(z_1 \\mid \\eta)`.
* **Max Entropy** (Eq. ``max_entropy``): :math:`-\\sum_z p(z \\mid \\eta) \\log p(z \\mid \\eta)`.
* **Greatest Mahalanobis Distance** (Eq. ``greatest_mahalanobis``):
  :math:`\\min_{j, r} \\sqrt{(\\tilde y_r - m_j)^T (S_j + \\Sigma_y)^{-1} (\\tilde y_r - m_j)}`.

Quaternions are a double cover: for each (candidate, ProMP, component) the transformed grasp
pose is flipped (mean and its cross-covariances, exactly) into the hemisphere of the ProMP's
mean quaternion before comparing.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import linalg, stats
from scipy.special import logsumexp

from alpromp._linalg import (
    batched_cholesky,
    batched_gaussian_logpdf,
    batched_solve_spd,
    robust_cholesky,
)
from alpromp._validation import check_contexts
from alpromp.context import GraspPoseGMM
from alpromp.library import ProMPLibrary
from alpromp.promp import ProMP

STRATEGIES = ("random", "least_confident", "min_margin", "max_entropy", "greatest_mahalanobis")
_CHUNK_MATRICES = 60_000  # (candidate, ProMP, component) triples per vectorised block
# entries (i, k) of a pose covariance that change sign when the quaternion is negated
_CROSS = np.zeros((7, 7))
_CROSS[:3, 3:] = _CROSS[3:, :3] = 1.0


@dataclass(frozen=True)
class GraspMarginals:
    """Marginals of every ProMP of a library at the grasp phase.

    Attributes
    ----------
    means : ndarray (J, 7)
    covs : ndarray (J, 7, 7)
        :math:`S_j = \\Psi \\Sigma_w^j \\Psi^T`, *without* observation noise.
    noise : ndarray (7, 7)
        :math:`\\Sigma_y` (shared by the library's ProMPs).
    """

    means: np.ndarray
    covs: np.ndarray
    noise: np.ndarray

    @classmethod
    def of(cls, library: ProMPLibrary, grasp_phase: float = 1.0) -> GraspMarginals:
        """Compute the marginals of ``library`` at ``grasp_phase``."""
        if library.n_promps == 0:
            raise ValueError("the library is empty: add at least one demonstration first")
        if library.n_dims_ != 7:
            raise ValueError(f"acquisition needs pose states (d = 7), library has d = {library.n_dims_}")
        noise = library.promps_[0].noise_
        means, covs = zip(*(p.marginal_at(grasp_phase) for p in library.promps_), strict=True)
        return cls(np.stack(means), np.stack(covs) - noise, noise)


def _aligned_diffs(marg: GraspMarginals, means: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Differences ``(C, J, R, 7)`` between sign-aligned grasp poses and ProMP means, and signs."""
    dots = np.einsum("cri,ji->cjr", means[..., 3:], marg.means[:, 3:])
    sign = np.where(dots < 0.0, -1.0, 1.0)
    y = np.broadcast_to(means[:, None], (means.shape[0], len(marg.means)) + means.shape[1:]).copy()
    y[..., 3:] *= sign[..., None]
    return y - marg.means[None, :, None, :], sign


def mahalanobis_distances(
    library: ProMPLibrary, grasp_model: GraspPoseGMM, contexts: object, grasp_phase: float = 1.0
) -> np.ndarray:
    """Distances ``(C, J, R)`` of transformed grasp components to ProMP marginals at the grasp."""
    ctx = check_contexts(contexts)
    marg = GraspMarginals.of(library, grasp_phase)
    means, _ = grasp_model.in_base_frame(ctx)
    diff, _ = _aligned_diffs(marg, means)
    out = np.empty(diff.shape[:-1])
    for j in range(len(marg.means)):
        chol = robust_cholesky(marg.covs[j] + marg.noise, "ProMP marginal covariance")
        flat = diff[:, j].reshape(-1, 7).T
        sol = linalg.solve_triangular(chol, flat, lower=True, check_finite=False)
        out[:, j] = np.sqrt(np.einsum("ij,ij->j", sol, sol)).reshape(diff.shape[0], -1)
    return out


def _log_likelihood_block(
    marg: GraspMarginals, means: np.ndarray, covs: np.ndarray, log_beta: np.ndarray
) -> np.ndarray:
    diff, sign = _aligned_diffs(marg, means)  # (C, J, R, 7), (C, J, R)
    c, j, r = sign.shape
    n = c * j * r
    # flipped component covariances in index-major layout (7, 7, C, J, R)
    cov_t = np.moveaxis(covs, (2, 3), (0, 1))[:, :, :, None, :]
    flip = 1.0 + (sign[None, None] - 1.0) * _CROSS[:, :, None, None, None]
    sigma_tilde = (cov_t * flip).reshape(7, 7, n)
    s_j = np.broadcast_to(np.moveaxis(marg.covs, 0, -1)[:, :, None, :, None], (7, 7, c, j, r))
    s_j = s_j.reshape(7, 7, n)
    delta = np.moveaxis(diff, -1, 0).reshape(7, n)
    lower = batched_cholesky(sigma_tilde + s_j)
    # residual of the conditioned mean: sigma_tilde M^{-1} delta
    resid = np.einsum("ikn,kn->in", sigma_tilde, batched_solve_spd(lower, delta))
    s_cond = s_j - np.einsum("ikn,kln->iln", s_j, batched_solve_spd(lower, s_j))
    s_cond = 0.5 * (s_cond + np.swapaxes(s_cond, 0, 1)) + marg.noise[:, :, None]
    logpdf = batched_gaussian_logpdf(resid, s_cond).reshape(c, j, r)
    return logsumexp(logpdf + log_beta, axis=-1)


def log_likelihoods(
    library: ProMPLibrary, grasp_model: GraspPoseGMM, contexts: object, grasp_phase: float = 1.0
) -> np.ndarray:
    """``log p(eta | z = j)`` of Eq. ``p_feasible``, shape ``(C, J)``."""
    ctx = check_contexts(contexts)
    marg = GraspMarginals.of(library, grasp_phase)
    log_beta = np.log(grasp_model.weights_)
    per_candidate = len(marg.means) * grasp_model.n_components_
    chunk = max(1, _CHUNK_MATRICES // per_candidate)
    out = np.empty((len(ctx), len(marg.means)))
    for start in range(0, len(ctx), chunk):
        means, covs = grasp_model.in_base_frame(ctx[start : start + chunk])
        out[start : start + chunk] = _log_likelihood_block(marg, means, covs, log_beta)
    return out


def class_posteriors(log_lik: np.ndarray) -> np.ndarray:
    """``p(z | eta)`` from log-likelihoods ``(C, J)`` with a uniform prior (Bayes' rule)."""
    log_lik = np.asarray(log_lik, dtype=float)
    return np.exp(log_lik - logsumexp(log_lik, axis=1, keepdims=True))


def least_confident(posteriors: np.ndarray) -> np.ndarray:
    """``1 - max_z p(z | eta)`` (Eq. ``least_confident``)."""
    return 1.0 - np.max(posteriors, axis=1)


def min_margin(posteriors: np.ndarray) -> np.ndarray:
    """``p(z_2 | eta) - p(z_1 | eta)`` (Eq. ``min_margin``): higher = smaller margin."""
    if posteriors.shape[1] < 2:
        return -np.max(posteriors, axis=1)
    top2 = -np.partition(-posteriors, 1, axis=1)[:, :2]
    return top2[:, 1] - top2[:, 0]


def max_entropy(posteriors: np.ndarray) -> np.ndarray:
    """``-sum_z p log p`` (Eq. ``max_entropy``), in nats."""
    p = np.asarray(posteriors, dtype=float)
    return -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), axis=1)


def greatest_mahalanobis(
    library: ProMPLibrary, grasp_model: GraspPoseGMM, contexts: object, grasp_phase: float = 1.0
) -> np.ndarray:
    """Utility of Eq. ``greatest_mahalanobis``: min over ProMPs and components, ``(C,)``."""
    d = mahalanobis_distances(library, grasp_model, contexts, grasp_phase)
    return d.reshape(d.shape[0], -1).min(axis=1)


_POSTERIOR_UTILITIES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "least_confident": least_confident,
    "min_margin": min_margin,
    "max_entropy": max_entropy,
}


def utilities(
    strategy: str,
    library: ProMPLibrary,
    grasp_model: GraspPoseGMM,
    contexts: object,
    grasp_phase: float = 1.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray:
    """Utilities ``(C,)`` of ``strategy`` (one of :data:`STRATEGIES`) for candidate contexts."""
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown strategy {strategy!r}; choose one of {', '.join(STRATEGIES)}")
    ctx = check_contexts(contexts)
    if strategy == "random":
        return np.random.default_rng(rng).random(len(ctx))
    if strategy == "greatest_mahalanobis":
        return greatest_mahalanobis(library, grasp_model, ctx, grasp_phase)
    log_lik = log_likelihoods(library, grasp_model, ctx, grasp_phase)
    return _POSTERIOR_UTILITIES[strategy](class_posteriors(log_lik))


def query(
    candidates: object,
    strategy: str,
    library: ProMPLibrary,
    grasp_model: GraspPoseGMM,
    batch_size: int = 1,
    return_utilities: bool = False,
    grasp_phase: float = 1.0,
    rng: np.random.Generator | int | None = None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Indices of the ``batch_size`` most informative candidates (modAL / scikit-activeml style).

    Ties are broken by candidate order. With ``return_utilities`` the utilities of all
    candidates are returned as well.
    """
    ctx = check_contexts(candidates, "candidates")
    if not 1 <= int(batch_size) <= len(ctx):
        raise ValueError(f"batch_size must be between 1 and {len(ctx)}, got {batch_size}")
    u = utilities(strategy, library, grasp_model, ctx, grasp_phase, rng)
    idx = np.argsort(-u, kind="stable")[: int(batch_size)]
    return (idx, u) if return_utilities else idx


@dataclass(frozen=True)
class Match:
    """The ProMP and grasp component chosen for one context (for deployment).

    Attributes
    ----------
    promp_index, component : int
    distance : float
        Their Mahalanobis distance (the Greatest-Mahalanobis measure for this context).
    confidence : float
        :math:`P(\\chi^2_7 \\ge d^2)`: the probability that a pose drawn from the ProMP's own
        marginal is at least this far away (1 = at the mean, near 0 = far outside the ProMP).
    promp : ProMP
        ProMP ``promp_index`` conditioned on the component's (transformed) mean and covariance.
    """

    promp_index: int
    component: int
    distance: float
    confidence: float
    promp: ProMP


def best_match(
    library: ProMPLibrary, grasp_model: GraspPoseGMM, context: object, grasp_phase: float = 1.0
) -> Match:
    """Pick the (ProMP, component) pair with the smallest Mahalanobis distance and condition."""
    ctx = check_contexts(context, "context")
    if len(ctx) != 1:
        raise ValueError("best_match takes exactly one context")
    d = mahalanobis_distances(library, grasp_model, ctx, grasp_phase)[0]
    j, r = np.unravel_index(int(np.argmin(d)), d.shape)
    marg_mean = library.promps_[j].marginal_at(grasp_phase)[0]
    means, covs = grasp_model.in_base_frame(ctx)
    y, cov = means[0, r].copy(), covs[0, r].copy()
    if y[3:] @ marg_mean[3:] < 0:
        y[3:] *= -1.0
        cov *= 1.0 - 2.0 * _CROSS
    conditioned = library.promps_[j].condition(grasp_phase, y, cov)
    dist = float(d[j, r])
    return Match(int(j), int(r), dist, float(stats.chi2.sf(dist**2, df=7)), conditioned)
