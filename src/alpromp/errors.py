"""The errors and warnings of teaching sessions (:mod:`alpromp.store`, :mod:`alpromp.config`).

The refusals a caller can override (:class:`DuplicateDemonstrationError`,
:class:`ContextOutsideRegionError`, :class:`MissingContextError`, and
:class:`~alpromp.demonstration.GraspDistanceError` of a grasp far from the object) carry the facts and
a ``problem`` in words without the way around it; their message adds the keyword of
:class:`~alpromp.store.Session` that overrides them. The command line and the web page catch
them and name their own flag or control instead. They are ``ValueError`` as well as
:class:`SessionError`, so callers catching either keep working.
"""

from __future__ import annotations

from pathlib import Path

from alpromp.context import OutsideRegionError

__all__ = [
    "ContextOutsideRegionError",
    "DuplicateDemonstrationError",
    "MissingContextError",
    "ReadOnlySessionError",
    "ReplayWarning",
    "SchemaVersionError",
    "SessionError",
    "SessionLockedError",
]


class SessionError(RuntimeError):
    """A session cannot be created, opened or used."""


class SessionLockedError(SessionError):
    """The session is already open (for writing) elsewhere."""


class SchemaVersionError(SessionError):
    """The session database has a newer or unknown schema version."""


class ReadOnlySessionError(SessionError, ValueError):
    """A change was asked of a session opened read-only.

    Attributes
    ----------
    path : Path
        The session directory.
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        super().__init__(f"session {self.path} is open read-only: nothing can be changed")


class DuplicateDemonstrationError(SessionError, ValueError):
    """A demonstration whose times and poses equal those of one the log holds (a retry must not
    count it twice).

    Attributes
    ----------
    event : int
        Sequence number of the logged demonstration it equals.
    problem : str
        What is wrong, without the way to add it anyway.
    """

    def __init__(self, event: int) -> None:
        self.event = int(event)
        self.problem = f"this demonstration is identical to the one logged as event {self.event}"
        super().__init__(f"{self.problem}; pass allow_duplicate=True to add it again")


class MissingContextError(SessionError, ValueError):
    """A demonstration that carries no context, and none was given.

    Attributes
    ----------
    source : str
        What the demonstration came from (a file name, or ``"the demonstration"``).
    problem : str
        What is wrong, without the way to give the context.
    """

    def __init__(self, source: str) -> None:
        self.source = source
        self.problem = f"{source} has no context (x, y, yaw)"
        super().__init__(f"{self.problem}; pass context=(x, y, yaw)")


class ContextOutsideRegionError(OutsideRegionError, SessionError):
    """A context outside the session's task region (:meth:`alpromp.store.Session.check_context`):
    the :class:`~alpromp.context.OutsideRegionError` of a session, with its facts."""


class ReplayWarning(UserWarning):
    """Replaying the event log did not reproduce a logged proposal."""
