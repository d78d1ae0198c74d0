"""How well the learner predicts its own success in the suite: calibration and the stop rule.

Every test episode of :mod:`.suite` records the plan's predicted chance of success
(:attr:`alpromp.learner.Plan.p_success`, from the learner alone: :mod:`alpromp.success`) beside
its outcome. From the trial records this module computes

* **calibration** per number of demonstrations, pooled over tasks, strategies and trials of one
  configuration: the expected calibration error (10 equal bins,
  :func:`alpromp.success.calibration_error`), the AUC of the prediction for the outcome
  (:func:`sklearn.metrics.roc_auc_score`) and the reliability diagram's bins;
* **the stop rule** per trial: the learner's estimate of its success over the region at each size
  is the mean predicted chance over the test poses (the robot plans and checks there; no outcome
  is used), it *stops* at the first size where the estimate reaches the target (the *confident*
  rule of a ``confidence``: where the estimate's one-sided lower bound of that confidence,
  :func:`alpromp.success.success_lower_bound` with the evidence each size records, reaches the target
  less the tolerance :data:`SHORT_TOLERANCE`, i.e. the learner's ``stop: {success: 0.92,
  confidence: c}``: stop once the success is at least what the target allows with probability
  ``c``), and the held-out
  success *crosses* at the first size where the measured success does. A trial that never stops
  (or never crosses) within the sizes counts as stopping (crossing) one size step after the last.
  The error is ``|stop - crossing|`` in demonstrations; the *shortfall* is how far the measured
  success at the stop lies below the target (0 when it is above).

The measured success is a share of ``N`` test poses, so a shortfall is partly the test poses'
noise. Beside the share of trials stopped more than :data:`SHORT_TOLERANCE` below the target, the
stop rule's figures give

* the **noise floor**: the chance that a trial reads short although its true success is exactly the
  target, :math:`P(X < \\lceil (t - \\delta) N \\rceil)` for :math:`X \\sim \\mathrm{Bin}(N, t)`
  (target :math:`t`, tolerance :math:`\\delta`), averaged over the trials that stopped: what a rule
  that stops exactly where the true success reaches the target would show;
* the trials **short beyond the noise**: those whose ``k`` successes of ``N`` at the stop reject,
  in an exact one-sided binomial test at level :data:`SHORT_TEST_LEVEL`, a true success of at least
  :math:`t - \\delta` (:math:`P(X \\le k) < 0.05` for :math:`X \\sim \\mathrm{Bin}(N, t - \\delta)`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from alpromp.experiments.suite_statistics import PRACTICE_SUFFIX
from alpromp.success import calibration_error, reliability, success_lower_bound

__all__ = [
    "STOP_CONFIDENCE",
    "STOP_TARGET",
    "calibration_by_size",
    "practice_against_tests",
    "region_success",
    "short_beyond_noise",
    "short_noise_floor",
    "stop_rule_by_test_poses",
    "stop_rule_errors",
]

#: The success the stop rule aims at (``stop: {success: 0.95}``).
STOP_TARGET = 0.95
#: How far below the target the measured success at a stop may be before the stop is short
#: (the stop rule's target: never stopped more than this below a target not reached).
SHORT_TOLERANCE = 0.03
#: Level of the one-sided binomial test of a stop short beyond the test poses' noise.
SHORT_TEST_LEVEL = 0.05
#: The confidence of the suite's confident stop rule (chosen on seed 2034's quick suite; see
#: ``docs/benchmark.md``, "A stop rule that waits for its evidence").
STOP_CONFIDENCE = 0.8


def _auc(y: np.ndarray, p: np.ndarray) -> float:
    from sklearn.metrics import roc_auc_score  # imported here: a second of start-up

    return float(roc_auc_score(y, p)) if 0 < y.sum() < len(y) else float("nan")


def _chosen(records: Sequence[Mapping], configuration: str, practice: bool) -> list[Mapping]:
    """The records of ``configuration``, those of learners with practice trials or without."""
    return [
        r
        for r in records
        if r["configuration"] == configuration and r["strategy"].endswith(PRACTICE_SUFFIX) == practice
    ]


def calibration_by_size(
    records: Sequence[Mapping],
    configuration: str = "default",
    min_demos: int = 4,
    n_bins: int = 10,
    practice: bool = False,
) -> dict:
    """Calibration of the predicted chance of success per size, pooled over tasks, of the
    learners without practice trials (with them: ``practice=True``).

    Returns
    -------
    dict
        ``per_size``: ``{n_demos: {"ece", "auc", "n_episodes", "reliability"}}`` for every size
        of ``configuration``'s records (reliability: the lists of :func:`alpromp.success.reliability`);
        ``ece``: the largest ECE and ``auc`` the smallest AUC over sizes of at least
        ``min_demos`` (None where no size qualifies), ``min_demos``, ``n_bins``.
    """
    by_size: dict[int, tuple[list, list]] = {}
    for r in _chosen(records, configuration, practice):
        for size in r["sizes"]:
            p, y = by_size.setdefault(int(size["n_demos"]), ([], []))
            p += size["p_success"]
            y += [s == "success" for s in size["status"]]
    per_size = {}
    for n, (p, y) in sorted(by_size.items()):
        p, y = np.asarray(p, dtype=float), np.asarray(y, dtype=float)
        bins = reliability(p, y, n_bins)
        per_size[n] = {
            "ece": calibration_error(p, y, n_bins),
            "auc": _auc(y, p),
            "n_episodes": len(p),
            "reliability": {k: [None if np.isnan(v) else float(v) for v in vs] for k, vs in bins.items()},
        }
    late = [v for n, v in per_size.items() if n >= min_demos]
    aucs = [v["auc"] for v in late if np.isfinite(v["auc"])]
    return {
        "per_size": per_size,
        "ece": max(v["ece"] for v in late) if late else None,
        "auc": min(aucs) if aucs else None,
        "min_demos": min_demos,
        "n_bins": n_bins,
    }


def short_noise_floor(n_test: int, target: float = STOP_TARGET, tolerance: float = SHORT_TOLERANCE) -> float:
    """The chance that ``n_test`` test poses read a success more than ``tolerance`` below
    ``target`` when the true success is exactly ``target`` (see the module docstring)."""
    from scipy.stats import binom  # imported here: scipy.stats takes a while to import

    if n_test < 1:
        raise ValueError(f"n_test must be at least 1, got {n_test!r}")
    # the largest count whose share lies more than the tolerance below the target (a share
    # exactly at target - tolerance is not short; the rounding guards against 0.92 * 100 != 92)
    k_short = int(np.ceil(round((target - tolerance) * n_test, 9))) - 1
    return float(binom.cdf(k_short, n_test, target))


def short_beyond_noise(trial: Mapping) -> bool:
    """Whether a trial of :func:`stop_rule_errors` stopped short beyond the test poses' noise: its
    ``p_short`` (None without a stop) is below :data:`SHORT_TEST_LEVEL`."""
    return trial["p_short"] is not None and trial["p_short"] < SHORT_TEST_LEVEL


def region_success(size: Mapping, confidence: float | None = None) -> float:
    """What the stop rule compares with its target at one size of a trial record: the mean
    predicted success over the test poses, or with ``confidence`` its one-sided lower bound of
    that confidence (the record's ``evidence``; the check's verdicts give the share passed)."""
    estimate = float(np.mean(size["p_success"]))
    if confidence is None:
        return estimate
    if "evidence" not in size:
        raise ValueError(
            "these records hold no success evidence (a suite before it was recorded): run it again"
        )
    passed = size["check_passed"]
    share = 1.0 if passed[0] is None else float(np.mean(passed))
    return success_lower_bound(min(estimate, share), share, float(size["evidence"]), confidence)


def stop_rule_errors(
    records: Sequence[Mapping],
    configuration: str = "default",
    target: float = STOP_TARGET,
    practice: bool = False,
    confidence: float | None = None,
) -> dict:
    """The stop rule against the held-out crossing, per trial of ``configuration`` (learners
    without practice trials, or with them: ``practice=True``); the rule compares
    :func:`region_success` (of ``confidence``) with the target (less :data:`SHORT_TOLERANCE` for a
    confident rule).

    Returns
    -------
    dict
        ``trials``: per trial ``{"task", "strategy", "trial", "stop", "crossing", "error",
        "shortfall", "n_test", "successes", "p_short"}`` (``stop``/``crossing`` None when not
        within the sizes; ``successes`` of ``n_test`` test poses at the stop and ``p_short``, the
        one-sided binomial p-value of a true success of at least the target less the tolerance,
        None without a stop); ``median_error`` (the suite's ``stop_error``), ``max_shortfall``,
        ``share_short`` (trials whose measured success at the stop is more than
        :data:`SHORT_TOLERANCE` below the target), ``noise_floor`` (the mean of
        :func:`short_noise_floor` over the trials that stopped; None if none did),
        ``share_short_beyond_noise`` (trials whose ``p_short`` is below
        :data:`SHORT_TEST_LEVEL`), ``share_stopped``, ``target`` and ``confidence``.
    """
    from scipy.stats import binom

    threshold = target if confidence is None else target - SHORT_TOLERANCE
    trials = []
    for r in _chosen(records, configuration, practice):
        if not r["sizes"]:
            continue
        sizes = [int(s["n_demos"]) for s in r["sizes"]]
        estimate = [region_success(s, confidence) for s in r["sizes"]]
        success = [float(np.mean([v == "success" for v in s["status"]])) for s in r["sizes"]]
        beyond = sizes[-1] + (sizes[-1] - sizes[-2] if len(sizes) > 1 else 1)
        stop = next((n for n, e in zip(sizes, estimate, strict=True) if e >= threshold), None)
        crossing = next((n for n, s in zip(sizes, success, strict=True) if s >= target), None)
        shortfall, n_test, successes, p_short = 0.0, None, None, None
        if stop is not None:
            at = sizes.index(stop)
            shortfall = max(0.0, target - success[at])
            statuses = r["sizes"][at]["status"]
            n_test, successes = len(statuses), sum(v == "success" for v in statuses)
            p_short = float(binom.cdf(successes, n_test, target - SHORT_TOLERANCE))
        trials.append(
            {
                "task": r["task"],
                "strategy": r["strategy"],
                "trial": r["trial"],
                "stop": stop,
                "crossing": crossing,
                "error": abs((stop or beyond) - (crossing or beyond)),
                "shortfall": shortfall,
                "n_test": n_test,
                "successes": successes,
                "p_short": p_short,
            }
        )
    errors = [t["error"] for t in trials]
    shortfalls = [t["shortfall"] for t in trials]
    floors = [short_noise_floor(t["n_test"], target) for t in trials if t["n_test"]]
    beyond = [short_beyond_noise(t) for t in trials]
    return {
        "trials": trials,
        "median_error": float(np.median(errors)) if trials else None,
        "max_shortfall": max(shortfalls) if trials else None,
        "share_short": float(np.mean([s > SHORT_TOLERANCE for s in shortfalls])) if trials else None,
        "noise_floor": float(np.mean(floors)) if floors else None,
        "share_short_beyond_noise": float(np.mean(beyond)) if trials else None,
        "share_stopped": float(np.mean([t["stop"] is not None for t in trials])) if trials else None,
        "target": target,
        "confidence": confidence,
    }


def stop_rule_by_test_poses(
    records: Sequence[Mapping],
    n_tests: Sequence[int],
    configuration: str = "default",
    practice: bool = False,
    confidence: float | None = None,
) -> list[dict]:
    """:func:`stop_rule_errors` (of ``confidence``) on the first ``n`` test poses of every trial,
    for each ``n`` of ``n_tests``: how much of the stop rule's figures is the test poses' noise.

    The test poses are drawn at random, so their first ``n`` are a test set of ``n`` poses; the
    learners, their demonstrations and their predictions are the same for every ``n``.

    Returns
    -------
    list of dict
        Per ``n``: ``n_test``, ``trials``, ``median_error``, ``share_short``, ``noise_floor``,
        ``share_short_beyond_noise``, ``max_shortfall`` and ``share_stopped``.
    """
    available = min((len(s["status"]) for r in records for s in r["sizes"]), default=0)
    rows = []
    for n in n_tests:
        if not 1 <= n <= available:
            raise ValueError(f"{n} test poses asked for, but the records hold {available} per trial")
        cut = [
            {
                **r,
                "sizes": [
                    {**s, **{k: s[k][:n] for k in ("status", "p_success", "check_passed") if k in s}}
                    for s in r["sizes"]
                ],
            }
            for r in records
        ]
        stop = stop_rule_errors(cut, configuration, practice=practice, confidence=confidence)
        rows.append(
            {
                "n_test": n,
                "trials": len(stop["trials"]),
                **{
                    k: stop[k]
                    for k in (
                        "median_error",
                        "share_short",
                        "noise_floor",
                        "share_short_beyond_noise",
                        "max_shortfall",
                        "share_stopped",
                    )
                },
            }
        )
    return rows


def practice_against_tests(records: Sequence[Mapping], configuration: str = "default") -> list[dict]:
    """Per size, pooled over the practising trials of ``configuration``: how often the executed
    practice plans of that size succeeded, beside the checked test plans: whether the practice
    outcomes, the physical rate's evidence, sample the success the stop rule estimates.

    Returns
    -------
    list of dict
        Per size: ``n_demos``, ``practice_executed``, ``practice_rate``, ``test_executed`` and
        ``test_rate`` (NaN where none was executed).
    """
    rows: dict[int, list[int]] = {}
    for r in _chosen(records, configuration, practice=True):
        if any("passed" not in p for p in r["practice"]):
            raise ValueError("these records do not say which practice plans were executed: rerun the suite")
        for size in r["sizes"]:
            n = int(size["n_demos"])
            done = [p for p in r["practice"] if p["n_demos"] == n and p["passed"]]
            executed = [st for st, ok in zip(size["status"], size["check_passed"], strict=True) if ok]
            row = rows.setdefault(n, [0, 0, 0, 0])
            row[0] += len(done)
            row[1] += sum(p["success"] for p in done)
            row[2] += len(executed)
            row[3] += sum(st == "success" for st in executed)
    return [
        {
            "n_demos": n,
            "practice_executed": pe,
            "practice_rate": ps / pe if pe else float("nan"),
            "test_executed": te,
            "test_rate": ts / te if te else float("nan"),
        }
        for n, (pe, ps, te, ts) in sorted(rows.items())
    ]
