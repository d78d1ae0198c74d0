"""How the CLI (``alpromp session``) and the web page (``alpromp session serve``) word what a
session holds: chances of success, the region's predicted success, the stopping rules, a plan.

The two front ends share these words; contexts are named with
:func:`alpromp.context.format_context` (and typed back as :func:`alpromp.context.exact_context`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from alpromp.context_types import ContextType, get_context_type

__all__ = [
    "check_words",
    "format_region_success",
    "format_success",
    "plan_metadata",
    "plan_summary",
    "status_words",
    "stop_rules",
]


def plan_metadata(plan: Any, planned_by: str) -> dict[str, Any]:
    """What a written plan records about itself (JSON-safe): its ``confidence``,
    ``promp_index`` and ``component`` (any plan with those attributes) and who planned it."""
    return {
        "confidence": float(plan.confidence),
        "promp_index": int(plan.promp_index),
        "component": int(plan.component),
        "planned_by": planned_by,
    }


def check_words(plan: Any) -> str:
    """The robot's check of a plan in words, as ``session plan`` and the page say it: whether
    it passed (a plan's ``passed``, True where it has none), after refusing which better-ranked
    plans, or why every plan tried was refused (its ``refusals``)."""
    refusals = [str(r) for r in getattr(plan, "refusals", ()) or ()]
    listed = "; ".join(f"{k + 1}. {r}" for k, r in enumerate(refusals))
    if not getattr(plan, "passed", True):
        return f"the robot's check refused every plan tried: {listed}"
    if refusals:
        which = f"ProMP {int(plan.promp_index)}'s plan"
        return f"the robot's check passed {which} after refusing {len(refusals)} better-ranked: {listed}"
    return "the robot's check passed the plan"


def format_success(probability: float | None) -> str:
    """A predicted chance of success as ``session`` commands and the web page show it
    (``87.3%``; ``n/a`` for None or NaN)."""
    if probability is None or not math.isfinite(float(probability)):
        return "n/a"
    return f"{100 * float(probability):.1f}%"


def format_region_success(success: Mapping[str, Any] | None) -> str:
    """The predicted success over the task region (a learner status' ``success``: ``estimate``,
    ``low``, ``high``, ``level``) with its interval, as ``session status`` and the page show it."""
    if not success:
        return "n/a (no demonstration yet)"
    interval = f"{format_success(success['low'])} to {format_success(success['high'])}"
    text = f"{format_success(success['estimate'])} ({100 * success['level']:g}% interval {interval})"
    if success.get("bound") is not None:
        bound, confidence = format_success(success["bound"]), 100 * success["confidence"]
        text += f"; at least {bound} with {confidence:g}% confidence"
    return text


def stop_rules(learner_params: Mapping[str, Any]) -> str:
    """The stopping rule(s) a session's learner parameters configure (``stop_threshold``,
    ``stop_success``), in words, as ``session status`` and the page show them."""
    rules = []
    if learner_params.get("stop_threshold") is not None:
        rules.append(f"the max Greatest Mahalanobis Distance is below {learner_params['stop_threshold']:g}")
    if learner_params.get("stop_success") is not None:
        target = format_success(learner_params["stop_success"])
        confidence = learner_params.get("stop_confidence")
        rules.append(
            f"the predicted success reaches {target}"
            if confidence is None
            else f"the predicted success is at least {target} with {100 * confidence:g}% confidence"
        )
    return (
        "stops when " + " or ".join(rules) if rules else "no stopping rule configured (stop: in the config)"
    )


def plan_summary(plan: Any, context: Any, context_type: ContextType | str = "planar") -> str:
    """One line on a plan (``times``, ``confidence``, ``promp_index``, ``component`` and, where
    it has one, ``p_success``) for ``context`` (of ``context_type``), as ``session plan`` and the
    page print it."""
    duration = float(plan.times[-1] - plan.times[0])
    return (
        f"plan for {get_context_type(context_type).format(context)}: ProMP {int(plan.promp_index)} "
        f"(component {int(plan.component)}), confidence {float(plan.confidence):.3g}, "
        f"predicted success {format_success(getattr(plan, 'p_success', None))}, "
        f"{len(plan.times)} samples over {duration:.3g} s"
    )


def status_words(status: Mapping[str, Any], learner_params: Mapping[str, Any]) -> dict[str, str]:
    """A session status' measures in words, as ``session status`` and the page show them.

    Parameters
    ----------
    status : mapping
        ``Session.status()``: ``max_greatest_mahalanobis``, ``coverage``, ``success``, ``stop``.
    learner_params : mapping
        The session's learner parameters (for :func:`stop_rules`).

    Returns
    -------
    dict
        ``max_greatest_mahalanobis`` (``n/a`` before a finite value), ``coverage`` (a
        percentage or ``n/a``), ``success`` (:func:`format_region_success`), ``stop`` (``met`` or
        ``not met``) and ``stop_rules``.
    """
    gmd, coverage = status.get("max_greatest_mahalanobis"), status.get("coverage")
    return {
        "max_greatest_mahalanobis": "n/a" if gmd is None or not math.isfinite(gmd) else f"{gmd:.4g}",
        "coverage": "n/a" if coverage is None else f"{100 * coverage:.1f}%",
        "success": format_region_success(status.get("success")),
        "stop": "met" if status.get("stop") else "not met",
        "stop_rules": stop_rules(learner_params),
    }
