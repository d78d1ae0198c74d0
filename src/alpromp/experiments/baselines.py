"""Baseline planners the experiments compare the project's ProMP library with.

Both baselines learn from the same demonstrations as :class:`alpromp.learner.ActiveLearner` (a
context ``(x, y, yaw)`` and a base-frame pose trajectory per demonstration, see
:mod:`alpromp.poses` and :mod:`alpromp.context`) and answer the same question: which
end-effector trajectory to execute for a new context. Their plans are executed by the same
simulated KUKA grasping task, so success rates are directly comparable.

:class:`NearestDemonstration`
    A baseline *without learning*: replay the demonstration whose context is nearest, with its
    second half moved rigidly with the object. It shows how far one gets by merely reusing the
    demonstrations, and so how much of a method's success is owed to generalisation.

:class:`ContextualProMP`
    The established peer approach, as implemented by the ``movement_primitives`` library
    (example ``plot_contextual_promps.py``): a ProMP weight vector is fitted to every
    demonstration, a Gaussian mixture (``gmr.GMM``) is fitted over the concatenation of context
    features and weights, and a plan is the mean trajectory of the weights' conditional
    distribution given the new context. Trajectories are modelled in the base frame, as in the
    peer library.

Both classes follow scikit-learn conventions: the constructor only stores parameters,
``fit(times, poses, contexts)`` returns ``self`` and ``plan(context)`` returns
``(times, poses)`` (a :class:`~alpromp.planning.Trajectory`): times ``(T,)`` and base-frame
poses ``(T, 7)`` with unit, sign-continuous scalar-first quaternions. They need the optional
dependencies of the ``baselines`` extra (``gmr`` and ``movement-primitives``); these are
imported when :class:`ContextualProMP` is fitted.
"""

from __future__ import annotations

import numpy as np

from alpromp._validation import (
    as_finite_array,
    check_context,
    check_contexts,
    check_times,
    check_trajectories_order,
)
from alpromp.context import PlanarContextMap
from alpromp.planning import PlanCheck, Trajectory, check_max_tries, first_passing
from alpromp.poses import check_poses, make_continuous

__all__ = ["ContextualProMP", "NearestDemonstration", "context_features"]

N_CONTEXT_FEATURES = 4


def context_features(contexts: object) -> np.ndarray:
    """Features ``(x, y, cos yaw, sin yaw)`` of contexts ``(C, 3)``; shape ``(C, 4)``.

    The yaw enters through its cosine and sine so that the features are continuous across the
    wrap-around at :math:`\\pm\\pi`.
    """
    c = check_contexts(contexts)
    return np.column_stack([c[:, 0], c[:, 1], np.cos(c[:, 2]), np.sin(c[:, 2])])


def _check_demonstrations(
    times: object, poses: object, contexts: object, where: str
) -> tuple[list[np.ndarray], list[np.ndarray], np.ndarray]:
    """Validate demonstrations; returns times, sign-continuous poses and contexts ``(N, 3)``."""
    check_trajectories_order(times, poses, contexts, where)
    ctx = as_finite_array(contexts, "contexts")
    if ctx.ndim != 2 or ctx.shape[1] != 3 or len(ctx) == 0:
        raise ValueError(f"contexts must have shape (N, 3) with N >= 1, got shape {ctx.shape}")
    # a stacked array (N, T) / (N, T, 7) is accepted as a list of its rows
    times = list(times) if isinstance(times, np.ndarray) and times.ndim >= 2 else times
    poses = list(poses) if isinstance(poses, np.ndarray) and poses.ndim >= 3 else poses
    if not isinstance(times, (list, tuple)) or not isinstance(poses, (list, tuple)):
        raise ValueError("times and poses must be lists of arrays, one per demonstration")
    if len(times) != len(ctx) or len(poses) != len(ctx):
        raise ValueError(f"{len(ctx)} contexts but {len(times)} time vectors and {len(poses)} trajectories")
    out_t, out_p = [], []
    for i, (t, p) in enumerate(zip(times, poses, strict=True)):
        p = as_finite_array(p, f"poses[{i}]")
        if p.ndim != 2 or p.shape[1] != 7 or len(p) < 2:
            raise ValueError(f"poses[{i}] must have shape (T, 7) with T >= 2, got shape {p.shape}")
        out_p.append(make_continuous(check_poses(p, f"poses[{i}]")))
        out_t.append(check_times(t, len(p), f"times[{i}]"))
    return out_t, out_p, ctx


def _check_int(value: object, name: str, minimum: int) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


def _is_real(value: object) -> bool:
    """Whether ``value`` is a finite real number (not a bool)."""
    return (
        not isinstance(value, bool)
        and isinstance(value, (int, float, np.integer, np.floating))
        and (bool(np.isfinite(value)))
    )


class NearestDemonstration:
    """Replay the nearest demonstration, moved with the object: a baseline without learning.

    For a new context the demonstration with the nearest context is chosen: the distance is the
    Euclidean norm of :math:`(\\Delta x, \\Delta y, w\\,\\Delta\\psi)` with :math:`\\Delta\\psi`
    the yaw difference wrapped to :math:`[-\\pi, \\pi)` and :math:`w` = ``yaw_weight`` metres
    per radian. That demonstration is expressed in its own object frame and moved to the new
    object (:meth:`alpromp.context.PlanarContextMap.to_base_frame` with the new context). The
    plan blends from the original base-frame trajectory (which starts where the robot starts) to
    the moved copy (which grasps the object where it now is) with the smoothstep :math:`w(s) = s^2 (3 - 2s)`,
    :math:`s = \\mathrm{clip}((\\phi - b_0) / (b_1 - b_0), 0, 1)` of the phase
    :math:`\\phi = (t - t_0) / (t_{end} - t_0)`. Before the linear blend the moved copy's
    quaternions are flipped, per sample, into the hemisphere of the original's; the blended
    quaternions are renormalised. The plan keeps the demonstration's own times.

    Parameters
    ----------
    object_height : float
        Height of the object frame origin in the base frame: the parameter of the context map
        (:attr:`context_map`).
    yaw_weight : float
        Metres of distance per radian of yaw difference when choosing the nearest
        demonstration (default 0.1: 10 cm per radian).
    blend : tuple of float
        Phases ``(b0, b1)``, ``0 <= b0 < b1 <= 1``, between which the plan moves from the
        original trajectory to the moved one (default ``(0.1, 0.6)``).

    Attributes
    ----------
    contexts_ : ndarray, shape (N, 3)
        Contexts of the demonstrations.
    times_ : list of ndarray
        Time vectors ``(T_i,)`` of the demonstrations.
    poses_ : list of ndarray
        Base-frame trajectories ``(T_i, 7)`` with sign-continuous unit quaternions.
    object_frame_poses_ : list of ndarray
        The same trajectories, each expressed in its own demonstration's object frame.
    """

    def __init__(
        self, object_height: float = 0.0, yaw_weight: float = 0.1, blend: tuple[float, float] = (0.1, 0.6)
    ) -> None:
        self.object_height = object_height
        self.yaw_weight = yaw_weight
        self.blend = blend

    @property
    def context_map(self) -> PlanarContextMap:
        """The map ``g`` of the object frames (Eq. (15)) at ``object_height``."""
        return PlanarContextMap(self.object_height)

    def _check_params(self) -> tuple[float, float]:
        PlanarContextMap(self.object_height)  # a clear error for a bad object_height
        w = self.yaw_weight
        if not (_is_real(w) and w >= 0):
            raise ValueError(f"yaw_weight must be a finite number >= 0, got {w!r}")
        try:
            b0, b1 = (float(b) for b in self.blend)
        except (TypeError, ValueError):
            raise ValueError(f"blend must be a pair of phases (b0, b1), got {self.blend!r}") from None
        if not (0.0 <= b0 < b1 <= 1.0):
            raise ValueError(f"blend must satisfy 0 <= b0 < b1 <= 1, got {self.blend!r}")
        return b0, b1

    def fit(self, times: list, poses: list, contexts: object) -> NearestDemonstration:
        """Store the demonstrations.

        Parameters
        ----------
        times : list of array_like
            Strictly increasing time vector ``(T_i,)`` of each demonstration.
        poses : list of array_like
            Base-frame pose trajectory ``(T_i, 7)`` of each demonstration.
        contexts : array_like, shape (N, 3)
            Context ``(x, y, yaw)`` of each demonstration.

        Returns
        -------
        self : NearestDemonstration

        Raises
        ------
        ValueError
            On bad parameters, shapes, non-finite values or non-unit quaternions, and for
            arguments in the order of earlier versions, ``(contexts, times, poses)``.
        """
        self._check_params()
        ts, ps, ctx = _check_demonstrations(times, poses, contexts, "NearestDemonstration.fit")
        self.contexts_ = ctx
        self.times_ = ts
        self.poses_ = ps
        self.object_frame_poses_ = [
            self.context_map.to_object_frame(p, c) for p, c in zip(ps, ctx, strict=True)
        ]
        return self

    def _check_fitted(self) -> None:
        if not hasattr(self, "contexts_"):
            raise ValueError("NearestDemonstration is not fitted yet: call fit(times, poses, contexts) first")

    def distances(self, context: object) -> np.ndarray:
        """Distances ``(N,)`` from ``context`` ``(3,)`` to every demonstrated context."""
        self._check_fitted()
        c = check_context(context)
        diff = self.contexts_ - c
        dyaw = PlanarContextMap.wrap_yaw(diff[:, 2]) * float(self.yaw_weight)
        return np.sqrt(diff[:, 0] ** 2 + diff[:, 1] ** 2 + dyaw**2)

    def nearest(self, context: object) -> int:
        """Index of the demonstration with the nearest context (the first one on ties)."""
        return int(np.argmin(self.distances(context)))

    def plan(self, context: object, check: PlanCheck | None = None, max_tries: int = 5) -> Trajectory:
        """Trajectory for ``context``: the nearest demonstration blended into its moved copy.

        Parameters
        ----------
        context : array_like, shape (3,)
            The new object context ``(x, y, yaw)``.
        check : callable, optional
            ``check(times, poses, context) -> str | None`` as in
            :meth:`alpromp.learner.ActiveLearner.plan`: the demonstrations are then tried from
            the nearest on, and the first plan that passes is returned (the nearest one's if
            none of the ``max_tries`` nearest passes; :func:`alpromp.planning.first_passing`).
        max_tries : int
            Most demonstrations whose plans are checked.

        Returns
        -------
        times : ndarray, shape (T,)
            The chosen demonstration's times.
        poses : ndarray, shape (T, 7)
            Base-frame poses with unit, sign-continuous quaternions.

        Raises
        ------
        ValueError
            If the planner is not fitted or ``context`` does not have shape ``(3,)``.
        """
        blend = self._check_params()
        self._check_fitted()
        c = check_context(context)
        check_max_tries(max_tries)
        order = np.argsort(self.distances(c), kind="stable")
        return first_passing((self._moved_copy(int(i), c, blend) for i in order), c, check, max_tries).plan

    def _moved_copy(self, i: int, c: np.ndarray, blend: tuple[float, float]) -> Trajectory:
        b0, b1 = blend
        times, original = self.times_[i], self.poses_[i]
        moved = self.context_map.to_base_frame(self.object_frame_poses_[i], c)
        flip = np.einsum("ti,ti->t", moved[:, 3:], original[:, 3:]) < 0
        moved[flip, 3:] *= -1.0
        phase = (times - times[0]) / (times[-1] - times[0])
        s = np.clip((phase - b0) / (b1 - b0), 0.0, 1.0)
        w = (s * s * (3.0 - 2.0 * s))[:, None]
        out = (1.0 - w) * original + w * moved
        out[:, 3:] /= np.linalg.norm(out[:, 3:], axis=1, keepdims=True)
        return Trajectory(times.copy(), make_continuous(out))


class ContextualProMP:
    """The peer library's contextual ProMP: a Gaussian mixture over context features and weights.

    Follows ``movement_primitives``' example ``plot_contextual_promps.py``:

    1. Each demonstration's quaternions are made sign-continuous and put into the hemisphere of
       the first demonstration's first quaternion; the trajectory is resampled (linear
       interpolation) at ``n_steps`` phases in ``[0, 1]`` and its weights ``(7 * n_basis,)``
       obtained by :meth:`movement_primitives.promp.ProMP.weights` (ridge regression on the
       library's normalised radial basis functions), in the base frame as in the peer library.
    2. A :class:`gmr.GMM` is fitted to the rows ``(x, y, cos yaw, sin yaw, weights)`` of the
       demonstrations.
    3. For a new context, the mixture is conditioned on its features
       (``gmm.condition(range(4), features)``) and, as in the example, the conditional mixture is
       collapsed to one Gaussian (``to_mvn()``); its mean, the responsibility-weighted sum of the
       components' conditional means, is the weight vector of the plan. The plan is its mean
       trajectory, timed over the demonstrations' mean duration at ``rate_hz`` and starting at
       time 0, with renormalised, sign-continuous quaternions.

    **Number of components.** Conditioning a component is an affine regression of the weights on
    the 4 context features, which needs at least 5 demonstrations in the component to be
    determined. The mixture therefore has ``n_components_ = max(1, min(n_components, N // 5))``
    components for ``N`` demonstrations (2 for 10 demonstrations, 3 from 15 on); with one
    component it is the sample mean and covariance (the maximum-likelihood fit, no EM).

    **Regularisation.** With 20 basis functions per dimension a row has 144 entries, and there may
    be only 10 demonstrations, so every sample covariance is singular. gmr's ``GMM.from_samples``
    has no covariance regulariser; its only option, ``oracle_approximating_shrinkage=True``, shrinks
    each covariance towards a multiple of the identity scaled by the *mean* variance over all 144
    entries. That shrinks the regression of the weights on the context towards zero (on synthetic
    demonstrations whose goal depends linearly on the context and 10 to 30 demonstrations: mean goal
    errors of 1 to 4 cm and worst cases above 10 cm, against under 1 mm without it) and yields NaN
    when a component loses its last sample. Without any regulariser EM runs on singular covariances
    (gmr then adds ``1e-3 I`` only inside its density evaluation) and the conditional regression
    becomes ill-posed for some data sets (worst-case goal errors of 17 to 25 cm in the same test).
    Instead, EM is run with gmr's own steps -- k-means++ initialisation
    (:func:`gmr.kmeansplusplus_initialization`, :func:`gmr.covariance_initialization`) and one
    ``from_samples(X, n_iter=1)`` call per iteration -- and ``reg_covar * I`` is added to every
    covariance after each M-step, as scikit-learn's ``GaussianMixture(reg_covar=...)`` does. The
    default ``1e-6`` (1 mm, or 1e-3 in the unitless features) keeps all covariances positive
    definite while leaving the regression practically unbiased (goal errors under 1.5 mm in the same
    test).

    Parameters
    ----------
    object_height : float
        Height of the object frame origin in the base frame. Kept for the common interface: the
        model works in the base frame and does not use it.
    n_basis : int
        Basis functions (weights) per pose dimension (default 20).
    n_components : int
        Largest number of mixture components (default 3); see above for how it is reduced.
    seed : int
        Seed of the mixture's ``numpy.random.RandomState`` (k-means++ initialisation), for
        reproducible fits.
    n_steps : int
        Number of phases in ``[0, 1]`` at which each demonstration is resampled to fit its
        weights (default 100).
    reg_covar : float
        Added to the diagonal of every mixture covariance after each EM step (default 1e-6).
    n_iter : int
        Largest number of EM iterations (default 100); EM stops earlier when the
        responsibilities change by less than ``1e-4`` (gmr's default ``R_diff``).

    Attributes
    ----------
    weights_ : ndarray, shape (N, 7 * n_basis)
        ProMP weights of the demonstrations (``movement_primitives`` layout: dimension-major).
    features_ : ndarray, shape (N, 4)
        Context features of the demonstrations.
    gmm_ : gmr.GMM
        The mixture over ``(features, weights)``.
    promp_ : movement_primitives.promp.ProMP
        The ProMP whose basis maps weights to trajectories.
    n_components_ : int
        Number of mixture components actually used.
    n_iter_ : int
        EM iterations run (0 for one component).
    duration_ : float
        Mean duration of the demonstrations, the duration of every plan.
    reference_quaternion_ : ndarray, shape (4,)
        The first demonstration's first quaternion, whose hemisphere all quaternions share.
    """

    def __init__(
        self,
        object_height: float = 0.0,
        n_basis: int = 20,
        n_components: int = 3,
        seed: int = 0,
        n_steps: int = 100,
        reg_covar: float = 1e-6,
        n_iter: int = 100,
    ) -> None:
        self.object_height = object_height
        self.n_basis = n_basis
        self.n_components = n_components
        self.seed = seed
        self.n_steps = n_steps
        self.reg_covar = reg_covar
        self.n_iter = n_iter

    def _check_params(self) -> None:
        PlanarContextMap(self.object_height)  # a clear error for a bad object_height
        _check_int(self.n_basis, "n_basis", 2)
        _check_int(self.n_components, "n_components", 1)
        _check_int(self.seed, "seed", 0)
        _check_int(self.n_steps, "n_steps", 2)
        _check_int(self.n_iter, "n_iter", 1)
        r = self.reg_covar
        if not (_is_real(r) and r > 0):
            raise ValueError(f"reg_covar must be a positive number, got {r!r}")

    def fit(self, times: list, poses: list, contexts: object) -> ContextualProMP:
        """Fit the demonstrations' ProMP weights and the mixture over features and weights.

        Takes the demonstrations as :meth:`NearestDemonstration.fit` does and returns ``self``;
        raises ``ValueError`` on bad parameters, shapes, non-finite values or non-unit
        quaternions.
        """
        self._check_params()
        ts, ps, ctx = _check_demonstrations(times, poses, contexts, "ContextualProMP.fit")
        from gmr import GMM
        from movement_primitives.promp import ProMP

        ref = ps[0][0, 3:].copy()
        phases = np.linspace(0.0, 1.0, int(self.n_steps))
        promp = ProMP(n_dims=7, n_weights_per_dim=int(self.n_basis))
        weights = np.empty((len(ps), 7 * int(self.n_basis)))
        for i, (t, p) in enumerate(zip(ts, ps, strict=True)):
            if p[0, 3:] @ ref < 0:
                p = p.copy()
                p[:, 3:] *= -1.0
            phase = (t - t[0]) / (t[-1] - t[0])
            y = np.column_stack([np.interp(phases, phase, p[:, k]) for k in range(7)])
            # ProMP normalises its time argument in place: pass a copy
            weights[i] = promp.weights(phases.copy(), y)
        features = context_features(ctx)
        x = np.hstack([features, weights])

        k = max(1, min(int(self.n_components), len(x) // (N_CONTEXT_FEATURES + 1)))
        eye = float(self.reg_covar) * np.eye(x.shape[1])
        random_state = np.random.RandomState(int(self.seed))
        if k == 1:
            centred = x - x.mean(axis=0)
            gmm = GMM(
                n_components=1,
                priors=np.ones(1),
                means=x.mean(axis=0)[None],
                covariances=(centred.T @ centred / len(x) + eye)[None],
                random_state=random_state,
            )
            n_iter = 0
        else:
            gmm, n_iter = self._fit_mixture(GMM, x, k, eye, random_state)

        self.weights_ = weights
        self.features_ = features
        self.gmm_ = gmm
        self.promp_ = promp
        self.n_components_ = k
        self.n_iter_ = n_iter
        self.duration_ = float(np.mean([t[-1] - t[0] for t in ts]))
        self.reference_quaternion_ = ref
        return self

    def _fit_mixture(
        self, gmm_class: type, x: np.ndarray, k: int, eye: np.ndarray, random_state: np.random.RandomState
    ) -> tuple[object, int]:
        """EM with gmr's steps and ``reg_covar`` added after each M-step (see the class docstring)."""
        from gmr import covariance_initialization, kmeansplusplus_initialization

        gmm = gmm_class(
            n_components=k,
            priors=np.full(k, 1.0 / k),
            means=kmeansplusplus_initialization(x, k, random_state),
            covariances=covariance_initialization(x, k) + eye,
            random_state=random_state,
        )
        previous = None
        n_iter = 0
        for _ in range(int(self.n_iter)):
            resp = gmm.to_responsibilities(x)
            if previous is not None and np.linalg.norm(resp - previous) < 1e-4:
                break
            previous = resp
            gmm.from_samples(x, n_iter=1)  # one E-step and M-step from the current parameters
            gmm.covariances = gmm.covariances + eye
            n_iter += 1
        return gmm, n_iter

    def _check_fitted(self) -> None:
        if not hasattr(self, "gmm_"):
            raise ValueError("ContextualProMP is not fitted yet: call fit(times, poses, contexts) first")

    def conditional_weights(self, context: object) -> np.ndarray:
        """Mean ProMP weights ``(7 * n_basis,)`` of the mixture conditioned on ``context`` ``(3,)``."""
        self._check_fitted()
        c = check_context(context)
        conditional = self.gmm_.condition(np.arange(N_CONTEXT_FEATURES), context_features(c)[0])
        return np.asarray(conditional.to_mvn().mean, dtype=float)

    def plan(self, context: object, rate_hz: float = 100.0) -> Trajectory:
        """Mean trajectory of the ProMP conditioned on ``context``.

        Parameters
        ----------
        context : array_like, shape (3,)
            The new object context ``(x, y, yaw)``.
        rate_hz : float
            Sampling rate of the plan (default 100 Hz) over the demonstrations' mean duration.

        Returns
        -------
        times : ndarray, shape (T,)
            ``T = max(2, round(duration_ * rate_hz) + 1)`` times from 0 to ``duration_``.
        poses : ndarray, shape (T, 7)
            Base-frame poses with unit, sign-continuous quaternions.

        Raises
        ------
        ValueError
            If the model is not fitted, ``context`` does not have shape ``(3,)`` or ``rate_hz``
            is not positive.
        """
        weights = self.conditional_weights(context)
        if not (_is_real(rate_hz) and rate_hz > 0):
            raise ValueError(f"rate_hz must be a positive number, got {rate_hz!r}")
        n = max(2, int(round(self.duration_ * float(rate_hz))) + 1)
        times = np.linspace(0.0, self.duration_, n)
        poses = self.promp_.trajectory_from_weights(np.linspace(0.0, 1.0, n), weights)
        norms = np.linalg.norm(poses[:, 3:], axis=1, keepdims=True)
        if np.any(norms < 1e-8):
            raise ValueError("the conditional mean trajectory has a zero quaternion: cannot normalise it")
        poses[:, 3:] /= norms
        return Trajectory(times, make_continuous(poses))
