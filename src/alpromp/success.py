"""The chance that the library's plan succeeds at a context (beyond the paper).

The paper offers "an uncertainty estimate of task success over a given region"; its Greatest
Mahalanobis Distance (Eq. (14)) measures how far a context lies from the demonstrations, not how
often the robot succeeds there. :class:`SuccessModel` estimates that probability from what a
teaching session has, and nothing else: the robot's check of its plans, the teacher's
demonstrations and infeasible labels, and the outcomes of the robot's practice trials.

A plan succeeds when the pose is one a person can demonstrate at all, the robot's check (IK,
limits, collisions) passes the plan, and its execution then succeeds physically. The model keeps
the three apart:

.. math::

    p(\\text{success} \\mid \\eta) = f(\\eta)\\, r(\\eta)\\, q(\\eta), \\qquad
    f = p(\\text{feasible}), \\quad
    r = p(\\text{check passes} \\mid \\text{feasible}), \\quad
    q = p(\\text{success} \\mid \\text{check passes}).

Each factor is a kernel-weighted Beta-Bernoulli estimate (a Nadaraya-Watson estimate shrunk to a
prior): with labels :math:`y_i \\in \\{0, 1\\}` at contexts :math:`\\eta_i` and the kernel

.. math::

    k(\\eta, \\eta_i) = \\exp\\left(-\\tfrac12 \\left[\\frac{\\lVert \\Delta xy \\rVert^2}{\\ell_{xy}^2}
    + \\frac{\\operatorname{wrap}(\\Delta\\psi)^2}{\\ell_\\psi^2}\\right]\\right),

the posterior at :math:`\\eta` is :math:`\\mathrm{Beta}(a, b)` with
:math:`a = s\\, m + \\sum_i k_i y_i` and :math:`b = s (1 - m) + \\sum_i k_i (1 - y_i)`, where
:math:`m` is the factor's prior mean and :math:`s` its strength (pseudo-observations). Its mean is
the estimate.

* :math:`f`: demonstrations (1) and infeasible labels (0), the teacher's verdicts;
* :math:`r`: demonstrations (1: the library's plan there follows the teacher's) and the check's
  verdicts on the robot's practice plans (passed 1, refused 0);
* :math:`q`: the outcomes of practice trials whose plan passed the check. Its prior mean is not
  fixed: it is the robot's overall rate so far, :math:`m_q = (s\\, m_0 + \\sum_i y_i) / (s + n)`
  over all :math:`n` outcomes (an empirical-Bayes prior shrunk to the stated ``physical_prior``
  :math:`m_0`), so a few practice trials anywhere correct a wrong prior everywhere, and the
  kernel sum adds where the robot fails more or less often than on average.

Where the robot's check of the plan at :math:`\\eta` is known (a plan made with a ``check``), it
replaces :math:`f r`: the success is then :math:`q` or 0. Before any practice, :math:`q` is its
prior: the share of checked plans that succeed physically is a property of the robot and its
perception, which only practice (or the user, through ``physical_prior``) can tell.

Over a set of contexts (the task region's grid, or test poses) :meth:`SuccessModel.region_estimate`
gives the mean :math:`\\bar p` with an interval: the quantiles of
:math:`w\\, \\mathrm{Beta}(\\bar q\\, n + \\tfrac12, (1 - \\bar q)\\, n + \\tfrac12)`, Jeffreys'
interval of a proportion :math:`\\bar q` seen in :math:`n` trials (Brown, Cai & DasGupta, "Interval
estimation for a binomial proportion", Statistical Science 16(2), 2001: near its nominal coverage
even near 0 or 1, where the normal approximation fails). Here :math:`w` is the share of the
contexts whose plan the check passed (1 where the verdicts are unknown), :math:`\\bar q = \\bar p / w`
and :math:`n` the evidence behind the estimate, the prior's pseudo-observations left out: the
fewest of its factors', averaged over the contexts. For :math:`f` and :math:`r` it is the kernel
mass :math:`\\sum_i k_i`; for :math:`q` it is :math:`n_q`, every outcome so far, since they all stand
behind its empirical-Bayes prior mean (its local kernel mass never exceeds :math:`n_q`). Before any
practice the interval of a checked region is therefore as wide as it can be: the robot cannot yet
know how often its checked plans succeed, whatever ``physical_prior`` says.

For the teacher, :meth:`SuccessModel.teachable_failure` is the chance :math:`f (1 - r)` that a
pose is feasible and the robot's check refuses the plan there: a failure a demonstration could
fix (a physical failure of a checked plan is mostly the perception's, which no demonstration
removes).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from alpromp.context import PlanarContextMap
from alpromp.context_types import get_context_type

__all__ = [
    "SuccessEstimate",
    "SuccessModel",
    "beta_quantiles",
    "calibration_error",
    "reliability",
    "success_interval",
    "success_lower_bound",
]


@dataclass(frozen=True)
class SuccessEstimate:
    """The predicted success over a set of contexts (e.g. the task region's grid).

    Attributes
    ----------
    estimate : float
        Mean predicted probability of success.
    low, high : float
        Central interval of level ``level`` (see :meth:`SuccessModel.region_estimate`).
    level : float
    n_contexts : int
        Contexts averaged over.
    share : float
        Share of the contexts whose plan the robot's check passed (1 where unchecked).
    evidence : float
        Trials behind the estimate, the priors' pseudo-observations left out (see
        :func:`success_interval`).
    """

    estimate: float
    low: float
    high: float
    level: float
    n_contexts: int
    share: float = 1.0
    evidence: float = 0.0

    def lower_bound(self, confidence: float) -> float:
        """The success the region reaches with probability ``confidence``
        (:func:`success_lower_bound`)."""
        return success_lower_bound(self.estimate, self.share, self.evidence, confidence)

    def to_dict(self) -> dict:
        """JSON-safe dictionary."""
        return {
            "estimate": self.estimate,
            "low": self.low,
            "high": self.high,
            "level": self.level,
            "n_contexts": self.n_contexts,
            "share": self.share,
            "evidence": self.evidence,
        }


class SuccessModel:
    """Kernel Beta-Bernoulli estimates of ``p(feasible)``, ``p(check passes | feasible)`` and
    ``p(success | passes)`` (see the module docstring).

    Parameters
    ----------
    length_xy : float
        Kernel length scale of positions (m).
    length_yaw : float
        Kernel length scale of yaw (rad; yaw differences are wrapped).
    feasible_prior : float
        Prior mean of ``f``, the chance that a pose can be demonstrated.
    check_prior : float
        Prior mean of ``r``, the chance that the robot's check passes a plan at a feasible pose.
    physical_prior : float
        Prior mean of ``q``, the chance that a plan the check passed succeeds.
    prior_strength : float
        Pseudo-observations of each prior (> 0).
    yaw_period : float
        Period (rad) of yaw differences in the kernel: :math:`2\\pi`, or :math:`2\\pi / n` for an
        object of symmetry ``n`` (:func:`~alpromp.context.yaw_period`).
    context_type : str
        The registered type of the contexts (:mod:`alpromp.context_types`; default the paper's
        ``planar``): positions take ``length_xy``, angles ``length_yaw``; the heading wraps with
        ``yaw_period``, any other angle with its type's period, if it has one.

    Attributes
    ----------
    feasible_contexts_, feasible_labels_ : ndarray
        The evidence of ``f`` (contexts ``(n, 3)``, labels ``(n,)`` in {0, 1}).
    check_contexts_, check_labels_ : ndarray
        The evidence of ``r``.
    outcome_contexts_, outcome_labels_ : ndarray
        The evidence of ``q``.
    """

    def __init__(
        self,
        length_xy: float = 0.05,
        length_yaw: float = 0.5,
        feasible_prior: float = 0.9,
        check_prior: float = 0.9,
        physical_prior: float = 0.95,
        prior_strength: float = 2.0,
        yaw_period: float = 2.0 * np.pi,
        context_type: str = "planar",
    ) -> None:
        self.length_xy = length_xy
        self.length_yaw = length_yaw
        self.feasible_prior = feasible_prior
        self.check_prior = check_prior
        self.physical_prior = physical_prior
        self.prior_strength = prior_strength
        self.yaw_period = yaw_period
        self.context_type = context_type

    def _validate(self) -> None:
        for name in ("length_xy", "length_yaw", "prior_strength", "yaw_period"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        for name in ("feasible_prior", "check_prior", "physical_prior"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and 0.0 < value < 1.0):
                raise ValueError(f"{name} must lie strictly between 0 and 1, got {value!r}")
        get_context_type(self.context_type)  # a clear error for an unknown type

    @property
    def _dim(self) -> int:
        return get_context_type(self.context_type).dim

    def fit(
        self,
        feasible: tuple[np.ndarray, np.ndarray],
        check: tuple[np.ndarray, np.ndarray],
        outcome: tuple[np.ndarray, np.ndarray],
    ) -> SuccessModel:
        """Keep the evidence of the three factors, each ``(contexts (n, 3), labels (n,))`` with
        labels in {0, 1}: ``feasible`` for ``f``, ``check`` for ``r``, ``outcome`` for ``q``.

        Returns
        -------
        self
        """
        self._validate()
        pairs = {"feasible": feasible, "check": check, "outcome": outcome}
        for name, (contexts, labels) in pairs.items():
            c = np.asarray(contexts, dtype=float).reshape(-1, self._dim)
            y = np.asarray(labels, dtype=float).reshape(-1)
            if len(c) != len(y):
                raise ValueError(f"{name}: {len(c)} contexts but {len(y)} labels")
            if not np.all(np.isin(y, (0.0, 1.0))):
                raise ValueError(f"{name}: labels must be 0 or 1")
            setattr(self, f"{name}_contexts_", c)
            setattr(self, f"{name}_labels_", y)
        return self

    def _kernel(self, contexts: np.ndarray, evidence: np.ndarray) -> np.ndarray:
        """``k(eta, eta_i)`` ``(C, n)``, see the module docstring."""
        kind = get_context_type(self.context_type)
        positions = [i for i, unit in enumerate(kind.units) if unit == "m"]
        d_xy = contexts[:, None, positions] - evidence[None, :, positions]
        z2 = np.einsum("cni,cni->cn", d_xy, d_xy) / self.length_xy**2
        for i, unit in enumerate(kind.units):
            if unit == "rad":
                period = self.yaw_period if i == kind.heading else kind.periods[i]
                d = contexts[:, None, i] - evidence[None, :, i]
                d = d if period is None else PlanarContextMap.wrap_yaw(d, period)
                z2 = z2 + d**2 / self.length_yaw**2
        return np.exp(-0.5 * z2)

    def _beta(self, contexts: np.ndarray, factor: str) -> tuple[np.ndarray, np.ndarray]:
        """Beta posterior parameters ``(a, b)`` ``(C,)`` of ``factor`` ("feasible", "check" or
        "outcome")."""
        if not hasattr(self, "check_labels_"):
            raise ValueError("this SuccessModel is not fitted yet: call fit first")
        priors = {"feasible": self.feasible_prior, "check": self.check_prior, "outcome": self.physical_prior}
        prior = priors[factor]
        evidence, labels = getattr(self, f"{factor}_contexts_"), getattr(self, f"{factor}_labels_")
        if factor == "outcome":  # the robot's overall rate, shrunk to the stated prior
            prior = (self.prior_strength * prior + labels.sum()) / (self.prior_strength + len(labels))
        a = np.full(len(contexts), self.prior_strength * prior)
        b = np.full(len(contexts), self.prior_strength * (1.0 - prior))
        if len(evidence):
            k = self._kernel(contexts, evidence)
            a = a + k @ labels
            b = b + k @ (1.0 - labels)
        return a, b

    def _mean(self, contexts: np.ndarray, factor: str) -> np.ndarray:
        a, b = self._beta(np.asarray(contexts, dtype=float).reshape(-1, self._dim), factor)
        return a / (a + b)

    def feasible(self, contexts: np.ndarray) -> np.ndarray:
        """``f(eta)``: the chance that the pose can be demonstrated, ``(C,)``."""
        return self._mean(contexts, "feasible")

    def passes_check(self, contexts: np.ndarray) -> np.ndarray:
        """``r(eta)``: the chance that the robot's check passes the plan at a feasible pose, ``(C,)``."""
        return self._mean(contexts, "check")

    def physical(self, contexts: np.ndarray) -> np.ndarray:
        """``q(eta)``: the chance that a plan the check passed succeeds, ``(C,)``."""
        return self._mean(contexts, "outcome")

    def teachable_failure(self, contexts: np.ndarray) -> np.ndarray:
        """``f (1 - r)``: the chance that the pose is feasible and the check refuses the plan there,
        ``(C,)``."""
        c = np.asarray(contexts, dtype=float).reshape(-1, self._dim)
        return self.feasible(c) * (1.0 - self.passes_check(c))

    def predict(self, contexts: np.ndarray, passed: np.ndarray | None = None) -> np.ndarray:
        """``p(success | eta)`` ``(C,)``; ``passed`` (``(C,)`` bools): the check's known verdicts
        on the plans at ``contexts``, which then replace ``f r``."""
        return self._predict(np.asarray(contexts, dtype=float).reshape(-1, self._dim), passed)[0]

    def _predict(self, c: np.ndarray, passed: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`predict` and the least evidence of its factors at each context: the kernel
        mass of ``f`` and ``r``, and for ``q`` every outcome behind its empirical-Bayes prior (see
        the module docstring)."""
        factors = ("feasible", "check", "outcome") if passed is None else ("outcome",)
        betas = [self._beta(c, factor) for factor in factors]
        p = np.prod([a / (a + b) for a, b in betas], axis=0)
        if passed is not None:
            verdicts = np.asarray(passed, dtype=float).reshape(-1)
            if len(verdicts) != len(c):
                raise ValueError(f"{len(c)} contexts but {len(verdicts)} check verdicts")
            p = verdicts * p
        outcomes = np.full(len(c), float(len(self.outcome_labels_)))
        sizes = [a + b - self.prior_strength for a, b in betas[:-1]] + [outcomes]
        return p, np.min(sizes, axis=0)

    def region_estimate(
        self, contexts: np.ndarray, passed: np.ndarray | None = None, level: float = 0.9
    ) -> SuccessEstimate:
        """Mean predicted success over ``contexts`` with a central interval of ``level``
        (:func:`success_interval`).

        The interval's size is the mean evidence behind the factors (the least of them) at the
        contexts, prior pseudo-observations left out: it narrows as evidence accumulates where the
        robot is asked to work, and stays wide where there is none.
        With the check's verdicts ``passed``, only the physical factor ``q`` is uncertain, over
        the contexts whose plan passed.
        """
        if not 0.0 < level < 1.0:
            raise ValueError(f"level must lie strictly between 0 and 1, got {level!r}")
        c = np.asarray(contexts, dtype=float).reshape(-1, self._dim)
        if len(c) == 0:
            raise ValueError("no contexts to estimate the success over")
        p, n_eff = self._predict(c, passed)
        share = 1.0 if passed is None else float(np.mean(np.asarray(passed, dtype=bool)))
        estimate, evidence = float(np.mean(p)), float(np.mean(n_eff))
        low, high = success_interval(estimate, share, evidence, level)
        return SuccessEstimate(estimate, low, high, float(level), len(c), share, evidence)


def success_interval(estimate: float, share: float, evidence: float, level: float) -> tuple[float, float]:
    """Central interval of ``level`` (0: the median) of the success over a region: the quantiles
    of :math:`w\\, \\mathrm{Beta}(\\bar q\\, n + \\tfrac12, (1 - \\bar q)\\, n + \\tfrac12)` with
    :math:`w` = ``share`` (the contexts whose plan passed the check; the others' success is 0 by
    the check's own verdict), :math:`\\bar q` = ``estimate / share`` and :math:`n` = ``evidence``
    (>= 0), the trials behind the estimate (:meth:`SuccessModel.region_estimate`; Jeffreys'
    interval, see the module docstring)."""
    if not 0.0 <= level < 1.0:
        raise ValueError(f"level must lie in [0, 1), got {level!r}")
    if not (0.0 <= share <= 1.0 and 0.0 <= estimate <= share + 1e-12 and evidence >= 0.0):
        raise ValueError(
            f"need 0 <= estimate <= share <= 1 and evidence >= 0, got {estimate!r}, {share!r}, {evidence!r}"
        )
    if share == 0.0:
        return 0.0, 0.0
    q = min(estimate / share, 1.0)
    a, b = q * evidence + 0.5, (1.0 - q) * evidence + 0.5
    low, high = beta_quantiles(a, b, np.array([(1.0 - level) / 2.0, (1.0 + level) / 2.0]))
    return float(share * low), float(share * high)


def success_lower_bound(estimate: float, share: float, evidence: float, confidence: float) -> float:
    """The one-sided lower bound of ``confidence`` (in [0.5, 1)) of the success over a region:
    :func:`success_interval`'s lower end at the central level ``2 confidence - 1``."""
    if not 0.5 <= confidence < 1.0:
        raise ValueError(f"confidence must lie in [0.5, 1), got {confidence!r}")
    return success_interval(estimate, share, evidence, 2.0 * confidence - 1.0)[0]


#: Points of :func:`beta_quantiles`' midpoint rule (its quantiles agree with SciPy's to 1e-5).
_QUANTILE_POINTS = 1 << 14


def beta_quantiles(a: float, b: float, probabilities: np.ndarray) -> np.ndarray:
    """Quantiles of :math:`\\mathrm{Beta}(a, b)` for :math:`a, b \\ge \\tfrac12`, with numpy alone.

    ``scipy.stats.beta.ppf`` would import SciPy (0.13 s) into every ``session add`` and ``next``,
    whose status the snapshot keeps. With :math:`x = \\sin^2\\theta` the density becomes
    :math:`2 \\sin^{2a-1}\\theta \\cos^{2b-1}\\theta / B(a, b)` on :math:`[0, \\pi/2]`, bounded for
    :math:`a, b \\ge \\tfrac12`; its distribution function is integrated by the midpoint rule
    (in logarithms, normalised by its own total) and inverted by linear interpolation.
    """
    if not (a >= 0.5 and b >= 0.5 and np.isfinite(a) and np.isfinite(b)):
        raise ValueError(f"need finite a, b >= 1/2, got {a!r}, {b!r}")
    p = np.asarray(probabilities, dtype=float)
    if not np.all((p >= 0.0) & (p <= 1.0)):
        raise ValueError("probabilities must lie in [0, 1]")
    edges = np.linspace(0.0, np.pi / 2.0, _QUANTILE_POINTS + 1)
    mid = 0.5 * (edges[1:] + edges[:-1])
    log_density = (2.0 * a - 1.0) * np.log(np.sin(mid)) + (2.0 * b - 1.0) * np.log(np.cos(mid))
    mass = np.exp(log_density - log_density.max())
    cdf = np.concatenate([[0.0], np.cumsum(mass)])
    # the ends exactly: where the density underflows the distribution function is flat there
    theta = np.where(p <= 0.0, 0.0, np.where(p >= 1.0, np.pi / 2.0, np.interp(p, cdf / cdf[-1], edges)))
    return np.sin(theta) ** 2


def reliability(p: np.ndarray, outcomes: np.ndarray, n_bins: int = 10) -> dict[str, np.ndarray]:
    """Reliability diagram data: predictions ``p`` in ``n_bins`` equal-width bins of [0, 1]
    (the last bin closed), per bin the count, the mean prediction and the observed success rate
    (NaN for an empty bin)."""
    p = np.asarray(p, dtype=float).reshape(-1)
    y = np.asarray(outcomes, dtype=float).reshape(-1)
    if len(p) != len(y):
        raise ValueError(f"{len(p)} predictions but {len(y)} outcomes")
    if not (np.all((p >= 0.0) & (p <= 1.0)) and np.all(np.isin(y, (0.0, 1.0)))):
        raise ValueError("predictions must lie in [0, 1] and outcomes be 0 or 1")
    if not (isinstance(n_bins, int | np.integer) and n_bins >= 1):
        raise ValueError(f"n_bins must be an integer >= 1, got {n_bins!r}")
    b = np.minimum((p * n_bins).astype(int), n_bins - 1)
    count = np.bincount(b, minlength=n_bins).astype(float)
    with np.errstate(invalid="ignore", divide="ignore"):
        mean_p = np.bincount(b, weights=p, minlength=n_bins) / count
        rate = np.bincount(b, weights=y, minlength=n_bins) / count
    return {"count": count, "mean_prediction": mean_p, "success_rate": rate}


def calibration_error(p: np.ndarray, outcomes: np.ndarray, n_bins: int = 10) -> float:
    """Expected calibration error: :math:`\\sum_b \\frac{n_b}{N} |\\bar y_b - \\bar p_b|` over the
    ``n_bins`` equal-width bins of :func:`reliability`; NaN without predictions."""
    r = reliability(p, outcomes, n_bins)
    full = r["count"] > 0
    if not full.any():
        return float("nan")
    w = r["count"][full] / r["count"].sum()
    return float(np.sum(w * np.abs(r["success_rate"][full] - r["mean_prediction"][full])))
