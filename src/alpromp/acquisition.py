"""Acquisition functions for active learning of a ProMP library (Secs. III-C and III-D).

Every utility scores candidate contexts :math:`\\eta` (shape ``(C, 3)``): **higher = more
informative**. All are vectorised over candidates, ProMPs and grasp-GMM components. The
strategies (:mod:`alpromp.strategies`: registered objects, looked up by name by
:func:`alpromp.strategies.utilities` and :func:`alpromp.strategies.query`) are built on these
functions; this module knows none of them.

For candidate :math:`\\eta`, grasp component :math:`r` (weight :math:`\\beta_r`, mapped to the
base frame as :math:`\\tilde y_r = \\tilde\\mu_r`, :math:`\\tilde\\Sigma_r`, see
:mod:`alpromp.context`) and ProMP :math:`j` with marginal :math:`N(m_j, S_j + \\Sigma_y)` at the
grasp phase :math:`z_g` (``via_point_phase``; here the via-point model is the paper's grasp GMM):

* **Likelihood** (Eq. (17)). Condition ProMP :math:`j` on :math:`(\\tilde y_r,
  \\tilde\\Sigma_r)` at :math:`z_g`; its marginal there becomes
  :math:`m' = m_j + S_j M^{-1} (\\tilde y_r - m_j)`, :math:`S' = S_j - S_j M^{-1} S_j` with
  :math:`M = \\tilde\\Sigma_r + S_j`. Then
  :math:`p(\\eta \\mid z=j) = \\sum_r \\beta_r N(\\tilde y_r \\mid m', S' + \\Sigma_y)`.
  (Conditioning in weight space and projecting with :math:`\\Psi_{z_g}` gives exactly these
  :math:`d \\times d` expressions, which is why no :math:`dn \\times dn` algebra is needed here.)
* **Posterior** with a uniform prior: :math:`p(z=j \\mid \\eta) \\propto p(\\eta \\mid z=j)`.
* **Least Confident** (Eq. (11)): :math:`1 - p(z_1 \\mid \\eta)`.
* **Minimum Margin** (Eq. (12)): :math:`p(z_2 \\mid \\eta) - p(z_1 \\mid \\eta)`.
* **Max Entropy** (Eq. (13)): :math:`-\\sum_z p(z \\mid \\eta) \\log p(z \\mid \\eta)`.
* **Greatest Mahalanobis Distance** (Eq. (14)):
  :math:`\\min_{j, r} \\sqrt{(\\tilde y_r - m_j)^T (S_j + \\Sigma_y)^{-1} (\\tilde y_r - m_j)}`.

Quaternions are a double cover: for each (candidate, ProMP, component) the transformed grasp
pose is flipped (mean and its cross-covariances, exactly) into the hemisphere of the ProMP's
mean quaternion before comparing.

Evaluation (all exact up to rounding; see ``tests/test_acquisition.py`` for the slow reference).
:func:`log_likelihoods` uses the identity documented there, which needs the factorisations of
:math:`M_1 = \\tilde\\Sigma_r + S_j` and :math:`M_2 = \\tilde\\Sigma_r + T_j` only. These depend
on the candidate through its yaw alone, so

* when yaws repeat (grids), they are factorised once per distinct yaw and the log-likelihood
  is an exact quadratic in the candidate's ``(x, y)`` (:func:`_yaw_quadratics`);
* otherwise every quantity is an exact trigonometric polynomial in :math:`\\psi / 2` (degree
  <= 12, from the trigonometric structure of :class:`~alpromp.context.PlanarContextMap`) times a
  quadratic in ``(x, y)``, interpolated from 25 yaws (:func:`_cond_polynomials`), and a
  candidate costs a few rows of small matrix products. If the determinants vary too much over
  yaw for accurate interpolation, the per-yaw path is used.

:func:`greatest_mahalanobis` whitens with the Cholesky factors of :math:`S_j + \\Sigma_y` for
small batches and uses the (degree 4) polynomial form for large ones.

The via-points need not come from a grasp GMM: any *via-point model* (the distribution over the
pose the ProMPs are conditioned on at ``via_point_phase``) with ``weights_``,
``n_components_``, ``condition_poses(contexts) -> (means (C, R, 7), covs (C, R, 7, 7))`` and
``condition_means(contexts)`` (the first of those, possibly cheaper) works, e.g.
:class:`~alpromp.context.StartPoseModel` for ProMPs of object-frame trajectories (phase 0).
The fast paths above rely on the grasp GMM's map (:class:`~alpromp.context.PlanarContextMap`,
whose exact output ``tests/test_acquisition.py`` checks them against); other models take a
plain batched evaluation of the same formulas (:func:`_batched_log_likelihoods`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from alpromp._linalg import (
    batched_cholesky,
    batched_solve_lower,
    robust_cholesky,
    symmetrize,
)
from alpromp._validation import check_contexts
from alpromp.context import PlanarContextMap, TaskRegion
from alpromp.context_types import BoxRegion
from alpromp.library import ProMPLibrary
from alpromp.via_points import GraspPoseGMM, StartPoseModel

ViaPointModel = GraspPoseGMM | StartPoseModel

_CHUNK_MATRICES = 4_096  # (candidate, ProMP, component) triples per vectorised block
# entries (i, k) of a pose covariance that change sign when the quaternion is negated
_CROSS = np.zeros((7, 7))
_CROSS[:3, 3:] = _CROSS[3:, :3] = 1.0
_FLIP = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0])  # diagonal of D (quaternion negation)
_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class ViaPointMarginals:
    """Marginals of every ProMP of a library at the via-point's phase (the grasp phase, for the
    paper's grasp GMM).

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
    def of(cls, library: ProMPLibrary, via_point_phase: float = 1.0) -> ViaPointMarginals:
        """Compute the marginals of ``library`` at ``via_point_phase``."""
        if library.n_promps == 0:
            raise ValueError("the library is empty: add at least one demonstration first")
        if library.n_dims_ != 7:
            raise ValueError(f"acquisition needs pose states (d = 7), library has d = {library.n_dims_}")
        noise = library.promps_[0].noise_
        # Psi S_w Psi^T from the two basis contractions (equal to ProMP.marginal_at, cheaper)
        means, covs = [], []
        phis: dict = {}
        for p in library.promps_:
            key = (p.n_basis, p.width)
            if key not in phis:
                phis[key] = p.basis(via_point_phase)
            phi, n = phis[key], p.n_basis
            means.append(p.mean_.reshape(7, n) @ phi)
            half = (p.cov_.reshape(7 * n * 7, n) @ phi).reshape(7, n, 7)
            covs.append(np.einsum("n,knl->kl", phi, half))
        return cls(np.stack(means), symmetrize(np.stack(covs)), noise)


@dataclass(frozen=True)
class _SignedTerms:
    """Per-(ProMP, quaternion sign) quantities shared by all candidates.

    Index ``q = 2 j + s`` runs over ProMP ``j`` and sign ``s`` (0: as is, 1: quaternion part
    negated by ``D = diag(1, 1, 1, -1, -1, -1, -1)``). With :math:`K = S + \\Sigma_y`:
    ``chol_inv`` is :math:`L_K^{-1}` (whitens :math:`K`), ``gain`` is
    :math:`H = \\Sigma_y K^{-1}` and ``inner`` is :math:`T = S K^{-1} \\Sigma_y`, all
    transformed by ``D`` for ``s = 1``.
    """

    means: np.ndarray  # (Q, 7)
    covs: np.ndarray  # (Q, 7, 7)  S
    inner: np.ndarray  # (Q, 7, 7)  T
    gain: np.ndarray  # (Q, 7, 7)  H
    chol_inv: np.ndarray  # (Q, 7, 7)  L_K^{-1}
    logdet: np.ndarray  # (Q,)  log det K

    @classmethod
    def of(cls, marg: ViaPointMarginals) -> _SignedTerms:
        n_j = len(marg.means)
        k = marg.covs + marg.noise
        try:
            chol = np.linalg.cholesky(k)
        except np.linalg.LinAlgError:
            chol = np.stack([robust_cholesky(m, "ProMP marginal covariance") for m in k])
        w = np.linalg.solve(chol, np.broadcast_to(np.eye(7), k.shape))  # L_K^{-1}
        k_inv_n = np.swapaxes(w, 1, 2) @ (w @ marg.noise)  # K^{-1} Sigma_y
        logdet = 2.0 * np.log(np.einsum("jii->ji", chol)).sum(axis=1)
        flip_mat = np.outer(_FLIP, _FLIP)

        def signed(val: np.ndarray, flip: np.ndarray) -> np.ndarray:
            return np.stack([val, val * flip], axis=1).reshape((2 * n_j,) + val.shape[1:])

        return cls(
            means=signed(marg.means, _FLIP),
            covs=signed(marg.covs, flip_mat),
            inner=signed(symmetrize(marg.covs @ k_inv_n), flip_mat),
            gain=signed(np.swapaxes(k_inv_n, 1, 2), flip_mat),
            # (D K D)^{-1} = (L^{-1} D)^T (L^{-1} D): whitening for the negated sign
            chol_inv=signed(w, _FLIP),
            logdet=np.repeat(logdet, 2),
        )


def _batched_lower_inverse(lower: np.ndarray) -> np.ndarray:
    """Inverses ``(n, n, N)`` of a stack of lower-triangular factors (index-major)."""
    eye = np.zeros_like(lower)
    for i in range(lower.shape[0]):
        eye[i, i] = 1.0
    return batched_solve_lower(lower, eye)


def _logsumexp(a: np.ndarray, axis: int) -> np.ndarray:
    """``log sum exp`` over ``axis`` (a lean version of scipy's for small reductions)."""
    if a.shape[axis] <= 4:  # few terms (grasp components): elementwise over slices
        parts = list(np.moveaxis(a, axis, 0))
        top = parts[0].copy()
        for part in parts[1:]:
            np.maximum(top, part, out=top)
        top[~np.isfinite(top)] = 0.0
        total = np.zeros_like(top)
        for part in parts:
            total += np.exp(part - top)
    else:
        top = np.max(a, axis=axis, keepdims=True)
        top = np.where(np.isfinite(top), top, 0.0)
        total = np.sum(np.exp(a - top), axis=axis)
        top = np.squeeze(top, axis)
    with np.errstate(divide="ignore"):
        return top + np.log(total)


def _signs(marg: ViaPointMarginals, means: np.ndarray) -> np.ndarray:
    """Sign index ``(C, J, R)``: 1 where the grasp quaternion is in the other hemisphere."""
    c, r = means.shape[:2]
    dots = (means[..., 3:].reshape(c * r, 4) @ marg.means[:, 3:].T).reshape(c, r, -1)
    return (np.swapaxes(dots, 1, 2) < 0.0).astype(np.intp)


def align_via_points(
    means: np.ndarray, covs: np.ndarray, reference: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Flip pose Gaussians into the hemisphere of reference quaternion(s), exactly.

    ``means`` ``(..., 7)`` and ``covs`` ``(..., 7, 7)`` broadcast against ``reference``
    ``(..., 4)``; where ``mean[3:] . reference < 0`` the quaternion part is negated (``D mean``)
    and so are the cross-covariances (``D cov D``). Returns new arrays.
    """
    flip = np.einsum("...i,...i->...", means[..., 3:], reference) < 0
    means = np.where(flip[..., None], means * _FLIP, means)
    covs = np.where(flip[..., None, None], covs * (1.0 - 2.0 * _CROSS), covs)
    return means, covs


def _sign_coefficients(marg: ViaPointMarginals, gmm: GraspPoseGMM) -> np.ndarray:
    """``(2, R J)`` with ``q_r(psi) . m_j = cos(psi/2) a + sin(psi/2) b`` (columns (R, J)).

    The base-frame grasp quaternion is :math:`L(q_\\psi) \\mu_q` with
    :math:`L(q_\\psi) = \\cos\\frac\\psi2 I + \\sin\\frac\\psi2 L(k)`
    (:attr:`PlanarContextMap.YAW_GENERATOR`), linear in the half-angle cosine and sine.
    """
    mq = gmm.means_[:, 3:]
    rot = mq @ PlanarContextMap.YAW_GENERATOR.T  # k ⊗ mu_q
    return np.stack([mq @ marg.means[:, 3:].T, rot @ marg.means[:, 3:].T]).reshape(2, -1)


def _whitened_sq_norms(a: np.ndarray, b: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``|| a_q y_n - b_q ||^2`` for ``a`` ``(Q, 7, 7)``, ``b`` ``(Q, 7)``, ``y`` ``(N, 7)`` -> ``(Q, N)``."""
    z = (a.reshape(-1, 7) @ y.T).reshape(a.shape[0], 7, -1)
    z -= b[:, :, None]
    return np.einsum("qin,qin->qn", z, z)


def _select_sign(per_q: np.ndarray, sign: np.ndarray) -> np.ndarray:
    """From ``(C, R, J, 2)`` values pick the sign given by ``sign`` ``(C, J, R)`` -> ``(C, J, R)``."""
    per_q = np.moveaxis(per_q, 1, 2)  # (C, J, R, 2)
    return np.where(sign == 0, per_q[..., 0], per_q[..., 1])


def mahalanobis_distances(
    library: ProMPLibrary, via_point_model: ViaPointModel, contexts: object, via_point_phase: float = 1.0
) -> np.ndarray:
    """Distances ``(C, J, R)`` of the via-point model's components (mapped to the base frame by
    each context) to the ProMP marginals at ``via_point_phase``."""
    ctx = check_contexts(contexts, dim=None)
    marg = ViaPointMarginals.of(library, via_point_phase)
    via_point_model._check_fitted()
    terms = _SignedTerms.of(marg)
    bias = np.einsum("qik,qk->qi", terms.chol_inv, terms.means)
    n_j, n_r = len(marg.means), via_point_model.n_components_
    chunk = max(1, 8 * _CHUNK_MATRICES // (n_j * n_r))
    out = np.empty((len(ctx), n_j, n_r))
    for start in range(0, len(ctx), chunk):
        means = via_point_model.condition_means(ctx[start : start + chunk])
        c = len(means)
        d2 = _whitened_sq_norms(terms.chol_inv, bias, means.reshape(-1, 7))  # (Q, c R)
        d2 = np.moveaxis(d2.reshape(n_j, 2, c, n_r), (2, 3), (0, 1))  # (c, R, J, 2)
        out[start : start + c] = np.sqrt(_select_sign(d2, _signs(marg, means)))
    return out


# Degrees in theta = yaw / 2, from the trigonometric structure of the context map (see
# PlanarContextMap): the entries of A_eta have degree _A_DEGREE (2), det(M) and adj(M) of
# M = A Sigma A^T + S degree _DET_DEGREE (8). The coefficient functions of the monomials 1, x, y,
# x^2, xy, y^2 of delta^T G delta (see _YawPolynomial), with delta = A mu + b - m affine in
# (x, y), then have the degrees below: G = adj(M) degree _DET_DEGREE, G = K^{-1} degree 0.
_A_DEGREE = max(PlanarContextMap.PLANE_FREQUENCIES)
_DET_DEGREE = 2 * sum(PlanarContextMap.PLANE_FREQUENCIES)
_COND_DEGREES = tuple(_DET_DEGREE + k * _A_DEGREE for k in (2, 1, 1, 0, 0, 0))  # (12, 10, 10, 8, 8, 8)
_K_DEGREES = tuple(k * _A_DEGREE for k in (2, 1, 1, 0, 0, 0))  # (4, 2, 2, 0, 0, 0)
_MAX_DEGREE = max(_COND_DEGREES)
_N_NODES = 2 * _MAX_DEGREE + 1  # equispaced nodes interpolate trigonometric polynomials of that degree
_REPEAT_FACTOR = 4  # log_likelihoods shares factorisations when yaws repeat this often on average
_POLY_MIN_CANDIDATES = 2_048  # greatest_mahalanobis uses the polynomial form from this size on
_DET_RANGE = 1e-6  # smallest det(M) over yaws relative to the largest for the polynomial path


def _trig_coefficients(values: np.ndarray, degree: int) -> tuple[np.ndarray, np.ndarray]:
    """Even and odd coefficients of the trigonometric interpolant of samples ``(_N_NODES, n)``.

    The samples are taken at ``theta_k = 2 pi k / _N_NODES`` of a trigonometric polynomial of
    degree <= ``degree`` <= ``_MAX_DEGREE``, so the interpolant is exact. Even coefficients multiply
    ``1, cos 2t, sin 2t, cos 4t, sin 4t, ...``, odd ones ``cos t, sin t, cos 3t, sin 3t, ...``.
    """
    c = np.fft.rfft(values, axis=0)[: degree + 1] / _N_NODES
    pairs = np.stack([2.0 * c[1:].real, -2.0 * c[1:].imag], axis=1)  # (degree, 2, n)
    even = np.concatenate([c[:1].real, pairs[1::2].reshape(-1, values.shape[1])], axis=0)
    return even, pairs[0::2].reshape(-1, values.shape[1])


class _Features:
    """Trigonometric-times-monomial features of candidate contexts (matching the coefficients).

    Built once per block for ``degrees``; lower degrees select column subsets.
    """

    def __init__(self, ctx: np.ndarray, centre: np.ndarray, degrees: tuple[int, ...] = _COND_DEGREES) -> None:
        n = len(ctx)
        # powers of exp(i psi / 2), the map's yaw quaternion (qw, qz) as a complex number:
        # cos(m t), sin(m t) for m = 1.._MAX_DEGREE without 2 _MAX_DEGREE trig calls each
        q = PlanarContextMap.quaternion(ctx[:, 2])
        z = q[:, 0] + 1j * q[:, 3]
        powers = np.cumprod(np.broadcast_to(z[:, None], (n, _MAX_DEGREE)), axis=1)
        trig = np.stack([powers.real, powers.imag], axis=-1)  # (C, _MAX_DEGREE, 2)
        self.cos_sin = trig[:, 0, :]
        x, y = ctx[:, 0] - centre[0], ctx[:, 1] - centre[1]
        mono = (None, x, y, x * x, x * y, y * y)
        self.degrees = degrees
        sizes = [(1 + 2 * (d // 2), 2 * ((d + 1) // 2)) for d in degrees]
        self.even = np.empty((n, sum(e for e, _ in sizes)))
        self.odd = np.empty((n, sum(o for _, o in sizes)))
        self._offsets = []
        off_e = off_o = 0
        for m, deg, (ne, no) in zip(mono, degrees, sizes, strict=True):
            self._offsets.append((off_e, off_o))
            even_trig = trig[:, 1:deg:2].reshape(n, -1)
            odd_trig = trig[:, 0:deg:2].reshape(n, -1)
            if m is None:
                self.even[:, off_e] = 1.0
                self.even[:, off_e + 1 : off_e + ne] = even_trig
                self.odd[:, off_o : off_o + no] = odd_trig
            else:
                self.even[:, off_e] = m
                np.multiply(even_trig, m[:, None], out=self.even[:, off_e + 1 : off_e + ne])
                np.multiply(odd_trig, m[:, None], out=self.odd[:, off_o : off_o + no])
            off_e, off_o = off_e + ne, off_o + no

    def signs(self, coef: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
        """``+1`` / ``-1`` ``(C, R, J)``: hemisphere alignment of grasp and ProMP quaternions."""
        dots = (self.cos_sin @ coef).reshape((len(self.cos_sin),) + shape)
        return np.where(dots < 0.0, -1.0, 1.0)

    def get(self, degrees: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        if degrees == self.degrees:
            return self.even, self.odd
        idx_e, idx_o = [], []
        for (off_e, off_o), deg in zip(self._offsets, degrees, strict=False):
            idx_e.extend(range(off_e, off_e + 1 + 2 * (deg // 2)))
            idx_o.extend(range(off_o, off_o + 2 * ((deg + 1) // 2)))
        if len(degrees) == 1:  # a prefix: no copy
            return self.even[:, : len(idx_e)], self.odd[:, : len(idx_o)]
        return self.even[:, idx_e], self.odd[:, idx_o]


@dataclass(frozen=True)
class _YawPolynomial:
    """Values ``(C, n)`` that are exact polynomials in ``(cos theta, sin theta, x, y)``.

    Stored as even and odd trigonometric coefficients per monomial. Evaluating with the
    quaternion of the grasp pose negated equals shifting :math:`\\theta = \\psi / 2` by
    :math:`\\pi`, which flips the sign of the odd part: ``value = even + (1 - 2 s) odd``.
    """

    degrees: tuple[int, ...]
    even: np.ndarray
    odd: np.ndarray

    @classmethod
    def fit(cls, funcs: tuple[np.ndarray, ...], degrees: tuple[int, ...]) -> _YawPolynomial:
        """From the monomials' coefficient functions sampled at the nodes, each ``(_N_NODES, n)``."""
        parts = [_trig_coefficients(f, d) for f, d in zip(funcs, degrees, strict=True)]
        return cls(degrees, np.vstack([p[0] for p in parts]), np.vstack([p[1] for p in parts]))

    def evaluate(self, feats: _Features) -> tuple[np.ndarray, np.ndarray]:
        fe, fo = feats.get(self.degrees)
        return fe @ self.even, fo @ self.odd


def _quadratic_funcs(g: np.ndarray, u: np.ndarray, n_nodes: int = _N_NODES) -> tuple[np.ndarray, ...]:
    """Coefficient functions of ``(u + p)^T G (u + p)`` for ``p = (x, y, 0, ..)``, at the nodes.

    ``g`` ``(..., 7, 7)`` symmetric and ``u`` ``(..., 7)`` with the node axis first; each output
    is flattened to ``(_N_NODES, -1)``.
    """
    gu = (g @ u[..., None])[..., 0]
    funcs = (
        np.einsum("...i,...i->...", u, gu),
        2.0 * gu[..., 0],
        2.0 * gu[..., 1],
        g[..., 0, 0],
        2.0 * g[..., 0, 1],
        g[..., 1, 1],
    )
    return tuple(np.broadcast_to(f, gu.shape[:-1]).reshape(n_nodes, -1) for f in funcs)


def _node_offsets(marg, gmm, centre):
    """Nodes' contexts and ``u = A mu_r + b - m_j`` at the nodes, ``(K, R, J, 7)``."""
    theta = 2.0 * np.pi * np.arange(_N_NODES) / _N_NODES
    nodes = np.column_stack([np.full(_N_NODES, centre[0]), np.full(_N_NODES, centre[1]), 2.0 * theta])
    mu = gmm.base_frame_means(nodes)  # (K, R, 7)
    return nodes, mu[:, :, None, :] - marg.means[None, None, :, :]


def _k_polynomial(marg, terms, gmm, centre) -> _YawPolynomial:
    """Squared Mahalanobis distances ``delta^T K^{-1} delta`` as a polynomial, columns (R, J)."""
    _, u = _node_offsets(marg, gmm, centre)
    w = terms.chol_inv[0::2]
    k_inv = np.swapaxes(w, 1, 2) @ w  # (J, 7, 7)
    return _YawPolynomial.fit(_quadratic_funcs(k_inv, u), _K_DEGREES)


def _cond_polynomials(marg, terms, gmm, centre) -> tuple[_YawPolynomial, _YawPolynomial, bool]:
    """Numerators ``delta^T adj(M1) delta``, ``delta^T H^T adj(M2) H delta`` and ``det M1, det M2``.

    Columns are ordered (which of the two, R, J). The adjugates and determinants of
    :math:`M = \\tilde\\Sigma_r(\\psi) + S` are trigonometric polynomials of degree
    ``_DET_DEGREE`` (8) in :math:`\\theta`: the trigonometric structure of
    :class:`~alpromp.context.PlanarContextMap` (a rotation by :math:`\\psi` of the position and
    by :math:`\\theta` of two quaternion planes).
    """
    nodes, u = _node_offsets(marg, gmm, centre)
    n_j, n_r = len(marg.means), gmm.n_components_
    _, sig = gmm.in_base_frame(nodes)  # (K, R, 7, 7)
    s_j, t_j, h_j = terms.covs[0::2], terms.inner[0::2], terms.gain[0::2]
    sig_t = np.moveaxis(sig, (2, 3), (0, 1))[:, :, None, :, :, None]  # (7, 7, 1, K, R, 1)
    pair = np.moveaxis(np.stack([s_j, t_j]), (2, 3), (0, 1))[:, :, :, None, None, :]  # (7, 7, 2, 1, 1, J)
    lower = batched_cholesky((sig_t + pair).reshape(7, 7, -1), jitter=0.0)
    det = np.prod(np.einsum("ii...->i...", lower), axis=0) ** 2  # (2 K R J,)
    w = np.moveaxis(_batched_lower_inverse(lower), -1, 0)  # L^{-1}, (2 K R J, 7, 7)
    adj = (np.swapaxes(w, 1, 2) @ w) * det[:, None, None]  # det(M) M^{-1}
    adj = adj.reshape(2, _N_NODES, n_r, n_j, 7, 7)
    g = np.stack([adj[0], np.swapaxes(h_j, 1, 2) @ adj[1] @ h_j], axis=1)  # (K, 2, R, J, 7, 7)
    funcs = _quadratic_funcs(g, np.broadcast_to(u[:, None], g.shape[:-1]))
    dets = np.moveaxis(det.reshape(2, _N_NODES, -1), 0, 1).reshape(_N_NODES, -1)
    # the interpolants are accurate to ~eps * max|det| / min|det| relative: refuse wild ranges
    reliable = bool(np.all(dets.min(axis=0) > _DET_RANGE * dets.max(axis=0)))
    return _YawPolynomial.fit(funcs, _COND_DEGREES), _YawPolynomial.fit((dets,), (_DET_DEGREE,)), reliable


def _signed_value(poly: _YawPolynomial, feats: _Features, sgn: np.ndarray, n: int) -> np.ndarray:
    """Evaluate ``poly`` with signs ``sgn`` ``(C, R, J)``; returns ``(n, C, R, J)``."""
    even, odd = poly.evaluate(feats)
    shape = (len(sgn), n) + sgn.shape[1:]
    return np.moveaxis(even.reshape(shape) + sgn[:, None] * odd.reshape(shape), 1, 0)


def _yaw_quadratics(marg, terms, gmm, yaws, centre) -> np.ndarray:
    """Coefficients ``(U, R, J, 6)`` of the exact log-likelihood quadratics for given yaws.

    Every term depends on the yaw only through :math:`\\tilde\\Sigma_r` and the hemisphere sign
    (which, for a component and a ProMP, is a function of the yaw alone), so for each (yaw,
    component, ProMP) the two factorisations are done once and
    :math:`\\log N = -\\frac12 (\\delta^T G \\delta + c)` with
    :math:`G = K^{-1} + H^T M_2^{-1} H - M_1^{-1}` is a quadratic in the candidate's ``(x, y)``,
    returned as coefficients of the monomials ``1, x, y, x^2, xy, y^2`` about ``centre``.
    """
    n_u, n_j, n_r = len(yaws), len(marg.means), gmm.n_components_
    rep = np.column_stack([np.full(n_u, centre[0]), np.full(n_u, centre[1]), yaws])
    mu, sig = gmm.in_base_frame(rep)  # (U, R, 7), (U, R, 7, 7)
    sgn = 1.0 - 2.0 * _signs(marg, mu).swapaxes(1, 2)  # (U, R, J)
    # sign-aligned poses and covariances per (U, R, J), index-major
    y = np.broadcast_to(np.moveaxis(mu, -1, 0)[:, :, :, None], (7, n_u, n_r, n_j)).copy()
    y[3:] *= sgn
    sig_f = np.broadcast_to(np.moveaxis(sig, (2, 3), (0, 1))[..., None], (7, 7, n_u, n_r, n_j)).copy()
    sig_f[:3, 3:] *= sgn
    sig_f[3:, :3] *= sgn
    s_j = np.moveaxis(terms.covs[0::2], 0, -1)[:, :, None, None, :]
    t_j = np.moveaxis(terms.inner[0::2], 0, -1)[:, :, None, None, :]
    mats = np.stack([sig_f + s_j, sig_f + t_j], axis=2).reshape(7, 7, -1)  # (7, 7, 2 U R J)
    lower = batched_cholesky(mats, jitter=0.0)
    logdet = 2.0 * np.log(np.einsum("ii...->i...", lower)).sum(axis=0).reshape(2, n_u, n_r, n_j)
    w = np.moveaxis(_batched_lower_inverse(lower), -1, 0).reshape(2, n_u, n_r, n_j, 7, 7)
    inv = np.swapaxes(w, -1, -2) @ w  # M1^{-1}, M2^{-1}
    h_j, wk = terms.gain[0::2], terms.chol_inv[0::2]
    g = np.swapaxes(wk, 1, 2) @ wk + np.swapaxes(h_j, 1, 2) @ inv[1] @ h_j - inv[0]  # (U, R, J, 7, 7)
    delta = np.moveaxis(y, 0, -1) - marg.means  # (U, R, J, 7) at the centre
    coef = np.stack(_quadratic_funcs(g, delta, n_u), axis=-1).reshape(n_u, n_r, n_j, 6)
    coef[..., 0] += terms.logdet[0::2] + logdet[1] - logdet[0] + 7.0 * _LOG_2PI
    return coef


def _log_lik_per_yaw(marg, terms, gmm, ctx, centre, log_beta) -> np.ndarray:
    """Log-likelihoods ``(C, J)`` from :func:`_yaw_quadratics` of the distinct yaws.

    Exact for any candidates; cheap when yaws repeat (e.g. on a grid), where the factorisations
    are shared by all candidates of one yaw.
    """
    yaws, inverse = np.unique(ctx[:, 2], return_inverse=True)
    n_u, n_j, n_r = len(yaws), len(marg.means), gmm.n_components_
    order = np.argsort(inverse, kind="stable")
    sorted_inverse = inverse[order]
    per_block = max(1, _CHUNK_MATRICES // (2 * n_r * n_j))
    per_eval = max(1, 32 * _CHUNK_MATRICES // (n_r * n_j))
    out = np.empty((len(ctx), n_j))
    for u0 in range(0, n_u, per_block):
        u1 = min(n_u, u0 + per_block)
        coef = _yaw_quadratics(marg, terms, gmm, yaws[u0:u1], centre).reshape(u1 - u0, n_r * n_j, 6)
        lo, hi = np.searchsorted(sorted_inverse, [u0, u1])
        for c0 in range(lo, hi, per_eval):
            idx = order[c0 : min(hi, c0 + per_eval)]
            x, y = ctx[idx, 0] - centre[0], ctx[idx, 1] - centre[1]
            mono = np.stack([np.ones_like(x), x, y, x * x, x * y, y * y], axis=-1)[:, :, None]
            ll = -0.5 * np.matmul(coef[inverse[idx] - u0], mono).reshape(-1, n_r, n_j)
            out[idx] = _logsumexp(ll + log_beta[:, None], axis=1)
    return out


def _planar_gmm(via_point_model: ViaPointModel) -> bool:
    """Whether the fast paths apply: a grasp GMM mapped by the planar map
    (:class:`~alpromp.context.PlanarContextMap`); every other model and context type takes the
    exact path, which holds for any map ``g`` (:mod:`alpromp.context_types`)."""
    return isinstance(via_point_model, GraspPoseGMM) and isinstance(
        via_point_model.context_map, PlanarContextMap
    )


def _centre(ctx: np.ndarray) -> np.ndarray:
    return 0.5 * (ctx[:, :2].min(axis=0) + ctx[:, :2].max(axis=0))


LIKELIHOODS = ("conditioned", "marginal")
#: How :func:`log_likelihoods` evaluates Eq. (17): ``exact`` (the in-source reference), the two
#: fast forms for a grasp GMM, or ``auto`` (chosen by the candidates; every form agrees with
#: ``exact`` to about 1e-9, see tests/test_acquisition.py).
METHODS = ("auto", "exact", "per_yaw", "polynomial")


def log_likelihoods(
    library: ProMPLibrary,
    via_point_model: ViaPointModel,
    contexts: object,
    via_point_phase: float = 1.0,
    likelihood: str = "conditioned",
    method: str = "auto",
) -> np.ndarray:
    """``log p(eta | z = j)``, shape ``(C, J)``: Eq. (17) or the ProMP's marginal.

    ``likelihood="conditioned"`` is the paper's Eq. (17): the density of the via-point
    under ProMP ``j`` *after* conditioning on it. For a via-point much tighter than the ProMP's
    marginal (the start pose of object-frame ProMPs) that density hardly depends on ``j``: the
    conditioned marginal collapses onto the via-point whatever the ProMP, and the class
    posteriors become uniform. ``likelihood="marginal"`` is the ProMP's marginal at the
    via-point's phase (Eq. (5), the density the paper's feasibility extension
    uses), :math:`\\sum_r \\beta_r N(\\tilde y_r \\mid m_j, S_j + \\tilde\\Sigma_r + \\Sigma_y)`,
    informative for any via-point (always evaluated by :func:`_batched_log_likelihoods`).

    Evaluated through the exact identity (joint Gaussian of the conditioning observation and
    the predicted state, both equal to :math:`\\tilde y_r`)

    .. math::
        \\log N(\\tilde y \\mid m', S' + \\Sigma_y) = \\log N(\\delta; 0, K)
        + \\log N(\\Sigma_y K^{-1} \\delta; 0, \\tilde\\Sigma + T) - \\log N(\\delta; 0, \\tilde\\Sigma + S)

    with :math:`\\delta = \\tilde y - m`, :math:`K = S + \\Sigma_y` and
    :math:`T = S K^{-1} \\Sigma_y`. The yaw dependence of every term is an exact trigonometric
    polynomial (see :class:`_YawPolynomial`), so after a fixed set-up cost each candidate costs a
    few small matrix products.

    ``method`` (one of :data:`METHODS`): ``"exact"`` evaluates Eq. (17) directly, batched over
    candidates (:func:`_batched_log_likelihoods`: the reference the others are tested against).
    For the paper's grasp GMM and ``likelihood="conditioned"``: ``"per_yaw"`` shares one
    factorisation per distinct yaw; ``"polynomial"`` the trigonometric polynomials, falling back
    to ``per_yaw`` where the interpolated determinants would lose accuracy. ``"auto"`` (default)
    takes ``per_yaw`` when yaws repeat (a grid), else ``polynomial``, and ``exact`` wherever the
    fast forms do not apply.
    """
    if likelihood not in LIKELIHOODS:
        raise ValueError(f"likelihood must be one of {LIKELIHOODS}, got {likelihood!r}")
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    ctx = check_contexts(contexts, dim=None)
    marg = ViaPointMarginals.of(library, via_point_phase)
    via_point_model._check_fitted()
    fast = likelihood == "conditioned" and _planar_gmm(via_point_model)
    if method in ("per_yaw", "polynomial") and not fast:
        raise ValueError(
            f"method {method!r} needs a GraspPoseGMM of planar contexts and likelihood='conditioned'"
        )
    if method == "exact" or not fast:
        return _batched_log_likelihoods(marg, via_point_model, ctx, conditioned=likelihood == "conditioned")
    terms = _SignedTerms.of(marg)
    log_beta = np.log(via_point_model.weights_)
    n_j, n_r = len(marg.means), via_point_model.n_components_
    centre = _centre(ctx)
    repeated = _REPEAT_FACTOR * len(np.unique(ctx[:, 2])) <= len(ctx)
    if method == "per_yaw" or (method == "auto" and repeated):
        return _log_lik_per_yaw(marg, terms, via_point_model, ctx, centre, log_beta)
    cond, dets, reliable = _cond_polynomials(marg, terms, via_point_model, centre)
    if not reliable:  # nearly singular M somewhere: the interpolated determinants lose accuracy
        return _log_lik_per_yaw(marg, terms, via_point_model, ctx, centre, log_beta)
    k_poly = _k_polynomial(marg, terms, via_point_model, centre)
    ld_k = terms.logdet[0::2]
    sign_coef = _sign_coefficients(marg, via_point_model)
    chunk = max(1, 32 * _CHUNK_MATRICES // (n_j * n_r))
    out = np.empty((len(ctx), n_j))
    for start in range(0, len(ctx), chunk):
        block = ctx[start : start + chunk]
        feats = _Features(block, centre)
        sgn = feats.signs(sign_coef, (n_r, n_j))
        num = _signed_value(cond, feats, sgn, 2)
        det = _signed_value(dets, feats, sgn, 2)
        q_k = _signed_value(k_poly, feats, sgn, 1)[0]
        quad = q_k + num[1] / det[1] - num[0] / det[0]
        ll = -0.5 * (quad + ld_k + np.log(det[1] / det[0]) + 7.0 * _LOG_2PI)
        out[start : start + chunk] = _logsumexp(ll + log_beta[:, None], axis=1)
    return out


def _batched_log_likelihoods(
    marg: ViaPointMarginals, model: ViaPointModel, ctx: np.ndarray, conditioned: bool = True
) -> np.ndarray:
    """Eq. (17) evaluated directly, batched over (candidate, component, ProMP).

    With :math:`\\delta = \\tilde y - m`, :math:`M = \\tilde\\Sigma + S`, :math:`G = S M^{-1}`:
    :math:`m' = m + G \\delta`, :math:`S' = S - G S`, and
    :math:`\\log N(\\tilde y \\mid m', S' + \\Sigma_y)` with :math:`\\tilde y - m' = (I - G) \\delta`.
    With ``conditioned=False``, the marginal :math:`\\log N(\\tilde y \\mid m, M + \\Sigma_y)`.
    """
    log_w = np.log(model.weights_)
    n_j = len(marg.means)
    out = np.empty((len(ctx), n_j))
    chunk = max(1, _CHUNK_MATRICES // (n_j * model.n_components_))
    for start in range(0, len(ctx), chunk):
        means, covs = model.condition_poses(ctx[start : start + chunk])  # (c, R, 7), (c, R, 7, 7)
        # (c, R, J, 7), (c, R, J, 7, 7): each component in the hemisphere of each ProMP's mean
        y, sig = align_via_points(means[:, :, None], covs[:, :, None], marg.means[:, 3:])
        delta = y - marg.means  # (c, R, J, 7)
        if conditioned:
            gain = np.swapaxes(np.linalg.solve(sig + marg.covs, marg.covs), -1, -2)  # S M^{-1} (symmetric M)
            resid = delta - np.einsum("...ik,...k->...i", gain, delta)
            pred = symmetrize(marg.covs - gain @ marg.covs) + marg.noise
        else:
            resid, pred = delta, symmetrize(sig + marg.covs) + marg.noise
        chol = np.linalg.cholesky(pred)
        z = np.linalg.solve(chol, resid[..., None])[..., 0]
        logdet = 2.0 * np.log(np.einsum("...ii->...i", chol)).sum(axis=-1)
        ll = -0.5 * (np.einsum("...i,...i->...", z, z) + logdet + 7.0 * _LOG_2PI)  # (c, R, J)
        out[start : start + len(means)] = _logsumexp(ll + log_w[None, :, None], axis=1)
    return out


def class_posteriors(log_lik: np.ndarray) -> np.ndarray:
    """``p(z | eta)`` from log-likelihoods ``(C, J)`` with a uniform prior (Bayes' rule)."""
    log_lik = np.asarray(log_lik, dtype=float)
    return np.exp(log_lik - _logsumexp(log_lik, axis=1)[:, None])


def least_confident(posteriors: np.ndarray) -> np.ndarray:
    """``1 - max_z p(z | eta)`` (Eq. (11))."""
    return 1.0 - np.max(posteriors, axis=1)


def min_margin(posteriors: np.ndarray) -> np.ndarray:
    """``p(z_2 | eta) - p(z_1 | eta)`` (Eq. (12)): higher = smaller margin."""
    if posteriors.shape[1] < 2:
        return -np.max(posteriors, axis=1)
    top2 = -np.partition(-posteriors, 1, axis=1)[:, :2]
    return top2[:, 1] - top2[:, 0]


def max_entropy(posteriors: np.ndarray) -> np.ndarray:
    """``-sum_z p log p`` (Eq. (13)), in nats."""
    p = np.asarray(posteriors, dtype=float)
    return -np.sum(np.where(p > 0, p * np.log(np.where(p > 0, p, 1.0)), 0.0), axis=1)


def greatest_mahalanobis(
    library: ProMPLibrary,
    via_point_model: ViaPointModel,
    contexts: object,
    via_point_phase: float = 1.0,
    method: str = "auto",
) -> np.ndarray:
    """Utility of Eq. (14): min over ProMPs and components, ``(C,)``.

    ``method="exact"`` takes the minimum of :func:`mahalanobis_distances` (the reference);
    ``"polynomial"`` (a grasp GMM only) evaluates the squared distances as exact polynomials in
    :math:`(\\cos\\frac\\psi2, \\sin\\frac\\psi2, x, y)` (see :func:`log_likelihoods`);
    ``"auto"`` (default) the polynomials from :data:`_POLY_MIN_CANDIDATES` candidates on.
    """
    if method not in ("auto", "exact", "polynomial"):
        raise ValueError(f"method must be 'auto', 'exact' or 'polynomial', got {method!r}")
    ctx = check_contexts(contexts, dim=None)
    is_gmm = _planar_gmm(via_point_model)
    if method == "polynomial" and not is_gmm:
        raise ValueError("method 'polynomial' needs a GraspPoseGMM of planar contexts")
    if method == "exact" or not is_gmm or (method == "auto" and len(ctx) < _POLY_MIN_CANDIDATES):
        d = mahalanobis_distances(library, via_point_model, ctx, via_point_phase)
        return d.reshape(d.shape[0], -1).min(axis=1)
    marg = ViaPointMarginals.of(library, via_point_phase)
    via_point_model._check_fitted()
    terms = _SignedTerms.of(marg)
    centre = _centre(ctx)
    k_poly = _k_polynomial(marg, terms, via_point_model, centre)
    n_j, n_r = len(marg.means), via_point_model.n_components_
    sign_coef = _sign_coefficients(marg, via_point_model)
    chunk = max(1, 32 * _CHUNK_MATRICES // (n_j * n_r))
    out = np.empty(len(ctx))
    for start in range(0, len(ctx), chunk):
        block = ctx[start : start + chunk]
        feats = _Features(block, centre, _K_DEGREES)
        d2 = _signed_value(k_poly, feats, feats.signs(sign_coef, (n_r, n_j)), 1)[0]
        out[start : start + chunk] = np.sqrt(np.maximum(d2.reshape(len(block), -1).min(axis=1), 0.0))
    return out


def select(utilities: np.ndarray, k: int = 1, tie_breaking: np.random.Generator | None = None) -> np.ndarray:
    """Indices of the ``k`` highest ``utilities`` (higher = more informative), best first.

    The one selection rule of :func:`alpromp.strategies.query` and
    :meth:`alpromp.learner.ActiveLearner.propose`.
    Ties go to the earlier candidate, or, with a ``tie_breaking`` generator, to a random one
    (the learner's choice: LC, MM and ME saturate, and taking tied grid candidates in grid order
    would push every such proposal into one corner of the region).
    """
    u = np.asarray(utilities, dtype=float)
    if tie_breaking is None:
        return np.argsort(-u, kind="stable")[:k]
    order = tie_breaking.permutation(len(u))
    return order[np.argsort(-u[order], kind="stable")[:k]]


#: Mahalanobis radius of the 95% region of a 7-D Gaussian, where a context counts as covered
#: (:meth:`alpromp.learner.ActiveLearner.status`, the ``coverage_mahalanobis`` strategy).
#: ``sqrt(scipy.stats.chi2.ppf(0.95, df=7))``, written out: scipy.stats costs a second of start-up
#: (tests/test_learner.py checks the value).
COVERAGE_RADIUS = 3.7506186755440987
#: How :meth:`alpromp.learner.ActiveLearner.propose` chooses a batch: the greedy penalised
#: :func:`select_spread` or the paper's :func:`select` (the ``k`` highest utilities).
BATCH_SELECTIONS = ("spread", "top_k")
#: Length scales of :func:`context_length_scales`, as a fraction of the region's extent.
SPREAD_FRACTION = 0.25


def context_length_scales(region: TaskRegion | BoxRegion, fraction: float = SPREAD_FRACTION) -> np.ndarray:
    """Length scales ``(D,)`` of the context's dimensions: ``fraction`` of the region's extent
    in each (:attr:`TaskRegion.extents`: an angle that wraps around, its period; so for the
    planar ``(x, y, yaw)`` the yaw extent is :math:`2\\pi` for a region of all orientations,
    else its yaw range)."""
    if not (isinstance(fraction, (int, float)) and fraction > 0):
        raise ValueError(f"fraction must be a positive number, got {fraction!r}")
    return fraction * region.extents


def _periods(periods: bool | float | Sequence[float | None], dim: int) -> tuple[float | None, ...]:
    """Per-dimension periods from :func:`scaled_sq_distances`' ``periods`` argument."""
    if isinstance(periods, bool | int | float | np.floating | np.integer):
        if dim != 3:
            raise ValueError(f"periods must give each of the {dim} dimensions a period or None")
        yaw = (2.0 * np.pi if periods is True else float(periods)) if periods else None
        return (None, None, yaw)
    out = tuple(None if p is None else float(p) for p in periods)
    if len(out) != dim:
        raise ValueError(f"periods must give each of the {dim} dimensions a period or None, got {periods!r}")
    return out


def scaled_sq_distances(
    a: np.ndarray,
    b: np.ndarray,
    length_scales: np.ndarray,
    periods: bool | float | Sequence[float | None] = True,
) -> np.ndarray:
    """Squared scaled distances ``(A, B)`` between contexts ``a (A, D)`` and ``b (B, D)``.

    .. math::
        d^2(\\eta, \\eta') = \\sum_k \\Big(\\frac{w_k(\\eta_k - \\eta'_k)}{\\ell_k}\\Big)^2

    with :math:`w_k` the wrap to :math:`[-P_k/2, P_k/2)` for a dimension of period :math:`P_k`
    (``periods``, one per dimension, None where it does not wrap: e.g.
    :meth:`TaskRegion.canonical_periods`), else the identity. For planar contexts ``periods``
    may also be the yaw's alone: True (a region of all orientations, :math:`2\\pi`), a period
    :math:`P` (the canonical yaws of a symmetric object), or False (no wrap).
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    ell = np.asarray(length_scales, dtype=float)
    if ell.shape != (a.shape[-1],) or not np.all(np.isfinite(ell) & (ell > 0)):
        raise ValueError(f"length_scales must be {a.shape[-1]} positive numbers, got {length_scales!r}")
    diff = a[:, None, :] - b[None, :, :]
    for k, period in enumerate(_periods(periods, a.shape[-1])):
        if period is not None:
            diff[..., k] = PlanarContextMap.wrap_yaw(diff[..., k], period)
    return np.einsum("abk,abk->ab", diff, diff / ell**2)


def select_spread(
    utilities: np.ndarray,
    contexts: object,
    k: int,
    length_scales: np.ndarray,
    avoid: object | None = None,
    tie_breaking: np.random.Generator | None = None,
    periods: bool | float | Sequence[float | None] = True,
) -> np.ndarray:
    """Indices of a batch of ``k`` candidates that spread out, best first (local penalisation).

    Greedy, in the manner of local penalisation (Gonzalez et al. 2016) with the multiplicative
    penalty of a kriging believer: the first pick is the best candidate, exactly as
    :func:`select` takes it (so a batch of one is the paper's :math:`\\arg\\max U`, ties as
    there); each later pick maximises the shifted utility times a penalty for every *blocker*,

    .. math::
        \\tilde u(\\eta) = \\big(u(\\eta) - \\min_{\\eta'} u(\\eta')\\big)
        \\prod_{b \\in B} \\big(1 - e^{-d^2(\\eta, b) / 2}\\big),

    where the blockers :math:`B` are the picks so far and the ``avoid`` contexts (the learner's
    infeasible labels) and :math:`d` is :func:`scaled_sq_distances`' scaled distance. A
    candidate within scaled distance 1 of a blocker is taken only once every candidate is.

    Parameters
    ----------
    utilities : array_like, shape (C,)
        Finite utilities, higher = more informative.
    contexts : array_like, shape (C, D)
        The candidates.
    k : int
        Batch size, ``1 <= k <= C``.
    length_scales : array_like, shape (D,)
        One per dimension (planar: :math:`(\\ell_x, \\ell_y, \\ell_\\psi)`), e.g.
        :func:`context_length_scales`.
    avoid : array_like, shape (A, D), optional
        Contexts later picks keep away from.
    tie_breaking : Generator, optional
        Ties go to the earlier candidate, or with a generator to a random one (see :func:`select`).
    periods : bool, float or sequence of (float or None)
        The period of each dimension, None where it does not wrap (for planar contexts also the
        yaw's alone; see :func:`scaled_sq_distances`).
    """
    u = np.asarray(utilities, dtype=float)
    ctx = check_contexts(contexts, "contexts", dim=None)
    if u.shape != (len(ctx),) or not np.all(np.isfinite(u)):
        raise ValueError(f"utilities must be {len(ctx)} finite numbers, one per context, got shape {u.shape}")
    if not isinstance(k, (int, np.integer)) or not 1 <= k <= len(ctx):
        raise ValueError(f"k must be an integer between 1 and {len(ctx)}, got {k!r}")
    order = np.arange(len(u)) if tie_breaking is None else tie_breaking.permutation(len(u))
    score = u - u.min()
    near = np.zeros(len(u), dtype=bool)  # within scaled distance 1 of a blocker
    taken = np.zeros(len(u), dtype=bool)
    pick = int(order[np.argmax(u[order])])
    picks, blockers = [pick], ctx[[pick]]
    if k > 1 and avoid is not None and np.size(avoid):
        blockers = np.concatenate([check_contexts(avoid, "avoid", dim=ctx.shape[1]), blockers])
    while len(picks) < k:
        taken[pick] = True
        d2 = scaled_sq_distances(ctx, blockers, length_scales, periods)
        score = score * np.prod(-np.expm1(-0.5 * d2), axis=1)  # prod of 1 - exp(-d^2 / 2)
        near |= np.any(d2 < 1.0, axis=1)
        free = ~taken & ~near
        free = free if free.any() else ~taken
        pick = int(order[np.argmax(np.where(free, score, -np.inf)[order])])
        picks.append(pick)
        blockers = ctx[[pick]]
    return np.array(picks)
