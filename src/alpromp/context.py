"""Planar object contexts, the task region, and the context-to-state mapping ``g`` (Sec. III-D).

:class:`TaskRegion` is the box :math:`C_d` of contexts (grid, sampling, membership, yaw
wrapping); ``alpromp.learner.TaskRegion`` is the same class.

A context :math:`\\eta = (x, y, \\psi)` places the object frame at ``(x, y, object_height)`` in
the robot base frame, rotated by the yaw :math:`\\psi` about the base z axis. Given an
end-effector pose in the object frame, :math:`g` composes it with the object pose:
:math:`{}^0T_{ee} = {}^0T_{obj} \\cdot {}^{obj}T_{ee}`.

For the pose convention of :mod:`alpromp.poses` this composition is *affine* in the object-frame
pose :math:`y = (p, q)`:

.. math::
    g_\\eta(y) = A_\\eta y + b_\\eta, \\quad
    A_\\eta = \\begin{pmatrix} R_z(\\psi) & 0 \\\\ 0 & L(q_\\psi) \\end{pmatrix}, \\quad
    b_\\eta = (x, y, h, 0, 0, 0, 0)

with :math:`L(q_\\psi)` the quaternion left-multiplication matrix. A Gaussian
:math:`N(\\mu, \\Sigma)` over grasp poses in the object frame is therefore mapped *exactly* to
:math:`N(A_\\eta \\mu + b_\\eta, A_\\eta \\Sigma A_\\eta^T)` in the base frame: the position block
is rotated, the orientation block transformed by the quaternion product's linear map, and the
cross-covariance by both.
"""

from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

from alpromp._state import json_safe
from alpromp._validation import check_contexts
from alpromp.poses import (
    align_hemisphere,
    align_to_clusters,
    check_poses,
    compose,
    invert,
    quat_left_matrix,
    yaw_quaternion,
)

if TYPE_CHECKING:
    from sklearn.mixture import GaussianMixture


def wrap_yaw(yaw: object) -> np.ndarray:
    """Wrap angles to ``[-pi, pi)``."""
    return (np.asarray(yaw, dtype=float) + np.pi) % (2.0 * np.pi) - np.pi


def object_poses(contexts: object, object_height: float = 0.0) -> np.ndarray:
    """Object poses ``(C, 7)`` in the base frame for contexts ``(C, 3)``."""
    c = check_contexts(contexts)
    pos = np.column_stack([c[:, 0], c[:, 1], np.full(len(c), float(object_height))])
    return np.concatenate([pos, yaw_quaternion(c[:, 2])], axis=1)


def context_affine(contexts: object, object_height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """The affine map ``(A, b)`` of ``g`` for each context: ``A`` ``(C, 7, 7)``, ``b`` ``(C, 7)``."""
    c = check_contexts(contexts)
    n = len(c)
    cos, sin = np.cos(c[:, 2]), np.sin(c[:, 2])
    a = np.zeros((n, 7, 7))
    a[:, 0, 0], a[:, 0, 1], a[:, 1, 0], a[:, 1, 1] = cos, -sin, sin, cos
    a[:, 2, 2] = 1.0
    a[:, 3:, 3:] = quat_left_matrix(yaw_quaternion(c[:, 2]))
    b = np.zeros((n, 7))
    b[:, 0], b[:, 1], b[:, 2] = c[:, 0], c[:, 1], float(object_height)
    return a, b


def to_object_frame(poses: object, contexts: object, object_height: float = 0.0) -> np.ndarray:
    """Express base-frame poses ``(C, 7)`` in the object frames of contexts ``(C, 3)``."""
    poses = check_poses(np.atleast_2d(poses), "poses")
    return compose(invert(object_poses(contexts, object_height)), poses)


def to_base_frame(poses: object, contexts: object, object_height: float = 0.0) -> np.ndarray:
    """Express object-frame poses in the base frame (the mapping ``g``), broadcasting."""
    return compose(object_poses(contexts, object_height), np.asarray(poses, dtype=float))


@dataclass(frozen=True)
class TaskRegion:
    """Box of planar contexts :math:`C_d`: bounds on x, y (metres) and yaw (radians).

    A yaw range of width :math:`2\\pi` (the default) covers all orientations and wraps around.
    """

    x: tuple[float, float]
    y: tuple[float, float]
    yaw: tuple[float, float] = (-np.pi, np.pi)

    def __post_init__(self) -> None:
        for name in ("x", "y", "yaw"):
            try:
                lo, hi = (float(v) for v in getattr(self, name))
            except (TypeError, ValueError):
                raise ValueError(
                    f"task region bound {name} must be two numbers, got {getattr(self, name)!r}"
                ) from None
            if not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
                raise ValueError(f"task region bound {name} must be finite with low < high, got {(lo, hi)}")
            object.__setattr__(self, name, (float(lo), float(hi)))
        if self.yaw[1] - self.yaw[0] > 2 * np.pi + 1e-9:
            raise ValueError("the yaw range cannot be wider than 2 pi")

    @property
    def full_yaw(self) -> bool:
        """Whether all orientations are included."""
        return self.yaw[1] - self.yaw[0] >= 2 * np.pi - 1e-9

    def contains(self, contexts: object) -> np.ndarray:
        """Boolean mask ``(C,)``: which contexts lie in the region (yaw taken modulo 2 pi)."""
        c = check_contexts(contexts)
        inside = (
            (c[:, 0] >= self.x[0]) & (c[:, 0] <= self.x[1]) & (c[:, 1] >= self.y[0]) & (c[:, 1] <= self.y[1])
        )
        if not self.full_yaw:
            offset = (c[:, 2] - self.yaw[0]) % (2 * np.pi)
            inside &= offset <= self.yaw[1] - self.yaw[0] + 1e-12
        return inside

    def project(self, contexts: object) -> np.ndarray:
        """Clip positions into the box and wrap (or clip) yaw; returns a new ``(C, 3)`` array."""
        c = check_contexts(contexts).copy()
        c[:, 0] = np.clip(c[:, 0], *self.x)
        c[:, 1] = np.clip(c[:, 1], *self.y)
        if self.full_yaw:
            c[:, 2] = wrap_yaw(c[:, 2])
        else:
            mid = 0.5 * (self.yaw[0] + self.yaw[1])
            c[:, 2] = np.clip(mid + wrap_yaw(c[:, 2] - mid), *self.yaw)
        return c

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """``n`` contexts drawn uniformly from the region."""
        u = rng.random((int(n), 3))
        lo = np.array([self.x[0], self.y[0], self.yaw[0]])
        hi = np.array([self.x[1], self.y[1], self.yaw[1]])
        return self.project(lo + u * (hi - lo))

    def grid(self, step: float = 0.05, n_yaw: int = 8) -> np.ndarray:
        """The paper's candidate grid: x, y every ``step`` metres, ``n_yaw`` evenly spaced yaws."""
        xs = np.arange(self.x[0], self.x[1] + 1e-9, step)
        ys = np.arange(self.y[0], self.y[1] + 1e-9, step)
        if self.full_yaw:
            yaws = wrap_yaw(self.yaw[0] + np.arange(n_yaw) * 2 * np.pi / n_yaw)
        else:
            yaws = np.linspace(self.yaw[0], self.yaw[1], n_yaw)
        gx, gy, gyaw = np.meshgrid(xs, ys, yaws, indexing="ij")
        return np.column_stack([gx.ravel(), gy.ravel(), gyaw.ravel()])

    @property
    def area(self) -> float:
        """Area of the x-y box in square metres."""
        return (self.x[1] - self.x[0]) * (self.y[1] - self.y[0])

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {k: list(v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, data: dict) -> TaskRegion:
        """Inverse of :meth:`to_dict`."""
        try:
            return cls(x=tuple(data["x"]), y=tuple(data["y"]), yaw=tuple(data.get("yaw", (-np.pi, np.pi))))
        except (KeyError, TypeError) as exc:
            raise ValueError(f"a task region needs x and y bounds: {exc}") from None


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
        Height of the object frame origin in the base frame, see :mod:`alpromp.context`.
    seed : int
        Seed of the mixture's initialisation.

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
    ) -> None:
        self.max_components = max_components
        self.reg_covar = reg_covar
        self.criterion = criterion
        self.object_height = object_height
        self.seed = seed

    def _check_params(self) -> None:
        if not isinstance(self.max_components, (int, np.integer)) or self.max_components < 1:
            raise ValueError(f"max_components must be an integer >= 1, got {self.max_components!r}")
        if not (isinstance(self.reg_covar, (int, float)) and self.reg_covar > 0):
            raise ValueError(f"reg_covar must be a positive number, got {self.reg_covar!r}")
        if self.criterion not in ("bic", "aic"):
            raise ValueError(f"criterion must be 'bic' or 'aic', got {self.criterion!r}")

    def fit(self, grasp_poses: object, contexts: object) -> GraspPoseGMM:
        """Fit from base-frame grasp poses ``(N, 7)`` and their contexts ``(N, 3)``."""
        poses = check_poses(np.atleast_2d(grasp_poses), "grasp_poses")
        ctx = check_contexts(contexts)
        if len(ctx) != len(poses):
            raise ValueError(f"{len(poses)} grasp poses but {len(ctx)} contexts")
        return self.fit_object_frame(to_object_frame(poses, ctx, self.object_height))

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
        a, b = context_affine(contexts, self.object_height)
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

        Equal to the first output of :meth:`in_base_frame`, at a fraction of its cost: the
        position is rotated about z and shifted, the quaternion left-multiplied by
        :math:`q_\\psi = (\\cos\\frac\\psi2, 0, 0, \\sin\\frac\\psi2)`.
        """
        self._check_fitted()
        c = check_contexts(contexts)
        mu = self.means_
        cos, sin = np.cos(c[:, 2])[:, None], np.sin(c[:, 2])[:, None]
        ch, sh = np.cos(0.5 * c[:, 2])[:, None], np.sin(0.5 * c[:, 2])[:, None]
        out = np.empty((len(c), len(mu), 7))
        out[..., 0] = cos * mu[:, 0] - sin * mu[:, 1] + c[:, :1]
        out[..., 1] = sin * mu[:, 0] + cos * mu[:, 1] + c[:, 1:2]
        out[..., 2] = mu[:, 2] + float(self.object_height)
        # rows of L(q_psi) for q_psi = (ch, 0, 0, sh)
        out[..., 3] = ch * mu[:, 3] - sh * mu[:, 6]
        out[..., 4] = ch * mu[:, 4] - sh * mu[:, 5]
        out[..., 5] = ch * mu[:, 5] + sh * mu[:, 4]
        out[..., 6] = ch * mu[:, 6] + sh * mu[:, 3]
        return out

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

    the inverse of the map of :mod:`alpromp.context` (Sec. III-D), again affine in the pose, so
    that a Gaussian :math:`N(\\mu_s, \\Sigma_s)` over start poses maps exactly to
    :math:`N(A'\\mu_s + b', A'\\Sigma_s A'^T)`. This is the via-point at phase 0 of an
    object-frame ProMP, in the role the grasp GMM's components play at the grasp phase for
    base-frame ProMPs (a mixture of one component).

    Parameters
    ----------
    reg_covar : float
        Added to the diagonal of the start poses' sample covariance (default 1e-6: 1 mm).
    object_height : float
        Height of the object frame origin in the base frame.

    Attributes
    ----------
    mean_ : ndarray (7,)
        Mean start pose in the base frame (quaternions averaged in one hemisphere).
    covariance_ : ndarray (7, 7)
    weights_ : ndarray (1,)
    n_components_ : int
        Always 1.
    """

    def __init__(self, reg_covar: float = 1e-6, object_height: float = 0.0) -> None:
        self.reg_covar = reg_covar
        self.object_height = object_height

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
        a, b = context_affine(contexts, self.object_height)
        a_inv = np.swapaxes(a, 1, 2)  # both blocks are orthogonal
        means = np.einsum("cij,cj->ci", a_inv, self.mean_[None] - b)
        covs = a_inv @ self.covariance_ @ a
        return means[:, None], covs[:, None]

    def condition_means(self, contexts: object) -> np.ndarray:
        """The via-points' means alone, ``(C, 1, 7)``."""
        return self.condition_poses(contexts)[0]
