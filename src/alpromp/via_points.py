"""The via-point models that depend on the context (Sec. III-D): the grasp-pose GMM of Eq. (16)
and the start pose seen from the object, each mapping through its context type's map ``g``
(Eq. (15); :mod:`alpromp.context_types`).
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Any

import numpy as np

from alpromp._state import json_safe
from alpromp.context_types import get_context_type
from alpromp.poses import align_hemisphere, align_to_clusters, check_poses

if TYPE_CHECKING:
    from sklearn.mixture import GaussianMixture

__all__ = ["GraspPoseGMM", "StartPoseModel", "fit_gmm"]


def fit_gmm(
    x: np.ndarray, max_components: int, reg_covar: float, seed: int = 0, criterion: str = "bic"
) -> GaussianMixture:
    """Full-covariance :class:`~sklearn.mixture.GaussianMixture` with the number of components
    chosen by BIC (or AIC) among ``1 .. min(max_components, n_samples)``.

    A single sample gives one component with covariance ``reg_covar * I``.
    """
    from sklearn.exceptions import ConvergenceWarning  # imported here: a second of start-up
    from sklearn.mixture import GaussianMixture

    if criterion not in ("bic", "aic"):
        raise ValueError(f"criterion must be 'bic' or 'aic', got {criterion!r}")
    if len(x) == 1:
        gmm = GaussianMixture(1, reg_covar=reg_covar, random_state=seed)
        gmm.weights_ = np.ones(1)
        gmm.means_ = x.copy()
        gmm.covariances_ = reg_covar * np.eye(x.shape[1])[None]
        gmm.precisions_cholesky_ = np.eye(x.shape[1])[None] / np.sqrt(reg_covar)
        gmm.converged_, gmm.n_iter_, gmm.lower_bound_ = True, 0, 0.0
        return gmm
    best, best_score = None, np.inf
    for r in range(1, min(int(max_components), len(x)) + 1):
        gmm = GaussianMixture(r, covariance_type="full", reg_covar=reg_covar, n_init=2, random_state=seed)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            gmm.fit(x)
        score = gmm.bic(x) if criterion == "bic" else gmm.aic(x)
        if score < best_score:
            best, best_score = gmm, score
    return best


class GraspPoseGMM:
    """Gaussian mixture over grasp poses in the object frame (Eq. (16)).

    Fitted with :class:`sklearn.mixture.GaussianMixture` on the final end-effector poses of the
    demonstrations, expressed in each demonstration's object frame, with quaternion signs
    aligned to one hemisphere. The number of components ``R`` is chosen by BIC (or AIC) among
    ``1 .. min(max_components, n_samples)``.

    Parameters
    ----------
    max_components : int
        Largest number of components tried (default 8).
    reg_covar : float
        Added to each component covariance's diagonal (default 1e-4, i.e. 1 cm in position).
    criterion : {"bic", "aic"}
        Model-selection criterion.
    object_height : float
        Height of the object frame origin in the base frame: the parameter of the context map
        (:attr:`context_map`).
    seed : int
        Seed of the mixture's initialisation.
    context_type : str
        The registered context type whose map ``g`` places the object frame (default
        ``"planar"``, the paper's).

    Attributes
    ----------
    weights_ : ndarray (R,)
    means_ : ndarray (R, 7)
    covariances_ : ndarray (R, 7, 7)
    n_components_ : int
    """

    def __init__(
        self,
        max_components: int = 8,
        reg_covar: float = 1e-4,
        criterion: str = "bic",
        object_height: float = 0.0,
        seed: int = 0,
        context_type: str = "planar",
    ) -> None:
        self.max_components = max_components
        self.reg_covar = reg_covar
        self.criterion = criterion
        self.object_height = object_height
        self.seed = seed
        self.context_type = context_type

    @property
    def context_map(self) -> Any:
        """The map ``g`` between the object frame and the base frame (Eq. (15)) of the context type."""
        return get_context_type(self.context_type).context_map(self.object_height)

    def _check_params(self) -> None:
        if not isinstance(self.max_components, (int, np.integer)) or self.max_components < 1:
            raise ValueError(f"max_components must be an integer >= 1, got {self.max_components!r}")
        if not (isinstance(self.reg_covar, (int, float)) and self.reg_covar > 0):
            raise ValueError(f"reg_covar must be a positive number, got {self.reg_covar!r}")
        if self.criterion not in ("bic", "aic"):
            raise ValueError(f"criterion must be 'bic' or 'aic', got {self.criterion!r}")

    def fit(self, grasp_poses: object, contexts: object) -> GraspPoseGMM:
        """Fit from base-frame grasp poses ``(N, 7)`` and their contexts ``(N, D)``."""
        poses = check_poses(np.atleast_2d(grasp_poses), "grasp_poses")
        ctx = get_context_type(self.context_type).check(contexts)
        if len(ctx) != len(poses):
            raise ValueError(f"{len(poses)} grasp poses but {len(ctx)} contexts")
        return self.fit_object_frame(self.context_map.to_object_frame(poses, ctx))

    def fit_object_frame(self, poses: object) -> GraspPoseGMM:
        """Fit from grasp poses ``(N, 7)`` already expressed in the object frame."""
        self._check_params()
        x = check_poses(np.atleast_2d(poses), "grasp poses")
        if len(x) < 1:
            raise ValueError("the grasp GMM needs at least one grasp pose")
        x = align_to_clusters(x)
        best = fit_gmm(x, self.max_components, self.reg_covar, self.seed, self.criterion)
        self.weights_ = best.weights_.copy()
        self.means_ = best.means_.copy()
        self.covariances_ = best.covariances_.copy()
        self.n_components_ = int(best.n_components)
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise ValueError("the grasp GMM is not fitted yet")

    def in_base_frame(self, contexts: object) -> tuple[np.ndarray, np.ndarray]:
        """Components mapped to the base frame for each context.

        Returns
        -------
        means : ndarray, shape (C, R, 7)
            :math:`\\tilde\\mu^r = A_\\eta \\mu^r + b_\\eta`.
        covs : ndarray, shape (C, R, 7, 7)
            :math:`\\tilde\\Sigma^r = A_\\eta \\Sigma^r A_\\eta^T`.
        """
        self._check_fitted()
        a, b = self.context_map.affine(contexts)
        means = np.einsum("cij,rj->cri", a, self.means_) + b[:, None, :]
        covs = a[:, None] @ self.covariances_[None] @ np.swapaxes(a, 1, 2)[:, None]
        return means, covs

    def condition_poses(self, contexts: object) -> tuple[np.ndarray, np.ndarray]:
        """The via-points of the base-frame ProMPs for each context: :meth:`in_base_frame`."""
        return self.in_base_frame(contexts)

    def condition_means(self, contexts: object) -> np.ndarray:
        """The via-points' means alone, ``(C, R, 7)``: :meth:`base_frame_means`."""
        return self.base_frame_means(contexts)

    def base_frame_means(self, contexts: object) -> np.ndarray:
        """Component means mapped to the base frame, ``(C, R, 7)`` (no covariances).

        Equal to the first output of :meth:`in_base_frame`, at a fraction of its cost
        (:meth:`~alpromp.context.PlanarContextMap.apply_affine`).
        """
        self._check_fitted()
        return self.context_map.apply_affine(self.means_, contexts)

    def to_dict(self) -> dict:
        """JSON-safe dictionary of parameters and fitted state."""
        return json_safe(self.to_state())

    def to_state(self) -> dict:
        """Parameters and fitted state, arrays as arrays (see :mod:`alpromp._state`)."""
        out = {
            "params": {
                "max_components": self.max_components,
                "reg_covar": self.reg_covar,
                "criterion": self.criterion,
                "object_height": self.object_height,
                "seed": self.seed,
                **({} if self.context_type == "planar" else {"context_type": self.context_type}),
            }
        }
        if hasattr(self, "means_"):
            out.update(weights=self.weights_, means=self.means_, covariances=self.covariances_)
        return out

    @classmethod
    def from_dict(cls, data: dict) -> GraspPoseGMM:
        """Inverse of :meth:`to_dict`."""
        gmm = cls(**data["params"])
        if "means" in data:
            gmm.weights_ = np.asarray(data["weights"], dtype=float)
            gmm.means_ = np.asarray(data["means"], dtype=float)
            gmm.covariances_ = np.asarray(data["covariances"], dtype=float)
            gmm.n_components_ = len(gmm.weights_)
        return gmm


class StartPoseModel:
    """The robot's start pose seen from the object frame: the context map of object-frame ProMPs.

    When a library holds trajectories expressed in the object frame (``ActiveLearner(frame=
    "object")``), the part of the state that depends on the context is not the grasp (the same
    in every object frame) but the start: the robot starts from a fixed pose :math:`s` in the base
    frame, which the object at context :math:`\\eta` sees as

    .. math::
        g_\\eta(s) = {}^0T_{obj}(\\eta)^{-1} \\cdot s = A'_\\eta s + b'_\\eta, \\quad
        A'_\\eta = \\begin{pmatrix} R_z(\\psi)^T & 0 \\\\ 0 & L(q_\\psi^*) \\end{pmatrix}, \\quad
        b'_\\eta = (-R_z(\\psi)^T (x, y, h), 0, 0, 0, 0),

    the inverse of the map ``g`` (Eq. (15)) of :class:`~alpromp.context.PlanarContextMap` (the
    planar type's; any context type's map is of this affine form), again affine in the pose, so
    that a Gaussian :math:`N(\\mu_s, \\Sigma_s)` over start poses maps exactly to
    :math:`N(A'\\mu_s + b', A'\\Sigma_s A'^T)`. This is the via-point at phase 0 of an
    object-frame ProMP, in the role the grasp GMM's components play at the grasp phase for
    base-frame ProMPs (a mixture of one component).

    Parameters
    ----------
    reg_covar : float
        Added to the diagonal of the start poses' sample covariance (default 1e-6: 1 mm).
    object_height : float
        Height of the object frame origin in the base frame: the parameter of the context map
        (:attr:`context_map`).
    context_type : str
        The registered context type whose map ``g`` places the object frame.

    Attributes
    ----------
    mean_ : ndarray (7,)
        Mean start pose in the base frame (quaternions averaged in one hemisphere).
    covariance_ : ndarray (7, 7)
    weights_ : ndarray (1,)
    n_components_ : int
        Always 1.
    """

    def __init__(
        self, reg_covar: float = 1e-6, object_height: float = 0.0, context_type: str = "planar"
    ) -> None:
        self.reg_covar = reg_covar
        self.object_height = object_height
        self.context_type = context_type

    @property
    def context_map(self) -> Any:
        """The map ``g`` between the object frame and the base frame (Eq. (15)) of the context type."""
        return get_context_type(self.context_type).context_map(self.object_height)

    def fit(self, start_poses: object) -> StartPoseModel:
        """Fit from the demonstrations' first poses ``(N, 7)`` in the base frame."""
        if not (isinstance(self.reg_covar, (int, float)) and self.reg_covar > 0):
            raise ValueError(f"reg_covar must be a positive number, got {self.reg_covar!r}")
        x = check_poses(np.atleast_2d(start_poses), "start poses")
        x = align_hemisphere(x, x[0, 3:])
        mean = x.mean(axis=0)
        mean[3:] /= np.linalg.norm(mean[3:])
        centred = x - mean
        self.mean_ = mean
        self.covariance_ = centred.T @ centred / len(x) + self.reg_covar * np.eye(7)
        self.weights_ = np.ones(1)
        self.n_components_ = 1
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "mean_"):
            raise ValueError("the start-pose model is not fitted yet")

    def condition_poses(self, contexts: object) -> tuple[np.ndarray, np.ndarray]:
        """Start pose in the object frame of each context: means ``(C, 1, 7)``, covs ``(C, 1, 7, 7)``."""
        self._check_fitted()
        a, b = self.context_map.affine(contexts)
        a_inv = np.swapaxes(a, 1, 2)  # both blocks are orthogonal
        means = np.einsum("cij,cj->ci", a_inv, self.mean_[None] - b)
        covs = a_inv @ self.covariance_ @ a
        return means[:, None], covs[:, None]

    def condition_means(self, contexts: object) -> np.ndarray:
        """The via-points' means alone, ``(C, 1, 7)``."""
        return self.condition_poses(contexts)[0]
