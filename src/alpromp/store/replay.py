"""Replay: the learner as a pure function of its parameters and the event log.

A new learner is fed the events in order, those retracted skipped. A ``proposal`` event is
replayed by calling ``propose(batch_size)`` again (``ActiveLearner`` keeps no random state: its
proposals depend only on the labels so far); the recomputed contexts are compared with the
logged ones and a :class:`~alpromp.errors.ReplayWarning` is issued on mismatch (e.g. after the
library code changed), as for a demonstration that lands in another ProMP than logged. A
practice event hands the logged plan back to ``add_outcome`` rather than planning again.
"""

from __future__ import annotations

import inspect
import math
import warnings
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from alpromp.errors import ReplayWarning, SessionError
from alpromp.store.database import Event
from alpromp.store.registry import SessionLearner

__all__ = ["PLAN_FIELDS", "checked_add", "replay_events"]

#: The fields of a practice event's plan (:class:`alpromp.learner.Plan` but its trajectory,
#: which the event's ``times``/``poses`` hold).
PLAN_FIELDS = (
    "confidence",
    "promp_index",
    "component",
    "distance",
    "rank",
    "refusals",
    "passed",
    "p_success",
)


def checked_add(method: Callable[..., Any], *args: Any) -> Any:
    """Call a learner's ``add_demonstration``, ``add_infeasible`` or ``add_outcome`` for what the
    session has already checked against its region and its ``grasp_distance`` (or that was
    logged so): with ``allow_outside=True`` where the method takes it (or any keyword) and
    ``grasp_distance=math.inf`` where it names it, as ``ActiveLearner``'s do, so that a
    session's ``allow_outside`` and ``force`` hold there too."""
    params = inspect.signature(method).parameters
    checked: dict[str, Any] = {"grasp_distance": math.inf} if "grasp_distance" in params else {}
    if "allow_outside" in params or any(p.kind is p.VAR_KEYWORD for p in params.values()):
        checked["allow_outside"] = True
    return method(*args, **checked)


def replay_events(
    learner: SessionLearner, events: list[Event], retractions: Mapping[int, float] | None = None
) -> SessionLearner:
    """Feed logged events to a learner in order, skipping the retracted ones.

    A proposal (or demonstration) logged after an event that was retracted later was made by a
    learner that held that event: its replay is not compared with what was logged.

    Parameters
    ----------
    learner : SessionLearner
        Modified in place.
    events : list of Event
        Retractions among them name the events to skip.
    retractions : mapping or None
        More ``{retracted seq: seq of its retraction}`` (those in ``events`` are added).

    Returns
    -------
    learner
    """
    retractions = dict(retractions or {})
    retractions.update((int(ev.data["retracts"]), ev.seq) for ev in events if ev.kind == "retraction")
    for ev in events:
        if ev.kind == "retraction" or ev.seq in retractions:
            continue
        stale = any(target < ev.seq < seq for target, seq in retractions.items())
        try:
            _replay_event(learner, ev, check=not stale)
        except ValueError as exc:  # logged before a check of this version existed
            raise SessionError(
                f"event {ev.seq} ({ev.kind}) cannot be replayed: this version refuses it ({exc}); "
                "export the session with the version that logged it"
            ) from None
    return learner


def _replay_event(learner: SessionLearner, ev: Event, check: bool = True) -> None:
    """Feed one logged event to a learner (see :func:`replay_events`); with ``check``, warn
    where the learner's answer differs from the logged one."""
    if ev.kind == "proposal":
        got = np.asarray(learner.propose(batch_size=int(ev.data["batch_size"])), dtype=float)
        logged = np.asarray(ev.data["contexts"], dtype=float)
        got, logged = got.reshape(len(got), -1), logged.reshape(len(logged), -1)
        if check and (got.shape != logged.shape or not np.allclose(got, logged, atol=1e-9, rtol=0)):
            warnings.warn(
                f"replaying proposal event {ev.seq} gave different contexts than logged "
                f"(was the learner code changed?)",
                ReplayWarning,
                stacklevel=3,
            )
    elif ev.kind == "demonstration":
        res = checked_add(learner.add_demonstration, ev.times.copy(), ev.poses.copy(), ev.context.copy())
        logged = (ev.data or {}).get("result")
        if (
            check
            and logged
            and (int(res.promp_index), bool(res.is_new))
            != (
                logged["promp_index"],
                logged["is_new"],
            )
        ):
            warnings.warn(
                f"replaying demonstration event {ev.seq} put it in ProMP {res.promp_index} "
                f"(new: {res.is_new}), the log says {logged['promp_index']} (new: {logged['is_new']}); "
                "was the learner code changed?",
                ReplayWarning,
                stacklevel=3,
            )
    elif ev.kind == "infeasible":
        checked_add(learner.add_infeasible, ev.context.copy())
    elif ev.kind == "practice":  # the logged plan, not a new one (see Session.practice)
        from alpromp.learner import Plan

        fields = {k: ev.data["plan"][k] for k in PLAN_FIELDS}
        plan = Plan(ev.times, ev.poses, **{**fields, "refusals": tuple(fields["refusals"])})
        checked_add(learner.add_outcome, ev.context.copy(), plan, bool(ev.data["success"]))
    else:  # pragma: no cover - guarded by the CHECK constraint
        raise SessionError(f"unknown event kind {ev.kind!r} (event {ev.seq})")
