"""Plans from the library for a new context: the ranked (ProMP, via-point) matches, the
conditioned ProMP of a match, and the robot's check of a plan with its fallback.

A plan for a context starts from every (ProMP, via-point component) pair ranked by its
Mahalanobis distance (Eq. (6), as in Eq. (14); :func:`ranked_matches`, with the support prior of
``plan_selection="weighted_mahalanobis"``); the best pair's ProMP conditioned on its component
(:func:`condition_match`, :func:`best_match`) is the paper's plan. A robot that checks a plan
before it moves (IK, joint limits, collisions: a :data:`PlanCheck`, e.g.
:func:`alpromp.sim.check_plan`) takes the first of the ranked plans that passes
(:func:`first_passing`), the best-ranked one if none of the first ``max_tries`` does:
:meth:`alpromp.learner.ActiveLearner.plan` over its ranked pairs and the experiments'
:class:`~alpromp.experiments.baselines.NearestDemonstration` over its nearest demonstrations.

A plan check is always a callable or None (no check), nothing else.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from itertools import islice
from typing import Generic, NamedTuple, Protocol, TypeVar

import numpy as np

from alpromp._validation import check_contexts
from alpromp.acquisition import ViaPointModel, align_via_points, mahalanobis_distances
from alpromp.library import ProMPLibrary
from alpromp.promp import ProMP

__all__ = [
    "Checked",
    "Match",
    "PlanCheck",
    "Trajectory",
    "best_match",
    "check_max_tries",
    "condition_match",
    "first_passing",
    "ranked_matches",
]

#: The robot's check of a plan before it moves: ``check(times, poses, context) -> reason or
#: None`` (None: the plan passes). Where a check is optional, None means no check.
PlanCheck = Callable[[np.ndarray, np.ndarray, np.ndarray], "str | None"]


class Trajectory(NamedTuple):
    """A planned trajectory: ``times`` ``(T,)`` and base-frame ``poses`` ``(T, 7)`` (a tuple,
    so ``times, poses = trajectory`` works)."""

    times: np.ndarray
    poses: np.ndarray


class _Planned(Protocol):
    times: np.ndarray
    poses: np.ndarray


P = TypeVar("P", bound=_Planned)


@dataclass(frozen=True)
class Checked(Generic[P]):
    """What :func:`first_passing` chose.

    Attributes
    ----------
    plan
        The first plan that passed, or the best-ranked one when none did (or no check ran).
    rank : int
        Its place in the ranking (0: the best).
    refusals : tuple of str
        Why the check refused each better-ranked plan; with ``passed`` False, this plan's too.
    passed : bool
        False when no plan tried passed the check.
    """

    plan: P
    rank: int
    refusals: tuple[str, ...] = ()
    passed: bool = True


def check_max_tries(max_tries: object) -> int:
    """``max_tries`` of a plan check's fallback, checked: an integer >= 1."""
    if not isinstance(max_tries, (int, np.integer)) or max_tries < 1:
        raise ValueError(f"max_tries must be an integer >= 1, got {max_tries!r}")
    return int(max_tries)


def first_passing(
    ranked: Iterable[P], context: np.ndarray, check: PlanCheck | None = None, max_tries: int = 5
) -> Checked[P]:
    """The robot's check of the ranked plans, best first, with the fallback to the next one.

    ``ranked`` yields plans (anything with ``times`` and ``poses``: a learner's ``Plan``, a
    :class:`Trajectory`), best first; they are built only as far as they are tried. Without a
    ``check`` the first plan is taken. With one, ``check(plan.times, plan.poses, context)`` runs
    on each of the first ``max_tries`` plans in turn and the first that passes is taken; if none
    does, the first plan, with ``passed=False``.
    """
    check_max_tries(max_tries)
    refusals: list[str] = []
    first: P | None = None
    for rank, plan in enumerate(islice(ranked, 1 if check is None else max_tries)):
        if check is None:
            return Checked(plan, rank)
        reason = check(plan.times, plan.poses, context)
        if reason is None:
            return Checked(plan, rank, tuple(refusals))
        refusals.append(reason)
        first = plan if first is None else first
    if first is None:
        raise ValueError("no plan to check: the ranking is empty")
    return Checked(first, 0, tuple(refusals), passed=False)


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


def ranked_matches(
    library: ProMPLibrary,
    via_point_model: ViaPointModel,
    context: object,
    via_point_phase: float = 1.0,
    log_prior: np.ndarray | None = None,
) -> list[tuple[int, int, float]]:
    """Every (ProMP, component) pair for one context, best first, with its Mahalanobis distance.

    The order is by :math:`d_{jr}^2` (Eq. (6), as in Eq. (14)),
    or with ``log_prior`` (``(J,)`` log mixing weights :math:`\\log \\pi_j`) by
    :math:`d_{jr}^2 - 2 \\log \\pi_j`: the most probable ProMP under the mixture prior when
    the classes' Gaussian normalisers are taken as equal, so that a ProMP with one
    demonstration needs a clearly smaller distance to win over a well-supported one.
    """
    ctx = check_contexts(context, "context", dim=None)
    if len(ctx) != 1:
        raise ValueError("ranked_matches takes exactly one context")
    d = mahalanobis_distances(library, via_point_model, ctx, via_point_phase)[0]
    score = d**2
    if log_prior is not None:
        log_prior = np.asarray(log_prior, dtype=float)
        if log_prior.shape != (library.n_promps,):
            raise ValueError(f"log_prior must have shape ({library.n_promps},), got {log_prior.shape}")
        score = score - 2.0 * log_prior[:, None]
    js, rs = np.unravel_index(np.argsort(score, axis=None, kind="stable"), score.shape)
    return [(int(j), int(r), float(d[j, r])) for j, r in zip(js, rs, strict=True)]


def condition_match(
    library: ProMPLibrary,
    via_point_model: ViaPointModel,
    context: object,
    pair: tuple[int, int, float],
    via_point_phase: float = 1.0,
) -> Match:
    """ProMP ``j`` of a ranked ``(j, r, distance)`` pair conditioned on component ``r``."""
    from scipy.special import chdtrc  # the chi-square tail (as scipy.stats computes it), imported late

    ctx = check_contexts(context, "context", dim=None)
    j, r, dist = pair
    marg_mean = library.promps_[j].marginal_at(via_point_phase)[0]
    means, covs = via_point_model.condition_poses(ctx)
    y, cov = align_via_points(means[0, r], covs[0, r], marg_mean[3:])
    conditioned = library.promps_[j].condition(via_point_phase, y, cov)
    return Match(int(j), int(r), dist, float(chdtrc(7, dist**2)), conditioned)


def best_match(
    library: ProMPLibrary,
    via_point_model: ViaPointModel,
    context: object,
    via_point_phase: float = 1.0,
    log_prior: np.ndarray | None = None,
) -> Match:
    """The first pair of :func:`ranked_matches`, its ProMP conditioned (:func:`condition_match`)."""
    pair = ranked_matches(library, via_point_model, context, via_point_phase, log_prior)[0]
    return condition_match(library, via_point_model, context, pair, via_point_phase)
