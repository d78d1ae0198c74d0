"""Phase variable and normalised Gaussian radial basis functions.

A demonstration with time stamps :math:`t_0 < \\dots < t_T` is mapped onto the phase
:math:`z_t = (t - t_0) / (t_T - t_0) \\in [0, 1]`. The basis is evaluated at the demonstration's
own phases, so demonstrations of any length and sampling rate are used as recorded: there is no
resampling (and no resampling artefact).

The :math:`n` basis functions are Gaussians with centres :math:`c_i` evenly spaced on
:math:`[0, 1]` and common variance :math:`h` (``width``), normalised to sum to one:

.. math::
    b_i(z) = \\exp\\left(-\\frac{(z - c_i)^2}{2h}\\right), \\qquad
    \\phi_i(z) = \\frac{b_i(z)}{\\sum_k b_k(z)}.

The default width :math:`h = -1 / (8 n^2 \\ln 0.7)` makes neighbouring basis functions overlap
(an "overlap" of 0.7, as in the ``movement_primitives`` library), so our basis equals that
library's with the same ``n``.

For a state of dimension :math:`d`, :math:`\\Psi_t = I_d \\otimes \\phi(z_t)^T` is the
:math:`d \\times dn` block-diagonal matrix and the weight vector :math:`w \\in R^{dn}` is
ordered dimension-major: ``w[k*n:(k+1)*n]`` are the weights of state dimension ``k``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from alpromp._validation import as_finite_array, check_times

DEFAULT_N_BASIS = 20


def default_width(n_basis: int, overlap: float = 0.7) -> float:
    """Basis variance ``h`` such that neighbouring basis functions overlap by ``overlap``."""
    return -1.0 / (8.0 * n_basis**2 * np.log(overlap))


def phase_from_times(times: object) -> np.ndarray:
    """Map time stamps onto the phase interval ``[0, 1]`` (a new array).

    Raises
    ------
    ValueError
        If fewer than two samples are given, or the times are not finite and strictly increasing.
    """
    t = as_finite_array(times, "times", ndim=1)
    if t.shape[0] < 2:
        raise ValueError(f"a demonstration needs at least two samples, got {t.shape[0]}")
    t = check_times(t, t.shape[0])
    return (t - t[0]) / (t[-1] - t[0])


def check_phase(phase: object) -> np.ndarray:
    """Validate phase values (finite, within [0, 1]); returns a float array of the same shape."""
    z = as_finite_array(phase, "phase")
    if np.any(z < 0.0) or np.any(z > 1.0):
        raise ValueError("phase values must lie in [0, 1]")
    return z


@dataclass(frozen=True)
class GaussianBasis:
    """Normalised Gaussian radial basis functions on the phase interval.

    Parameters
    ----------
    n_basis : int
        Number of basis functions per state dimension, ``n >= 2`` (default 20).
    width : float or None
        Variance ``h`` of each Gaussian in phase units; ``None`` uses :func:`default_width`.
    """

    n_basis: int = DEFAULT_N_BASIS
    width: float | None = None

    def __post_init__(self) -> None:
        if int(self.n_basis) != self.n_basis or self.n_basis < 2:
            raise ValueError(f"n_basis must be an integer >= 2, got {self.n_basis}")
        if self.width is not None and not (np.isfinite(self.width) and self.width > 0):
            raise ValueError(f"width must be a positive number, got {self.width}")

    @property
    def centers(self) -> np.ndarray:
        """Centres ``c_i`` of the basis functions, shape ``(n_basis,)``."""
        return np.linspace(0.0, 1.0, self.n_basis)

    @property
    def variance(self) -> float:
        """The variance ``h`` actually used."""
        return default_width(self.n_basis) if self.width is None else float(self.width)

    def __call__(self, phase: object) -> np.ndarray:
        """Evaluate the normalised basis: ``phi`` of shape ``phase.shape + (n_basis,)``."""
        z = check_phase(phase)
        logits = -((z[..., None] - self.centers) ** 2) / (2.0 * self.variance)
        # Normalising in log space keeps phi finite even for very narrow bases.
        logits -= logits.max(axis=-1, keepdims=True)
        b = np.exp(logits)
        return b / b.sum(axis=-1, keepdims=True)

    def block_matrix(self, phase: object, n_dims: int) -> np.ndarray:
        """Block-diagonal ``Psi_t = I_d ⊗ phi(z_t)^T``, shape ``phase.shape + (d, d*n)``."""
        phi = self(phase)
        eye = np.eye(n_dims)
        return (eye[:, :, None] * phi[..., None, None, :]).reshape(
            phi.shape[:-1] + (n_dims, n_dims * self.n_basis)
        )

    def to_dict(self) -> dict:
        """JSON-safe description."""
        return {"n_basis": int(self.n_basis), "width": self.width}
