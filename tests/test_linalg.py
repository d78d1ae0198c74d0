"""The small linear algebra of ``alpromp._linalg`` against SciPy's LAPACK wrappers and brute force."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from alpromp._linalg import (
    batched_cholesky,
    batched_solve_lower,
    block_diagonal,
    cho_solve,
    mahalanobis_chol,
    robust_cholesky,
    solve_triangular,
)


def spd(rng: np.random.Generator, n: int, condition: float = 1e3) -> np.ndarray:
    """A random symmetric positive-definite ``n x n`` matrix with the given condition number."""
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (q * np.geomspace(1.0, 1.0 / condition, n)) @ q.T


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 40), m=st.integers(1, 5))
def test_solves_agree_with_scipy(seed, n, m):
    rng = np.random.default_rng(seed)
    a = spd(rng, n)
    b = rng.normal(size=(n, m))
    lower = robust_cholesky(a)
    np.testing.assert_allclose(lower, scipy.linalg.cholesky(a, lower=True), rtol=1e-10, atol=1e-12)
    np.testing.assert_array_equal(lower, np.tril(lower))
    np.testing.assert_allclose(
        solve_triangular(lower, b), scipy.linalg.solve_triangular(lower, b, lower=True), rtol=1e-8, atol=1e-10
    )
    np.testing.assert_allclose(
        solve_triangular(lower.T, b), scipy.linalg.solve_triangular(lower.T, b), rtol=1e-8, atol=1e-10
    )
    np.testing.assert_allclose(
        cho_solve(lower, b), scipy.linalg.cho_solve((lower, True), b), rtol=1e-8, atol=1e-10
    )
    np.testing.assert_allclose(a @ cho_solve(lower, b[:, 0]), b[:, 0], rtol=1e-8, atol=1e-10)


def test_robust_cholesky_adds_only_the_jitter_it_needs():
    rng = np.random.default_rng(0)
    a = spd(rng, 6)
    np.testing.assert_allclose(robust_cholesky(a) @ robust_cholesky(a).T, a, atol=1e-14)  # no jitter
    v = rng.normal(size=(6, 2))
    singular = v @ v.T  # rank 2: needs jitter, and gets a factor of a nearby matrix
    lower = robust_cholesky(singular)
    assert np.all(np.isfinite(lower))
    scale = np.mean(np.diag(singular))
    assert np.max(np.abs(lower @ lower.T - singular)) <= 1e-4 * scale * 1.0001
    with pytest.raises(ValueError, match="not positive definite"):
        robust_cholesky(-np.eye(3), "M")
    with pytest.raises(ValueError, match="NaN or inf"):
        robust_cholesky(np.full((2, 2), np.nan), "M")


def test_mahalanobis_against_the_inverse():
    rng = np.random.default_rng(1)
    a = spd(rng, 7)
    diff = rng.normal(size=(4, 3, 7))
    brute = np.sqrt(np.einsum("...i,ij,...j->...", diff, np.linalg.inv(a), diff))
    np.testing.assert_allclose(mahalanobis_chol(robust_cholesky(a), diff), brute, rtol=1e-10)


def test_block_diagonal_is_scipys():
    blocks = np.random.default_rng(2).normal(size=(3, 2, 2))
    np.testing.assert_array_equal(block_diagonal(blocks), scipy.linalg.block_diag(*blocks))
    np.testing.assert_array_equal(block_diagonal(blocks[:1]), blocks[0])


def test_batched_routines_agree_with_one_matrix_at_a_time():
    rng = np.random.default_rng(3)
    stack = np.stack([spd(rng, 7) for _ in range(5)], axis=-1)  # index-major (n, n, N)
    b = rng.normal(size=(7, 5))
    lower = batched_cholesky(stack, jitter=0.0)
    for k in range(5):
        np.testing.assert_allclose(lower[..., k], robust_cholesky(stack[..., k]), rtol=1e-10, atol=1e-13)
        np.testing.assert_allclose(
            batched_solve_lower(lower, b)[:, k], solve_triangular(lower[..., k], b[:, k]), rtol=1e-9
        )
