"""Phase variable and normalised Gaussian basis (against movement_primitives and first principles)."""

from __future__ import annotations

import numpy as np
import pytest
from movement_primitives.promp import ProMP as PeerProMP

from alpromp.basis import GaussianBasis, default_width, phase_from_times


@pytest.mark.parametrize("n_basis", [2, 5, 20, 33])
def test_default_basis_equals_movement_primitives(n_basis):
    peer = PeerProMP(n_dims=1, n_weights_per_dim=n_basis)
    basis = GaussianBasis(n_basis)
    np.testing.assert_allclose(basis.centers, np.linspace(0, 1, n_basis))
    assert basis.variance == pytest.approx(-1.0 / (8.0 * n_basis**2 * np.log(0.7)))
    for z in [0.0, 0.013, 0.5, 0.77, 1.0]:
        np.testing.assert_allclose(basis(z), peer._rbfs_1d_point(z, 1.0), rtol=1e-12, atol=1e-300)


def test_basis_is_normalised_gaussians():
    basis = GaussianBasis(7, width=0.02)
    z = np.linspace(0, 1, 41)
    phi = basis(z)
    assert phi.shape == (41, 7)
    np.testing.assert_allclose(phi.sum(axis=1), 1.0, rtol=1e-12)
    raw = np.exp(-((z[:, None] - np.linspace(0, 1, 7)) ** 2) / (2 * 0.02))
    np.testing.assert_allclose(phi, raw / raw.sum(axis=1, keepdims=True), rtol=1e-12)
    # extremely narrow basis: still finite and normalised
    narrow = GaussianBasis(10, width=1e-7)(z)
    assert np.all(np.isfinite(narrow))
    np.testing.assert_allclose(narrow.sum(axis=1), 1.0)


def test_block_matrix_is_kronecker_product():
    basis = GaussianBasis(4)
    z = np.array([0.1, 0.6, 1.0])
    psi = basis.block_matrix(z, 3)
    assert psi.shape == (3, 3, 12)
    for t in range(3):
        np.testing.assert_allclose(psi[t], np.kron(np.eye(3), basis(z[t])[None, :]), rtol=1e-14)
    assert basis.block_matrix(0.3, 2).shape == (2, 8)


def test_default_width_formula():
    assert default_width(10) == pytest.approx(-1 / (800 * np.log(0.7)))
    assert default_width(10, overlap=0.5) == pytest.approx(-1 / (800 * np.log(0.5)))


@pytest.mark.parametrize("n_samples", [2, 3, 17, 500])
def test_phase_of_any_length_without_mutation(n_samples):
    rng = np.random.default_rng(n_samples)
    times = 3.0 + np.cumsum(rng.uniform(0.01, 0.2, n_samples))
    original = times.copy()
    z = phase_from_times(times)
    np.testing.assert_array_equal(times, original)
    assert z.shape == (n_samples,)
    assert z[0] == 0.0 and z[-1] == 1.0
    assert np.all(np.diff(z) > 0)
    np.testing.assert_allclose(z, (times - times[0]) / (times[-1] - times[0]))
    z[:] = -1.0
    np.testing.assert_array_equal(times, original)  # result is a new array


@pytest.mark.parametrize(
    ("times", "match"),
    [
        ([0.0], "at least two samples"),
        ([], "at least two samples"),
        ([0.0, 1.0, 1.0, 2.0], "strictly increasing"),
        ([0.0, 2.0, 1.0], "strictly increasing"),
        ([0.0, np.nan, 1.0], "NaN or inf"),
        ([0.0, np.inf], "NaN or inf"),
        ([[0.0, 1.0]], "1-dimensional"),
        (["a", "b"], "numeric"),
    ],
)
def test_phase_bad_input(times, match):
    with pytest.raises(ValueError, match=match):
        phase_from_times(times)


def test_basis_bad_input():
    with pytest.raises(ValueError, match="n_basis"):
        GaussianBasis(1)
    with pytest.raises(ValueError, match="n_basis"):
        GaussianBasis(3.5)
    with pytest.raises(ValueError, match="width"):
        GaussianBasis(5, width=0.0)
    with pytest.raises(ValueError, match="width"):
        GaussianBasis(5, width=np.nan)
    with pytest.raises(ValueError, match=r"phase values must lie in \[0, 1\]"):
        GaussianBasis(5)(1.2)
    with pytest.raises(ValueError, match="NaN or inf"):
        GaussianBasis(5)([0.1, np.nan])
