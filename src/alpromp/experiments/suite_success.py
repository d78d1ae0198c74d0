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
  is used), it *stops* at the first size where the estimate reaches the target, and the held-out
  success *crosses* at the first size where the measured success does. A trial that never stops
  (or never crosses) within the sizes counts as stopping (crossing) one size step after the last.
  The error is ``|stop - crossing|`` in demonstrations; the *shortfall* is how far the measured
  success at the stop lies below the target (0 when it is above).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from alpromp.experiments.suite_statistics import PRACTICE_SUFFIX
from alpromp.success import calibration_error, reliability

__all__ = ["STOP_TARGET", "calibration_by_size", "stop_rule_errors"]

#: The success the stop rule aims at (``stop: {success: 0.95}``).
STOP_TARGET = 0.95
#: How far below the target the measured success at a stop may be before the stop is short
#: (the stop rule's target: never stopped more than this below a target not reached).
SHORT_TOLERANCE = 0.03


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


def stop_rule_errors(
    records: Sequence[Mapping],
    configuration: str = "default",
    target: float = STOP_TARGET,
    practice: bool = False,
) -> dict:
    """The stop rule against the held-out crossing, per trial of ``configuration`` (learners
    without practice trials, or with them: ``practice=True``).

    Returns
    -------
    dict
        ``trials``: per trial ``{"task", "strategy", "trial", "stop", "crossing", "error",
        "shortfall"}`` (``stop``/``crossing`` None when not within the sizes); ``median_error``
        (the suite's ``stop_error``), ``max_shortfall``, ``share_short`` (trials whose measured
        success at the stop is more than :data:`SHORT_TOLERANCE` below the target), ``target``.
    """
    trials = []
    for r in _chosen(records, configuration, practice):
        if not r["sizes"]:
            continue
        sizes = [int(s["n_demos"]) for s in r["sizes"]]
        estimate = [float(np.mean(s["p_success"])) for s in r["sizes"]]
        success = [float(np.mean([v == "success" for v in s["status"]])) for s in r["sizes"]]
        beyond = sizes[-1] + (sizes[-1] - sizes[-2] if len(sizes) > 1 else 1)
        stop = next((n for n, e in zip(sizes, estimate, strict=True) if e >= target), None)
        crossing = next((n for n, s in zip(sizes, success, strict=True) if s >= target), None)
        shortfall = 0.0 if stop is None else max(0.0, target - success[sizes.index(stop)])
        trials.append(
            {
                "task": r["task"],
                "strategy": r["strategy"],
                "trial": r["trial"],
                "stop": stop,
                "crossing": crossing,
                "error": abs((stop or beyond) - (crossing or beyond)),
                "shortfall": shortfall,
            }
        )
    errors = [t["error"] for t in trials]
    shortfalls = [t["shortfall"] for t in trials]
    return {
        "trials": trials,
        "median_error": float(np.median(errors)) if trials else None,
        "max_shortfall": max(shortfalls) if trials else None,
        "share_short": float(np.mean([s > SHORT_TOLERANCE for s in shortfalls])) if trials else None,
        "target": target,
    }
