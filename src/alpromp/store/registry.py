"""What a session needs of its learner: the :class:`SessionLearner` contract and the registry
of the learner classes a session may name.

A session file is data, and session folders travel between labs: opening a session imports and
calls nothing but a registered class, so a crafted ``learner_class`` (say ``os.system``) cannot
choose the code that runs. alpromp's own learner (:data:`DEFAULT_LEARNER`) is always known; a
class passed to :meth:`Session.create <alpromp.store.Session.create>` by the calling program is
registered for that process (:func:`register_learner`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

from alpromp.errors import SessionError

__all__ = [
    "DEFAULT_LEARNER",
    "AddResult",
    "SessionLearner",
    "PracticeLearner",
    "register_learner",
    "registered_learner",
    "class_path",
    "make_learner",
    "symmetry_of",
    "region_of",
]

#: Learner class used unless another is given to :meth:`Session.create`.
DEFAULT_LEARNER = "alpromp.learner.ActiveLearner"


class AddResult(Protocol):
    """What a learner's ``add_demonstration`` answers (as :class:`alpromp.library.AddResult` does)."""

    promp_index: int
    is_new: bool
    distance: float


class SessionLearner(Protocol):
    """The learner a :class:`~alpromp.store.Session` drives, as ``ActiveLearner`` is one.

    A session builds it from its stored parameters (``from_params(get_params())``, the task
    region as a dict under ``task_region``), feeds it the logged events (``propose``,
    ``add_demonstration``, ``add_infeasible``), asks it for ``status``, ``plan`` and (for the
    picture) ``utilities``, and caches it with ``to_dict``/``from_dict``; ``to_state``, where a
    learner has it, is the cached form instead of ``to_dict`` (arrays kept as arrays).

    The adding methods are called with ``allow_outside=True`` where they take it (or any
    keyword) and ``grasp_distance=math.inf`` where they name it: the session has checked the
    region and the grasp itself (see :func:`alpromp.store.replay.checked_add`).
    """

    @classmethod
    def from_params(cls, params: dict[str, Any]) -> SessionLearner: ...

    def get_params(self) -> dict[str, Any]: ...

    def propose(self, batch_size: int = 1) -> np.ndarray: ...

    def add_demonstration(self, times: np.ndarray, poses: np.ndarray, context: np.ndarray) -> AddResult: ...

    def add_infeasible(self, context: np.ndarray) -> Any: ...

    def status(self) -> dict[str, Any]: ...

    def plan(self, context: np.ndarray) -> Any: ...

    def utilities(self, contexts: np.ndarray) -> np.ndarray: ...

    def to_dict(self) -> dict[str, Any]: ...

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SessionLearner: ...


class PracticeLearner(SessionLearner, Protocol):
    """A :class:`SessionLearner` that also learns from practice trials
    (:meth:`Session.practice <alpromp.store.Session.practice>`)."""

    def add_outcome(self, context: np.ndarray, plan: Any, success: bool) -> Any: ...

    def success_probability(self, contexts: np.ndarray) -> np.ndarray: ...


#: Learner classes a session may name, by dotted path.
_LEARNERS: dict[str, type] = {}


def class_path(cls: type) -> str:
    """The dotted path a session records for ``cls``."""
    return f"{cls.__module__}.{cls.__qualname__}"


def register_learner(cls: type) -> str:
    """Allow sessions to name ``cls`` (in this process); returns its dotted path."""
    if not isinstance(cls, type):
        raise SessionError(f"a learner must be a class, got {cls!r}")
    path = class_path(cls)
    _LEARNERS[path] = cls
    return path


def registered_learner(path: str) -> type:
    """The registered learner class of dotted ``path``.

    Raises
    ------
    SessionError
        If no class of that path is registered (a session file cannot choose the code that runs).
    """
    if path == DEFAULT_LEARNER and path not in _LEARNERS:
        from alpromp.learner import ActiveLearner

        register_learner(ActiveLearner)
    try:
        return _LEARNERS[str(path)]
    except (KeyError, TypeError):
        known = ", ".join(sorted(_LEARNERS)) or DEFAULT_LEARNER
        raise SessionError(
            f"the session names the learner class {path!r}, which is not a registered learner "
            f"(known: {known}); a session file cannot choose the code that runs"
        ) from None


def make_learner(cls: type, params: Mapping[str, Any]) -> SessionLearner:
    """A learner from ``get_params()``-style parameters: the contract is ``cls.from_params``."""
    if not hasattr(cls, "from_params"):
        raise SessionError(f"learner class {class_path(cls)} has no from_params(params) to build it")
    return cls.from_params(dict(params))


def symmetry_of(params: Mapping[str, Any]) -> int:
    """The object's symmetry in stored learner parameters (1 where they have none)."""
    return int(params.get("symmetry", 1))


def region_of(params: Mapping[str, Any]) -> dict[str, Any]:
    """The task region in stored learner parameters, as a dict.

    Raises
    ------
    SessionError
        If they have none.
    """
    region = params.get("task_region")
    if not isinstance(region, Mapping):
        raise SessionError("the stored learner parameters have no task region")
    return dict(region)
