"""Acquisition strategies as registered objects (Secs. III-C and V-C).

A :class:`Strategy` scores candidate contexts: ``utilities(model, contexts) -> (C,)``, **higher
= more informative** (the convention of modAL and scikit-activeml), where ``model`` is an
:class:`AcquisitionModel`: the ProMP library, its via-point model and what else a strategy may
need. Every strategy has a ``name`` (what configurations, session files and ``--strategies``
say), a ``label`` (figures and reports) and ``needs_model`` (whether it needs at least one
demonstration). Both :func:`utilities` and :func:`query` (the function-level API, no learner)
and :meth:`alpromp.learner.ActiveLearner.utilities` look strategies up here by name, and both
select with :func:`alpromp.acquisition.select`. This module builds on :mod:`alpromp.acquisition`,
never the reverse.

Registered (in this order, :func:`strategy_names`):

``random``
    Uniform random utilities (no model).
``least_confident``, ``min_margin``, ``max_entropy``
    Uncertainty sampling, Eqs. (11), (12) and (13), of the class posteriors
    :math:`p(z \\mid \\eta)` (Eq. (18) with the likelihood of Eq. (17)).
``greatest_mahalanobis``
    The Greatest Mahalanobis Distance, Eq. (14) (the paper's proposal).
``feasibility``
    The two-class entropy of the feasible / infeasible scenario (Sec. V-C): the ProMP mixture
    is the feasible class, a GMM over the infeasible contexts the infeasible one, and the
    utility is the entropy (Eq. (13) with two classes) of the learner's
    :meth:`~alpromp.learner.ActiveLearner.feasible_probability`. It therefore needs a learner;
    the name is the one stored in existing session configurations.
``expected_failure``
    Where a demonstration is most likely to fix a failure: the chance that the pose is feasible
    and the robot's check refuses the library's plan there, :math:`f (1 - r)` of
    :mod:`alpromp.success`, from the
    learner's :meth:`~alpromp.learner.ActiveLearner.teachable_failure`
    (:attr:`AcquisitionModel.teachable_failure`). Practice outcomes draw it to where the robot
    failed; infeasible labels keep it away from where no one can succeed. Not in the paper; it
    needs a learner.
``coverage_mahalanobis``
    Coverage-aware Greatest Mahalanobis: how far outside the coverage radius Eq. (14) lies,
    integrated over the task region around each candidate with a Gaussian kernel
    (:class:`_CoverageMahalanobis`), so a pick is worth the uncovered region around it and the
    region's edge, farthest from the demonstrations, no longer takes most picks. Not in the
    paper; it needs the task region (a learner).

A user's own strategy subclasses :class:`Strategy` and is registered with
:func:`register_strategy`; ``ActiveLearner(strategy=its_name)`` then uses it, and so does
``strategies.utilities(its_name, ...)``. Registration lasts for the process: a session that
names the strategy opens where the strategy has been registered again (as with
:func:`alpromp.store.register_learner`), and worker processes of the experiments know only the
strategies registered on import.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from alpromp import acquisition
from alpromp._validation import check_contexts
from alpromp.context import TaskRegion
from alpromp.context_types import type_of
from alpromp.library import ProMPLibrary

__all__ = [
    "AcquisitionModel",
    "Strategy",
    "find_strategy",
    "get_strategy",
    "query",
    "register_strategy",
    "strategy_names",
    "utilities",
]


@dataclass(frozen=True)
class AcquisitionModel:
    """What a strategy scores candidate contexts with.

    Attributes
    ----------
    library : ProMPLibrary or None
        The ProMP library (None, or empty, before the first demonstration).
    via_point_model : GraspPoseGMM or StartPoseModel or None
        The via-point model of the library's ProMPs: the distribution of the pose they are
        conditioned on (see :mod:`alpromp.acquisition`).
    via_point_phase : float
        Phase of the via-point (1: the grasp at the end of a demonstration, the base frame's;
        0: the start pose of object-frame ProMPs).
    likelihood : {"conditioned", "marginal"}
        :math:`p(\\eta \\mid z)` of the posterior-based strategies, see
        :func:`~alpromp.acquisition.log_likelihoods`.
    rng : Generator or int or None
        Seed or generator of the random strategy's draws.
    feasible_probability : callable or None
        ``contexts (C, 3) -> p(feasible | eta) (C,)``, the learner's two-class model
        (:meth:`~alpromp.learner.ActiveLearner.feasible_probability`); None without a learner.
    teachable_failure : callable or None
        ``contexts (C, 3) -> (C,)``, the learner's chance that a context is feasible and its plan
        there fails (:meth:`~alpromp.learner.ActiveLearner.teachable_failure`); None without a
        learner.
    region : TaskRegion or None
        The task region :math:`C_d` (``coverage_mahalanobis`` integrates over it); None without
        a learner.
    """

    library: ProMPLibrary | None = None
    via_point_model: acquisition.ViaPointModel | None = None
    via_point_phase: float = 1.0
    likelihood: str = "conditioned"
    rng: np.random.Generator | int | None = None
    feasible_probability: Callable[[np.ndarray], np.ndarray] | None = None
    teachable_failure: Callable[[np.ndarray], np.ndarray] | None = None
    region: TaskRegion | None = None

    def class_posteriors(self, contexts: np.ndarray) -> np.ndarray:
        """:math:`p(z \\mid \\eta)` ``(C, J)``, Eq. (18) with the likelihood of Eq. (17)."""
        log_lik = acquisition.log_likelihoods(
            self.library, self.via_point_model, contexts, self.via_point_phase, self.likelihood
        )
        return acquisition.class_posteriors(log_lik)

    def greatest_mahalanobis(self, contexts: np.ndarray) -> np.ndarray:
        """The Greatest Mahalanobis Distance ``(C,)``, Eq. (14)."""
        return acquisition.greatest_mahalanobis(
            self.library, self.via_point_model, contexts, self.via_point_phase
        )


class Strategy(ABC):
    """An acquisition strategy: utilities of candidate contexts given the model.

    Subclasses set the attributes and implement :meth:`utilities`.

    Attributes
    ----------
    name : str
        The strategy's name in configurations, session files and the CLI.
    label : str
        Its name in figures and reports.
    needs_model : bool
        Whether :meth:`utilities` needs the fitted model (at least one demonstration).
        :class:`~alpromp.learner.ActiveLearner` proposes for a strategy that needs none by
        seeded random sampling of the candidates, as it does before its first demonstration.
    """

    name: str
    label: str
    needs_model: bool = True

    @abstractmethod
    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        """Utilities ``(C,)`` of checked contexts ``(C, 3)``: higher = more informative."""


class _Random(Strategy):
    name, label, needs_model = "random", "Random", False

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        return np.random.default_rng(model.rng).random(len(contexts))


class _Posterior(Strategy):
    """An uncertainty-sampling measure of the class posteriors (Eqs. (11)-(13))."""

    def __init__(self, name: str, label: str, measure: Callable[[np.ndarray], np.ndarray]) -> None:
        self.name = name
        self.label = label
        self.measure = measure

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        return self.measure(model.class_posteriors(contexts))


class _GreatestMahalanobis(Strategy):
    name, label = "greatest_mahalanobis", "Greatest Mahalanobis"

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        return model.greatest_mahalanobis(contexts)


def _learner_part(strategy: Strategy, model: AcquisitionModel, part: str, what: str) -> Callable | TaskRegion:
    """``model.<part>``, which only a learner supplies; a clear ``ValueError`` where it is None."""
    value = getattr(model, part)
    if value is None:
        raise ValueError(f"strategy {strategy.name!r} needs a learner's {what}: use ActiveLearner.utilities")
    return value


class _FeasibleInfeasibleEntropy(Strategy):
    """Entropy of the two classes feasible / infeasible (Sec. V-C), in nats."""

    name, label = "feasibility", "Feasible/infeasible entropy"

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        feasible = _learner_part(
            self, model, "feasible_probability", "feasible probability (its infeasible labels)"
        )
        p = np.clip(feasible(contexts), 1e-300, 1.0)
        q = np.clip(1.0 - p, 1e-300, 1.0)
        return -(p * np.log(p) + q * np.log(q))


class _ExpectedFailure(Strategy):
    """:math:`f (1 - r)`: ask where the learner expects a failure a demonstration can fix."""

    name, label = "expected_failure", "Expected failure"

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        failure = _learner_part(self, model, "teachable_failure", "teachable failure")
        u = np.asarray(failure(contexts), dtype=float)
        if u.shape != (len(contexts),):
            raise ValueError(f"teachable_failure must give shape ({len(contexts)},), got {u.shape}")
        return u


#: Kernel length scales of ``coverage_mahalanobis``, as a fraction of the region's extent.
COVERAGE_FRACTION = 0.1


class _CoverageMahalanobis(Strategy):
    """The uncovered part of the region a demonstration would cover (Greatest Mahalanobis, Eq. (14)).

    .. math::
        U(\\eta) = \\frac{1}{|R|} \\sum_{\\rho \\in R} k(\\eta, \\rho)
        \\max\\big(\\mathrm{GMD}(\\rho) - r, 0\\big),
        \\qquad k(\\eta, \\rho) = e^{-d^2(\\eta, \\rho) / 2},

    with :math:`\\mathrm{GMD}` Eq. (14), :math:`r` the coverage radius
    (:data:`~alpromp.acquisition.COVERAGE_RADIUS`: inside it a context counts as covered),
    :math:`d` the scaled distance of :func:`~alpromp.acquisition.scaled_sq_distances` (yaw
    wrapped in a region of all orientations) for length scales :data:`COVERAGE_FRACTION` of the
    region's extent (:func:`~alpromp.acquisition.context_length_scales`), and :math:`R` a fixed
    grid of the region one length scale apart in each coordinate. :math:`U(\\eta)` is a Riemann
    sum of :math:`\\int_{C_d} k(\\eta, \\rho) \\max(\\mathrm{GMD}(\\rho) - r, 0)\\, d\\rho / |C_d|`:
    how much uncovered region lies around :math:`\\eta`, each context weighted by how far
    outside the library it is.

    Why not GMD itself: edge contexts are farthest from the demonstrations and take most GMD
    picks. Here the kernel's mass outside the region counts for nothing, so an edge candidate is
    worth at most about half the neighbourhood of an interior one (a corner a quarter), and the
    edge is chosen once what remains uncovered lies there (with the hinge at :math:`r`,
    covered interior contexts add nothing). The normalised, Nadaraya-Watson form
    :math:`\\sum k\\, \\mathrm{GMD} / \\sum k` would not help: it keeps the maximum of a GMD
    that grows towards the edge on the edge.

    The reference grid :math:`R`, not the candidates, carries the sum, so a context's utility
    does not depend on which other contexts are scored with it (the local search of continuous
    candidates scores a few moves at a time). Before the library covers anything every
    :math:`\\mathrm{GMD} > r`; once it covers the whole grid :math:`R` the utility is 0
    everywhere and the learner's tie-breaking decides.
    """

    name, label = "coverage_mahalanobis", "Coverage Mahalanobis"

    def utilities(self, model: AcquisitionModel, contexts: np.ndarray) -> np.ndarray:
        region = _learner_part(self, model, "region", "task region")
        ell = acquisition.context_length_scales(region, COVERAGE_FRACTION)
        kind = type_of(region)
        angles = [i for i, u in enumerate(kind.units) if u == "rad"]
        wraps = all(region.periods[i] is not None for i in angles)
        n_yaw = int(np.ceil(1.0 / COVERAGE_FRACTION - 1e-9)) + (0 if wraps else 1)
        reference = region.grid(min(ell[i] for i, u in enumerate(kind.units) if u == "m"), n_yaw)
        uncovered = np.maximum(model.greatest_mahalanobis(reference) - acquisition.COVERAGE_RADIUS, 0.0)
        kernel = np.exp(-0.5 * acquisition.scaled_sq_distances(contexts, reference, ell, region.periods))
        return kernel @ uncovered / len(reference)


_REGISTRY: dict[str, Strategy] = {}


def register_strategy(strategy: Strategy) -> Strategy:
    """Register ``strategy`` under its ``name`` (for this process) and return it.

    Raises
    ------
    ValueError
        If ``strategy`` is not a :class:`Strategy` with a non-empty ``name`` and a ``label``,
        or its name is taken.
    """
    if not isinstance(strategy, Strategy):
        raise ValueError(f"a strategy must be a Strategy instance, got {strategy!r}")
    name, label = getattr(strategy, "name", None), getattr(strategy, "label", None)
    if not (isinstance(name, str) and name) or not isinstance(label, str):
        raise ValueError(f"a strategy needs a non-empty str name and a str label, got {name!r}, {label!r}")
    if name in _REGISTRY:
        raise ValueError(f"strategy {name!r} is already registered")
    _REGISTRY[name] = strategy
    return strategy


def get_strategy(name: str) -> Strategy:
    """The strategy registered as ``name``; a ``ValueError`` listing the names if there is none."""
    if not isinstance(name, str) or name not in _REGISTRY:
        raise ValueError(f"unknown strategy {name!r}; choose one of {', '.join(_REGISTRY)}")
    return _REGISTRY[name]


def strategy_names() -> tuple[str, ...]:
    """Names of the registered strategies, in registration order."""
    return tuple(_REGISTRY)


def find_strategy(name: str | None) -> Strategy | None:
    """The strategy registered as ``name``, or None for any other name (e.g. a configuration's
    or a series' name in a figure); :func:`get_strategy` raises instead."""
    return _REGISTRY.get(name) if isinstance(name, str) else None


def utilities(
    strategy: str,
    library: ProMPLibrary,
    via_point_model: acquisition.ViaPointModel,
    contexts: object,
    via_point_phase: float = 1.0,
    rng: np.random.Generator | int | None = None,
    likelihood: str = "conditioned",
    *,
    feasible_probability: Callable[[np.ndarray], np.ndarray] | None = None,
    teachable_failure: Callable[[np.ndarray], np.ndarray] | None = None,
    region: TaskRegion | None = None,
) -> np.ndarray:
    """Utilities ``(C,)`` of the registered ``strategy`` for candidate contexts: the
    function-level API, no learner.

    ``likelihood``: see :func:`~alpromp.acquisition.log_likelihoods`; ``rng``: the random
    strategy's seed or generator; ``feasible_probability``, ``teachable_failure`` and ``region``:
    see :class:`AcquisitionModel` (the strategies that need a learner use them). Given what an
    :class:`~alpromp.learner.ActiveLearner` holds (its library, via-point model and phase,
    ``likelihood``, ...), the utilities are the learner's
    (:meth:`~alpromp.learner.ActiveLearner.utilities`) at canonical contexts.
    """
    chosen = get_strategy(strategy)
    ctx = check_contexts(contexts, dim=None)
    model = AcquisitionModel(
        library,
        via_point_model,
        via_point_phase,
        likelihood,
        rng,
        feasible_probability=feasible_probability,
        teachable_failure=teachable_failure,
        region=region,
    )
    return chosen.utilities(model, ctx)


def query(
    candidates: object,
    strategy: str,
    library: ProMPLibrary,
    via_point_model: acquisition.ViaPointModel,
    batch_size: int = 1,
    return_utilities: bool = False,
    via_point_phase: float = 1.0,
    rng: np.random.Generator | int | None = None,
    likelihood: str = "conditioned",
    *,
    feasible_probability: Callable[[np.ndarray], np.ndarray] | None = None,
    teachable_failure: Callable[[np.ndarray], np.ndarray] | None = None,
    region: TaskRegion | None = None,
) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Indices of the ``batch_size`` most informative candidates (modAL / scikit-activeml style),
    by the registered ``strategy``'s :func:`utilities` (which takes the remaining arguments)
    and :func:`alpromp.acquisition.select`.

    Ties are broken by candidate order. With ``return_utilities`` the utilities of all
    candidates are returned as well.
    """
    ctx = check_contexts(candidates, "candidates", dim=None)
    if not 1 <= int(batch_size) <= len(ctx):
        raise ValueError(f"batch_size must be between 1 and {len(ctx)}, got {batch_size}")
    u = utilities(
        strategy,
        library,
        via_point_model,
        ctx,
        via_point_phase,
        rng,
        likelihood,
        feasible_probability=feasible_probability,
        teachable_failure=teachable_failure,
        region=region,
    )
    idx = acquisition.select(u, int(batch_size))
    return (idx, u) if return_utilities else idx


for _builtin in (
    _Random(),
    _Posterior("least_confident", "Least Confident", acquisition.least_confident),
    _Posterior("min_margin", "Minimum Margin", acquisition.min_margin),
    _Posterior("max_entropy", "Max Entropy", acquisition.max_entropy),
    _GreatestMahalanobis(),
    _FeasibleInfeasibleEntropy(),
    _ExpectedFailure(),
    _CoverageMahalanobis(),
):
    register_strategy(_builtin)
