"""What could predict the suite's physical failures: an analysis of its trial records.

A plan that passes the robot's check can still fail by physics (the object pushed, toppled or
slipping: :mod:`alpromp.sim.executor`). The chance of success that the learner predicts
(:mod:`alpromp.success`) can only separate those failures from the successes if something it
knows varies with them. From the records of ``alpromp experiment suite`` (its
``episodes.json``), for the executed plans (those the check passed) of one configuration's
learners without practice trials, per task and band of demonstration counts, this module gives

* ``executed`` and ``failure_share``: how many plans were executed, and the share that failed
  physically;
* the AUC, for predicting success, of three things a learner has: the plan's ``confidence``
  (:attr:`alpromp.learner.Plan.confidence`), the (negated) distance from the test pose to the
  nearest demonstrated context (positions in units of 5 cm, yaw in units of 0.5 rad: the success
  model's kernel length scales), and the predicted chance of success ``p_success``;
* ``auc_pose_rate``: the AUC of an oracle that knows each test pose's failure rate (from the
  pose's other attempts: leave one out), the best any prediction from the context can do;
* ``pose_rate_max``, ``pose_rate_q95`` and ``worst10_share``: how much the failures concentrate
  on test poses. Each test pose is executed many times (trials, strategies and sizes; with a new
  perception error each time). If failures are a property of the pose, some poses fail nearly
  always. If the highest per-pose rate is low, failures are mostly chance (the perception error
  of the attempt), and no model of the context can predict them.

``alpromp experiment failures OUT`` prints it as a table.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np

from alpromp.context_types import get_context_type
from alpromp.experiments.report import markdown_table
from alpromp.sim.tasks import get_task

__all__ = ["BANDS", "failure_predictability", "failure_table"]

#: Bands of demonstration counts the analysis pools over.
BANDS = ((1, 3), (4, 8), (10, 20))
#: The success model's default kernel length scales (``alpromp.success.SuccessModel``): metres, radians.
SCALES = {"m": 0.05, "rad": 0.5}


def _auc(outcome: np.ndarray, score: np.ndarray) -> float | None:
    from sklearn.metrics import roc_auc_score

    return float(roc_auc_score(outcome, score)) if 0 < outcome.sum() < len(outcome) else None


def _nearest(tests: np.ndarray, demos: np.ndarray, units: Sequence[str], periods: Sequence) -> np.ndarray:
    """Scaled distance ``(T,)`` from each test pose to its nearest demonstrated context."""
    diff = tests[:, None, :] - demos[None, :, :]
    for i, period in enumerate(periods):
        if period is not None:
            half = 0.5 * period
            diff[..., i] = (diff[..., i] + half) % period - half
    scale = np.array([SCALES[u] for u in units])
    return np.sqrt(((diff / scale) ** 2).sum(axis=-1)).min(axis=1)


class _Attempt(NamedTuple):
    """One executed test plan of a trial at one size."""

    task: str
    n_demos: int
    pose: int  # the test pose's index in its task
    success: bool
    confidence: float
    distance: float  # to the nearest demonstrated context, scaled (:data:`SCALES`)
    p_success: float


def _attempts(episodes: Mapping, configuration: str) -> list[_Attempt]:
    """The executed plans (the check passed, an outcome) of ``configuration``'s learners without
    practice trials."""
    out = []
    for t in episodes["trials"]:
        if t["configuration"] != configuration or t["practice"]:
            continue
        tests = np.asarray(episodes["tests"][t["task"]]["contexts"], dtype=float)
        kind = get_context_type(get_task(t["task"]).context_type)
        demos = np.array([s["context"] for s in t["selected"] if s["demonstrated"]], dtype=float)
        for size in t["sizes"]:
            n = int(size["n_demos"])
            distance = _nearest(tests, demos[:n], kind.units, kind.periods)
            for i, (passed, status) in enumerate(zip(size["check_passed"], size["status"], strict=True)):
                if passed and status in ("success", "failure"):
                    confidence, p = size["confidence"][i], size["p_success"][i]
                    out.append(_Attempt(t["task"], n, i, status == "success", confidence, distance[i], p))
    return out


def _band_row(task: str, band: str, chosen: Sequence[_Attempt]) -> dict:
    """The analysis of the attempts ``chosen`` (one task and band, or all tasks)."""
    success = np.array([a.success for a in chosen], dtype=float)
    per_pose: dict[tuple[str, int], list[float]] = {}  # (failures, attempts) of each test pose
    for a in chosen:
        tally = per_pose.setdefault((a.task, a.pose), [0.0, 0.0])
        tally[0] += 1.0 - a.success
        tally[1] += 1.0
    failures, tries = (np.array(v) for v in zip(*per_pose.values(), strict=True))
    rates = failures / tries
    # an oracle of each pose's failure rate, from its other attempts (leave one out)
    oracle = np.array(
        [
            -(per_pose[(a.task, a.pose)][0] - (1.0 - a.success)) / max(per_pose[(a.task, a.pose)][1] - 1, 1)
            for a in chosen
        ]
    )
    worst = failures[np.argsort(-rates)[:10]].sum() / max(failures.sum(), 1.0)
    return {
        "task": task,
        "demos": band,
        "executed": len(chosen),
        "failure_share": float(1.0 - success.mean()),
        "auc_confidence": _auc(success, np.array([a.confidence for a in chosen])),
        "auc_distance": _auc(success, -np.array([a.distance for a in chosen])),
        "auc_p_success": _auc(success, np.array([a.p_success for a in chosen])),
        "auc_pose_rate": _auc(success, oracle),
        "pose_rate_max": float(rates.max()),
        "pose_rate_q95": float(np.quantile(rates, 0.95)),
        "worst10_share": float(worst) if failures.sum() else None,
    }


def failure_predictability(episodes: Mapping, configuration: str = "default") -> list[dict]:
    """Rows (one per task and band, then ``all`` per band) of the analysis in the module docstring.

    Parameters
    ----------
    episodes : mapping
        A suite's ``episodes.json``: ``trials`` (records with ``task``, ``configuration``,
        ``practice``, ``selected``, ``sizes``) and ``tests`` (per task, its ``contexts``).
    configuration : str
        Whose learners to analyse.
    """
    attempts = _attempts(episodes, configuration)
    out = []
    for task in [*sorted({a.task for a in attempts}), "all"]:
        for lo, hi in BANDS:
            chosen = [a for a in attempts if (task == "all" or a.task == task) and lo <= a.n_demos <= hi]
            if chosen:
                out.append(_band_row(task, f"{lo}-{hi}", chosen))
    return out


def _number(value: float | None, fmt: str = "{:.2f}") -> str:
    return "n/a" if value is None else fmt.format(value)


def failure_table(rows: Sequence[Mapping]) -> list[str]:
    """:func:`failure_predictability`'s rows as a Markdown table's lines."""
    header = [
        "task",
        "demos",
        "executed",
        "physical failures",
        "AUC: confidence",
        "AUC: nearest demonstration",
        "AUC: p_success",
        "AUC: the pose's own failure rate",
        "failure rate of a pose: max / 95%",
        "failures on the 10 worst poses",
    ]
    body = [
        [
            r["task"],
            r["demos"],
            r["executed"],
            f"{r['failure_share']:.3f}",
            _number(r["auc_confidence"]),
            _number(r["auc_distance"]),
            _number(r["auc_p_success"]),
            _number(r["auc_pose_rate"]),
            f"{r['pose_rate_max']:.2f} / {r['pose_rate_q95']:.2f}",
            _number(r["worst10_share"], "{:.0%}"),
        ]
        for r in rows
    ]
    return markdown_table(header, body)
