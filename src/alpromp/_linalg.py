"""Numerically robust small linear algebra: Cholesky with minimal jitter, batched small solves.

Everything here is LAPACK through NumPy (``numpy.linalg``), not ``scipy.linalg``: importing
``scipy.linalg`` costs a teaching session's commands 0.13 s of start-up each (half of it is its
vendored array-API layer touching every NumPy submodule), more than the work of ``session add``.

The batched routines work on stacks of small symmetric positive-definite matrices, which is
what acquisition over thousands of candidates needs (``C x J x R`` matrices of size 7 x 7).
LAPACK called once per 7 x 7 matrix is dominated by call overhead, so these routines loop over
the (tiny) matrix indices and vectorise over the (huge) stack instead. Matrices are held in
"index-major" layout ``(n, n, N)`` so that every entry ``A[i, j]`` is a contiguous vector.
"""

from __future__ import annotations

import numpy as np

_JITTERS = (0.0, 1e-12, 1e-10, 1e-8, 1e-6, 1e-4)


def symmetrize(a: np.ndarray) -> np.ndarray:
    """``(a + a^T) / 2`` over the last two axes."""
    return 0.5 * (a + np.swapaxes(a, -1, -2))


def block_diagonal(blocks: np.ndarray) -> np.ndarray:
    """The block-diagonal ``(k d, k d)`` matrix of a stack of ``k`` blocks ``(k, d, d)``."""
    k, d, _ = blocks.shape
    out = np.zeros((k, d, k, d))
    out[np.arange(k), :, np.arange(k), :] = blocks
    return out.reshape(k * d, k * d)


def robust_cholesky(a: np.ndarray, name: str = "matrix") -> np.ndarray:
    """Lower Cholesky factor of a symmetric PSD matrix, adding jitter only when needed.

    Jitter is relative to the mean diagonal and grows from 0 through ``1e-12`` to ``1e-4``.

    Raises
    ------
    ValueError
        If the matrix is not finite or not positive semi-definite even with jitter.
    """
    a = symmetrize(np.asarray(a, dtype=float))
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} contains NaN or inf")
    scale = max(float(np.mean(np.diag(a))), np.finfo(float).tiny)
    eye = np.eye(a.shape[0])
    for jitter in _JITTERS:
        try:
            return np.linalg.cholesky(a + jitter * scale * eye)
        except np.linalg.LinAlgError:
            continue
    raise ValueError(f"{name} is not positive definite")


def solve_triangular(t: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``T^{-1} b`` for a non-singular triangular ``T`` ``(n, n)`` and ``b`` ``(n,)`` or ``(n, m)``.

    LAPACK's general solver (LU with partial pivoting, backward stable; NumPy has no triangular
    one), which costs ``n^3 / 3`` instead of ``n^2`` flops: microseconds at the sizes here.
    """
    return np.linalg.solve(t, b)


def cho_solve(lower: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``(L L^T)^{-1} b`` from a lower Cholesky factor ``L`` (two triangular solves)."""
    return solve_triangular(lower.T, solve_triangular(lower, b))


def mahalanobis_chol(chol: np.ndarray, diff: np.ndarray) -> np.ndarray:
    """Mahalanobis distances ``sqrt(diff^T (L L^T)^{-1} diff)`` for rows of ``diff`` ``(..., n)``."""
    flat = diff.reshape(-1, diff.shape[-1]).T
    sol = solve_triangular(chol, flat)
    return np.sqrt(np.einsum("ij,ij->j", sol, sol)).reshape(diff.shape[:-1])


def batched_cholesky(a: np.ndarray, jitter: float = 1e-12) -> np.ndarray:
    """Lower Cholesky factors of a stack ``(n, n, N)`` of SPD matrices (index-major layout).

    A relative ``jitter`` times the mean diagonal is added to each matrix; pivots that would be
    non-positive are clamped to a tiny positive value so that no NaN can escape (the affected
    matrices are numerically singular, and densities computed from them are then very small).
    """
    n = a.shape[0]
    scale = np.einsum("ii...->...", a) / n
    floor = np.maximum(scale, np.finfo(float).tiny) * max(jitter, 1e-15)
    lower = np.zeros_like(a)
    for j in range(n):
        s = a[j, j] + jitter * scale - np.einsum("k...,k...->...", lower[j, :j], lower[j, :j])
        d = np.sqrt(np.maximum(s, floor))
        lower[j, j] = d
        if j + 1 < n:
            rest = a[j + 1 :, j] - np.einsum("ik...,k...->i...", lower[j + 1 :, :j], lower[j, :j])
            lower[j + 1 :, j] = rest / d
    return lower


def batched_solve_lower(lower: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Solve ``L x = b`` for stacks: ``lower`` ``(n, n, N)``, ``b`` ``(n, N)`` -> ``(n, N)``."""
    n = lower.shape[0]
    x = np.empty_like(b)
    for i in range(n):
        x[i] = (b[i] - np.einsum("k...,k...->...", lower[i, :i], x[:i])) / lower[i, i]
    return x
